"""The graph and the solver: against a dense numpy solution, against GTSAM's own factors, observability,
robust kernels and bad input."""

import numpy as np
import pytest
from theograph.factors.check import central_differences
from theograph.factors.priors import PointPriors, ReadingPriors
from theograph.factors.projection import ProjectionFactors

from theograph.errors import InputError, ObservabilityError
from theograph.graph import Problem
from theograph.model.parameters import MOUNT_NAMES
from theograph.robust import kernel
from theograph.simulate.single_station import single_station
from theograph.solver import SolverSettings, solve


def calibration_problem(sc, free_station=("x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll"),
                        free_camera=("focal_px", "cx_px", "cy_px", "k1"), readings=False, robust=None,
                        reading_sigma=None, perturb=True):
    p = Problem()
    st, mt = sc.station.copy(), sc.mount.copy()
    st.fix(*st.names).free(*[n for n in free_station if n not in MOUNT_NAMES])
    mt.fix(*mt.names).free(*[n for n in free_station if n in MOUNT_NAMES])
    cam = sc.camera.copy()
    cam.fix(*cam.names).free(*free_camera)
    if perturb:
        for n in free_station:
            ps = mt if n in MOUNT_NAMES else st
            ps[n] = ps[n] + (0.05 if n in ("x", "y", "z") else 2e-3)
        cam["focal_px"] = cam["focal_px"] * 0.98
    p.add_station("S1", st)
    p.add_mount("S1", "C1", mt)
    p.add_camera("C1", cam)
    for name, x in zip(sc.point_names, sc.points):
        p.add_point(name, x, fixed=True)
    names = [sc.point_names[j] for j in sc.point]
    kw = {}
    if readings:
        rnames = [f"S1/img{i}" for i in range(len(sc.a))]
        for r, a, e in zip(rnames, sc.a, sc.e):
            p.add_readings(r, a, e)
        p.add_family(ReadingPriors(rnames, sc.a, sc.e, 2e-6))
        kw["readings"] = rnames
    if reading_sigma is not None:
        kw["reading_sigma_rad"] = reading_sigma
    p.add_family(ProjectionFactors("S1", "C1", names, sc.a, sc.e, sc.uv, sc.sigma_px, robust=robust, **kw))
    return p


def dense_gauss_newton(problem, iterations=12):
    """Independent reference: dense Jacobian by central differences, numpy least squares."""
    x = problem.get_estimate()

    def resid(xv):
        problem.set_estimate(xv)
        return np.concatenate([lin.residual.ravel() for _, lin, _ in problem.evaluate(jacobians=False)])

    for _ in range(iterations):
        r0 = resid(x)
        J = central_differences(resid, x)
        dx = np.linalg.lstsq(J, -r0, rcond=None)[0]
        x = x + dx
    problem.set_estimate(x)
    return x, np.linalg.inv(J.T @ J)


@pytest.mark.parametrize("readings", [False, True])
def test_solution_and_covariance_equal_a_dense_numpy_solution(readings):
    sc = single_station(seed=2)
    p = calibration_problem(sc, readings=readings)
    x_ref, cov_ref = dense_gauss_newton(calibration_problem(sc, readings=readings))
    res = solve(p)
    assert res.converged
    x = p.get_estimate()
    # agreement to 1e-4 of each parameter's standard deviation (the problem is ill-conditioned: k1 vs f)
    np.testing.assert_array_less(np.abs(x - x_ref), 1e-4 * np.sqrt(np.diag(cov_ref)))
    st = p.structure
    s1, c1 = p["S1"], p["C1"]
    o1, o2 = st.est_offset[s1.index], st.est_offset[c1.index]
    sd = np.sqrt(np.diag(cov_ref))

    def close(c, ref_block, i0, j0):
        scale = sd[i0:i0 + c.shape[0], None] * sd[None, j0:j0 + c.shape[1]]
        np.testing.assert_array_less(np.abs(c - ref_block) / scale, 1e-3)  # in correlation units

    close(res.marginals["S1"], cov_ref[o1:o1 + s1.dim, o1:o1 + s1.dim], o1, o1)
    close(res.marginals["C1"], cov_ref[o2:o2 + c1.dim, o2:o2 + c1.dim], o2, o2)
    labels, joint = res.joint_covariance(["S1", "C1"])
    assert joint.shape == (s1.dim + c1.dim,) * 2
    close(joint[:s1.dim, s1.dim:], cov_ref[o1:o1 + s1.dim, o2:o2 + c1.dim], o1, o2)


def test_recovers_truth_within_reported_sigmas():
    sc = single_station(seed=4)
    res = solve(calibration_problem(sc))
    for name in ("x", "y", "z", "orientation", "mount_roll"):
        var, ps = ("S1/C1", sc.mount) if name in MOUNT_NAMES else ("S1", sc.station)
        err = res.estimate(f"{var}.{name}") - ps[name]
        assert abs(err) < 4.5 * res.sigma(f"{var}.{name}"), name
    assert 0.7 < res.sigma0 < 1.3
    assert res.dof == 2 * len(sc.a) - 11


def test_inseparable_parameters_are_reported_in_words_not_split():
    sc = single_station(seed=5)
    p = calibration_problem(sc, free_station=("orientation", "mount_yaw", "mount_pitch", "mount_roll", "collimation"),
                            free_camera=("focal_px",))
    with pytest.raises(ObservabilityError) as ei:
        solve(p)
    msg = str(ei.value)
    assert "cannot separate" in msg and "S1.collimation" in msg and "S1/C1.mount_yaw" in msg
    res = solve(calibration_problem(sc, free_station=("orientation", "mount_yaw", "mount_pitch", "mount_roll",
                                                      "collimation"), free_camera=("focal_px",)),
                SolverSettings(on_deficiency="report"))
    assert np.isnan(res.sigma("S1.collimation")) and np.isnan(res.sigma("S1/C1.mount_yaw"))
    assert np.isfinite(res.sigma("S1/C1.mount_roll"))
    assert {"S1.collimation", "S1/C1.mount_yaw"} <= res.undetermined


def test_robust_kernels_resist_a_blunder():
    sc = single_station(seed=6)
    sc.uv[7] += [40.0, -25.0]
    plain = solve(calibration_problem(sc))
    for name in ("huber", "cauchy", "tukey"):
        res = solve(calibration_problem(sc, robust=kernel(name)))
        err = abs(res.estimate("S1.orientation") - sc.station["orientation"])
        err_plain = abs(plain.estimate("S1.orientation") - sc.station["orientation"])
        assert err < 0.5 * err_plain, name
        w = res.family("images").weights
        assert w[7] < 0.2 and np.median(w) > 0.7


def test_reading_noise_propagated_into_pixel_covariance():
    sc = single_station(seed=7)
    res = solve(calibration_problem(sc, reading_sigma=np.deg2rad(1 / 3600)))
    assert res.converged and res.sigma0 < 1.0  # the extra variance is accounted for


def test_bad_input_is_refused_with_a_message():
    sc = single_station(seed=1)
    p = calibration_problem(sc)
    with pytest.raises(InputError, match="uv_px contains a non-finite value"):
        bad = sc.uv.copy()
        bad[3, 1] = np.nan
        ProjectionFactors("S1", "C1", ["CP1"] * len(bad), sc.a, sc.e, bad)
    with pytest.raises(InputError, match="unknown point 'CP99'"):
        q = Problem()
        q.add_station("S1", sc.station.copy())
        q.add_mount("S1", "C1", sc.mount.copy())
        q.add_camera("C1", sc.camera.copy())
        q.add_family(ProjectionFactors("S1", "C1", ["CP99"], [0.0], [0.0], [[1.0, 2.0]]))
        solve(q)
    with pytest.raises(InputError, match="too few observations"):
        q = Problem()
        q.add_station("S1", sc.station.copy())
        q.add_mount("S1", "C1", sc.mount.copy())
        q.add_camera("C1", sc.camera.copy())
        q.add_point("CP1", sc.points[0], fixed=True)
        q.add_family(ProjectionFactors("S1", "C1", ["CP1"], sc.a[:1], sc.e[:1], sc.uv[:1]))
        solve(q)
    with pytest.raises(InputError, match="exists already"):
        p.add_point("CP1", [0, 0, 0])
    with pytest.raises(InputError, match="exactly one of"):
        PointPriors(["CP1"], sc.points[:1])


def test_a_parameter_held_mainly_by_its_prior_is_reported():
    sc = single_station(seed=5)
    p = calibration_problem(sc, free_station=("x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll"),
                            free_camera=("focal_px", "cx_px", "cy_px"))
    # along the line of sight 9 control points at one distance give the station's y only weakly
    p["S1"].params.prior("y", sc.station["y"], 1e-4)
    res = solve(p)
    words = [f for f in res.observability.findings if f.kind == "prior-dominated"]
    assert any(f.parameters == ["S1.y"] for f in words), res.observability.text()
    assert "determined mainly by its prior" in res.observability.text()
    assert res.observability.ok


def test_observability_sigmas_are_the_inverse_diagonal_on_both_paths():
    """Well determined (Cholesky path) and with a weak direction (eigenvector path): sigma = sqrt(diag H^-1)."""
    from theograph.observability import analyse_information

    rng = np.random.default_rng(3)
    J = rng.normal(size=(60, 8)) * np.array([1e3, 1.0, 1e-2, 5.0, 1.0, 1.0, 2.0, 1e4])
    H = J.T @ J
    labels, units = [f"p{i}" for i in range(8)], ["m"] * 8
    rep = analyse_information(H, labels, units)
    assert rep.ok and not rep.findings
    np.testing.assert_allclose(rep.sigmas, np.sqrt(np.diag(np.linalg.inv(H))), rtol=1e-9)
    J[:, 1] = J[:, 0] * 1e-3 + 1e-4 * rng.normal(size=60)  # p1 nearly a multiple of p0
    H = J.T @ J
    rep = analyse_information(H, labels, units)
    assert [f.kind for f in rep.findings] == ["weak"]
    np.testing.assert_allclose(rep.sigmas, np.sqrt(np.diag(np.linalg.inv(H))), rtol=1e-6)
    # the same matrix in scaled columns (parameters = c * scaled): the same report, in the parameters' units
    c = rng.uniform(1e-3, 1e3, 8)
    rep_c = analyse_information(H * c[:, None] * c[None, :], labels, units, scale=c)
    np.testing.assert_allclose(rep_c.sigmas, rep.sigmas, rtol=1e-6)  # a nearly singular H: rounding
    (f,), (f_c,) = rep.findings, rep_c.findings
    assert f_c.parameters == f.parameters
    np.testing.assert_allclose(f_c.coefficients, f.coefficients, rtol=1e-6)


def test_a_point_seen_along_one_ray_is_reported_by_name():
    sc = single_station(seed=4)
    p = calibration_problem(sc, perturb=False)
    j = sc.point[0]
    p.add_point("NEW", sc.points[j] + [0.01, 0.0, 0.0])  # unknown, imaged once: one ray, no depth
    p.add_family(ProjectionFactors("S1", "C1", ["NEW"], sc.a[:1], sc.e[:1], sc.uv[:1], sc.sigma_px,
                                   name="new point"))
    with pytest.raises(ObservabilityError, match="Point NEW is not fixed by its observations"):
        solve(p)


def test_the_quick_point_test_agrees_with_the_eigenvalues():
    """det >= NULL_TOL tr^3 proves a point fixed; the others are decided by their eigenvalues, so the
    verdict is the eigenvalue test's for fixed, singular, nearly singular and zero blocks."""
    from theograph.observability import NULL_TOL, unfixed_points

    rng = np.random.default_rng(5)
    J = rng.normal(size=(400, 4, 3)) * np.array([1.0, 30.0, 0.03])
    J[:100, :, 2] = J[:100, :, 0]  # one ray direction repeated: singular
    J[100:200, :, 2] = J[100:200, :, 0] + 1e-7 * rng.normal(size=(100, 4))  # nearly singular
    J[200:220] = 0.0  # not observed at all
    blocks = np.swapaxes(J, 1, 2) @ J
    # near the threshold (l1 / l3 = 1e-9 and 1e-11): fixed, and not fixed
    blocks = np.concatenate([blocks, np.diag([1.0, 1e-9, 0.1])[None], np.diag([1.0, 1e-11, 1.0])[None]])
    ev = np.linalg.eigvalsh(blocks)
    expected = (ev[:, -1] <= 0) | (ev[:, 0] < NULL_TOL * ev[:, -1])
    assert expected[:100].all() and expected[200:220].all() and not expected[220:400].any()
    assert not expected[400] and expected[401]
    np.testing.assert_array_equal(unfixed_points(blocks), expected)


def test_the_untaken_last_step_would_not_have_lowered_the_cost_by_the_tolerance():
    """Least squares stop when the undamped step's predicted decrease is below a tenth of the tolerance:
    the step is not taken.  Taking it must confirm the prediction; the statistics are those of the point
    the solver returns, linearised there."""
    from theograph.solver import CONVERGED_PREDICTED, marginal_covariances

    sc = single_station(seed=2)
    p = calibration_problem(sc)
    settings = SolverSettings(relative_tolerance=1e-10)
    res = solve(p, settings)
    assert res.converged and res.reason == CONVERGED_PREDICTED
    evaluated = p.evaluate(jacobians=True, robust=False)
    assert p.cost(evaluated, robust=False) == pytest.approx(res.cost, rel=1e-14)
    _, marginals = marginal_covariances(p, evaluated)
    for name, cov in res.marginals.items():
        np.testing.assert_allclose(cov, marginals[name], rtol=1e-12, atol=0)
    x = p.get_estimate()
    p.set_estimate(x + p.linear_system(evaluated).solve(0.0))
    tol = settings.relative_tolerance * res.cost + settings.absolute_tolerance
    assert res.cost - p.cost(robust=False) < 0.1 * tol
    # and against a solve to a far tighter tolerance
    tight = solve(calibration_problem(sc), SolverSettings(relative_tolerance=1e-15, absolute_tolerance=0.0))
    assert -1e-12 * res.cost <= res.cost - tight.cost < tol


def test_variance_inflation_is_the_inverse_diagonal_of_the_unit_diagonal_information_on_both_paths():
    from theograph.observability import INFLATION_LIMIT, analyse_information

    rng = np.random.default_rng(11)
    J = rng.normal(size=(80, 5)) * np.array([1e3, 1.0, 1e-2, 5.0, 1.0])
    J[:, 3] = J[:, 2] * 400.0 + 0.05 * rng.normal(size=80)  # p3 and p2 correlated: inflated variances
    H = J.T @ J
    d = np.sqrt(np.diag(H))
    want = np.diag(np.linalg.inv(H / d[:, None] / d[None, :]))
    labels, units = [f"p{i}" for i in range(5)], ["m"] * 5
    rep = analyse_information(H, labels, units)
    np.testing.assert_allclose(rep.inflation, want, rtol=1e-8)
    listed = {lab for lab, v, _ in rep.inflated()}
    assert listed == {labels[i] for i in np.flatnonzero(want >= INFLATION_LIMIT)} == {"p2", "p3"}
    assert "Variance inflated" in rep.text() and "p3" in rep.text()
    assert [e["parameter"] for e in rep.to_dict()["inflated"]] == [lab for lab, _, _ in rep.inflated()]
    # two parameters correlated by rho: an inflation of 1 / (1 - rho^2), here through the eigenvector path
    rho = 1 - 1e-8
    two = analyse_information(np.array([[1.0, rho], [rho, 1.0]]), ["a", "b"], ["m", "m"])
    assert [f.kind for f in two.findings] == ["weak"]
    np.testing.assert_allclose(two.inflation, 1 / (1 - rho**2), rtol=1e-6)


def test_the_observability_of_the_result_is_that_of_the_solution():
    from theograph.observability import analyse_with_priors

    sc = single_station(seed=4)
    p = calibration_problem(sc)
    start = analyse_with_priors(p, p.evaluate(jacobians=True))
    res = solve(p, SolverSettings())
    at_solution = analyse_with_priors(p, p.evaluate(jacobians=True))
    np.testing.assert_allclose(res.observability.sigmas, at_solution.sigmas, rtol=1e-9)
    assert not np.allclose(start.sigmas, at_solution.sigmas, rtol=1e-6)
