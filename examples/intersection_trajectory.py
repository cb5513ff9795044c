"""Tracking a target with three calibrated theodolite-cameras: forward intersection of a trajectory, with
the stations' calibration uncertainty neglected or propagated, and a Monte-Carlo check of both.

1. Three stations (realistic axis errors, camera mount, eccentricity, Brown distortion) follow a target on
   a helix; every epoch gives one image point per station at the encoder readings of that moment.
2. The calibration is known only to its covariance (in practice: ``load_calibration(result.json)`` and
   :func:`theograph.intersection.stations_from_calibration`; here a plausible covariance is assumed).
3. :func:`theograph.intersection.intersect` returns every epoch's point and 3x3 covariance in one call,
   with ``calibration='neglect'`` (measurement noise only) or ``'propagate'`` (plus the calibration's).
4. Monte Carlo: new pixel and encoder noise for one epoch many times (checks the measurement covariance);
   new *calibration errors* drawn from their covariance, the whole trajectory intersected with each
   (checks the propagated covariance).  The true point should fall inside the 95 % ellipsoid 95 % of the
   time: with propagated calibration uncertainty it does, with neglected uncertainty it does not.

Run: ``python examples/intersection_trajectory.py``.
"""

from __future__ import annotations

import numpy as np
import scipy.stats

from theograph.intersection import CalibrationCovariance, IntersectionStation, intersect
from theograph.model import camera_parameters, project
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
from theograph.rotations import angles_from_direction
from theograph.units import mm_from_m

SIGMA_PX = 0.3
SIGMA_READ = 3e-5  # rad, encoder noise of each reading


def stations(seed=0):
    rng = np.random.default_rng(seed)
    cam = camera_parameters({"focal_px": 3000.0, "cx_px": 960.0, "cy_px": 600.0, "k1": -0.05, "k2": 0.01,
                             "p1": 2e-4, "p2": -1e-4}).values
    out = []
    for i, (x, y, z) in enumerate([(-40.0, -30.0, 1.6), (45.0, -25.0, 1.5), (5.0, 55.0, 1.7)]):
        ps = theodolite_camera_parameters({"x": x, "y": y, "z": z, "orientation": rng.uniform(-np.pi, np.pi),
                                 "tilt_x": rng.normal(0, 2e-4), "tilt_y": rng.normal(0, 2e-4),
                                 "collimation": rng.normal(0, 1e-4), "index_error": rng.normal(0, 1e-4),
                                 "mount_pitch": rng.normal(0, 5e-3), "mount_yaw": rng.normal(0, 5e-3),
                                 "ecc_x": 0.05, "ecc_y": -0.03, "ecc_z": 0.08})
        st, mt = split_theodolite_camera(ps)
        out.append(IntersectionStation(f"S{i}", st.values, cam.copy(), "brown", f"cam{i}", mt.values))
    return out


def calibration_covariance(sts):
    """Assumed calibration precision: 1.5 mm in position, 10 arc seconds in orientation and levelling,
    20 arc seconds in the camera mount, 1 px in focal length, per station (no correlations)."""
    labels, var = [], []
    for s in sts:
        for p, sd in (("x", 1.5e-3), ("y", 1.5e-3), ("z", 1.5e-3), ("orientation", 5e-5), ("tilt_x", 5e-5),
                      ("tilt_y", 5e-5)):
            labels.append(f"{s.name}.{p}")
            var.append(sd * sd)
        for p in ("mount_pitch", "mount_yaw", "mount_roll"):
            labels.append(f"{s.mount_name}.{p}")
            var.append(1e-8)
        labels.append(f"{s.camera_name}.focal_px")
        var.append(1.0)
    return CalibrationCovariance(labels, np.diag(var))


def observe(sts, pts, rng, noise=True):
    """Readings (T, 3) and image points (T, 3, 2) of points (T, 3); the heads lag behind the target."""
    T = len(pts)
    a, e, uv = np.empty((T, 3)), np.empty((T, 3)), np.empty((T, 3, 2))
    for j, s in enumerate(sts):
        az, el = angles_from_direction(pts - s.station[:3])
        a[:, j] = az - s.station[3] + rng.normal(0, 0.03, T)
        e[:, j] = el + rng.normal(0, 0.03, T)
        uv[:, j] = project(np.broadcast_to(s.station, (T, 15)), np.broadcast_to(s.mount, (T, 6)),
                           np.broadcast_to(s.camera, (T, 9)), a[:, j], e[:, j], pts, jacobians=False).uv
    if noise:
        uv = uv + rng.normal(0, SIGMA_PX, uv.shape)
        a = a + rng.normal(0, SIGMA_READ, a.shape)
        e = e + rng.normal(0, SIGMA_READ, e.shape)
    return a, e, uv


def perturbed(sts, cov: CalibrationCovariance, rng):
    """The stations with one draw of calibration errors from ``cov``."""
    d = np.linalg.cholesky(cov.matrix) @ rng.standard_normal(len(cov.labels))
    out = []
    for s in sts:
        # the station's labels: its 15 parameters, then its mount's 6, then its camera's (IntersectionStation)
        v = np.concatenate([s.station, s.mount, s.camera])
        labels = s.labels()
        for lab, x in zip(cov.labels, d):
            if lab in labels:
                v[labels.index(lab)] += x
        out.append(IntersectionStation(s.name, v[:15], v[21:], s.distortion, s.camera_name, v[15:21]))
    return out


def coverage(err, cov, level=0.95):
    """Fraction of errors (N, 3) inside the ``level`` ellipsoids of covariances (N, 3, 3)."""
    m = np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err)
    return float(np.mean(m <= scipy.stats.chi2.ppf(level, 3)))


def main(verbose: bool = True, n_epochs: int = 400, n_draws: int = 60, n_repeat: int = 2000, seed: int = 1):
    say = print if verbose else (lambda *a, **k: None)
    rng = np.random.default_rng(seed)
    sts = stations()
    cal = calibration_covariance(sts)
    t = np.linspace(0, 4 * np.pi, n_epochs)
    truth = np.stack([8 * np.cos(t), 8 * np.sin(t), 6 + 3 * np.sin(0.5 * t)], axis=1)
    a, e, uv = observe(sts, truth, rng)
    kw = dict(sigma_px=SIGMA_PX, sigma_read_rad=SIGMA_READ)
    neg = intersect(sts, a, e, uv, **kw)
    pro = intersect(sts, a, e, uv, calibration="propagate", calibration_covariance=cal, **kw)
    s_neg = mm_from_m(np.median(np.sqrt(np.trace(neg.cov, axis1=1, axis2=2))))
    s_pro = mm_from_m(np.median(np.sqrt(np.trace(pro.cov, axis1=1, axis2=2))))
    say(f"{n_epochs} epochs intersected in {neg.seconds * 1e3:.1f} ms (neglected) / {pro.seconds * 1e3:.1f} ms "
        f"(propagated); median 3-D sigma {s_neg:.2f} mm neglected, {s_pro:.2f} mm with calibration uncertainty")
    # Monte Carlo 1: measurement noise at one epoch (true calibration)
    k = n_epochs // 3
    rep = np.repeat(truth[k:k + 1], n_repeat, axis=0)
    rng2 = np.random.default_rng(seed + 10)
    a1, e1, uv1 = observe(sts, rep, rng2, noise=False)
    a1 = a1 + rng2.normal(0, SIGMA_READ, a1.shape)
    e1 = e1 + rng2.normal(0, SIGMA_READ, e1.shape)
    uv1 = uv1 + rng2.normal(0, SIGMA_PX, uv1.shape)
    r1 = intersect(sts, a1, e1, uv1, **kw)
    emp1 = np.cov((r1.points - rep).T)
    ratio_meas = float(np.trace(emp1) / np.trace(np.mean(r1.cov, axis=0)))
    say(f"Monte Carlo, measurement noise ({n_repeat} repetitions of one epoch): empirical / reported variance "
        f"= {ratio_meas:.3f}")
    # Monte Carlo 2: calibration errors (the same observations, a wrong calibration each time)
    errs = []
    for _ in range(n_draws):
        errs.append(intersect(perturbed(sts, cal, rng), a, e, uv, **kw).points - truth)
    errs = np.concatenate(errs)
    cov_neg = np.tile(neg.cov, (n_draws, 1, 1))
    cov_pro = np.tile(pro.cov, (n_draws, 1, 1))
    cov_n, cov_p = coverage(errs, cov_neg), coverage(errs, cov_pro)
    # variance of the calibration part alone: spread over the draws per epoch
    e3 = errs.reshape(n_draws, n_epochs, 3)
    emp_cal = np.mean([np.trace(np.cov(e3[:, i].T)) for i in range(0, n_epochs, max(1, n_epochs // 50))])
    rep_cal = np.mean(np.trace(pro.cov_calibration, axis1=1, axis2=2)[::max(1, n_epochs // 50)])
    ratio_cal = float(emp_cal / rep_cal)
    say(f"Monte Carlo, calibration errors ({n_draws} draws x {n_epochs} epochs): empirical / propagated "
        f"calibration variance = {ratio_cal:.3f}")
    say(f"true point inside the 95 % ellipsoid: {100 * cov_n:.1f} % with neglected, {100 * cov_p:.1f} % with "
        f"propagated calibration uncertainty")
    return dict(sigma_neglect_mm=s_neg, sigma_propagate_mm=s_pro, variance_ratio_measurement=ratio_meas,
                variance_ratio_calibration=ratio_cal, coverage_neglect=cov_n, coverage_propagate=cov_p,
                neglect=neg, propagate=pro)


if __name__ == "__main__":
    main()
