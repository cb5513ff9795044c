"""The command line's conventions for argparse, shared by ``theograph`` (:mod:`theograph.cli`) and the
modules run as ``python -m theograph...``: exit codes, the one-line error format, help formatting, the
output options and the next steps printed as commands a shell runs as printed."""

from __future__ import annotations

import argparse
import sys

from theograph.progress import Progress

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USER = 2
EXIT_UNSOLVED = 3


def command(*words) -> str:
    """A command line of ``words`` that a shell runs as printed (paths with spaces quoted), for the next steps
    commands print."""
    import shlex

    return " ".join(shlex.quote(str(w)) for w in words)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the project's one-line error format (exit code 2)."""

    def error(self, message):
        sys.stderr.write(f"theograph: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_USER)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and epilogs (examples) as written."""


def add_output_options(parser: argparse.ArgumentParser, json_output: bool = True) -> None:
    """``--json`` (a JSON summary on stdout instead of text) and ``-q/--quiet`` (no progress on stderr)."""
    if json_output:
        parser.add_argument("--json", action="store_true",
                            help="print a JSON summary on stdout instead of text (for scripts)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress messages on stderr")


def progress_for(args) -> Progress:
    return Progress(quiet=getattr(args, "quiet", False))
