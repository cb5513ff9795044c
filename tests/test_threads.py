"""The chunked evaluation gives the same numbers whatever the chunk size and the number of threads: the
projection in chunks equals it in one batch, bit for bit, and a solve on two threads equals one on one
thread (the speed is bench.factors' business)."""

from __future__ import annotations

import numpy as np
import pytest
from theograph.factors.priors import PointPriors
from theograph.factors.projection import ProjectionFactors

from theograph.errors import GeometryError
from theograph.graph import Problem
from theograph.model import camera_parameters, instrument, mount_parameters, station_parameters
from theograph.simulate.ring import ring_network
from theograph.solver import SolverSettings, solve
from theograph.threads import map_chunks, threads


def _ring_problem(net, rng):
    prob = Problem()
    names = station_parameters().names
    for s, row in enumerate(net.stations):
        prob.add_station(f"S{s}", station_parameters(dict(zip(names, row))).fix(*names).free("x", "y", "z", "orientation"))
        mt = mount_parameters(dict(zip(mount_parameters().names, net.mounts[s])))
        prob.add_mount(f"S{s}", "cam", mt.fix(*mt.names))
    cam = camera_parameters(dict(zip(camera_parameters().names, net.camera)))
    prob.add_camera("cam", cam.fix(*cam.names))
    pts = [f"P{j}" for j in range(len(net.points))]
    prob.add_points(pts, net.points + rng.normal(0, 0.02, net.points.shape))
    prob.add_family(PointPriors(pts, net.points, sigma_m=0.05))
    prob.add_family(ProjectionFactors([f"S{s}" for s in net.station], "cam", [pts[j] for j in net.point],
                                      net.a, net.e, net.uv, net.sigma_px))
    return prob


def _project(net, **kw):
    return instrument.project(net.stations, net.mounts, net.camera[None], net.a, net.e, net.points[net.point],
                              station_index=net.station, mount_index=net.station,
                              camera_index=np.zeros(net.a.size, int), **kw)


def test_the_projection_in_chunks_equals_it_in_one_batch(monkeypatch):
    net = ring_network(2000, seed=4)
    whole = _project(net)
    monkeypatch.setattr(instrument, "PROJECT_ROWS", 300)  # 7 chunks, the last one short
    for n in (1, 2):
        with threads(n):
            chunked = _project(net)
        for field in ("uv", "depth", "d_station", "d_mount", "d_camera", "d_point", "d_read"):
            assert np.array_equal(getattr(chunked, field), getattr(whole, field)), (n, field)


def test_points_behind_the_camera_are_named_as_in_one_batch(monkeypatch):
    net = ring_network(2000, seed=4)
    net.points[net.point[[1500, 1700]]] = net.stations[net.station[[1500, 1700]], :3] - 5.0 * np.array([0, 0, -1.0])
    with pytest.raises(GeometryError) as whole:
        _project(net)
    monkeypatch.setattr(instrument, "PROJECT_ROWS", 300)
    with pytest.raises(GeometryError) as chunked:
        _project(net)
    assert str(chunked.value) == str(whole.value)


def test_a_solve_on_two_threads_equals_one_on_one_thread(monkeypatch):
    monkeypatch.setattr(instrument, "PROJECT_ROWS", 256)
    net = ring_network(3000, seed=5)
    out = []
    for n in (1, 2):
        prob = _ring_problem(net, np.random.default_rng(1))
        with threads(n):
            res = solve(prob, SolverSettings(covariance="none", relative_tolerance=1e-10))
        out.append((prob.full.copy(), res.cost, len(res.iterations)))
    assert np.array_equal(out[0][0], out[1][0])
    assert out[0][1:] == out[1][1:]


def test_map_chunks_keeps_the_order_and_restores_one_thread():
    with threads(2):
        assert map_chunks(lambda x: x * x, range(10)) == [x * x for x in range(10)]
    assert map_chunks(lambda x: -x, [1, 2]) == [-1, -2]
