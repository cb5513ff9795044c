"""Levenberg-Marquardt / Gauss-Newton over a :class:`~theograph.graph.Problem`, with covariance.

The loop runs in Python; each iteration evaluates every factor family once (batched numpy) into one
:class:`~theograph.graph.LinearSystem` with Marquardt damping ``lambda * diag(J^T J)``.  Where every
observation touches at most one point, the points are eliminated in numpy and the instrument parameters
solved densely (:mod:`theograph.schur`), and the covariances come from that elimination at the solution;
otherwise GTSAM orders and solves the emitted linear factor graph, and its multifrontal elimination of the
undamped system (ordering points -> readings -> stations -> cameras) gives the covariances.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from theograph.blas import single_threaded
from theograph.errors import ConvergenceError, GeometryError, IndeterminateError, InputError, ObservabilityError
from theograph.factors.priors import ParameterPriors
from theograph.graph import Problem
from theograph.observability import analyse_with_priors
from theograph.result import Covariances, FamilyResiduals, IterationRecord, Result, expand_held
from theograph.robust import SCALE_TOLERANCE, rescale, reset_scales, robust_groups


@dataclass
class SolverSettings:
    """How to solve.  ``on_deficiency``: 'raise' an :class:`ObservabilityError` when the data cannot
    determine something, or 'report' it, hold the undetermined directions at their initial values and mark
    those parameters undetermined (NaN sigma).  ``covariance``: 'all', 'parameters' (no points) or 'none'."""

    method: str = "lm"
    max_iterations: int = 100
    relative_tolerance: float = 1e-10
    absolute_tolerance: float = 1e-12
    # The first least-squares step is undamped (Gauss-Newton); damping starts at lambda_initial only once a
    # step fails.  Damping is relative to diag(J^T J) of the Jacobi-scaled system, where even 1e-5 visibly holds back
    # weakly determined directions (a datum defined only by 5 cm point priors took 4 iterations, not 3).
    gauss_newton_first: bool = True
    lambda_initial: float = 1e-5
    lambda_gauss_newton: float = 1e-9  # below this, try the undamped (Gauss-Newton) step first
    lambda_max: float = 1e12
    on_deficiency: str = "raise"
    check_observability: bool = True
    covariance: str = "all"
    progress: Callable[[str], None] | None = None

    def __post_init__(self):
        if self.method not in ("lm", "gn"):
            raise InputError(f"solver method must be 'lm' or 'gn', got {self.method!r}")
        if self.on_deficiency not in ("raise", "report"):
            raise InputError(f"on_deficiency must be 'raise' or 'report', got {self.on_deficiency!r}")
        if self.covariance not in ("all", "parameters", "none"):
            raise InputError(f"covariance must be 'all', 'parameters' or 'none', got {self.covariance!r}")


def _hold_undetermined(problem: Problem, findings) -> list[tuple]:
    """Hold one parameter of every undetermined combination at its start value (a minimal constraint).

    The held parameter is the one that moves most along the undetermined direction; fixing it removes
    that direction exactly (also where the degeneracy is curved, which a linear constraint would not).
    Returns what was changed, for :func:`_release`."""
    changed = []
    for f in findings:
        if f.kind == "point":
            var = problem.by_name[f.parameters[0]]
            changed.append((var, var.mask.copy()))
            var.mask[:] = False
            continue
        pivot = f.parameters[int(np.argmax(np.abs(f.coefficients)))]
        name, _, _ = pivot.rpartition(".")
        var = problem.by_name[name]
        changed.append((var, var.mask.copy()))
        var.mask[var.labels.index(pivot)] = False
    problem.invalidate()
    return changed


def _release(problem: Problem, changed) -> None:
    for var, mask in reversed(changed):
        var.mask[:] = mask
    problem.invalidate()


CONVERGED_PREDICTED = "the Gauss-Newton step predicts a decrease of the cost below a tenth of the tolerance"


def _log(settings: SolverSettings, msg: str):
    if settings.progress is not None:
        settings.progress(msg)


def _n_rows(evaluated, problem: Problem) -> int:
    return int(sum(lin.residual.size for _, lin, _ in evaluated)) + problem.gtsam_rows


def _tolerance(settings: SolverSettings, cost: float) -> float:
    """The decrease of the cost below which the iterations stop."""
    return settings.relative_tolerance * cost + settings.absolute_tolerance


def _levenberg_marquardt(problem: Problem, settings: SolverSettings, evaluated, robust: bool,
                         records: list[IterationRecord], system=None, cost: float | None = None):
    """Iterate from the current estimate; returns (converged, reason, cost, evaluated at the solution,
    whether that evaluation has Jacobians) and appends to ``records``.  Trial points are evaluated with
    Jacobians (most steps are accepted, and an accepted step's evaluation is then the next linearisation).
    Where the linear model predicts a decrease too small to go on, an undamped least-squares step is not
    taken (the current point is the solution); any other such step is evaluated without Jacobians and is
    the last, if the cost confirms the prediction.  In the robust phase the kernels' scales are estimated
    from the residuals at the start and after every accepted step; it ends only once they have settled.
    ``cost``: the least-squares cost of ``evaluated``, where the caller has it."""
    n_unknowns = problem.structure.n_estimated
    if robust:
        evaluated, _ = rescale(evaluated, _n_rows(evaluated, problem), n_unknowns)
    if robust or cost is None:
        cost = problem.cost(evaluated, robust=robust)
    # Redescending kernels (Tukey) can take a large undamped step to a state that rejects most observations
    # at a lower cost: the robust phase starts damped, next to the least-squares solution.
    gn_first = settings.gauss_newton_first and not robust
    lam = settings.lambda_initial if settings.method == "lm" and not gn_first else 0.0
    x = problem.get_estimate()
    linearised = True
    it0 = len(records)
    for it in range(it0 + 1, it0 + settings.max_iterations + 1):
        ti = time.perf_counter()
        if system is None:
            system = problem.linear_system(evaluated)
        diag = system.diag
        while True:
            lam_step = lam if lam > settings.lambda_gauss_newton else 0.0
            try:
                delta = system.solve(lam_step)
            except IndeterminateError:
                # damping makes an indeterminate (or nearly so) system solvable; at its maximum it is not
                if settings.method == "gn" or lam >= settings.lambda_max:
                    raise
                lam = max(lam * 10.0, settings.lambda_initial)
                continue
            predicted = system.predicted_decrease(delta, lam_step)
            last = predicted is not None and predicted < 0.1 * _tolerance(settings, cost)
            if last and lam_step == 0.0 and not robust and predicted >= 0.0:
                # The undamped step's predicted decrease (half the squared Newton decrement) is what the
                # quadratic model has left to gain: below the tolerance the current point is the solution,
                # and its evaluation, with Jacobians, is the one the statistics need.  (A negative
                # prediction is numerical trouble: that step is tried and checked like any other.)
                return True, CONVERGED_PREDICTED, cost, evaluated, True
            x_new = x + delta
            problem.set_estimate(x_new)
            try:
                trial = problem.evaluate(jacobians=not last, robust=robust)
                new_cost = problem.cost(trial, robust=robust)
            except GeometryError:
                trial, new_cost = None, np.inf
            if not np.isfinite(new_cost) and settings.method == "gn":
                problem.set_estimate(x)
                raise ConvergenceError(f"Gauss-Newton step made the cost non-finite at iteration {it}")
            accepted = new_cost <= cost or settings.method == "gn"
            step = float(np.sqrt(np.sum(diag * delta**2)))  # the step's size in whitened-residual units
            records.append(IterationRecord(it, float(min(new_cost, cost) if accepted else cost), lam, step,
                                           bool(accepted), time.perf_counter() - ti,
                                           "robust" if robust else "least-squares"))
            if accepted:
                decrease = cost - new_cost
                if last and decrease > _tolerance(settings, new_cost):
                    trial = problem.evaluate(jacobians=True, robust=robust)  # the model was wrong: go on
                    last = False
                x, cost, evaluated = x_new, new_cost, trial
                if any(f.reweighted for f in problem.families):
                    # the new point's own observation weights (iteratively reweighted least squares)
                    evaluated = problem.reweight(evaluated, robust)
                    cost = problem.cost(evaluated, robust=robust)
                linearised = not last
                if robust:
                    evaluated, moved = rescale(evaluated, _n_rows(evaluated, problem), n_unknowns)
                    if moved > SCALE_TOLERANCE:
                        decrease = np.inf  # the cost itself changed with the scale: not the end yet
                        if last:
                            evaluated = problem.evaluate(jacobians=True, robust=True)
                            linearised = True
                    cost = problem.cost(evaluated, robust=robust)
                system = None
                lam = lam * 0.1 if lam > 0 else 0.0
                if settings.progress is not None:
                    _log(settings, f"iteration {it}: cost {cost:.9g}, lambda {lam:.2g}")
                break
            problem.set_estimate(x)
            lam = max(lam * 10.0, settings.lambda_initial)
            if lam > settings.lambda_max:
                return True, "no further decrease possible (damping at its maximum)", cost, evaluated, linearised
        if decrease <= _tolerance(settings, cost):
            return True, "relative decrease of the cost below tolerance", cost, evaluated, linearised
    return False, "maximum number of iterations reached", cost, evaluated, linearised


def _with_parameter_priors(problem: Problem) -> None:
    """The family of the parameters' priors (by name, from their states) is part of every solve."""
    if not any(isinstance(f, ParameterPriors) for f in problem.families):
        problem.add_family(ParameterPriors())


def prepare(problem: Problem) -> None:
    """Build now what the first solve would otherwise build: the families' variable indices and
    observation labels, the problem's structure, and where the points are eliminated in numpy their block
    layout (:mod:`theograph.schur`), else the GTSAM factors of its linear system, which every later
    linearisation refills.  Its evaluation of the families is kept as the next solve's first, if the values,
    structure and families are still the same then (:meth:`Problem.prepared_evaluation`).
    Optional; a benchmark calls it to time the solve alone, as a GTSAM
    optimizer is timed on a graph that is already built."""
    _with_parameter_priors(problem)
    evaluated = problem.evaluate(jacobians=True, robust=False)
    from theograph.bordered import without_border

    # the question the solve's linear system asks (graph.LinearSystem): on the rows beside the border
    if problem.structure.point_blocks(without_border(problem, evaluated)) is None:  # else eliminated in numpy
        problem.linear_system(evaluated).emitted(0.0)
    for f in problem.families:
        f.labels()  # made once per family
    problem.keep_prepared(evaluated)  # the solve's first evaluation, if nothing changes until then


def solve(problem: Problem, settings: SolverSettings | None = None) -> Result:
    """Adjust ``problem`` in place and return the result with statistics and covariances.  A numerical
    breakdown of the linear algebra (numpy's LinAlgError in the observability analysis, the covariances or
    the statistics, on numerically extreme sigmas or coordinates) is a :class:`ConvergenceError` in words."""
    # BLAS on one thread for the whole solve: its dense products are small or thin (theograph.blas), and one
    # setting for the solve replaces several per iteration
    with numerically(), single_threaded():
        return _solve(problem, settings)


@contextlib.contextmanager
def numerically():
    """numpy's LinAlgError inside (a singular or non-finite matrix from numerically extreme input) as a
    :class:`ConvergenceError` that says what to look for."""
    try:
        yield
    except np.linalg.LinAlgError as exc:
        raise ConvergenceError(
            f"the adjustment broke down numerically ({exc}): its normal equations cannot be factorised in "
            "double precision; look for sigmas, coordinates or parameter values of extreme magnitude (the "
            "input checks refuse those outside theograph.files.ranges) or data that do not determine the "
            "unknowns") from None


def _solve(problem: Problem, settings: SolverSettings | None) -> Result:
    settings = settings or SolverSettings()
    t0 = time.perf_counter()
    _with_parameter_priors(problem)
    st = problem.structure
    if st.n_estimated == 0:
        raise InputError("nothing to estimate: every parameter is fixed")
    problem.reweight()  # observation weights that depend on the state: at the starting values
    reset_scales(problem)  # the robust scales are this solve's own estimates
    evaluated = problem.prepared_evaluation()  # prepare's, if made at these values
    if evaluated is None:
        evaluated = problem.evaluate(jacobians=True, robust=False)
    n_rows = _n_rows(evaluated, problem)
    if n_rows < st.n_estimated:
        raise InputError(f"too few observations: {n_rows} residual rows for {st.n_estimated} unknowns")
    report = None
    undetermined: set[str] = set()
    held = []
    system = None
    if settings.check_observability:
        system = problem.linear_system(evaluated)
        report = analyse_with_priors(problem, evaluated, system)
        if not report.ok:
            if settings.on_deficiency == "raise":
                raise ObservabilityError("The data cannot determine every parameter:\n" + report.text(), report)
            undetermined = report.undetermined_parameters()
            bad = [f for f in report.findings if f.kind in ("unobserved", "undetermined", "point")]
            held = _hold_undetermined(problem, bad)
            st = problem.structure
            evaluated = system = None  # the structure changed
            _log(settings, "held undetermined directions fixed:\n" + report.text())
    records: list[IterationRecord] = []
    robust = any(f.robust is not None for f in problem.families)
    if evaluated is None:
        evaluated = problem.evaluate(jacobians=True, robust=False)
    cost_initial = (problem.cost(problem.evaluate(jacobians=False, robust=True), robust=True) if robust
                    else problem.cost(evaluated, robust=False))
    # Robust kernels need residuals near their final size: converge by least squares first.
    phases = [False, True] if robust else [False]
    for use_robust in phases:
        if use_robust:
            evaluated = problem.evaluate(jacobians=True, robust=True)
            system = None
        converged, reason, cost, evaluated, linearised = _levenberg_marquardt(
            problem, settings, evaluated, use_robust, records, system, None if robust else cost_initial)
    if not np.isfinite(cost):
        raise ConvergenceError("the cost is not finite at the solution")
    if not linearised and settings.covariance != "none":
        evaluated = problem.evaluate(jacobians=True, robust=phases[-1])
    system = None
    if report is not None and not held and settings.covariance != "none":
        # The analysis at the starting values decided whether to solve; the one at the solution is what the
        # covariances rest on (a direction may be weaker there, or a start near a singular pose misleading).
        system = problem.linear_system(evaluated)
        report = analyse_with_priors(problem, evaluated, system)
    residuals = []
    for f, lin, w in evaluated:
        if isinstance(f, ParameterPriors) and not len(f):
            continue
        residuals.append(FamilyResiduals(f.name, f.group, f.unit, f.labels(), lin.raw, lin.residual, w,
                                         f.angular_arcsec(problem, lin.raw), f.kind, tuple(f.components),
                                         f.row_units() if f.unit == "internal" else None))
    n_rows = _n_rows(evaluated, problem)
    covariances, marginals = None, {}
    if settings.covariance != "none":
        _log(settings, "computing covariances")
        covariances, marginals = marginal_covariances(problem, evaluated, settings.covariance, undetermined, system)
    if held:
        # The held parameters stay at their start values; their covariance rows are NaN (undetermined).
        held_masks = {var.key: var.mask.copy() for var, _ in held}
        _release(problem, held)
        final = {k: (m, problem.variables[k].mask.copy()) for k, m in held_masks.items()}
        marginals = {name: expand_held(final[problem[name].key][1], final[problem[name].key][0], c)
                     if problem[name].key in final else c for name, c in marginals.items()}
        if covariances is not None:
            covariances = covariances.with_held(final)
    snapshot = problem.snapshot()
    if (linearised or settings.covariance != "none") and not (held or robust or
                                                               any(f.reweighted for f in problem.families)):
        # the final linearisation is the snapshot's (weights that depend on neither the state nor the
        # residuals): its statistics and covariance correction need not evaluate it again
        snapshot.keep_evaluation(evaluated, True, False)
    if covariances is not None:
        covariances = covariances.with_held(covariances.held, snapshot)
    return Result(snapshot, converged, reason, tuple(records), cost_initial, cost, n_rows, st.n_estimated,
                  report, tuple(residuals), marginals, covariances, frozenset(undetermined),
                  time.perf_counter() - t0, robust=robust_groups(evaluated, n_rows, st.n_estimated))


def marginal_covariances(problem: Problem, evaluated=None, which: str = "all", undetermined=frozenset(),
                         system=None):
    """Marginal covariances (a-priori, internal units^2) of every estimated variable at the current values.

    Returns ``(covariances, {variable name: (d, d) covariance})`` where ``covariances`` (a
    :class:`~theograph.result.Covariances`) answers joint queries; ``which='parameters'`` skips points.
    Parameters in ``undetermined`` get NaN rows and columns.  ``system``: the linear system of ``evaluated``
    where the caller has it.
    """
    evaluated = evaluated if evaluated is not None else problem.evaluate(jacobians=True)
    cov = Covariances.from_system(problem, system if system is not None else problem.linear_system(evaluated))
    out = {}
    wanted = [v for v in problem.variables if v.dim and not (which == "parameters" and v.kind == "point")]
    for v, c in zip(wanted, cov.marginals([v.key for v in wanted])):
        if undetermined:
            bad = [i for i, lab in enumerate(v.estimated_labels()) if lab in undetermined]
            if bad:
                c = c.copy()
                c[bad, :] = np.nan
                c[:, bad] = np.nan
        out[v.name] = c
    return cov, out
