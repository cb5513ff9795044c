"""Geodetic factor families: zero residual at the truth, solutions, errors (their Jacobians:
tests/test_family_protocol.py)."""

import numpy as np
import pytest
from theograph.factors import geodetic as G

from theograph.errors import GeometryError, InputError
from theograph.graph import Problem
from theograph.model import station_parameters
from theograph.solver import SolverSettings, solve

RNG = np.random.default_rng(7)
PTS = {"A": [0.0, 0.0, 100.0], "B": [412.0, 95.0, 103.5], "C": [180.0, 530.0, 97.0], "D": [-260.0, 310.0, 120.0]}


def _problem(with_station=True):
    p = Problem()
    for n, x in PTS.items():
        p.add_point(n, np.array(x) + RNG.normal(0, 0.01, 3))
    if with_station:
        ps = station_parameters({"x": 50.0, "y": -40.0, "z": 101.6, "orientation": 0.3})
        p.add_station("S", ps)
    p.add_vector("o1", [0.7], labels=["o1.orientation"], units=["rad"])
    return p


def _families(p):
    return [
        G.Directions(["A", "A", "S"], ["B", "C", "D"], ["o1", "o1", "S"], [0.1, 0.2, 0.3], 1e-5),
        G.Angles(["A", "S"], ["B", "C"], ["C", "D"], [0.5, 0.7], 1e-5),
        G.Azimuths(["A", "C"], ["B", "S"], [1.0, 2.0], 1e-5),
        G.HorizontalDistances(["A", "S"], ["B", "C"], [400.0, 500.0], 1e-3),
        G.SlopeDistances(["A", "S"], ["B", "D"], [400.0, 500.0], 1e-3, from_dh=[1.5, 0.0], to_dh=[1.3, 0.2]),
        G.ZenithAngles(["A", "S"], ["B", "D"], [1.5, 1.55], 1e-5, from_dh=[1.5, 0.0], to_dh=[1.3, 0.2]),
        G.HeightDifferences(["A", "B"], ["B", "S"], [3.0, -2.0], 1e-3),
        G.CoordinateObservations(["A", "S"], [[0.0, 0.0, 100.0], [50.0, -40.0, 101.6]], sigma_m=1e-3),
        G.Vectors(["A", "S"], ["B", "C"], [[412.0, 95.0, 3.5], [130.0, 570.0, -4.6]], sigma_m=1e-3),
    ]


def test_cluster_whitening():
    p = _problem()
    d = G.HorizontalDistances(["A", "A"], ["B", "C"], [400.0, 500.0], 1.0)
    z = G.ZenithAngles(["A"], ["B"], [1.5], 1.0)
    v = G.Vectors(["C"], ["A"], [[-180.0, -530.0, 3.0]], sigma_m=1.0)
    C = np.diag([1e-6, 2e-6, 1e-10, 1e-6, 1e-6, 1e-6])
    C[0, 1] = C[1, 0] = 0.5e-6
    C[3, 5] = C[5, 3] = 0.2e-6
    cl = G.CorrelatedCluster([d, z, v], C, name="c")
    p.add_family(cl)
    lin = cl.evaluate(p)
    assert lin.residual.shape == (1, 6)
    raw = np.concatenate([f.model(p, False)[0].reshape(-1) for f in (d, z, v)])
    assert np.allclose(lin.raw[0], raw)
    # whitened residual has covariance I: r^T r = raw^T C^-1 raw
    assert np.isclose(lin.residual[0] @ lin.residual[0], raw @ np.linalg.solve(C, raw))
    # each variable appears once per observation (the graph writes, not adds, slot blocks)
    ks = [int(i[0]) for i, _ in lin.slots]
    assert len(ks) == len(set(ks))
    assert len(cl.row_labels()) == 6


def test_residuals_zero_at_truth_and_solve_recovers_points():
    truth = {n: np.array(x) for n, x in PTS.items()}
    p = Problem()
    for n, x in truth.items():
        v = p.add_point(n, x + (RNG.normal(0, 0.05, 3) if n in ("C", "D") else 0.0))
        v.mask[:] = n in ("C", "D")
    az = lambda a, b: np.arctan2(*(truth[b] - truth[a])[:2])  # noqa: E731
    omega = 0.4
    p.add_vector("oA", [omega + 0.01], labels=["oA.orientation"], units=["rad"])
    pairs = [("A", "B"), ("A", "C"), ("A", "D"), ("B", "C"), ("B", "D"), ("C", "D")]
    fams = [
        G.Directions("A", ["B", "C", "D"], "oA", [az("A", t) - omega for t in "BCD"], 1e-5),
        G.SlopeDistances([a for a, _ in pairs], [b for _, b in pairs],
                         [np.linalg.norm(truth[b] - truth[a]) for a, b in pairs], 1e-3),
        G.ZenithAngles([a for a, _ in pairs], [b for _, b in pairs],
                       [np.arctan2(np.linalg.norm((truth[b] - truth[a])[:2]), (truth[b] - truth[a])[2])
                        for a, b in pairs], 1e-5),
        G.Angles(["B"], ["A"], ["C"], [az("B", "C") - az("B", "A")], 1e-5),
        G.HeightDifferences(["A"], ["D"], [truth["D"][2] - truth["A"][2]], 1e-3),
    ]
    for f in fams:
        p.add_family(f)
    res = solve(p, SolverSettings(relative_tolerance=1e-14))
    for n in ("C", "D"):
        assert np.allclose(p.value(n), truth[n], atol=1e-7)
    assert np.isclose(p.value("oA")[0], omega, atol=1e-10)
    for f in fams:
        assert np.max(np.abs(f.evaluate(p, False).raw)) < 1e-7
    assert res.dof == sum(len(f) for f in fams) - 7


def test_errors_name_the_problem():
    p = _problem()
    with pytest.raises(InputError, match="itself"):
        G.HorizontalDistances("A", "A", [1.0], 1e-3).evaluate(p)
    with pytest.raises(InputError, match="unknown variable"):
        G.SlopeDistances("A", "Q", [1.0], 1e-3).evaluate(p)
    with pytest.raises(InputError, match="three different"):
        G.Angles("A", "B", "B", [1.0], 1e-3).evaluate(p)
    p.add_point("A2", p.value("A") + [0, 0, 5.0])
    with pytest.raises(GeometryError, match="vertically above"):
        G.Azimuths("A", "A2", [1.0], 1e-3).evaluate(p)
    with pytest.raises(InputError, match="sigmas must be"):
        G.HeightDifferences("A", "B", [1.0], -1.0)
    with pytest.raises(InputError, match="components"):
        G.CoordinateObservations("A", [[1.0]], components=("q",), sigma_m=1.0)


def test_merge_slots_adds_blocks_of_the_same_variable():
    J1 = np.ones((2, 1, 3))
    J2 = 2 * np.ones((2, 1, 3))
    out = G.merge_slots([(np.array([4, 5]), J1), (np.array([4, 6]), J2)])
    assert np.allclose(out[0][1][0], 3.0) and np.allclose(out[0][1][1], 1.0)
    assert list(out[1][0]) == [-1, 6]


def test_observation_records_are_json():
    import json

    p = _problem()
    fams = _families(p)
    cl = G.CorrelatedCluster([G.HorizontalDistances(["A"], ["B"], [400.0], 1.0),
                              G.ZenithAngles(["A"], ["B"], [1.5], 1.0)], np.diag([1e-6, 1e-10]))
    for f in fams + [cl]:
        rec = f.observation_record(p)
        text = json.dumps(rec)
        assert rec["kind"] and rec["name"] in text
    assert fams[0].observation_record(p)["orientation"] == ["o1", "o1", "S"]
