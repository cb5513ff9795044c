"""Numbers behind the pictures: confidence ellipsoids, quaternions, readable scales.  Plain numpy/scipy.

Nothing here imports rerun, so these functions can be tested (and reused by a report) on their own.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2

from theograph.errors import InputError
from theograph.rotations import log_so3


def confidence_scale(confidence: float, dof: int = 3) -> float:
    """Factor ``k = sqrt(chi2.ppf(confidence, dof))`` that turns 1-sigma semi-axes into the semi-axes of
    the region holding a normally distributed point with probability ``confidence`` (k = 2.796 for 95 %
    in 3-D, 1.0 would be the 19.9 % "standard" ellipsoid)."""
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise InputError(f"confidence must lie strictly between 0 and 1, got {confidence!r}")
    return float(math.sqrt(chi2.ppf(c, dof)))


def quaternion_xyzw_from_rotation(R) -> np.ndarray:
    """Unit quaternions (..., 4) as (x, y, z, w), w >= 0, of rotation matrices ``R`` (..., 3, 3).

    Goes through the rotation vector (:func:`theograph.rotations.log_so3`): q = (sin(t/2) n, cos(t/2)).
    """
    w = log_so3(R)
    theta = np.linalg.norm(w, axis=-1)
    # sin(t/2)/t -> 1/2 as t -> 0
    s = np.where(theta > 1e-12, np.sin(theta / 2.0) / np.where(theta > 1e-12, theta, 1.0), 0.5)
    q = np.concatenate([w * s[..., None], np.cos(theta / 2.0)[..., None]], axis=-1)
    return q * np.where(q[..., 3:] < 0, -1.0, 1.0)


def rotation_from_quaternion_xyzw(q) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (x, y, z, w); the inverse of
    :func:`quaternion_xyzw_from_rotation` (used to check what a recording holds)."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def confidence_ellipsoids(cov, confidence: float = 0.95):
    """Semi-axes and orientation of confidence ellipsoids of 3-D covariances.

    ``cov`` (N, 3, 3) m^2 in the world frame.  Returns ``(half_sizes (N, 3) m, quaternions (N, 4) xyzw,
    sigma_max (N,) m)``: the ellipsoid ``(x - c)^T cov^-1 (x - c) = k^2`` with ``k`` from
    :func:`confidence_scale`, whose local axes are the eigenvectors of ``cov`` (rotation ``R_world_axes``
    with det +1), and the largest 1-sigma semi-axis ``sqrt(max eigenvalue)``.
    """
    c = np.asarray(cov, float)
    if c.ndim != 3 or c.shape[1:] != (3, 3):
        raise InputError(f"covariances must have shape (N, 3, 3), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise InputError("covariances contain non-finite values")
    k = confidence_scale(confidence, 3)
    vals, vecs = np.linalg.eigh(0.5 * (c + np.swapaxes(c, 1, 2)))
    if np.any(vals < -1e-12 * np.maximum(vals[:, -1:], 1e-300)):
        raise InputError(f"a covariance is not positive semi-definite (eigenvalue {float(vals.min())!r})")
    vals = np.clip(vals, 0.0, None)
    # eigh's eigenvector matrix may be a reflection; flipping one axis keeps the same ellipsoid.
    det = np.linalg.det(vecs)
    vecs[:, :, 2] *= np.sign(det)[:, None]
    half = k * np.sqrt(vals)
    return half, quaternion_xyzw_from_rotation(vecs), np.sqrt(vals[:, -1])


def nice_number(x: float) -> float:
    """The largest of 1, 2, 5 times a power of ten not above ``x`` (x > 0): 61 -> 50, 0.3 -> 0.2."""
    if not x > 0 or not math.isfinite(x):
        return 1.0
    e = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**e <= x * (1 + 1e-12):
            return m * 10.0**e
    return 10.0**e


RESIDUAL_FRACTION = 0.03  # of the image width: the drawn length of an RMS residual arrow


def residual_scale(residuals_px, image_width_px: float, fraction: float = RESIDUAL_FRACTION) -> float:
    """Magnification of residual arrows: the RMS residual length drawn as about ``fraction`` of the image
    width, rounded down to a 1-2-5 number (>= 1).  ``residuals_px`` (M, 2)."""
    r = np.asarray(residuals_px, float)
    if r.size == 0:
        return 1.0
    rms = float(np.sqrt(np.mean(np.sum(r**2, axis=-1))))
    if not rms > 0:
        return 1.0
    return max(1.0, nice_number(fraction * float(image_width_px) / rms))
