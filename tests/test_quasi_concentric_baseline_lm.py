"""Document 000 baseline: LM refinement (section 3.2), whole algorithm, scenario generator (section 5.1)."""

import numpy as np
import pytest

from theograph.documents.doc000 import baseline as qc
from theograph.documents.doc000.scenario import (
    DEFAULT_PLACEMENTS_PX,
    QuasiConcentricScenarioSettings,
    make_quasi_concentric_scenario,
    tian_grid_points,
)
from theograph.errors import InputError
from theograph.units import arcsec_from_rad

ERROR_KEYS = ("f_px", "k", "alpha_arcsec", "beta_arcsec", "gamma_arcsec", "rho_arcsec",
              "o_cx_mm", "o_cy_mm", "o_cz_mm")


# ---------------------------------------------------------------------------------------------- scenario

def test_scenario_geometry_matches_section_5_1():
    sc = make_quasi_concentric_scenario(rng=0)
    assert sc.points_w_true.shape == (9, 3)
    assert np.allclose(sc.points_w_true[:, 0], 100.0)
    assert sorted(set(sc.points_w_true[:, 1])) == [-30.0, 0.0, 30.0]
    assert sorted(set(sc.points_w_true[:, 2])) == [-30.0, 0.0, 30.0]
    assert np.allclose(sc.truth.angles, np.deg2rad([3, 3, 3, 3]))
    assert sc.truth.f == 20000.0 and np.allclose(sc.principal_point, (512, 512)) and np.allclose(sc.truth.o_c, 0)
    n = 9 * len(DEFAULT_PLACEMENTS_PX)
    assert sc.uv_obs.shape == (n, 2) and sc.enc_true.shape == (n, 2)
    # Every point is imaged inside the 1024 x 1024 frame, exactly at its placement before noise.
    targets = sc.principal_point + np.tile(np.asarray(DEFAULT_PLACEMENTS_PX), (9, 1))
    assert np.allclose(sc.uv_true, targets, atol=1e-9)
    assert np.all((sc.uv_obs > 0) & (sc.uv_obs < 1024))
    # The points are in front: the optical axis at the computed readings passes within the frame of them.
    xc = qc.camera_points_doc000(sc.truth, sc.points_w_true[sc.point_index], *sc.enc_true.T)
    assert np.all(xc[:, 2] > 90.0)
    # Readings span elevation (needed to separate alpha from gamma).
    assert np.ptp(sc.enc_true[:, 1]) > np.deg2rad(20)


def test_scenario_noise_is_seeded_and_scaled():
    s = QuasiConcentricScenarioSettings(image_noise_px=0.5, object_noise_mm=20.0, centre_noise_mm=100.0,
                                        encoder_noise_arcsec=20.0, focal_init_sigma_px=4000.0,
                                        placements_px=tuple((du, dv) for du in (-300, 0, 300) for dv in (-300, 0, 300)))
    a, b = make_quasi_concentric_scenario(s, rng=5), make_quasi_concentric_scenario(s, rng=5)
    assert np.array_equal(a.uv_obs, b.uv_obs) and a.f_init == b.f_init and a.seed == 5
    c = make_quasi_concentric_scenario(s, rng=np.random.default_rng(6))
    assert not np.array_equal(a.uv_obs, c.uv_obs) and c.seed is None
    pooled = lambda attr_true, attr_given, scale: np.concatenate([
        (getattr(x, attr_given) - getattr(x, attr_true)).ravel() * scale
        for x in (make_quasi_concentric_scenario(s, rng=i) for i in range(30))])
    assert np.std(pooled("uv_true", "uv_obs", 1.0)) == pytest.approx(0.5, rel=0.05)
    assert np.std(pooled("points_w_true", "points_w_given", 1e3)) == pytest.approx(20.0, rel=0.15)
    assert np.std(pooled("enc_true", "enc_given", arcsec_from_rad(1.0))) == pytest.approx(20.0, rel=0.05)
    # Noise acts on the inputs only: the truth and exact observations are untouched.
    assert np.allclose(a.exact_observations().uv, a.uv_true)
    with pytest.raises(InputError, match="outside"):
        make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(placements_px=((600.0, 0.0),)), rng=0)
    with pytest.raises(InputError, match=">= 0"):
        make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(image_noise_px=-1.0), rng=0)


def test_tian_grid():
    g = tian_grid_points(50.0, 10.0, 20.0, centre_y_m=1.0, centre_z_m=-2.0)
    assert g.shape == (9, 3)
    assert np.allclose(g.mean(axis=0), (50.0, 1.0, -2.0))
    assert np.allclose(np.ptp(g, axis=0), (0.0, 20.0, 10.0))


# ---------------------------------------------------------------------------------------------- LM

@pytest.mark.parametrize("k_true", [0.0, 0.46])
def test_lm_recovers_truth_on_noise_free_data(k_true):
    s = QuasiConcentricScenarioSettings(image_noise_px=0.0, k=k_true, o_c_m=(0.05, 1.0, -0.03))
    sc = make_quasi_concentric_scenario(s, rng=11)
    rough = sc.truth.o_c + np.array([0.08, -0.1, 0.06])
    cal = qc.calibrate_doc000(sc.exact_observations(), rough, 0.8 * sc.truth.f)
    assert cal.refinement.converged
    est, t = cal.params, sc.truth
    assert est.f == pytest.approx(t.f, abs=1e-6)
    assert est.k == pytest.approx(t.k, abs=1e-8)
    assert np.allclose(est.angles, t.angles, atol=1e-10)
    assert np.allclose(est.o_c, t.o_c, atol=1e-8)
    assert max(cal.reproj_rms_x_arcsec, cal.reproj_rms_y_arcsec) < 1e-6
    assert cal.refinement.residuals.shape == (45, 2) and cal.refinement.jacobian.shape == (45, 2, 9)


def test_lm_unbiased_and_matches_its_covariance_under_image_noise():
    trials = [make_quasi_concentric_scenario(rng=seed) for seed in range(300)]
    results = [qc.run_trial_doc000(sc) for sc in trials]
    assert all(r["converged"] == 1.0 for r in results)
    errs = np.array([[r[key] for key in ERROR_KEYS] for r in results])
    cal = qc.calibrate_doc000(trials[0].observations(), trials[0].o_c_given, trials[0].f_init)
    to_units = np.array([1.0, 1.0] + [arcsec_from_rad(1.0)] * 4 + [1e3] * 3)
    # Covariance rescaled from this trial's sigma0 to the known 0.3 px; the empirical scatter of 300 trials must
    # match it within sampling error (~4 %) plus the linearisation.
    predicted_sd = np.sqrt(np.diag(cal.refinement.covariance)) * to_units * 0.3 / cal.refinement.sigma0_px
    ratio = errs.std(axis=0) / predicted_sd
    assert np.all((ratio > 0.85) & (ratio < 1.15)), dict(zip(ERROR_KEYS, ratio.round(3)))
    assert np.all(np.abs(errs.mean(axis=0)) < 4.0 * predicted_sd / np.sqrt(len(trials))), \
        dict(zip(ERROR_KEYS, (errs.mean(axis=0) / predicted_sd).round(3)))


def test_lm_result_independent_of_focal_and_centre_initial_error():
    """Section 5.1 finds the focal-length and optical-centre initial errors hardly matter."""
    base = make_quasi_concentric_scenario(rng=21)
    wild = make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(centre_noise_mm=100.0,
                                                                          focal_init_sigma_px=4000.0), rng=21)
    a, b = qc.run_trial_doc000(base), qc.run_trial_doc000(wild)
    assert b["converged"] == 1.0 and abs(wild.f_init - wild.truth.f) > 100.0
    for key in ERROR_KEYS:
        assert a[key] == pytest.approx(b[key], abs=1e-6 * max(1.0, abs(a[key])))


def test_document_residual_absorbs_noise_when_f_and_k_are_inseparable():
    """Finding: with every off-centre image point at one radius, f and k trade off, and because eq (24) takes
    d from the *measured* point, a large k shrinks the radial noise: the fit drifts to k ~ 1e2 with sigma0
    far below the true 0.3 px.  Holding k (or using several radii) removes it."""
    one_radius = ((0.0, 0.0), (-384.0, -384.0), (384.0, -384.0), (-384.0, 384.0), (384.0, 384.0))
    sc = make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(placements_px=one_radius), rng=4)
    free = qc.run_trial_doc000(sc)
    held = qc.run_trial_doc000(sc, estimate_k=False)
    assert free["k"] > 20.0 and free["sigma0_px"] < 0.22 and abs(free["f_px"]) > 1000.0
    assert 0.24 < held["sigma0_px"] < 0.36 and abs(held["f_px"]) < 10.0 and held["k"] == 0.0


def test_fixed_parameters_and_bad_names():
    sc = make_quasi_concentric_scenario(rng=2)
    init, _ = qc.initial_values_doc000(sc.observations(), sc.f_init, sc.o_c_given)
    ref = qc.refine_doc000(sc.observations(), init, fixed=("k", "o_cy"))
    assert ref.params.k == 0.0 and ref.params.o_c[1] == init.o_c[1]
    assert np.all(ref.covariance[1] == 0.0) and ref.covariance[0, 0] > 0.0
    with pytest.raises(InputError, match="unknown parameter"):
        qc.refine_doc000(sc.observations(), init, fixed=("focal",))


def test_run_trial_keys():
    out = qc.run_trial_doc000(make_quasi_concentric_scenario(rng=1))
    for key in ERROR_KEYS:
        assert key in out and "init_" + key in out
    assert out["converged"] == 1.0
    assert 1.0 < out["reproj_x_arcsec"] < 5.0      # 0.3 px at f = 20000 is ~3.1"
