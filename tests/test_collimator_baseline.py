"""Document 001, precision angle measurement method: closed form, partials, truncation error, propagation."""

import numpy as np
import pytest
from theograph.factors.check import central_differences

from theograph.documents.doc001.baseline import (
    fit_precision_angle,
    precision_angle_partials,
    propagate_precision_angle,
    truncation_bias,
)
from theograph.errors import InputError, ObservabilityError
from theograph.units import rad_from_arcsec, rad_from_deg

F_M = 0.050
ALPHA_WIDE = np.linspace(-rad_from_deg(65.0), rad_from_deg(65.0), 30)
ALPHA_NARROW = np.linspace(-rad_from_deg(20.0), rad_from_deg(20.0), 30)


def rigorous_x(alpha, x0, f):
    """Eq (1) without distortion, written independently: x = x0 + f tan(alpha - atan(x0/f))."""
    return x0 + f * np.tan(alpha - np.arctan(x0 / f))


def test_closed_form_exact_on_linear_model_data():
    rng = np.random.default_rng(3)
    alpha = np.sort(rng.uniform(-0.6, 0.9, 25))          # asymmetric: sum tan^3 != 0
    x0, f = 37e-6, 0.0853
    t = np.tan(alpha)
    x = f * t - x0 * t ** 2                               # eq (3) with Delta = 0
    fit = fit_precision_angle(alpha, x)
    assert fit.x0_m == pytest.approx(x0, abs=1e-15)
    assert fit.f_m == pytest.approx(f, rel=1e-13)
    assert fit.prs_m2 < 1e-28


def test_closed_form_equals_lstsq_on_noisy_data():
    rng = np.random.default_rng(4)
    alpha = np.sort(rng.uniform(-0.7, 0.5, 30))
    x = rigorous_x(alpha, 80e-6, F_M) + rng.normal(0, 2e-6, alpha.size)
    t = np.tan(alpha)
    n = np.linalg.lstsq(np.stack([t, -t ** 2], axis=1), x, rcond=None)[0]
    fit = fit_precision_angle(alpha, x)
    assert fit.f_m == pytest.approx(n[0], rel=1e-12)
    assert fit.x0_m == pytest.approx(n[1], abs=1e-15)
    assert fit.prs_m2 == pytest.approx(np.sum((x - fit.f_m * t + fit.x0_m * t ** 2) ** 2), rel=1e-12)


def test_bad_input_raises():
    with pytest.raises(InputError):
        fit_precision_angle([0.1, 0.2], [1e-3, 2e-3])
    with pytest.raises(InputError):
        fit_precision_angle([0.1, 0.2, 0.3], [1e-3, 2e-3])
    with pytest.raises(ObservabilityError):
        fit_precision_angle([0.1, 0.1, 0.1], [1e-3, 1e-3, 1e-3])


# --- truncation ("theoretical") error -------------------------------------------------------------------

@pytest.mark.parametrize("alpha", [ALPHA_WIDE, ALPHA_NARROW, np.linspace(-0.2, 0.7, 17)])
@pytest.mark.parametrize("x0", [100e-6, -350e-6, 7e-6])
def test_truncation_error_of_closed_form_on_rigorous_data(alpha, x0):
    fit = fit_precision_angle(alpha, rigorous_x(alpha, x0, F_M))
    err = np.array([fit.x0_m - x0, fit.f_m - F_M])
    exact = np.array(truncation_bias(alpha, x0, F_M, exact=True))
    lead = np.array(truncation_bias(alpha, x0, F_M, exact=False))
    # exact residual formula r = (x0^2/f) t (1+t^2)/(1 + t x0/f) reproduces the error to rounding
    assert np.allclose(err, exact, rtol=1e-7, atol=1e-15)
    # the O((x0/f)^2) Taylor term predicts it up to a relative O(x0/f) remainder
    u = abs(x0) / F_M
    scale = (x0 ** 2 / F_M) * (1 + np.max(np.tan(alpha) ** 2))
    assert np.all(np.abs(err - lead) <= 10 * u * scale + 1e-16)
    # the error is of order x0^2/f (not rounding): the O(u^2) effect is real
    assert np.max(np.abs(err)) >= 0.5 * x0 ** 2 / F_M


def test_truncation_error_is_quadratic_in_offset():
    e1 = truncation_bias(ALPHA_WIDE, 100e-6, F_M)[1]
    e2 = truncation_bias(ALPHA_WIDE, 50e-6, F_M)[1]
    assert e1 / e2 == pytest.approx(4.0, rel=1e-2)


def test_rigorous_data_with_distortion_error_is_predicted():
    # one-axis radial distortion about the principal point: x = x0 + d (1 + k1 d^2), d = f tan(alpha - d_alpha)
    k1 = 2.0e3   # 1/m^2: 2.5 um at d = 10 mm
    x0 = 60e-6
    alpha = ALPHA_NARROW
    d = F_M * np.tan(alpha - np.arctan(x0 / F_M))
    x = x0 + d * (1 + k1 * d ** 2)
    fit = fit_precision_angle(alpha, x)
    t = np.tan(alpha)
    b = np.stack([t, -t ** 2], axis=1)
    r = (x0 ** 2 / F_M) * t * (1 + t ** 2) / (1 + t * x0 / F_M) + k1 * d ** 3
    pred = np.linalg.solve(b.T @ b, b.T @ r)
    assert fit.f_m - F_M == pytest.approx(pred[0], rel=1e-7)
    assert fit.x0_m - x0 == pytest.approx(pred[1], rel=1e-6, abs=1e-14)
    assert abs(fit.f_m - F_M) > 1e-6   # distortion does bias f (it is lumped into Delta)


# --- analytic partials vs numerical differentiation -------------------------------------------------------

def _numeric_partials(alpha, x, h_x=1e-9, h_a=1e-7):
    def q(a, xx):
        ft = fit_precision_angle(a, xx)
        return np.array([ft.x0_m, ft.f_m, ft.prs_m2])
    n = alpha.size
    return (central_differences(lambda xx: q(alpha, xx), x, np.full(n, h_x)),
            central_differences(lambda a: q(a, x), alpha, np.full(n, h_a)))


def test_partials_match_numerical_differentiation():
    rng = np.random.default_rng(5)
    alpha = np.sort(rng.uniform(-0.9, 0.6, 20))
    x = rigorous_x(alpha, 120e-6, F_M) + rng.normal(0, 5e-6, alpha.size)   # non-zero residuals matter
    p = precision_angle_partials(alpha, x)
    jx, ja = _numeric_partials(alpha, x)
    assert np.allclose(p.dx0_dx, jx[0], rtol=1e-6, atol=1e-9)
    assert np.allclose(p.df_dx, jx[1], rtol=1e-6, atol=1e-9)
    assert np.allclose(p.dprs_dx_m, jx[2], rtol=1e-5, atol=1e-12)
    assert np.allclose(p.dx0_dalpha_m, ja[0], rtol=1e-5, atol=1e-10)
    assert np.allclose(p.df_dalpha_m, ja[1], rtol=1e-5, atol=1e-10)
    assert np.allclose(p.dprs_dalpha_m2, ja[2], rtol=1e-4, atol=1e-14)
    # eq (9)'s parameter partials vanish at the least-squares solution (normal equations)
    scale = np.sqrt(p.dprs_dx_m @ p.dprs_dx_m)
    assert abs(p.dprs_dx0_m) < 1e-10 * scale and abs(p.dprs_df_m) < 1e-10 * scale


def test_document_printed_dx0_dx_agrees():
    rng = np.random.default_rng(6)
    alpha = np.sort(rng.uniform(-0.5, 0.8, 15))
    x = rigorous_x(alpha, -40e-6, F_M)
    t = np.tan(alpha)
    s2, s3, s4 = np.sum(t ** 2), np.sum(t ** 3), np.sum(t ** 4)
    printed = (t * s3 - t ** 2 * s2) / (s2 * s4 - s3 ** 2)     # [0085]
    assert np.allclose(precision_angle_partials(alpha, x).dx0_dx, printed, rtol=1e-12)


def _hq_dx0_dtan(t, x, corrected: bool):
    """The document's [0086]-[0091] d x0 / d tan(alpha_i) = Q_i . H; corrected or as printed."""
    s2, s3, s4 = np.sum(t ** 2), np.sum(t ** 3), np.sum(t ** 4)
    px1, px2 = np.sum(x * t), np.sum(x * t ** 2)
    big_f = -px2 * s2 + px1 * s3
    big_j = s2 * s4 - s3 ** 2
    if corrected:
        h = [-4 * big_f * s2 / big_j ** 2, (-2 * big_j * px2 - 2 * big_f * s4) / big_j ** 2, -2 * s2 / big_j,
             (3 * big_j * px1 + 6 * big_f * s3) / big_j ** 2, s3 / big_j]
        q = [t ** 3, t, x * t, t ** 2, x]
    else:
        h = [-4 * big_f * s2 / big_j ** 2, (2 * big_j * px2 - 2 * big_f * s4) / big_j ** 2, 2 * s2 / big_j,
             (3 * big_j * px1 + 6 * big_f * s3) / big_j ** 2, s3 / big_j]
        q = [t ** 3, t ** 2, x * t, t, x]
    return sum(hk * qk for hk, qk in zip(h, q))


def test_document_h_q_expression_corrected_vs_printed():
    rng = np.random.default_rng(7)
    alpha = np.sort(rng.uniform(-0.8, 0.8, 21))
    x = rigorous_x(alpha, 90e-6, F_M) + rng.normal(0, 3e-6, alpha.size)
    t = np.tan(alpha)
    ours = precision_angle_partials(alpha, x).dx0_dalpha_m
    corrected = _hq_dx0_dtan(t, x, True) * (1 + t ** 2)
    printed = _hq_dx0_dtan(t, x, False) * (1 + t ** 2)
    assert np.allclose(ours, corrected, rtol=1e-8, atol=1e-12)
    assert not np.allclose(ours, printed, rtol=1e-2)   # the printed H/Q (signs, order) is wrong


# --- error propagation eqs (7)-(9) vs Monte-Carlo ---------------------------------------------------------

@pytest.mark.parametrize("alpha,sigma_x,sigma_a_arcsec", [
    (ALPHA_WIDE, 66e-6, 2.0),      # Table 1 scenario
    (ALPHA_NARROW, 0.5e-6, 1.0),   # realistic
    (ALPHA_NARROW, 0.0, 5.0),      # angle noise only: exercises d/d alpha
])
def test_propagated_sigmas_match_monte_carlo(alpha, sigma_x, sigma_a_arcsec):
    x0 = 100e-6
    sigma_a = float(rad_from_arcsec(sigma_a_arcsec))
    x_true = rigorous_x(alpha, x0, F_M)
    sig = propagate_precision_angle(alpha, x_true, sigma_x, sigma_a)
    rng = np.random.default_rng(11)
    trials = 2000
    est = np.zeros((trials, 3))
    for k in range(trials):
        a_true = alpha + sigma_a * rng.standard_normal(alpha.size)   # table stands off the reading
        x = rigorous_x(a_true, x0, F_M) + sigma_x * rng.standard_normal(alpha.size)
        ft = fit_precision_angle(alpha, x)
        est[k] = ft.x0_m, ft.f_m, ft.prs_m2
    assert np.std(est[:, 0]) == pytest.approx(sig.sigma_x0_m, rel=0.10)
    assert np.std(est[:, 1]) == pytest.approx(sig.sigma_f_m, rel=0.10)
    # sigma_PRS of eq (9) is a linearisation of a quadratic form evaluated on noisy residuals: its mean
    # square is twice the true variance of PRS (Gaussian noise), i.e. sqrt(2) too large in sigma.
    lin = [propagate_precision_angle(alpha, rigorous_x(alpha + sigma_a * rng.standard_normal(alpha.size), x0, F_M)
                                     + sigma_x * rng.standard_normal(alpha.size), sigma_x, sigma_a).sigma_prs_m2
           for _ in range(300)]
    assert np.sqrt(np.mean(np.square(lin))) / np.std(est[:, 2]) == pytest.approx(np.sqrt(2.0), rel=0.10)


def test_table1_scenario_sigmas_match_document_magnitudes():
    x_true = rigorous_x(ALPHA_WIDE, 100e-6, F_M)
    sig = propagate_precision_angle(ALPHA_WIDE, x_true, 66e-6, float(rad_from_arcsec(2.0)))
    assert sig.sigma_x0_m == pytest.approx(7.275e-6, rel=0.02)    # Table 1 mean 7.275 um
    assert sig.sigma_f_m == pytest.approx(12.075e-6, rel=0.03)    # Table 1 mean 12.075 um


def test_sigma_ratio_bound_for_image_noise():
    # sigma_f / sigma_x0 = sqrt(sum t^4 / sum t^2) <= max |tan alpha| for equal image noise
    for half_deg in (10.0, 30.0, 50.0, 65.0):
        alpha = np.linspace(-rad_from_deg(half_deg), rad_from_deg(half_deg), 30)
        sig = propagate_precision_angle(alpha, rigorous_x(alpha, 0.0, F_M), 1e-6, 0.0)
        ratio = sig.sigma_f_m / sig.sigma_x0_m
        t = np.tan(alpha)
        assert ratio == pytest.approx(np.sqrt(np.sum(t ** 4) / np.sum(t ** 2)), rel=1e-9)
        assert ratio <= np.max(np.abs(t)) + 1e-12
    assert np.tan(rad_from_deg(58.9)) < 12.075 / 7.275 < np.tan(rad_from_deg(59.1))


def test_prs_parameter_term_readings():
    rng = np.random.default_rng(9)
    x = rigorous_x(ALPHA_NARROW, 100e-6, F_M) + rng.normal(0, 1e-6, ALPHA_NARROW.size)
    s_tot = propagate_precision_angle(ALPHA_NARROW, x, 1e-6, 1e-6, prs_parameter_terms="total")
    s_none = propagate_precision_angle(ALPHA_NARROW, x, 1e-6, 1e-6, prs_parameter_terms="none")
    s_pp = propagate_precision_angle(ALPHA_NARROW, x, 1e-6, 1e-6, prs_parameter_terms="per_point")
    assert s_tot.sigma_prs_m2 == pytest.approx(s_none.sigma_prs_m2, rel=1e-9)
    assert s_pp.sigma_prs_m2 > s_none.sigma_prs_m2
    with pytest.raises(InputError):
        propagate_precision_angle(ALPHA_NARROW, x, 1e-6, 1e-6, prs_parameter_terms="bogus")


def test_residual_scaled_sigmas_have_unit_mean_square_scale():
    rng = np.random.default_rng(10)
    sa = float(rad_from_arcsec(3.0))
    scales = []
    for _ in range(400):
        a_true = ALPHA_WIDE + sa * rng.standard_normal(ALPHA_WIDE.size)
        x = rigorous_x(a_true, 100e-6, F_M) + 20e-6 * rng.standard_normal(ALPHA_WIDE.size)
        scales.append(propagate_precision_angle(ALPHA_WIDE, x, 20e-6, sa, scale_by_residuals=True).scale)
    assert np.mean(np.square(scales)) == pytest.approx(1.0, abs=0.03)
