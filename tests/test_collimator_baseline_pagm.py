"""Document 001, PAGM on the simulated collimator bench: bench physics, procedure, consistency adjustment."""

import numpy as np
import pytest
from scipy.optimize import minimize

from theograph.documents.doc001.baseline import (
    CollimatorBench,
    consistency_adjustment,
    fit_precision_angle,
    improvement_ratio,
    make_group,
    measure_group,
    pooled_fit,
    run_pagm,
)
from theograph.documents.doc001.scenario import (
    DOCUMENT_TABLE1,
    BenchNoise,
    CollimatorCameraTruth,
    SimulatedCollimatorBench,
    format_table1,
    monte_carlo_pagm,
    realistic_scenario,
    reproduce_table1,
    table1_scenario,
)
from theograph.errors import ConvergenceError, InputError, ObservabilityError
from theograph.units import rad_from_deg

TRUTH = CollimatorCameraTruth(principal_distance_m=0.05, x0_m=0.1e-3, y0_m=-0.05e-3)


# --- bench physics ------------------------------------------------------------------------------------------

def test_bench_axis_implements_protocol():
    assert isinstance(SimulatedCollimatorBench(TRUTH).axis("x"), CollimatorBench)
    with pytest.raises(InputError):
        SimulatedCollimatorBench(TRUTH).axis("z")


@pytest.mark.parametrize("m", [0.0, 0.1e-3, -2.5e-3])
def test_bench_zero_setting_and_rigorous_image(m):
    bench = SimulatedCollimatorBench(TRUTH)
    ax = bench.axis("x")
    ax.set_zero_to_image_position(m)
    assert ax.measure_star() == pytest.approx(m, abs=1e-12)
    alpha = np.linspace(-1.0, 1.0, 9)
    xs = []
    for a in alpha:
        ax.move_to(a)
        xs.append(ax.measure_star())
    x0_rel = TRUTH.x0_m - m
    expected = m + x0_rel + TRUTH.principal_distance_m * np.tan(alpha - np.arctan(x0_rel / TRUTH.principal_distance_m))
    assert np.allclose(xs, expected, rtol=0, atol=1e-12)     # eq (1) exactly


def test_bench_y_axis_and_distortion():
    k1 = 500.0
    truth = CollimatorCameraTruth(principal_distance_m=0.05, x0_m=0.1e-3, y0_m=-0.05e-3, k1_per_m2=k1)
    bench = SimulatedCollimatorBench(truth)
    ay = bench.axis("y")
    ay.set_zero_to_image_position(0.0)
    assert ay.measure_star() == pytest.approx(0.0, abs=1e-12)
    b0 = bench.zero_rad[1]
    for b in (-0.3, 0.2, 0.5):
        ay.move_to(b)
        d = 0.05 * np.tan(b + b0)                     # a parked at its zero (0): y = y0 + f tan(b)
        xy = bench.measure_star_xy()
        assert xy[1] == pytest.approx(truth.y0_m + d * (1 + k1 * d * d), abs=1e-12)
        assert xy[0] == pytest.approx(truth.x0_m, abs=1e-12)


def test_bench_noise_levels():
    noise = BenchNoise(sigma_x_m=3e-6, sigma_alpha_rad=2e-5)
    bench = SimulatedCollimatorBench(TRUTH, noise, seed=1)
    ax = bench.axis("x")
    ax.set_zero_to_image_position(0.0)
    xs = [ax.measure_star() for _ in range(4000)]
    assert np.std(xs) == pytest.approx(3e-6, rel=0.05)
    xs = []
    for _ in range(4000):
        ax.move_to(0.0)
        xs.append(bench.image_xy(*bench.encoder_rad)[0])
    # the angle error moves the image by f sec^2 * sigma_alpha at the zero
    assert np.std(xs) == pytest.approx(0.05 * 2e-5, rel=0.05)


def test_bench_rejects_off_sensor():
    from theograph.errors import GeometryError
    truth = CollimatorCameraTruth(principal_distance_m=0.05, sensor_size_px=(1000, 1000), pixel_pitch_m=10e-6)
    bench = SimulatedCollimatorBench(truth)
    bench.axis("x").set_zero_to_image_position(0.0)
    bench.axis("x").move_to(0.05)
    assert bench.measure_star_px()[0] == pytest.approx(499.5 + 0.05 * np.tan(0.05) / 10e-6, abs=1e-6)
    bench.axis("x").move_to(0.2)           # 10 mm off-axis on a 5 mm half-width sensor
    with pytest.raises(GeometryError):
        bench.measure_star_xy()


# --- PAGM procedure -----------------------------------------------------------------------------------------

def test_pagm_terminates_and_converges_realistic():
    sc = realistic_scenario()
    res = run_pagm(sc.make_bench(seed=21).axis("x"), sc.pagm_settings(max_groups=200))
    assert res.terminated
    assert len(res.groups) >= 2
    assert res.groups[-1].change_m <= sc.xi_m
    assert all(g.change_m > sc.xi_m for g in res.groups[1:-1])
    # group t+1 was zeroed on group t's principal point
    for g0, g1 in zip(res.groups, res.groups[1:]):
        assert g1.zero_position_m == pytest.approx(g0.x0_m, abs=1e-15)
    adj = res.adjustment
    assert adj.converged
    n_g = len(res.groups)
    sig_x0 = np.mean([g.sigmas.sigma_x0_m for g in res.groups]) / np.sqrt(n_g)
    sig_f = np.mean([g.sigmas.sigma_f_m for g in res.groups]) / np.sqrt(n_g)
    assert abs(res.x0_m - sc.x0_m) < 4.5 * sig_x0 * 1.2
    assert abs(res.f_m - sc.principal_distance_m) < 4.5 * sig_f * 1.2


def test_pagm_two_axes():
    sc = realistic_scenario()
    bench = sc.make_bench(seed=5)
    rx = run_pagm(bench.axis("x"), sc.pagm_settings(fixed_groups=4))
    ry = run_pagm(bench.axis("y"), sc.pagm_settings(fixed_groups=4))
    s = rx.sigma_x0_mean_m / 2.0
    assert abs(rx.x0_m - sc.x0_m) < 5 * s
    assert abs(ry.x0_m - sc.y0_m) < 5 * s
    assert abs(ry.f_m - sc.principal_distance_m) < 5 * ry.sigma_f_mean_m / 2.0


def test_pagm_no_termination_raises_or_reports():
    sc = table1_scenario()
    with pytest.raises(ConvergenceError):
        run_pagm(sc.make_bench(seed=3).axis("x"), sc.pagm_settings(xi_m=1e-12, max_groups=3))
    res = run_pagm(sc.make_bench(seed=3).axis("x"),
                   sc.pagm_settings(xi_m=1e-12, max_groups=3, require_termination=False))
    assert not res.terminated and len(res.groups) == 3
    with pytest.raises(InputError):
        run_pagm(sc.make_bench(1).axis("x"), sc.pagm_settings(fixed_groups=1))


def test_noise_free_pagm_removes_truncation_error():
    # noise-free bench, principal point 300 um off the CCD centre: group 1 carries the O(x0^2/f) error,
    # re-zeroing on x0_1 shrinks it quadratically, which is PAGM's first claim.
    truth = CollimatorCameraTruth(principal_distance_m=0.05, x0_m=0.3e-3)
    bench = SimulatedCollimatorBench(truth)
    alpha = np.linspace(-rad_from_deg(40), rad_from_deg(40), 30)
    errs = []
    zero = 0.0
    for _ in range(3):
        a, x = measure_group(bench.axis("x"), zero, alpha)
        ft = fit_precision_angle(a, x)
        errs.append((zero + ft.x0_m - truth.x0_m, ft.f_m - truth.principal_distance_m))
        zero = zero + ft.x0_m
    errs = np.abs(np.array(errs))
    assert errs[0, 1] > 1e-6                # 0.3 mm off-centre: > 1 um error in f
    assert errs[1, 1] < 1e-4 * errs[0, 1]   # after one re-zero it is gone
    assert errs[2, 1] <= errs[1, 1] + 1e-15


# --- consistency adjustment ---------------------------------------------------------------------------------

def _table1_groups(seed=1, n=4):
    sc = table1_scenario()
    return run_pagm(sc.make_bench(seed).axis("x"), sc.pagm_settings(fixed_groups=n)).groups


def _objective(groups, x0, f):
    tot = 0.0
    for g in groups:
        t = np.tan(g.alpha_rad)
        d = g.x_rel_m - f * t + (x0 - g.zero_position_m) * t ** 2
        tot += g.p_e * (d @ d - g.prs_m2) ** 2
    return tot


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_consistency_minimiser_is_independent_optimum_and_solves_eq13(seed):
    groups = _table1_groups(seed)
    adj = consistency_adjustment(groups, method="minimise")
    assert adj.converged
    # eq (13): A^T P W = 0 at the solution
    g = adj.a.T @ (adj.p_e * adj.w_change_m2)
    assert np.all(np.abs(g) <= 1e-9 * np.abs(adj.a.T) @ (adj.p_e * np.abs(adj.w_change_m2)))
    # independent optimiser
    s = 1e-6
    phi0 = _objective(groups, adj.x0_bar_m, adj.f_bar_m)
    r = minimize(lambda z: _objective(groups, adj.x0_bar_m + s * z[0], adj.f_bar_m + s * z[1]) / phi0,
                 np.zeros(2), method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-15, "maxiter": 4000})
    assert adj.x0_m == pytest.approx(adj.x0_bar_m + s * r.x[0], abs=1e-11)
    assert adj.f_m == pytest.approx(adj.f_bar_m + s * r.x[1], abs=1e-11)
    assert np.all(adj.w_change_m2 >= 0)     # W_t: each group's PRS can only grow away from its own optimum


def _gn_map(groups, n):
    """One Gauss-Newton step of [0142] from n = (X0, F), written independently of the module."""
    rows, e, p = [], [], []
    for g in groups:
        t = np.tan(g.alpha_rad)
        d = g.x_rel_m - n[1] * t + (n[0] - g.zero_position_m) * t ** 2
        rows.append([2 * np.sum(d * t ** 2), -2 * np.sum(d * t)])
        e.append(g.prs_m2 - d @ d)
        p.append(g.p_e)
    a, e, p = np.array(rows), np.array(e), np.array(p)
    return n + np.linalg.solve(a.T @ (p[:, None] * a), a.T @ (p * e))


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_document_iteration_fixed_point_is_repelling(seed):
    groups = _table1_groups(seed)
    best = consistency_adjustment(groups, method="minimise")
    n_star = np.array([best.x0_m, best.f_m])
    assert np.allclose(_gn_map(groups, n_star), n_star, rtol=0, atol=1e-12)    # a fixed point ...
    jac = np.zeros((2, 2))
    for k in range(2):
        h = np.zeros(2)
        h[k] = 1e-9
        jac[:, k] = (_gn_map(groups, n_star + h) - _gn_map(groups, n_star - h)) / 2e-9
    assert np.max(np.abs(np.linalg.eigvals(jac))) > 1.0                      # ... that repels
    lit = consistency_adjustment(groups, method="iterate", max_iter=300)
    assert not lit.converged


def test_consistency_weighted_means_eq12():
    groups = _table1_groups(2)
    adj = consistency_adjustment(groups, method="single_step")
    px = np.array([g.p_x for g in groups])
    assert adj.x0_bar_m == pytest.approx(np.sum(px * [g.x0_m for g in groups]) / np.sum(px), abs=1e-15)
    # first E_t = PRS_t - PRS_bar_t <= 0 (PRS_t is group t's minimum)
    assert np.all(adj.e_m2 <= 1e-20)
    with pytest.raises(ObservabilityError):
        consistency_adjustment(groups[:1])
    with pytest.raises(InputError):
        consistency_adjustment(groups, method="newton")


def test_pooled_fit_frames():
    # noise-free linear-model data in two frames must pool to the exact values
    t_alpha = np.linspace(-0.5, 0.5, 11)
    t = np.tan(t_alpha)
    x0c, f = 0.1e-3, 0.05
    sc = realistic_scenario()
    settings = sc.pagm_settings()
    settings.sigma_x_m = 1e-6
    gs = []
    for k, m in enumerate((0.0, 0.08e-3)):
        x_rel = f * t - (x0c - m) * t ** 2 + 1e-9 * np.cos(7 * t_alpha + k)
        gs.append(make_group(k + 1, m, t_alpha, x_rel, settings, 0.0))
    x0p, fp = pooled_fit(gs)
    assert x0p == pytest.approx(x0c, abs=1e-8) and fp == pytest.approx(f, abs=1e-8)
    for g in gs:
        assert g.x0_m == pytest.approx(x0c, abs=1e-8)


def test_improvement_ratio_matches_document_arithmetic():
    d = DOCUMENT_TABLE1
    assert np.mean(d["sigma_x0_um"]) == pytest.approx(d["sigma_x0_mean_um"], abs=1e-9)
    assert np.mean(d["sigma_f_um"]) == pytest.approx(d["sigma_f_mean_um"], abs=1e-9)
    assert 100 * improvement_ratio(d["u_x0_um"], d["sigma_x0_mean_um"]) == pytest.approx(d["v_percent"], abs=0.1)
    assert 100 * improvement_ratio(d["u_f_um"], d["sigma_f_mean_um"]) == pytest.approx(d["lambda_percent"], abs=0.1)


def test_reproduce_table1_structure():
    rep = reproduce_table1(seed=1)
    assert len(rep.rows) == 4
    assert rep.rows[0].xi_um == pytest.approx(100.0, abs=30.0)       # 0.1 mm offset of the principal point
    assert rep.sigma_x0_mean_um == pytest.approx(7.275, rel=0.03)
    assert rep.sigma_f_mean_um == pytest.approx(12.075, rel=0.03)
    text = format_table1(rep)
    assert "u_X0" in text and "243.2" in text


def test_monte_carlo_pagm_scatter_vs_reported_precision():
    mc = monte_carlo_pagm(table1_scenario(), n_trials=300, seed=99)
    s = mc.summary()
    # per-group sigmas of eqs (7)-(8) are right
    assert s["std_group_x0_um"] == pytest.approx(s["mean_group_sigma_x0_um"], rel=0.08)
    # 4 equal groups cannot beat sigma/sqrt(4): the pooled fit is at that bound, PAGM is no better
    assert s["std_X0_pooled_um"] == pytest.approx(s["mean_group_sigma_x0_um"] / 2, rel=0.1)
    assert s["std_X0_pagm_um"] >= 0.97 * s["std_X0_pooled_um"]
    # the document's u_X0 = 2.12 um for sigma_x0 ~ 7.3 um (v = 243 %) is below that bound ...
    assert 2.12 < 0.7 * s["std_X0_pagm_um"]
    # ... and the formal u of the adjustment is not the scatter (it is an order of magnitude off)
    assert s["median_u_X0_formal_um"] > 3 * s["std_X0_pagm_um"]


@pytest.mark.slow
def test_stopping_rule_needs_many_groups_in_table1_scenario():
    # xi = 0.5 um against per-group sigma_x0 ~ 7 um: termination waits for a lucky agreement
    mc = monte_carlo_pagm(table1_scenario(), n_trials=200, seed=5, n_groups=None, max_groups=400)
    s = mc.summary()
    assert s["fraction_terminated"] == 1.0
    assert s["mean_n_groups"] > 12
    assert np.mean(mc.n_groups == 4) < 0.1
