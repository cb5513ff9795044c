"""Datum defects and the free-network datum by inner constraints, checked against linear algebra."""

import numpy as np
import pytest
from theograph.factors import geodetic as G
from theograph.factors.sighting import SightingFactors

from theograph.datum import (
    InnerConstraints,
    datum_defect,
    datum_mask,
    dense_jacobian,
    s_transform,
    with_inner_constraints,
)
from theograph.errors import ObservabilityError
from theograph.graph import Problem
from theograph.model import station_parameters
from theograph.rotations import angles_from_direction
from theograph.solver import SolverSettings, solve

RNG = np.random.default_rng(3)
TRUE = np.array([[0, 0, 0], [500, 40, 3], [620, 480, -2], [90, 560, 5], [300, 250, 1.0]])
NAMES = [f"P{i}" for i in range(len(TRUE))]
PAIRS = [(i, j) for i in range(5) for j in range(i + 1, 5)]


def _network(kind, noise=True, fixed=(), seed=0):
    rng = np.random.default_rng(seed)
    p = Problem()
    for i, n in enumerate(NAMES):
        v = p.add_point(n, TRUE[i] + rng.normal(0, 0.03, 3))
        v.mask[:] = [True, True, kind in ("3d", "levelling", "gnss")] if n not in fixed else False
        if n in fixed:
            p.value(n)[:] = TRUE[i]
    a = [NAMES[i] for i, _ in PAIRS]
    b = [NAMES[j] for _, j in PAIRS]
    d = TRUE[[j for _, j in PAIRS]] - TRUE[[i for i, _ in PAIRS]]
    e = (lambda s, n=len(PAIRS), k=1: rng.normal(0, s, (n, k)) if noise else np.zeros((n, k)))
    if kind in ("distance", "direction", "azimuth"):
        if kind in ("distance", "azimuth"):
            p.add_family(G.HorizontalDistances(a, b, np.hypot(d[:, 0], d[:, 1]) + e(1e-3)[:, 0], 1e-3))
        if kind in ("direction", "azimuth"):
            for i, n in enumerate(NAMES):
                tg = [m for m in NAMES if m != n]
                az = np.arctan2(*(TRUE[[NAMES.index(t) for t in tg]] - TRUE[i])[:, :2].T)
                p.add_vector(f"o{i}", [0.1 * i], labels=[f"o{i}.orientation"], units=["rad"])
                p.add_family(G.Directions(n, tg, f"o{i}", az - 0.1 * i + rng.normal(0, 1e-5, 4) * noise, 1e-5,
                                          name=f"dir{i}"))
        if kind == "azimuth":
            p.add_family(G.Azimuths(["P0"], ["P1"], [np.arctan2(d[0, 0], d[0, 1])], 1e-5))
    elif kind == "3d":
        p.add_family(G.SlopeDistances(a, b, np.linalg.norm(d, axis=1) + e(1e-3)[:, 0], 1e-3))
        z = np.arctan2(np.hypot(d[:, 0], d[:, 1]), d[:, 2])
        p.add_family(G.ZenithAngles(a, b, z + e(1e-5)[:, 0], 1e-5))
    elif kind == "levelling":
        p.add_family(G.HeightDifferences(a, b, d[:, 2] + e(1e-3)[:, 0], 1e-3))
        for n in NAMES:
            p[n].mask[:2] = False
    elif kind == "gnss":
        p.add_family(G.Vectors(a, b, d + e(1e-3, k=3), sigma_m=1e-3))
    return p


@pytest.mark.parametrize("kind,expected", [
    ("distance", {"tx", "ty", "rz"}), ("direction", {"tx", "ty", "rz", "scale"}), ("azimuth", {"tx", "ty"}),
    ("3d", {"tx", "ty", "tz", "rz"}), ("levelling", {"tz"}), ("gnss", {"tx", "ty", "tz"})])
def test_defect_is_found_among_the_similarity_transformations(kind, expected):
    p = _network(kind)
    d = datum_defect(p)
    assert d.size == len(expected)
    assert set(d.names) == expected
    A = dense_jacobian(p, p.evaluate())
    # the defect is the whole null space of the data
    assert np.linalg.matrix_rank(A, tol=1e-7 * np.linalg.norm(A, 2)) == A.shape[1] - d.size


def test_fixed_points_remove_the_defect():
    assert datum_defect(_network("distance", fixed=("P0", "P1"))).size == 0


def test_inner_constraints_equal_pseudo_inverse_and_s_transform():
    p = _network("direction")
    defect = datum_defect(p)
    ic = p.add_family(InnerConstraints(p, defect, NAMES))
    x0 = p.get_estimate()
    res = solve(p, SolverSettings(relative_tolerance=1e-14))
    res = with_inner_constraints(res)
    x = p.get_estimate()
    # minimum norm over all point coordinates: the corrections are orthogonal to the null space at x0
    mask = datum_mask(p, NAMES)
    assert np.max(np.abs(ic.C.T @ (x - x0))) < 1e-10
    # covariance = pseudo-inverse of the data's normal matrix (inner constraints on every coordinate... and
    # the orientations are not datum parameters, so compare with the S-transformed pseudo-inverse)
    data = [e for e in p.evaluate() if e[0].group != "datum"]
    A = dense_jacobian(p, data)
    N = A.T @ A
    Npinv = np.linalg.pinv(N, rcond=1e-12)
    Gc = datum_defect(p).basis
    _, Q_ic = s_transform(np.zeros(N.shape[0]), Npinv, Gc, mask, C=ic.C)
    names = [v.name for v in p.variables if v.dim]
    labels, Q = res.joint_covariance(names)
    assert np.allclose(Q, Q_ic, atol=1e-9 * np.abs(Q_ic).max())
    # and for the point block alone the marginals agree too
    st = p.structure
    o = st.est_offset[p["P2"].index]
    assert np.allclose(res.marginals["P2"], Q_ic[o:o + 2, o:o + 2], rtol=1e-7)
    # datum-invariant results equal those of a fixed-datum adjustment (2 points fixed)
    p2 = _network("direction", fixed=())
    for n in NAMES:
        p2.value(n)[:] = p.value(n)
    for v in p2.variables:
        if v.kind == "vector":
            p2.value(v)[:] = p.value(v.name)
    p2["P0"].mask[:] = False
    p2["P1"].mask[:] = False
    res2 = solve(p2, SolverSettings(relative_tolerance=1e-14))
    assert np.isclose(res2.variance_factor, res.variance_factor, rtol=1e-6)
    d1 = np.linalg.norm(p.value("P2") - p.value("P3"))
    d2 = np.linalg.norm(p2.value("P2") - p2.value("P3"))
    assert abs(d1 / np.linalg.norm(p.value("P0") - p.value("P1")) - d2 / np.linalg.norm(
        p2.value("P0") - p2.value("P1"))) < 1e-9


def test_datum_on_too_few_points_is_refused():
    p = _network("direction")
    with pytest.raises(ObservabilityError, match="cannot fix"):
        InnerConstraints(p, datum_defect(p), ["P0"])


def test_station_network_defect_includes_station_orientation_and_position():
    """Theodolite stations sighting common points (angles only): the network floats by a translation,
    a rotation about the vertical and a scale; station orientation turns with the rotation."""
    p = Problem()
    pts = RNG.uniform([-20, -20, 0], [20, 20, 10], (6, 3))
    names = [f"T{i}" for i in range(6)]
    p.add_points(names, pts + RNG.normal(0, 0.01, pts.shape))
    stations = {"S1": [-40, -30, 1.5, 0.4], "S2": [45, -25, 1.6, -1.1], "S3": [0, 50, 1.4, 2.5]}
    for s, (x, y, z, o) in stations.items():
        p.add_station(s, station_parameters({"x": x, "y": y, "z": z, "orientation": o}))
        st = p.value(s)
        d = pts - st[:3]
        az, el = angles_from_direction(d)
        p.add_family(SightingFactors(s, names, az - o, el, 1e-5, 1e-5, name=f"sight {s}"))
    d = datum_defect(p)
    assert set(d.names) == {"tx", "ty", "tz", "rz", "scale"}
    ic = p.add_family(InnerConstraints(p, d, names))
    res = solve(p, SolverSettings(relative_tolerance=1e-14))
    res = with_inner_constraints(res)
    assert res.converged and ic.k == 5
    assert np.all(np.isfinite(res.marginals["S1"]))
