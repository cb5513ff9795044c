"""Levenberg-Marquardt / Gauss-Newton over a :class:`~theograph.graph.Problem`, with covariance.

The loop runs in Python; each iteration evaluates every factor family once (batched numpy), emits one GTSAM
linear factor graph, adds Marquardt damping ``lambda * diag(J^T J)`` as prior factors per variable, and lets
GTSAM order and solve it.  Covariances come from GTSAM's multifrontal elimination of the undamped system at
the solution, with the explicit ordering points -> readings -> stations -> cameras.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gtsam
import numpy as np

from theograph.errors import ConvergenceError, GeometryError, InputError, ObservabilityError
from theograph.factors.priors import ParameterPriors
from theograph.graph import Problem
from theograph.observability import ObservabilityReport, analyse_with_priors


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


@dataclass
class IterationRecord:
    iteration: int
    cost: float
    lambda_: float
    step_norm: float
    accepted: bool
    seconds: float
    phase: str = "least-squares"  # or 'robust': robust kernels switched on after least squares converged


@dataclass
class FamilyResiduals:
    """Residuals of one factor family at the solution: ``raw`` (M, m) in ``unit``, ``whitened`` (M, m),
    robust ``weights`` (M,)."""

    name: str
    group: str
    unit: str
    labels: list[str]
    raw: np.ndarray
    whitened: np.ndarray
    weights: np.ndarray
    angular_arcsec: np.ndarray | None = None  # image families: atan(residual / focal length), eq (33) of doc 000


@dataclass
class SolveResult:
    problem: Problem
    converged: bool
    reason: str
    iterations: list[IterationRecord]
    cost_initial: float
    cost: float
    n_rows: int
    n_parameters: int
    observability: ObservabilityReport | None
    residuals: list[FamilyResiduals]
    marginals: dict[str, np.ndarray] = field(default_factory=dict)
    undetermined: set[str] = field(default_factory=set)
    seconds: float = 0.0
    bayes_tree: object = None

    @property
    def dof(self) -> int:
        return self.n_rows - self.n_parameters

    @property
    def variance_factor(self) -> float:
        """A-posteriori variance factor sigma0^2 = v^T P v / dof (1 when the a-priori sigmas are right)."""
        if self.dof <= 0:
            return float("nan")
        vpv = sum(float(np.sum(r.weights[:, None] * r.whitened**2)) for r in self.residuals)
        return vpv / self.dof

    @property
    def sigma0(self) -> float:
        return float(np.sqrt(self.variance_factor))

    def estimate(self, label: str) -> float:
        var, i = self._locate(label)
        return float(self.problem.value(var)[i])

    @property
    def estimates(self) -> dict[str, float]:
        return {lab: float(self.problem.value(v)[i]) for v in self.problem.variables
                for i, lab in enumerate(v.labels)}

    def _locate(self, label: str):
        name, _, comp = label.rpartition(".")
        var = self.problem.by_name.get(name)
        if var is None or label not in var.labels:
            raise InputError(f"no parameter {label!r}")
        return var, var.labels.index(label)

    def covariance(self, name: str, scaled: bool = False) -> tuple[tuple[str, ...], np.ndarray]:
        """Marginal covariance of the estimated components of variable ``name`` (internal units^2);
        ``scaled`` multiplies by the a-posteriori variance factor."""
        var = self.problem[name]
        if name not in self.marginals:
            raise InputError(f"no covariance computed for {name!r} (settings.covariance?)")
        c = self.marginals[name] * (self.variance_factor if scaled else 1.0)
        return var.estimated_labels(), c

    def sigma(self, label: str, scaled: bool = False) -> float:
        """Standard deviation of one parameter (internal units); NaN if undetermined, 0 if fixed."""
        var, i = self._locate(label)
        if label in self.undetermined:
            return float("nan")
        if not var.mask[i]:
            return 0.0
        labels, c = self.covariance(var.name, scaled)
        j = labels.index(label)
        return float(np.sqrt(c[j, j]))

    def correlation(self, name: str) -> tuple[tuple[str, ...], np.ndarray]:
        labels, c = self.covariance(name)
        s = np.sqrt(np.diag(c))
        with np.errstate(invalid="ignore", divide="ignore"):
            return labels, c / s[:, None] / s[None, :]

    def joint_covariance(self, names: list[str], scaled: bool = False) -> tuple[list[str], np.ndarray]:
        """Joint marginal covariance of several variables (labels, (n, n))."""
        if self.bayes_tree is None:
            raise InputError("no covariance was computed (settings.covariance='none')")
        keys = []
        labels = []
        for n in names:
            v = self.problem[n]
            if v.dim:
                keys.append(v.key)
                labels += list(v.estimated_labels())
        c = self.bayes_tree.joint(keys)
        return labels, c * (self.variance_factor if scaled else 1.0)

    def family(self, name: str) -> FamilyResiduals:
        for r in self.residuals:
            if r.name == name:
                return r
        raise InputError(f"no factor family {name!r}; have {[r.name for r in self.residuals]}")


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
    problem._structure = None
    return changed


def _expand_held(var, cov: np.ndarray, held_mask: np.ndarray | None, fill: float = np.nan) -> np.ndarray:
    """A covariance computed while some components of ``var`` were held (``held_mask`` marks the ones
    that were estimated then), expanded to all its estimated components; held rows/columns get ``fill``
    (NaN: undetermined; 0: the covariance under the minimal constraint, in which they are fixed)."""
    if held_mask is None:
        return cov
    solve_labels = [lab for lab, m in zip(var.labels, held_mask) if m]
    labels = var.estimated_labels()
    pos = [labels.index(lab) for lab in solve_labels]
    out = np.full((len(labels), len(labels)), fill)
    out[np.ix_(pos, pos)] = cov
    return out


def _release(problem: Problem, changed) -> None:
    for var, mask in reversed(changed):
        var.mask[:] = mask
    problem._structure = None


CONVERGED_PREDICTED = "the Gauss-Newton step predicts a decrease of the cost below a tenth of the tolerance"


def _log(settings: SolverSettings, msg: str):
    if settings.progress is not None:
        settings.progress(msg)


def _n_rows(evaluated) -> int:
    return int(sum(lin.residual.size for _, lin, _ in evaluated))


def _tolerance(settings: SolverSettings, cost: float) -> float:
    """The decrease of the cost below which the iterations stop."""
    return settings.relative_tolerance * cost + settings.absolute_tolerance


def _levenberg_marquardt(problem: Problem, settings: SolverSettings, evaluated, robust: bool,
                         records: list[IterationRecord], system=None):
    """Iterate from the current estimate; returns (converged, reason, cost, evaluated at the solution,
    whether that evaluation has Jacobians) and appends to ``records``.  Trial points are evaluated with
    Jacobians (most steps are accepted, and an accepted step's evaluation is then the next linearisation).
    Where the linear model predicts a decrease too small to go on, an undamped least-squares step is not
    taken (the current point is the solution); any other such step is evaluated without Jacobians and is
    the last, if the cost confirms the prediction."""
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
            except RuntimeError as exc:
                if settings.method == "gn" or lam >= settings.lambda_max:
                    raise ConvergenceError(f"the linear system could not be solved: {exc}") from None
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
                linearised = not last
                system = None
                lam = lam * 0.1 if lam > 0 else 0.0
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
    observation labels, the problem's structure, and the GTSAM factors of its linear system, which every
    later linearisation refills.  Optional; a benchmark calls it to time the solve alone, as a GTSAM
    optimizer is timed on a graph that is already built."""
    _with_parameter_priors(problem)
    problem.linear_system(problem.evaluate(jacobians=True, robust=False)).emitted(0.0)
    for f in problem.families:
        f.labels()  # made once per family


def solve(problem: Problem, settings: SolverSettings | None = None) -> SolveResult:
    """Adjust ``problem`` in place and return the result with statistics and covariances."""
    settings = settings or SolverSettings()
    t0 = time.perf_counter()
    _with_parameter_priors(problem)
    st = problem.structure
    if st.n_estimated == 0:
        raise InputError("nothing to estimate: every parameter is fixed")
    evaluated = problem.evaluate(jacobians=True, robust=False)
    n_rows = _n_rows(evaluated)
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
        converged, reason, cost, evaluated, linearised = _levenberg_marquardt(problem, settings, evaluated,
                                                                              use_robust, records, system)
    if not np.isfinite(cost):
        raise ConvergenceError("the cost is not finite at the solution")
    if not linearised and settings.covariance != "none":
        evaluated = problem.evaluate(jacobians=True, robust=phases[-1])
    residuals = []
    for f, lin, w in evaluated:
        if isinstance(f, ParameterPriors) and not len(f):
            continue
        angular = f.angular_arcsec(problem, lin.raw) if hasattr(f, "angular_arcsec") else None
        residuals.append(FamilyResiduals(f.name, f.group, f.unit, f.labels(), lin.raw, lin.residual, w, angular))
    n_rows = _n_rows(evaluated)
    result = SolveResult(problem, converged, reason, records, cost_initial, cost, n_rows,
                         st.n_estimated, report, residuals,
                         undetermined=undetermined)
    if settings.covariance != "none":
        _log(settings, "computing covariances")
        result.bayes_tree, result.marginals = marginal_covariances(problem, evaluated, settings.covariance,
                                                                   undetermined)
    if held:
        # The held parameters stay at their start values; their covariance rows are NaN (undetermined).
        held_masks = {var.key: var.mask.copy() for var, _ in held}
        _release(problem, held)
        result.marginals = {name: _expand_held(problem[name], c, held_masks.get(problem[name].key))
                            for name, c in result.marginals.items()}
        if result.bayes_tree is not None:
            result.bayes_tree.held_masks = held_masks
    result.seconds = time.perf_counter() - t0
    return result


def marginal_covariances(problem: Problem, evaluated=None, which: str = "all", undetermined=frozenset()):
    """Marginal covariances (a-priori, internal units^2) of every estimated variable at the current values.

    Returns ``(covariances, {variable name: (d, d) covariance})`` where ``covariances`` answers joint
    queries; ``which='parameters'`` skips points.  Parameters in ``undetermined`` get NaN rows and columns.
    """
    evaluated = evaluated if evaluated is not None else problem.evaluate(jacobians=True)
    system = problem.linear_system(evaluated)
    cov = Covariances(problem, system)
    out = {}
    for v in problem.variables:
        if v.dim == 0 or (which == "parameters" and v.kind == "point"):
            continue
        c = cov.marginal(v.key)
        if undetermined:
            bad = [i for i, lab in enumerate(v.estimated_labels()) if lab in undetermined]
            if bad:
                c = c.copy()
                c[bad, :] = np.nan
                c[:, bad] = np.nan
        out[v.name] = c
    return cov, out


class Covariances:
    """GTSAM's Bayes tree of the (column-scaled) linear system at the solution, answering marginal and
    joint covariance queries in the problem's own units.

    ``marginalCovariance(key)`` and ``jointMarginalCovariance(keys).at(a, b)`` mirror GTSAM's Bayes-tree
    methods (unscaled), so code written against a ``gtsam.GaussianBayesTree`` works unchanged."""

    def __init__(self, problem: Problem, system):
        self.system = system
        self.problem = problem
        self.tree = system.emitted(0.0).eliminateMultifrontal(problem.structure.ordering)
        self.held_masks: dict[int, np.ndarray] = {}  # key -> estimated mask while parameters were held

    def _scale(self, key: int) -> np.ndarray:
        st = self.system.structure
        o = st.est_offset[key]
        return self.system.scale[o:o + st.dims[key]]

    def marginal(self, key: int) -> np.ndarray:
        """Marginal covariance over the variable's estimated components under the minimal constraint
        that held undetermined combinations: the held components have zero rows and columns (they were
        fixed), so the covariance of any determined combination comes out right."""
        c = self.system.unscale_covariance(key, self.tree.marginalCovariance(key))
        held = self.held_masks.get(key)
        return c if held is None else _expand_held(self.problem.variables[key], c, held, fill=0.0)

    marginalCovariance = marginal

    def joint(self, keys: list[int]) -> np.ndarray:
        jm = self.jointMarginalCovariance(keys)
        return np.block([[jm.at(a, b) for b in keys] for a in keys])

    def jointMarginalCovariance(self, keys) -> _JointMarginal:
        kv = gtsam.KeyVector()
        for k in keys:
            kv.append(int(k))
        return _JointMarginal(self, self.tree.jointMarginalCovariance(kv))


class _JointMarginal:
    def __init__(self, cov: Covariances, jm):
        self._cov, self._jm = cov, jm

    def at(self, a: int, b: int) -> np.ndarray:
        if a in self._cov.held_masks or b in self._cov.held_masks:
            raise InputError("joint covariances of variables with held (undetermined) parameters are not available")
        return self._jm.at(a, b) * self._cov._scale(a)[:, None] * self._cov._scale(b)[None, :]
