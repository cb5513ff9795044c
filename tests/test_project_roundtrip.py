"""Simulate -> write a project -> load -> calibrate recovers the truth within its sigmas; the result file
reloads as the calibration of an intersection; the CSV tables hold what the result holds."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from theograph.project import build_problem, load_project
from theograph.project.run import solve_project
from theograph.project.scenario import shipped_scenarios, simulate
from theograph.project.tables import write_tables
from theograph.results import load_calibration, write_json_atomic
from theograph.solver import solve


def _normalised_errors(solved, truth):
    out = {}
    res = solved.result
    for v in res.problem.variables:
        if v.kind in ("station", "mount", "camera"):
            tv = truth[f"{v.kind}s"][v.name]["parameters"]
            for lab in v.estimated_labels():
                out[lab] = (res.estimate(lab) - tv[lab.split(".", 1)[1]]) / res.sigma(lab)
        elif v.kind == "point" and v.dim:
            t = np.asarray(truth["points"][v.name]["xyz_m"])
            s = np.sqrt(np.diag(res.marginals[v.name]))
            for k, c in enumerate("xyz"):
                out[f"{v.name}.{c}"] = (res.problem.value(v)[k] - t[k]) / s[k]
    return out


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo")
    sim = simulate("demo", d)
    project = load_project(sim.project)
    return sim, project, solve_project(project)


def test_shipped_scenarios():
    assert {"demo", "survey"} <= set(shipped_scenarios())


def test_demo_calibration_recovers_the_truth(demo):
    sim, project, solved = demo
    res = solved.result
    assert res.converged and res.observability.ok
    assert 0.9 < res.sigma0 < 1.1  # the simulated pixel noise is the a-priori sigma
    z = _normalised_errors(solved, sim.truth)
    owner = lambda k: k.rpartition(".")[0].partition("/")[0]  # noqa: E731  (a mount S1/C1 belongs to S1)
    stations = {k: v for k, v in z.items() if owner(k) in project.stations or owner(k) in project.cameras}
    assert len(stations) == 3 * 4 + 3 * 3 + 3 * 4
    assert max(abs(v) for v in stations.values()) < 4.0, sorted(stations.items(), key=lambda kv: -abs(kv[1]))[:3]
    # the normalised errors are standard-normal-like: their RMS is near 1
    assert 0.5 < np.sqrt(np.mean(np.square(list(z.values())))) < 1.5


def test_result_file_is_the_calibration_of_a_later_intersection(demo, tmp_path):
    sim, project, solved = demo
    path = write_json_atomic(tmp_path / "calibration.json", solved.data)
    cal = load_calibration(path)
    assert {n: (s, c) for n, (s, c, _) in cal.mounts.items()} == {f"S{i}/C{i}": (f"S{i}", f"C{i}") for i in (1, 2, 3)}
    from_file = solve_project(project, "intersection", calibration=cal)
    in_memory = solve_project(project, "intersection", calibration=solved.result)
    targets = from_file.built.tie_points
    assert sorted(targets) == [f"T{i}" for i in range(1, 9)]
    for t in targets:
        np.testing.assert_allclose(from_file.result.problem.value(t), in_memory.result.problem.value(t), atol=1e-9)
        err = from_file.result.problem.value(t) - sim.truth["points"][t]["xyz_m"]
        sig = np.sqrt(np.diag(from_file.result.marginals[t]))
        # the target sigmas leave out the calibration's own uncertainty, so allow a wide margin
        assert np.all(np.abs(err) < 6 * sig + 0.005), (t, err, sig)
    # no station parameter moved in the intersection
    for s in ("S1", "S2", "S3"):
        np.testing.assert_array_equal(from_file.result.problem.value(s), cal.stations[s].values)


def test_tables_hold_the_result(demo, tmp_path):
    sim, project, solved = demo
    files = write_tables(solved.data, tmp_path, project.frame.frame, "EPSG:4326")
    assert [f.name for f in files] == ["estimates.csv", "points.csv", "residuals.csv"]

    def rows(name):
        with open(tmp_path / name, newline="") as f:
            return list(csv.DictReader(line for line in f if not line.startswith("#")))

    est = rows("estimates.csv")
    assert len(est) == 3 * 15 + 3 * 6 + 3 * 9
    s1x = next(r for r in est if r["variable"] == "S1" and r["parameter"] == "x")
    assert float(s1x["value"]) == pytest.approx(solved.result.estimate("S1.x"), abs=1e-12)
    assert float(s1x["sigma"]) == pytest.approx(solved.result.sigma("S1.x"), rel=1e-12)
    ori = next(r for r in est if r["variable"] == "S2" and r["parameter"] == "orientation")
    assert ori["display_unit"] == "deg" and float(ori["display_value"]) == pytest.approx(311.2, abs=0.01)
    pts = rows("points.csv")
    assert len(pts) == 12
    cp1 = next(r for r in pts if r["point"] == "CP1")
    assert float(cp1["sigma_x_m"]) < 0.002  # control improved by the images
    # lon/lat of a point 10 m west, 7 m south of the origin
    assert float(cp1["x_crs"]) == pytest.approx(116.3913 - 9.43 / 85300, abs=2e-6)
    assert float(cp1["y_crs"]) == pytest.approx(39.9075 - 7.04 / 111030, abs=2e-6)
    res = rows("residuals.csv")
    assert len(res) == 12 + len(project.observations_for("calibration")[0])
    assert {r["unit"] for r in res} == {"m", "px"}


def test_survey_with_sightings_distances_and_grid_control(tmp_path):
    sim = simulate("survey", tmp_path)
    project = load_project(sim.project)
    assert project.control.crs == "EPSG:32650"
    # control coordinates came back from UTM into the local frame within the survey noise
    for n, xyz in zip(project.control.names, project.control.xyz_m):
        assert np.linalg.norm(xyz - sim.truth["points"][n]["xyz_m"]) < 0.015
    solved = solve_project(project)
    assert solved.result.converged and solved.result.observability.ok
    z = _normalised_errors(solved, sim.truth)
    assert any(k.startswith("N1.") for k in z) and any(k.endswith(".collimation") for k in z)
    assert max(abs(v) for v in z.values()) < 4.0, sorted(z.items(), key=lambda kv: -abs(kv[1]))[:3]


def test_a_different_seed_gives_different_data_and_still_recovers(tmp_path):
    sim = simulate("survey", tmp_path, seed=123)
    assert sim.truth["seed"] == 123
    first = (tmp_path / "distances.csv").read_text()
    sim2 = simulate("survey", tmp_path / "again", seed=123)
    assert (tmp_path / "again" / "distances.csv").read_text() == first  # seeded: reproducible
    solved = solve_project(load_project(sim2.project))
    z = _normalised_errors(solved, sim2.truth)
    assert max(abs(v) for v in z.values()) < 4.5


def test_unknown_point_seen_once_is_reported_not_guessed(demo, tmp_path):
    sim, project, solved = demo
    import copy
    import dataclasses

    from theograph.errors import ObservabilityError

    o = copy.copy(project.observations_for("intersection")[0])  # the fixture's project stays untouched
    project = dataclasses.replace(project, observations=[o])
    keep = [i for i, p in enumerate(o.point) if p != "T3" or o.station[i] == "S1"]
    for attr in ("station", "camera", "image", "point", "face", "lines"):
        setattr(o, attr, [getattr(o, attr)[i] for i in keep])
    for attr in ("a_rad", "e_rad", "uv_px", "sigma_px"):
        setattr(o, attr, getattr(o, attr)[keep])
    with pytest.raises(ObservabilityError, match=r"'T3' \(targets.csv line 5\) has only one ray"):
        build_problem(project, "intersection", solved.result)


def test_approximate_coordinates_are_the_starting_values(tmp_path):
    sim = simulate("survey", tmp_path)
    approx = {"N1": [-30.0, -15.0, 11.0], "N3": [-74.0, -35.0, 5.0]}
    (tmp_path / "approx.csv").write_text("point,x_m,y_m,z_m\n"
                                         + "".join(f"{n},{x},{y},{z}\n" for n, (x, y, z) in approx.items()))
    text = (tmp_path / "project.toml").read_text().replace("[control]", '[points]\nfile = "approx.csv"\n\n[control]')
    (tmp_path / "project.toml").write_text(text)
    built = build_problem(load_project(sim.project))
    for n, xyz in approx.items():
        np.testing.assert_array_equal(built.problem.value(n), xyz)
    # the others are intersected from the starting station values (orientations 0.5 deg off): near the truth
    for n in ("N2", "N4"):
        assert np.linalg.norm(built.problem.value(n) - sim.truth["points"][n]["xyz_m"]) < 5.0
    res = solve(built.problem)
    assert np.linalg.norm(res.problem.value("N1") - sim.truth["points"]["N1"]["xyz_m"]) < 0.01
