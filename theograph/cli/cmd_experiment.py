"""``theograph experiment NAME ...``: the experiments, one module ``theograph/cli/experiment_<name>.py`` each.

An experiment module has ``register(subparsers)`` like a command; it is found automatically.
"""

from __future__ import annotations

from theograph.cli import HelpFormatter, discover, register_all


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "experiment", help="run one of the reproducible experiments (theograph experiment --help lists them)",
        description="Reproducible experiments: simulations and comparisons behind the documentation.",
        formatter_class=HelpFormatter)
    sub = p.add_subparsers(dest="experiment", metavar="NAME", parser_class=type(p))
    register_all(sub, "theograph.cli", "experiment_")
    p.set_defaults(func=_missing_name, _experiment_parser=p)


def _missing_name(args):
    from theograph.errors import InputError

    names = [n.replace("_", "-") for n, _, _ in discover("theograph.cli", "experiment_")]
    if not names:
        raise InputError("no experiments are installed")
    raise InputError(f"name an experiment: {', '.join(names)} (see 'theograph experiment --help')")


# --------------------------------------------------------------------- shared by the experiment modules
def add_study_options(p, trials_csv: bool = True) -> None:
    """The options every Monte-Carlo experiment has: seed, Dask scheduler, per-trial CSV, JSON summary,
    quiet."""
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0); results are deterministic")
    if trials_csv:
        p.add_argument("--no-trials-csv", action="store_true", help="do not write the per-trial CSV files")
    p.add_argument("--scheduler", default=None,
                   help="address of a Dask distributed scheduler to run the trials on (needs the "
                        "'distributed' extra)")
    if not any(a.dest == "json" for a in p._actions):
        p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    if not any(a.dest == "quiet" for a in p._actions):
        p.add_argument("-q", "--quiet", action="store_true", help="no progress messages on stderr")


def dask_client(address):
    """A Dask distributed client for ``--scheduler ADDRESS`` (None: the local process pool)."""
    if address is None:
        return None
    from theograph.errors import InputError

    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed: pip install 'theograph[distributed]'") from None
    return Client(address)


def json_safe(x):
    """``x`` with non-finite floats replaced by None (strict JSON)."""
    import math

    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
