"""Benchmark: a bundle of free cameras, theograph's free-image factor vs GTSAM's GenericProjectionFactorCal3DS2.

One synthetic test field (points on a 4 m x 3 m wall with +-0.5 m of depth, every image seeing every point
from a cap of positions 5 m in front, rolled by 0 or 90 deg) is solved twice in one run:

- theograph: one pose variable per image (``free-image`` family), the camera's Cal3DS2-equivalent Brown
  intrinsics (k1 k2 p1 p2) fixed, points with 5 cm priors (the same gauge as GTSAM's); theograph's LM loop;
- GTSAM: one ``Pose3`` per image, ``GenericProjectionFactorCal3DS2`` per observation with the same fixed
  Cal3DS2, ``PriorFactorPoint3`` on every point; GTSAM's C++ ``LevenbergMarquardtOptimizer`` with the same
  elimination ordering (points, then poses).

Both start from the same perturbed values and stop on a relative cost decrease of 1e-10.  Printed: CPU
microseconds per observation (process time), the best of ``--repeat`` interleaved pairs after one untimed
pair, and the median of the pairs' ratios theograph / GTSAM (the machine's speed drifts; a pair's two runs
see nearly the same speed).

Then the full adjustment theograph offers on the same field with the camera calibrated in it (focal length,
principal point, k1 k2 p1 p2 free) as a free network (inner constraints on every point, no priors): the solve,
the exact inner-constraint covariances of every unknown, and the statistics of every observation (redundancy
numbers, Baarda's w-tests, MDBs), with its time in seconds; the inner constraints are a border beside the
points' elimination (:mod:`theograph.bordered`).  On a field of ``--dense-images`` images the same adjustment
runs also through the dense path (the inner constraints as one factor of the information matrix) in the same
run: both times, their ratio and how closely the two agree.

Run: ``python -m bench.close_range [--images 100] [--points 200] [--repeat 3] [--dense-images 30]`` (100 x 200: 20 000 image
observations, 1 200 unknowns in the comparison, 1 207 with the camera).
"""

from __future__ import annotations

import argparse
import contextlib
import time

import gtsam
import numpy as np
from theograph.bench import gtsam_levenberg_marquardt
from theograph.factors.free_camera import FreeCameraImages
from theograph.factors.priors import PointPriors

from theograph import bordered
from theograph.datum import InnerConstraints, datum_defect, with_inner_constraints
from theograph.graph import Problem
from theograph.model import camera_parameters
from theograph.model.free_camera import POSE_NAMES, pose_matrices, pose_parameters, pose_vector, project_free
from theograph.simulate.close_range import look_at
from theograph.solver import SolverSettings, prepare, solve

CAMERA = {"focal_px": 3000.0, "cx_px": 1995.0, "cy_px": 1503.0, "k1": -0.05, "k2": 0.02, "p1": 1e-4, "p2": -2e-4}
SIGMA_PX = 0.2
POINT_SIGMA_M = 0.05


def test_field(n_images: int, n_points: int, seed: int = 0):
    """(camera vector (9,), poses (I, 6), points (P, 3) m, image index (M,), point index (M,), uv (M, 2) px):
    every image sees every point."""
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-2, 2, n_points), rng.uniform(-0.5, 0.5, n_points), rng.uniform(0, 3, n_points)])
    cam = camera_parameters(CAMERA).values
    poses = []
    for i in range(n_images):
        az = np.radians(rng.uniform(-35, 35)) - np.pi / 2
        el = np.radians(rng.uniform(-20, 30))
        c = np.array([0.0, 0.0, 1.5]) + 5.0 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        roll = (np.pi / 2 if i % 3 == 1 else 0.0) + rng.normal(0, 0.05)
        poses.append(pose_vector(look_at(c, np.array([0.0, 0.0, 1.5]) + rng.normal(0, 0.1, 3), roll), c))
    poses = np.array(poses)
    img = np.repeat(np.arange(n_images), n_points)
    pt = np.tile(np.arange(n_points), n_images)
    uv = project_free(poses[img], np.repeat(cam[None], img.size, 0), pts[pt]).uv
    uv += rng.normal(0, SIGMA_PX, uv.shape)
    return cam, poses, pts, img, pt, uv


def perturbed(poses, pts, seed=1):
    rng = np.random.default_rng(seed)
    p = poses.copy()
    p[:, :3] += rng.normal(0, 0.01, (len(p), 3))
    p[:, 3:] += rng.normal(0, 1e-3, (len(p), 3))
    return p, pts + rng.normal(0, 0.01, pts.shape), pts + rng.normal(0, POINT_SIGMA_M, pts.shape)


def build_theograph(field, poses0, pts0, prior=None, calibrate: bool = False) -> Problem:
    cam, _, _, img, pt, uv = field
    prob = Problem()
    c = camera_parameters(dict(zip(camera_parameters().names, cam)))
    c.fix(*c.names)
    if calibrate:
        c.free("focal_px", "cx_px", "cy_px", "k1", "k2", "p1", "p2")
    prob.add_camera("K", c)
    images = [f"I{i}" for i in range(len(poses0))]
    for name, p in zip(images, poses0):
        prob.add_pose(name, pose_parameters(dict(zip(POSE_NAMES, p))))
    names = [f"P{j}" for j in range(len(pts0))]
    prob.add_points(names, pts0)
    if prior is not None:
        prob.add_family(PointPriors(names, prior, sigma_m=POINT_SIGMA_M))
    prob.add_family(FreeCameraImages([images[i] for i in img], "K", [names[j] for j in pt], uv, SIGMA_PX))
    return prob


def build_gtsam(field, poses0, pts0, prior):
    cam, _, _, img, pt, uv = field
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
    f, asp, cx, cy, k1, k2, p1, p2 = cam[:8]
    K = gtsam.Cal3DS2(f, f * asp, 0.0, cx, cy, k1, k2, p1, p2)
    noise = gtsam.noiseModel.Isotropic.Sigma(2, SIGMA_PX)
    for m in range(len(uv)):
        graph.add(gtsam.GenericProjectionFactorCal3DS2(uv[m], noise, X(int(img[m])), L(int(pt[m])), K))
    pnoise = gtsam.noiseModel.Isotropic.Sigma(3, POINT_SIGMA_M)
    for j in range(len(pts0)):
        graph.add(gtsam.PriorFactorPoint3(L(j), prior[j], pnoise))
        values.insert(L(j), pts0[j])
    for i, p in enumerate(poses0):
        R, c = pose_matrices(p)  # GTSAM's camera frame is OpenCV's (x right, y down, z forward)
        values.insert(X(i), gtsam.Pose3(gtsam.Rot3(R), c))
    return graph, values


def _ours(field, poses0, pts0, prior):
    t = time.process_time()
    prob = build_theograph(field, poses0, pts0, prior)
    prepare(prob)
    t_build = time.process_time() - t
    t = time.process_time()
    res = solve(prob, SolverSettings(covariance="none", relative_tolerance=1e-10))
    return t_build, time.process_time() - t, res.cost, len({r.iteration for r in res.iterations})


def _gtsam(field, poses0, pts0, prior):
    t = time.process_time()
    graph, values = build_gtsam(field, poses0, pts0, prior)
    t_build = time.process_time() - t
    opt, result, _, t_solve = gtsam_levenberg_marquardt(graph, values, len(pts0), len(poses0))
    return t_build, t_solve, graph.error(result), opt.iterations()


def compare(field, repeat: int = 3):
    """Best (build, solve, cost, iterations) of each side over ``repeat`` interleaved pairs, and the median of
    the pairs' solve ratios theograph / GTSAM."""
    start = perturbed(field[1], field[2])
    _ours(field, *start)
    _gtsam(field, *start)  # untimed: one-time costs of the first calls
    pairs = []
    for i in range(repeat):
        first, second = (_ours, _gtsam) if i % 2 == 0 else (_gtsam, _ours)
        a = first(field, *start)
        b = second(field, *start)
        pairs.append((a, b) if first is _ours else (b, a))
    best = [tuple(min(p[s][k] for p in pairs) for k in (0, 1)) + pairs[-1][s][2:] for s in (0, 1)]
    return best[0], best[1], float(np.median([o[1] / g[1] for o, g in pairs]))


def full_adjustment(field, dense: bool = False) -> dict:
    """Self-calibrating free-network bundle with every statistic; wall-clock seconds of each step.  ``dense``:
    through the dense path (the inner constraints as one factor of the information matrix) instead of the
    border beside the point elimination (:mod:`theograph.bordered`)."""
    with bordered.dense_path() if dense else contextlib.nullcontext():
        return _full_adjustment(field)


def _full_adjustment(field) -> dict:
    from theograph.statistics import delta0, global_test, observation_statistics

    delta0(0.001, 0.8)  # imports scipy.special: once per process, not part of an adjustment
    poses0, pts0, _ = perturbed(field[1], field[2])
    prob = build_theograph(field, poses0, pts0, calibrate=True)
    t0 = time.perf_counter()
    ev = prob.evaluate(jacobians=True, robust=False)
    prob.add_family(InnerConstraints(prob, datum_defect(prob, ev), [f"P{j}" for j in range(len(pts0))], ev))
    t1 = time.perf_counter()
    res = with_inner_constraints(solve(prob, SolverSettings(relative_tolerance=1e-10)))
    t2 = time.perf_counter()
    stats = observation_statistics(res)
    gt = global_test(res)
    t3 = time.perf_counter()
    return {"observations": len(field[5]), "unknowns": prob.structure.n_estimated, "datum_s": t1 - t0,
            "solve_and_covariance_s": t2 - t1, "statistics_s": t3 - t2, "total_s": t3 - t0, "sigma0": res.sigma0,
            "global_test": gt.text(), "w_flagged": int(stats.flagged("w").size),
            "min_redundancy": float(np.min(stats.redundancy)), "redundancy": stats.redundancy, "w": stats.w}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m theograph.bench.close_range", description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=100)
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3, help="interleaved pairs of runs (default 3)")
    ap.add_argument("--dense-images", type=int, default=30,
                    help="images of the field on which the full adjustment is also run through the dense path "
                         "(default 30; 0: not)")
    args = ap.parse_args(argv)
    field = test_field(args.images, args.points)
    m = len(field[5])
    ours, theirs, ratio = compare(field, args.repeat)
    print(f"{m} image observations, {args.images} free poses, {args.points} points (camera fixed, 5 cm point priors)")
    print(f"  build  us/obs: theograph {1e6 * ours[0] / m:.1f}, GTSAM {1e6 * theirs[0] / m:.1f}")
    print(f"  solve  us/obs: theograph {1e6 * ours[1] / m:.1f}, GTSAM {1e6 * theirs[1] / m:.1f}; ratio {ratio:.2f} "
          f"(median of {args.repeat} pairs)")
    print(f"  final cost: theograph {ours[2]:.6g}, GTSAM {theirs[2]:.6g}; iterations {ours[3]} / {theirs[3]}")
    full = full_adjustment(field)
    print(f"full adjustment: {full['observations']} observations, {full['unknowns']} unknowns (camera calibrated, "
          f"free network): datum {full['datum_s']:.2f} s, solve and covariances {full['solve_and_covariance_s']:.2f} s, "
          f"statistics {full['statistics_s']:.2f} s, total {full['total_s']:.2f} s; sigma0 {full['sigma0']:.3f}, "
          f"{full['w_flagged']} w-test(s) flagged, smallest redundancy number {full['min_redundancy']:.3f}")
    if args.dense_images:
        small = test_field(args.dense_images, args.points)
        border, dense = full_adjustment(small), full_adjustment(small, dense=True)
        same = max(float(np.max(np.abs(border["redundancy"] - dense["redundancy"]))),
                   float(np.max(np.abs(border["w"] - dense["w"]) / np.maximum(1.0, np.abs(dense["w"])))))
        print(f"full adjustment of {border['observations']} observations, {border['unknowns']} unknowns: border "
              f"{border['total_s']:.2f} s (solve and covariances {border['solve_and_covariance_s']:.2f} s, statistics "
              f"{border['statistics_s']:.2f} s), dense {dense['total_s']:.2f} s (solve and covariances "
              f"{dense['solve_and_covariance_s']:.2f} s, statistics {dense['statistics_s']:.2f} s); ratio dense / border "
              f"{dense['total_s'] / border['total_s']:.1f}; redundancy numbers and w-tests agree to {same:.1e}")
    return ours, theirs, ratio, full


if __name__ == "__main__":
    main()
