"""``theograph acquire`` against the simulated devices: the files it writes are project files, and the
simulated session calibrates back to the truth."""

import json
import math

import numpy as np
import pytest

from theograph.cli import main
from theograph.kinds import read_file
from theograph.project import load_project


def test_stream_session_with_images_calibrates(tmp_path, capsys):
    out = tmp_path / "s"
    code = main(["acquire", "--device", "stream", "--simulate", "--out", str(out), "--duration", "1.2",
                 "--exposure-period", "0.1", "--points-per-image", "5", "--json", "-q"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["ok"] and summary["counts"]["readings"] >= 100 and summary["counts"]["image_points"] >= 20
    for f in ("readings.csv", "exposures.csv", "images.csv", "session.json", "observations.toml",
              "project.toml", "control.csv", "truth.json"):
        assert (out / f).exists(), f
    obs = read_file("image", out / "images.csv")
    assert obs.reading_sigma_rad is not None and np.all(obs.reading_sigma_rad > 0)
    from theograph.project.run import solve_project

    solved = solve_project(load_project(out / "project.toml"))
    r = solved.result
    truth_file = json.loads((out / "truth.json").read_text())
    truth = {**truth_file["stations"]["S1"]["parameters"], **truth_file["mounts"]["S1/C1"]["parameters"]}
    assert r.converged
    # the project's image rows carry each point's reading sigma independently (see docs/acquisition.md);
    # the errors are checked against physical bounds, not the (optimistic) sigmas
    assert abs(r.estimate("S1.orientation") - truth["orientation"]) < math.radians(5 / 3600)
    assert abs(r.estimate("S1/C1.mount_pitch") - truth["mount_pitch"]) < math.radians(5 / 3600)
    cam = json.loads((out / "truth.json").read_text())["cameras"]["C1"]["parameters"]
    assert abs(r.estimate("C1.focal_px") - cam["focal_px"]) < 0.1


def test_geocom_session_with_sightings_in_both_faces(tmp_path, capsys):
    out = tmp_path / "g"
    code = main(["acquire", "--device", "geocom", "--simulate", "--out", str(out), "--count", "20",
                 "--exposure-period", "0", "--sight", "CP13", "CP23", "--faces", "left", "right", "-q"])
    assert code == 0
    assert "20 readings" in capsys.readouterr().out
    sg = read_file("sighting", out / "sightings.csv")
    assert sg.point == ["CP13", "CP23", "CP13", "CP23"] and sg.face == ["left", "left", "right", "right"]
    truth = json.loads((out / "truth.json").read_text())
    st = np.array(list(truth["stations"]["S1"]["parameters"].values()))
    # the simulated observer aimed through the driver: the sightings hit the points to ~1 arcsec
    from theograph.model import sight

    pts = np.array([truth["points"][p]["xyz_m"] for p in sg.point])
    off = sight(np.tile(st, (4, 1)), sg.a_rad, sg.e_rad, pts, jacobians=False).offset
    assert np.all(np.abs(off) < math.radians(6 / 3600))
    pr = load_project(out / "project.toml")
    assert [o.kind for o in pr.observations] == ["sighting"]


@pytest.mark.parametrize("argv, message", [
    (["--device", "ptu"], "--port URL"),
    (["--device", "stream", "--simulate", "--sight", "CP01"], "stream"),
    (["--device", "ptu", "--simulate", "--sight", "CP01", "--faces", "right"], "theodolite"),
    (["--device", "pelco-d", "--simulate", "--sight", "NOPE"], "NOPE"),
    (["--device", "ptu", "--simulate", "--duration", "-1"], "--duration"),
    (["--device", "ptu", "--simulate", "--max-gap", "0"], "--max-gap"),
])
def test_user_errors_exit_2_with_one_line(tmp_path, capsys, argv, message):
    code = main(["acquire", "--out", str(tmp_path / "x")] + argv)
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("theograph: error:") and message in err and "Traceback" not in err


def test_refuses_to_overwrite_a_session(tmp_path, capsys):
    (tmp_path / "readings.csv").write_text("t_s,a_deg,e_deg\n")
    assert main(["acquire", "--device", "ptu", "--simulate", "--out", str(tmp_path), "--count", "3"]) == 2
    assert "--overwrite" in capsys.readouterr().err


def test_a_device_that_goes_away_and_comes_back_is_reported(tmp_path, capsys, monkeypatch):
    from theograph.cli import cmd_acquire

    down_s = 0.6
    made = {}
    simulated_device, driver = cmd_acquire._simulated_device, cmd_acquire._driver

    def capture_sim(*a, **kw):
        made["sim"], pose = simulated_device(*a, **kw)
        return made["sim"], pose

    class UnplugsAtTheFifthRead:
        def __init__(self, inner):
            self.inner, self.k = inner, 0

        def read(self):
            self.k += 1
            if self.k == 5:
                made["sim"].unplug(down_s)
            return self.inner.read()

        def __getattr__(self, name):
            return getattr(self.inner, name)

    monkeypatch.setattr(cmd_acquire, "_simulated_device", capture_sim)
    monkeypatch.setattr(cmd_acquire, "_driver", lambda *a, **kw: UnplugsAtTheFifthRead(driver(*a, **kw)))
    out = tmp_path / "s"
    assert main(["acquire", "--device", "ptu", "--simulate", "--out", str(out), "--count", "12",
                 "--exposure-period", "0", "--max-gap", "20"]) == 0
    assert "device gone 1 time(s)" in capsys.readouterr().out
    info = json.loads((out / "session.json").read_text())
    assert info["counts"]["readings"] == 12 and not info["stopped_early"]
    assert info["device_gone"]["times"] == 1 and info["device_gone"]["longest_s"] >= down_s
    (gap,) = [g for g in info["gaps"] if g["outage_s"] is not None]
    assert gap["outage_s"] == info["device_gone"]["longest_s"]


def _next_step(out: str) -> list[str]:
    import shlex

    line = next(x for x in out.splitlines() if x.startswith("next: "))
    argv = shlex.split(line[len("next: "):])
    assert argv[0] == "theograph"
    return argv[1:]


def test_the_printed_next_step_works_as_printed(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["acquire", "--device", "geocom", "--simulate", "--out", "tps", "--count", "30",
                 "--sight", "CP01", "CP02", "--faces", "left", "right", "-q"]) == 0
    assert main(_next_step(capsys.readouterr().out) + ["-q"]) == 0


def test_what_the_session_cannot_determine_is_held_in_the_project_and_said(tmp_path, capsys, monkeypatch):
    """A session of images alone cannot tell the index error from the camera's mount pitch (both tilt the
    line of sight alike): with both free in the scene's start, the project holds them and says so, and the
    printed calibrate solves it."""
    import theograph.simulate.camera_images as ci
    from theograph.model.parameters import Free

    make = ci.marker_wall_scene

    def scene(*a, **k):
        sc = make(*a, **k)
        sc.start_station.states["index_error"] = Free()
        return sc

    monkeypatch.setattr(ci, "marker_wall_scene", scene)
    monkeypatch.chdir(tmp_path)
    assert main(["acquire", "--device", "stream", "--simulate", "--out", "s", "--duration", "1.2",
                 "--points-per-image", "5"]) == 0
    cap = capsys.readouterr()
    assert "note: the session's data cannot determine S1.index_error, S1/C1.mount_pitch" in cap.err
    text = (tmp_path / "s" / "project.toml").read_text()
    assert "# Held at their starting values (the session's data cannot determine them): index_error, mount_pitch." \
        in text
    assert main(_next_step(cap.out) + ["-q"]) == 0


def test_the_help_examples_run_on_the_simulated_devices(tmp_path, capsys, monkeypatch):
    import re
    import shlex

    from theograph.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["acquire"]
    examples = [shlex.split(x.strip()) for x in sub.epilog.splitlines() if x.strip().startswith("theograph acquire")]
    assert len(examples) >= 3
    monkeypatch.chdir(tmp_path)
    for argv in examples:
        argv = " ".join(argv[1:])
        argv = re.sub(r"--port \S+", "--simulate", argv)
        argv = re.sub(r"--duration \S+", "--duration 0.5", argv)  # the same command, shorter
        assert main(shlex.split(argv) + ["-q", "--overwrite"]) == 0, argv
