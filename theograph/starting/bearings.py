"""Position and rotation of a central sensor from bearings to known points (a spatial resection).

A theodolite-camera whose readings and pixels give, in the station frame, the direction to each control
point it observed is a *central* sensor: all its lines of sight pass through the rotation centre (up to the
camera's eccentricity, a few centimetres).  Its directions may span a hemisphere or more, so they are no
single pinhole image; :func:`central_resection` turns the bearings within 78 deg of their mean direction into
a virtual pinhole image and solves it with OpenCV's SQPnP (a globally optimal PnP), then measures the fit on
every bearing.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from theograph.errors import GeometryError
from theograph.units import rad_from_deg

_MIN_COS = 0.2  # bearings further than ~78 deg from the virtual camera's axis are not used in the PnP
_OUTLIER_MIN_RAD = float(rad_from_deg(0.5))  # a bearing this close to the fit is never left out
_SCORE_CAP_RAD = float(rad_from_deg(5.0))


@dataclass(frozen=True)
class Resection:
    """``R_world_sensor`` (3, 3) and ``p_world_sensor`` (3,) m; ``angle_rad`` (N,) the angle between each
    bearing as rotated into the world and the direction to its point; ``inlier`` (N,) the bearings the fit
    kept (a misidentified point or a wrong reading is left out); ``rms_rad`` the RMS angle over them."""

    R_world_sensor: np.ndarray
    p_world_sensor: np.ndarray
    angle_rad: np.ndarray
    rms_rad: float
    inlier: np.ndarray | None = None

    @property
    def outliers(self) -> int:
        return 0 if self.inlier is None else int(np.sum(~self.inlier))

    @property
    def score(self) -> float:
        """RMS angle with each angle capped at 5 deg: how hypotheses are ranked, so that a few blunders do
        not outweigh a fit that is right for all the other lines of sight."""
        return float(np.sqrt(np.mean(np.minimum(self.angle_rad, _SCORE_CAP_RAD) ** 2)))


def _axis(b: np.ndarray) -> np.ndarray:
    """A direction most bearings (N, 3) lie around: their mean, or (when they surround the sensor) the
    bearing with the most others within 60 deg."""
    m = b.sum(axis=0)
    if np.linalg.norm(m) > 0.3 * len(b):
        return m / np.linalg.norm(m)
    near = (b @ b.T > 0.5).sum(axis=1)
    return b[int(np.argmax(near))]


def _virtual_frame(z: np.ndarray) -> np.ndarray:
    """Rows: x, y, z of a right-handed frame with ``z`` (3,) as its third axis."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def bearing_angles(R_world_sensor, p_world_sensor, bearings, points) -> np.ndarray:
    """Angles (N,) rad between ``bearings`` (N, 3, sensor frame) rotated into the world and the directions
    from ``p_world_sensor`` to ``points`` (N, 3) m."""
    d = points - p_world_sensor
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pred = bearings @ np.asarray(R_world_sensor).T
    # atan2 of sine and cosine: arccos of the cosine alone loses half the digits near zero
    return np.arctan2(np.linalg.norm(np.cross(d, pred), axis=1), np.sum(d * pred, axis=1))


def _distinct(P: np.ndarray) -> int:
    return len(np.unique(np.round(P, 6), axis=0))


def _sqpnp(b, P, R_vs, use):
    """(R_world_sensor, p_world_sensor) from the bearings ``use`` (N,) bool, or None."""
    bv = b[use] @ R_vs.T
    img = bv[:, :2] / bv[:, 2:]
    ok, rvec, tvec = cv2.solvePnP(P[use].reshape(-1, 1, 3), img.reshape(-1, 1, 2), np.eye(3), None,
                                  flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    R_vw = cv2.Rodrigues(rvec)[0]
    return (R_vs.T @ R_vw).T, (-R_vw.T @ tvec).reshape(3)


def central_resection(bearings: np.ndarray, points: np.ndarray) -> Resection:
    """Resect a central sensor from unit ``bearings`` (N, 3, sensor frame) to ``points`` (N, 3, world
    frame, m); the same point may appear in several rows.  Bearings whose angle to the first fit exceeds
    five times the median (and 0.5 deg) are left out and the rest fitted again.  Raises GeometryError when
    fewer than 4 distinct points lie within the usable cone of directions."""
    b = np.asarray(bearings, float).reshape(-1, 3)
    P = np.asarray(points, float).reshape(-1, 3)
    if _distinct(P) < 4:
        raise GeometryError(f"{_distinct(P)} distinct control point(s) observed; a resection needs at least 4")
    R_vs = _virtual_frame(_axis(b))
    use = (b @ R_vs.T)[:, 2] > _MIN_COS
    distinct = _distinct(P[use])
    if distinct < 4:
        raise GeometryError(f"{distinct} distinct control point(s) within 78 deg of the mean line of sight; a "
                            "resection needs at least 4")
    fit = _sqpnp(b, P, R_vs, use)
    if fit is None:
        raise GeometryError(f"the resection of {distinct} control points found no solution")
    ang = bearing_angles(*fit, b, P)
    inlier = ang <= max(5.0 * float(np.median(ang[use])), _OUTLIER_MIN_RAD)
    keep = use & inlier
    if not inlier.all() and _distinct(P[keep]) >= 4:
        refit = _sqpnp(b, P, R_vs, keep)
        if refit is not None:
            fit = refit
            ang = bearing_angles(*fit, b, P)
            inlier = ang <= max(5.0 * float(np.median(ang[keep])), _OUTLIER_MIN_RAD)
    rms = float(np.sqrt(np.mean(ang[inlier] ** 2))) if inlier.any() else float(np.sqrt(np.mean(ang * ang)))
    return Resection(fit[0], fit[1], ang, rms, inlier)
