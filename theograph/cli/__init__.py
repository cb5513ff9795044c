"""The ``theograph`` command line.

Every subcommand is a module ``theograph/cli/cmd_<name>.py`` with ``register(subparsers)``; they are found
automatically, so adding a command means adding a file.  ``register`` adds a parser and sets its
``func`` default to a function ``run(args) -> int | None``.  Building the parser imports every command
module and calls its ``register``: both import nothing heavy (numpy, gtsam, scipy, pyproj, OpenCV, rerun;
``tests/test_cli_imports.py`` checks), so that ``theograph --help`` starts at once; ``run`` imports what
the command needs, and choices a parser lists come from plain-data modules (as the experiments' names do).

Exit codes (:data:`EXIT_OK` ...): 0 success; 2 the user's mistake (bad arguments, invalid files), printed
as one line ``theograph: error: <message>`` without a traceback; 3 the data cannot determine the
unknowns or the solver did not converge; 1 an internal error (a bug: the traceback is printed).
With ``--json`` a command prints one JSON object on stdout (also on failure: ``{"ok": false, ...}``);
progress always goes to stderr.
"""

from __future__ import annotations

import importlib
import json
import os
import pkgutil
import sys
import traceback

# OpenBLAS on one thread unless the user says otherwise, set before anything imports numpy: the adjustment
# runs its products on one thread anyway (theograph.blas: they are small or thin), and a pool of BLAS threads
# started at import spins for a while, a quarter of the CPU time of a short command such as `kinds`.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from theograph.arguments import (  # noqa: F401  (commands take them from here)
    EXIT_INTERNAL,
    EXIT_OK,
    EXIT_UNSOLVED,
    EXIT_USER,
    ArgumentParser,
    HelpFormatter,
    add_output_options,
    command,
    progress_for,
)
from theograph.progress import Progress  # noqa: F401  (commands take it from here)

# Order of the commands in --help; others follow alphabetically.
_ORDER = ("demo", "simulate", "calibrate", "intersect", "experiment", "report", "view", "acquire")


def emit_json(obj) -> None:
    """One JSON object on stdout (NaN and infinity become null)."""
    sys.stdout.write(json.dumps(_clean(obj), indent=1) + "\n")
    sys.stdout.flush()


def _clean(obj):
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _clean(obj.tolist())
    if hasattr(obj, "__fspath__"):
        return str(obj)
    return obj


def output_directory(path, option: str = "--out", create: bool = True, estimate: int = 0):
    """``path`` as a directory to write about ``estimate`` bytes into, made if needed (``create``; else only
    checked, for commands that write nothing when they fail): OutputError (exit code 2) naming ``option``
    when it is a file, lies below a file, is not writable, cannot be made or its disk is full (see
    :func:`theograph.files.output.prepare_folder`)."""
    from theograph.files.output import prepare_folder

    return prepare_folder(path, option, estimate, create)


def inside_package(path) -> bool:
    """True when ``path`` lies inside theograph's own package (its shipped examples in theograph/data)."""
    from pathlib import Path

    import theograph

    package = Path(theograph.__file__).resolve().parent
    try:
        Path(path).resolve().relative_to(package)
    except ValueError:
        return False
    return True


def default_output(beside, name: str, elsewhere: str, progress):
    """The default output of a command whose input lies in folder ``beside``: ``beside / name``, but for an
    input shipped inside theograph's package ``elsewhere`` in the working directory, so that nothing is
    written into the package or the source tree; says so through ``progress``."""
    from pathlib import Path

    if not inside_package(beside):
        return Path(beside) / name
    out = Path.cwd() / elsewhere
    progress(f"the input is one of theograph's shipped examples: writing to {out} (give an output option to "
             "choose)")
    return out


def say(args, text: str = "") -> None:
    """Human output on stdout, suppressed under ``--json``."""
    if not getattr(args, "json", False):
        sys.stdout.write(text + "\n")


# ----------------------------------------------------------------------------------- discovery
def discover(package: str, prefix: str) -> list[tuple[str, object, BaseException | None]]:
    """(name, module or None, import error) of every module ``<package>.<prefix><name>``."""
    pkg = importlib.import_module(package)
    found = []
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.startswith(prefix):
            continue
        name = info.name[len(prefix):]
        try:
            found.append((name, importlib.import_module(f"{package}.{info.name}"), None))
        except Exception as exc:  # a broken command must not take the others down
            found.append((name, None, exc))
    rank = {n: i for i, n in enumerate(_ORDER)}
    found.sort(key=lambda t: (rank.get(t[0], len(rank)), t[0]))
    return found


def register_all(subparsers, package: str, prefix: str) -> None:
    for name, module, error in discover(package, prefix):
        if module is not None and hasattr(module, "register"):
            try:
                module.register(subparsers)
                continue
            except Exception as exc:
                error = exc
        if error is None:
            error = RuntimeError(f"{package}.{prefix}{name} has no register(subparsers)")
        p = subparsers.add_parser(name.replace("_", "-"), help=f"(unavailable: {type(error).__name__})",
                                  add_help=True)
        p.set_defaults(func=_unavailable(name, error))


def _unavailable(name, error):
    def run(args):
        sys.stderr.write(f"theograph: internal error: the command {name!r} could not be loaded: "
                         f"{type(error).__name__}: {error}\n")
        return EXIT_INTERNAL
    return run


def build_parser() -> ArgumentParser:
    from theograph import __version__

    parser = ArgumentParser(
        prog="theograph", formatter_class=HelpFormatter,
        description="Photogrammetric adjustment of theodolite-cameras on GTSAM factor graphs.",
        epilog="Start with:  theograph demo --out demo-out\n"
               "Exit codes: 0 ok, 2 user error, 3 unobservable or not converged, 1 internal error.")
    parser.add_argument("--version", action="version", version=f"theograph {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=ArgumentParser)
    register_all(sub, "theograph.cli", "cmd_")
    return parser


# ----------------------------------------------------------------------------------- main
def _fail(args, code: int, message: str, extra: dict | None = None) -> int:
    sys.stderr.write(f"theograph: error: {message}\n")
    if getattr(args, "json", False):
        emit_json({"ok": False, "exit_code": code, "error": message, **(extra or {})})
    return code


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a usage error (2, message already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_OK
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        sys.stderr.write("theograph: error: choose a command\n")
        return EXIT_USER
    from theograph.errors import ConvergenceError, ObservabilityError, TheographError

    try:
        code = func(args)
        return EXIT_OK if code is None else int(code)
    except ObservabilityError as exc:
        extra = {}
        if getattr(exc, "report", None) is not None:
            extra["findings"] = [f.message for f in exc.report.findings]
        return _fail(args, EXIT_UNSOLVED, str(exc), extra)
    except ConvergenceError as exc:
        return _fail(args, EXIT_UNSOLVED, str(exc))
    except TheographError as exc:
        return _fail(args, EXIT_USER, " ".join(str(exc).split("\n")))
    except KeyboardInterrupt:
        sys.stderr.write("theograph: interrupted\n")
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else EXIT_OK
    except Exception as exc:
        traceback.print_exc()
        return _fail(args, EXIT_INTERNAL, f"internal error (a bug; please report it): {type(exc).__name__}: {exc}")
