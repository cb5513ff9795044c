"""Ellipse geometry for circular-marker fits: conic matrix form, signed distance, OpenCV conversions.

An ellipse is written {p : (p - c)^T M (p - c) = 1} with M (2, 2) symmetric positive definite in px^-2.
This form has no singularity for a circle (where an angle parameter would be undetermined), so it is
what the least-squares fits use.  Coordinates are image px (u right, v down).
"""

from __future__ import annotations

import math

import numpy as np

from theograph.errors import GeometryError
from theograph.targets.results import Ellipse
from theograph.units import rad_from_deg


def conic_from_axes(semi_axes_px, angle_rad: float) -> np.ndarray:
    """M (2, 2) px^-2 of an ellipse with semi-axes (a, b) px, the a-axis at ``angle_rad`` from +u to +v."""
    a, b = (float(x) for x in semi_axes_px)
    ca, sa = math.cos(angle_rad), math.sin(angle_rad)
    rot = np.array([[ca, -sa], [sa, ca]])
    return rot @ np.diag([1.0 / a ** 2, 1.0 / b ** 2]) @ rot.T


def axes_from_conic(m: np.ndarray) -> tuple[np.ndarray, float]:
    """(semi_axes (2,) (major, minor) px, angle of the major axis in [0, pi)) of the conic ``m`` (2, 2).

    Raises GeometryError when ``m`` is not positive definite (not an ellipse).
    """
    lam, vec = np.linalg.eigh(0.5 * (m + m.T))
    if not lam[0] > 0:
        raise GeometryError(f"conic matrix {m.tolist()} is not positive definite (eigenvalues {lam.tolist()})")
    axes = 1.0 / np.sqrt(lam)
    angle = math.atan2(vec[1, 0], vec[0, 0]) % math.pi
    return axes, angle


def signed_distance(u: np.ndarray, v: np.ndarray, centre, m: np.ndarray) -> np.ndarray:
    """Approximate signed distance (px, negative inside) of points (u, v) (any shape) to an ellipse.

    d = (rho - 1) rho / |M x| with x = p - c, rho^2 = x^T M x: exact for a circle, first-order (Sampson
    type) for an ellipse, which is all an edge model a few blur widths wide needs.
    """
    du = u - centre[0]
    dv = v - centre[1]
    mu = m[0, 0] * du + m[0, 1] * dv
    mv = m[0, 1] * du + m[1, 1] * dv
    rho2 = du * mu + dv * mv
    rho = np.sqrt(np.maximum(rho2, 0.0))
    g = np.hypot(mu, mv)
    tiny = rho < 1e-9
    safe_g = np.where(tiny, 1.0, g)
    # At the centre itself the ratio is 0/0; the distance there is minus the minor semi-axis.
    minor = 1.0 / math.sqrt(max(np.linalg.eigvalsh(m)[1], 1e-300))
    return np.where(tiny, -minor, (rho - 1.0) * rho / safe_g)


def from_cv_rotated_rect(box) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre (2,), semi-axes (2,) (major, minor) px and major-axis angle (rad, [0, pi)) of the result of
    ``cv2.fitEllipse``: ((cu, cv), (width, height), angle_deg), width along angle_deg from +u to +v."""
    (cu, cv_), (wd, ht), ang = box
    a, b = 0.5 * float(wd), 0.5 * float(ht)
    angle = float(rad_from_deg(float(ang)))
    if b > a:
        a, b = b, a
        angle += 0.5 * math.pi
    return np.array([cu, cv_], dtype=float), np.array([a, b]), angle % math.pi


def make_ellipse(centre_px, m: np.ndarray, covariance_px2=None) -> Ellipse:
    """An :class:`Ellipse` result from a centre (2,) px and a conic matrix (2, 2)."""
    axes, angle = axes_from_conic(m)
    return Ellipse(centre_px=np.asarray(centre_px, dtype=float), semi_axes_px=axes, angle_rad=angle,
                   covariance_px2=covariance_px2)
