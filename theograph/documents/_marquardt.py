"""The documents' own Levenberg-Marquardt, shared by their baselines (documents 000 and 002).

Plain numpy on a small dense problem, as the documents describe it: Marquardt damping
``J^T J + lambda diag(J^T J)`` on column-scaled Jacobians, so the step does not depend on the parameters'
units and directions the data cannot see stay where they start.  (The framework's own solver is
:mod:`theograph.solver`; this is the documents' method, kept as their reproducible baseline.)

A run says why it stopped (:attr:`MarquardtRun.reason`) and, when it did not converge, which parameters its
last step was still moving (:meth:`MarquardtRun.warning`); :func:`a_posteriori_covariance` gives the
covariance with inf sigmas, and words, where the normal matrix is singular.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import ConvergenceError
from theograph.observability import NULL_TOL, analyse_information


@dataclass
class MarquardtRun:
    """``p`` (P,) parameters; ``r`` (R,) residuals and ``J`` (R, n_free) Jacobian at ``p``; ``cost`` = |r|^2 / 2;
    ``stalled``: no damping gave a descent step (then ``grad_max`` is the largest scaled gradient
    component); ``converged``: a tolerance was met; ``reason`` why it stopped, in words; ``free`` (P,) the
    mask it was given; ``last_step`` (n_free,) the last accepted step and ``last_decrease`` its relative
    decrease of the cost."""

    p: np.ndarray
    r: np.ndarray
    J: np.ndarray
    cost: float
    iterations: int
    converged: bool
    stalled: bool
    grad_max: float
    reason: str = ""
    free: np.ndarray | None = None
    last_step: np.ndarray | None = None
    last_decrease: float = 0.0

    def moving(self, names, share: float = 0.1) -> list[str]:
        """The parameters (of ``names``, all P) that the last step moved by more than ``share`` of its
        largest component, measured in the residuals they change (the columns of ``J``)."""
        if self.last_step is None:
            return []
        seen = np.abs(self.last_step) * np.linalg.norm(self.J, axis=0)
        free = [n for n, f in zip(names, self.free) if f]
        return [n for n, v in zip(free, seen) if v > 0.0 and v >= share * seen.max()]

    def warning(self, names, what: str = "the Levenberg-Marquardt") -> str:
        """Words for a run that did not converge ('' for one that did); ``names`` of all P parameters."""
        if self.converged:
            return ""
        text = f"{what} did not converge: {self.reason}"
        moving = self.moving(names)
        if not self.stalled and moving:
            text += (f"; the cost still fell by {100 * self.last_decrease:.2g} % in the last iteration, and the "
                     f"last step moved mainly {', '.join(moving)}: the data hardly determine that combination, "
                     f"and the estimate and its sigmas are those of an unfinished iterate")
        return text


def _scaled(J):
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0.0] = 1.0
    return J / scale, scale


def marquardt(fn, p0: np.ndarray, free: np.ndarray, *, lambda0: float, max_iter: int, step_tol: float,
              cost_rtol: float, project=None, grad_rtol: float | None = None) -> MarquardtRun:
    """Minimise |r(p)|^2 over the ``free`` (P,) components of ``p``; ``fn(p) -> (r, J)`` with ``J`` over the
    free components (any leading shape, flattened here).  ``project(p) -> p`` enforces bounds after every
    step.  Stops when the scaled step ``max |dp_j| |J_j|`` is below ``step_tol`` or the cost decreases by
    less than ``cost_rtol`` relatively.  Where no damping gives a descent step, the run has stalled: it
    counts as converged when ``grad_rtol`` is given and the largest scaled gradient component is below
    ``grad_rtol |r|`` (a minimum that round-off keeps the cost from confirming).  Raises ConvergenceError on
    a non-finite cost."""
    n_free = int(np.sum(free))

    def flat(p):
        r, J = fn(p)
        return np.asarray(r).reshape(-1), np.asarray(J).reshape(-1, n_free)

    p = project(p0.copy()) if project else p0.copy()
    r, J = flat(p)
    cost = 0.5 * float(r @ r)
    if not np.isfinite(cost):
        raise ConvergenceError(f"non-finite initial cost {cost} at parameters {p.tolist()}")
    lam = lambda0
    it = 0
    last_step, last_decrease = None, 0.0
    for it in range(1, max_iter + 1):
        Js, scale = _scaled(J)
        H = Js.T @ Js
        g = Js.T @ r
        accepted = False
        while lam < 1e16:
            try:
                step = np.linalg.solve(H + lam * np.diag(np.diag(H)), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            p_new = p.copy()
            p_new[free] += step / scale
            if project:
                p_new = project(p_new)
            r_new, J_new = flat(p_new)
            cost_new = 0.5 * float(r_new @ r_new)
            if np.isfinite(cost_new) and cost_new <= cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            grad = float(np.max(np.abs(g), initial=0.0))
            at_minimum = grad_rtol is not None and grad <= grad_rtol * max(float(np.sqrt(2.0 * cost)), 1e-12)
            reason = (f"no damping gave a descent step after {it - 1} iterations (stalled), the largest scaled "
                      f"gradient component {grad:.3g}" + (", vanishing: a minimum" if at_minimum else
                                                          ", not vanishing: not a minimum"))
            return MarquardtRun(p, r, J, cost, it, at_minimum, True, grad, reason, free, last_step, last_decrease)
        decrease = cost - cost_new
        moved = float(np.max(np.abs((p_new - p)[free] * scale), initial=0.0))
        last_step, last_decrease = (p_new - p)[free], decrease / cost if cost > 0 else 0.0
        p, r, J, cost = p_new, r_new, J_new, cost_new
        lam = max(lam / 10.0, 1e-12)
        if moved <= step_tol or decrease <= cost_rtol * cost:
            reason = ("the scaled step fell below the tolerance" if moved <= step_tol else
                      "the relative decrease of the cost fell below the tolerance")
            return MarquardtRun(p, r, J, cost, it, True, False, 0.0, reason, free, last_step, last_decrease)
    return MarquardtRun(p, r, J, cost, it, False, False, 0.0,
                        f"{max_iter} iterations reached before a tolerance was met", free, last_step, last_decrease)


@dataclass(frozen=True)
class Precision:
    """``covariance`` (P, P) = ``sigma0^2 (J^T J)^-1`` over the free parameters, in their units, zero rows and
    columns for the held ones and inf for the ``unbounded`` ones (in a combination the data do not
    determine); ``warnings`` the observability analysis's words for what the data cannot, or can hardly,
    separate."""

    covariance: np.ndarray
    unbounded: tuple[str, ...]
    warnings: tuple[str, ...]


def a_posteriori_covariance(J: np.ndarray, sigma0: float, free: np.ndarray, names, units) -> Precision:
    """The LM's covariance ``sigma0^2 (J^T J)^-1`` from its Jacobian ``J`` (R, n_free) over the ``free`` (P,)
    of the parameters ``names`` (P) in ``units`` (P), judged by
    :func:`theograph.observability.analyse_information` on the unit-diagonal normal matrix: a combination
    with no information makes its parameters' sigmas inf (a finite number there would be round-off) and is
    named in a warning, as is a nearly inseparable one (variance inflation above 1e7), whose sigmas stay
    finite.  The determined parameters' covariance is that of the pseudo-inverse over the determined
    directions."""
    free = np.asarray(free, bool)
    fnames = [n for n, f in zip(names, free) if f]
    H = J.T @ J
    report = analyse_information(H, fnames, [u for u, f in zip(units, free) if f])
    d = np.sqrt(np.diag(H))
    d[d == 0.0] = 1.0
    ev, V = np.linalg.eigh(H / np.outer(d, d))
    keep = ev >= NULL_TOL
    c = sigma0**2 * ((V[:, keep] / ev[keep]) @ V[:, keep].T) / np.outer(d, d)
    unbounded = tuple(n for n in fnames if n in report.undetermined_parameters())
    bad = [fnames.index(n) for n in unbounded]
    c[bad, :] = np.inf
    c[:, bad] = np.inf
    cov = np.zeros((free.size, free.size))
    cov[np.ix_(free, free)] = c
    return Precision(cov, unbounded, tuple(f.message for f in report.findings))
