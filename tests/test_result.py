"""The result of a solve is a snapshot; GTSAM's indeterminate-system error is translated once; GTSAM's own
factors take part in a solve."""

import dataclasses

import gtsam
import numpy as np
import pytest
from test_solver import calibration_problem
from theograph.factors.priors import PointPriors
from theograph.factors.sighting import SightingFactors

from theograph.covariances import Covariances, _dense_covariance
from theograph.datum import InnerConstraints, datum_defect, with_inner_constraints
from theograph.errors import IndeterminateError, InputError, ObservabilityError
from theograph.graph import Problem
from theograph.model import station_parameters
from theograph.rotations import angles_from_direction
from theograph.simulate.single_station import single_station
from theograph.solver import SolverSettings, solve
from theograph.units import rad_from_arcsec


@pytest.fixture(scope="module")
def solved():
    p = calibration_problem(single_station(seed=5))
    return p, solve(p)


def test_changing_or_resolving_the_problem_leaves_an_earlier_result_unchanged(solved):
    p, res = solved
    before = {lab: res.estimate(lab) for lab in res.labels()}
    sigmas = {lab: res.sigma(lab) for lab in res.labels()}
    raw = res.family("images").raw.copy()
    w = res.statistics.w.copy()
    joint = res.joint_covariance(["S1", "S1/C1", "C1"])[1].copy()
    # move the problem, change what it estimates, add to it, and solve it again
    p.set_estimate(p.get_estimate() + 1e-3)
    p["C1"].mask[p["C1"].labels.index("C1.k1")] = False
    p.invalidate()
    p.add_point("extra", [1.0, 2.0, 3.0], fixed=True)
    res2 = solve(p)
    assert res2.estimate("C1.focal_px") != before["C1.focal_px"]
    assert {lab: res.estimate(lab) for lab in res.labels()} == before
    assert {lab: res.sigma(lab) for lab in res.labels()} == sigmas
    assert "extra" not in res.problem.by_name and "C1.k1" in res.labels()
    np.testing.assert_array_equal(res.family("images").raw, raw)
    np.testing.assert_array_equal(res.joint_covariance(["S1", "S1/C1", "C1"])[1], joint)
    # the statistics are computed from the snapshot, whenever they are first asked for
    fresh = dataclasses.replace(res)
    np.testing.assert_allclose(fresh.statistics.w, w, rtol=1e-9, atol=1e-12)


def test_the_snapshot_refuses_to_change(solved):
    _, res = solved
    snap = res.problem
    with pytest.raises(InputError, match="snapshot"):
        snap.add_point("Q", [0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="snapshot"):
        snap.set_estimate(snap.get_estimate())
    with pytest.raises(ValueError):
        snap.full[0] = 1.0
    with pytest.raises(ValueError):
        snap["S1"].mask[0] = False
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.converged = False


def test_the_snapshot_keeps_the_solves_last_linearisation():
    """The snapshot's evaluation (the solve's last, kept) is what evaluating the snapshot's values gives, its
    families the snapshot's; a mutable copy evaluates afresh every time."""
    res = solve(calibration_problem(single_station(seed=6)))
    snap = res.problem
    copy = snap.copy()

    def not_again(*args, **kwargs):
        raise AssertionError("the snapshot evaluated a family again")

    for f in snap.families:
        f.evaluate = not_again
    kept = snap.evaluate(jacobians=True, robust=False)
    assert [f for f, _, _ in kept] == snap.families
    assert all(a is b for (_, a, _), (_, b, _) in zip(kept, snap.evaluate(jacobians=True, robust=False)))
    fresh = copy.evaluate(jacobians=True, robust=False)
    assert all(a is not b for (_, a, _), (_, b, _) in zip(fresh, copy.evaluate(jacobians=True, robust=False)))
    for (_, a, wa), (_, b, wb) in zip(kept, fresh):
        np.testing.assert_array_equal(a.residual, b.residual)
        np.testing.assert_array_equal(wa, wb)
        for (ia, Ja), (ib, Jb) in zip(a.slots, b.slots, strict=True):
            np.testing.assert_array_equal(ia, ib)
            assert (Ja is None) == (Jb is None)
            if Ja is not None:
                np.testing.assert_array_equal(Ja, Jb)


def test_unit_sigma_and_correlation(solved):
    _, res = solved
    assert res.unit("S1.orientation") == "rad" and res.unit("S1.x") == "m" and res.unit("C1.focal_px") == "px"
    assert res.unit("C1.k1") == "1"
    lab = "C1.focal_px"
    assert res.sigma(lab, scaled=True) == pytest.approx(res.sigma(lab) * res.sigma0, rel=1e-12)
    labels, c = res.joint_covariance(["S1", "S1/C1", "C1"])
    i, j = labels.index("S1/C1.mount_pitch"), labels.index("C1.cy_px")
    assert res.correlation("S1/C1.mount_pitch", "C1.cy_px") == pytest.approx(c[i, j] / np.sqrt(c[i, i] * c[j, j]))
    assert res.correlation("C1.focal_px", "C1.focal_px") == pytest.approx(1.0)
    assert abs(res.correlation("S1/C1.mount_pitch", "C1.cy_px")) > 0.5  # a tilt of the camera moves cy
    with pytest.raises(InputError, match="fixed"):
        res.correlation("C1.k2", "C1.focal_px")
    with pytest.raises(InputError, match="no parameter"):
        res.unit("C1.zoom")


def test_gtsams_indeterminate_system_error_names_the_variable():
    p = Problem()
    p.add_station("T1", station_parameters({"x": 0.0}).fix(*station_parameters().names).free("x", "y"))
    rng = np.random.default_rng(1)
    pts = rng.uniform(10, 30, (4, 3))
    az, el = angles_from_direction(pts)
    for k, x in enumerate(pts):
        p.add_point(f"P{k}", x, fixed=True)
    s = rad_from_arcsec(1.0)
    # one unknown point seen along one ray only: its distance is not determined
    p.add_point("U", [5.0, 5.0, 5.0])
    az_u, el_u = angles_from_direction(np.array([[5.0, 5.0, 5.0]]))
    p.add_family(SightingFactors("T1", [f"P{k}" for k in range(4)] + ["U"], np.r_[az, az_u], np.r_[el, el_u],
                                 s, s))
    with pytest.raises(IndeterminateError, match="point 'U'") as exc:
        solve(p, SolverSettings(check_observability=False, method="gn"))
    assert exc.value.variable == "U"
    assert isinstance(exc.value, ObservabilityError)


def test_dense_covariance_fallback_equals_gtsams_marginals(solved):
    p, res = solved
    snap = res.problem
    system = snap.linear_system(snap.evaluate(jacobians=True))
    tree = Covariances.from_system(snap, system)
    dense = Covariances(None, system.scale, snap.structure.est_offset, snap.structure.dims, problem=snap,
                        dense=_dense_covariance(snap, system))
    for name in ("S1", "C1"):
        k = snap[name].key
        np.testing.assert_allclose(dense.marginal(k), tree.marginal(k), rtol=1e-7,
                                   atol=1e-12 * np.max(np.abs(tree.marginal(k))))
    keys = [snap["S1"].key, snap["C1"].key]
    np.testing.assert_allclose(dense.joint(keys), tree.joint(keys), rtol=1e-6, atol=1e-14)


def _points_problem(gtsam_prior: bool):
    """Two unknown points seen by a fixed theodolite, one tied by GTSAM's own prior (or ours)."""
    p = Problem()
    p.add_station("T1", station_parameters().fix(*station_parameters().names))
    q = np.array([[20.0, 30.0, 2.0], [-15.0, 25.0, 4.0]])
    names = ["A", "B"]
    for n, x in zip(names, q):
        p.add_point(n, x + 0.3)
    az, el = angles_from_direction(q)
    s = rad_from_arcsec(2.0)
    p.add_family(SightingFactors("T1", names, az + 1e-5, el, s, s))
    if gtsam_prior:
        noise = gtsam.noiseModel.Isotropic.Sigma(3, 0.01)
        p.add_gtsam_factor(gtsam.PriorFactorPoint3(p["A"].key, gtsam.Point3(*(q[0] + [0.01, 0, 0])), noise))
        p.add_gtsam_factor(gtsam.BetweenFactorPoint3(p["A"].key, p["B"].key, gtsam.Point3(*(q[1] - q[0])),
                                                     gtsam.noiseModel.Isotropic.Sigma(3, 0.02)))
    else:
        p.add_family(PointPriors("A", (q[0] + [0.01, 0, 0])[None], sigma_m=0.01))
        from theograph.factors.geodetic import Vectors

        p.add_family(Vectors("A", "B", (q[1] - q[0])[None], sigma_m=0.02))
    return p


def test_gtsam_factors_solve_like_the_equivalent_families():
    ours, theirs = _points_problem(False), _points_problem(True)
    r_ours, r_theirs = solve(ours), solve(theirs)
    assert r_theirs.converged
    for lab in ("A.x", "A.y", "A.z", "B.x", "B.y", "B.z"):
        assert r_theirs.estimate(lab) == pytest.approx(r_ours.estimate(lab), abs=1e-9)
        assert r_theirs.sigma(lab) == pytest.approx(r_ours.sigma(lab), rel=1e-6)
    assert r_theirs.cost == pytest.approx(r_ours.cost, rel=1e-9)


def test_datum_correction_makes_a_new_result():
    from test_network_datum import NAMES, _network  # a free 2-D network of directions

    problem = _network("direction")
    ic = problem.add_family(InnerConstraints(problem, datum_defect(problem), NAMES))
    res = solve(problem)
    corrected = with_inner_constraints(res)
    assert corrected is not res and corrected.datum == ic.describe() and res.datum == ""
    name = next(n for n in res.marginals)
    assert not np.allclose(corrected.marginals[name], res.marginals[name])
    assert with_inner_constraints(corrected) is corrected
