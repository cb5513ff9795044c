"""A recording of a small multi-station network (theograph.simulate.ring) with a blunder and a robust kernel.

Four stations (two held at their truth, two with free position and orientation), four fixed control
points, sixteen tie points, one observation given a 56 px blunder.  Checked against the solver's
estimates, marginal covariances and robust weights.
"""


import numpy as np
import pytest
from theograph.factors.projection import ProjectionFactors
from theograph.viz import colors as C
from theograph.viz import read_recording, record
from theograph.viz.geometry import confidence_scale

from theograph.graph import Problem
from theograph.model.parameters import CAMERA_PARAMETERS, MOUNT_PARAMETERS, STATION_PARAMETERS, ParameterSet
from theograph.robust import kernel
from theograph.simulate.ring import ring_network
from theograph.solver import solve

BLUNDER = 7


def network():
    net = ring_network(240, n_stations=4, observations_per_point=12, radius_m=40.0, seed=1)
    p = Problem()
    for s in range(4):
        ps = ParameterSet(STATION_PARAMETERS, net.stations[s].copy())
        ps.fix(*ps.names)
        if s >= 2:
            ps.free("x", "y", "z", "orientation")
            ps["x"] += 0.05
            ps["orientation"] += 1e-3
        p.add_station(f"S{s + 1}", ps)
        mt = ParameterSet(MOUNT_PARAMETERS, net.mounts[s].copy())
        p.add_mount(f"S{s + 1}", "C1", mt.fix(*mt.names))
    cam = ParameterSet(CAMERA_PARAMETERS, net.camera.copy())
    p.add_camera("C1", cam.fix(*cam.names))
    names = [f"P{j + 1}" for j in range(len(net.points))]
    rng = np.random.default_rng(5)
    for j, n in enumerate(names):
        p.add_point(n, net.points[j] if j < 4 else net.points[j] + rng.normal(0, 0.05, 3), fixed=j < 4)
    uv = net.uv.copy()
    uv[BLUNDER] += [40.0, -40.0]
    stations = [f"S{s + 1}" for s in net.station]
    points = [names[j] for j in net.point]
    p.add_family(ProjectionFactors(stations, "C1", points, net.a, net.e, uv, net.sigma_px,
                                   robust=kernel("huber"), name="ring images"))
    return net, p, stations, points, names


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    net, problem, stations, points, names = network()
    result = solve(problem)
    assert result.converged
    d = tmp_path_factory.mktemp("viz")
    rec = read_recording(record(result, d / "ring.rrd", image_size_px=(net.width, net.height)))
    rec99 = read_recording(record(result, d / "ring99.rrd", confidence=0.99, image_size_px=(net.width, net.height)))
    return net, result, stations, points, names, rec, rec99


def test_every_station_is_drawn_at_its_estimate(case):
    net, result, *_, rec, _ = case
    ents = sorted(e for e in rec.entities("/world/stations/") if e.count("/") == 3)
    assert ents == [f"/world/stations/S{s}" for s in range(1, 5)]
    for s in range(1, 5):
        p = rec.values(f"/world/stations/S{s}", "Points3D:positions")[0]
        assert np.allclose(p, [result.estimate(f"S{s}.{c}") for c in "xyz"], atol=1e-5)
    # the two held stations have no position covariance, hence no ellipsoid
    assert [s for s in range(1, 5) if f"/world/stations/S{s}/ellipsoid" in rec.entities()] == [3, 4]


def test_control_and_tie_points(case):
    net, result, *_, names, rec, _ = case
    ctrl = rec.values("/world/points/control", "Points3D:positions")
    assert np.allclose(ctrl, net.points[:4], atol=1e-5)  # fixed at their surveyed (true) coordinates
    tie = rec.values("/world/points/tie", "Points3D:positions")
    assert np.allclose(tie, [result.problem.value(n) for n in names[4:]], atol=1e-5)
    assert rec.values("/world/points/tie", "Points3D:labels")[0].startswith("P5 (sigma max ")


def test_tie_point_ellipsoids_from_the_marginal_covariances(case):
    *_, result, stations, points, names, rec, rec99 = case
    half = rec.values("/world/points/tie/ellipsoids", "Ellipsoids3D:half_sizes")
    labels = list(rec.values("/world/points/tie/ellipsoids", "Ellipsoids3D:labels"))
    assert labels == names[4:]
    for n, h in zip(labels, half):
        ev = np.linalg.eigvalsh(result.marginals[n])
        assert np.allclose(np.sort(h), np.sqrt(7.8147 * ev), rtol=1e-4)
    # colours follow the largest sigma: the least precise point is the yellowest (highest red+green)
    rgb = rec.rgb("/world/points/tie/ellipsoids", "Ellipsoids3D:colors").astype(int)
    smax = [np.sqrt(np.linalg.eigvalsh(result.marginals[n])[-1]) for n in labels]
    assert np.argmax(rgb[:, 0] + rgb[:, 1]) == np.argmax(smax)
    assert np.argmin(rgb[:, 0] + rgb[:, 1]) == np.argmin(smax)
    half99 = rec99.values("/world/points/tie/ellipsoids", "Ellipsoids3D:half_sizes")
    assert np.allclose(half99 / half, confidence_scale(0.99) / confidence_scale(0.95), rtol=1e-5)


def test_blunder_is_red_and_inliers_are_not(case):
    net, result, stations, *_, rec, _ = case
    w = result.family("ring images").weights
    flagged = w < 0.5
    assert flagged[BLUNDER] and flagged.sum() < 10
    rgb = rec.rgb("/sensor/C1/observed", "Points2D:colors")
    red = np.all(rgb == C.FLAGGED, axis=1)
    assert np.array_equal(red, flagged)
    radii = rec.values("/sensor/C1/observed", "Points2D:radii")
    assert np.all(radii[flagged] < radii[~flagged][0])  # drawn larger (negative: UI points)
    # the blunder's own image: a red frustum under its station
    ent = f"/world/images/{stations[BLUNDER]}/img{BLUNDER:04d}"
    assert tuple(rec.rgb(ent, "Pinhole:color")[0]) == C.FLAGGED
    assert np.allclose(rec.values(f"{ent}/observed", "Points2D:positions")[0], net.uv[BLUNDER] + [40, -40])


def test_w_test_flags_when_present(case, tmp_path):
    from theograph.results import result_to_dict

    result = case[1]
    data = result_to_dict(result)
    entry = next(e for e in data["residuals"] if e["family"] == "ring images")
    w_test = np.zeros((len(entry["weights"]), 2))
    w_test[3, 1] = -3.5  # above 3.29 in magnitude
    w_test[5, 0] = 9.0  # as large, on a row the others hardly check: not tested, as calibrate does not count it
    redundancy = np.full_like(w_test, 0.5)
    redundancy[5, 0] = 0.01
    entry["w_test"], entry["redundancy"] = w_test.tolist(), redundancy.tolist()
    data["tests"] = {"critical_w": 3.29, "flagged": 1}
    rec = read_recording(record(data, tmp_path / "w.rrd", max_images=0))
    red = np.all(rec.rgb("/sensor/C1/observed", "Points2D:colors") == C.FLAGGED, axis=1)
    weights = np.asarray(entry["weights"])
    tested = (np.abs(w_test) > 3.29) & (redundancy >= 0.03)
    assert red[3] and not (weights[5] >= 0.5 and red[5])
    assert np.array_equal(red, (weights < 0.5) | tested.any(axis=1))


def test_rays_join_each_station_to_the_points_it_saw(case):
    net, result, stations, points, names, rec, _ = case
    for s in range(1, 5):
        seen = sorted({p for st, p in zip(stations, points) if st == f"S{s}"})
        ent = f"/world/rays/S{s}/images"
        assert sorted(rec.values(ent, "LineStrips3D:labels")) == seen
        strips = rec.rows(ent, "LineStrips3D:strips")[-1]
        assert len(strips) == len(seen)
        centre = [result.estimate(f"S{s}.{c}") for c in "xyz"]
        assert all(np.allclose(st[0], centre, atol=1e-5) for st in strips)


def test_image_entities_sit_under_their_stations(case):
    net, result, stations, *_, rec, _ = case
    ents = [e for e in rec.entities("/world/images/") if e.count("/") == 4]
    assert len(ents) == len(stations)  # every ring observation is its own image
    for s in range(1, 5):
        n = sum(1 for e in ents if e.startswith(f"/world/images/S{s}/"))
        assert n == stations.count(f"S{s}")


def test_frusta_are_capped_keeping_the_flagged_ones(case, tmp_path):
    net, result, stations, *_ = case
    rec = read_recording(record(result, tmp_path / "cap.rrd", max_images=20))
    ents = [e for e in rec.entities("/world/images/") if e.count("/") == 4]
    assert len(ents) == 20
    assert f"/world/images/{stations[BLUNDER]}/img{BLUNDER:04d}" in ents
    assert len({e.split("/")[3] for e in ents}) == 4  # every station keeps some frusta
    assert len(rec.values("/sensor/C1/observed", "Points2D:positions")) == len(stations)
