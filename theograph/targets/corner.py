"""Checkerboard ("black-white block") corner: the saddle point where two straight edges cross.

Detection: the strongest saddle of the smoothed ROI (most negative Hessian determinant), unless
``initial_px`` is given; then ``cv2.cornerSubPix`` refines it.  ``method`` decides the final centre:

``"edge_fit"`` (default)
    Least squares on the pixels within ``window_radius_px`` of the corner of the model
    I(p) = m + c (2 Phi(d1 / s) - 1)(2 Phi(d2 / s) - 1),  d_k = n_k . (p - p0),  n_k = (cos t_k, sin t_k),
    parameters (p0, t1, t2, s, m, c): two blurred straight edges through p0 with normals at t1, t2.  For
    perpendicular edges and a Gaussian PSF this is the exact blurred image (the pattern is separable in
    the edges' frame); the pixel area adds to s.  Covariance of p0 = s_n^2 (J^T J)^-1.  Initial normal
    directions come from the two peaks of the gradient-orientation histogram.
``"cornersubpix"``
    ``cv2.cornerSubPix`` alone (gradient-orthogonality iteration).  No covariance.

Positions are full-image px, OpenCV convention (top-left pixel centre (0, 0), u right, v down).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.special import ndtr

from theograph.errors import ConvergenceError, InputError
from theograph.targets._image import check_saturation, prepare_patch, robust_level
from theograph.targets._lsq import fit_pixels
from theograph.targets.results import CornerMeasurement, QualityFlags
from theograph.units import deg_from_rad

_METHODS = ("edge_fit", "cornersubpix")


def measure_checker_corner(image, roi=None, *, initial_px=None, method: str = "edge_fit",
                           window_radius_px: float | None = None, noise_sigma: float | None = None,
                           saturation="auto", allow_saturated: bool = False,
                           min_snr: float = 5.0) -> CornerMeasurement:
    """Sub-pixel position of the checkerboard corner in ``roi`` (see the module docstring).

    ``initial_px``: (2,) full-image (u, v) start (default: strongest saddle in the ROI, at least 3 px
    from its border).  ``window_radius_px``: fitting radius (default: min(8, distance from the start to
    the ROI border - 1) px).  ``noise_sigma``: pixel noise sigma, grey (default: estimated from the fit
    residuals, or for the contrast test from the pixels' high-pass).  Raises InputError (bad image/ROI,
    saturated, no corner) or ConvergenceError (fit failed).
    """
    if method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, received {method!r}")
    patch = prepare_patch(image, roi, saturation=saturation)
    data = patch.data
    h, w = data.shape
    # Noise from the Laplacian-like high-pass, robust to the few edge pixels.
    hp = data - cv2.blur(data, (3, 3), borderType=cv2.BORDER_REFLECT)
    noise_est = robust_level(hp[1:-1, 1:-1])[1] * 3.0 / math.sqrt(8.0)
    noise = noise_est if noise_sigma is None else float(noise_sigma)
    smooth = cv2.GaussianBlur(data, (0, 0), 1.5, borderType=cv2.BORDER_REFLECT)
    if initial_px is None:
        duu = cv2.Sobel(smooth, cv2.CV_64F, 2, 0, ksize=3)
        dvv = cv2.Sobel(smooth, cv2.CV_64F, 0, 2, ksize=3)
        duv = cv2.Sobel(smooth, cv2.CV_64F, 1, 1, ksize=3)
        saddle = -(duu * dvv - duv * duv)
        m = 3
        if h <= 2 * m or w <= 2 * m:
            raise InputError(f"ROI too small for corner detection; {patch.describe}")
        inner = saddle[m:h - m, m:w - m]
        j, i = np.unravel_index(int(np.argmax(inner)), inner.shape)
        if not inner[j, i] > 0:
            raise InputError(f"no corner found (no saddle point in the ROI); {patch.describe}")
        start = np.array([i + m, j + m], dtype=float)
    else:
        start = np.asarray(initial_px, dtype=float).reshape(-1) - patch.offset_px
        if start.shape != (2,) or not np.all(np.isfinite(start)):
            raise InputError(f"initial_px must be finite (u, v), received {initial_px!r}")
        if not (1 <= start[0] <= w - 2 and 1 <= start[1] <= h - 2):
            raise InputError(f"initial_px {np.asarray(initial_px).tolist()} is not inside the ROI; "
                             f"{patch.describe}")
    border_dist = float(min(start[0], start[1], w - 1 - start[0], h - 1 - start[1]))
    radius = float(window_radius_px) if window_radius_px is not None else max(2.5, min(8.0, border_dist - 1))
    half_win = int(max(2, min(round(radius * 0.6), border_dist - 1)))
    pts = start.reshape(1, 1, 2).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    refined = cv2.cornerSubPix(data.astype(np.float32), pts, (half_win, half_win), (-1, -1), crit)
    c_sub = refined.reshape(2).astype(float)
    if not np.all(np.isfinite(c_sub)) or np.hypot(*(c_sub - start)) > half_win + 1:
        c_sub = start
    jj, ii = np.mgrid[0:h, 0:w].astype(float)
    in_win = (ii - c_sub[0]) ** 2 + (jj - c_sub[1]) ** 2 <= radius * radius
    n_sat = check_saturation(patch, in_win, allow_saturated)
    touches = bool(c_sub[0] - radius < -0.5 or c_sub[1] - radius < -0.5 or c_sub[0] + radius > w - 0.5
                   or c_sub[1] + radius > h - 0.5)
    t1, t2 = _edge_normals(smooth, in_win)
    pu, pv = ii[in_win], jj[in_win]
    obs = data[in_win]

    def basis(p0, ta, tb, s):
        d1 = math.cos(ta) * (pu - p0[0]) + math.sin(ta) * (pv - p0[1])
        d2 = math.cos(tb) * (pu - p0[0]) + math.sin(tb) * (pv - p0[1])
        return (2.0 * ndtr(d1 / s) - 1.0) * (2.0 * ndtr(d2 / s) - 1.0)

    # Mean and contrast are linear given the geometry: solve them for the start.
    b0 = basis(c_sub, t1, t2, 1.0)
    (m0, k0), *_ = np.linalg.lstsq(np.stack([np.ones_like(b0), b0], axis=1), obs, rcond=None)
    snr = float(abs(k0) * 2.0 / noise) if noise > 0 else float("inf")
    if not (abs(k0) > 0 and snr >= min_snr):
        raise InputError(f"no corner found: contrast {2 * abs(k0):.3g} vs noise sigma {noise:.3g} "
                         f"(min_snr {min_snr:g}); {patch.describe}")
    if method == "cornersubpix":
        quality = QualityFlags(n_saturated=n_sat, touches_border=touches, snr=snr)
        return CornerMeasurement(centre_px=c_sub + patch.offset_px, covariance_px2=None,
                                 method="cornersubpix", quality=quality,
                                 edge_normal_angles_rad=np.array([t1, t2]) % math.pi, contrast=float(k0))
    keep = ~patch.saturated_mask()[in_win]
    pu, pv, obs = pu[keep], pv[keep], obs[keep]

    def residual(x):
        return obs - (x[5] + x[6] * basis(x[:2], x[2], x[3], math.exp(x[4])))

    x0 = np.array([c_sub[0], c_sub[1], t1, t2, 0.0, m0, k0])
    fit = fit_pixels(residual, x0, jac="2-point", noise_sigma=noise_sigma)
    x = fit.x
    s = math.exp(x[4])
    moved = float(np.hypot(*(x[:2] - c_sub)))
    sep = abs(math.sin(x[2] - x[3]))
    if not (fit.converged and moved < radius and 0.02 < s < radius and sep > 0.2):
        raise ConvergenceError(f"corner edge fit failed (centre {(x[:2] + patch.offset_px).tolist()}, "
                               f"blur {s:.3g} px, edge angle separation {float(deg_from_rad(math.asin(min(sep, 1)))):.1f}"
                               f" deg); {patch.describe}")
    noise_used = fit.residual_rms if noise_sigma is None else float(noise_sigma)
    quality = QualityFlags(converged=fit.converged, n_saturated=n_sat, touches_border=touches,
                           snr=float(2 * abs(x[6]) / noise_used) if noise_used > 0 else float("inf"),
                           residual_rms=fit.residual_rms, rank_deficient=fit.rank_deficient)
    return CornerMeasurement(centre_px=x[:2] + patch.offset_px, covariance_px2=fit.covariance[:2, :2],
                             method="edge_fit", quality=quality,
                             edge_normal_angles_rad=np.array([x[2], x[3]]) % math.pi, contrast=float(x[6]),
                             edge_sigma_px=s)


def _edge_normals(smooth: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """The two dominant gradient directions (rad, [0, pi)) in ``mask`` of ``smooth`` (h, w)."""
    gu = cv2.Sobel(smooth, cv2.CV_64F, 1, 0, ksize=3)
    gv = cv2.Sobel(smooth, cv2.CV_64F, 0, 1, ksize=3)
    ang = np.arctan2(gv[mask], gu[mask]) % math.pi
    mag = np.hypot(gu[mask], gv[mask])
    nb = 180
    hist = np.bincount((ang / math.pi * nb).astype(int) % nb, weights=mag, minlength=nb)
    kernel = np.exp(-0.5 * (np.arange(-6, 7) / 2.0) ** 2)
    hist = np.convolve(np.concatenate([hist[-6:], hist, hist[:6]]), kernel, mode="same")[6:-6]
    k1 = int(np.argmax(hist))
    dist = np.abs((np.arange(nb) - k1 + nb // 2) % nb - nb // 2)
    masked = np.where(dist > 20, hist, -np.inf)
    k2 = int(np.argmax(masked))
    return (k1 + 0.5) * math.pi / nb, (k2 + 0.5) * math.pi / nb
