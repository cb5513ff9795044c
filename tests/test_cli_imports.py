"""The command line starts without the heavy packages: building the parser (``theograph --help``) imports
neither numpy nor gtsam, OpenCV, rerun, pyproj or scipy, and describing the kinds (``theograph kinds``)
none but numpy.  Each check runs in a fresh interpreter, since this one has imported everything already."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("gtsam", "cv2", "rerun", "pyproj", "scipy")


def _imported_after(code: str) -> set[str]:
    """The top-level packages of HEAVY and numpy that a fresh interpreter has imported after ``code``."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY + ('numpy',))!r})))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


def test_building_the_parser_imports_no_heavy_package():
    code = ("from theograph.cli import build_parser\n"
            "p = build_parser()\n"
            "p.format_help()\n"
            "for a in p._subparsers._group_actions[0].choices.values():\n"  # every command's --help text
            "    a.format_help()")
    assert _imported_after(code) == set()


@pytest.mark.parametrize("experiment", ["quasi-concentric", "collimator", "two-pole"])
def test_an_experiments_help_imports_no_heavy_package(experiment):
    code = ("import contextlib, io\n"
            "from theograph.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    assert main(['experiment', {experiment!r}, '--help']) == 0")
    assert _imported_after(code) == set()


def test_describing_the_kinds_imports_only_numpy():
    code = ("import contextlib, io\n"
            "from theograph.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
            "    assert main(['kinds']) == 0\n"
            "assert 'gnss-vector' in out.getvalue()")
    assert _imported_after(code) <= {"numpy"}


def test_the_probe_sees_heavy_imports():
    # the check above must be able to fail: importing the graph brings gtsam and scipy
    assert {"gtsam", "scipy"} <= _imported_after("import theograph.graph")
