"""The command line starts without the heavy packages: building the parser (``theograph --help``) imports
neither numpy nor gtsam, OpenCV, rerun, pyproj or scipy, describing the kinds (``theograph kinds``) none but
numpy, and adjusting a local network (``theograph gama``) only numpy and gtsam (no OpenCV, rerun, pyproj,
scipy or the report).  Each check runs in a fresh interpreter, since this one has imported
everything already."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("gtsam", "cv2", "rerun", "pyproj", "scipy")


def _modules_after(code: str) -> set[str]:
    """Every module a fresh interpreter has imported after ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return set(json.loads(out.strip().splitlines()[-1]))


def _imported_after(code: str) -> set[str]:
    """The top-level packages of HEAVY and numpy that a fresh interpreter has imported after ``code``."""
    return {m.split(".")[0] for m in _modules_after(code)} & set(HEAVY + ("numpy",))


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


def test_adjusting_a_local_network_imports_only_numpy_and_gtsam(tmp_path):
    from theograph.bench.startup import network_text

    network = tmp_path / "network.gkf"
    network.write_text(network_text())
    code = ("import contextlib, io\n"
            "from theograph.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
            f"    assert main(['gama', {str(network)!r}]) == 0\n"
            "assert 'P47' in out.getvalue()")
    modules = _modules_after(code)
    assert {"numpy", "gtsam"} <= {m.split(".")[0] for m in modules}  # it did adjust
    assert {m.split(".")[0] for m in modules} & set(HEAVY) == {"gtsam"}
    assert not [m for m in modules if m.startswith(("theograph.report", "theograph.viz"))]


def test_the_probe_sees_heavy_imports():
    # the checks above must be able to fail: the graph brings gtsam, the targets' fits scipy
    assert {"gtsam"} <= _imported_after("import theograph.graph")
    assert {"scipy"} <= _imported_after("import theograph.targets.pole")


@pytest.mark.parametrize("given, expected", [(None, "1"), ("2", "2")])
def test_the_command_line_runs_blas_on_one_thread_unless_told(given, expected):
    """The CLI sets OPENBLAS_NUM_THREADS before numpy is imported (a user's own setting wins): numpy then
    reports that many BLAS threads."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    code = ("import theograph.cli, numpy\n"
            "from threadpoolctl import threadpool_info\n"
            "print([i['num_threads'] for i in threadpool_info() if i['internal_api'] == 'openblas'])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.split() == [f"[{expected}]"]
