"""Adjustments that re-solve with statistics in the loop, on copies of a problem (the problem is unchanged).

- :func:`variance_components`: per observation group, Förstner's iterated estimate
  ``sigma_k^2 = v_k^T P_k v_k / r_k`` (``r_k`` the group's redundancy from
  :func:`theograph.statistics.observation_statistics`), re-solving with re-scaled weights until the components
  settle (equivalent at convergence to Helmert/BIQUE for block-diagonal groups);
- :func:`robust_adjustment`: least squares, then the robust kernel on the chosen groups, re-solved (its
  scale estimated from the residuals by default, :mod:`theograph.robust`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError
from theograph.factors.base import FactorFamily, Linearized
from theograph.statistics import SKIP_GROUPS, observation_statistics


# ----- variance components -----------------------------------------------------------------------
class _Scaled(FactorFamily):
    """A family whose covariance is multiplied by ``variance`` (residuals and Jacobians / sqrt(variance))."""

    def __init__(self, family: FactorFamily, variance: float):
        self.family = family
        self.variance = float(variance)
        self.name, self.group, self.unit, self.kind = family.name, family.group, family.unit, family.kind
        self.robust, self.is_prior = family.robust, family.is_prior

    def __len__(self):
        return len(self.family)

    @property
    def dim(self):
        return self.family.dim

    @property
    def components(self):
        return self.family.components

    @property
    def reweighted(self):
        return self.family.reweighted

    def reweight(self, problem) -> None:
        self.family.reweight(problem)

    def labels(self):
        return self.family.labels()

    def row_labels(self):
        return self.family.row_labels()

    def row_units(self):
        return self.family.row_units()

    def whitening(self, problem) -> np.ndarray:
        return self.family.whitening(problem) / np.sqrt(self.variance)

    def whitening_at(self, problem) -> np.ndarray:
        return self.family.whitening_at(problem) / np.sqrt(self.variance)

    def angular_arcsec(self, problem, raw):
        return self.family.angular_arcsec(problem, raw)

    def observation_record(self, problem):
        return self.family.observation_record(problem)

    def detached(self):
        return _Scaled(self.family.detached(), self.variance)

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        lin = self.family.evaluate(problem, jacobians)
        s = 1.0 / np.sqrt(self.variance)
        slots = [(i, None if J is None else J * s) for i, J in lin.slots]
        return Linearized(lin.residual * s, lin.raw, slots)


@dataclass
class VarianceComponents:
    """Estimated variance components per group: ``variance[g]`` multiplies the a-priori covariance of the
    group (so ``sqrt`` scales its sigmas); ``redundancy[g]`` the group's share of the dof; ``history`` the
    components after each iteration; ``result`` the final solve (with re-scaled weights)."""

    variance: dict
    redundancy: dict
    n_rows: dict
    iterations: int
    converged: bool
    history: list = field(default_factory=list)
    result: object = None

    def sigma_factor(self, group: str) -> float:
        return float(np.sqrt(self.variance[group]))

    def text(self) -> str:
        lines = [f"{'group':24s} {'rows':>6s} {'redundancy':>10s} {'variance':>10s} {'sigma factor':>12s}"]
        for g in self.variance:
            lines.append(f"{g:24s} {self.n_rows[g]:6d} {self.redundancy[g]:10.2f} {self.variance[g]:10.4g} "
                         f"{np.sqrt(self.variance[g]):12.4g}")
        return "\n".join(lines)


def variance_components(problem, groups=None, settings=None, max_iterations: int = 30, tol: float = 1e-4,
                        keep_scaled: bool = False, dense_limit: int = 3000) -> VarianceComponents:
    """Förstner's iterative variance component estimation over observation ``groups`` (family groups;
    default: every group with redundancy except the datum).

    Each iteration solves, computes per group ``s_k^2 = v_k^T P_k v_k / r_k`` and rescales the group's
    covariance by it; stops when every update is within ``tol`` of 1.  ``keep_scaled``: leave the
    problem's families re-weighted (otherwise the original families are put back; the estimate stays at
    the final solution either way).
    """
    from theograph.solver import SolverSettings, solve

    settings = settings or SolverSettings()
    original = list(problem.families)
    fams = [f for f in original if f.group not in SKIP_GROUPS]
    all_groups = list(dict.fromkeys(f.group for f in fams if len(f)))
    groups = list(groups) if groups is not None else all_groups
    unknown = [g for g in groups if g not in all_groups]
    if unknown:
        raise InputError(f"variance components: unknown groups {unknown}; the problem has {all_groups}")
    variance = {g: 1.0 for g in groups}

    def scaled():
        return [(_Scaled(f, variance[f.group]) if f.group in variance else f) for f in original]

    history = []
    converged = False
    work = problem.copy()  # solved with re-scaled families; the problem's own families stay as they are
    for it in range(1, max_iterations + 1):
        work.set_families(scaled())
        result = solve(work, settings)
        st = observation_statistics(result, dense_limit=dense_limit)
        wres = {g: 0.0 for g in groups}
        red = {g: 0.0 for g in groups}
        nrow = {g: 0 for g in groups}
        for r in result.residuals:
            if r.group in wres:
                wres[r.group] += float(np.sum(r.weights[:, None] * r.whitened**2))
        for g in groups:
            sel = np.array([x == g for x in st.group])
            red[g] = float(np.sum(st.redundancy[sel]))
            nrow[g] = int(np.sum(sel))
        update = {}
        for g in groups:
            if red[g] <= 1e-9:
                raise InputError(f"variance components: group {g!r} has no redundancy")
            update[g] = wres[g] / red[g]
            variance[g] *= update[g]
        history.append(dict(variance))
        if all(abs(u - 1.0) < tol for u in update.values()):
            converged = True
            break
    # one last solve with the final weights so the returned result is consistent
    work.set_families(scaled())
    result = solve(work, settings)
    problem.full[:] = work.full  # the problem ends at the final solution
    if keep_scaled:
        problem.set_families(scaled())
    return VarianceComponents(variance, red, nrow, len(history), converged, history, result)


# ----- robust re-weighting --------------------------------------------------------------------------
@dataclass
class RobustAdjustment:
    """A robust (IRLS) solution as the alternative to testing: ``result``, per observation its final
    ``weights`` (concatenated over the robustified families, one per observation) with ``labels``;
    ``downweighted`` the observations with weight below :data:`theograph.robust.DOWNWEIGHTED`, smallest
    first; ``groups`` per group the scale used and the count down-weighted (``result.robust``), with
    ``warnings`` where more than a tenth of a group was."""

    result: object
    labels: list
    weights: np.ndarray
    family: list

    @property
    def downweighted(self) -> np.ndarray:
        from theograph.robust import DOWNWEIGHTED

        idx = np.flatnonzero(self.weights < DOWNWEIGHTED)
        return idx[np.argsort(self.weights[idx])]

    @property
    def groups(self) -> tuple:
        return self.result.robust

    @property
    def warnings(self) -> list[str]:
        return [g.warning for g in self.groups if g.warning]


def robust_adjustment(problem, kernel: str = "huber", k: float | None = None, groups=None, settings=None,
                      keep: bool = False, scaling: str = "estimated") -> RobustAdjustment:
    """Solve with a robust kernel (:func:`theograph.robust.kernel`) on the families of ``groups`` (default:
    all except priors and datum).  The solver converges by least squares first, then re-weights.
    ``scaling``: 'estimated' (the residual scale per group from the data, re-estimated while iterating) or
    'a-priori' (the threshold ``k`` in a-priori sigmas).  ``keep``: leave the kernels on the families
    (otherwise the previous ones are restored)."""
    from theograph.robust import kernel as make_kernel
    from theograph.solver import SolverSettings, solve

    kern = make_kernel(kernel, k, scaling)
    fams = [f for f in problem.families if f.group not in SKIP_GROUPS and not f.is_prior
            and (groups is None or f.group in groups)]
    if not fams:
        raise InputError(f"robust adjustment: no observation families in groups {groups!r}")
    before = [(f, f.robust) for f in fams]
    try:
        for f in fams:
            f.robust = kern
        res = solve(problem, settings or SolverSettings())
    finally:
        if not keep:
            for f, r in before:
                f.robust = r
    names = {f.name for f in fams}
    labels, weights, family = [], [], []
    for r in res.residuals:
        if r.name in names:
            labels += list(r.labels)
            weights.append(r.weights)
            family += [r.name] * len(r.weights)
    return RobustAdjustment(res, labels, np.concatenate(weights), family)
