"""The field-like network example (document 000, section 5.2): calibration of three stations on surveyed
markers (Table 1), intersection of three check points (Table 2)."""

import numpy as np
import pytest
from scripts import EXAMPLES, load_script

EXAMPLE = EXAMPLES / "quasi_concentric_network.py"


@pytest.fixture(scope="module")
def example():
    return load_script(EXAMPLE, "quasi_concentric_network")


@pytest.fixture(scope="module")
def out(example):
    return example.main(verbose=False)


ANGLES = ("alpha_arcsec", "beta_arcsec", "gamma_arcsec", "rho_arcsec")


def test_calibration_recovers_each_station_within_its_sigmas(out):
    t1 = out["table1"]
    assert list(t1) == ["left", "middle", "right"]
    for name, t in t1.items():
        assert t["converged"]
        assert 0.7 < t["sigma0"] < 1.3
        rig, tru = t["rigorous"], t["truth"]
        for key in ("f_px", "k") + ANGLES + ("o_cx_m", "o_cy_m", "o_cz_m"):
            assert abs(rig[key] - tru[key]) < 4.0 * rig["sigma"][key], (name, key)
        ecc = t["eccentricity_m"]
        assert np.all(np.abs(np.subtract(ecc["estimate"], ecc["truth"])) < 4.0 * np.array(ecc["sigma"]))


def test_angular_rms_is_like_table_1_and_the_document_model_is_worse(out, example):
    for name, t in out["table1"].items():
        rig, doc = t["rigorous"], t["document"]
        # Eq (33) with the measured readings: image noise (0.2 px) and encoder noise (2") together,
        # a few arcseconds as in the document's Table 1 (1.8"-3.9").
        f = example.TABLE1[name][0]
        expected = np.hypot(0.2 / f * 206264.8, 2.0)
        for ax in "xy":
            assert 0.75 * expected < rig[f"theta_{ax}_arcsec"] < 1.3 * expected
            assert rig[f"theta_image_{ax}_arcsec"] < rig[f"theta_{ax}_arcsec"]
        # The document's model has no eccentricity: its residuals are larger and its angles further off.
        assert doc["theta_y_arcsec"] > rig["theta_y_arcsec"]
        err_doc = np.hypot.reduce([doc[k] - t["truth"][k] for k in ANGLES])
        err_rig = np.hypot.reduce([rig[k] - t["truth"][k] for k in ANGLES])
        assert err_rig < err_doc


def test_intersection_errors_match_the_predicted_sigmas(out):
    t2 = out["table2"]
    assert [r["point"] for r in t2] == [1, 2, 3]
    assert np.allclose(t2[0]["true_xyz_w"], [13.0675, 80.7361, -1.7506])
    for r in t2:
        # A few millimetres, as the document's Table 2 (<= 3 mm).
        assert r["error_mm"] < 10.0 and r["joint_error_mm"] < 10.0
        assert 1.0 < r["sigma3d_mm"] < 10.0
        # The joint adjustment adds the calibration and survey uncertainty to the image noise.
        assert r["joint_sigma3d_mm"] >= r["sigma3d_mm"] * 0.999
        assert r["joint_error_mm"] < 3.0 * r["joint_sigma3d_mm"]
        assert np.linalg.norm(r["sigma_xyz_w_mm"]) == pytest.approx(r["sigma3d_mm"], rel=1e-9)


def test_total_station_covariance_is_the_polar_propagation(example):
    rng = np.random.default_rng(0)
    pts = np.array([[10.0, 50.0, 5.0]])
    st = np.zeros(3)
    draws, _ = example.total_station_survey(np.repeat(pts, 4000, axis=0), st, rng)
    _, cov = example.total_station_survey(pts, st, rng)
    r = np.linalg.norm(pts[0])
    u = pts[0] / r
    cos_el = np.hypot(pts[0, 0], pts[0, 1]) / r
    # Along the line of sight: the distance sigma 1 mm + 1 ppm; across it: 1" in elevation (r) and in the
    # horizontal angle (r cos el).
    assert np.sqrt(u @ cov[0] @ u) == pytest.approx(1e-3 + 1e-6 * r, rel=1e-6)
    across = np.sqrt(np.trace(cov[0]) - u @ cov[0] @ u)
    assert across == pytest.approx(r * np.hypot(1.0, cos_el) * 4.84813681e-6, rel=1e-6)
    # The draws follow that covariance (whitened sample covariance near the identity).
    Li = np.linalg.inv(np.linalg.cholesky(cov[0]))
    assert np.allclose(Li @ np.cov(draws.T) @ Li.T, np.eye(3), atol=0.1)
