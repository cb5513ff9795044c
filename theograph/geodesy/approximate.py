"""Approximate coordinates of points from geodetic observations (starting values of an adjustment).

Used for GNU Gama networks that list points without coordinates and for project points that no line of
sight locates.  Works in the world frame with observations already in internal units.  Repeats until nothing changes:
orient direction sets on known points; place points by polar measurement (oriented direction or azimuth
plus a horizontal distance, or a slope distance with a zenith angle), by intersecting two oriented
directions, from vectors, observed coordinates and height differences; heights from zenith angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError


@dataclass
class WorldObservation:
    """An observation in the world frame: angles in rad (world sense), distances m, vectors (3,) m."""

    kind: str
    frm: str | None
    to: str | None
    value: object
    bs: str | None = None
    fs: str | None = None
    set_id: int | None = None  # direction set (cluster index)
    from_dh: float = 0.0
    to_dh: float = 0.0


def _circular_mean(a):
    return math.atan2(float(np.mean(np.sin(a))), float(np.mean(np.cos(a))))


def _azimuth(a, b):
    return math.atan2(b[0] - a[0], b[1] - a[1])


def approximate(xy: dict, z: dict, observations: list[WorldObservation], orientation: dict | None = None,
                max_rounds: int = 50):
    """Fill ``xy`` (id -> (2,) m) and ``z`` (id -> m) in place where observations allow; returns the
    orientation of every direction set that could be oriented (set id -> rad world azimuth of its zero)."""
    ori = dict(orientation or {})
    obs = observations
    for _ in range(max_rounds):
        changed = False
        # orient direction sets
        for sid in {o.set_id for o in obs if o.kind == "direction"}:
            if sid in ori:
                continue
            ds = [o for o in obs if o.kind == "direction" and o.set_id == sid and o.frm in xy and o.to in xy]
            if ds:
                ori[sid] = _circular_mean([_azimuth(xy[o.frm], xy[o.to]) - o.value for o in ds])
                changed = True
        # bearings (world azimuths) towards unknown points from known points
        rays: dict[str, list] = {}
        for o in obs:
            if o.kind == "direction" and o.set_id in ori and o.frm in xy and o.to not in xy:
                rays.setdefault(o.to, []).append((o.frm, ori[o.set_id] + o.value))
            elif o.kind == "azimuth" and o.frm in xy and o.to not in xy:
                rays.setdefault(o.to, []).append((o.frm, o.value))
            elif o.kind == "angle" and o.frm in xy and o.bs in xy and o.fs not in xy:
                rays.setdefault(o.fs, []).append((o.frm, _azimuth(xy[o.frm], xy[o.bs]) + o.value))
            elif o.kind == "angle" and o.frm in xy and o.fs in xy and o.bs not in xy:
                rays.setdefault(o.bs, []).append((o.frm, _azimuth(xy[o.frm], xy[o.fs]) - o.value))
        for p, rs in rays.items():
            if p in xy:
                continue
            placed = False
            for frm, az in rs:
                h = _horizontal_distance(frm, p, obs, z)
                if h is not None:
                    xy[p] = np.asarray(xy[frm]) + h * np.array([math.sin(az), math.cos(az)])
                    placed = True
                    break
            if not placed:
                for i in range(len(rs)):
                    for j in range(i + 1, len(rs)):
                        q = _intersect(xy[rs[i][0]], rs[i][1], xy[rs[j][0]], rs[j][1])
                        if q is not None:
                            xy[p] = q
                            placed = True
                            break
                    if placed:
                        break
            changed |= placed
        # vectors and heights
        for o in obs:
            if o.kind == "vector":
                for a, b, sgn in ((o.frm, o.to, 1.0), (o.to, o.frm, -1.0)):
                    if a in xy and a in z and (b not in xy or b not in z):
                        d = sgn * np.asarray(o.value)
                        xy.setdefault(b, np.asarray(xy[a]) + d[:2])
                        z.setdefault(b, z[a] + d[2])
                        changed = True
            elif o.kind == "dh":
                if o.frm in z and o.to not in z:
                    z[o.to] = z[o.frm] + o.value
                    changed = True
                elif o.to in z and o.frm not in z:
                    z[o.frm] = z[o.to] - o.value
                    changed = True
            elif o.kind == "z-angle" and o.frm in z and o.to not in z and o.frm in xy and o.to in xy:
                s = _slope_distance(o.frm, o.to, obs)
                if s is not None:
                    dz = s * math.cos(o.value)
                else:
                    h = math.dist(xy[o.frm], xy[o.to])
                    dz = h / math.tan(o.value) if abs(math.tan(o.value)) > 1e-12 else 0.0
                z[o.to] = z[o.frm] + o.from_dh + dz - o.to_dh
                changed = True
        if not changed:
            break
    return ori


def _slope_distance(a, b, obs):
    for o in obs:
        if o.kind == "s-distance" and {o.frm, o.to} == {a, b}:
            return float(o.value)
    return None


def _horizontal_distance(a, b, obs, z):
    for o in obs:
        if o.kind == "distance" and {o.frm, o.to} == {a, b}:
            return float(o.value)
    s = _slope_distance(a, b, obs)
    if s is None:
        return None
    for o in obs:
        if o.kind == "z-angle" and {o.frm, o.to} == {a, b}:
            return s * abs(math.sin(o.value))
    if a in z and b in z:
        return math.sqrt(max(s * s - (z[b] - z[a]) ** 2, 0.0))
    return s


def _intersect(p1, az1, p2, az2):
    d1 = np.array([math.sin(az1), math.cos(az1)])
    d2 = np.array([math.sin(az2), math.cos(az2)])
    A = np.stack([d1, -d2], axis=1)
    if abs(np.linalg.det(A)) < 1e-6:
        return None
    t = np.linalg.solve(A, np.asarray(p2, float) - np.asarray(p1, float))
    if t[0] <= 0 or t[1] <= 0:
        return None
    return np.asarray(p1, float) + t[0] * d1


def require_all(names, xy: dict, z: dict, need_xy, need_z):
    missing = [n for n in names if (n in need_xy and n not in xy) or (n in need_z and n not in z)]
    if missing:
        raise InputError(f"cannot compute approximate coordinates of {len(missing)} point(s) "
                         f"{missing[:10]}: give them approximate coordinates in the file")
