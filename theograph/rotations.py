"""Rotation helpers: the one place rotations are written down.

Conventions (see docs/conventions.md):
- ``R_a_b`` maps coordinates in frame b to frame a: ``p_a = R_a_b @ p_b``; inner letters cancel,
  ``R_a_c = R_a_b @ R_b_c``.
- :func:`rot_x`, :func:`rot_y`, :func:`rot_z` are *active* right-handed rotations by ``theta`` (rad)
  about the axis: ``rot_z(t) @ [1, 0, 0] = [cos t, sin t, 0]``.
- All functions are batched: ``theta`` of shape (...) gives matrices of shape (..., 3, 3).
"""

from __future__ import annotations

import numpy as np

from theograph.errors import InputError

E_X = np.array([1.0, 0.0, 0.0])
E_Y = np.array([0.0, 1.0, 0.0])
E_Z = np.array([0.0, 0.0, 1.0])


def _axis_rotation(theta, i: int, j: int):
    t = np.asarray(theta, dtype=float)
    c, s = np.cos(t), np.sin(t)
    out = np.zeros(t.shape + (3, 3))
    k = 3 - i - j
    out[..., k, k] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def cos_sin(theta, out_cos=None, out_sin=None):
    """``(cos theta, sin theta)`` of angles ``theta`` (...) rad, into ``out_cos``, ``out_sin`` (...) (None:
    new arrays), from one tangent of the half angle: ``t = tan(theta / 2)``, ``cos = 2 / (1 + t^2) - 1``,
    ``sin = t (2 / (1 + t^2))``.  numpy's tangent is vectorised where its float64 cosine and sine are not:
    both for about a tenth of their cost.  Within 4e-16 (absolute) of ``np.cos``, ``np.sin``."""
    theta = np.asarray(theta, dtype=float)
    c = np.empty(theta.shape) if out_cos is None else out_cos
    s = np.empty(theta.shape) if out_sin is None else out_sin
    t = np.multiply(theta, 0.5, out=s)
    np.tan(t, out=t)
    np.multiply(t, t, out=c)
    c += 1.0
    np.divide(2.0, c, out=c)
    np.multiply(t, c, out=s)
    c -= 1.0
    return c, s


def rotate_right(L, theta, axis: int):
    """``L @ rot_axis(theta)`` for stacks ``L`` (..., 3, 3) and angles ``theta`` (...), without a matrix
    product: the rotation only mixes two columns of ``L``."""
    i, j = ((1, 2), (2, 0), (0, 1))[axis]
    t = np.asarray(theta, dtype=float)[..., None]
    c, s = np.cos(t), np.sin(t)
    out = L.copy()
    out[..., i] = L[..., i] * c + L[..., j] * s
    out[..., j] = L[..., j] * c - L[..., i] * s
    return out


def rot_x(theta):
    """Active rotation about +x by ``theta`` (rad); shape (...) -> (..., 3, 3)."""
    return _axis_rotation(theta, 1, 2)


def rot_y(theta):
    """Active rotation about +y by ``theta`` (rad); shape (...) -> (..., 3, 3)."""
    return _axis_rotation(theta, 2, 0)


def rot_z(theta):
    """Active rotation about +z by ``theta`` (rad); shape (...) -> (..., 3, 3)."""
    return _axis_rotation(theta, 0, 1)


_GENERATORS = None


def generator(axis: int) -> np.ndarray:
    """The so(3) generator [e_axis]x, so that d rot_axis(t)/dt = rot_axis(t) @ generator(axis)."""
    global _GENERATORS
    if _GENERATORS is None:
        _GENERATORS = [skew(e) for e in (E_X, E_Y, E_Z)]
    return _GENERATORS[axis]


def skew(v):
    """Skew-symmetric matrix [v]x with [v]x @ w = v x w; shape (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def exp_so3(w):
    """Rotation matrix of rotation vector ``w`` (rad, axis * angle); shape (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    theta2 = np.sum(w * w, axis=-1)[..., None, None]
    theta = np.sqrt(theta2)
    small = theta2 < 1e-12
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = skew(w)
    return np.eye(3) + a * K + b * (K @ K)


def right_jacobian_so3(w):
    """Right Jacobian Jr(w) of SO(3): exp(w + dw) ~ exp(w) exp(Jr(w) dw); shape (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    theta2 = np.sum(w * w, axis=-1)[..., None, None]
    theta = np.sqrt(theta2)
    small = theta2 < 1e-10
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    b = np.where(small, 1.0 / 6.0 - theta2 / 120.0, (safe - np.sin(safe)) / (safe * safe * safe))
    K = skew(w)
    return np.eye(3) - a * K + b * (K @ K)


def left_jacobian_so3(w):
    """Left Jacobian Jl(w) = Jr(w)^T of SO(3): exp(w + dw) ~ exp(Jl(w) dw) exp(w); shape (..., 3) -> (..., 3, 3)."""
    return np.swapaxes(right_jacobian_so3(w), -1, -2)


def log_so3(R):
    """Rotation vector of rotation matrix ``R``; shape (..., 3, 3) -> (..., 3)."""
    R = np.asarray(R, dtype=float)
    cos_t = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos_t)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin_t = np.sin(theta)
    small = theta < 1e-6
    near_pi = theta > np.pi - 1e-4
    scale = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin_t) + 1e-300))
    out = v * scale[..., None]
    if np.any(near_pi):
        # Near pi the antisymmetric part vanishes; take the axis from the symmetric part instead.
        Rp = R[near_pi]
        B = (Rp + np.eye(3)) / 2.0
        idx = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(B, idx[:, None, None].repeat(3, 1), axis=2)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sign = np.sign(np.sum(axis * v[near_pi], -1))
        sign = np.where(sign == 0, 1.0, sign)
        out[near_pi] = axis * (sign * theta[near_pi])[:, None]
    return out


def nearest_rotation(M):
    """Closest rotation to ``M`` in the Frobenius norm (SVD, det fixed to +1); (..., 3, 3)."""
    M = np.asarray(M, dtype=float)
    if M.shape[-2:] != (3, 3):
        raise InputError(f"expected matrices of shape (..., 3, 3), got {M.shape}")
    U, _, Vt = np.linalg.svd(M)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.zeros(M.shape[:-2] + (3, 3))
    D[..., 0, 0] = 1.0
    D[..., 1, 1] = 1.0
    D[..., 2, 2] = d
    return U @ D @ Vt


def is_rotation(R, atol: float = 1e-9) -> bool:
    R = np.asarray(R, dtype=float)
    eye = np.broadcast_to(np.eye(3), R.shape)
    return bool(np.allclose(R @ np.swapaxes(R, -1, -2), eye, atol=atol)
                and np.allclose(np.linalg.det(R), 1.0, atol=atol))


def direction_from_angles(azimuth, elevation):
    """Unit vector in a z-up frame for ``azimuth`` clockwise from +y (towards +x) and ``elevation`` above
    the xy plane (both rad); shape (...) -> (..., 3).  In the world (ENU) frame azimuth is from north."""
    a = np.asarray(azimuth, float)
    e = np.asarray(elevation, float)
    ce = np.cos(e)
    return np.stack([np.sin(a) * ce, np.cos(a) * ce, np.sin(e) * np.ones_like(a)], axis=-1)


def angles_from_direction(d):
    """Inverse of :func:`direction_from_angles`: (..., 3) -> (azimuth in [0, 2pi), elevation) (rad)."""
    d = np.asarray(d, float)
    az = np.mod(np.arctan2(d[..., 0], d[..., 1]), 2.0 * np.pi)
    el = np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1]))
    return az, el


def apply(R, v):
    """Batched ``R @ v``: (..., n, k) matrices and (..., k) vectors -> (..., n).  (matmul, not einsum:
    numpy's einsum is several times slower on stacks of small matrices.)"""
    return (R @ v[..., None])[..., 0]


def apply_transpose(R, v):
    """Batched ``R^T @ v``: (..., k, n) matrices and (..., k) vectors -> (..., n)."""
    return (v[..., None, :] @ R)[..., 0, :]


def times_transpose(G, R):
    """Batched ``G @ R^T``: (N, r, 3) rows and (N, K, 3) matrices -> (N, r, K), column by column (a stack
    of small products by numpy's matmul costs about twice as much)."""
    out = np.empty(G.shape[:-1] + (R.shape[-2],))
    g0, g1, g2 = G[..., 0], G[..., 1], G[..., 2]
    for k in range(R.shape[-2]):
        out[..., k] = g0 * R[..., None, k, 0] + g1 * R[..., None, k, 1] + g2 * R[..., None, k, 2]
    return out


def cross(a, b):
    """Batched cross product over the last axis (broadcasting); faster than np.cross on small stacks."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
