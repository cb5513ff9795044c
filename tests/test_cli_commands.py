"""The command line: discovery, --help, --json output, exit codes 0 / 1 / 2 / 3, one-line user errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from theograph.cli import main
from theograph.results import read_result

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "survey", "--out", str(d), "-q"]) == 0
    return d


def _edit(src: Path, dst: Path, old: str, new: str) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for f in src.iterdir():
        if f.is_file():
            (dst / f.name).write_text(f.read_text())
    text = (dst / "project.toml").read_text()
    assert old in text
    (dst / "project.toml").write_text(text.replace(old, new, 1))
    return dst / "project.toml"


def test_help_lists_the_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for cmd in ("demo", "simulate", "calibrate", "experiment"):
        assert cmd in out
    assert out.index("demo") < out.index("simulate") < out.index("calibrate")
    for cmd in ("demo", "simulate", "calibrate", "experiment"):
        assert main([cmd, "--help"]) == 0
        assert "usage: theograph " + cmd in capsys.readouterr().out


def test_usage_errors_are_one_line_and_exit_2(capsys):
    assert main([]) == 2
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("theograph: error: argument COMMAND: invalid choice: 'no-such-command'")
    assert main(["calibrate"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("theograph: error: the following arguments are required: project")
    assert main(["experiment"]) == 2
    assert "theograph: error:" in capsys.readouterr().err


def test_simulate_list_and_json(tmp_path, capsys):
    assert main(["simulate", "--list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert {"demo", "survey"} <= set(listing["scenarios"])
    assert main(["simulate", "survey", "--out", str(tmp_path), "--seed", "5", "--json", "-q"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["ok"] and out["seed"] == 5 and out["counts"]["sightings"] == 40
    assert all(Path(f).is_file() for f in out["files"])
    assert cap.err == ""  # --quiet: no progress
    assert main(["simulate", "nosuch", "--out", str(tmp_path)]) == 2
    assert "no shipped scenario 'nosuch'" in capsys.readouterr().err


def test_simulate_refuses_to_overwrite_a_real_project(tmp_path, capsys):
    (tmp_path / "project.toml").write_text('schema = "theograph.project/1"\n')
    assert main(["simulate", "survey", "--out", str(tmp_path)]) == 2
    assert "was not written by 'theograph simulate'" in capsys.readouterr().err
    assert (tmp_path / "project.toml").read_text() == 'schema = "theograph.project/1"\n'


def test_calibrate_json(simulated, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["calibrate", str(simulated / "project.toml"), "--out", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert s["ok"] and s["converged"] and s["observability"]["ok"]
    assert s["estimates"]["TS1.collimation"]["unit"] == "rad" and s["estimates"]["TS1.collimation"]["sigma"] > 0
    assert set(s["points"]) >= {"N1", "N2", "N3", "N4"}
    data = read_result(s["result"])
    assert data["stations"]["TS1"]["parameters"]["x"]["sigma"] > 0
    assert {Path(t).name for t in s["tables"]} == {"estimates.csv", "points.csv", "residuals.csv"}
    assert "iteration" in cap.err  # progress on stderr
    assert s["replaced"] == []


def test_calibrate_again_says_what_it_replaced(simulated, tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["calibrate", str(simulated / "project.toml"), "--out", str(out), "-q"]) == 0
    assert "replaced" not in capsys.readouterr().out
    (out / "notes.txt").write_text("mine\n")
    assert main(["calibrate", str(simulated / "project.toml"), "--out", str(out), "-q"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith(("result:", "table:"))]
    assert len(lines) == 4 and all(ln.endswith("(replaced the earlier one)") for ln in lines), lines
    assert (out / "notes.txt").read_text() == "mine\n"  # what calibrate did not write is left alone


def test_calibrate_text_shows_units_and_observability(simulated, tmp_path, capsys):
    assert main(["calibrate", str(simulated / "project.toml"), "--out", str(tmp_path), "-q"]) == 0
    out = capsys.readouterr().out
    assert "Station TS1" in out and " mm " in out and "deg" in out and '"' in out
    assert "determined by the data" in out
    assert main(["calibrate", str(simulated / "project.toml"), "--check"]) == 0
    assert "valid" in capsys.readouterr().out


def test_calibrate_prints_the_robust_scale_and_warns_when_many_are_downweighted(simulated, tmp_path, capsys):
    proj = _edit(simulated, tmp_path / "rob", 'type = "sighting"', 'type = "sighting"\nrobust = "tukey"')
    assert main(["calibrate", str(proj), "--out", str(tmp_path / "r1"), "-q"]) == 0
    out = capsys.readouterr().out
    assert "Robust estimation:" in out and "estimated from the residuals" in out and "WARNING" not in out
    # 6 of the 40 sightings 30" off in Hz (sigma 1"): 15 % down-weighted, more than blunders usually are
    rows = (proj.parent / "sightings.csv").read_text().splitlines()
    data = [i for i, r in enumerate(rows) if r.startswith("TS")]
    for i in data[1:40:7]:
        cells = rows[i].split(",")
        cells[2] = repr(float(cells[2]) + 30.0 / 3600.0)
        rows[i] = ",".join(cells)
    (proj.parent / "sightings.csv").write_text("\n".join(rows) + "\n")
    assert main(["calibrate", str(proj), "--out", str(tmp_path / "r2"), "--json", "-q"]) == 0
    s = json.loads(capsys.readouterr().out)
    (g,) = s["robust"]
    assert g["group"] == "sighting" and g["scaling"] == "estimated" and g["n_observations"] == len(data)
    assert g["n_downweighted"] >= 6 and s["warnings"] == [g["warning"]] and "down-weighted" in g["warning"]
    assert read_result(s["result"])["robust"][0]["warning"] == g["warning"]
    assert main(["calibrate", str(proj), "--out", str(tmp_path / "r3"), "-q"]) == 0
    assert f"WARNING: {g['warning']}" in capsys.readouterr().out


def test_invalid_project_exits_2_with_file_line_field(simulated, tmp_path, capsys):
    bad = _edit(simulated, tmp_path / "bad", 'free = ["x", "y", "z", "orientation"',
                'free = ["x", "y", "z", "orientatoin"')
    assert main(["calibrate", str(bad), "--json", "-q"]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in cap.err
    assert err[0].startswith(f"theograph: error: {bad}, line ")
    assert "field 'stations.TS1.free'" in err[0] and "did you mean 'orientation'" in err[0]
    s = json.loads(cap.out)
    assert s == {"ok": False, "exit_code": 2, "error": err[0][len("theograph: error: "):]}
    assert not (tmp_path / "bad" / "results").exists()  # nothing solved or written


def test_a_mount_parameter_of_a_station_without_camera_is_refused(simulated, tmp_path, capsys):
    # A total station has no camera, so it has no mount: naming a mount parameter is a mistake in the file.
    d = tmp_path / "nocam"
    proj = _edit(simulated, d, 'free = ["x", "y", "z", "orientation", "index_error", "trunnion_tilt", "collimation"]',
                 'free = ["x", "y", "z", "orientation", "index_error", "trunnion_tilt", "collimation", "mount_yaw"]')
    assert main(["calibrate", str(proj), "--json", "-q"]) == 2
    s = json.loads(capsys.readouterr().out)
    assert "'mount_yaw' is a camera mount parameter, but station 'TS1' names no camera" in s["error"]


def test_unobservable_exits_3(tmp_path, capsys):
    # Camera images alone cannot tell the index error from the camera's mount pitch.
    sim = tmp_path / "sim"
    assert main(["simulate", "demo", "--out", str(sim), "-q"]) == 0
    capsys.readouterr()
    src = sim
    free = 'free = ["x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll"]'
    proj = _edit(src, tmp_path / "unobs", free, free.replace('"orientation"', '"orientation", "index_error"'))
    assert main(["calibrate", str(proj), "--json", "-q"]) == 3
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert s["ok"] is False and s["exit_code"] == 3
    assert any("S1.index_error" in f and "S1/C1.mount_pitch" in f for f in s["findings"])
    assert "theograph: error: The data cannot determine" in cap.err
    # held at its start, with the finding reported, the same project solves (exit 0)
    assert main(["calibrate", str(proj), "--hold-undetermined", "--json", "-q"]) == 0
    assert any("index_error" in f for f in json.loads(capsys.readouterr().out)["observability"]["findings"])


def test_not_converged_exits_3_and_keeps_the_iterate(simulated, tmp_path, capsys):
    proj = _edit(simulated, tmp_path / "nc", "[control]", "[solver]\nmax_iterations = 1\n\n[control]")
    assert main(["calibrate", str(proj), "--json", "-q"]) == 3
    s = json.loads(capsys.readouterr().out)
    assert s["converged"] is False and Path(s["result"]).is_file()


def test_internal_error_exits_1_with_traceback(simulated, monkeypatch, capsys):
    import theograph.project.run as run

    def broken(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(run, "solve_project", broken)
    assert main(["calibrate", str(simulated / "project.toml"), "-q"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "theograph: error: internal error" in err and "boom" in err


def test_python_m_entry_point(simulated, tmp_path):
    bad = _edit(simulated, tmp_path / "bad", "[control]", "[controll]")
    proc = subprocess.run([sys.executable, "-m", "theograph.cli", "calibrate", str(bad)], capture_output=True,
                          text=True, cwd=REPO, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("theograph: error: ")
    assert "did you mean 'control'" in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stdout == ""
