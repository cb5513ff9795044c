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
def _levels_argument(text: str):
    import argparse

    from theograph.errors import InputError
    from theograph.experiments.runner import parse_levels

    try:
        return parse_levels(text)
    except InputError as exc:
        # argparse puts "argument --levels: " before the message, which names the option itself
        raise argparse.ArgumentTypeError(str(exc).removeprefix("--levels: ")) from None


def add_experiment_options(p, *, trials: int, units: str, trials_csv: bool = True) -> None:
    """The options every experiment has, in one place: ``--out``, ``--trials`` (default ``trials``),
    ``--levels`` (a count or values; ``units`` says in which unit each study's levels are), ``--seed``,
    ``--workers``, ``--scheduler``, ``--no-trials-csv`` (if the experiment writes per-trial CSV files),
    ``--json`` and ``-q``."""
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (made if needed)")
    p.add_argument("--trials", type=int, default=trials, help=f"Monte-Carlo trials per level (default {trials})")
    p.add_argument("--levels", type=_levels_argument, default=None, metavar="N|V1,V2,...",
                   help="which levels to run: a count N (N levels spread over the study's range, both ends "
                        "included) or comma-separated values in the study's unit, each optionally with a "
                        f"unit of its own (0.1,0.3,1 or 5mm,1cm; one level: 0.3,); {units}")
    p.add_argument("--seed", type=int, default=0,
                   help="base seed (default 0); a level's trials draw the same numbers whatever the other "
                        "levels are")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all CPUs; 1 = in this process)")
    p.add_argument("--scheduler", default=None,
                   help="address of a Dask distributed scheduler to run the trials on (needs the "
                        "'distributed' extra)")
    if trials_csv:
        p.add_argument("--no-trials-csv", action="store_true", help="do not write the per-trial CSV files")
    from theograph.cli import add_output_options

    add_output_options(p)


def check_experiment_options(args, min_trials: int = 1) -> None:
    """InputError (exit code 2) for the shared options' values that no experiment can run."""
    from theograph.errors import InputError

    if args.trials < min_trials:
        raise InputError(f"--trials must be >= {min_trials}, got {args.trials}")
    if args.workers is not None and args.workers < 0:
        raise InputError(f"--workers must be >= 0, got {args.workers}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")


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


def level_text(value: float, unit: str) -> str:
    """A level with its unit, as the summaries print it: ``20 mm``, ``4000 px``, ``0.3 px``."""
    return f"{value:g} {unit}"
