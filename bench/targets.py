"""Spot-centre benchmark: bias and scatter of the centroid and the Gaussian fit vs noise, against the CRB.

Run:  ``python -m theograph.bench.targets [--trials N] [--seed S] [--quick]`` (exit status 1: a target missed).
A second, smaller table gives the same statistics for the marker, corner and pole methods at one noise
level (``--other-trials`` images each).

Set-up: pixel-integrated Gaussian spots (sigma 1.0 px and 0.6 px), peak 1000 DN on a 100 DN background,
21 x 21 px ROI, additive Gaussian noise sigma_n = peak / SNR.  The true centre is put at five sub-pixel
phases (0, 1/8, 1/4, 3/8, 1/2 px in both u and v) so that pixel-phase ("pixel locking") bias shows.
For every phase ``--trials`` noisy images are measured by both methods with default settings (noise
estimated from the data).

Columns: ``bias`` = the largest |mean error| over phases and axes (px), ``+-`` its Monte-Carlo
standard error (std / sqrt(trials); the largest of ten means of pure noise is ~2.5 times that);
``std`` = pooled standard deviation about the per-phase means (px, u and v pooled); ``/CRB`` =
std / sqrt(CRB) with the CRB of :func:`theograph.targets.spot_centre_crb` (flux, sigma, background
unknown; u and v and phases pooled);
``rep/MC`` = median reported sigma (from the covariance) / Monte-Carlo std; ``fail`` = measurements that
raised (counted, left out; almost all are "no spot found" from the detection threshold min_snr = 5 on
the 3 x 3 mean).  Targets: bias < 0.05 px; Gaussian-fit std within 20 % of the CRB; checked on the rows
where at least 95 % of the spots were detected (the others are below the detection limit and their
statistics are those of the few noise realisations that happened to pass it).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from theograph.bench import verdict

from theograph.errors import TheographError
from theograph.targets import (
    add_noise,
    centroid_spot,
    fit_gaussian_spot,
    measure_checker_corner,
    measure_disc_marker,
    measure_pole_top,
    measure_ring_marker,
    render_checker_corner,
    render_disc,
    render_gaussian_spot,
    render_pole,
    render_ring,
    spot_centre_crb,
)

PEAK = 1000.0
BACKGROUND = 100.0
SHAPE = (21, 21)
PHASES = (0.0, 0.125, 0.25, 0.375, 0.5)
SNRS = (200, 100, 50, 20, 10, 5)
SIGMAS = (1.0, 0.6)


def _stats(errors_by_phase, reported_by_phase):
    """(bias, pooled std, mean reported sigma / std, failures) of per-phase error lists."""
    bias, sq, n, rep = 0.0, 0.0, 0, []
    for e, r in zip(errors_by_phase, reported_by_phase, strict=True):
        if len(e) < 2:
            continue
        e = np.asarray(e)
        mean = e.mean(axis=0)
        bias = max(bias, float(np.max(np.abs(mean))))
        sq += float(((e - mean) ** 2).sum())
        n += e.size - 2
        rep.extend(np.asarray(r).ravel())
    std = float(np.sqrt(sq / n)) if n else float("nan")
    # Median: at low SNR a few fits collapse the spot into one pixel and (rightly) report a huge sigma.
    ratio = float(np.median(rep) / std) if rep and std > 0 else float("nan")
    return bias, std, ratio


def run(trials: int, seed: int, sigmas=SIGMAS, snrs=SNRS) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for sigma in sigmas:
        for snr in snrs:
            noise = PEAK / snr
            res = {"centroid": ([], [], 0), "gaussian": ([], [], 0)}
            errs = {k: [[] for _ in PHASES] for k in res}
            reps = {k: [[] for _ in PHASES] for k in res}
            fails = {k: 0 for k in res}
            crb_var = []
            for p, ph in enumerate(PHASES):
                truth = np.array([10.0 + ph, 10.0 + ph])
                clean = render_gaussian_spot(SHAPE, truth, sigma, peak=PEAK, background=BACKGROUND)
                crb = spot_centre_crb(truth, sigma, 2 * np.pi * sigma ** 2 * PEAK, BACKGROUND, noise,
                                      half_window_px=10)
                crb_var.append(np.diag(crb))
                for _ in range(trials):
                    img = add_noise(clean, rng, read_noise=noise)
                    for name, fn in (("centroid", centroid_spot), ("gaussian", fit_gaussian_spot)):
                        try:
                            m = fn(img)
                        except TheographError:
                            fails[name] += 1
                            continue
                        errs[name][p].append(m.centre_px - truth)
                        reps[name][p].append(m.sigma_px)
            crb_sigma = float(np.sqrt(np.mean(crb_var)))
            row = {"sigma": sigma, "snr": snr, "noise": noise, "crb": crb_sigma, "n": trials * len(PHASES)}
            for name in res:
                bias, std, ratio = _stats(errs[name], reps[name])
                row[name] = {"bias": bias, "std": std, "crb_ratio": std / crb_sigma, "rep_ratio": ratio,
                             "fail": fails[name]}
            rows.append(row)
    return rows


def format_table(rows: list[dict], trials: int) -> str:
    head = ("| spot sigma px | peak SNR | noise DN | CRB sigma px | centroid bias | +- | centroid std | /CRB | "
            "rep/MC | fail | fit bias | +- | fit std | /CRB | rep/MC | fail |")
    sep = "|" + "---|" * 16
    lines = [f"Monte-Carlo: {trials} trials x {len(PHASES)} sub-pixel phases per row; errors in px.", "",
             head, sep]
    for r in rows:
        c, g = r["centroid"], r["gaussian"]
        lines.append(
            f"| {r['sigma']:.1f} | {r['snr']:d} | {r['noise']:.1f} | {r['crb']:.4f} | {c['bias']:.4f} | "
            f"{c['std'] / np.sqrt(trials):.4f} | {c['std']:.4f} | {c['crb_ratio']:.2f} | {c['rep_ratio']:.2f} | "
            f"{c['fail']} | {g['bias']:.4f} | {g['std'] / np.sqrt(trials):.4f} | {g['std']:.4f} | "
            f"{g['crb_ratio']:.2f} | {g['rep_ratio']:.2f} | {g['fail']} |")
    return "\n".join(lines)


def check_targets(rows: list[dict]) -> tuple[list[str], list[str]]:
    """(missed, unchecked): the targets the rows miss (bias < 0.05 px for both methods, fit std within 20 %
    of the CRB) and the rows not checked (fewer than 95 % of their spots detected)."""
    misses, unchecked = [], []
    for r in rows:
        tag = f"sigma {r['sigma']} px, SNR {r['snr']}"
        if r["gaussian"]["fail"] > 0.05 * r["n"]:
            unchecked.append(f"{tag}: {r['gaussian']['fail']} of {r['n']} spots not detected")
            continue
        for name in ("centroid", "gaussian"):
            if not r[name]["bias"] < 0.05:
                misses.append(f"{tag}: {name} bias {r[name]['bias']:.4f} px >= 0.05")
        if not abs(r["gaussian"]["crb_ratio"] - 1.0) <= 0.2:
            misses.append(f"{tag}: fit std / CRB = {r['gaussian']['crb_ratio']:.3f} outside 1 +- 0.2")
    return misses, unchecked


def run_other(trials: int, seed: int, noise: float = 10.0) -> str:
    """Bias / scatter / reported-vs-MC table for the non-spot targets at one noise level (grey, DN)."""
    rng = np.random.default_rng(seed + 1)
    t_m = np.array([30.37, 28.81])
    t_c = np.array([20.31, 19.64])
    t_p = np.array([20.31, 12.64])
    cases = [
        ("disc, 9 x 6.5 px ellipse, contrast 170", measure_disc_marker, t_m,
         render_disc((60, 64), t_m, (9.0, 6.5), 0.6, ink=30.0, paper=200.0, blur_sigma_px=0.8),
         ("edge_fit", "moments", "contour")),
        ("ring, 12 x 10 / 6 x 5 px, contrast 170", measure_ring_marker, t_m,
         render_ring((60, 64), t_m, (12.0, 10.0), (6.0, 5.0), 0.3, ink=30.0, paper=200.0, blur_sigma_px=0.8),
         ("edge_fit", "moments", "contour")),
        ("checker corner, 29 deg, contrast 180", measure_checker_corner, t_c,
         render_checker_corner((41, 41), t_c, angle_rad=0.5, dark=20.0, bright=200.0, blur_sigma_px=0.8),
         ("edge_fit", "cornersubpix")),
        ("pole top, width 4 px, tilt 0.05 rad, contrast 150", measure_pole_top, t_p,
         render_pole((50, 41), t_p, 4.0, tilt_rad=0.05, pole=30.0, sky=180.0, blur_sigma_px=0.8),
         ("edge_fit", "profiles")),
    ]
    lines = [f"Other targets: blur sigma 0.8 px, noise sigma {noise:g} DN, {trials} trials each; errors in px.",
             "", "| target | method | bias | std (u, v mean) | rep/MC | fail |", "|---|---|---|---|---|---|"]
    for name, fn, truth, clean, methods in cases:
        for method in methods:
            errs, reps, fails = [], [], 0
            for _ in range(trials):
                try:
                    m = fn(add_noise(clean, rng, read_noise=noise), method=method)
                except TheographError:
                    fails += 1
                    continue
                errs.append(m.centre_px - truth)
                if m.sigma_px is not None:
                    reps.append(m.sigma_px)
            e = np.asarray(errs)
            std = e.std(axis=0, ddof=1)
            rep = f"{np.median(reps) / std.mean():.2f}" if reps else "-"
            lines.append(f"| {name} | {method} | {np.abs(e.mean(axis=0)).max():.4f} | {std.mean():.4f} | "
                         f"{rep} | {fails} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m theograph.bench.targets", description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200, help="noisy images per sub-pixel phase (default 200)")
    ap.add_argument("--seed", type=int, default=20240608)
    ap.add_argument("--other-trials", type=int, default=None,
                    help="noisy images per method in the marker/corner/pole table (default 200, 40 with "
                         "--quick; 0 skips it)")
    ap.add_argument("--quick", action="store_true", help="40 trials, sigma 1.0 only, 40 other trials")
    args = ap.parse_args(argv)
    trials = 40 if args.quick else args.trials
    sigmas = (1.0,) if args.quick else SIGMAS
    t0 = time.perf_counter()
    rows = run(trials, args.seed, sigmas=sigmas)
    print(format_table(rows, trials))
    other_trials = args.other_trials if args.other_trials is not None else (40 if args.quick else 200)
    if other_trials > 0:
        print()
        print(run_other(other_trials, args.seed))
    misses, unchecked = check_targets(rows)
    print()
    print(f"elapsed {time.perf_counter() - t0:.1f} s")
    return verdict(misses, "all targets met (bias < 0.05 px; Gaussian-fit std within 20 % of the CRB)", unchecked)


if __name__ == "__main__":
    sys.exit(main())
