"""Slope-distance factors: residuals against hand-computed ranges, analytic Jacobians against numerical ones,
and a trilateration solved through the graph."""

from __future__ import annotations

import numpy as np
import pytest
from theograph.factors.check import check_family
from theograph.factors.geodetic import SlopeDistances

from theograph.errors import InputError
from theograph.graph import Problem
from theograph.model import station_parameters
from theograph.solver import solve


def _problem(rng):
    prob = Problem()
    for i in range(3):
        ps = station_parameters({"x": rng.normal(0, 20), "y": rng.normal(0, 20), "z": rng.normal(1.5, 0.2),
                                 "orientation": rng.uniform(0, 6), "tilt_x": 1e-3})
        ps.free(*ps.names)  # every component estimated: the Jacobian must be right for all of them
        prob.add_station(f"S{i}", ps)
    for j in range(4):
        prob.add_point(f"P{j}", rng.normal(0, 30, 3))
    return prob


def test_residuals_and_jacobians_of_every_station_component():
    rng = np.random.default_rng(1)
    prob = _problem(rng)
    st = ["S0", "S1", "S2", "S0", "S2"]
    pt = ["P0", "P1", "P2", "P3", "P3"]
    d = rng.uniform(10, 50, 5)
    sig = np.array([0.002, 0.003, 0.001, 0.002, 0.005])
    fam = SlopeDistances(st, pt, d, sig)
    lin = fam.evaluate(prob)
    expected = np.array([np.linalg.norm(prob.value(p) - prob.value(s)[:3]) for s, p in zip(st, pt)]) - d
    np.testing.assert_allclose(lin.raw[:, 0], expected, rtol=1e-12)
    np.testing.assert_allclose(lin.residual[:, 0], expected / sig, rtol=1e-12)
    prob.add_family(fam)
    check_family(fam, prob).assert_ok()  # every station component is estimated


def test_trilateration_through_the_graph_recovers_the_point():
    prob = Problem()
    stations = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 5.0], [0.0, 100.0, 10.0], [60.0, 70.0, -20.0]])
    for i, xyz in enumerate(stations):
        prob.add_station(f"S{i}", station_parameters(dict(zip("xyz", xyz))).fix("x", "y", "z", "orientation"))
    truth = np.array([41.0, 37.0, 12.0])
    prob.add_point("P", truth + [3.0, -2.0, 4.0])
    d = np.linalg.norm(truth - stations, axis=1)
    prob.add_family(SlopeDistances([f"S{i}" for i in range(4)], "P", d, 0.001))
    res = solve(prob)
    np.testing.assert_allclose(res.problem.value("P"), truth, atol=1e-9)
    assert res.sigma("P.x") > 0


def test_bad_input_is_refused():
    with pytest.raises(InputError):
        SlopeDistances("S", "P", [-1.0], 0.001)
    with pytest.raises(InputError):
        SlopeDistances("S", "P", [10.0], 0.0)
