"""Lens distortion on normalised image coordinates, with Jacobians.

Two models:

- ``brown``: OpenCV's k1, k2, p1, p2, k3 (equal to ``cv2.projectPoints``):
  ``xd = xn (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 xn yn + p2 (r^2 + 2 xn^2)`` and its y counterpart.
- ``image_radial``: document 000 eq (24), read rigorously.  The document writes
  ``x = f X/Z + c + f d |d|^2 k`` with ``d = (x - c)/f`` the *image* point, so the distorted normalised point
  ``d`` solves ``d (1 - k |d|^2) = xn``; we solve that per point by Newton's method and differentiate it
  implicitly.  (The document's LM evaluates ``d`` at the measured point instead; see
  :mod:`theograph.methods.quasi_concentric`.)

All arrays are batched over N points: ``xn`` (N, 2) normalised undistorted coordinates (x/z, y/z in the
camera frame); results ``xd`` (N, 2), ``J_xn`` (N, 2, 2), ``J_coef`` (N, 2, 5) for (k1, k2, p1, p2, k3)
(None when ``coef_jacobian`` is False: a camera whose distortion is fixed).
"""

from __future__ import annotations

import numpy as np

from theograph.errors import GeometryError
from theograph.rotations import apply


def brown(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True):
    """Brown/OpenCV distortion; ``coef`` (N, 5) or (5,) = (k1, k2, p1, p2, k3)."""
    coef = np.broadcast_to(coef, xn.shape[:-1] + (5,))
    k1, k2, p1, p2, k3 = (coef[..., i] for i in range(5))
    x, y = xn[..., 0], xn[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = np.stack([x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
                   y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y], axis=-1)
    if not jacobians:
        return xd, None, None
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    J_xn = np.empty(xn.shape[:-1] + (2, 2))
    J_xn[..., 0, 0] = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    J_xn[..., 0, 1] = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    J_xn[..., 1, 0] = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    J_xn[..., 1, 1] = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    if not coef_jacobian:
        return xd, J_xn, None
    J_coef = np.empty(xn.shape[:-1] + (2, 5))
    r4 = r2 * r2
    J_coef[..., 0, 0] = x * r2
    J_coef[..., 1, 0] = y * r2
    J_coef[..., 0, 1] = x * r4
    J_coef[..., 1, 1] = y * r4
    J_coef[..., 0, 2] = 2.0 * x * y
    J_coef[..., 1, 2] = r2 + 2.0 * y * y
    J_coef[..., 0, 3] = r2 + 2.0 * x * x
    J_coef[..., 1, 3] = 2.0 * x * y
    J_coef[..., 0, 4] = x * r4 * r2
    J_coef[..., 1, 4] = y * r4 * r2
    return xd, J_xn, J_coef


def image_radial(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True,
                 iterations: int = 8):
    """Document 000's one-term radial model in image space; ``coef`` (N, 5) or (5,), only k1 is used.

    Solves ``xd (1 - k |xd|^2) = xn`` for ``xd``.  Raises :class:`GeometryError` where no solution near
    ``xn`` exists (k |xd|^2 reaching 1/3, where the mapping folds over).
    """
    coef = np.broadcast_to(coef, xn.shape[:-1] + (5,))
    k = coef[..., 0]
    r = np.hypot(xn[..., 0], xn[..., 1])
    rho = r.copy()
    # Newton on g(rho) = rho - k rho^3 - r, started at rho = r (exact for k = 0).
    for _ in range(iterations):
        g = rho - k * rho**3 - r
        dg = 1.0 - 3.0 * k * rho**2
        if np.any(dg <= 0.0):
            raise GeometryError("document 000 radial distortion folds over for some points "
                                f"(k |d|^2 >= 1/3; largest k |d|^2 = {float(np.max(k * rho**2)):.3g})")
        rho = rho - g / dg
    scale = np.where(r > 0, rho / np.where(r > 0, r, 1.0), 1.0)
    xd = xn * scale[..., None]
    if not jacobians:
        return xd, None, None
    # Implicit differentiation of F(xd, xn, k) = xd (1 - k |xd|^2) - xn = 0.
    s = np.sum(xd * xd, axis=-1)
    A = (1.0 - k * s)[..., None, None] * np.eye(2) - 2.0 * k[..., None, None] * xd[..., :, None] * xd[..., None, :]
    A_inv = np.linalg.inv(A)
    J_xn = A_inv
    if not coef_jacobian:
        return xd, J_xn, None
    J_coef = np.zeros(xn.shape[:-1] + (2, 5))
    J_coef[..., :, 0] = apply(A_inv, xd * s[..., None])
    return xd, J_xn, J_coef


DISTORTION_FUNCTIONS = {"brown": brown, "image_radial": image_radial}
