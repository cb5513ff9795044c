"""One check for every factor family: its protocol, and its Jacobians against central differences.

:func:`check_family` moves the problem's estimated parameters away from their current values (so that
residuals are not small and a whitening that depends on the state matters), holds the family's whitening
there (:meth:`~theograph.factors.base.FactorFamily.reweight`), and compares the family's analytic Jacobian
of its whitened residual, column by column, with central differences of that same residual.  It also
checks the protocol (shapes of residuals, raw residuals and whitening, labels per observation and per
row) and that a family which does not declare itself ``reweighted`` has a whitening that does not depend on
the state.  Use it for a new family (docs/extending.md)::

    report = check_family(family, problem)
    report.assert_ok()

:func:`central_differences` and :func:`batched_central_differences` are the same differences for model
functions (the instrument model, the documents' own residuals).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from theograph.factors.base import FactorFamily

# typical size of a perturbation per internal unit: large enough to leave the solution, small enough to
# stay in the model's domain
PERTURBATION = {"rad": 2e-3, "m": 0.02, "px": 2.0, "1": 2e-3, "": 2e-3}


@dataclass
class JacobianCheck:
    """What :func:`check_family` found: ``errors`` (label, relative error) per estimated parameter the
    family's residual depends on, worst first; ``problems`` protocol violations in words."""

    family: str
    errors: list[tuple[str, float]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    rtol: float = 1e-5
    columns: int = 0

    @property
    def worst(self) -> tuple[str, float]:
        return self.errors[0] if self.errors else ("", 0.0)

    @property
    def ok(self) -> bool:
        return not self.problems and self.worst[1] <= self.rtol and self.columns > 0

    def text(self) -> str:
        lines = [f"{self.family}: {self.columns} Jacobian column(s) checked, worst {self.worst[0]} "
                 f"{self.worst[1]:.2g} (tolerance {self.rtol:g})"]
        if self.columns == 0:
            lines.append("  no estimated parameter enters the family: nothing was checked")
        lines += [f"  {p}" for p in self.problems]
        return "\n".join(lines)

    def assert_ok(self) -> None:
        if not self.ok:
            raise AssertionError(self.text())


def central_differences(fun, x, step=1e-6) -> np.ndarray:
    """Jacobian of ``fun`` at ``x`` (n,) by central differences: (*shape of fun(x), n); ``step`` a scalar
    (relative to max(1, |x_j|)) or absolute steps (n,)."""
    x = np.asarray(x, float)
    steps = (np.asarray(step, float) if np.ndim(step) else step * np.maximum(1.0, np.abs(x)))
    cols = []
    for j in range(x.size):
        xp, xm = x.copy(), x.copy()
        xp[j] += steps[j]
        xm[j] -= steps[j]
        cols.append((np.asarray(fun(xp)) - np.asarray(fun(xm))) / (2 * steps[j]))
    return np.stack(cols, axis=-1)


def batched_central_differences(fun, x, step: float = 1e-6) -> np.ndarray:
    """Per-row Jacobians (N, *row shape of fun, k) of a function of N independent rows ``x`` (N, k) by
    central differences with the absolute ``step``: column j of every row is moved at once."""
    x = np.asarray(x, float)
    cols = []
    for j in range(x.shape[1]):
        xp, xm = x.copy(), x.copy()
        xp[:, j] += step
        xm[:, j] -= step
        cols.append((np.asarray(fun(xp)) - np.asarray(fun(xm))) / (2 * step))
    return np.stack(cols, axis=-1)


def _perturb(problem, rng, scale: float) -> None:
    st = problem.structure
    units = []
    for k in np.flatnonzero(st.dims > 0):
        units += st.estimated_labels([k])[1]
    step = np.array([PERTURBATION.get(u, 2e-3) for u in units]) * scale
    problem.set_estimate(problem.get_estimate() + rng.normal(0.0, 1.0, step.size) * step)


def _analytic(problem, lin) -> np.ndarray:
    """The whitened residual's Jacobian (M * m, n_estimated) assembled from the family's slots."""
    st = problem.structure
    M, m = lin.residual.shape
    J = np.zeros((M * m, st.n_estimated))
    for idx, Js in lin.slots:
        if Js is None:
            continue
        idx = np.asarray(idx)
        for i in np.flatnonzero(idx >= 0):
            v = problem.variables[int(idx[i])]
            if v.dim == 0:
                continue
            cols = st.components([v.index])
            J[i * m:(i + 1) * m, cols] += Js[i][:, v.mask]
    return J


def check_family(family: FactorFamily, problem, *, seed: int = 0, scale: float = 1.0, step: float = 1e-6,
                 rtol: float = 1e-5) -> JacobianCheck:
    """Check ``family`` (added to ``problem`` or not) at a perturbed state of ``problem``.

    ``scale`` multiplies the perturbation (:data:`PERTURBATION` per unit); ``step`` is the central
    difference's relative step (also tried 100 times larger); ``rtol`` the tolerance on each column's error relative to the largest
    entry of that column (or of the whole Jacobian, where the column is tiny).  The problem is left at its
    values on return."""
    report = JacobianCheck(getattr(family, "name", type(family).__name__), rtol=rtol)
    x_saved = problem.get_estimate()
    try:
        _perturb(problem, np.random.default_rng(seed), scale)
        family.reweight(problem)
        lin = family.evaluate(problem, jacobians=True)
        _protocol(family, problem, lin, report)
        if report.problems:
            return report
        J = _analytic(problem, lin)
        x0 = problem.get_estimate()
        st = problem.structure
        labels = []
        for k in np.flatnonzero(st.dims > 0):
            labels += st.estimated_labels([k])[0]
        # two steps: the truncation error of the larger and the rounding error of the smaller are not both
        # large for a right Jacobian, while a wrong one is off at both
        nums = [_central_differences(family, problem, x0, step * f) for f in (1.0, 100.0)]
        num = nums[0]
        depends = np.flatnonzero(np.any(J != 0, axis=0) | np.any(np.abs(num) > 1e-9 * max(np.abs(num).max(), 1e-300),
                                                                   axis=0))
        overall = max(float(np.abs(J).max(initial=0.0)), float(np.abs(num).max(initial=0.0)), 1e-300)
        for c in depends:
            ref = max(float(np.abs(num[:, c]).max()), float(np.abs(J[:, c]).max()), 1e-6 * overall)
            err = min(float(np.abs(J[:, c] - n[:, c]).max()) for n in nums)
            report.errors.append((labels[c], err / ref))
        report.errors.sort(key=lambda e: -e[1])
        report.columns = int(depends.size)
        _state_dependence(family, problem, report)
    finally:
        problem.set_estimate(x_saved)
        family.reweight(problem)
    return report


def _central_differences(family, problem, x0: np.ndarray, step: float) -> np.ndarray:
    """Central differences (M * m, n_estimated) of the family's whitened residual at ``x0``."""
    cols = []
    for c in range(x0.size):
        h = step * max(1.0, abs(x0[c]))
        xp, xm = x0.copy(), x0.copy()
        xp[c] += h
        xm[c] -= h
        problem.set_estimate(xp)
        rp = family.evaluate(problem, jacobians=False).residual.reshape(-1)
        problem.set_estimate(xm)
        rm = family.evaluate(problem, jacobians=False).residual.reshape(-1)
        cols.append((rp - rm) / (2 * h))
    problem.set_estimate(x0)
    return np.stack(cols, axis=1) if cols else np.zeros((0, 0))


def _protocol(family, problem, lin, report: JacobianCheck) -> None:
    M, m = len(family), family.dim
    if lin.residual.shape != (M, m):
        report.problems.append(f"residual has shape {lin.residual.shape}, expected ({M}, {m})")
        return
    if lin.raw.shape != (M, m):
        report.problems.append(f"raw residual has shape {lin.raw.shape}, expected ({M}, {m})")
        return
    W = np.asarray(family.whitening(problem), float)
    if W.shape != (M, m, m):
        report.problems.append(f"whitening has shape {W.shape}, expected ({M}, {m}, {m})")
    elif not np.allclose(np.einsum("nij,nj->ni", W, lin.raw), lin.residual, rtol=1e-9,
                         atol=1e-12 * max(1.0, float(np.abs(lin.residual).max(initial=0.0)))):
        report.problems.append("whitening @ raw residual is not the whitened residual")
    for what, got, want in (("labels()", len(family.labels()), M), ("row_labels()", len(family.row_labels()), M * m),
                            ("row_units()", len(family.row_units()), M * m), ("components", len(family.components), m)):
        if got != want:
            report.problems.append(f"{what} has {got} entries, expected {want}")
    for idx, Js in lin.slots:
        idx = np.asarray(idx)
        if idx.shape != (M,):
            report.problems.append(f"a slot's variables have shape {idx.shape}, expected ({M},)")
        elif Js is not None:
            sizes = {problem.variables[int(k)].size for k in idx[idx >= 0]}
            if Js.shape[:2] != (M, m) or (sizes and sizes != {Js.shape[2]}):
                report.problems.append(f"a slot's Jacobian has shape {Js.shape}, expected ({M}, {m}, P) with P "
                                       f"the size of its variables {sorted(sizes)}")


def _state_dependence(family, problem, report: JacobianCheck) -> None:
    """A family that does not declare itself reweighted must have a whitening independent of the state;
    a reweighted one must hold its whitening until reweighted, and reweighting must recompute it."""
    W0 = np.array(family.whitening(problem), float)
    x0 = problem.get_estimate()
    try:
        _perturb(problem, np.random.default_rng(1), 1.0)
        if not family.reweighted:
            family.reweight(problem)
            if not np.allclose(family.whitening(problem), W0, rtol=1e-12, atol=0.0):
                report.problems.append("the whitening depends on the state, but the family is not 'reweighted'")
            return
        if not np.array_equal(family.whitening(problem), W0):
            report.problems.append("a reweighted family's whitening changed without a reweight()")
        family.reweight(problem)
        if not np.allclose(family.whitening(problem), family.whitening_at(problem), rtol=1e-12, atol=0.0):
            report.problems.append("reweight() does not hold the whitening at the current values")
    finally:
        problem.set_estimate(x0)
