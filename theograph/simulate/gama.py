"""Simulated gama-local networks: observations computed from world coordinates (x east, y north, z up, m),
written as a GNU Gama input file (``.gkf``) in any of Gama's axes and angle senses.

:func:`gkf_text` writes a network; :func:`demo_network` is the small one shipped as
``theograph/data/gama/demo.gkf`` (``theograph gama demo``), with its truth in ``demo.truth.json``:
two fixed points, three adjusted ones, direction sets and distances with seeded Gaussian noise at the
file's standard deviations.  ``tests/test_gama_networks.py`` checks that the shipped files are what
:func:`demo_network` writes; :func:`write_demo_network` writes them again (into a folder given
explicitly: nothing is written into the package by default).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from theograph.gama.axes import GamaAxes
from theograph.units import gon_from_rad, m_from_mm, rad_from_cc

DISTANCE_STDEV_MM = 3.0  # the file's distance-stdev
ANGLE_STDEV_CC = 10.0  # the file's direction-, angle-, zenith-angle- and azimuth-stdev
DH_STDEV_MM = 2.0  # each height difference's stdev


def _az(a, b) -> float:
    return math.atan2(b[0] - a[0], b[1] - a[1])


def gkf_text(world: dict, flags: dict, observations: list, axes: str = "ne", angles: str = "left-handed",
             approximate: dict | None = None, noise: float = 1.0, parameters: str = 'sigma-apr="10"',
             extra: str = "", rng: np.random.Generator | None = None, azimuth_value=None,
             description: str = "") -> str:
    """A gama-local document.  ``world``: id -> (3,) world coordinates (m); ``flags``: id -> attribute text
    (e.g. 'fix="xy"'); the coordinates written are the world ones, or ``approximate[id]`` (world, None to
    leave them out).  ``observations``: tuples ('set', stand, [targets]), ('dist', a, b), ('sdist', a, b),
    ('zangle', a, b), ('angle', at, bs, fs), ('azimuth', a, b), ('dh', a, b), each perturbed by ``noise``
    times: with ``rng``, Gaussian noise at the file's standard deviations (:data:`DISTANCE_STDEV_MM`,
    :data:`ANGLE_STDEV_CC`, :data:`DH_STDEV_MM`); without, a fixed pattern of a few mm / cc (the same world
    observations in every axes-xy and angle sense).  ``azimuth_value(axes, angles, a, b)``: the Gama azimuth
    (rad) between world points (default: :class:`GamaAxes`'s sense times the world azimuth; the tests pass
    an independent one)."""
    ax = GamaAxes(axes, angles)
    W = {k: np.asarray(v, float) for k, v in world.items()}
    approximate = approximate or {}
    pts = []
    for n, flag in flags.items():
        xyz = approximate.get(n, W[n])
        if xyz is None:
            pts.append(f'<point id="{n}" {flag} />')
            continue
        g = ax.from_world(np.asarray(xyz, float))
        pts.append(f'<point id="{n}" x="{g[0]:.6f}" y="{g[1]:.6f}" z="{g[2]:.6f}" {flag} />')
    k = [0]
    sigma_angle, sigma_dist, sigma_dh = (float(rad_from_cc(ANGLE_STDEV_CC)), float(m_from_mm(DISTANCE_STDEV_MM)),
                                         float(m_from_mm(DH_STDEV_MM)))

    def wiggle(scale, sigma):
        if rng is not None:
            return noise * float(rng.normal(0.0, sigma))
        k[0] += 1
        return noise * scale * math.sin(2.3 * k[0] + 0.7)

    def gon(rad):
        return f"{float(gon_from_rad(rad % (2 * math.pi))):.7f}"

    def gama_azimuth(a, b):
        if azimuth_value is not None:
            return azimuth_value(axes, angles, a, b)
        return (ax.sense * _az(a, b)) % (2 * math.pi)

    body = []
    for o in observations:
        kind = o[0]
        if kind == "set":
            stand, targets = o[1], o[2]
            zero = _az(W[stand], W[targets[0]])
            rows = "".join(f'<direction to="{t}" '
                           f'val="{gon(ax.sense * (_az(W[stand], W[t]) - zero + wiggle(3e-6, sigma_angle)))}" />'
                           for t in targets)
            body.append(f'<obs from="{stand}">{rows}</obs>')
        elif kind in ("dist", "sdist"):
            a, b = o[1], o[2]
            d = W[b] - W[a]
            v = math.hypot(d[0], d[1]) if kind == "dist" else float(np.linalg.norm(d))
            tag = "distance" if kind == "dist" else "s-distance"
            body.append(f'<obs><{tag} from="{a}" to="{b}" val="{v + wiggle(2e-3, sigma_dist):.5f}" /></obs>')
        elif kind == "zangle":
            a, b = o[1], o[2]
            d = W[b] - W[a]
            z = math.atan2(math.hypot(d[0], d[1]), d[2]) + wiggle(3e-6, sigma_angle)
            body.append(f'<obs><z-angle from="{a}" to="{b}" val="{gon(z)}" /></obs>')
        elif kind == "angle":
            at, bs, fs = o[1], o[2], o[3]
            v = ax.sense * (_az(W[at], W[fs]) - _az(W[at], W[bs]) + wiggle(3e-6, sigma_angle))
            body.append(f'<obs><angle from="{at}" bs="{bs}" fs="{fs}" val="{gon(v)}" /></obs>')
        elif kind == "azimuth":
            a, b = o[1], o[2]
            v = gama_azimuth(W[a], W[b]) + ax.sense * wiggle(3e-6, sigma_angle)
            body.append(f'<obs from="{a}"><azimuth to="{b}" val="{gon(v)}" /></obs>')
        elif kind == "dh":
            a, b = o[1], o[2]
            body.append(f'<height-differences><dh from="{a}" to="{b}" '
                        f'val="{W[b][2] - W[a][2] + wiggle(2e-3, sigma_dh):.5f}" stdev="{DH_STDEV_MM:g}" />'
                        f'</height-differences>')
        else:
            raise ValueError(f"unknown observation kind {kind!r} (set, dist, sdist, zangle, angle, azimuth, dh)")
    desc = f"<description>{description}</description>\n" if description else ""
    return f"""<?xml version="1.0" ?>
<gama-local xmlns="http://www.gnu.org/software/gama/gama-local">
<network axes-xy="{axes}" angles="{angles}">
{desc}<parameters {parameters} />
<points-observations distance-stdev="{DISTANCE_STDEV_MM:g}" direction-stdev="{ANGLE_STDEV_CC:g}" \
angle-stdev="{ANGLE_STDEV_CC:g}" zenith-angle-stdev="{ANGLE_STDEV_CC:g}"
  azimuth-stdev="{ANGLE_STDEV_CC:g}">
{chr(10).join(pts)}
{chr(10).join(body)}
{extra}
</points-observations>
</network>
</gama-local>
"""


# ----------------------------------------------------------------------------------- the shipped network
DEMO_SEED = 2024
DEMO_WORLD = {  # x east, y north (m); a 2-D network, heights 0
    "A": (0.0, 0.0, 0.0), "B": (400.0, 30.0, 0.0),
    "P1": (120.0, 260.0, 0.0), "P2": (330.0, 310.0, 0.0), "P3": (210.0, -180.0, 0.0)}
DEMO_FIXED = ("A", "B")
DEMO_START_OFFSET_M = {"P1": (0.4, -0.3), "P2": (-0.5, 0.2), "P3": (0.3, 0.5)}  # approximate minus true
DEMO_OBSERVATIONS = [
    ("set", "A", ["B", "P1", "P2", "P3"]), ("set", "B", ["A", "P2", "P1", "P3"]),
    ("set", "P1", ["A", "P2", "B"]), ("set", "P2", ["P1", "B", "A"]), ("set", "P3", ["A", "B", "P1"]),
    ("dist", "A", "P1"), ("dist", "B", "P2"), ("dist", "P1", "P2"), ("dist", "A", "P3"), ("dist", "B", "P3"),
]


def demo_network() -> tuple[str, dict]:
    """(the .gkf text, the truth) of the shipped network: two fixed points A and B, three points P1-P3
    adjusted in x and y from rough approximate coordinates (a few dm off), five direction sets and five
    distances with Gaussian noise at the file's standard deviations (10 cc, 3 mm; seed
    :data:`DEMO_SEED`).  The truth: each point's true coordinates in Gama's axes ('ne': x north, y east, m)."""
    axes = GamaAxes("ne", "left-handed")
    flags = {n: 'fix="xy"' if n in DEMO_FIXED else 'adj="xy"' for n in DEMO_WORLD}
    approximate = {n: np.asarray(DEMO_WORLD[n]) + [*DEMO_START_OFFSET_M[n], 0.0] for n in DEMO_START_OFFSET_M}
    text = gkf_text(DEMO_WORLD, flags, DEMO_OBSERVATIONS, axes=axes.axes_xy, angles=axes.angles,
                    approximate=approximate, rng=np.random.default_rng(DEMO_SEED), parameters='sigma-apr="10"',
                    description=f"A small network simulated by theograph (theograph.simulate.gama, seed "
                                f"{DEMO_SEED}): A and B fixed, P1-P3 adjusted; directions 10 cc, distances 3 mm; "
                                "the true coordinates are in demo.truth.json.")
    truth = {"schema": "theograph.gama-truth/1", "axes_xy": axes.axes_xy, "seed": DEMO_SEED,
             "points": {n: dict(zip("xy", (round(float(v), 6) for v in axes.from_world(np.asarray(xyz, float))[:2])))
                        for n, xyz in DEMO_WORLD.items()},
             "fixed": list(DEMO_FIXED)}
    return text, truth


def write_demo_network(folder) -> list[Path]:
    """Write ``demo.gkf`` and ``demo.truth.json`` of :func:`demo_network` into ``folder``."""
    from theograph.files.output import write_atomic

    text, truth = demo_network()
    folder = Path(folder)
    return [write_atomic(folder / "demo.gkf", text),
            write_atomic(folder / "demo.truth.json", json.dumps(truth, indent=1) + "\n")]
