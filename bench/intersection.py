"""Benchmark: batched forward intersection vs solving each epoch through GTSAM's own factors.

Three calibrated theodolite-cameras track one target along a helix; each epoch gives three image points
at three encoder readings.  Measured, for 1e3, 1e4, 1e5 and 1e6 epochs:

- theograph: :func:`theograph.intersection.intersect` on all epochs in one call, point and 3x3 covariance
  per epoch, calibration uncertainty neglected (and, at the smaller sizes, propagated);
- GTSAM reference, on a subset (default 1000 epochs): per epoch a graph of three
  ``TriangulationFactorCal3DS2`` (a fixed ``PinholeCameraCal3DS2`` per observation, pose from the encoder
  readings), ``LevenbergMarquardtOptimizer`` from the same start, ``Marginals`` for the covariance; and the
  same with ``GenericProjectionFactorCal3DS2`` + ``NonlinearEqualityPose3`` for the fixed poses.

Printed: target-epochs per CPU second (the process's CPU time, best of ``--repeat`` runs), the speed-up
over the TriangulationFactor reference (the median of ``--repeat`` pairs, each a reference run right before
ours, so that both see the same machine speed) and over the GenericProjectionFactor one (best rates), the
cost per epoch at each size
(linearity), and the largest difference of points and standard deviations between theograph and GTSAM.
The camera has no k3 term because Cal3DS2 has none.  Run: ``python -m theograph.bench.intersection
[--sizes ...]``; the exit status is 1 when a target of :data:`TARGETS` is missed.
"""

from __future__ import annotations

import argparse
import sys
import time

import gtsam
import numpy as np
from theograph.bench import verdict

from theograph.intersection import CalibrationCovariance, IntersectionStation, intersect
from theograph.model import camera_parameters, camera_pose, project
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
from theograph.rotations import angles_from_direction


def scene(n_epochs: int, seed: int = 0, sigma_px: float = 0.3, sigma_read_rad: float = 0.0,
          pointing_px: float = 150.0):
    """Three stations tracking a helix.  Returns dict(stations (true IntersectionStation list), points
    (T, 3), a, e (T, 3) measured readings, a_true, e_true, uv (T, 3, 2), sigma_px, sigma_read_rad)."""
    rng = np.random.default_rng(seed)
    cam = camera_parameters({"focal_px": 3000.0, "cx_px": 960.0, "cy_px": 600.0, "k1": -0.05, "k2": 0.01,
                             "p1": 2e-4, "p2": -1e-4}).values
    placements = [(-40.0, -30.0, 1.6), (45.0, -25.0, 1.5), (5.0, 55.0, 1.7)]
    stations = []
    for i, (x, y, z) in enumerate(placements):
        ps = theodolite_camera_parameters({"x": x, "y": y, "z": z, "orientation": rng.uniform(-np.pi, np.pi),
                                 "tilt_x": rng.normal(0, 2e-4), "tilt_y": rng.normal(0, 2e-4),
                                 "trunnion_tilt": rng.normal(0, 1e-4), "collimation": rng.normal(0, 1e-4),
                                 "index_error": rng.normal(0, 1e-4), "mount_pitch": rng.normal(0, 5e-3),
                                 "mount_yaw": rng.normal(0, 5e-3), "mount_roll": rng.normal(0, 5e-3),
                                 "ecc_x": rng.normal(0, 0.05), "ecc_y": rng.normal(0, 0.05),
                                 "ecc_z": rng.normal(0, 0.05)})
        st, mt = split_theodolite_camera(ps)
        stations.append(IntersectionStation(f"S{i}", st.values, cam.copy(), "brown", f"cam{i}", mt.values))
    t = np.linspace(0, 20 * np.pi, n_epochs)
    pts = np.stack([8 * np.cos(t), 8 * np.sin(t), 6 + 4 * np.sin(0.37 * t)], axis=1)
    T = n_epochs
    a = np.empty((T, 3))
    e = np.empty((T, 3))
    uv = np.empty((T, 3, 2))
    for j, s in enumerate(stations):
        st = np.broadcast_to(s.station, (T, 15))
        d = pts - s.station[:3]
        az, el = angles_from_direction(d)
        # the head lags behind: the target is off the image centre by ~pointing_px
        lag = rng.normal(0, pointing_px / 3000.0, (T, 2))
        a[:, j] = az - s.station[3] + lag[:, 0]
        e[:, j] = el + lag[:, 1]
        pr = project(st, np.broadcast_to(s.mount, (T, 6)), np.broadcast_to(s.camera, (T, 9)), a[:, j], e[:, j], pts,
                     "brown", jacobians=False)
        uv[:, j] = pr.uv + rng.normal(0, sigma_px, (T, 2))
    a_meas = a + rng.normal(0, 1.0, a.shape) * sigma_read_rad
    e_meas = e + rng.normal(0, 1.0, e.shape) * sigma_read_rad
    return dict(stations=stations, points=pts, a=a_meas, e=e_meas, a_true=a, e_true=e, uv=uv,
                sigma_px=sigma_px, sigma_read_rad=sigma_read_rad)


def calibration_covariance(stations, sigma_pos_m=1e-3, sigma_ang_rad=2e-5, sigma_focal_px=1.0):
    """A plausible diagonal calibration covariance for the scene's stations (pose, mount, focal length)."""
    labels, var = [], []
    for s in stations:
        for p, v in (("x", sigma_pos_m), ("y", sigma_pos_m), ("z", sigma_pos_m), ("orientation", sigma_ang_rad),
                     ("tilt_x", sigma_ang_rad), ("tilt_y", sigma_ang_rad)):
            labels.append(f"{s.name}.{p}")
            var.append(v * v)
        for p in ("mount_pitch", "mount_yaw", "mount_roll"):
            labels.append(f"{s.mount_name}.{p}")
            var.append(sigma_ang_rad**2)
        labels.append(f"{s.camera_name}.focal_px")
        var.append(sigma_focal_px**2)
    return CalibrationCovariance(labels, np.diag(var))


def _gtsam_cameras(sc):
    """Per observation a fixed GTSAM PinholeCameraCal3DS2 (pose from the encoder readings)."""
    out = []
    for j, s in enumerate(sc["stations"]):
        f, asp, cx, cy, k1, k2, p1, p2, _ = s.camera
        K = gtsam.Cal3DS2(f, f * asp, 0.0, cx, cy, k1, k2, p1, p2)
        T = sc["a"].shape[0]
        R, p = camera_pose(np.broadcast_to(s.station, (T, 15)), np.broadcast_to(s.mount, (T, 6)), sc["a"][:, j],
                           sc["e"][:, j])
        out.append((K, R, p))
    return out


def gtsam_reference(sc, n: int, generic: bool = False):
    """Solve the first ``n`` epochs one by one with GTSAM; returns (points, covariances, seconds)."""
    cams = _gtsam_cameras(sc)
    noise = gtsam.noiseModel.Isotropic.Sigma(2, sc["sigma_px"])
    L = gtsam.symbol_shorthand.L
    X = gtsam.symbol_shorthand.X
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-14)
    start = sc["points"][:n] + 0.05  # a rough start, as a tracker would have from the previous epoch
    pts, covs = np.empty((n, 3)), np.empty((n, 3, 3))
    t0 = time.process_time()
    for t in range(n):
        g = gtsam.NonlinearFactorGraph()
        v = gtsam.Values()
        for j, (K, R, p) in enumerate(cams):
            pose = gtsam.Pose3(gtsam.Rot3(R[t]), p[t])
            if generic:
                g.add(gtsam.GenericProjectionFactorCal3DS2(sc["uv"][t, j], noise, X(j), L(0), K))
                g.add(gtsam.NonlinearEqualityPose3(X(j), pose))
                v.insert(X(j), pose)
            else:
                g.add(gtsam.TriangulationFactorCal3DS2(gtsam.PinholeCameraCal3DS2(pose, K), sc["uv"][t, j],
                                                       noise, L(0)))
        v.insert(L(0), start[t])
        r = gtsam.LevenbergMarquardtOptimizer(g, v, params).optimize()
        pts[t] = r.atPoint3(L(0))
        covs[t] = gtsam.Marginals(g, r).marginalCovariance(L(0))
    return pts, covs, time.process_time() - t0


def _best(fn, repeat):
    """Smallest CPU time of ``repeat`` runs of ``fn`` and the last result.  CPU time, not wall time: on a
    shared machine a run's wall time includes the other processes' turns, by up to several times the run
    (both sides run on one thread: BLAS is held to one where the intersection uses it)."""
    best, out = float("inf"), None
    for _ in range(max(1, repeat)):
        t = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t)
    return best, out


def run(sizes, reference_epochs: int = 1000, propagate_up_to: int = 100_000, seed: int = 0, repeat: int = 2,
        verbose=True):
    rows = []
    say = print if verbose else (lambda *a, **k: None)
    ref = scene(reference_epochs, seed)
    g_sec, (g_pts, g_cov, _) = _best(lambda: gtsam_reference(ref, reference_epochs), repeat)
    gen_n = max(50, reference_epochs // 5)
    gen_sec, _ = _best(lambda: gtsam_reference(ref, gen_n, generic=True), repeat)
    g_rate, gen_rate = reference_epochs / g_sec, gen_n / gen_sec
    ours = intersect(ref["stations"], ref["a"], ref["e"], ref["uv"], sigma_px=ref["sigma_px"])
    d_pt = float(np.max(np.abs(ours.points - g_pts)))
    d_sig = float(np.max(np.abs(ours.sigma - np.sqrt(np.diagonal(g_cov, axis1=1, axis2=2)))))
    say(f"GTSAM TriangulationFactorCal3DS2 + LM + Marginals, one epoch at a time: {g_rate:10.0f} target-epochs/s "
        f"({1e6 / g_rate:.0f} us/epoch, {reference_epochs} epochs)")
    say(f"GTSAM GenericProjectionFactorCal3DS2 + NonlinearEquality + LM + Marginals: {gen_rate:10.0f} target-epochs/s "
        f"({1e6 / gen_rate:.0f} us/epoch, {gen_n} epochs)")
    say(f"theograph vs GTSAM on those epochs: max |point difference| {d_pt:.2e} m, max |sigma difference| "
        f"{d_sig:.2e} m")
    say(f"{'epochs':>9} | {'neglect: epochs/s':>18} {'us/epoch':>9} {'x Triang.':>9} {'x Generic':>9} | "
        f"{'propagate: epochs/s':>20} {'us/epoch':>9} {'x Triang.':>9}")
    for n in sizes:
        sc = scene(n, seed)
        reps = repeat if n < 1_000_000 else 1
        cc = calibration_covariance(sc["stations"]) if n <= propagate_up_to else None

        def neglected():
            return intersect(sc["stations"], sc["a"], sc["e"], sc["uv"], sigma_px=sc["sigma_px"])

        def propagated():
            return intersect(sc["stations"], sc["a"], sc["e"], sc["uv"], sigma_px=sc["sigma_px"],
                             calibration="propagate", calibration_covariance=cc)

        # one untimed call of each first: the first call with new stations builds their batches
        res = neglected()
        if cc is not None:
            propagated()
        # pairs: the GTSAM reference and ours one right after the other, so that both see nearly the same
        # machine speed (it drifts by up to 2x within minutes on a shared machine); the speed-up is the
        # median of the pairs' ratios, the rates the best runs
        times, ratios, p_times, p_ratios = [], [], [], []
        for _ in range(max(1, reps)):
            g, _ = _best(lambda: gtsam_reference(ref, reference_epochs), 1)
            dt, res = _best(neglected, 1)
            times.append(dt)
            ratios.append((n / dt) / (reference_epochs / g))
            if cc is not None:
                dtp, _ = _best(propagated, 1)
                p_times.append(dtp)
                p_ratios.append((n / dtp) / (reference_epochs / g))
        rate = n / min(times)
        prop = n / min(p_times) if p_times else None
        speedup = float(np.median(ratios))
        p_speedup = float(np.median(p_ratios)) if p_ratios else None
        err = float(np.sqrt(np.mean(np.sum((res.points - sc["points"]) ** 2, axis=1))))
        rows.append(dict(epochs=n, rate=rate, us=1e6 / rate, speedup=speedup, speedup_generic=rate / gen_rate,
                         propagate_rate=prop, propagate_speedup=p_speedup, rms_error_m=err,
                         converged=float(np.mean(res.converged))))
        ptxt = (f"{prop:>20.0f} {1e6 / prop:>9.1f} {p_speedup:>9.1f}" if prop else f"{'-':>20} {'-':>9} {'-':>9}")
        say(f"{n:>9} | {rate:>18.0f} {1e6 / rate:>9.2f} {speedup:>9.1f} {rate / gen_rate:>9.1f} | {ptxt}"
            f"   (rms error {err * 1e3:.2f} mm, converged {100 * np.mean(res.converged):.1f} %)", flush=True)
    if len(rows) > 1:
        say(f"cost per epoch at {rows[-1]['epochs']} vs {rows[0]['epochs']} epochs: x{rows[-1]['us'] / rows[0]['us']:.2f}")
    return dict(rows=rows, gtsam_rate=g_rate, generic_rate=gen_rate, max_point_diff_m=d_pt, max_sigma_diff_m=d_sig)


#: Speed-up over GTSAM's per-epoch TriangulationFactor solve each size must reach: (epochs, calibration
#: neglected, calibration propagated); None: no target.
TARGETS = ((1000, 30.0, None), (10_000, None, 10.0))


def check_targets(out: dict) -> tuple[list[str], list[str]]:
    """(missed, unchecked): the :data:`TARGETS` that :func:`run`'s result ``out`` misses, and those it has
    no row (or no propagated run) for."""
    rows = {r["epochs"]: r for r in out["rows"]}
    missed, unchecked = [], []
    for epochs, neglect, propagate in TARGETS:
        r = rows.get(epochs)
        for what, target, key in (("neglected", neglect, "speedup"), ("propagated", propagate, "propagate_speedup")):
            if target is None:
                continue
            if r is None or r.get(key) is None:
                unchecked.append(f"{epochs} epochs, calibration {what}: not run (target >= {target:g}x)")
                continue
            speedup = r[key]
            if not speedup >= target:
                missed.append(f"{epochs} epochs, calibration {what}: {speedup:.1f}x GTSAM's per-epoch "
                              f"TriangulationFactor solve < {target:g}x")
    return missed, unchecked


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m theograph.bench.intersection", description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000, 1_000_000],
                    help="numbers of target-epochs to intersect (default 1000 10000 100000 1000000)")
    ap.add_argument("--reference-epochs", type=int, default=1000,
                    help="epochs solved one by one with GTSAM for the reference rate (default 1000)")
    ap.add_argument("--propagate-up-to", type=int, default=100_000,
                    help="also propagate the calibration's covariance up to this many epochs (default 100000)")
    ap.add_argument("--repeat", type=int, default=2, help="best of this many runs (the machine may be shared)")
    args = ap.parse_args(argv)
    out = run(args.sizes, args.reference_epochs, args.propagate_up_to, repeat=args.repeat)
    missed, unchecked = check_targets(out)
    met = ", ".join(f"{n} epochs >= {t:g}x" + (" (propagated)" if t == p else "")
                    for n, g, p in TARGETS for t in (g, p) if t is not None)
    return verdict(missed, f"all targets met ({met})", unchecked)


if __name__ == "__main__":
    sys.exit(main())
