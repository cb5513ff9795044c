"""Document 000 baseline: model matrices, projection, distortion and the document's Jacobians."""

import numpy as np
import pytest
from theograph.factors.check import central_differences

from theograph.documents.doc000 import baseline as qc
from theograph.documents.doc000.scenario import (
    QuasiConcentricScenarioSettings,
    make_quasi_concentric_scenario,
)
from theograph.errors import GeometryError, InputError

RNG = np.random.default_rng(20120705)
ANGLES = RNG.uniform(-1.2, 1.2, size=7)


# Matrices exactly as printed in eqs (6), (9) and (32).
def printed_R_a(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def printed_R_e(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def printed_R_rho(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def printed_dR_a(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[-s, 0, c], [0, 0, 0], [-c, 0, -s]])


def printed_dR_e(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[-s, c, 0], [-c, -s, 0], [0, 0, 0]])


def printed_dR_rho(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[0, 0, 0], [0, -s, -c], [0, c, -s]])


@pytest.mark.parametrize("t", ANGLES)
def test_elementary_rotations_equal_printed_matrices(t):
    assert np.allclose(qc.rot_a(t), printed_R_a(t), atol=1e-15)
    assert np.allclose(qc.rot_e(t), printed_R_e(t), atol=1e-15)
    assert np.allclose(qc.rot_rho(t), printed_R_rho(t), atol=1e-15)
    # The identities the document uses below eq (9).
    assert np.allclose(qc.rot_a(t).T, qc.rot_a(-t))
    assert np.allclose(qc.rot_e(t).T, qc.rot_e(-t))


def test_axis_swap_is_proper_rotation_and_batched_rotations():
    assert np.allclose(qc.R_I @ qc.R_I.T, np.eye(3))
    assert np.isclose(np.linalg.det(qc.R_I), 1.0)
    batch = qc.rot_e(ANGLES)
    assert batch.shape == (len(ANGLES), 3, 3)
    assert np.allclose(batch[3], printed_R_e(ANGLES[3]))


@pytest.mark.parametrize("t", ANGLES[:4])
def test_printed_eq32_derivatives_are_correct(t):
    h = 1e-6
    for fn, dfn, printed in ((qc.rot_a, qc.d_rot_a, printed_dR_a), (qc.rot_e, qc.d_rot_e, printed_dR_e),
                             (qc.rot_rho, qc.d_rot_rho, printed_dR_rho)):
        numeric = (fn(t + h) - fn(t - h)) / (2 * h)
        assert np.allclose(dfn(t), printed(t), atol=1e-15)
        assert np.allclose(printed(t), numeric, atol=1e-9)


def test_derivation_eq10_to_eq15_and_eq19():
    """Chain R_TiCi R_T0Ti R_W'T0 of eqs (5), (10)-(14) equals eq (15) with alpha=Ta, beta=Te+Ce, gamma=Ca."""
    Ta, Te, Ca, Ce, rho, A, E = ANGLES
    Ra, Re = qc.rot_a, qc.rot_e
    R_wp_t0 = Re(Te) @ Ra(Ta)                                       # eq (5), document's R_{W'T0}
    R_wp_c0p = Re(Te + Ce) @ Ra(Ta + Ca)                           # eq (7)
    R_t0_c0p = R_wp_c0p @ R_wp_t0.T                                # eq (10), first form
    assert np.allclose(R_t0_c0p, Re(Te + Ce) @ Ra(Ca) @ Re(-Te))   # eq (10), second form
    R_t0_c0 = qc.R_I @ qc.rot_rho(rho) @ R_t0_c0p                  # eq (11) with R_rho (printed: "R_a")
    R_t0_ti = Re(E + Te) @ Ra(A) @ Re(-Te)                         # eq (13)
    chain = R_t0_c0 @ R_t0_ti @ R_wp_t0                            # eq (14) derivation
    eq15 = qc.rotation_c_wp(Ta, Te + Ce, Ca, rho, np.array([A]), np.array([E]))[0]
    assert np.allclose(chain, eq15, atol=1e-14)
    # eq (19): R = R_G0C0 R_G0Gi R_W'G0, and the hand-eye relation R_C0Ci = R_G0C0 R_G0Gi R_G0C0^T.
    R_c0_g0 = qc.rotation_c0_g0(Te + Ce, Ca, rho)
    assert np.allclose(R_c0_g0 @ qc.rotation_gi_g0(A, E) @ Ra(Ta), eq15, atol=1e-14)
    R_c0_wp = qc.rotation_c_wp(Ta, Te + Ce, Ca, rho, np.array([0.0]), np.array([0.0]))[0]
    assert np.allclose(eq15 @ R_c0_wp.T, R_c0_g0 @ qc.rotation_gi_g0(A, E) @ R_c0_g0.T, atol=1e-14)


def test_camera_frame_is_right_down_forward():
    """With all angles and readings zero the camera looks along +X_W; +Z_W is image right, +Y_W (up) is up."""
    p = qc.Doc000Params(1000.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(3))
    pts = np.array([[100.0, 0, 0], [100.0, 0, 1.0], [100.0, 1.0, 0]])
    uv = qc.project_doc000(p, pts, np.zeros(3), np.zeros(3), (500.0, 400.0))
    assert np.allclose(uv[0], (500, 400))
    assert np.allclose(uv[1], (510, 400))
    assert np.allclose(uv[2], (500, 390))
    # Positive readings turn the view clockwise (towards +Z) and up (towards +Y), eq (6).
    uv = qc.project_doc000(p, pts[:1], np.array([0.01]), np.array([0.0]), (500.0, 400.0))
    assert uv[0, 0] < 500
    uv = qc.project_doc000(p, pts[:1], np.array([0.0]), np.array([0.01]), (500.0, 400.0))
    assert uv[0, 1] > 400


def test_distortion_inverse_and_limits():
    m = RNG.uniform(-0.05, 0.05, size=(50, 2))
    for k in (-3.0, 0.0, 0.46, 5.0):
        d = qc.distorted_from_ideal(m, k)
        assert np.allclose(d * (1 - k * np.sum(d * d, axis=1, keepdims=True)), m, atol=1e-16, rtol=0)
    with pytest.raises(GeometryError, match="no solution"):
        qc.distorted_from_ideal(np.array([[0.5, 0.0]]), 2.0)


def test_projection_errors():
    p = qc.Doc000Params(1000.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.zeros(3))
    with pytest.raises(GeometryError, match="behind"):
        qc.project_doc000(p, np.array([[-10.0, 0, 0]]), [0.0], [0.0], (0, 0))
    with pytest.raises(InputError):
        qc.Doc000Params.from_vector(np.zeros(8))
    with pytest.raises(InputError, match="inconsistent"):
        qc.Doc000Observations(np.zeros((3, 3)), np.zeros((2, 2)), np.zeros(3), np.zeros(3), np.zeros(2))


def _generic_setup(k=0.46, noise=0.3):
    s = QuasiConcentricScenarioSettings(k=k, angles_deg=(-12.0, 7.0, 25.0, -40.0), o_c_m=(0.3, -0.2, 0.1),
                                        image_noise_px=noise)
    return make_quasi_concentric_scenario(s, rng=7)


def test_pointing_puts_points_on_target_with_distortion():
    sc = _generic_setup(noise=0.0)
    targets = sc.principal_point + np.tile(np.asarray(sc.settings.placements_px), (9, 1))
    assert np.allclose(sc.uv_true, targets, atol=1e-9, rtol=0)


def test_document_residual_is_zero_on_consistent_projection():
    """project_doc000 is the exact inverse of the residual's distortion model, also with k != 0."""
    sc = _generic_setup(noise=0.0)
    r, J = qc.residuals_doc000(sc.truth, sc.exact_observations())
    assert r.shape == (45, 2) and J.shape == (45, 2, 9)
    assert np.max(np.abs(r)) < 1e-9


def test_residual_jacobian_matches_numerical_differentiation():
    sc = _generic_setup()
    obs = sc.observations()
    p = sc.truth.as_vector() + np.array([30.0, 0.2, 1e-3, -2e-3, 1e-3, 3e-3, 0.02, -0.01, 0.03])
    r, J = qc.residuals_doc000(p, obs)
    steps = np.array([1e-2, 1e-5, 1e-7, 1e-7, 1e-7, 1e-7, 1e-5, 1e-5, 1e-5])
    Jn = central_differences(lambda q: qc.residuals_doc000(q, obs)[0], p, steps)
    col_scale = np.max(np.abs(J), axis=(0, 1))
    assert np.all(np.max(np.abs(J - Jn), axis=(0, 1)) <= 1e-6 * col_scale)
    # The distortion term takes d from the measured point, so it moves with the measurement.
    obs2 = qc.Doc000Observations(obs.points_w, obs.uv + 1.0, obs.enc_az, obs.enc_el, obs.principal_point)
    r2, _ = qc.residuals_doc000(p, obs2)
    assert not np.allclose(r2, r - 1.0, atol=1e-6)


def test_eq27_holds_only_if_d_is_from_the_measured_point():
    """If d in eq (24) were the reprojected point (as the text after eq 32 says), d xbar/df would be d itself,
    not eq (27)'s X_c/Z_c - 2 k d |d|^2."""
    sc = _generic_setup(k=5.0, noise=0.0)
    obs = sc.exact_observations()
    t = sc.truth.as_vector()
    h = 1e-3
    tp, tm = t.copy(), t.copy()
    tp[0] += h
    tm[0] -= h
    args = (obs.points_w, obs.enc_az, obs.enc_el, obs.principal_point)
    numeric = (qc.project_doc000(tp, *args) - qc.project_doc000(tm, *args)) / (2 * h)
    d = (obs.uv - obs.principal_point) / t[0]
    assert np.allclose(numeric, d, atol=1e-9)
    _, J = qc.residuals_doc000(t, obs)
    assert np.max(np.abs(J[:, :, 0] - numeric)) > 1e-5


def test_alpha_and_gamma_inseparable_at_constant_elevation():
    """R_a(gamma) R_e(0) R_a(A) R_a(alpha) depends on alpha + gamma only: the Jacobian loses rank."""
    sc = _generic_setup(noise=0.0)
    obs = sc.exact_observations()
    flat = qc.Doc000Observations(obs.points_w, obs.uv, obs.enc_az, np.zeros(len(obs)), obs.principal_point)
    _, J = qc.residuals_doc000(sc.truth, flat)
    assert np.allclose(J[:, :, 2], J[:, :, 4], atol=1e-9)
    _, J = qc.residuals_doc000(sc.truth, obs)
    Jm = J.reshape(-1, 9) / np.linalg.norm(J.reshape(-1, 9), axis=0)
    assert np.linalg.svd(Jm, compute_uv=False)[-1] > 1e-3


def test_angular_reprojection_eq33():
    f = 20000.0
    one_arcsec = np.deg2rad(1 / 3600)
    res = np.array([[f * np.tan(one_arcsec), f * np.tan(2 * one_arcsec)],
                    [-f * np.tan(one_arcsec), -f * np.tan(2 * one_arcsec)]])
    tx, ty = qc.angular_reprojection_rms_arcsec(res, f)
    assert tx == pytest.approx(1.0, rel=1e-12)
    assert ty == pytest.approx(2.0, rel=1e-12)


def test_enu_identification_of_document_world():
    from theograph.rotations import direction_from_angles

    a, e = 0.7, 0.2
    doc_dir = qc.rot_e(e) @ qc.rot_a(a)                # its first row: the pointing direction in W
    assert np.allclose(qc.R_ENU_DOCW @ doc_dir[0], direction_from_angles(a + np.pi / 2, e))
    assert np.allclose(qc.R_ENU_DOCW @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
