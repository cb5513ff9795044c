"""``theograph view`` on the demo's result files, its errors, and the core running without rerun."""

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from theograph.viz import read_recording
from theograph.viz.geometry import confidence_scale

from theograph.cli import main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    from theograph.cli.demo import run_demo

    out = tmp_path_factory.mktemp("demo")
    run_demo(out, extras=False)
    return out


def _csv_rows(path):
    return [ln for ln in path.read_text().splitlines()[2:] if ln.strip()]  # comment and header lines


def test_view_draws_calibration_and_intersection(demo, capsys):
    rrd = demo / "view.rrd"
    code = main(["view", str(demo / "calibration.json"), "--intersection", str(demo / "intersection.json"),
                 "--rrd", str(rrd), "--json", "-q", "--max-images", "50"])
    info = json.loads(capsys.readouterr().out)
    assert code == 0 and info["ok"] and info["rrd"] == str(rrd)
    cal = json.loads((demo / "calibration.json").read_text())
    ix = json.loads((demo / "intersection.json").read_text())
    n_obs = len(_csv_rows(demo / "project" / "images.csv")) + len(_csv_rows(demo / "project" / "targets.csv"))
    assert info["observations"] == n_obs and info["stations"] == len(cal["stations"]) == 3
    assert info["frusta"] == 50 and info["notes"] == []
    rec = read_recording(rrd)
    assert sorted(e for e in rec.entities("/world/stations/") if e.count("/") == 3) == \
        [f"/world/stations/{s}" for s in sorted(cal["stations"])]
    assert len([e for e in rec.entities("/world/images/") if e.count("/") == 4]) == 50
    assert len(rec.values("/sensor/C1/observed", "Points2D:positions")) + \
        len(rec.values("/sensor/C2/observed", "Points2D:positions")) + \
        len(rec.values("/sensor/C3/observed", "Points2D:positions")) == n_obs
    # the intersected targets and their 95 % ellipsoids, from the intersection's covariances
    names = list(rec.values("/world/points/target/ellipsoids", "Ellipsoids3D:labels"))
    assert sorted(names) == sorted(ix["points"])
    half = rec.values("/world/points/target/ellipsoids", "Ellipsoids3D:half_sizes")
    for n, h in zip(names, half):
        ev = np.linalg.eigvalsh(np.array(ix["points"][n]["cov_m2"]))
        assert np.allclose(np.sort(h), confidence_scale(0.95) * np.sqrt(ev), rtol=1e-4)
    # control points under a surveyed prior: drawn as control, with the surveyed -> adjusted shift
    ctrl = [n for n, p in cal["points"].items() if p.get("kind") == "control"]
    assert len(rec.values("/world/points/control", "Points3D:positions")) == len(ctrl)
    # both solves' convergence, image size from the project (not assumed)
    assert rec.series("/convergence/calibration/cost")[-1] == pytest.approx(cal["statistics"]["cost"], rel=1e-12)
    assert rec.series("/convergence/intersection/cost")[-1] == pytest.approx(ix["statistics"]["cost"], rel=1e-12)
    w, h = cal["project"]["cameras"]["C1"]["width_px"], cal["project"]["cameras"]["C1"]["height_px"]
    assert rec.rows("/sensor/C1/frame", "LineStrips2D:labels")[-1] == [f"C1: {w} x {h} px"]


def test_view_default_output_and_text(demo, capsys):
    code = main(["view", str(demo / "intersection.json"), "-q", "--confidence", "0.99", "--ellipsoid-scale", "10"])
    out = capsys.readouterr().out
    assert code == 0
    assert (demo / "intersection.rrd").is_file()
    assert "recording: " in out and "99 %" in out and f"k = {confidence_scale(0.99):.3f}" in out
    rec = read_recording(demo / "intersection.rrd")
    assert rec.entities("/world/images")  # observations found through the result's project file
    ix = json.loads((demo / "intersection.json").read_text())
    names = list(rec.values("/world/points/target/ellipsoids", "Ellipsoids3D:labels"))
    half = rec.values("/world/points/target/ellipsoids", "Ellipsoids3D:half_sizes")
    ev = np.linalg.eigvalsh(np.array(ix["points"][names[0]]["cov_m2"]))
    assert np.allclose(np.sort(half[0]), 10 * confidence_scale(0.99) * np.sqrt(ev), rtol=1e-4)
    assert "magnified x 10." in rec.rows("/summary", "TextDocument:text")[-1][0]


@pytest.mark.parametrize("argv, message", [
    (["--confidence", "1.2"], "--confidence must lie strictly between 0 and 1"),
    (["--rrd", "out.txt"], "--rrd must name a .rrd file"),
    (["--residual-scale", "0"], "--residual-scale must be positive"),
    (["--ellipsoid-scale", "-1"], "--ellipsoid-scale must be positive"),
])
def test_view_rejects_bad_options(demo, capsys, argv, message):
    assert main(["view", str(demo / "calibration.json"), *argv]) == 2
    assert message in capsys.readouterr().err


def test_view_reports_a_missing_or_wrong_file(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nothing.json")]) == 2
    assert "file not found" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "something/1"}')
    assert main(["view", str(bad)]) == 2
    assert "expected a result file (schema 'theograph.result/2')" in capsys.readouterr().err


BLOCK_RERUN = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError("No module named 'rerun' (blocked by the test)")
sys.meta_path.insert(0, Block())
"""


def test_core_and_cli_run_without_rerun(demo):
    code = BLOCK_RERUN + f"""
import theograph, theograph.graph, theograph.solver, theograph.results, theograph.model, theograph.cli.demo
import theograph.simulate.single_station, theograph.project
import theograph.viz, theograph.viz.scene, theograph.viz.geometry   # numpy-only parts
scene = theograph.viz.scene.scene_from({str(demo / 'calibration.json')!r})
assert len(scene.images) > 0
from theograph.cli import build_parser, main
build_parser()
assert "rerun" not in sys.modules, "something imported rerun"
try:
    import theograph.viz.recording
    raise SystemExit("theograph.viz.recording imported without rerun")
except ImportError:
    pass
sys.exit(main(["view", {str(demo / 'calibration.json')!r}, "--rrd", {str(demo / 'never.rrd')!r}]))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "theograph view needs the rerun-sdk package" in p.stderr
    assert not (demo / "never.rrd").exists()


def test_no_core_module_imports_viz_or_rerun_at_import_time():
    """Only the command line (inside its functions) and the demo (lazily) may import theograph.viz."""
    offenders = []
    for path in sorted((ROOT / "theograph").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:  # module level only: imports inside functions are lazy
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                if n == "rerun" or n.startswith(("rerun.", "theograph.viz")):
                    offenders.append(f"{path.relative_to(ROOT)}: {n}")
    assert offenders == []


def test_view_counts_the_flagged_rows_as_calibrate_does(demo, tmp_path, capsys):
    """One rule (theograph.results.w_test_flags): view's count is calibrate's, for the demo's own result and
    for calibrate's result of the demo's project."""
    assert main(["calibrate", str(demo / "project" / "project.toml"), "--out", str(tmp_path / "cal"), "-q"]) == 0
    capsys.readouterr()
    counted = json.loads((tmp_path / "cal" / "calibration.json").read_text())["tests"]["flagged"]
    assert counted > 0
    for result in (demo / "calibration.json", tmp_path / "cal" / "calibration.json"):
        assert main(["view", str(result), "--rrd", str(tmp_path / "v.rrd"), "--json", "-q"]) == 0
        assert json.loads(capsys.readouterr().out)["flagged"] == counted, result


def test_view_counts_a_blunder_in_a_direction_as_calibrate_does(tmp_path, capsys):
    import shutil

    from theograph.units import deg_from_rad, rad_from_arcsec

    project = tmp_path / "joint"
    shutil.copytree(ROOT / "theograph" / "data" / "joint", project)
    lines = (project / "directions.csv").read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("S1,CP3,"))
    f = lines[at].split(",")
    f[3] = repr(float(f[3]) + float(deg_from_rad(rad_from_arcsec(30.0))))  # 30" where the sigma is 1"
    lines[at] = ",".join(f)
    (project / "directions.csv").write_text("\n".join(lines) + "\n")
    assert main(["calibrate", str(project / "project.toml"), "--out", str(tmp_path / "cal"), "-q"]) == 0
    capsys.readouterr()
    data = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    assert data["tests"]["largest_w"][0]["family"] == "directions"
    assert main(["view", str(tmp_path / "cal" / "calibration.json"), "--rrd", str(tmp_path / "v.rrd"), "--json",
                 "-q"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["flagged"] == data["tests"]["flagged"] >= 1
    assert info["flagged_observations"] >= 1
