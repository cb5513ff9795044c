"""Benchmark: the live tracking chain on three simulated stations at 50 Hz, and the coverage of its ellipsoids.

Scenario: :func:`theograph.tracking.simulation.range_scenario` (three theodolite-cameras 1-2 km apart
following an aircraft at 80 m/s through a 2 g turn; 256 x 192 px frames rendered from the true instruments,
encoders at 200 Hz, 20 us timestamp jitter; every run's true instruments differ from the calibration by one
draw from its covariance).  Motion model: constant acceleration, white-noise jerk ``q = 50 m^2/s^5``.

1. Latency and throughput (one run of ``--duration`` s with each spot method, the noise-weighted Gaussian
   fit and the faster centroid): per epoch, the time from the arrival of the last
   frame it uses to its updated filtered position and covariance, on one simulated processor that spends
   the CPU time each step really took here (:mod:`theograph.tracking.simulation`): median and 99th
   percentile, also as fractions of the frame period (20 ms); sustained epochs per second of CPU time; and,
   as a reference measured in the same run, the CPU time of one :func:`theograph.intersection.intersect`
   call on one epoch of three stations.
2. Accuracy and coverage over ``--runs`` runs of ``--run-duration`` s: RMS 3-D position error against the
   truth, filtered and smoothed, and the fraction of epochs whose true position lies inside the reported
   95 % ellipsoid (calibration uncertainty included; goal 93-97 %), with its spread over runs.

Run: ``python -m bench.tracking [--runs 100] [--run-duration 2] [--duration 10]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.stats

from theograph.intersection import intersect
from theograph.tracking.motion import MotionModel
from theograph.tracking.simulation import range_scenario, run
from theograph.tracking.tracker import Tracker, TrackSettings, TrackStation

MODEL = MotionModel("ca", 50.0)
K95 = float(scipy.stats.chi2.ppf(0.95, 3))


def track(seed: int, duration_s: float, faults=None, spot: str = "fit"):
    """One simulated run: (scenario, finished TrackResult, RunStats); ``spot`` the spot method ('fit':
    weighted by the cameras' noise, or 'centroid')."""
    from theograph.tracking.detection import make_detector

    sc = range_scenario(seed=seed, duration_s=duration_s)
    detector = sc.detector() if spot == "fit" else make_detector("spot", method="centroid")
    tr = Tracker([TrackStation(s.name, s, sc.encoder_sigma_rad) for s in sc.stations], detector,
                 TrackSettings(MODEL, frame_rate_hz=sc.fps), sc.calibration)
    stats = run(tr, sc.devices(faults or {}))
    return sc, tr.finish(), stats


def intersect_reference_s(sc, result, repeat: int = 50) -> float:
    """CPU seconds of one single-epoch intersect() call (neglected calibration) on an epoch of the run."""
    est = next(e for e in result.filtered if e.kind == "point" and len(e.observations) == 3)
    sts = {s.name: s for s in sc.stations}
    a = np.array([[o[1] for o in est.observations]])
    e = np.array([[o[2] for o in est.observations]])
    uv = np.array([[o[3] for o in est.observations]])
    order = [sts[o[0]] for o in est.observations]
    t0 = time.thread_time()
    for _ in range(repeat):
        intersect(order, a, e, uv, sigma_px=0.05, sigma_read_rad=5e-6)
    return (time.thread_time() - t0) / repeat


def latency(duration_s: float = 10.0, seed: int = 0, spot: str = "fit") -> dict:
    sc, res, stats = track(seed, duration_s, spot=spot)
    lat = stats.latency_s
    ref = intersect_reference_s(sc, res)
    period = 1.0 / sc.fps
    return {"epochs": stats.epochs, "latency_median_ms": 1e3 * float(np.median(lat)),
            "latency_p99_ms": 1e3 * float(np.percentile(lat, 99)),
            "median_over_period": float(np.median(lat)) / period, "p99_over_period": float(np.percentile(lat, 99)) / period,
            "epochs_per_s": stats.epochs_per_s, "cpu_per_epoch_ms": 1e3 * stats.compute_s / stats.epochs,
            "intersect_ms": 1e3 * ref, "cpu_per_epoch_over_intersect": stats.compute_s / stats.epochs / ref}


def coverage(runs: int = 100, duration_s: float = 2.0, seed0: int = 1000, progress=None) -> dict:
    """Coverage and accuracy over ``runs`` simulated runs (module docstring, item 2)."""
    from theograph.progress import counting

    out = {w: {"inside": [], "err2": [], "per_run": []} for w in ("filtered", "smoothed")}
    with counting(progress, runs, "runs") as bar:
        for k in range(runs):
            sc, res, _ = track(seed0 + k, duration_s)
            for which, acc in out.items():
                t, p, _, C, _ = res.arrays(which)
                err = p - sc.target(t)
                m = np.einsum("ni,nij,nj->n", err, np.linalg.inv(C), err)
                acc["inside"] += list(m <= K95)
                acc["err2"] += list(np.sum(err * err, axis=1))
                acc["per_run"].append(float(np.mean(m <= K95)))
            bar.advance()
    fig = {"runs": runs, "run_duration_s": duration_s}
    for which, acc in out.items():
        fig[f"{which}_coverage"] = float(np.mean(acc["inside"]))
        fig[f"{which}_coverage_run_p10_p90"] = [float(np.percentile(acc["per_run"], q)) for q in (10, 90)]
        fig[f"{which}_rms_error_mm"] = 1e3 * float(np.sqrt(np.mean(acc["err2"])))
        fig[f"{which}_epochs"] = len(acc["inside"])
    return fig


def main(argv=None):
    from theograph.progress import Progress

    ap = argparse.ArgumentParser(prog="python -m theograph.bench.tracking", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of the latency run")
    ap.add_argument("--runs", type=int, default=100, help="runs of the coverage check")
    ap.add_argument("--run-duration", type=float, default=2.0, help="seconds of each coverage run")
    ap.add_argument("--latency-only", action="store_true", help="skip the coverage runs")
    args = ap.parse_args(argv)
    lats = {}
    for spot in ("fit", "centroid"):
        lat = lats[spot] = latency(args.duration, spot=spot)
        print(f"spot {spot}: latency, 3 stations at 50 Hz, {lat['epochs']} epochs: median "
              f"{lat['latency_median_ms']:.2f} ms ({lat['median_over_period']:.2f} frame periods), p99 "
              f"{lat['latency_p99_ms']:.2f} ms ({lat['p99_over_period']:.2f} frame periods)")
        print(f"spot {spot}: sustained {lat['epochs_per_s']:.0f} epochs per CPU second ({lat['cpu_per_epoch_ms']:.2f} "
              f"ms per epoch = {lat['cpu_per_epoch_over_intersect']:.1f} x one intersect() call of "
              f"{lat['intersect_ms']:.2f} ms)")
    if args.latency_only:
        return {"latency": lats}
    cov = coverage(args.runs, args.run_duration, progress=Progress())
    for which in ("filtered", "smoothed"):
        lo, hi = cov[f"{which}_coverage_run_p10_p90"]
        print(f"{which}: RMS 3-D error {cov[f'{which}_rms_error_mm']:.1f} mm, inside the 95 % ellipsoid "
              f"{100 * cov[f'{which}_coverage']:.1f} % of {cov[f'{which}_epochs']} epochs in {cov['runs']} runs "
              f"(per run, 10-90 %: {100 * lo:.0f}-{100 * hi:.0f} %)")
    return {"latency": lats, "coverage": cov}


if __name__ == "__main__":
    main()
