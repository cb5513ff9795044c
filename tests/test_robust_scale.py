"""Robust estimation with the residual scale estimated from the data (theograph.robust): the scale's
constants, the kernels' cost and weight under a scale, blunders among good data (scale near the simulated
noise, no warning), a wrong model (the informative rows down-weighted, and a warning), the fallback to the
a-priori scale, the project-file key and the command line."""

import math

import numpy as np
import pytest
from test_solver import calibration_problem
from theograph.factors.check import central_differences
from theograph.factors.projection import ProjectionFactors

from theograph.errors import InputError
from theograph.graph import Problem
from theograph.model import camera_parameters, mount_parameters, project, readings_for_pixel, station_parameters
from theograph.model.parameters import split_station_values
from theograph.project.run import format_robust
from theograph.results import result_to_dict
from theograph.reweighting import robust_adjustment
from theograph.robust import (
    A_PRIORI,
    DOWNWEIGHTED,
    ESTIMATED,
    MIN_SCALE_OBSERVATIONS,
    WARN_FRACTION,
    kernel,
    norm_median,
)
from theograph.simulate.single_station import single_station
from theograph.solver import solve


def test_the_scale_constants_are_the_medians_of_gaussian_residual_norms():
    assert 1.0 / norm_median(1) == pytest.approx(1.482602, abs=1e-6)  # the MAD factor
    assert norm_median(2) == pytest.approx(math.sqrt(2.0 * math.log(2.0)), rel=1e-12)  # Rayleigh median
    rng = np.random.default_rng(3)
    for m in (1, 2, 3):
        x = rng.standard_normal((400_000, m))
        assert np.median(np.linalg.norm(x, axis=1)) == pytest.approx(norm_median(m), rel=5e-3)


@pytest.mark.parametrize("name", ["huber", "cauchy", "tukey"])
def test_a_scaled_kernel_is_the_kernel_of_the_scaled_residual(name):
    base, scaled = kernel(name), kernel(name).with_scale(0.37)
    s = np.linspace(0.01, 8.0, 200)
    np.testing.assert_allclose(scaled.weight(s), base.weight(s / 0.37), rtol=1e-15)
    np.testing.assert_allclose(scaled.rho(s), 0.37**2 * base.rho(s / 0.37), rtol=1e-15)
    # weight = rho'(s) / s: least squares near zero, the scale only moves where the kernel bends
    drho = np.diag(central_differences(scaled.rho, s, 1e-6))
    np.testing.assert_allclose(drho / s, scaled.weight(s), rtol=1e-6, atol=1e-9)
    assert scaled.rho(np.array([1e-4]))[0] == pytest.approx(0.5e-8, rel=1e-6)
    with pytest.raises(InputError, match="scaling"):
        kernel(name, scaling="fixed")


def _blundered_station(seed: int, n_blunders: int = 12):
    """441 images (49 points x 9 placements) with 0.3 px noise, 12 of them off by about 30 px, and the
    a-priori image sigma twice the noise (0.6 px): the right scale is 0.5."""
    sc = single_station(seed=seed, sigma_px=0.3, n_points=49, placements=9)
    rng = np.random.default_rng(100 + seed)
    bad = rng.choice(len(sc.uv), n_blunders, replace=False)
    sc.uv[bad] += rng.choice([-1.0, 1.0], (n_blunders, 2)) * rng.uniform(20.0, 40.0, (n_blunders, 2))
    sc.sigma_px = 0.6
    return sc, bad


@pytest.mark.parametrize("name", ["huber", "cauchy", "tukey"])
def test_blunders_among_good_data_are_downweighted_and_the_scale_is_the_noise(name):
    sc, bad = _blundered_station(seed=1)
    res = solve(calibration_problem(sc, robust=kernel(name)))
    assert res.converged
    (g,) = res.robust
    assert g.group == "image" and g.scaling == ESTIMATED and g.n_observations == 441
    # the simulated noise over the a-priori sigma is 0.3 / 0.6; the median of 441 norms is good to ~3.4 %
    assert g.scale == pytest.approx(0.5, rel=0.10)
    w = res.family("images").weights
    assert np.all(w[bad] < DOWNWEIGHTED)
    assert g.n_downweighted == np.count_nonzero(w < DOWNWEIGHTED) and g.fraction <= WARN_FRACTION
    assert g.warning == ""
    # with the a-priori scale the same kernel's threshold is twice as wide in noise units
    fixed = solve(calibration_problem(sc, robust=kernel(name, scaling=A_PRIORI))).robust[0]
    assert fixed.scaling == A_PRIORI and fixed.scale == 1.0 and fixed.n_downweighted <= g.n_downweighted


def test_the_scale_is_re_estimated_while_iterating():
    sc, _ = _blundered_station(seed=2)
    res = solve(calibration_problem(sc, robust=kernel("tukey")))
    # the least-squares residuals (the blunders spread into them) give a larger scale than the final one
    ls = solve(calibration_problem(sc))
    norms = np.linalg.norm(ls.family("images").whitened, axis=1)
    first = np.median(norms) / norm_median(2) * math.sqrt(ls.n_rows / ls.dof)
    assert res.robust[0].scale < 0.97 * first
    final = np.linalg.norm(res.family("images").whitened, axis=1)
    assert res.robust[0].scale == pytest.approx(np.median(final) / norm_median(2) * math.sqrt(res.n_rows / res.dof),
                                                rel=2e-3)


# ----- a wrong model: an azimuth-encoder scale error the model holds at zero --------------------------------------
TRUTH = {"x": 1.20, "y": -0.80, "z": 1.55, "orientation": 0.35, "mount_pitch": 0.012, "mount_yaw": -0.018,
         "mount_roll": 0.007}


def _scale_error_scene(seed: int, scale_a: float, sigma_px: float = 0.3):
    """25 control points in a narrow cluster 60 m ahead (pan within +-2 deg) and 6 far to the sides (pan
    70-115 deg away), each imaged at 3 places in the frame; the azimuth encoder reads ``1 / (1 + scale_a)`` of
    the angle.  The informative rows are the far points' 18 of 93: only they show the scale error."""
    rng = np.random.default_rng(seed)
    sv, mv = split_station_values(TRUTH)
    st, mt = station_parameters(sv), mount_parameters(mv)
    cam = camera_parameters({"focal_px": 6000.0, "cx_px": 652.0, "cy_px": 498.0})
    near = np.column_stack([rng.uniform(-2, 2, 25), np.full(25, 60.0), rng.uniform(-3, 6, 25)])
    ang = rng.uniform(1.2, 2.0, 6) * rng.choice([-1, 1], 6)
    far = 40.0 * np.column_stack([np.sin(ang), np.cos(ang), rng.uniform(-0.2, 0.3, 6)])
    pts = np.vstack([near, far]) + np.array([TRUTH["x"], TRUTH["y"], TRUTH["z"]])
    place = np.array([[640.0, 512.0], [300.0, 300.0], [980.0, 724.0]])
    idx = np.repeat(np.arange(len(pts)), len(place))
    target = np.tile(place, (len(pts), 1)) + rng.normal(0, 5, (len(idx), 2))
    S, M, C = (np.repeat(p.values[None], len(idx), 0) for p in (st, mt, cam))
    a, e = readings_for_pixel(S, M, C, pts[idx], target)
    a = np.angle(np.exp(1j * a))  # readings in (-pi, pi]
    uv = project(S, M, C, a, e, pts[idx], jacobians=False).uv + rng.normal(0, sigma_px, (len(idx), 2))
    far_rows = np.arange(len(idx)) >= 25 * len(place)
    return (st, mt, cam, pts, idx, a / (1.0 + scale_a), e, uv, sigma_px), far_rows


def _scale_error_problem(scene, robust, free_scale: bool = False) -> Problem:
    st, mt, cam, pts, idx, a, e, uv, sigma_px = scene
    st, mt, cam = st.copy(), mt.copy(), cam.copy()
    st.fix(*st.names).free("orientation", *(("scale_a",) if free_scale else ()))
    mt.fix(*mt.names).free("mount_pitch", "mount_roll")
    cam.fix(*cam.names).free("focal_px")
    p = Problem()
    p.add_station("S1", st)
    p.add_mount("S1", "C1", mt)
    p.add_camera("C1", cam)
    names = [f"P{i}" for i in range(len(pts))]
    p.add_points(names, pts, fixed=True)
    p.add_family(ProjectionFactors("S1", "C1", [names[j] for j in idx], a, e, uv, sigma_px, robust=robust,
                                   name="images"))
    return p


def test_a_wrong_model_downweights_the_informative_rows_and_says_so():
    scene, far = _scale_error_scene(seed=0, scale_a=1e-3)
    ls = solve(_scale_error_problem(scene, None))
    assert ls.sigma0 > 5.0  # least squares shows the model error...
    res = solve(_scale_error_problem(scene, kernel("tukey")))
    (g,) = res.robust
    w = res.family("images").weights
    # ...and Tukey hides it: exactly the far points' rows, those that show the scale error, are rejected
    assert np.all(w[far] < DOWNWEIGHTED) and np.count_nonzero(w[~far] < DOWNWEIGHTED) <= 4
    assert g.scaling == ESTIMATED and g.n_downweighted >= 18 and g.fraction > WARN_FRACTION
    assert "down-weighted" in g.warning and "model may not fit" in g.warning
    text = format_robust(result_to_dict(res, observations=False))
    assert "Robust estimation:" in text and f"WARNING: {g.warning}" in text
    # With the scale error free the model fits: the scale is the noise, the far rows are kept, no warning.
    right = solve(_scale_error_problem(scene, kernel("tukey"), free_scale=True))
    assert right.estimate("S1.scale_a") == pytest.approx(1e-3, rel=0.02)
    assert right.robust[0].scale == pytest.approx(1.0, rel=0.15) and right.robust[0].warning == ""
    # (about 4 % of 2-D Gaussian residual norms lie beyond Tukey's weight 0.5: one of the 18 rows here)
    assert np.count_nonzero(right.family("images").weights[far] < DOWNWEIGHTED) <= 2


def test_few_observations_use_the_a_priori_scale_and_say_why():
    sc = single_station(seed=4, n_points=3, placements=5)  # 15 images
    res = solve(calibration_problem(sc, robust=kernel("huber"), free_camera=("focal_px",)))
    (g,) = res.robust
    assert g.n_observations == 15 < MIN_SCALE_OBSERVATIONS
    assert g.scaling == A_PRIORI and g.scale == 1.0 and "too few to estimate the scale" in g.note


def test_robust_adjustment_reports_the_groups():
    sc, bad = _blundered_station(seed=3)
    rob = robust_adjustment(calibration_problem(sc), "cauchy")
    assert rob.groups[0].scale == pytest.approx(0.5, rel=0.10) and rob.warnings == []
    assert set(bad) <= set(rob.downweighted.tolist())
    fixed = robust_adjustment(calibration_problem(sc), "cauchy", scaling=A_PRIORI)
    assert fixed.groups[0].scaling == A_PRIORI and fixed.groups[0].scale == 1.0


def test_the_report_gives_each_robust_groups_scale_where_it_describes_the_robust_settings(tmp_path):
    from test_report_content import page_text, table_rows

    from theograph.report import render_report

    sc, _ = _blundered_station(seed=1)
    res = solve(calibration_problem(sc, robust=kernel("huber")))
    (g,) = res.robust
    _, page = render_report(result_to_dict(res, observations=False))
    start = page.index('id="statistics"')
    stats = page[start:page.index("</section>", start)]
    assert "Robust estimation" in page_text(stats)
    (row,) = table_rows(stats, "robust")
    assert row[0] == "image" and row[1] == g.kernel and row[3] == "estimated from the residuals"
    assert float(row[2]) == pytest.approx(g.scale, rel=1e-3) and 0.4 < float(row[2]) < 0.6  # noise 0.3 / sigma 0.6
    assert row[4:6] == [str(g.n_observations), str(g.n_downweighted)]
    # without robust kernels the report has no such table
    _, plain = render_report(result_to_dict(solve(calibration_problem(sc)), observations=False))
    assert "Robust estimation" not in page_text(plain)
