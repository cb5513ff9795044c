"""Synthetic gama-local networks for the tests: observations computed from world coordinates (x east,
y north, z up, m) and written in any of Gama's axes and angle senses, with a small deterministic
perturbation so that residuals are not zero."""

from __future__ import annotations

import math

import numpy as np

from theograph.gama.axes import GamaAxes
from theograph.units import gon_from_rad


def _az(a, b) -> float:
    return math.atan2(b[0] - a[0], b[1] - a[1])


_UNIT = {"n": (0.0, 1.0), "e": (1.0, 0.0), "s": (0.0, -1.0), "w": (-1.0, 0.0)}
_X_NORTH_GON = {"en": 300, "es": 300, "nw": 400, "ne": 400, "se": 200, "sw": 200, "ws": 100, "wn": 100}


def gama_azimuth_value(axes: str, angles: str, a, b) -> float:
    """The azimuth (rad) gama-local expects between world points ``a`` and ``b``, computed the way its
    source does (independently of theograph.gama.axes): coordinates in the file's axes, y negated where
    the axes and the angles differ in handedness, bearing s = atan2(dy, dx), azimuth = s - xNorthAngle with
    xNorthAngle from ``PointData::xNorthAngle`` (400 - it for right-handed angles)."""
    ex, ey = (np.array(_UNIT[c]) for c in axes)
    d = np.asarray(b, float)[:2] - np.asarray(a, float)[:2]
    dx, dy = float(d @ ex), float(d @ ey)
    right_handed_axes = ex[0] * ey[1] - ex[1] * ey[0] > 0
    if right_handed_axes != (angles == "right-handed"):
        dy = -dy
    lh = _X_NORTH_GON[axes]
    if angles == "right-handed":
        lh = 400 - lh
    return (math.atan2(dy, dx) - lh * math.pi / 200) % (2 * math.pi)


def gkf_text(world: dict, flags: dict, observations: list, axes: str = "ne", angles: str = "left-handed",
             approximate: dict | None = None, noise: float = 1.0, parameters: str = 'sigma-apr="10"',
             extra: str = "") -> str:
    """A gama-local document.  ``world``: id -> (3,) world coordinates; ``flags``: id -> attribute text
    (e.g. 'fix="xy"'); the coordinates written are the world ones, or ``approximate[id]`` (world, None to
    leave them out).  ``observations``: tuples ('set', stand, [targets]), ('dist', a, b), ('sdist', a, b),
    ('zangle', a, b), ('angle', at, bs, fs), ('azimuth', a, b), ('dh', a, b), each perturbed by ``noise``
    times a fixed pattern of a few mm / cc (the same world observations in every axes-xy and angle sense)."""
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

    def wiggle(scale):
        k[0] += 1
        return noise * scale * math.sin(2.3 * k[0] + 0.7)

    def gon(rad):
        return f"{float(gon_from_rad(rad % (2 * math.pi))):.7f}"

    body = []
    for o in observations:
        kind = o[0]
        if kind == "set":
            stand, targets = o[1], o[2]
            zero = _az(W[stand], W[targets[0]])
            rows = "".join(f'<direction to="{t}" val="{gon(ax.sense * (_az(W[stand], W[t]) - zero + wiggle(3e-6)))}" />'
                           for t in targets)
            body.append(f'<obs from="{stand}">{rows}</obs>')
        elif kind in ("dist", "sdist"):
            a, b = o[1], o[2]
            d = W[b] - W[a]
            v = math.hypot(d[0], d[1]) if kind == "dist" else float(np.linalg.norm(d))
            tag = "distance" if kind == "dist" else "s-distance"
            body.append(f'<obs><{tag} from="{a}" to="{b}" val="{v + wiggle(2e-3):.5f}" /></obs>')
        elif kind == "zangle":
            a, b = o[1], o[2]
            d = W[b] - W[a]
            body.append(f'<obs><z-angle from="{a}" to="{b}" val="{gon(math.atan2(math.hypot(d[0], d[1]), d[2]) + wiggle(3e-6))}" /></obs>')
        elif kind == "angle":
            at, bs, fs = o[1], o[2], o[3]
            v = ax.sense * (_az(W[at], W[fs]) - _az(W[at], W[bs]) + wiggle(3e-6))
            body.append(f'<obs><angle from="{at}" bs="{bs}" fs="{fs}" val="{gon(v)}" /></obs>')
        elif kind == "azimuth":
            a, b = o[1], o[2]
            v = gama_azimuth_value(axes, angles, W[a], W[b]) + ax.sense * wiggle(3e-6)
            body.append(f'<obs from="{a}"><azimuth to="{b}" val="{gon(v)}" /></obs>')
        elif kind == "dh":
            a, b = o[1], o[2]
            body.append(f'<height-differences><dh from="{a}" to="{b}" val="{W[b][2] - W[a][2] + wiggle(2e-3):.5f}" '
                        f'stdev="2" /></height-differences>')
        else:
            raise ValueError(kind)
    return f"""<?xml version="1.0" ?>
<gama-local xmlns="http://www.gnu.org/software/gama/gama-local">
<network axes-xy="{axes}" angles="{angles}">
<parameters {parameters} />
<points-observations distance-stdev="3.0" direction-stdev="10.0" angle-stdev="10.0" zenith-angle-stdev="10.0"
  azimuth-stdev="10.0">
{chr(10).join(pts)}
{chr(10).join(body)}
{extra}
</points-observations>
</network>
</gama-local>
"""
