"""The documents' own Levenberg-Marquardt, shared by their baselines (documents 000 and 002).

Plain numpy on a small dense problem, as the documents describe it: Marquardt damping
``J^T J + lambda diag(J^T J)`` on column-scaled Jacobians, so the step does not depend on the parameters'
units and directions the data cannot see stay where they start.  (The framework's own solver is
:mod:`theograph.solver`; this is the documents' method, kept as their reproducible baseline.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import ConvergenceError


@dataclass
class MarquardtRun:
    """``p`` (P,) parameters; ``r`` (R,) residuals and ``J`` (R, n_free) Jacobian at ``p``; ``cost`` = |r|^2 / 2;
    ``stalled``: no damping gave a descent step (then ``grad_max`` is the largest scaled gradient
    component); ``converged``: a tolerance was met."""

    p: np.ndarray
    r: np.ndarray
    J: np.ndarray
    cost: float
    iterations: int
    converged: bool
    stalled: bool
    grad_max: float


def _scaled(J):
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0.0] = 1.0
    return J / scale, scale


def marquardt(fn, p0: np.ndarray, free: np.ndarray, *, lambda0: float, max_iter: int, step_tol: float,
              cost_rtol: float, project=None) -> MarquardtRun:
    """Minimise |r(p)|^2 over the ``free`` (P,) components of ``p``; ``fn(p) -> (r, J)`` with ``J`` over the
    free components (any leading shape, flattened here).  ``project(p) -> p`` enforces bounds after every
    step.  Stops when the scaled step ``max |dp_j| |J_j|`` is below ``step_tol`` or the cost decreases by
    less than ``cost_rtol`` relatively.  Raises ConvergenceError on a non-finite cost."""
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
            return MarquardtRun(p, r, J, cost, it, False, True, float(np.max(np.abs(g), initial=0.0)))
        decrease = cost - cost_new
        moved = float(np.max(np.abs((p_new - p)[free] * scale), initial=0.0))
        p, r, J, cost = p_new, r_new, J_new, cost_new
        lam = max(lam / 10.0, 1e-12)
        if moved <= step_tol or decrease <= cost_rtol * cost:
            return MarquardtRun(p, r, J, cost, it, True, False, 0.0)
    return MarquardtRun(p, r, J, cost, it, False, False, 0.0)
