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

import numpy as np

from theograph.covariances import Covariances, expand_held  # noqa: F401  (the result's covariances)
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
    components: tuple[str, ...] = ()  # the m components' names
    row_units: list[str] | None = None  # the unit of every residual row (M * m), where ``unit`` is 'internal'


@dataclass(frozen=True)
class Result:
    """A solve's outcome, owned by the result (see the module docstring).

    ``problem`` is a frozen snapshot of the problem at the solution; ``residuals`` per family;
    ``marginals`` variable name -> marginal covariance (a priori, internal units^2) of its estimated
    components; ``covariances`` answers joint queries (None when none were computed); ``undetermined``
    the labels held at their start values because the data cannot determine them (NaN sigmas); ``robust``
    per robust observation group its scale and down-weighted observations
    (:class:`theograph.robust.RobustGroup`, with a warning where too many were down-weighted)."""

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
    robust: tuple = ()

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
