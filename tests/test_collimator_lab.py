"""The rigorous lab calibration: exact recovery, observability of one- and two-axis turntables, honest
sigmas (Monte-Carlo), the result file and the lab result as a prior."""

import numpy as np
import pytest
from theograph.factors.priors import JointParameterPrior

from theograph.documents.doc001.rigorous import (
    CollimatorReadings,
    LabSettings,
    build_lab_problem,
    lab_free_parameters,
    lab_prior,
    observability_study,
    simulate_lab_readings,
    solve_lab,
)
from theograph.errors import InputError, ObservabilityError
from theograph.graph import Problem
from theograph.model import camera_parameters, station_parameters
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
from theograph.results import read_result
from theograph.units import rad_from_arcsec

CAMERA = {"focal_px": 2400.0, "cx_px": 655.0, "cy_px": 505.0, "k1": -0.08}
TURNTABLE = {"orientation": 0.02, "index_error": -0.006, "tilt_x": 1e-3, "mount_yaw": 0.005, "mount_roll": 0.004,
             "trunnion_tilt": 2e-4}


def _truth(**cam):
    """(camera, turntable and the camera's mount on it as one theodolite-camera set)."""
    return camera_parameters({**CAMERA, **cam}), theodolite_camera_parameters(TURNTABLE)


def _readings(noise=True, seed=0, **kw):
    cam, tt = _truth()
    st, mt = split_theodolite_camera(tt)
    args = {"axes": "two", "n_a": 9, "n_e": 7, "sigma_px": 0.05, "reading_sigma_rad": float(rad_from_arcsec(1.0)),
            "pixel_pitch_m": 5e-6, "noise": noise, "seed": seed, **kw}
    return simulate_lab_readings(cam, st, mt, **args)


SETTINGS = LabSettings(axes="two", distortion_terms=("k1",), trunnion_tilt=True, on_deficiency="raise")


def test_noise_free_two_axis_data_give_the_truth_from_rough_start_values():
    rd = _readings(noise=False)
    lab = solve_lab(rd, SETTINGS, focal_px=2300.0)  # 4 % off; zeros guessed from the readings
    assert lab.result.converged
    cam, tt = _truth()
    for n in ("focal_px", "cx_px", "cy_px", "k1"):
        assert lab.value(n) == pytest.approx(cam[n], abs=1e-6 * max(1.0, abs(cam[n])))
    for n in ("orientation", "index_error", "tilt_x", "mount_yaw", "mount_roll", "trunnion_tilt"):
        assert lab.value(n) == pytest.approx(tt[n], abs=1e-9)
    mm = lab.intrinsics_mm()
    assert mm["f_mm"][0] == pytest.approx(2400.0 * 5e-3, rel=1e-9)
    assert mm["x0_mm"][0] == pytest.approx((655.0 - 639.5) * 5e-3, abs=1e-8)


def test_one_axis_table_observability():
    rows = {(r.name, r.extra): r for r in observability_study()}
    one = rows[("one-axis", "")]
    st_free, mt_free, _ = lab_free_parameters(LabSettings(axes="one"))
    assert one.ok and set(st_free) == {"orientation"} and set(mt_free) == {"mount_roll"}
    # a one-axis scan determines f and x0 well, but the zero only together with x0 (d_alpha = x0 / f)
    assert one.sigmas["camera.focal_px"] < 0.5
    assert one.sigmas["turntable.orientation"] == pytest.approx(one.sigmas["camera.cx_px"] / 6000.0, rel=0.02)
    # y0 is determined only if the camera's pitch is assumed zero
    for extra in ("mount_pitch", "index_error"):
        r = rows[("one-axis", extra)]
        assert not r.ok and np.isnan(r.sigmas["camera.cy_px"])
        owner = "turntable/camera" if extra.startswith("mount_") else "turntable"
        assert "camera.cy_px" in r.findings[0] and f"{owner}.{extra}" in r.findings[0]
    r = rows[("one-axis", "mount_yaw")]
    assert not r.ok and "Only turntable.orientation + turntable/camera.mount_yaw is determined" in r.findings[0]
    # the aspect ratio is formally determined but useless (sigma of tens of percent)
    assert rows[("one-axis", "aspect")].sigmas["camera.aspect"] > 0.05


def test_two_axis_table_observability():
    rows = {(r.name, r.extra): r for r in observability_study()}
    two = rows[("two-axis", "")]
    assert two.ok and rows[("two-axis", "aspect")].ok and rows[("two-axis", "trunnion_tilt")].ok
    assert rows[("two-axis", "aspect")].sigmas["camera.aspect"] < 1e-4
    for extra, other in (("mount_pitch", "index_error"), ("collimation", "mount_yaw")):
        r = rows[("two-axis", extra)]
        assert not r.ok
        names = {n: ("turntable/camera" if n.startswith("mount_") else "turntable") + "." + n for n in (extra, other)}
        assert (f"{names[other]} + {names[extra]}" in r.findings[0]
                or f"{names[extra]} + {names[other]}" in r.findings[0])
    # face right separates the zero from the principal point
    both = rows[("two-axis, both faces", "")]
    assert both.sigmas["turntable.orientation"] < 0.01 * two.sigmas["turntable.orientation"]
    assert both.sigmas["camera.cx_px"] < two.sigmas["camera.cx_px"]


def test_undetermined_parameters_are_reported_not_guessed():
    rd = _readings(axes="one", n_a=5, n_e=5)
    lab = solve_lab(rd, LabSettings(axes="one", free=("mount_pitch",), on_deficiency="report"),
                    focal_px=2400.0)
    assert not lab.result.observability.ok
    assert np.isnan(lab.sigma("cy_px")) and np.isfinite(lab.sigma("cx_px"))
    with pytest.raises(ObservabilityError, match="cy_px"):
        lab_prior(lab, "C1", parameters=("focal_px", "cy_px"))
    with pytest.raises(ObservabilityError, match="cy_px"):
        solve_lab(rd, LabSettings(axes="one", free=("mount_pitch",), on_deficiency="raise"), focal_px=2400.0)


def test_reported_sigmas_match_the_monte_carlo_scatter():
    """40 noisy labs: the normalised errors (error / reported sigma) have unit variance."""
    z = []
    cam, _ = _truth()
    for seed in range(40):
        lab = solve_lab(_readings(seed=seed + 10, n_a=7, n_e=5), SETTINGS, focal_px=2400.0)
        z.append([(lab.value(n) - cam[n]) / lab.sigma(n) for n in ("focal_px", "cx_px", "cy_px", "k1")])
    z = np.array(z)
    chi2 = np.mean(z ** 2)  # 160 values (f and k1 correlated -0.93): 1 +- about 0.15
    assert 0.6 < chi2 < 1.4
    assert np.all(np.abs(np.mean(z, axis=0)) < 4 / np.sqrt(len(z)))  # no bias beyond 4 standard errors


def test_per_group_zeros_match_shared_zeros_when_nothing_moved():
    rd = _readings(seed=3)
    rd.group = np.arange(len(rd)) % 2
    shared = solve_lab(rd, SETTINGS, focal_px=2400.0)
    per = solve_lab(rd, LabSettings(**{**SETTINGS.__dict__, "zeros": "per_group"}), focal_px=2400.0)
    assert {v.name for v in per.result.problem.variables if v.kind == "station"} == {"turntable[0]", "turntable[1]"}
    assert per.value("focal_px") == pytest.approx(shared.value("focal_px"), abs=0.2 * shared.sigma("focal_px"))
    # more unknowns, never more precision
    assert per.sigma("cx_px") >= shared.sigma("cx_px") * (1 - 1e-9)


def test_saved_result_round_trips_into_the_same_prior(tmp_path):
    lab = solve_lab(_readings(seed=5), SETTINGS, focal_px=2400.0)
    path = lab.save(tmp_path / "lab.json")
    data = read_result(path)
    assert data["project"]["kind"] == "collimator-lab"
    assert data["collimator_lab"]["intrinsics"]["focal_px"]["sigma"] == pytest.approx(lab.sigma("focal_px"))
    a = lab_prior(lab, "C1")
    b = lab_prior(path, "C1")
    assert a.entries == b.entries == [("C1", n) for n in ("focal_px", "cx_px", "cy_px", "k1")]
    np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.inv(a.W), np.linalg.inv(b.W), rtol=1e-9, atol=1e-15)
    c = lab_prior(path, "C1", parameters=("cx_px", "focal_px"), inflate=2.0)
    cov_c = np.linalg.inv(c.W.T @ c.W)
    cov_a = np.linalg.inv(a.W.T @ a.W)
    assert cov_c[0, 0] == pytest.approx(4 * cov_a[1, 1]) and cov_c[0, 1] == pytest.approx(4 * cov_a[0, 1])
    with pytest.raises(InputError, match="did not estimate"):
        lab_prior(path, "C1", parameters=("aspect",))


def test_joint_prior_family_whitens_with_the_full_covariance():
    cov = np.array([[4.0, 1.2], [1.2, 0.81]])
    fam = JointParameterPrior([("C", "focal_px"), ("C", "cx_px")], [1000.0, 640.0], cov)
    p = Problem()
    p.add_camera("C", camera_parameters({"focal_px": 1003.0, "cx_px": 639.0}).free("cx_px"))
    lin = fam.evaluate(p)
    d = np.array([3.0, -1.0])
    assert float(np.sum(lin.residual ** 2)) == pytest.approx(d @ np.linalg.solve(cov, d))
    J = lin.slots[0][1][0]
    np.testing.assert_allclose(J[:, [0, 2]], fam.W, rtol=1e-12)
    p2 = Problem()
    p2.add_camera("C", camera_parameters({"focal_px": 1003.0}))  # cx fixed
    with pytest.raises(InputError, match="fixed"):
        fam.evaluate(p2)
    with pytest.raises(InputError, match="positive definite"):
        JointParameterPrior([("C", "focal_px"), ("C", "cx_px")], [0, 0], [[1.0, 2.0], [2.0, 1.0]])


def test_input_checks():
    with pytest.raises(InputError, match="axes"):
        LabSettings(axes="three")
    with pytest.raises(InputError, match="not used"):
        LabSettings(distortion="image_radial", distortion_terms=("k2",))
    with pytest.raises(InputError, match="unknown parameter"):
        LabSettings(free=("zoom",))
    rd = CollimatorReadings([0.0, 0.1], [0.0, 0.0], [[1.0, 2.0], [3.0, 4.0]])
    with pytest.raises(InputError, match="at least 3"):
        build_lab_problem(rd)
    with pytest.raises(InputError, match="group"):
        build_lab_problem(_readings(), LabSettings(zeros="per_group"))


@pytest.mark.parametrize("scan", ["A", "E"])
def test_one_axis_scans_recover_f_and_the_principal_point_along_the_scan(scan):
    cam, tt = _truth(k1=0.0)
    tt = station_parameters({"orientation": 0.02, "index_error": -0.006})  # the star in the scan plane
    rd = simulate_lab_readings(cam, tt, axes="one", scan=scan, n_a=9, n_e=5, sigma_px=0.05, noise=False)
    lab = solve_lab(rd, LabSettings(axes="one", scan=scan, on_deficiency="raise"), focal_px=2350.0)
    assert lab.value("focal_px") == pytest.approx(2400.0, abs=1e-6)
    along, across = ("cx_px", "cy_px") if scan == "A" else ("cy_px", "cx_px")
    assert lab.value(along) == pytest.approx(cam[along], abs=1e-6)
    assert lab.value(across) == pytest.approx(cam[across], abs=1e-6)
    zero = "orientation" if scan == "A" else "index_error"
    assert lab.value(zero) == pytest.approx(tt[zero], abs=1e-10)
    # along the scan the principal point is determined by the curvature only, across by the offset
    assert lab.sigma(along) > 20 * lab.sigma(across)
