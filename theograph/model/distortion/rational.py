"""OpenCV's rational model (``CALIB_RATIONAL_MODEL``): radial k1-k3 over k4-k6 and tangential p1, p2.

``xd = xn (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6) + tangential(p1, p2)``.
"""

from __future__ import annotations

import numpy as np

from theograph.model import distortion as _d
from theograph.model.distortion.brown import tangential, tangential_coefficient_jacobian


def distort(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True):
    """``coef`` (N, 8) = (k1, k2, p1, p2, k3, k4, k5, k6), OpenCV's order."""
    coef = np.broadcast_to(coef, xn.shape[:-1] + (8,))
    k1, k2, p1, p2, k3, k4, k5, k6 = (coef[..., i] for i in range(8))
    x, y = xn[..., 0], xn[..., 1]
    r2 = x * x + y * y
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    scale = num / den
    t, Jt = tangential(x, y, r2, p1, p2, jacobians)
    xd = xn * scale[..., None] + t
    if not jacobians:
        return xd, None, None
    dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
    dscale = (dnum * den - num * dden) / (den * den)
    J_xn = _d.radial_scale_jacobian(xn, scale, dscale)
    J_xn += Jt  # (in place: no third (N, 2, 2) array)
    if not coef_jacobian:
        return xd, J_xn, None
    J_coef = np.empty(xn.shape[:-1] + (2, 8))
    r4, r6 = r2 * r2, r2 * r2 * r2
    for col, power in ((0, r2), (1, r4), (4, r6)):
        J_coef[..., :, col] = xn * (power / den)[..., None]
    for col, power in ((5, r2), (6, r4), (7, r6)):
        J_coef[..., :, col] = -xn * (power * num / (den * den))[..., None]
    J_coef[..., :, 2:4] = tangential_coefficient_jacobian(x, y, r2)
    return xd, J_xn, J_coef


MODEL = _d.DistortionModel(
    "rational", "OpenCV's rational model: radial (k1, k2, k3) over (k4, k5, k6), tangential p1, p2",
    (_d.Coefficient("k1", "radial numerator, r^2"), _d.Coefficient("k2", "radial numerator, r^4"),
     _d.Coefficient("p1", "tangential distortion p1"), _d.Coefficient("p2", "tangential distortion p2"),
     _d.Coefficient("k3", "radial numerator, r^6"), _d.Coefficient("k4", "radial denominator, r^2"),
     _d.Coefficient("k5", "radial denominator, r^4"), _d.Coefficient("k6", "radial denominator, r^6")),
    distort, "projectPoints")
