"""Document 000 baseline: initial values of section 3.1 (focal length, eqs 20-23) on exact data."""

import numpy as np
import pytest

from theograph.documents.doc000 import baseline as qc
from theograph.documents.doc000.scenario import (
    QuasiConcentricScenarioSettings,
    make_quasi_concentric_scenario,
)
from theograph.errors import InputError, ObservabilityError
from theograph.rotations import exp_so3, nearest_rotation, skew


def _exact(angles_deg=(3.0, 3.0, 3.0, 3.0), **kw):
    s = QuasiConcentricScenarioSettings(angles_deg=angles_deg, image_noise_px=0.0, o_c_m=(0.2, -0.1, 0.3), **kw)
    return make_quasi_concentric_scenario(s, rng=3)


def _subset(obs, idx):
    return qc.Doc000Observations(obs.points_w[idx], obs.uv[idx], obs.enc_az[idx], obs.enc_el[idx],
                                 obs.principal_point)


def test_principal_point_is_image_centre():
    assert np.allclose(qc.principal_point_from_image_size(1024, 1024), (512, 512))
    assert np.allclose(qc.principal_point_from_image_size(1280, 1024), (640, 512))
    with pytest.raises(InputError):
        qc.principal_point_from_image_size(0, 10)


def test_focal_from_two_points_exact_for_parallel_centred_segment():
    p = qc.Doc000Params(20000.0, 0.0, *np.deg2rad([3, 3, 3, 3]), np.array([0.1, 1.0, -0.2]))
    enc_a, enc_e = np.array([0.2, 0.2]), np.array([0.1, 0.1])
    R = qc.rotation_c_wp(p.alpha, p.beta, p.gamma, p.rho, enc_a, enc_e)[0]
    # Two points 1.2 m apart, symmetric about the optical axis, at 150 m depth (segment parallel to the image).
    pts_c = np.array([[-0.6, 0.2, 150.0], [0.6, -0.2, 150.0]])
    pts_c[:, :2] *= 1.2 / np.linalg.norm(pts_c[0, :2] - pts_c[1, :2])
    pts_w = pts_c @ R + p.o_c
    uv = qc.project_doc000(p, pts_w, enc_a, enc_e, (512, 512))
    f = qc.focal_from_two_points_doc000(uv[0], uv[1], pts_w[0], pts_w[1], p.o_c)
    assert f == pytest.approx(20000.0, rel=1e-12)
    # Off-centre by half the frame it is only approximate (a first guess for the LM).
    pts_w2 = (pts_c + [3.0, 0.0, 0.0]) @ R + p.o_c
    uv2 = qc.project_doc000(p, pts_w2, enc_a, enc_e, (512, 512))
    f2 = qc.focal_from_two_points_doc000(uv2[0], uv2[1], pts_w2[0], pts_w2[1], p.o_c)
    assert 0.0 < abs(f2 / 20000.0 - 1.0) < 1e-3


@pytest.mark.parametrize("angles_deg", [(3.0, 3.0, 3.0, 3.0), (-20.0, 10.0, -35.0, 50.0)])
def test_linear_solution_eq21_exact(angles_deg):
    sc = _exact(angles_deg)
    obs = sc.exact_observations()
    t = sc.truth
    R_true = qc.rotation_c0_g0(t.beta, t.gamma, t.rho)
    for idx in (np.arange(len(obs)), np.array([1, 8, 22, 44])):        # all 45 rows and the minimum of 4
        lin = qc.linear_solution_doc000(_subset(obs, idx), t.f, t.o_c)
        assert lin.alpha == pytest.approx(t.alpha, abs=1e-9)
        assert np.allclose(lin.cos_sin, [np.cos(t.alpha), np.sin(t.alpha)], atol=1e-9)
        assert np.allclose(lin.R_c0_g0_raw, R_true, atol=1e-9)
        assert np.allclose([lin.beta, lin.gamma, lin.rho], [t.beta, t.gamma, t.rho], atol=1e-9)


def test_linear_solution_needs_off_centre_image_points():
    sc = _exact(placements_px=((0.0, 0.0),))
    with pytest.raises(ObservabilityError, match="rank deficient"):
        qc.linear_solution_doc000(sc.exact_observations(), sc.truth.f, sc.truth.o_c)
    with pytest.raises(ObservabilityError, match="at least 4"):
        qc.linear_solution_doc000(_subset(_exact().exact_observations(), np.arange(3)), 2e4, np.zeros(3))


def test_nearest_rotation_eq22_and_angle_decomposition():
    rng = np.random.default_rng(1)
    for _ in range(20):
        b, g, r = rng.uniform(-1.4, 1.4, 3)
        R = qc.rotation_c0_g0(b, g, r)
        assert np.allclose(qc.angles_from_rotation_c0_g0(R), (b, g, r), atol=1e-12)
        noisy = R + 1e-3 * rng.standard_normal((3, 3))
        U, _, Vt = np.linalg.svd(noisy)
        assert np.allclose(nearest_rotation(noisy), U @ Vt, atol=1e-12)  # eq (22) when det(UV^T) = +1
        assert np.linalg.norm(nearest_rotation(noisy) - noisy) <= np.linalg.norm(R - noisy) + 1e-15


def test_cayley_transform_eq23():
    rng = np.random.default_rng(2)
    w = np.array([0.3, -0.5, 0.8])
    R = exp_so3(w)
    a = rng.standard_normal((2, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    assert np.allclose(qc.cayley_rotation(a, a @ R.T), R, atol=1e-12)     # two pairs suffice
    # Orientation implied by eq (23): Omega is the Gibbs vector tan(theta/2) n.
    theta = np.linalg.norm(w)
    omega = np.tan(theta / 2) * w / theta
    A = skew(a + a @ R.T).reshape(-1, 3)
    assert np.allclose(A @ omega, (a - a @ R.T).reshape(-1), atol=1e-12)
    with pytest.raises(InputError):
        qc.cayley_rotation(a[:1], a[:1])


@pytest.mark.parametrize("angles_deg", [(3.0, 3.0, 3.0, 3.0), (0.0, 0.0, 0.0, 0.0), (15.0, -8.0, 4.0, -30.0)])
def test_cayley_rotation_c0_g0_exact_when_alpha_known(angles_deg):
    sc = _exact(angles_deg)
    obs = sc.exact_observations()
    t = sc.truth
    R_true = qc.rotation_c0_g0(t.beta, t.gamma, t.rho)
    for idx in (np.arange(len(obs)), np.array([3, 30])):
        R = qc.rotation_c0_g0_cayley_doc000(_subset(obs, idx), t.alpha, t.f, t.o_c)
        assert np.allclose(R, R_true, atol=1e-9)


def test_literal_cayley_on_r_g0c0_is_singular_at_zero_mount_angles():
    """R_G0C0 contains the 180-degree axis swap R_I, whose Gibbs vector is infinite."""
    sc = _exact((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ObservabilityError, match="singular"):
        qc.rotation_c0_g0_cayley_doc000(sc.exact_observations(), 0.0, sc.truth.f, sc.truth.o_c,
                                        factor_out_axis_swap=False)
    sc = _exact()
    R = qc.rotation_c0_g0_cayley_doc000(sc.exact_observations(), sc.truth.alpha, sc.truth.f, sc.truth.o_c,
                                        factor_out_axis_swap=False)
    assert np.allclose(R, qc.rotation_c0_g0(*sc.truth.angles[1:]), atol=1e-9)


def test_initial_values_both_routes_exact():
    sc = _exact()
    for rotation in ("cayley", "svd"):
        init, _ = qc.initial_values_doc000(sc.exact_observations(), sc.truth.f, sc.truth.o_c, rotation=rotation)
        assert np.allclose(init.as_vector(), sc.truth.as_vector(), atol=1e-9)
    with pytest.raises(InputError):
        qc.initial_values_doc000(sc.exact_observations(), sc.truth.f, sc.truth.o_c, rotation="dlt")
