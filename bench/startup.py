"""Benchmark: how long the command line takes as a whole process, against an empty interpreter.

Timed, each as a fresh process, in rounds with ``python -c pass`` (the same interpreter): ``theograph
--help``, ``theograph kinds`` and ``theograph gama`` on a 50-point network (:func:`network_text`: 48 adjusted
points, a direction set to the 6 nearest points from each and distances to the 3 nearest; written to a
temporary folder).  Each figure is the child's CPU time (user + system, from the operating system's
accounting of the finished process), and each ratio the median over the rounds of the command's time to
the empty interpreter's in the same round: the machine is shared, and a round's runs see nearly the same
speed.  The wall time is printed beside it.  The children keep their compiled bytecode in a temporary
folder (``PYTHONPYCACHEPREFIX``, also where ``PYTHONDONTWRITEBYTECODE`` is set), compiled in the untimed
first round, so that what is timed is the start-up of an installed package, not the compiling of its
sources.  ``--against PYTHON`` times another interpreter's ``theograph`` (a virtual environment with another
checkout installed) in the same rounds and prints the median ratio of ours to its CPU time.

Targets (:data:`TARGETS`, as ratios to ``python -c pass``, which takes ~0.04 s on the 2-core reference
machine): ``--help`` and ``kinds`` under 6.25x (0.25 s there), ``gama`` on the 50 points under 15x (0.6 s).
Run: ``python -m theograph.bench.startup [--pairs N] [--against PYTHON]``; the exit status is 1 when a
target is missed.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from theograph.bench import verdict

from theograph.units import gon_from_rad

#: (name, arguments after ``python -m theograph.cli``, largest ratio to ``python -c pass``)
TARGETS = (("--help", ["--help"], 6.25), ("kinds", ["kinds"], 6.25), ("gama 50 points", ["gama", "{network}", "-q"], 15.0))


def network_text(side: int = 7, n_points: int = 50, spacing_m: float = 100.0) -> str:
    """A gama-local network of ``n_points`` on a jittered grid ``side`` wide: two fixed points, the others
    adjusted; from every point a direction set to its six nearest neighbours and distances to the three
    nearest, computed from the coordinates (gon, m) plus a fixed pattern of a few cc and mm."""
    pts = []
    for i in range(n_points):
        jx, jy = math.sin(2.1 * i + 0.3), math.cos(1.7 * i + 0.9)  # a fixed jitter, no random numbers
        pts.append((f"P{i:02d}", spacing_m * (i % side) + 15 * jx, spacing_m * (i // side) + 15 * jy))
    xy = {p: (x, y) for p, x, y in pts}

    def near(p, k):
        return sorted((q for q in xy if q != p), key=lambda q: math.dist(xy[p], xy[q]))[:k]

    def bearing_gon(a, b):  # gama-local's default axes-xy "ne": x north, y east, left-handed angles
        return float(gon_from_rad(math.atan2(xy[b][1] - xy[a][1], xy[b][0] - xy[a][0]))) % 400

    lines = ['<?xml version="1.0" ?>', '<gama-local xmlns="http://www.gnu.org/software/gama/gama-local">',
             '<network axes-xy="ne" angles="left-handed">', '<parameters sigma-apr="10" />',
             '<points-observations distance-stdev="3.0" direction-stdev="10.0">']
    for i, (p, x, y) in enumerate(pts):
        lines.append(f'<point id="{p}" x="{x:.4f}" y="{y:.4f}" {"fix" if i in (0, side - 1) else "adj"}="xy" />')
    k = iter(range(10**6))

    def wiggle(amplitude):  # the observations' errors: deterministic, a few sigmas at most
        return amplitude * math.sin(2.3 * next(k) + 0.7)

    for p in xy:
        targets = near(p, 6)
        zero = bearing_gon(p, targets[0])
        rows = "".join(f'<direction to="{q}" val="{(bearing_gon(p, q) - zero + wiggle(10e-4)) % 400:.6f}" />'
                       for q in targets)
        lines.append(f'<obs from="{p}">{rows}</obs>')
        for q in near(p, 3):
            if p < q:
                d = math.dist(xy[p], xy[q]) + wiggle(3e-3)
                lines.append(f'<obs><distance from="{p}" to="{q}" val="{d:.5f}" /></obs>')
    lines += ["</points-observations>", "</network>", "</gama-local>", ""]
    return "\n".join(lines)


def timed(argv: list[str], env: dict) -> tuple[float, float]:
    """(user + system CPU seconds, wall seconds) of one run of ``argv`` as a child process with the
    environment ``env`` (its output discarded)."""
    t0 = time.perf_counter()
    pid = os.posix_spawn(argv[0], argv, env, file_actions=[
        (os.POSIX_SPAWN_OPEN, 1, os.devnull, os.O_WRONLY, 0), (os.POSIX_SPAWN_OPEN, 2, os.devnull, os.O_WRONLY, 0)])
    _, status, usage = os.wait4(pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(argv)} failed (exit status {os.waitstatus_to_exitcode(status)})")
    return usage.ru_utime + usage.ru_stime, wall


def run(pairs: int = 7, verbose: bool = True, against: str | None = None) -> dict:
    """{name: (median CPU ratio to the empty interpreter, median CPU seconds, median CPU seconds of the
    empty interpreter, median wall seconds, median CPU ratio to ``against``'s or None)} over ``pairs``
    rounds (after one untimed round each).  ``against``: another interpreter (a virtual environment with
    another checkout installed) whose ``theograph`` runs the same commands in the same rounds."""
    say = print if verbose else (lambda *a, **k: None)
    empty = [sys.executable, "-c", "pass"]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        network = Path(tmp) / "network50.gkf"
        network.write_text(network_text())
        # the children keep their compiled bytecode here, as an installed package has it (not in the tree)
        env = dict(os.environ, PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"))
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        other = f" {'other CPU s':>11} {'ours/other':>10}" if against else ""
        say(f"{'command':<16} {'CPU s':>7} {'python -c pass':>15} {'ratio':>6} {'wall s':>7}{other}"
            f"  (medians of {pairs} rounds)")
        for name, args, _ in TARGETS:
            argv = ["-m", "theograph.cli"] + [a.format(network=network) for a in args]
            runs = {"ours": [sys.executable] + argv, "empty": empty}
            if against:
                runs["other"] = [against] + argv
            for cmd in runs.values():
                timed(cmd, env)
            times = {k: [] for k in runs}
            order = list(runs)
            for i in range(pairs):
                for k in order[i % len(order):] + order[:i % len(order)]:  # each in turn first
                    times[k].append(timed(runs[k], env))
            cpu = {k: [c for c, _ in v] for k, v in times.items()}
            ratio = statistics.median(o / r for o, r in zip(cpu["ours"], cpu["empty"]))
            vs = statistics.median(o / r for o, r in zip(cpu["ours"], cpu["other"])) if against else None
            out[name] = (ratio, statistics.median(cpu["ours"]), statistics.median(cpu["empty"]),
                         statistics.median(w for _, w in times["ours"]), vs)
            extra = f" {statistics.median(cpu['other']):>11.3f} {vs:>10.2f}" if against else ""
            say(f"{name:<16} {out[name][1]:>7.3f} {out[name][2]:>15.3f} {ratio:>6.2f} {out[name][3]:>7.3f}{extra}",
                flush=True)
    return out


def check_targets(out: dict) -> list[str]:
    """The :data:`TARGETS` that :func:`run`'s result ``out`` misses."""
    return [f"{name}: {out[name][0]:.2f}x python -c pass > {limit:g}x" for name, _, limit in TARGETS
            if not out[name][0] <= limit]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m theograph.bench.startup", description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=7, help="timed rounds per command (default 7)")
    ap.add_argument("--against", metavar="PYTHON", help="also time another interpreter's theograph (a virtual "
                    "environment with another checkout installed) in the same rounds")
    args = ap.parse_args(argv)
    out = run(args.pairs, against=args.against)
    limits = ", ".join(f"{name} <= {limit:g}x" for name, _, limit in TARGETS)
    return verdict(check_targets(out), f"all targets met ({limits} python -c pass)")


if __name__ == "__main__":
    sys.exit(main())
