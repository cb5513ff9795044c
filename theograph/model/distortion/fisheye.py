"""OpenCV's fisheye model (``cv2.fisheye``): the angle of incidence theta = atan(r) is distorted.

``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``, ``xd = (theta_d / r) xn``
with ``r = |xn|`` (OpenCV's skew ``alpha`` is zero: the pixel axes are perpendicular).
"""

from __future__ import annotations

import numpy as np

from theograph.model import distortion as _d

_SMALL = 1e-8  # below this r the model is the identity to double precision (theta_d / r = 1 + O(r^2))


def distort(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True):
    """``coef`` (N, 4) = (k1, k2, k3, k4)."""
    coef = np.broadcast_to(coef, xn.shape[:-1] + (4,))
    k1, k2, k3, k4 = (coef[..., i] for i in range(4))
    r2 = np.sum(xn * xn, axis=-1)
    r = np.sqrt(r2)
    small = r < _SMALL
    r_safe = np.where(small, 1.0, r)
    th = np.arctan(r)
    t2 = th * th
    poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    th_d = th * poly
    scale = np.where(small, 1.0, th_d / r_safe)
    xd = xn * scale[..., None]
    if not jacobians:
        return xd, None, None
    dth_d = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + 9.0 * k4 * t2)))  # d theta_d / d theta
    dscale_dr = (dth_d / (1.0 + r2) - scale) / r_safe  # d (theta_d / r) / dr
    dscale_dr2 = np.where(small, k1 - 1.0 / 3.0, dscale_dr / (2.0 * r_safe))
    J_xn = _d.radial_scale_jacobian(xn, scale, dscale_dr2)
    if not coef_jacobian:
        return xd, J_xn, None
    J_coef = np.empty(xn.shape[:-1] + (2, 4))
    base = np.where(small, 0.0, th / r_safe)
    for col in range(4):
        J_coef[..., :, col] = xn * (base * t2 ** (col + 1))[..., None]
    return xd, J_xn, J_coef


MODEL = _d.DistortionModel(
    "fisheye", "OpenCV's fisheye model: theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8), theta = atan(r)",
    (_d.Coefficient("k1", "theta^3 term"), _d.Coefficient("k2", "theta^5 term"), _d.Coefficient("k3", "theta^7 term"),
     _d.Coefficient("k4", "theta^9 term")),
    distort, "fisheye.projectPoints")
