"""OpenCV's default model (Brown-Conrady): radial k1, k2, k3 and tangential p1, p2.

``xd = xn (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 xn yn + p2 (r^2 + 2 xn^2)`` and its y counterpart.
"""

from __future__ import annotations

import numpy as np

from theograph.model import distortion as _d


def tangential(x, y, r2, p1, p2, jacobian: bool = True):
    """OpenCV's tangential terms (N, 2) and their derivative over (x, y) (N, 2, 2) (None without
    ``jacobian``)."""
    # both built component-major, (2, N) and (2, 2, N), and returned as their (N, 2) and (N, 2, 2) views:
    # contiguous N-long rows, where the (N, 2, 2) layout strides through memory entry by entry; the x and y
    # rows are computed together, each numpy operation on both (the same products, in the same order)
    shape = x.shape
    xy = np.stack((x, y))
    two_p = np.empty((2,) + shape)  # 2 p1, 2 p2
    np.multiply(2.0, p1, out=two_p[0, ...])
    np.multiply(2.0, p2, out=two_p[1, ...])
    t = np.multiply(two_p, x, out=np.empty((2,) + shape))  # 2 p1 x y + p2 (r^2 + 2 x^2), 2 p2 x y + p1 (r^2 + 2 y^2)
    t *= y
    u = np.multiply(2.0, xy, out=np.empty((2,) + shape))
    u *= xy
    u += r2
    u[0, ...] *= p2
    u[1, ...] *= p1
    t += u
    t = t.transpose(*range(1, t.ndim), 0)
    if not jacobian:
        return t, None
    J = np.empty((2, 2) + shape)
    J4 = J.reshape((4,) + shape)  # rows 00, 01, 10, 11
    diag = J4[0::3]  # 2 p1 y + 6 p2 x, 6 p1 y + 2 p2 x
    column = (2,) + (1,) * len(shape)  # (2, 1, ...): a factor per row
    np.multiply(p1, np.reshape((2.0, 6.0), column), out=diag)
    diag *= y
    np.multiply(p2, np.reshape((6.0, 2.0), column), out=u)
    u *= x
    diag += u
    np.multiply(two_p, xy, out=u)  # 2 p1 x + 2 p2 y
    np.add(u[0, ...], u[1, ...], out=J4[1, ...])
    J4[2, ...] = J4[1, ...]
    return t, J.transpose(*range(2, J.ndim), 0, 1)


def tangential_coefficient_jacobian(x, y, r2):
    """d tangential / d (p1, p2): (N, 2, 2)."""
    J = np.empty(x.shape + (2, 2))
    J[..., 0, 0] = 2.0 * x * y
    J[..., 1, 0] = r2 + 2.0 * y * y
    J[..., 0, 1] = r2 + 2.0 * x * x
    J[..., 1, 1] = 2.0 * x * y
    return J


def distort(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True):
    """``coef`` (N, 5) = (k1, k2, p1, p2, k3)."""
    if not isinstance(coef, np.ndarray) or coef.shape != xn.shape[:-1] + (5,):
        coef = np.broadcast_to(coef, xn.shape[:-1] + (5,))
    k1, k2, p1, p2, k3 = (coef[..., i] for i in range(5))
    x, y = xn[..., 0], xn[..., 1]
    r2 = x * x + y * y
    radial = np.multiply(r2, k3, out=np.empty(r2.shape))  # 1 + r2 (k1 + r2 (k2 + r2 k3)), in place
    radial += k2
    radial *= r2
    radial += k1
    radial *= r2
    radial += 1.0
    t, Jt = tangential(x, y, r2, p1, p2, jacobians)
    xd = xn * radial[..., None]
    xd += t
    if not jacobians:
        return xd, None, None
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    J_xn = _d.radial_scale_jacobian(xn, radial, dradial)
    J_xn += Jt  # (in place: no third (N, 2, 2) array)
    if not coef_jacobian:
        return xd, J_xn, None
    J_coef = np.empty(xn.shape[:-1] + (2, 5))
    r4 = r2 * r2
    J_coef[..., :, 0] = xn * r2[..., None]
    J_coef[..., :, 1] = xn * r4[..., None]
    J_coef[..., :, 4] = xn * (r4 * r2)[..., None]
    J_coef[..., :, 2:4] = tangential_coefficient_jacobian(x, y, r2)
    return xd, J_xn, J_coef


MODEL = _d.DistortionModel(
    "brown", "OpenCV's radial k1, k2, k3 and tangential p1, p2 (Brown-Conrady)",
    (_d.Coefficient("k1", "radial distortion, r^2 term"), _d.Coefficient("k2", "radial distortion, r^4 term"),
     _d.Coefficient("p1", "tangential distortion p1"), _d.Coefficient("p2", "tangential distortion p2"),
     _d.Coefficient("k3", "radial distortion, r^6 term")),
    distort, "projectPoints")
