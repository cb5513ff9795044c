"""The intersection's fixed-station kernel equals the instrument model; intersection against truth,
GTSAM and Monte-Carlo."""

import numpy as np
import pytest
from scripts import BENCH, load_script

from theograph.errors import InputError
from theograph.intersection import CalibrationCovariance, IntersectionStation, _Kernel, intersect
from theograph.model import camera_parameters, camera_pose, project, sight
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
from theograph.rotations import angles_from_direction


def _bench():
    return load_script(BENCH / "intersection.py", "bench_intersection")


def _station(rng, camera=True, encoder_errors=True):
    vals = {"x": rng.normal(0, 20), "y": rng.normal(0, 20), "z": rng.normal(1.5, 0.2),
            "orientation": rng.uniform(-3, 3), "tilt_x": rng.normal(0, 1e-3), "tilt_y": rng.normal(0, 1e-3),
            "trunnion_tilt": rng.normal(0, 1e-3), "collimation": rng.normal(0, 1e-3),
            "index_error": rng.normal(0, 1e-3), "mount_pitch": rng.normal(0, 0.02), "mount_yaw": rng.normal(0, 0.02),
            "mount_roll": rng.normal(0, 0.02), "ecc_x": rng.normal(0, 0.1), "ecc_y": rng.normal(0, 0.1),
            "ecc_z": rng.normal(0, 0.1)}
    if encoder_errors:
        vals.update({"scale_a": 1e-4, "ecc_a_cos": 2e-4, "ecc_a_sin": -1e-4, "scale_e": -2e-4, "ecc_e_cos": 1e-4,
                     "ecc_e_sin": 3e-4})
    cam = camera_parameters({"focal_px": 2800.0, "aspect": 1.001, "cx_px": 950.0, "cy_px": 610.0, "k1": -0.07,
                             "k2": 0.02, "p1": 3e-4, "p2": -2e-4, "k3": 0.004}).values if camera else None
    st, mt = split_theodolite_camera(theodolite_camera_parameters(vals))
    return IntersectionStation("S", st.values, cam, mount=mt.values if camera else None)


@pytest.mark.parametrize("camera", [True, False])
def test_kernel_equals_model(camera):
    rng = np.random.default_rng(1)
    st = _station(rng, camera)
    n = 50
    pts = rng.uniform([-10, -10, 2], [10, 10, 12], (n, 3))
    az, el = angles_from_direction(pts - st.station[:3])
    a = az - st.station[3] + rng.normal(0, 0.02, n)
    e = el + rng.normal(0, 0.02, n)
    k = _Kernel(st)
    R, o, axA, axE = k.poses(a, e)
    S = np.broadcast_to(st.station, (n, 15))
    if camera:
        M = np.broadcast_to(st.mount, (n, 6))
        Rm, om = camera_pose(S, M, a, e)
        assert np.allclose(np.moveaxis(R, 2, 0), Rm, atol=1e-13) and np.allclose(o.T, om, atol=1e-12)
        ref = project(S, M, np.broadcast_to(st.camera, (n, 9)), a, e, pts)
        uv_obs = ref.uv + rng.normal(0, 1, (n, 2))
        r, Jp, Jr = k.residuals(pts.T, R, o, axA, axE, uv_obs.T, {}, True)
        assert np.allclose(r.T, ref.uv - uv_obs, atol=1e-9)
        d_cal = np.concatenate([ref.d_station, ref.d_mount, ref.d_camera], axis=2)
    else:
        ref = sight(S, a, e, pts)
        uv_obs = np.zeros((n, 2))
        r, Jp, Jr = k.residuals(pts.T, R, o, axA, axE, uv_obs.T, {}, True)
        assert np.allclose(r.T, ref.offset, atol=1e-13)
        d_cal = ref.d_station
    assert np.allclose(np.moveaxis(Jp, 2, 0), ref.d_point, rtol=1e-9, atol=1e-9 * np.abs(ref.d_point).max())
    assert np.allclose(np.moveaxis(Jr, 2, 0), ref.d_read, rtol=1e-8, atol=1e-8 * np.abs(ref.d_read).max())
    J = np.moveaxis(k.calibration_jacobian(pts.T, a, e, uv_obs.T), 2, 0)
    scale = np.abs(d_cal).max(axis=(0, 1)) + 1e-300
    assert np.allclose(J / scale, d_cal / scale, atol=1e-8), np.abs(J - d_cal).max(axis=(0, 1))


def test_noise_free_intersection_recovers_the_truth_and_matches_gtsam():
    b = _bench()
    sc = b.scene(200, seed=3, sigma_px=0.0)
    res = intersect(sc["stations"], sc["a"], sc["e"], sc["uv"], sigma_px=0.3)
    assert np.all(res.converged)
    assert np.max(np.abs(res.points - sc["points"])) < 1e-8
    # chi2 is evaluated before the last (tiny) step
    assert np.allclose(res.chi2, 0, atol=1e-8) and np.all(res.dof == 3)
    sc = b.scene(60, seed=4, sigma_px=0.3)
    res = intersect(sc["stations"], sc["a"], sc["e"], sc["uv"], sigma_px=0.3)
    g_pts, g_cov, _ = b.gtsam_reference(sc, 60)
    assert np.max(np.abs(res.points - g_pts)) < 1e-6
    # the distortion Jacobian is kept from the start point: covariances agree to ~1e-6 of their size
    assert np.allclose(res.cov, g_cov, rtol=0, atol=2e-6 * np.abs(g_cov).max())


def _mc_geometry(n, seed, sigma_read=0.0):
    b = _bench()
    sc = b.scene(1, seed=seed)
    one = {k: (np.repeat(v, n, axis=0) if isinstance(v, np.ndarray) else v) for k, v in sc.items()}
    rng = np.random.default_rng(seed + 1)
    T = n
    uv = np.empty((T, 3, 2))
    for j, s in enumerate(sc["stations"]):
        pr = project(np.broadcast_to(s.station, (T, 15)), np.broadcast_to(s.mount, (T, 6)),
                     np.broadcast_to(s.camera, (T, 9)), one["a_true"][:, j],
                     one["e_true"][:, j], one["points"], jacobians=False)
        uv[:, j] = pr.uv + rng.normal(0, 0.3, (T, 2))
    a = one["a_true"] + rng.normal(0, sigma_read, (T, 3))
    e = one["e_true"] + rng.normal(0, sigma_read, (T, 3))
    return sc["stations"], a, e, uv, one["points"]


def test_monte_carlo_covariance_with_reading_noise():
    # encoder noise 1e-4 rad moves the image by 0.3 px, as much as the pixel noise
    stations, a, e, uv, truth = _mc_geometry(4000, seed=5, sigma_read=1e-4)
    res = intersect(stations, a, e, uv, sigma_px=0.3, sigma_read_rad=1e-4)
    err = res.points - truth
    emp = np.cov(err.T)
    rep = np.mean(res.cov, axis=0)
    # 4000 samples: variances to ~ +-5 %; compare along the principal axes of the reported covariance
    ev, V = np.linalg.eigh(rep)
    ratio = np.diag(V.T @ emp @ V) / ev
    assert np.all(np.abs(ratio - 1) < 0.12), ratio
    # neglecting the reading noise would understate the covariance
    res0 = intersect(stations, a, e, uv, sigma_px=0.3)
    assert np.trace(np.mean(res0.cov, axis=0)) < 0.7 * np.trace(emp)


def test_calibration_uncertainty_is_propagated():
    b = _bench()
    stations, a, e, uv, truth = _mc_geometry(1, seed=6)
    cc = b.calibration_covariance(stations, sigma_pos_m=2e-3, sigma_ang_rad=5e-5, sigma_focal_px=2.0)
    rng = np.random.default_rng(9)
    L = np.linalg.cholesky(cc.matrix)
    draws = 300
    errs = []
    for _ in range(draws):
        dc = L @ rng.standard_normal(len(cc.labels))
        pert = []
        for s in stations:
            sv, mv, cv = s.station.copy(), s.mount.copy(), s.camera.copy()
            for lab, d in zip(cc.labels, dc):
                var, _, par = lab.rpartition(".")
                if var == s.name:
                    sv[s.labels().index(lab)] += d
                elif var == s.mount_name:
                    mv[s.labels().index(lab) - 15] += d
                elif var == s.camera_name:
                    cv[s.labels().index(lab) - 21] += d
            pert.append(IntersectionStation(s.name, sv, cv, s.distortion, s.camera_name, mv))
        # exact image points of the truth: only the calibration error moves the point
        uv0 = np.stack([project(s.station[None], s.mount[None], s.camera[None], a[:, j], e[:, j], truth).uv[0]
                        for j, s in enumerate(stations)])[None]
        errs.append(intersect(pert, a, e, uv0, sigma_px=0.3).points[0] - truth[0])
    emp = np.cov(np.array(errs).T)
    res = intersect(stations, a, e, uv, sigma_px=0.3, calibration="propagate", calibration_covariance=cc,
                    return_sensitivity=True)
    rep = res.cov_calibration[0]
    ev, V = np.linalg.eigh(rep)
    ratio = np.diag(V.T @ emp @ V) / ev
    assert np.all(np.abs(ratio - 1) < 0.25), ratio  # 300 draws: variances to ~8 %
    assert np.allclose(res.cov[0], res.cov_measurement[0] + rep)
    G = res.sensitivity[0]
    assert np.allclose(G @ cc.matrix @ G.T, rep, rtol=1e-9)


def test_theodolites_alone_and_mixed_stations_and_missing_observations():
    rng = np.random.default_rng(11)
    sts = [_station(rng, camera=False, encoder_errors=False) for _ in range(2)] + [_station(rng, True)]
    for i, s in enumerate(sts):
        s.name = f"T{i}"
    T = 40
    pts = rng.uniform([-5, -5, 3], [5, 5, 8], (T, 3))
    a = np.empty((T, 3))
    e = np.empty((T, 3))
    uv = np.full((T, 3, 2), np.nan)
    for j, s in enumerate(sts):
        az, el = angles_from_direction(pts - s.station[:3])
        if s.is_camera:
            a[:, j], e[:, j] = az - s.station[3] + 0.01, el - 0.01
            uv[:, j] = project(np.broadcast_to(s.station, (T, 15)), np.broadcast_to(s.mount, (T, 6)),
                               np.broadcast_to(s.camera, (T, 9)), a[:, j],
                               e[:, j], pts).uv
        else:
            # readings that put the crosshair exactly on the target: solve for them by Newton on sight()
            aa, ee = az - s.station[3], el
            for _ in range(8):
                sg = sight(np.broadcast_to(s.station, (T, 15)), aa, ee, pts)
                step = np.linalg.solve(sg.d_read, sg.offset[..., None])[..., 0]
                aa, ee = aa - step[:, 0], ee - step[:, 1]
            a[:, j], e[:, j] = aa, ee
    res = intersect(sts[:2], a[:, :2], e[:, :2], None, sigma_read_rad=1e-5)
    assert np.all(res.converged) and np.max(np.abs(res.points - pts)) < 1e-7
    mask = np.ones((T, 3), bool)
    mask[::4, 0] = False  # some epochs lack one station
    mask[1, :2] = False  # one epoch has a single observation: no point
    res = intersect(sts, a, e, uv, mask=mask, sigma_px=0.5, sigma_read_rad=[1e-5, 1e-5, 0.0])
    assert np.isnan(res.points[1]).all() and not res.converged[1]
    ok = np.arange(T) != 1
    assert np.all(res.converged[ok]) and np.max(np.abs(res.points[ok] - pts[ok])) < 1e-7
    assert res.n_obs[0] == 2 and res.dof[0] == 1
    with pytest.raises(InputError, match="theodolite"):
        intersect(sts[:2], a[:, :2], e[:, :2])
    with pytest.raises(InputError, match="shape"):
        intersect(sts, a[:, :2], e[:, :2], uv)
    with pytest.raises(InputError, match="calibration_covariance"):
        intersect(sts, a, e, uv, calibration="propagate")
    with pytest.raises(InputError, match="names none"):
        intersect(sts, a, e, uv, sigma_read_rad=1e-5, calibration="propagate",
                  calibration_covariance=CalibrationCovariance(["X.y"], np.eye(1)))
