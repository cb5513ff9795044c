"""Starting values computed from the observations: the resection of a station from its lines of sight, the
focal-length scan, the encoder senses, and the restart from another hypothesis after an implausible solve."""

from __future__ import annotations

import re

import numpy as np
import pytest

from theograph.cli import main
from theograph.errors import GeometryError, InputError
from theograph.model import station_angles, world_from_station
from theograph.model.parameters import STATION_INDEX
from theograph.project import load_project
from theograph.project.scenario import load_scenario, scenario_path, simulate
from theograph.rotations import exp_so3
from theograph.starting.bearings import central_resection


def test_station_angles_invert_world_from_station():
    rng = np.random.default_rng(3)
    for _ in range(50):
        st = np.zeros((1, 15))
        ang = (rng.uniform(0, 2 * np.pi), rng.uniform(-1.5, 1.5), rng.uniform(-np.pi, np.pi))
        for n, v in zip(("orientation", "tilt_x", "tilt_y"), ang):
            st[0, STATION_INDEX[n]] = v
        np.testing.assert_allclose(station_angles(world_from_station(st)[0]), ang, atol=1e-12)


def test_central_resection_recovers_a_pose_from_bearings_over_a_hemisphere():
    rng = np.random.default_rng(7)
    R, C = exp_so3(rng.normal(size=3)), rng.normal(size=3) * 5
    # points all around the sensor's +z hemisphere, each seen several times
    d = rng.normal(size=(9, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.3
    P = np.repeat(C + (d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(2, 20, (9, 1))) @ R.T, 4, axis=0)
    b = (P - C) @ R
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    r = central_resection(b, P)
    np.testing.assert_allclose(r.R_world_sensor, R, atol=1e-8)
    np.testing.assert_allclose(r.p_world_sensor, C, atol=1e-7)
    assert r.rms_rad < 1e-8
    noisy = b + rng.normal(0, 1e-4, b.shape)
    r = central_resection(noisy / np.linalg.norm(noisy, axis=1, keepdims=True), P)
    assert 0.5e-4 < r.rms_rad < 2e-4  # the noise per bearing is sqrt(2) * 1e-4 rad perpendicular to it
    with pytest.raises(GeometryError, match="distinct control point.*at least 4"):
        central_resection(b[:12], P[:12])


def _scenario(tmp_path, name, **edits):
    """A shipped scenario with its text edited (key -> new line, or None to drop the line), simulated."""
    text = scenario_path(name).read_text()
    for key, line in edits.items():
        pattern = rf"(?m)^{re.escape(key)}\s*=.*\n"
        text = re.sub(pattern, "" if line is None else line + "\n", text) if re.search(pattern, text) else \
            text.replace("[stations.HEAD]\n", f"[stations.HEAD]\n{line}\n")
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return simulate(load_scenario(path), tmp_path / "project")


def test_a_pan_tilt_head_is_calibrated_from_the_image_size_alone(tmp_path, capsys):
    sim = _scenario(tmp_path, "pan_tilt")
    text = sim.project.read_text()
    for key in ("focal_px", "x_m", "orientation_deg", "tilt_x_deg", "mount_pitch_deg", "azimuth_counts"):
        assert not re.search(rf"(?m)^{key} =", text), key
    out = tmp_path / "out"
    code = main(["calibrate", str(sim.project), "--out", str(out), "--truth", str(sim.directory / "truth.json")])
    assert code == 0
    err = capsys.readouterr().err
    assert 'azimuth_counts = "counterclockwise" (detected' in err
    assert "starting values: PTZ: focal_px:" in err
    import json

    data = json.loads((out / "calibration.json").read_text())
    assert data["statistics"]["sigma0"] < 1.3
    notes = {tuple(n["parameters"]): n["how"] for n in data["starting_values"]["notes"]}
    assert ("x", "y", "z", "orientation") in notes and ("tilt_x", "tilt_y") in notes
    from theograph.project.truth import read_truth, truth_errors

    errors = truth_errors(data, read_truth(sim.directory / "truth.json"))
    assert max(e.ratio for e in errors) < 3.5


@pytest.mark.parametrize("azimuth,elevation", [("clockwise", "up"), ("counterclockwise", "down"),
                                               ("clockwise", "down")])
def test_every_encoder_sense_is_detected(tmp_path, azimuth, elevation):
    from theograph.project.starting import starting_values

    sim = _scenario(tmp_path, "pan_tilt", azimuth_counts=f'azimuth_counts = "{azimuth}"',
                    elevation_counts=f'elevation_counts = "{elevation}"')
    starts = starting_values(load_project(sim.project))
    want = (1.0 if azimuth == "clockwise" else -1.0, 1.0 if elevation == "up" else -1.0)
    assert starts.project.stations["HEAD"].senses == want
    detected = [n.how for n in starts.notes if n.parameters == ("senses",)]
    assert bool(detected) == (want != (1.0, 1.0))
    truth = sim.truth["stations"]["HEAD"]["parameters"]
    start = starts.project.stations["HEAD"].params
    # within a few of the camera's eccentricities (3-4 cm, neglected by the resection) and the encoder
    # scale errors' effect (6.5 % of the pan)
    assert np.linalg.norm([start[k] - truth[k] for k in "xyz"]) < 0.3
    assert abs(np.angle(np.exp(1j * (start["orientation"] - truth["orientation"])))) < np.radians(5)


def test_stated_senses_are_applied_when_the_project_is_read(tmp_path):
    sim = _scenario(tmp_path, "pan_tilt")
    raw = load_project(sim.project)
    text = sim.project.read_text().replace('camera = "PTZ"\n', 'camera = "PTZ"\nazimuth_counts = "counterclockwise"\n'
                                           'elevation_counts = "down"\n')
    stated = sim.project.with_name("stated.toml")
    stated.write_text(text)
    p = load_project(stated)
    assert p.stations["HEAD"].senses == (-1.0, -1.0) and p.stations["HEAD"].senses_stated
    np.testing.assert_array_equal(p.observations[0].a_rad, -raw.observations[0].a_rad)
    np.testing.assert_array_equal(p.observations[0].e_rad, -raw.observations[0].e_rad)
    bad = sim.project.with_name("bad.toml")
    bad.write_text(text.replace('"down"', '"sideways"'))
    with pytest.raises(InputError, match="elevation_counts.*sideways"):
        load_project(bad)


def test_the_demo_started_from_nothing_reaches_the_minimum_of_the_demo_started_near_the_truth(tmp_path):
    from theograph.project.run import solve_project

    given = simulate(load_scenario(scenario_path("demo")), tmp_path / "given")
    text = scenario_path("demo").read_text().replace("[start]", "[start]\ngiven = false")
    (tmp_path / "bare.toml").write_text(text)
    bare = simulate(load_scenario(tmp_path / "bare.toml"), tmp_path / "bare")
    assert "focal_px =" not in bare.project.read_text()
    a = solve_project(load_project(given.project), covariance="none")
    b = solve_project(load_project(bare.project), covariance="none")
    assert b.result.converged and b.data["starting_values"]["notes"]
    assert b.result.cost == pytest.approx(a.result.cost, rel=1e-9)


def test_a_camera_without_focal_length_and_nothing_to_compute_it_from_is_a_clear_error(tmp_path, capsys):
    sim = _scenario(tmp_path, "pan_tilt")
    # two control points left: too few for a resection, so the focal length cannot be computed
    control = sim.directory / "control.csv"
    keep = [ln for ln in control.read_text().splitlines() if not ln.startswith(("T3", "T4", "T5"))]
    control.write_text("\n".join(keep) + "\n")
    code = main(["calibrate", str(sim.project), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "station 'HEAD' cannot compute its starting values" in err and "a resection needs at least 4" in err
    assert "add known points, or give focal_px in [cameras.PTZ] and x_m, y_m, z_m, orientation_deg" in err
    assert not (tmp_path / "out").exists()


def test_a_wrongly_stated_encoder_sense_is_named_with_the_one_that_fits(tmp_path, capsys):
    sim = _scenario(tmp_path, "pan_tilt")
    wrong = sim.project.with_name("wrong.toml")
    wrong.write_text(sim.project.read_text().replace('camera = "PTZ"\n', 'camera = "PTZ"\nazimuth_counts = "clockwise"\n'))
    code = main(["calibrate", str(wrong), "--check"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert ('the readings do not fit with azimuth_counts = "clockwise" and elevation_counts = "up" as the project '
            'states') in err
    assert 'they fit with azimuth_counts = "counterclockwise" and elevation_counts = "up"' in err


def test_an_implausible_solution_restarts_from_the_next_hypothesis(tmp_path):
    from theograph.project.build import build_problem
    from theograph.project.run import _restart_if_implausible
    from theograph.project.starting import Starts, starting_values
    from theograph.solver import SolverSettings, solve

    sim = _scenario(tmp_path, "pan_tilt")
    project = load_project(sim.project)
    starts = starting_values(project)
    assert starts.alternatives
    # start from the worst hypothesis on purpose, with the best one as the only alternative
    wrong = Starts(starts.alternatives[-1], starts.notes, [starts.project])
    built = build_problem(project, starts=wrong)
    settings = SolverSettings(covariance="none", on_deficiency="report")
    try:
        first = solve(built.problem, settings)
    except GeometryError as exc:  # points behind the camera: the usual end of a start in the wrong basin
        first = exc
    kept_built, kept, log = _restart_if_implausible(project, "calibration", built, first, settings, None)
    assert log[0].get("error") or log[0]["implausible"], log[0]
    assert kept_built.starts.hypothesis == 1 and kept.sigma0 < 1.3
    assert log[1]["implausible"] == []


def test_a_model_held_too_rigid_is_told_from_blunders(tmp_path, capsys):
    sim = _scenario(tmp_path, "pan_tilt")
    rigid = sim.project.with_name("rigid.toml")
    rigid.write_text(sim.project.read_text().replace('"scale_a", "scale_e", ', ""))
    assert main(["calibrate", str(rigid), "--out", str(tmp_path / "rigid")]) == 0
    out = capsys.readouterr().out
    assert "global test REJECTED" in out and "a model error rather than blunders" in out
    assert main(["calibrate", str(sim.project), "--out", str(tmp_path / "free")]) == 0
    out = capsys.readouterr().out
    assert "model error" not in out and "blunders;" not in out
    # one gross blunder among good images: the flagged row carries the misfit
    images = sim.directory / "images.csv"
    lines = images.read_text().splitlines()
    head = [i for i, ln in enumerate(lines) if ln.startswith("station")][0]
    cells = lines[head + 5].split(",")
    cells[6] = str(float(cells[6]) + 25.0)  # u_px
    lines[head + 5] = ",".join(cells)
    images.write_text("\n".join(lines) + "\n")
    assert main(["calibrate", str(sim.project), "--out", str(tmp_path / "blunder")]) == 0
    out = capsys.readouterr().out
    assert "probably a blunder there" in out and f"images.csv:{head + 6} " in out.split("probably a blunder")[0]


def test_rough_starting_values_in_the_file_that_fail_are_replaced_by_computed_ones(tmp_path, capsys):
    import json

    sim = _scenario(tmp_path, "pan_tilt")
    rough = sim.project.with_name("rough.toml")
    # the position right, the head's orientation 160 deg off and its levelling left at zero
    rough.write_text(sim.project.read_text().replace('camera = "PTZ"\n', 'camera = "PTZ"\norientation_deg = 300.0\n'
                                                     'x_m = 1.2\ny_m = -0.7\nz_m = 0.9\n'))
    assert main(["calibrate", str(rough), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "the solve failed (images: " in err and "behind the camera" in err and "images.csv:" in err
    assert "restarting from" in err and "kept starting hypothesis" in err
    data = json.loads((tmp_path / "out" / "calibration.json").read_text())
    sv = data["starting_values"]
    assert sv["hypothesis"] >= 1 and sv["restarts"][0]["hypothesis"] == 0 and "error" in sv["restarts"][0]
    assert data["statistics"]["sigma0"] < 1.3


def test_misidentified_points_do_not_spoil_the_resection():
    rng = np.random.default_rng(21)
    R, C = exp_so3(rng.normal(size=3)), rng.normal(size=3) * 3
    d = rng.normal(size=(12, 3))
    d[:, 2] = np.abs(d[:, 2]) + 0.5
    pts = C + (d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(5, 30, (12, 1))) @ R.T
    P = np.repeat(pts, 5, axis=0)
    b = (P - C) @ R
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b += rng.normal(0, 2e-4, b.shape)
    # three rows name the wrong point (a clicking or labelling mistake)
    wrong = np.array([3, 17, 40])
    P_named = P.copy()
    P_named[wrong] = P[(wrong + 10) % len(P)]
    r = central_resection(b / np.linalg.norm(b, axis=1, keepdims=True), P_named)
    assert set(np.flatnonzero(~r.inlier)) == set(wrong)
    np.testing.assert_allclose(r.p_world_sensor, C, atol=5e-3)
    assert r.rms_rad < 5e-4 and r.outliers == 3


def test_the_plausibility_check_names_each_sign_of_a_wrong_minimum(tmp_path):
    from theograph.model.parameters import STATION_INDEX
    from theograph.project.plausibility import implausible
    from theograph.project.run import solve_project

    sim = _scenario(tmp_path, "pan_tilt")
    solved = solve_project(load_project(sim.project), covariance="none")
    prob, res = solved.built.problem, solved.result
    cams, starts = {"PTZ": (320, 240)}, {"PTZ": float(prob.value("PTZ")[0])}
    assert implausible(prob, res, cams, starts) == []
    prob.full[prob["HEAD"].offset + STATION_INDEX["scale_e"]] = -1.96
    prob.full[prob["PTZ"].offset + 2] = 400.0  # cx_px off the 320 px sensor
    prob.full[prob["HEAD/PTZ"].offset + 4] = 0.9  # ecc_y: beyond a tenth of a 1.5 m sight
    reasons = " | ".join(implausible(prob, res, cams, {"PTZ": starts["PTZ"] / 3}))
    for words in ("elevation encoder of HEAD has a scale error of -196 %", "principal point of PTZ (400.0",
                  "projection centre of HEAD/PTZ is 0.9", "focal length of PTZ moved"):
        assert words in reasons, reasons


def test_a_control_point_misspelt_in_the_images_is_pointed_out(tmp_path, capsys):
    sim = simulate(load_scenario(scenario_path("demo")), tmp_path / "demo")
    images = sim.directory / "images.csv"
    images.write_text(images.read_text().replace(",CP1,", ",CP01,"))
    assert main(["calibrate", str(sim.project), "--out", str(tmp_path / "out"), "--statistics", "never"]) == 0
    err = capsys.readouterr().err
    assert "note: 1 control point(s) are observed by nothing (CP1) while 1 unknown point(s) are adjusted (CP01)" in err
    assert ("theograph: warning: point 'CP01' is adjusted as an unknown point, and the control point 'CP1' is "
            "observed by nothing: a misspelling in the observations?") in err
    assert main(["calibrate", str(sim.project), "--out", str(tmp_path / "strict"), "--statistics", "never",
                 "--strict"]) == 3
