"""The result of a solve: a snapshot of estimates, covariances, residuals and statistics.

:func:`theograph.solver.solve` returns a :class:`Result`.  It owns everything it reports: a frozen copy of
the problem at the solution (:meth:`theograph.graph.Problem.snapshot`), the residuals, the covariances
(GTSAM's Bayes tree of the linear system at the solution, which answers joint queries) and, computed when
first asked for, the per-observation statistics.  Changing or re-solving the problem afterwards leaves a
result unchanged; a datum correction makes a new result (:meth:`Result.with_covariance_correction`).

Labels are ``"VARIABLE.parameter"`` (``"S1.orientation"``, ``"C1.focal_px"``, ``"P3.x"``); values and
sigmas are in internal units (rad, m, px, 1), which :meth:`Result.unit` names.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property

import gtsam
import numpy as np

from theograph.errors import InputError


@dataclass(frozen=True)
class IterationRecord:
    iteration: int
    cost: float
    lambda_: float
    step_norm: float
    accepted: bool
    seconds: float
    phase: str = "least-squares"  # or 'robust': robust kernels switched on after least squares converged


@dataclass(frozen=True)
class FamilyResiduals:
    """Residuals of one factor family at the solution: ``raw`` (M, m) in ``unit``, ``whitened`` (M, m),
    robust ``weights`` (M,); ``kind`` the observation kind that made the family (None for priors and
    families built by hand)."""

    name: str
    group: str
    unit: str
    labels: list[str]
    raw: np.ndarray
    whitened: np.ndarray
    weights: np.ndarray
    angular_arcsec: np.ndarray | None = None  # image families: atan(residual / focal length), eq (33) of doc 000
    kind: str | None = None


class Covariances:
    """GTSAM's Bayes tree of the (column-scaled) linear system at a solution, answering marginal and joint
    covariance queries in the problem's own units.

    It keeps only what its answers need (the tree, the column scale, the variables' offsets and sizes in
    the estimate vector), not the problem.  ``marginalCovariance(key)`` and
    ``jointMarginalCovariance(keys).at(a, b)`` mirror GTSAM's Bayes-tree methods, so code written against a
    ``gtsam.GaussianBayesTree`` works unchanged.  ``correction`` (n_est, n_est), when given, is subtracted
    from every answer (a datum's covariance correction, e.g. inner constraints)."""

    DENSE_LIMIT = 3000  # unknowns up to which a refused elimination falls back to a dense inverse

    def __init__(self, tree, scale: np.ndarray, est_offset: np.ndarray, dims: np.ndarray,
                 held: dict[int, tuple[np.ndarray, np.ndarray]] | None = None, correction: np.ndarray | None = None,
                 problem=None, dense: np.ndarray | None = None):
        self.tree = tree
        self.dense = dense  # (n_est, n_est) covariance in scaled columns, where GTSAM's tree is not used
        self.scale = np.array(scale, float)
        self.est_offset = np.array(est_offset, int)
        self.dims = np.array(dims, int)
        # key -> (mask while parameters were held, mask after release)
        self.held = dict(held or {})
        self.correction = correction
        self._problem = problem  # names variables in error messages

    @classmethod
    def from_system(cls, problem, system) -> Covariances:
        """Eliminate the undamped linear system ``system`` of ``problem`` (multifrontal, the structure's
        ordering)."""
        from theograph.errors import IndeterminateError
        from theograph.graph import gtsam_errors

        st = problem.structure
        try:
            with gtsam_errors(problem, "computing the covariances"):
                tree = system.emitted(0.0).eliminateMultifrontal(st.ordering)
        except IndeterminateError:
            # GTSAM tests its pivots against an absolute threshold; a small problem whose information is
            # well conditioned once scaled to unit diagonal (pixels beside radians, a near-constraint) may
            # still be refused.  Such problems are small: invert the scaled information densely.
            if st.n_estimated > cls.DENSE_LIMIT:
                raise
            return cls(None, system.scale, st.est_offset, st.dims, problem=problem,
                       dense=_dense_covariance(problem, system))
        return cls(tree, system.scale, st.est_offset, st.dims, problem=problem)

    def with_held(self, held: dict[int, tuple[np.ndarray, np.ndarray]], problem=None) -> Covariances:
        """A copy for a solve that held parameters: ``held`` key -> (mask while held, mask after release)."""
        return Covariances(self.tree, self.scale, self.est_offset, self.dims, held, self.correction,
                           problem if problem is not None else self._problem, self.dense)

    def corrected(self, correction: np.ndarray) -> Covariances:
        """A copy whose answers have ``correction`` (n_est, n_est) subtracted (on top of any earlier one)."""
        if self.held:
            raise InputError("a datum correction of a solve that held undetermined parameters is not supported")
        c = np.asarray(correction, float) if self.correction is None else self.correction + correction
        return Covariances(self.tree, self.scale, self.est_offset, self.dims, self.held, c, self._problem,
                           self.dense)

    def _scale(self, key: int) -> np.ndarray:
        o = self.est_offset[key]
        return self.scale[o:o + self.dims[key]]

    def _cols(self, key: int) -> np.ndarray:
        return self.est_offset[key] + np.arange(self.dims[key])

    def _released(self, key: int):
        """For a variable that held parameters: (positions of the solved components among the released
        ones, number of released components); None otherwise."""
        held = self.held.get(key)
        if held is None:
            return None
        est = np.flatnonzero(held[1])
        return np.searchsorted(est, np.flatnonzero(held[0])), est.size

    def _gtsam(self, what: str):
        from theograph.graph import gtsam_errors

        if self._problem is None:
            return _no_translation()
        return gtsam_errors(self._problem, what)

    def marginal(self, key: int) -> np.ndarray:
        """Marginal covariance over the variable's estimated components under the minimal constraint
        that held undetermined combinations: the held components have zero rows and columns (they were
        fixed), so the covariance of any determined combination comes out right."""
        key = int(key)
        if self.dense is not None:
            cols = self._cols(key)
            c = self.dense[np.ix_(cols, cols)]
        else:
            with self._gtsam("computing a marginal covariance"):
                c = self.tree.marginalCovariance(key)
        s = self._scale(key)
        c = c * s[:, None] * s[None, :]
        if self.correction is not None:
            cols = self._cols(key)
            c = c - self.correction[np.ix_(cols, cols)]
        held = self.held.get(key)
        return c if held is None else expand_held(held[1], held[0], c, fill=0.0)

    marginalCovariance = marginal

    def joint(self, keys) -> np.ndarray:
        jm = self.jointMarginalCovariance(keys)
        return np.block([[jm.at(a, b) for b in keys] for a in keys])

    def jointMarginalCovariance(self, keys) -> _JointMarginal:
        kv = gtsam.KeyVector()
        for k in keys:
            kv.append(int(k))
        if self.dense is not None:
            return _JointMarginal(self, _DenseJoint(self))
        with self._gtsam("computing a joint covariance"):
            return _JointMarginal(self, self.tree.jointMarginalCovariance(kv))


def _dense_covariance(problem, system) -> np.ndarray:
    """The covariance (n_est, n_est) in the system's scaled columns, from its dense information matrix
    scaled to unit diagonal before inversion; raises :class:`IndeterminateError` where that is singular."""
    from theograph.errors import IndeterminateError

    st = problem.structure
    order = gtsam.Ordering()
    for k in np.flatnonzero(st.dims > 0):
        order.push_back(int(k))
    H, _ = system.emitted(0.0).hessian(order)
    d = np.sqrt(np.diag(H))
    if not np.all(d > 0):
        bad = st.estimated_labels(np.flatnonzero(st.dims > 0))[0][int(np.flatnonzero(~(d > 0))[0])]
        raise IndeterminateError(f"the linear system is indeterminate: no observation depends on {bad}",
                                 bad.rpartition(".")[0])
    try:
        L = np.linalg.cholesky(H / d[:, None] / d[None, :])
    except np.linalg.LinAlgError:
        raise IndeterminateError("the linear system is indeterminate: its information matrix is singular even "
                                 "when scaled to unit diagonal") from None
    L_inv = np.linalg.inv(L)
    return (L_inv.T @ L_inv) / d[:, None] / d[None, :]


class _DenseJoint:
    def __init__(self, cov: Covariances):
        self._cov = cov

    def at(self, a: int, b: int) -> np.ndarray:
        return self._cov.dense[np.ix_(self._cov._cols(a), self._cov._cols(b))]


class _no_translation:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


class _JointMarginal:
    def __init__(self, cov: Covariances, jm):
        self._cov, self._jm = cov, jm

    def at(self, a: int, b: int) -> np.ndarray:
        """The block of variables ``a`` and ``b``; components held while solving have zero rows and
        columns (the covariance under the minimal constraint, as :meth:`Covariances.marginal`)."""
        a, b = int(a), int(b)
        c = self._jm.at(a, b) * self._cov._scale(a)[:, None] * self._cov._scale(b)[None, :]
        if self._cov.correction is not None:
            c = c - self._cov.correction[np.ix_(self._cov._cols(a), self._cov._cols(b))]
        rows, cols = (self._cov._released(k) for k in (a, b))
        if rows is None and cols is None:
            return c
        out = np.zeros((c.shape[0] if rows is None else rows[1], c.shape[1] if cols is None else cols[1]))
        out[np.ix_(np.arange(c.shape[0]) if rows is None else rows[0],
                   np.arange(c.shape[1]) if cols is None else cols[0])] = c
        return out


def expand_held(mask: np.ndarray, held_mask: np.ndarray, cov: np.ndarray, fill: float = np.nan) -> np.ndarray:
    """A covariance over the components a variable estimated while some were held (``held_mask`` (P,)),
    expanded to the components it estimates (``mask`` (P,)); the held rows and columns get ``fill`` (NaN:
    undetermined; 0: the covariance under the minimal constraint, in which they are fixed)."""
    est = np.flatnonzero(mask)
    pos = np.searchsorted(est, np.flatnonzero(held_mask))
    out = np.full((est.size, est.size), fill)
    out[np.ix_(pos, pos)] = cov
    return out


@dataclass(frozen=True)
class Result:
    """A solve's outcome, owned by the result (see the module docstring).

    ``problem`` is a frozen snapshot of the problem at the solution; ``residuals`` per family;
    ``marginals`` variable name -> marginal covariance (a priori, internal units^2) of its estimated
    components; ``covariances`` answers joint queries (None when none were computed); ``undetermined``
    the labels held at their start values because the data cannot determine them (NaN sigmas)."""

    problem: object
    converged: bool
    reason: str
    iterations: tuple[IterationRecord, ...]
    cost_initial: float
    cost: float
    n_rows: int
    n_parameters: int
    observability: object
    residuals: tuple[FamilyResiduals, ...]
    marginals: dict[str, np.ndarray] = field(default_factory=dict)
    covariances: Covariances | None = None
    undetermined: frozenset[str] = frozenset()
    seconds: float = 0.0
    datum: str = ""  # words for a datum correction applied to the covariances ('' for none)

    # ----- statistics ------------------------------------------------------------------------------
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

    @cached_property
    def statistics(self):
        """Per-observation statistics (:class:`theograph.statistics.ObservationStatistics`: redundancy
        numbers, w and tau tests, MDB), computed from the snapshot when first asked for."""
        from theograph.statistics import observation_statistics

        return observation_statistics(self)

    # ----- estimates -------------------------------------------------------------------------------
    def _locate(self, label: str):
        name, _, _ = label.rpartition(".")
        var = self.problem.by_name.get(name)
        if var is None or label not in var.labels:
            raise InputError(f"no parameter {label!r}")
        return var, var.labels.index(label)

    def labels(self, estimated: bool = True) -> list[str]:
        """Every parameter label (of estimated components only, unless ``estimated`` is False)."""
        out = []
        for v in self.problem.variables:
            out += list(v.estimated_labels() if estimated else v.labels)
        return out

    def estimate(self, label: str) -> float:
        var, i = self._locate(label)
        return float(self.problem.value(var)[i])

    @property
    def estimates(self) -> dict[str, float]:
        return {lab: float(self.problem.value(v)[i]) for v in self.problem.variables
                for i, lab in enumerate(v.labels)}

    def value(self, name: str) -> np.ndarray:
        """The full parameter vector (P,) of variable ``name`` at the solution (a copy)."""
        return self.problem.value(name).copy()

    def unit(self, label: str) -> str:
        """The internal unit of a parameter ('rad', 'm', 'px', '1', ...)."""
        var, i = self._locate(label)
        return var.units[i]

    # ----- covariances -----------------------------------------------------------------------------
    def covariance(self, name: str, scaled: bool = False) -> tuple[tuple[str, ...], np.ndarray]:
        """Marginal covariance of the estimated components of variable ``name`` (internal units^2);
        ``scaled`` multiplies by the a-posteriori variance factor."""
        var = self.problem[name]
        if name not in self.marginals:
            raise InputError(f"no covariance computed for {name!r} (settings.covariance?)")
        c = self.marginals[name] * (self.variance_factor if scaled else 1.0)
        return var.estimated_labels(), c

    def sigma(self, label: str, scaled: bool = False) -> float:
        """Standard deviation of one parameter (internal units); NaN if undetermined, 0 if fixed;
        ``scaled``: a posteriori (times sigma0)."""
        var, i = self._locate(label)
        if label in self.undetermined:
            return float("nan")
        if not var.mask[i]:
            return 0.0
        labels, c = self.covariance(var.name, scaled)
        j = labels.index(label)
        return float(np.sqrt(c[j, j]))

    def correlations(self, name: str) -> tuple[tuple[str, ...], np.ndarray]:
        """Correlation matrix of the estimated components of variable ``name``."""
        labels, c = self.covariance(name)
        s = np.sqrt(np.diag(c))
        with np.errstate(invalid="ignore", divide="ignore"):
            return labels, c / s[:, None] / s[None, :]

    def correlation(self, a: str, b: str) -> float:
        """Correlation coefficient of the parameters ``a`` and ``b`` (labels, possibly of two variables)."""
        va, ia = self._locate(a)
        vb, ib = self._locate(b)
        for lab, (v, i) in ((a, (va, ia)), (b, (vb, ib))):
            if lab in self.undetermined or not v.mask[i]:
                raise InputError(f"{lab} is {'undetermined' if lab in self.undetermined else 'fixed'}: it has "
                                 f"no correlation")
        if va.name == vb.name:
            labels, c = self.covariance(va.name)
        else:
            labels, c = self.joint_covariance([va.name, vb.name])
        i, j = list(labels).index(a), list(labels).index(b)
        return float(c[i, j] / np.sqrt(c[i, i] * c[j, j]))

    def joint_covariance(self, names: list[str], scaled: bool = False) -> tuple[list[str], np.ndarray]:
        """Joint marginal covariance of several variables (labels, (n, n))."""
        if self.covariances is None:
            raise InputError("no covariance was computed (settings.covariance='none')")
        keys = []
        labels = []
        for n in names:
            v = self.problem[n]
            if v.dim:
                keys.append(v.key)
                labels += list(v.estimated_labels())
        c = self.covariances.joint(keys)
        return labels, c * (self.variance_factor if scaled else 1.0)

    def with_covariance_correction(self, correction: np.ndarray, datum: str) -> Result:
        """A new result whose covariances have ``correction`` (n_est, n_est, in the estimate order of the
        problem) subtracted, e.g. the inner-constraint correction of a free network; ``datum`` says which."""
        st = self.problem.structure
        marg = {}
        for name, c in self.marginals.items():
            v = self.problem[name]
            o = st.est_offset[v.index]
            marg[name] = c - correction[o:o + v.dim, o:o + v.dim]
        cov = None if self.covariances is None else self.covariances.corrected(correction)
        return dataclasses.replace(self, marginals=marg, covariances=cov, datum=datum)

    # ----- residuals -------------------------------------------------------------------------------
    def family(self, name: str) -> FamilyResiduals:
        for r in self.residuals:
            if r.name == name:
                return r
        raise InputError(f"no factor family {name!r}; have {[r.name for r in self.residuals]}")
