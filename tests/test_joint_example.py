"""The joint example (theograph/data/joint): its files are what the generator writes, ``theograph calibrate``
solves it within its sigmas of the truth, and the report, the recording and docs/joint.md show every kind."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from scripts import EXAMPLES, ROOT, load_script

from theograph.cli import main
from theograph.simulate.joint import make_joint

JOINT = ROOT / "theograph" / "data" / "joint"
FIELD_KINDS = {"image", "sighting", "slope-distance", "direction", "zenith-angle", "gnss-vector", "parameter-prior"}


def _numbers_close(a, b, path=""):
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            if k not in ("created", "version", "seconds", "timings"):
                _numbers_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _numbers_close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), (path, a, b)
    else:
        assert a == b, (path, a, b)


def test_the_shipped_files_are_the_generator_output(tmp_path):
    make_joint(tmp_path)
    shipped = sorted(p.relative_to(JOINT) for p in JOINT.rglob("*") if p.is_file())
    assert shipped == sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    for rel in shipped:
        if rel.suffix == ".json":
            _numbers_close(json.loads((JOINT / rel).read_text()), json.loads((tmp_path / rel).read_text()), str(rel))
        else:
            assert (JOINT / rel).read_text() == (tmp_path / rel).read_text(), rel


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("joint")
    code = main(["calibrate", str(JOINT / "project.toml"), "--out", str(out), "--truth", str(JOINT / "truth.json"),
                 "--json", "-q"])
    assert code == 0
    return out


def test_calibrate_solves_every_kind_within_its_sigmas(calibrated, capsys):
    data = json.loads((calibrated / "calibration.json").read_text())
    assert {r["kind"] for r in data["residuals"] if r.get("kind")} == FIELD_KINDS
    assert main(["calibrate", str(JOINT / "project.toml"), "--out", str(calibrated), "--truth",
                 str(JOINT / "truth.json"), "--json", "-q"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert len(summary["truth"]["errors"]) == 66
    assert summary["truth"]["max_ratio"] < 3.5
    # the observation tests and the strong correlations are in the result file and in the text output
    assert data["tests"]["critical_w"] == pytest.approx(3.29, abs=0.01) and data["tests"]["largest_w"]
    images = next(r for r in data["residuals"] if r["family"] == "images")
    assert len(images["w_test"]) == len(images["labels"]) and len(images["redundancy"][0]) == 2
    pairs = {frozenset((c["a"], c["b"])) for c in data["correlations"]}
    assert frozenset(("S1/C1.mount_yaw", "C1.cx_px")) in pairs  # a principal point and a rotation look alike
    assert main(["calibrate", str(JOINT / "project.toml"), "--out", str(calibrated), "-q"]) == 0
    text = capsys.readouterr().out
    assert "w-tests (alpha 0.001, critical 3.29)" in text and "Strongly correlated parameters" in text


def test_report_and_recording_show_every_kind(calibrated, capsys):
    from theograph.viz import read_recording

    assert main(["report", str(calibrated / "calibration.json"), "--out", str(calibrated), "-q"]) == 0
    html = (calibrated / "calibration.html").read_text()
    for kind in FIELD_KINDS:
        assert f">{kind}<" in html, kind
    rrd = calibrated / "joint.rrd"
    assert main(["view", str(calibrated / "calibration.json"), "--rrd", str(rrd), "-q"]) == 0
    rec = read_recording(rrd)
    for entity in ("images", "sightings", "distances", "directions", "zenith_angles", "station_distance", "gnss"):
        assert f"/world/rays/S1/{entity}" in rec.data, entity
    text = rec.values("/summary", "TextDocument:text")[-1]
    for kind in FIELD_KINDS:
        assert f"| {kind} |" in text, kind


def test_docs_show_what_each_kind_adds():
    table = load_script(EXAMPLES / "joint_contributions.py").table()
    assert table in (ROOT / "docs" / "joint.md").read_text(), "docs/joint.md: rerun examples/joint_contributions.py"
    assert Path(JOINT / "project.toml").is_file()
