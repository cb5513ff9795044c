"""``theograph demo --out DIR`` runs end to end in well under a minute and reaches the truth."""

from __future__ import annotations

import csv
import json
import re
import time
from pathlib import Path

import pytest

from theograph.cli import main
from theograph.results import load_calibration, read_result


def test_demo_end_to_end(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["demo", "--out", str(tmp_path), "--json"]) == 0
    seconds = time.perf_counter() - t0
    assert seconds < 60
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert "calibrating every station" in cap.err and "intersecting the targets" in cap.err
    cal = s["calibration"]
    assert cal["converged"] and cal["observability_ok"] and 0.9 < cal["sigma0"] < 1.1
    assert len(cal["parameters"]) == 33 and cal["max_abs_error_over_sigma"] < 4.0
    ix = s["intersection"]
    assert ix["converged"] and len(ix["targets"]) == 8
    assert all(len(t["stations"]) >= 2 for t in ix["targets"].values())
    assert max(ix["rms_error_mm"]) < 15.0
    # the targets' sigmas with the calibration's uncertainty propagated, and the measurement-only ones
    assert ix["calibration_uncertainty"] == "propagate"
    for t in ix["targets"].values():
        assert all(p >= n > 0 for p, n in zip(t["sigma_mm"], t["sigma_measurement_mm"]))
    a = ix["agreement"]
    lo, hi = a["interval_95"]
    assert a["dof"] == 24 and a["agrees_with"] in ("both", "propagated", "measurement", "neither")
    assert (lo <= a["chi2_propagated"] <= hi) == (a["agrees_with"] in ("both", "propagated"))
    assert a["chi2_propagated"] <= a["chi2_measurement"]
    # the sigma without the calibration's uncertainty has one name: in this summary, intersection.json and
    # the report ("measurement", as in the result's sigma_measurement_m and the CSV's sigma_*_measurement_m)
    assert "neglected" not in json.dumps(s) and "rms_sigma_measurement_mm" in ix
    page = (tmp_path / "report" / "intersection.html").read_text(encoding="utf-8")
    assert "measurement only [mm]" in page and "neglected [mm]" not in page
    for f in s["files"]:
        assert Path(f).is_file(), f
    names = {Path(f).name for f in s["files"]}
    assert {"project.toml", "calibration.json", "intersection.json", "intersection.csv", "estimates.csv",
            "points.csv", "residuals.csv", "targets_points.csv", "calibration.html", "intersection.html"} <= names
    # the two report pages side by side, each titled with what it is
    for page, title in (("calibration", "Calibration of demo"), ("intersection", "Intersection of demo")):
        assert f"<title>{title}</title>" in (tmp_path / "report" / f"{page}.html").read_text(encoding="utf-8")
    # the calibration file is a calibration for a later job, with each station's camera
    c = load_calibration(tmp_path / "calibration.json")
    assert {s: c.station_cameras(s) for s in c.stations} == {"S1": ["C1"], "S2": ["C2"], "S3": ["C3"]}
    data = read_result(tmp_path / "intersection.json")
    assert data["project"]["role"] == "intersection" and set(data["points"]) == set(ix["targets"])
    assert data["intersection"]["calibration"]["uncertainty"] == "propagate"
    assert data["intersection"]["calibration"]["file"] == str(tmp_path / "calibration.json")  # not a placeholder
    for t in data["intersection"]["targets"]:
        assert [1000 * x for x in t["sigma_m"]] == pytest.approx(ix["targets"][t["name"]]["sigma_mm"], rel=1e-12)
    with open(tmp_path / "targets_points.csv", newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert len(rows) == 8 and all(116.39 < float(r["x_crs"]) < 116.392 for r in rows)


def test_demo_text_output_and_rerun(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "-q", "--no-extras"]) == 0
    assert main(["demo", "--out", str(tmp_path), "-q", "--no-extras"]) == 0  # a rerun overwrites its own files
    out = capsys.readouterr().out
    assert "2. Calibration of every station" in out and "3. Intersection of 8 targets" in out
    assert "S1.orientation" in out and "RMS error" in out and "Done in" in out
    assert "(measurement only)" in out and "neglected" not in out and "RMS sigma propagated" in out and "the errors agree with" in out
    # arcseconds in one form (theograph.units.angle_text): the mark right after the number, never '101 "'
    assert not re.search(r'\d\s+"', out)
    assert re.search(r'S1/C1.mount_pitch\s+-?\d+\.\d"\s+\d+(\.\d+)?"\s+[+-]\d+(\.\d+)?"', out)
