"""Document 000's one-term radial model in image space, eq (24), read rigorously.

The document (Yuan et al., 2012) writes ``x = f X/Z + c + f d |d|^2 k`` with ``d = (x - c)/f`` the *image*
point, so the distorted normalised point ``d`` solves ``d (1 - k |d|^2) = xn``; it is solved per point by
Newton's method and differentiated implicitly.  (The document's own LM evaluates ``d`` at the measured
point instead; see the document-000 baseline.)
"""

from __future__ import annotations

import numpy as np

from theograph.errors import GeometryError
from theograph.model import distortion as _d
from theograph.rotations import apply


def distort(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True,
            iterations: int = 8):
    """``coef`` (N, 1) = (k,).  Raises :class:`GeometryError` where no solution near ``xn`` exists
    (k |xd|^2 reaching 1/3, where the mapping folds over)."""
    coef = np.broadcast_to(coef, xn.shape[:-1] + (1,))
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
    if not coef_jacobian:
        return xd, A_inv, None
    J_coef = apply(A_inv, xd * s[..., None])[..., :, None]
    return xd, A_inv, J_coef


MODEL = _d.DistortionModel(
    "image_radial", "document 000's one-term radial model in image space, eq (24): d (1 - k |d|^2) = xn",
    (_d.Coefficient("k1", "document 000's k"),), distort, None)
