"""Benchmark: theograph's batched projection factor vs GTSAM's built-in GenericProjectionFactorCal3DS2.

The same projection problem is built twice from one synthetic ring network (theograph.simulate.ring):
20 stations, each image its own encoder pointing, points seen ~10 times, Brown k1 k2 p1 p2 distortion.

- theograph: station variables with x, y, z, orientation, tilt_x, tilt_y free (6 DOF), camera and its
  mounts fixed, point variables with 5 cm priors; solved by theograph's LM loop (observability check included).
- GTSAM: one Pose3 per station (the same 6 DOF), ``body_P_sensor`` per image = the encoder pose of that
  image (a constant), Cal3DS2 fixed, PriorFactorPoint3; solved by GTSAM's C++ LevenbergMarquardtOptimizer
  with the same elimination ordering as theograph's (points, then stations).

Both start from the same perturbed values and stop on a relative cost decrease of 1e-10.  Printed, one row
per size: CPU microseconds per observation (process time, so that other load on the machine does not
distort the ratio; everything here runs on one thread), best of ``--repeat`` interleaved runs after one
untimed pair, of

- the build: GTSAM's NonlinearFactorGraph and Values; theograph's Problem and ``prepare`` (families'
  indices, structure, the point-block layout), both made before the solve is timed;
- the converged solve; the covariance of every variable (GTSAM: ``marginalCovariance`` of every point and
  station from its Bayes tree);
- the ratios theograph / GTSAM of the build, the solve, the covariance, build + solve and all three;
- our solve cost per observation at the largest size over that at 1e4 (or the smallest size, if none is
  as large), from pairs of solves run one right after the other;
- the peak memory of each side, each in a process of its own.

Each ratio is the median over the interleaved pairs (one side right after the other, which side first
alternating) of their ratio: the machine's speed drifts by up to 2x over seconds to minutes (a shared
virtual machine), and a pair's two runs see nearly the same speed, where the best runs of the two sides may
come from different moments.

The peak memory of each side (build, solve and covariances) is measured in a process of its own
(``--no-memory`` skips it); ``--plot FILE.svg`` draws the microseconds per observation against the size
for both sides.  The 1e6 size takes minutes: ``--sizes 1000 10000 100000 1000000 --repeat 1``.

Then, per size, our solve on ``--threads`` threads (default 2; :func:`theograph.threads.threads`, over the
chunks of the factor evaluation) against one thread, pair by pair: the one-thread CPU and wall time, the
threaded wall time and the speed-up of the wall time.

Run: ``python -m bench.factors [--sizes 1000 10000 100000] [--repeat 5] [--plot scaling.svg] [--threads 2]``.
"""

from __future__ import annotations

import argparse
import contextlib
import multiprocessing
import resource
import sys
import time

import gtsam
import numpy as np
from theograph.bench import gtsam_levenberg_marquardt, verdict
from theograph.factors.priors import PointPriors
from theograph.factors.projection import ProjectionFactors

from theograph.graph import Problem
from theograph.model import camera_parameters, camera_pose, mount_parameters, station_parameters, world_from_station
from theograph.model.parameters import STATION_INDEX
from theograph.simulate.ring import ring_network
from theograph.solver import SolverSettings, marginal_covariances, prepare, solve

MIN_SIZE = 100  # observations: smaller problems have no points to eliminate in a meaningful batch
POSE_PARAMS = ("x", "y", "z", "orientation", "tilt_x", "tilt_y")
POINT_SIGMA_M = 0.05


def perturbed(net, seed=1):
    rng = np.random.default_rng(seed)
    st = net.stations.copy()
    st[:, [STATION_INDEX[p] for p in ("x", "y", "z")]] += rng.normal(0, 0.05, (len(st), 3))
    st[:, [STATION_INDEX[p] for p in ("orientation", "tilt_x", "tilt_y")]] += rng.normal(0, 1e-3, (len(st), 3))
    pts = net.points + rng.normal(0, 0.02, net.points.shape)
    prior = net.points + rng.normal(0, POINT_SIGMA_M, net.points.shape)
    return st, pts, prior


def build_theograph(net, st0, pts0, prior):
    prob = Problem()
    station_names, mount_names = station_parameters().names, mount_parameters().names
    for s in range(len(st0)):
        ps = station_parameters(dict(zip(station_names, st0[s])))
        ps.fix(*station_names).free(*POSE_PARAMS)
        prob.add_station(f"S{s}", ps)
        mt = mount_parameters(dict(zip(mount_names, net.mounts[s])))
        prob.add_mount(f"S{s}", "cam", mt.fix(*mount_names))
    cam = camera_parameters(dict(zip(camera_parameters().names, net.camera)))
    cam.fix(*cam.names)
    prob.add_camera("cam", cam)
    names = [f"P{j}" for j in range(len(pts0))]
    prob.add_points(names, pts0)
    prob.add_family(PointPriors(names, prior, sigma_m=POINT_SIGMA_M))
    prob.add_family(ProjectionFactors([f"S{s}" for s in net.station], "cam", [names[j] for j in net.point],
                                      net.a, net.e, net.uv, net.sigma_px))
    return prob


def station_pose3(st_row) -> gtsam.Pose3:
    """The station frame's world pose (x, y, z, orientation, tilts) as a Pose3."""
    R_world_station = world_from_station(st_row[None, :])[0]
    return gtsam.Pose3(gtsam.Rot3(R_world_station), st_row[[STATION_INDEX[p] for p in ("x", "y", "z")]])


def build_gtsam(net, st0, pts0, prior):
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    X = gtsam.symbol_shorthand.X
    L = gtsam.symbol_shorthand.L
    k1, k2, p1, p2 = net.camera[[4, 5, 6, 7]]
    f, asp, cx, cy = net.camera[:4]
    K = gtsam.Cal3DS2(f, f * asp, 0.0, cx, cy, k1, k2, p1, p2)
    noise = gtsam.noiseModel.Isotropic.Sigma(2, net.sigma_px)
    # body_P_sensor: the camera's pose in the station frame for that image's readings (constant).
    st_local = net.stations[net.station].copy()
    st_local[:, [STATION_INDEX[p] for p in POSE_PARAMS]] = 0.0
    R_sc, p_sc = camera_pose(st_local, net.mounts[net.station], net.a, net.e)
    for m in range(len(net.a)):
        graph.add(gtsam.GenericProjectionFactorCal3DS2(net.uv[m], noise, X(int(net.station[m])),
                                                       L(int(net.point[m])), K, False, False,
                                                       gtsam.Pose3(gtsam.Rot3(R_sc[m]), p_sc[m])))
    pnoise = gtsam.noiseModel.Isotropic.Sigma(3, POINT_SIGMA_M)
    for j in range(len(pts0)):
        graph.add(gtsam.PriorFactorPoint3(L(j), prior[j], pnoise))
        values.insert(L(j), pts0[j])
    for s in range(len(st0)):
        values.insert(X(s), station_pose3(st0[s]))
    return graph, values


def _ours(net, st0, pts0, prior, covariance: bool = True):
    t = time.process_time()
    prob = build_theograph(net, st0, pts0, prior)
    prepare(prob)  # the GTSAM factor objects, as the GTSAM side builds its graph before it is timed
    t_build = time.process_time() - t
    t = time.process_time()
    res = solve(prob, SolverSettings(covariance="none", relative_tolerance=1e-10))
    t_solve = time.process_time() - t
    t = time.process_time()
    if covariance:
        marginal_covariances(prob)
    return t_build, t_solve, time.process_time() - t, len({r.iteration for r in res.iterations}), res.cost


def growth(first: int, last: int, repeat: int) -> float:
    """Our solve cost per observation at ``last`` observations over that at ``first``: the median over
    ``repeat`` pairs of solves run one right after the other.  (The table's rows are minutes apart, and the
    machine's speed may differ by 2x between them.)"""
    problems = {}
    for n in (first, last):
        net = ring_network(n, seed=n)
        problems[n] = (net, *perturbed(net))
    per_obs = {n: [] for n in problems}
    for i in range(repeat):
        for n in ((first, last) if i % 2 == 0 else (last, first)):
            per_obs[n].append(_ours(*problems[n], covariance=False)[1] / n)
    return float(np.median(np.array(per_obs[last]) / np.array(per_obs[first])))


def threaded(size: int, repeat: int, n_threads: int = 2) -> dict[str, float]:
    """Our solve at ``size`` observations on one thread and on ``n_threads`` (:func:`theograph.threads.threads`),
    ``repeat`` pairs, which runs first alternating: the medians of the one-thread CPU and wall times, of the
    threaded wall and CPU times (s), and of the pairs' speed-up (one-thread wall over threaded wall)."""
    from theograph.threads import threads

    net = ring_network(size, seed=size)
    data = (net, *perturbed(net))
    times = {1: [], n_threads: []}
    for i in range(repeat + 1):  # the first pair untimed
        for k in ((1, n_threads) if i % 2 == 0 else (n_threads, 1)):
            prob = build_theograph(*data)
            prepare(prob)
            with threads(k):
                t, w = time.process_time(), time.perf_counter()
                solve(prob, SolverSettings(covariance="none", relative_tolerance=1e-10))
                if i:
                    times[k].append((time.process_time() - t, time.perf_counter() - w))
    one, many = np.array(times[1]), np.array(times[n_threads])
    return {"cpu_1": float(np.median(one[:, 0])), "wall_1": float(np.median(one[:, 1])),
            "wall_n": float(np.median(many[:, 1])), "cpu_n": float(np.median(many[:, 0])),
            "speedup": float(np.median(one[:, 1] / many[:, 1]))}


def _gtsam(net, st0, pts0, prior):
    t = time.process_time()
    graph, values = build_gtsam(net, st0, pts0, prior)
    t_build = time.process_time() - t
    opt, result, ordering, t_solve = gtsam_levenberg_marquardt(graph, values, len(pts0), len(st0))
    t = time.process_time()
    lin = graph.linearize(result)
    bt = lin.eliminateMultifrontal(ordering)
    for j in range(len(pts0)):
        bt.marginalCovariance(gtsam.symbol_shorthand.L(j))
    for s in range(len(st0)):
        bt.marginalCovariance(gtsam.symbol_shorthand.X(s))
    return t_build, t_solve, time.process_time() - t, opt.iterations(), graph.error(result)


def run(size: int, repeat: int = 1):
    """``repeat`` pairs of runs, interleaved, the side that runs first alternating (so that neither always
    runs on what the other left in the caches).  Returns the best times of each side and, per quantity
    (build, solve, covariance, build + solve, all three), the median of the pairs' ratios."""
    net = ring_network(size, seed=size)
    st0, pts0, prior = perturbed(net)
    # One untimed pair first: the first run in a process pays one-time costs (imports done on first use,
    # numpy's and GTSAM's first calls, the BLAS thread controller), which are not the solve's.
    _ours(net, st0, pts0, prior)
    _gtsam(net, st0, pts0, prior)
    runs = []
    for i in range(repeat):
        if i % 2:
            theirs = _gtsam(net, st0, pts0, prior)
            runs.append((_ours(net, st0, pts0, prior), theirs))
        else:
            ours = _ours(net, st0, pts0, prior)
            runs.append((ours, _gtsam(net, st0, pts0, prior)))

    def best(side):
        r = [x[side] for x in runs]
        return (min(x[0] for x in r), min(x[1] for x in r), min(x[2] for x in r), r[-1][3], r[-1][4])

    ratios = {q: float(np.median([f(o) / f(g) for o, g in runs]))
              for q, f in (("build", lambda x: x[0]), ("solve", lambda x: x[1]), ("cov", lambda x: x[2]),
                           ("build+solve", lambda x: x[0] + x[1]), ("total", lambda x: x[0] + x[1] + x[2]))}
    return best(0), best(1), ratios


def _peak_of(side: str, size: int) -> float:
    """In a fresh process: build, solve and compute the covariances of one side; its peak resident memory
    (MB).  A side that runs out of memory is reported as NaN."""
    net = ring_network(size, seed=size)
    (_ours if side == "ours" else _gtsam)(net, *perturbed(net))
    # The process's own high-water mark (Linux): getrusage's ru_maxrss keeps the parent's across the
    # spawn's fork and exec, so a child of a large parent would report the parent's peak.
    with contextlib.suppress(OSError), open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024.0  # kB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def peak_memory(size: int) -> dict[str, float]:
    """Peak memory (MB) of each side at ``size`` observations, each in a process of its own (spawned: it
    inherits none of this process's memory)."""
    out = {}
    ctx = multiprocessing.get_context("spawn")
    for side in ("ours", "gtsam"):
        with ctx.Pool(1) as pool:
            try:
                out[side] = pool.apply(_peak_of, (side, size))
            except (MemoryError, multiprocessing.pool.MaybeEncodingError):
                out[side] = float("nan")
    return out


def scaling_svg(rows) -> str:
    """SVG text: microseconds per observation (build, solve, covariance) against the number of
    observations, both sides (``rows`` as :func:`main` returns them)."""
    from theograph.report.plotting import Axes, Series, figure_svg

    n = np.array([r[0] for r in rows], float)
    panels = []
    for q, title in ((0, "build"), (1, "solve"), (2, "covariance")):
        ours = np.array([1e6 * r[1][q] / r[0] for r in rows])
        theirs = np.array([1e6 * r[2][q] / r[0] for r in rows])
        panels.append(Axes([Series(n, ours, "theograph"), Series(n, theirs, "GTSAM C++ (GenericProjectionFactorCal3DS2, LM)",
                                                                 dash="5,3")],
                           title=title, xlabel="observations", ylabel="CPU us per observation", log_x=True))
    return figure_svg(panels, ncols=3, panel_width=300, title="bench.factors: cost per observation")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m theograph.bench.factors", description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000],
                    help="numbers of observations, one problem each (default 1000 10000 100000; 1000000 takes "
                         "minutes)")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved pairs of runs (default 5)")
    ap.add_argument("--no-memory", action="store_true", help="skip the peak memory of each side")
    ap.add_argument("--plot", metavar="FILE.svg", help="write the scaling plot (us per observation) there")
    ap.add_argument("--threads", type=int, default=2,
                    help="also time our solve on this many threads against one (default 2; 1: skip)")
    args = ap.parse_args(argv)
    if min(args.sizes) < MIN_SIZE or args.repeat < 1:
        ap.error(f"--sizes must be at least {MIN_SIZE} observations and --repeat at least 1, got --sizes "
                 f"{' '.join(map(str, args.sizes))} --repeat {args.repeat}")
    print("CPU us per observation (best of the pairs) and ratios theograph / GTSAM (median of the pairs' ratios)")
    print(f"{'obs':>8} | {'build':>13} {'solve':>13} {'cov':>13} | {'ratio: build':>12} {'solve':>5} {'cov':>5} "
          f"{'b+s':>5} {'total':>5} | {'peak MB':>11} | iterations")
    print(f"{'':>8} | {'ours / GTSAM':>13} {'ours / GTSAM':>13} {'ours / GTSAM':>13} | {'':>12} {'':>5} {'':>5} "
          f"{'':>5} {'':>5} | {'ours / GTSAM':>11} |")
    rows = []
    for n in args.sizes:
        ours, theirs, ratio = run(n, args.repeat)
        peak = {"ours": float("nan"), "gtsam": float("nan")} if args.no_memory else peak_memory(n)
        rows.append((n, ours, theirs, ratio, peak))
        us = [f"{1e6 * a / n:.1f} / {1e6 * b / n:.1f}" for a, b in zip(ours[:3], theirs[:3])]
        print(f"{n:>8} | {us[0]:>13} {us[1]:>13} {us[2]:>13} | {ratio['build']:>12.2f} {ratio['solve']:>5.2f} "
              f"{ratio['cov']:>5.2f} {ratio['build+solve']:>5.2f} {ratio['total']:>5.2f} | "
              f"{peak['ours']:>5.0f} / {peak['gtsam']:<5.0f}| {ours[3]} / {theirs[3]} "
              f"(final cost {ours[4]:.9g} / {theirs[4]:.9g})", flush=True)
    if len(rows) > 1:
        # the growth from 1e4 (or the smallest size above) to the largest: 1e3 carries the fixed costs
        first = next((r for r in rows if r[0] >= 10000 and r is not rows[-1]), rows[0])
        last = rows[-1]
        best = (last[1][1] / last[0]) / (first[1][1] / first[0])
        paired = growth(first[0], last[0], args.repeat)
        print(f"theograph solve cost per observation at {last[0]} vs {first[0]}: x{paired:.2f} "
              f"(median of {args.repeat} pairs of solves; the rows' best times give x{best:.2f})")
    if args.threads > 1:
        print(f"theograph solve on {args.threads} threads (median of {args.repeat} pairs with one thread): "
              "one-thread CPU and wall, threaded wall and CPU (us per observation), speed-up of the wall time")
        for n in args.sizes:
            t = threaded(n, args.repeat, args.threads)
            print(f"{n:>8} | 1 thread {1e6 * t['cpu_1'] / n:6.2f} CPU {1e6 * t['wall_1'] / n:6.2f} wall | "
                  f"{args.threads} threads {1e6 * t['wall_n'] / n:6.2f} wall {1e6 * t['cpu_n'] / n:6.2f} CPU | "
                  f"speed-up x{t['speedup']:.2f}", flush=True)
    if args.plot:
        from theograph.report.plotting import save_svg

        print(f"wrote {save_svg(scaling_svg(rows), args.plot)}")
    return rows


def missed_targets(rows) -> list[str]:
    """The issue's targets that the rows (n, ours, theirs, ratio, peak) miss: solve <= 0.8x GTSAM's below 1e4
    observations and <= 0.5x from 1e4 up, build <= 1x, build + solve <= 0.7x, covariance <= 0.7x."""
    missed = []
    for n, _, _, ratio, _ in rows:
        limits = {"solve": 0.8 if n < 10000 else 0.5, "build": 1.0, "build+solve": 0.7, "cov": 0.7}
        missed += [f"{n} observations: {what} {ratio[what]:.2f}x > {limit:g}x"
                   for what, limit in limits.items() if ratio[what] > limit]
    return missed


if __name__ == "__main__":
    sys.exit(verdict(missed_targets(main()), "targets met"))
