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


def _tree(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) by relative path, with its content."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_demo_refuses_a_folder_that_holds_something_else(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine\n")
    (tmp_path / "calibration.json").write_text("{}\n")  # a name the demo writes: not a demo's output
    before = _tree(tmp_path)
    assert main(["demo", "--out", str(tmp_path), "-q", "--no-extras"]) == 2
    err = capsys.readouterr().err
    assert f"--out {tmp_path} is not empty and holds no earlier demo output (it has calibration.json, notes.txt)" \
        in err and "--overwrite replaces its calibration.json and keeps the rest" in err
    assert "Traceback" not in err and _tree(tmp_path) == before  # nothing written
    # --overwrite (the option of 'theograph acquire'): the demo's names replaced, the rest kept
    assert main(["demo", "--out", str(tmp_path), "--overwrite", "--no-extras", "--json", "-q"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert (tmp_path / "notes.txt").read_text() == "mine\n" and s["replaced"] == [str(tmp_path / "calibration.json")]
    assert json.loads((tmp_path / "calibration.json").read_text())["schema"] == "theograph.result/2"


def test_demo_replaces_its_own_earlier_output_and_says_so(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "-q", "--no-extras"]) == 0
    (tmp_path / "calibration.rrd").write_bytes(b"from theograph view\n")  # beside the demo's files: kept
    capsys.readouterr()
    assert main(["demo", "--out", str(tmp_path), "--no-extras", "--seed", "7"]) == 0
    cap = capsys.readouterr()
    assert f"replacing the earlier demo output in {tmp_path}: project, calibration.json" in cap.err
    assert "(replaced 13 file(s) of the earlier run: calibration.json" in cap.out
    assert (tmp_path / "calibration.rrd").read_bytes() == b"from theograph view\n"
    assert json.loads((tmp_path / "project" / "truth.json").read_text())["seed"] == 7
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging or backup left


def test_demo_writes_only_its_outputs_and_all_or_nothing(tmp_path, capsys, monkeypatch):
    import theograph.cli.demo as demo

    assert main(["demo", "--out", str(tmp_path / "a"), "--json", "-q"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert {Path(f).relative_to(tmp_path / "a").parts[0] for f in files} <= set(demo.OUTPUTS)
    assert {p.name for p in (tmp_path / "a").iterdir()} <= set(demo.OUTPUTS)
    before = _tree(tmp_path / "a")

    def broken(*args, **kwargs):  # the intersection fails after the project and calibration are written
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(demo, "intersect", broken)
    with pytest.raises(OSError):
        demo.run_demo(tmp_path / "a", seed=5, extras=False)
    assert _tree(tmp_path / "a") == before  # the earlier run as it was, nothing of the new one, no backup
    with pytest.raises(OSError):
        demo.run_demo(tmp_path / "new", extras=False)
    assert not (tmp_path / "new").exists()


def test_demo_prints_next_steps_that_work_as_printed(tmp_path, capsys, monkeypatch):
    """The 'next:' lines name the reports as file:// addresses, the recording with the viewer's command, and a
    calibrate command that runs as printed (shell quoting for a folder with a space)."""
    import os
    import shlex
    import shutil
    import sys
    from urllib.parse import unquote, urlparse

    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--out", "demo out", "-q"]) == 0
    out = capsys.readouterr().out.splitlines()
    start = next(k for k, line in enumerate(out) if line.startswith("next: "))
    steps = [out[start][len("next: "):]] + [line.strip() for line in out[start + 1:] if line.startswith("      ")]
    assert steps[0].startswith("open in a browser: file://")
    pages = [Path(unquote(urlparse(u).path)) for u in steps[0].split(": ", 1)[1].split()]
    assert [p.name for p in pages] == ["calibration.html", "intersection.html"] and all(p.is_file() for p in pages)
    viewer = shlex.split(steps[1], comments=True)
    assert viewer[0] == "rerun" and len(viewer) == 2 and Path(viewer[1]).is_file() and viewer[1].endswith(".rrd")
    bin_dir = os.path.dirname(sys.executable)
    assert shutil.which("rerun", path=os.pathsep.join([bin_dir, os.environ.get("PATH", "")])) is not None
    command = shlex.split(steps[2], comments=True)
    assert command[:2] == ["theograph", "calibrate"] and len(command) == 3
    assert main(command[1:] + ["--out", "cal out", "-q"]) == 0
    # calibrate's own next steps (report, view, intersect) quote the folder with a space as well
    out = capsys.readouterr().out.splitlines()
    start = next(k for k, line in enumerate(out) if line.startswith("next: "))
    steps = [shlex.split(out[start][len("next: "):])] + [shlex.split(line) for line in out[start + 1:]
                                                          if line.startswith("      ")]
    assert [s[1] for s in steps] == ["report", "view", "intersect"]
    assert all(Path(w).exists() for s in steps for w in s[2:] if "/" in w and not w.endswith("intersection"))
    assert main(steps[2][1:] + ["-q"]) == 0  # the intersection, as printed
