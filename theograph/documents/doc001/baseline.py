"""Document 001 (patent CN102494698B): precision angle measurement method and PAGM, as a faithful baseline.

A camera sits on a precision turntable in front of a collimator (a star at infinity).  For one image axis
the turntable is zeroed with the star image at a chosen image position M; at turntable angle ``alpha``
(rad, from that zero) the star images at ``x`` (m, measured from M along the axis).

Sign convention (the one that makes the document's eqs (1)-(6) self-consistent, see docs/method-001.md)::

    rigorous, eq (1):  x = x0 + f tan(alpha - d_alpha),  d_alpha = atan(x0 / f)      (x(0) = 0: star at M)
    linearised, (3):   Delta = x - f tan(alpha) + x0 tan(alpha)^2
    matrix form:       X = B N + V,  B = [tan a, -tan^2 a],  N = [f, x0],  N = (B^T B)^-1 B^T X   (4)-(5)

``x0`` is the principal point *relative to M*; the PAGM procedure turns it into the fixed CCD frame by
adding M.  Exact noise-free data from the rigorous model differ from the linear model by
``r = (x0^2/f) t (1 + t^2) / (1 + t x0/f)`` with ``t = tan(alpha)`` (exact identity), which is the
"theoretical error" the document wants PAGM to remove; :func:`truncation_bias` gives its effect.

Everything here is pure numpy.  Lengths are metres, angles radians; names carry units at the edges.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from theograph.errors import ConvergenceError, InputError, ObservabilityError
from theograph.units import um_from_m

__all__ = [
    "PrecisionAngleFit", "PrecisionAnglePartials", "PrecisionAngleSigmas",
    "fit_precision_angle", "precision_angle_partials", "propagate_precision_angle", "truncation_bias",
    "CollimatorBench", "PagmSettings", "PagmGroup", "ConsistencyResult", "PagmResult",
    "make_group", "measure_group", "consistency_adjustment", "run_pagm", "improvement_ratio",
    "pooled_fit",
]


# ----------------------------------------------------------------------------------------------------------
# Precision angle measurement method (eqs 1-9)
# ----------------------------------------------------------------------------------------------------------

def _as_pair(alpha_rad, x_m) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(alpha_rad, dtype=float)
    x = np.asarray(x_m, dtype=float)
    if a.ndim != 1 or x.shape != a.shape:
        raise InputError(f"alpha_rad and x_m must be 1-D arrays of equal length; got shapes {a.shape} "
                         f"and {x.shape}")
    if a.size < 3:
        raise InputError(f"the precision angle method needs at least 3 observation points; got {a.size}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(x))):
        raise InputError("alpha_rad and x_m must be finite")
    if np.any(np.abs(a) >= np.pi / 2):
        raise InputError(f"field angles must lie in (-pi/2, pi/2); got max |alpha| = {np.max(np.abs(a))!r} rad")
    return a, x


def _design(t: np.ndarray) -> np.ndarray:
    return np.stack([t, -t * t], axis=-1)


@dataclass(frozen=True)
class PrecisionAngleFit:
    """Result of the closed form eqs (4)-(6) for one group.

    x0_m: principal point relative to the zero image position M (m); f_m: principal distance (m);
    prs_m2: PRS = sum Delta_i^2 (m^2); residuals_m: (n,) Delta_i of eq (3) (m);
    normal_inverse: (2, 2) (B^T B)^-1 for N = [f, x0] (dimensionless).
    """

    x0_m: float
    f_m: float
    prs_m2: float
    residuals_m: np.ndarray
    normal_inverse: np.ndarray


def fit_precision_angle(alpha_rad, x_m) -> PrecisionAngleFit:
    """The document's precision angle method: least squares of eq (3), closed form eqs (4)-(5), PRS eq (6).

    alpha_rad: (n,) turntable angles from the zero (rad).  x_m: (n,) star image coordinates measured from
    the zero image position M along the scanned axis (m).
    """
    a, x = _as_pair(alpha_rad, x_m)
    t = np.tan(a)
    s2, s3, s4 = np.sum(t ** 2), np.sum(t ** 3), np.sum(t ** 4)
    px1, px2 = np.sum(x * t), np.sum(x * t ** 2)
    det = s2 * s4 - s3 ** 2
    if not det > 1e-12 * max(s2 * s4, 1e-300):
        raise ObservabilityError(f"the field angles do not determine x0 and f (det of B^T B = {det!r}); "
                                 "use at least two distinct non-zero angles")
    x0 = (-px2 * s2 + px1 * s3) / det   # eq (4)
    f = (px1 * s4 - px2 * s3) / det     # eq (5)
    residuals = x - f * t + x0 * t ** 2  # eq (3)
    ninv = np.array([[s4, s3], [s3, s2]]) / det
    return PrecisionAngleFit(float(x0), float(f), float(residuals @ residuals), residuals, ninv)


@dataclass(frozen=True)
class PrecisionAnglePartials:
    """Analytic partial derivatives of the closed form (all (n,) arrays, per observation point i).

    dx0_dx, df_dx (1); dx0_dalpha_m, df_dalpha_m (m/rad); dprs_dx_m (m); dprs_dalpha_m2 (m^2/rad) — these
    are total derivatives of the fitted quantities.  dprs_dx0_m, dprs_df_m (scalars, m): partials of eq (6)
    with respect to its parameters at the fit, which vanish by the normal equations; per_point_dprs_dx0_m,
    per_point_dprs_df_m: (n,) d(Delta_i^2)/dx0 and d(Delta_i^2)/df (the "per point" reading of eq (9)).
    """

    dx0_dx: np.ndarray
    df_dx: np.ndarray
    dx0_dalpha_m: np.ndarray
    df_dalpha_m: np.ndarray
    dprs_dx_m: np.ndarray
    dprs_dalpha_m2: np.ndarray
    dprs_dx0_m: float
    dprs_df_m: float
    per_point_dprs_dx0_m: np.ndarray
    per_point_dprs_df_m: np.ndarray


def precision_angle_partials(alpha_rad, x_m, fit: PrecisionAngleFit | None = None) -> PrecisionAnglePartials:
    """Partial derivatives of x0, f, PRS from eqs (4)-(6) with respect to every x_i and alpha_i.

    Derived from N = (B^T B)^-1 B^T X: dN/dx_i = G b_i^T and
    dN/dalpha_i = G [b_i'^T Delta_i - b_i^T (b_i' . N)], with G = (B^T B)^-1, b_i = [t_i, -t_i^2],
    b_i' = sec^2(alpha_i) [1, -2 t_i].  PRS is the minimum of V^T V, so its total derivative equals the
    partial at fixed N: dPRS/dx_i = 2 Delta_i, dPRS/dalpha_i = 2 Delta_i (-f + 2 x0 t_i) sec^2(alpha_i).
    """
    a, x = _as_pair(alpha_rad, x_m)
    if fit is None:
        fit = fit_precision_angle(a, x)
    t = np.tan(a)
    sec2 = 1.0 + t * t
    g = fit.normal_inverse
    b = _design(t)                                    # (n, 2)
    db = np.stack([sec2, -2.0 * t * sec2], axis=-1)   # (n, 2) d b_i / d alpha_i
    n_vec = np.array([fit.f_m, fit.x0_m])
    d = fit.residuals_m
    dn_dx = b @ g.T                                   # (n, 2): rows G b_i^T
    dn_da = (db * d[:, None] - b * (db @ n_vec)[:, None]) @ g.T
    dprs_dx = 2.0 * d
    dprs_da = 2.0 * d * (-fit.f_m + 2.0 * fit.x0_m * t) * sec2
    pp_dx0 = 2.0 * d * t ** 2
    pp_df = -2.0 * d * t
    return PrecisionAnglePartials(
        dx0_dx=dn_dx[:, 1], df_dx=dn_dx[:, 0], dx0_dalpha_m=dn_da[:, 1], df_dalpha_m=dn_da[:, 0],
        dprs_dx_m=dprs_dx, dprs_dalpha_m2=dprs_da,
        dprs_dx0_m=float(np.sum(pp_dx0)), dprs_df_m=float(np.sum(pp_df)),
        per_point_dprs_dx0_m=pp_dx0, per_point_dprs_df_m=pp_df)


@dataclass(frozen=True)
class PrecisionAngleSigmas:
    """Error propagation eqs (7)-(9): sigma_x0_m, sigma_f_m (m), sigma_prs_m2 (m^2); covariance_m2: (2, 2)
    first-order covariance of N = [f, x0] (m^2), whose diagonal gives the same two sigmas; scale: the
    a-posteriori factor applied (1.0 unless scale_by_residuals)."""

    sigma_x0_m: float
    sigma_f_m: float
    sigma_prs_m2: float
    covariance_m2: np.ndarray
    scale: float = 1.0


def propagate_precision_angle(alpha_rad, x_m, sigma_x_m: float, sigma_alpha_rad: float, *,
                              fit: PrecisionAngleFit | None = None,
                              prs_parameter_terms: str = "total",
                              scale_by_residuals: bool = False) -> PrecisionAngleSigmas:
    """sigma_x0 (eq 7), sigma_f (eq 8) and sigma_PRS (eq 9) by first-order propagation.

    sigma_x_m: image coordinate error (m); sigma_alpha_rad: turntable angle error (rad); both equal for all
    points as the document assumes.  prs_parameter_terms selects the reading of the x0/f terms of eq (9):
    "total" (the literal one: n (dPRS/dx0)^2 sigma_x0^2 + ..., zero at the least-squares solution),
    "per_point" (sum_i (d Delta_i^2/dx0)^2 sigma_x0^2 + ...) or "none".
    scale_by_residuals: multiply sigma_x0 and sigma_f by s0 = sqrt(PRS / E[PRS]) with
    E[PRS] = tr((I - H) D) (not in the document; gives the group-to-group spread seen in its Table 1).
    """
    a, x = _as_pair(alpha_rad, x_m)
    if not (np.isfinite(sigma_x_m) and np.isfinite(sigma_alpha_rad)) or sigma_x_m < 0 or sigma_alpha_rad < 0:
        raise InputError(f"sigmas must be finite and >= 0; got sigma_x_m={sigma_x_m!r}, "
                         f"sigma_alpha_rad={sigma_alpha_rad!r}")
    if prs_parameter_terms not in ("total", "per_point", "none"):
        raise InputError(f"prs_parameter_terms must be 'total', 'per_point' or 'none'; got {prs_parameter_terms!r}")
    if fit is None:
        fit = fit_precision_angle(a, x)
    p = precision_angle_partials(a, x, fit)
    sx2, sa2 = sigma_x_m ** 2, sigma_alpha_rad ** 2
    jx = np.stack([p.df_dx, p.dx0_dx])          # (2, n)
    ja = np.stack([p.df_dalpha_m, p.dx0_dalpha_m])
    cov = sx2 * jx @ jx.T + sa2 * ja @ ja.T
    scale = 1.0
    if scale_by_residuals:
        t = np.tan(a)
        b = _design(t)
        h_diag = np.einsum("ij,jk,ik->i", b, fit.normal_inverse, b)
        d_eq = sx2 + sa2 * ((fit.f_m - 2.0 * fit.x0_m * t) * (1.0 + t * t)) ** 2
        expected = float(np.sum((1.0 - h_diag) * d_eq))
        if expected > 0:
            scale = float(np.sqrt(fit.prs_m2 / expected))
    cov = cov * scale ** 2
    s_x0, s_f = float(np.sqrt(cov[1, 1])), float(np.sqrt(cov[0, 0]))
    var_prs = float(np.sum(p.dprs_dx_m ** 2) * sx2 + np.sum(p.dprs_dalpha_m2 ** 2) * sa2)
    if prs_parameter_terms == "total":
        var_prs += a.size * (p.dprs_dx0_m ** 2 * s_x0 ** 2 + p.dprs_df_m ** 2 * s_f ** 2)
    elif prs_parameter_terms == "per_point":
        var_prs += float(np.sum(p.per_point_dprs_dx0_m ** 2) * s_x0 ** 2
                         + np.sum(p.per_point_dprs_df_m ** 2) * s_f ** 2)
    return PrecisionAngleSigmas(s_x0, s_f, float(np.sqrt(var_prs)), cov, scale)


def truncation_bias(alpha_rad, x0_m: float, f_m: float, *, exact: bool = True) -> tuple[float, float]:
    """Error (x0_hat - x0, f_hat - f) of eqs (4)-(5) on noise-free data from the rigorous eq (1).

    alpha_rad: (n,) angles from the zero; x0_m: true principal point relative to M (m); f_m (m).
    exact=True uses the exact residual r = (x0^2/f) t (1+t^2) / (1 + t x0/f); exact=False its leading
    term (x0^2/f)(t + t^3), i.e. the O((x0/f)^2) Taylor-truncation error.  Returns metres.
    """
    a = np.asarray(alpha_rad, dtype=float)
    t = np.tan(a)
    u = x0_m / f_m
    r = x0_m * u * t * (1.0 + t * t)
    if exact:
        r = r / (1.0 + t * u)
    b = _design(t)
    dn = np.linalg.solve(b.T @ b, b.T @ r)
    return float(dn[1]), float(dn[0])


# ----------------------------------------------------------------------------------------------------------
# PAGM: progressive grouped measurement with parameter-consistency adjustment (eqs 10-13, [0142])
# ----------------------------------------------------------------------------------------------------------

@runtime_checkable
class CollimatorBench(Protocol):
    """What PAGM needs from a collimator + turntable + camera, for one image axis.

    Image positions are metres in the fixed CCD frame along the scanned axis (origin at the CCD geometric
    centre); a real driver converts its centroid in pixels with the pixel pitch.
    """

    def set_zero_to_image_position(self, x_m: float) -> None:
        """Turn the table until the star images at ``x_m`` and declare that position the turntable zero."""

    def move_to(self, alpha_rad: float) -> float | None:
        """Move to ``alpha_rad`` from the zero; return the turntable's angle reading (rad) or None."""

    def measure_star(self) -> float:
        """Star image coordinate (m, CCD frame along the scanned axis) at the current position."""


@dataclass
class PagmSettings:
    """Settings of :func:`run_pagm`.

    angles_rad: (n,) sampling plan, angles from each group's zero (rad).  xi_m: grouping tolerance xi (m).
    sigma_x_m, sigma_alpha_rad: a-priori errors for eqs (7)-(9).  start_position_m: first zero image
    position (CCD centre = 0).  fixed_groups: run exactly this many groups and ignore xi (to reproduce a
    table of a given length).  Otherwise groups run until |x0_t - x0_(t-1)| <= xi with t >= min_groups;
    after max_groups without that, ConvergenceError if require_termination else the result is returned
    with terminated=False.  consistency_method / _eps_m / _max_iter: see :func:`consistency_adjustment`.
    """

    angles_rad: np.ndarray
    sigma_x_m: float
    sigma_alpha_rad: float
    xi_m: float = 0.5e-6
    start_position_m: float = 0.0
    min_groups: int = 2
    max_groups: int = 50
    fixed_groups: int | None = None
    require_termination: bool = True
    consistency_method: str = "minimise"
    consistency_eps_m: float = 1e-12
    consistency_max_iter: int = 500
    prs_parameter_terms: str = "total"
    scale_sigmas_by_residuals: bool = False


@dataclass(frozen=True)
class PagmGroup:
    """One group t of PAGM.

    zero_position_m: M_t, CCD frame (m).  alpha_rad: (n,) angle readings; x_rel_m: (n,) image coordinates
    minus M_t (m).  fit: the precision angle result (x0 relative to M_t).  x0_m: principal point in the CCD
    frame = M_t + fit.x0_m.  change_m: |x0_t - x0_(t-1)| with x0_0 = the start position (Table 1 'xi').
    sigmas: eqs (7)-(9).  p_x, p_f, p_e: weights of eq (10) (1/m^2, 1/m^2, 1/m^4).
    """

    index: int
    zero_position_m: float
    alpha_rad: np.ndarray
    x_rel_m: np.ndarray
    fit: PrecisionAngleFit
    sigmas: PrecisionAngleSigmas
    change_m: float

    @property
    def x0_m(self) -> float:
        return self.zero_position_m + self.fit.x0_m

    @property
    def f_m(self) -> float:
        return self.fit.f_m

    @property
    def prs_m2(self) -> float:
        return self.fit.prs_m2

    @property
    def p_x(self) -> float:
        return 1.0 / self.sigmas.sigma_x0_m ** 2

    @property
    def p_f(self) -> float:
        return 1.0 / self.sigmas.sigma_f_m ** 2

    @property
    def p_e(self) -> float:
        return 1.0 / self.sigmas.sigma_prs_m2 ** 2


def make_group(index: int, zero_position_m: float, alpha_rad, x_rel_m, settings: PagmSettings,
               previous_x0_m: float) -> PagmGroup:
    """Fit one group (eqs 4-6), propagate its errors (7-9) and record the x0 change against the previous."""
    fit = fit_precision_angle(alpha_rad, x_rel_m)
    sig = propagate_precision_angle(alpha_rad, x_rel_m, settings.sigma_x_m, settings.sigma_alpha_rad, fit=fit,
                                    prs_parameter_terms=settings.prs_parameter_terms,
                                    scale_by_residuals=settings.scale_sigmas_by_residuals)
    if not (sig.sigma_x0_m > 0 and sig.sigma_f_m > 0 and sig.sigma_prs_m2 > 0):
        raise InputError(f"group {index}: eq (10) needs positive sigmas; got sigma_x0={sig.sigma_x0_m!r} m, "
                         f"sigma_f={sig.sigma_f_m!r} m, sigma_PRS={sig.sigma_prs_m2!r} m^2 "
                         "(are sigma_x_m and sigma_alpha_rad both zero, or is the data noise-free?)")
    x0_ccd = zero_position_m + fit.x0_m
    return PagmGroup(index, float(zero_position_m), np.asarray(alpha_rad, float).copy(),
                     np.asarray(x_rel_m, float).copy(), fit, sig, abs(x0_ccd - previous_x0_m))


def measure_group(bench: CollimatorBench, zero_position_m: float, angles_rad) -> tuple[np.ndarray, np.ndarray]:
    """Zero the table with the star at ``zero_position_m`` and sample the plan.

    Returns (alpha_rad (n,), x_rel_m (n,)): angle readings and image coordinates minus the zero position.
    """
    bench.set_zero_to_image_position(float(zero_position_m))
    alphas, xs = [], []
    for a in np.asarray(angles_rad, dtype=float):
        reading = bench.move_to(float(a))
        alphas.append(float(a) if reading is None else float(reading))
        xs.append(float(bench.measure_star()) - zero_position_m)
    return np.array(alphas), np.array(xs)


@dataclass(frozen=True)
class ConsistencyResult:
    """Parameter-consistency adjustment, eqs (11)-(13) iterated as in [0142].

    x0_m, f_m: X0, F_x (CCD frame, m).  x0_bar_m, f_bar_m: weighted means eq (12).  w_m: (2,) final total
    correction (w1 for x0, w2 for f).  u_x0_m, u_f_m: formal precision sqrt(diag((A^T P A)^-1)) at the
    solution (taking Var(E_t) = 1/P_Et).  u_x0_apost_m, u_f_apost_m: the same times
    s0 = sqrt(W^T P W / (T - 2)) (nan for T = 2).  a: (T, 2) gradients a_t at the solution (m);
    e_m2: (T,) the document's E_t = PRS_t - PRS_bar_t (at the weighted means, m^2); w_change_m2: (T,)
    W_t = PRS'_t(X0, F) - PRS_t at the solution (m^2);
    p_e: (T,) weights; iterations, converged; history_m: (iterations, 2) total correction per iteration.
    """

    x0_m: float
    f_m: float
    x0_bar_m: float
    f_bar_m: float
    w_m: np.ndarray
    u_x0_m: float
    u_f_m: float
    u_x0_apost_m: float
    u_f_apost_m: float
    a: np.ndarray
    e_m2: np.ndarray
    w_change_m2: np.ndarray
    p_e: np.ndarray
    iterations: int
    converged: bool
    history_m: np.ndarray


def _group_terms(g: PagmGroup, x0_ccd: float, f: float) -> tuple[float, np.ndarray, np.ndarray]:
    """PRS'_t at common (X0, F) in group t's own frame (its x0 relative to M_t is X0 - M_t).

    Returns (PRS'_t (m^2), gradient a_t (2,) w.r.t. (X0, F) (m), Hessian (2, 2) (1)); PRS'_t is exactly
    quadratic in (X0, F).
    """
    t = np.tan(g.alpha_rad)
    d = g.x_rel_m - f * t + (x0_ccd - g.zero_position_m) * t * t
    c = np.stack([t * t, -t], axis=-1)   # d Delta_i / d (X0, F)
    return float(d @ d), 2.0 * (c.T @ d), 2.0 * (c.T @ c)


_CONSISTENCY_METHODS = ("minimise", "iterate", "single_step")


def consistency_adjustment(groups: Sequence[PagmGroup], *, method: str = "minimise", eps_m: float = 1e-12,
                           max_iter: int = 500) -> ConsistencyResult:
    """X0 = x0_bar + w1, F = f_bar + w2 with w minimising sum_t P_Et W_t^2 (eqs 11-13, [0142]).

    x0_bar, f_bar: weighted means eq (12) with P_x, P_f of eq (10).  W_t = PRS'_t(X0, F) - PRS_t, the
    increase of group t's PRS when evaluated at the common values.  Methods:

    - "iterate": the document's iteration [0142], read as Gauss-Newton: linearise PRS'_t at the current
      values (first at the weighted means), a_t = grad PRS'_t, E_t = PRS_t - PRS'_t, increment
      (A^T P A)^-1 A^T P E, until the increment (= change of w) is below eps_m.  Its fixed point is the
      minimiser, but the fixed point is repelling (docs/method-001.md): it ends in a 2-cycle or wanders a
      few um away, and returns the last iterate with converged=False after max_iter.
    - "single_step": the first increment only (eqs 11-13 without [0142]).
    - "minimise" (default): Newton's method with the exact Hessian and backtracking on the convex
      objective sum_t P_Et W_t^2; its solution satisfies the document's normal equation (13) A^T P W = 0
      exactly, which is what [0142] aims at.
    """
    if method not in _CONSISTENCY_METHODS:
        raise InputError(f"method must be one of {_CONSISTENCY_METHODS}; got {method!r}")
    if len(groups) < 2:
        raise ObservabilityError(f"the consistency adjustment needs at least 2 groups; got {len(groups)}")
    px = np.array([g.p_x for g in groups])
    pf = np.array([g.p_f for g in groups])
    pe = np.array([g.p_e for g in groups])
    x0_bar = float(np.sum(px * np.array([g.x0_m for g in groups])) / np.sum(px))
    f_bar = float(np.sum(pf * np.array([g.f_m for g in groups])) / np.sum(pf))
    prs = np.array([g.prs_m2 for g in groups])

    def terms(w):
        rows = [_group_terms(g, x0_bar + w[0], f_bar + w[1]) for g in groups]
        return (np.array([r[0] for r in rows]) - prs, np.array([r[1] for r in rows]),
                np.array([r[2] for r in rows]))

    def objective(w):
        wc = terms(w)[0]
        return float(wc @ (pe * wc))

    w = np.zeros(2)
    history = []
    converged = False
    e_first = -terms(w)[0]
    for _ in range(1 if method == "single_step" else max_iter):
        wc, a_mat, hess = terms(w)
        ata = a_mat.T @ (pe[:, None] * a_mat)
        if method == "minimise":
            grad = a_mat.T @ (pe * wc)
            full = ata + np.einsum("t,tij->ij", pe * wc, hess)
            try:
                step = -np.linalg.solve(full, grad)
            except np.linalg.LinAlgError as exc:
                raise ObservabilityError(f"the Hessian of sum P_E W^2 is singular: {full!r}") from exc
            phi0 = objective(w)
            lam = 1.0
            while objective(w + lam * step) > phi0 and lam > 1e-12:
                lam *= 0.5
            step = lam * step
        else:
            try:
                step = np.linalg.solve(ata, a_mat.T @ (pe * -wc))
            except np.linalg.LinAlgError as exc:
                raise ObservabilityError(f"A^T P A of the consistency adjustment is singular: {ata!r}") from exc
        w = w + step
        history.append(w.copy())
        if np.all(np.abs(step) < eps_m):
            converged = True
            break
    if method == "single_step":
        converged = True
    wc, a_mat, _ = terms(w)
    ata = a_mat.T @ (pe[:, None] * a_mat)
    with np.errstate(all="ignore"):
        cov = np.linalg.inv(ata) if np.linalg.cond(ata) < 1e15 else np.full((2, 2), np.nan)
    n_groups = len(groups)
    s0 = float(np.sqrt(wc @ (pe * wc) / (n_groups - 2))) if n_groups > 2 else float("nan")
    u_x0, u_f = float(np.sqrt(cov[0, 0])), float(np.sqrt(cov[1, 1]))
    return ConsistencyResult(float(x0_bar + w[0]), float(f_bar + w[1]), x0_bar, f_bar, w, u_x0, u_f,
                             s0 * u_x0, s0 * u_f, a_mat, e_first, wc, pe, len(history), converged,
                             np.array(history))


def improvement_ratio(u: float, sigma_mean: float) -> float:
    """The document's improvement ratio [0147]: |u - sigma_mean| / u (a fraction; x100 for %)."""
    return abs(u - sigma_mean) / u


@dataclass(frozen=True)
class PagmResult:
    """PAGM outcome.  groups: all groups measured; terminated: the xi criterion was met (always False
    with fixed_groups); adjustment: eqs (11)-(13).  x0_m, f_m, u_x0_m, u_f_m mirror the adjustment.
    sigma_x0_mean_m, sigma_f_mean_m: means of the per-group sigmas ([0146]); v, lam: [0147] ratios."""

    groups: list[PagmGroup]
    terminated: bool
    adjustment: ConsistencyResult
    sigma_x0_mean_m: float
    sigma_f_mean_m: float

    @property
    def x0_m(self) -> float:
        return self.adjustment.x0_m

    @property
    def f_m(self) -> float:
        return self.adjustment.f_m

    @property
    def u_x0_m(self) -> float:
        return self.adjustment.u_x0_m

    @property
    def u_f_m(self) -> float:
        return self.adjustment.u_f_m

    @property
    def v(self) -> float:
        return improvement_ratio(self.adjustment.u_x0_m, self.sigma_x0_mean_m)

    @property
    def lam(self) -> float:
        return improvement_ratio(self.adjustment.u_f_m, self.sigma_f_mean_m)


def run_pagm(bench: CollimatorBench, settings: PagmSettings) -> PagmResult:
    """The document's PAGM procedure (claims 1(1)-(5), [0047]-[0063]) on one image axis.

    Group 1 is zeroed on settings.start_position_m; group t+1 is zeroed with the star on x0_t (CCD frame).
    Stops when |x0_t - x0_(t-1)| <= xi (t >= min_groups), or after fixed_groups groups; then runs
    :func:`consistency_adjustment` on all groups.
    """
    angles = np.asarray(settings.angles_rad, dtype=float)
    if settings.fixed_groups is not None and settings.fixed_groups < 2:
        raise InputError(f"fixed_groups must be >= 2; got {settings.fixed_groups!r}")
    if settings.min_groups < 2 or settings.max_groups < settings.min_groups:
        raise InputError(f"need 2 <= min_groups <= max_groups; got {settings.min_groups!r}, {settings.max_groups!r}")
    limit = settings.fixed_groups if settings.fixed_groups is not None else settings.max_groups
    groups: list[PagmGroup] = []
    zero = float(settings.start_position_m)
    previous = zero
    terminated = False
    for t in range(1, limit + 1):
        alpha, x_rel = measure_group(bench, zero, angles)
        g = make_group(t, zero, alpha, x_rel, settings, previous)
        groups.append(g)
        if settings.fixed_groups is None and t >= settings.min_groups and g.change_m <= settings.xi_m:
            terminated = True
            break
        previous = zero = g.x0_m
    if settings.fixed_groups is None and not terminated and settings.require_termination:
        changes = ", ".join(f"{um_from_m(g.change_m):.2f}" for g in groups[-5:])
        raise ConvergenceError(f"PAGM did not meet xi = {settings.xi_m!r} m within {limit} groups "
                               f"(last changes of x0 in um: {changes})")
    adj = consistency_adjustment(groups, method=settings.consistency_method, eps_m=settings.consistency_eps_m,
                                 max_iter=settings.consistency_max_iter)
    return PagmResult(groups, terminated, adj,
                      float(np.mean([g.sigmas.sigma_x0_m for g in groups])),
                      float(np.mean([g.sigmas.sigma_f_m for g in groups])))


def pooled_fit(groups: Sequence[PagmGroup]) -> tuple[float, float]:
    """Reference, not in the document: one least-squares fit of eq (3) to all groups together.

    Group t's model in the CCD frame: x_rel - M_t t^2 = F t - X0 t^2.  Returns (X0_m, F_m).
    """
    if not groups:
        raise InputError("pooled_fit needs at least one group")
    t = np.concatenate([np.tan(g.alpha_rad) for g in groups])
    y = np.concatenate([g.x_rel_m - g.zero_position_m * np.tan(g.alpha_rad) ** 2 for g in groups])
    b = _design(t)
    n = np.linalg.solve(b.T @ b, b.T @ y)
    return float(n[1]), float(n[0])
