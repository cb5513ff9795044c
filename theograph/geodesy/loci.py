"""Closed-form plane and space constructions for starting values: where rays, circles, inscribed-angle
arcs and spheres meet, and the similarity transformation between two sets of plane points.

Plane points are (2,) arrays in the world frame (x east, y north, m); azimuths are world azimuths (rad,
clockwise from north), so a ray from ``o`` with azimuth ``a`` runs along ``(sin a, cos a)``.  Every
intersection returns a list of points (empty where the loci miss each other, two where they cross twice);
callers choose among them with further observations.
"""

from __future__ import annotations

import math

import numpy as np

from theograph.units import wrap_pi


def azimuth(a, b) -> float:
    """World azimuth (rad) from plane point ``a`` to ``b``."""
    return math.atan2(b[0] - a[0], b[1] - a[1])


def unit(az: float) -> np.ndarray:
    """(2,) unit vector of world azimuth ``az``."""
    return np.array([math.sin(az), math.cos(az)])


def _cross(u, v) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def ray_ray(o1, az1, o2, az2, min_angle: float = 1e-6) -> list[np.ndarray]:
    """Where the ray from ``o1`` with azimuth ``az1`` meets the ray from ``o2``; none for rays closer to
    parallel than ``min_angle`` (rad) or meeting behind either origin."""
    d1, d2 = unit(az1), unit(az2)
    det = _cross(d1, d2)
    if abs(det) < math.sin(min_angle):
        return []
    w = np.asarray(o2, float) - np.asarray(o1, float)
    t1, t2 = _cross(w, d2) / det, _cross(w, d1) / det
    if t1 <= 0 or t2 <= 0:
        return []
    return [np.asarray(o1, float) + t1 * d1]


def ray_circle(o, az, c, r) -> list[np.ndarray]:
    """Where the ray from ``o`` with azimuth ``az`` meets the circle about ``c`` with radius ``r``."""
    d = unit(az)
    w = np.asarray(o, float) - np.asarray(c, float)
    b = float(d @ w)
    disc = b * b - (float(w @ w) - r * r)
    if disc < 0:
        return []
    s = math.sqrt(disc)
    return [np.asarray(o, float) + t * d for t in sorted({-b - s, -b + s}) if t > 0]


def circle_circle(c1, r1, c2, r2) -> list[np.ndarray]:
    """Where the circle about ``c1`` (radius ``r1``) meets the one about ``c2``; one point where they touch,
    or miss by less than 1e-4 of their distance (noise on a nearly collinear point), none otherwise."""
    c1, c2 = np.asarray(c1, float), np.asarray(c2, float)
    d = float(np.linalg.norm(c2 - c1))
    if d <= 0:
        return []
    e = (c2 - c1) / d
    if d >= r1 + r2:
        return [c1 + r1 / (r1 + r2) * (c2 - c1)] if d - r1 - r2 <= 1e-4 * d else []
    if d <= abs(r1 - r2):
        return [c1 + (r1 if r1 > r2 else -r1) * e] if abs(r1 - r2) - d <= 1e-4 * d else []
    a = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    h2 = r1 * r1 - a * a
    m = c1 + a * e
    if h2 <= (1e-9 * d) ** 2:
        return [m]
    h = math.sqrt(h2)
    n = np.array([-e[1], e[0]])
    return [m + h * n, m - h * n]


def arc_circles(a, b, alpha) -> list[tuple[np.ndarray, float]]:
    """The two circles (centre, radius) through ``a`` and ``b`` on which the chord ``a b`` subtends the angle
    ``alpha``; the inscribed-angle locus of the points that see ``b`` at ``alpha`` clockwise from ``a`` is
    one arc of them (check with :func:`sees`).  None where ``alpha`` is too close to 0 or pi."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    c = float(np.linalg.norm(b - a))
    s = abs(math.sin(alpha))
    if c <= 0 or s < 1e-6:
        return []
    radius = c / (2 * s)
    off = math.sqrt(max(radius * radius - c * c / 4, 0.0))
    e = (b - a) / c
    n = np.array([-e[1], e[0]])
    m = (a + b) / 2
    return [(m + off * n, radius), (m - off * n, radius)]


def sees(p, a, b, alpha, tol: float = 1e-6) -> bool:
    """True where ``p`` sees ``b`` at ``alpha`` (rad, clockwise) from ``a`` within ``tol`` and is neither."""
    if min(np.linalg.norm(np.subtract(p, a)), np.linalg.norm(np.subtract(p, b))) <= 1e-9 * (
            1.0 + float(np.linalg.norm(np.subtract(a, b)))):
        return False
    return abs(float(wrap_pi(azimuth(p, b) - azimuth(p, a) - alpha))) < tol


def spheres(centres, radii) -> list[np.ndarray]:
    """Points (3,) at distances ``radii`` (n,) from the space points ``centres`` (n, 3), n >= 3: one point
    (least squares) where the centres span space, the two mirror images about their plane where they are
    coplanar, none where the spheres miss."""
    K = np.asarray(centres, float)
    s = np.asarray(radii, float)
    k0 = K[0]
    D = K[1:] - k0
    rhs = 0.5 * (np.sum(D * D, axis=1) - s[1:] ** 2 + s[0] ** 2)
    U, sv, Vt = np.linalg.svd(D, full_matrices=False)
    if sv.size < 2 or sv[1] <= 1e-9 * sv[0]:
        return []
    if sv.size == 3 and sv[2] > 1e-6 * sv[0]:
        return [k0 + np.linalg.lstsq(D, rhs, rcond=None)[0]]
    # coplanar centres: the minimum-norm solution in their plane plus the normal times +-t
    p0 = Vt[:2].T @ ((U[:, :2].T @ rhs) / sv[:2])
    nrm = np.cross(Vt[0], Vt[1])
    t2 = s[0] ** 2 - float(p0 @ p0)
    if t2 < -1e-9 * s[0] ** 2:
        return []
    t = math.sqrt(max(t2, 0.0))
    return [k0 + p0 + t * nrm, k0 + p0 - t * nrm] if t > 1e-9 * s[0] else [k0 + p0]


def similarity(local, world, scale: bool = False):
    """The plane similarity (rotation, translation, with ``scale`` also a scale factor; no reflection)
    taking ``local`` (n, 2) onto ``world`` (n, 2) in least squares, n >= 2.  Returns (function mapping
    (..., 2) local points to world, rms of the fit in m)."""
    L = np.asarray(local, float)
    W = np.asarray(world, float)
    lc, wc = L.mean(axis=0), W.mean(axis=0)
    zl = (L[:, 0] - lc[0]) + 1j * (L[:, 1] - lc[1])
    zw = (W[:, 0] - wc[0]) + 1j * (W[:, 1] - wc[1])
    g = complex(np.sum(np.conj(zl) * zw))
    if not scale:
        g = g / abs(g) if abs(g) > 0 else 1.0
    else:
        g = g / max(float(np.sum(np.abs(zl) ** 2)), 1e-300)

    def apply(p):
        p = np.asarray(p, float)
        z = g * ((p[..., 0] - lc[0]) + 1j * (p[..., 1] - lc[1]))
        return np.stack([z.real + wc[0], z.imag + wc[1]], axis=-1)

    rms = float(np.sqrt(np.mean(np.sum((apply(L) - W) ** 2, axis=1))))
    return apply, rms
