"""What every factor family hands to the graph: whitened residuals and Jacobians of all its observations.

A factor family evaluates *all* its observations in one batched numpy call (no Python callback inside a
GTSAM loop; see the README, "Performance").  The graph turns the result into GTSAM linear factors.

Shapes, for a family of M observations of dimension m with S variable slots:

- ``residual`` (M, m): whitened residual ``L^-1 (predicted - measured)`` with ``Sigma = L L^T``;
- ``raw`` (M, m): unwhitened residual in the family's natural unit (``unit``: 'px', 'rad', 'm', ...);
- ``slots``: S tuples ``(variables (M,) int array of variable indices, -1 where the slot is unused,
  jacobian (M, m, P) of the whitened residual w.r.t. the *full* parameter vector of that variable)``.
  Columns of components that no variable of the slot estimates may be left zero: nothing reads them.

The protocol every family follows (:class:`FactorFamily`; checked for every family by one test,
:func:`theograph.factors.check.check_family`):

- ``name``, ``group`` (variance components and robust kernels act per group), ``unit``, ``kind`` (the
  observation kind that made it, :mod:`theograph.kinds`), ``robust``, ``is_prior``;
- ``len(family)`` observations of ``dim`` components named ``components``;
- :meth:`~FactorFamily.evaluate` ``(problem, jacobians) -> Linearized``;
- :meth:`~FactorFamily.whitening` ``(problem) -> (M, m, m)``: ``residual = whitening @ raw``;
- ``reweighted``: True where the whitening depends on the state (an observation covariance propagated
  through the model, e.g. encoder noise into pixels).  Such a family holds its whitening fixed between
  :meth:`~FactorFamily.reweight` calls, which the solver makes at every point it accepts (iteratively
  reweighted least squares: the fixed point is the Gauss-Helmert solution of the errors-in-variables
  model), so that its Jacobians are exact derivatives of the residuals it returns;
- :meth:`~FactorFamily.labels` (M), :meth:`~FactorFamily.row_labels` and :meth:`~FactorFamily.row_units`
  (M * m), :meth:`~FactorFamily.angular_arcsec`, :meth:`~FactorFamily.observation_record`,
  :meth:`~FactorFamily.detached`.
"""

from __future__ import annotations

import copy as _copy
from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError
from theograph.rotations import apply


@dataclass
class Linearized:
    residual: np.ndarray
    raw: np.ndarray
    slots: list[tuple[np.ndarray, np.ndarray | None]] = field(default_factory=list)


class FactorFamily:
    """Base of every factor family.  Subclasses set ``name``, ``group``, ``unit`` and implement
    :meth:`evaluate` and :meth:`whitening`; ``robust`` is an optional :class:`theograph.robust.RobustKernel`
    for the group."""

    name: str = "factors"
    group: str = "observations"
    unit: str = ""
    kind: str | None = None  # the observation kind (theograph.kinds) that made the family, if any
    robust = None
    is_prior = False  # priors are excluded from the data-only observability analysis
    reweighted = False  # the whitening depends on the state and is held between reweight() calls

    # attributes that cache what a family derived from one problem (variable indices...), keyed by it
    problem_caches: tuple[str, ...] = ("_bound", "_idx", "_built", "_held_whitening")

    def __len__(self) -> int:  # number of observations
        raise NotImplementedError

    @property
    def dim(self) -> int:
        raise NotImplementedError

    @property
    def components(self) -> tuple[str, ...]:
        """Names of the residual components (m); default '' for one, '0', '1', ... for more."""
        return ("",) if self.dim == 1 else tuple(str(i) for i in range(self.dim))

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        raise NotImplementedError

    def whitening(self, problem) -> np.ndarray:
        """Per-observation whitening ``L^-1`` (M, m, m) at the problem's current values (held since the last
        :meth:`reweight` for a reweighted family): the whitened residual is ``whitening @ raw``."""
        raise NotImplementedError(f"{type(self).__name__} does not give its whitening")

    # ----- reweighting (families whose whitening depends on the state) ----------------------------------
    def reweight(self, problem) -> None:
        """Compute and hold the whitening at the problem's current values."""
        if self.reweighted:
            self._held_whitening = (problem, self.whitening_at(problem))

    def whitening_at(self, problem) -> np.ndarray:
        """The whitening (M, m, m) at the problem's current values (a reweighted family overrides this)."""
        raise NotImplementedError

    def held_whitening(self, problem) -> np.ndarray:
        """The whitening held for ``problem`` (computed now, and held, if there is none yet)."""
        held = getattr(self, "_held_whitening", None)
        if held is None or held[0] is not problem:
            self.reweight(problem)
            held = self._held_whitening
        return held[1]

    # ----- labels ------------------------------------------------------------------------------------
    def labels(self) -> list[str]:
        """One label per observation, for residual tables and blunder lists."""
        cached = getattr(self, "_default_labels", None)
        if cached is None or cached[0] != self.name or len(cached[1]) != len(self):
            cached = self._default_labels = (self.name, [f"{self.name}[{i}]" for i in range(len(self))])
        return list(cached[1])

    def row_labels(self) -> list[str]:
        """One label per residual row (M * m): the observation's label and the component."""
        comps = self.components
        if comps == ("",):
            return self.labels()
        return [f"{lab}.{c}" for lab in self.labels() for c in comps]

    def row_units(self) -> list[str]:
        """The unit of every residual row (M * m)."""
        return [self.unit] * (len(self) * self.dim)

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray | None:
        """Pixel residuals as angles (M, 2) arcsec, for families of image observations; None otherwise."""
        return None

    def observation_record(self, problem) -> dict | None:
        """The observations as a JSON-ready dict (``kind``, per-observation variable names and measured
        values), for result files and views; None for families that are not measurements."""
        return None

    def detached(self) -> FactorFamily:
        """A shallow copy that shares the measurements but none of the per-problem caches (what a problem's
        snapshot holds: nothing of it refers back to the problem that was solved)."""
        c = _copy.copy(self)
        for attr in self.problem_caches:
            if attr in c.__dict__:
                setattr(c, attr, None)
        return c


class NamedFamily(FactorFamily):
    """A family whose observations name their variables: per role (``roles``: (role, kind) pairs, e.g.
    ``(("station", "station"), ("point", "point"))``) one name for all observations or one per observation.
    The names become variable indices once per problem (:meth:`indices`)."""

    roles: tuple[tuple[str, str], ...] = ()

    def _bind(self, name: str, group: str, robust, labels, **names) -> None:
        unknown = set(names) - {r for r, _ in self.roles}
        if unknown:
            raise InputError(f"{name}: unknown roles {sorted(unknown)}")
        self.name, self.group, self.robust = name, group, robust
        self._labels = labels
        self._role_names = names
        self._bound = None

    def labels(self) -> list[str]:
        return list(self._labels) if self._labels is not None else super().labels()

    def indices(self, problem) -> tuple:
        """Variable indices (M,) per role in ``roles`` order (None for a role given no names)."""
        if self._bound is None or self._bound[0] is not problem:
            from theograph.factors._resolve import resolve

            n = len(self)
            idx = tuple(None if self._role_names.get(role) is None
                        else resolve(problem, self._role_names[role], kind, n, self.name)
                        for role, kind in self.roles)
            self._bound = (problem, idx, self._derived(problem, idx))
        return self._bound[1]

    def derived(self, problem):
        """What :meth:`_derived` computed from the indices for this problem."""
        self.indices(problem)
        return self._bound[2]

    def _derived(self, problem, indices):
        """Per-problem data derived once from the indices (override); stored beside them."""
        return None

    def role_names(self, problem, role: str) -> list[str] | None:
        """The variable names (M,) of one role, or None."""
        kind = dict(self.roles)[role]
        return names_per_observation(problem, self._role_names.get(role), kind, len(self), self.name)


def estimated_columns(problem, variable_indices) -> np.ndarray:
    """Union (P,) bool of the estimated masks of the variables ``variable_indices`` (one kind, so one P):
    the columns a family's Jacobians need for the adjustment."""
    return np.logical_or.reduce([problem.variables[int(i)].mask for i in variable_indices])


def shared_distortion(problem, camera_indices: np.ndarray, what: str) -> str:
    """The one distortion model of the cameras ``camera_indices``; families evaluate one model at a time."""
    models = {problem.variables[c].distortion for c in np.unique(camera_indices)}
    if len(models) != 1:
        raise InputError(f"{what}: cameras of one family must share a distortion model, got {sorted(models)}")
    return models.pop()


def names_per_observation(problem, names, kind: str, n: int, what: str) -> list[str] | None:
    """Variable names (n) for one name or n names given to a family; None stays None."""
    if names is None:
        return None
    from theograph.factors._resolve import resolve

    return [problem.variables[i].name for i in resolve(problem, names, kind, n, what)]


def whitening_from_sigma(sigma, n: int, m: int) -> np.ndarray:
    """Inverse Cholesky factors ``L^-1`` (n, m, m) from per-observation sigmas.

    ``sigma`` may be a scalar, shape (m,), (n,), (n, m) standard deviations, or (n, m, m) covariances.
    """
    s = np.asarray(sigma, dtype=float)
    if s.ndim == 3:
        if s.shape != (n, m, m):
            raise InputError(f"covariances must have shape ({n}, {m}, {m}), got {s.shape}")
        try:
            L = np.linalg.cholesky(s)
        except np.linalg.LinAlgError:
            raise InputError("an observation covariance is not positive definite") from None
        return np.linalg.inv(L)
    if s.ndim == 0:
        s = np.full((n, m), float(s))
    elif s.ndim == 1 and s.shape == (m,) and m != n:
        s = np.broadcast_to(s, (n, m))
    elif s.ndim == 1 and s.shape == (n,):
        s = np.repeat(s[:, None], m, axis=1)
    elif s.shape != (n, m):
        raise InputError(f"sigmas must be a scalar or have shape ({m},), ({n},) or ({n}, {m}); got {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InputError(f"sigmas must be finite and positive; got min {float(np.min(s))!r}")
    W = np.zeros((n, m, m))
    idx = np.arange(m)
    W[:, idx, idx] = 1.0 / s
    return W


def whiten(W: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Apply per-observation whitening ``W`` (n, m, m) to residuals (n, m) or Jacobians (n, m, P)."""
    if x.ndim == 2:
        return apply(W, x)
    return W @ x


def image_measurements(name: str, uv_px, a_rad, e_rad, what: str = "image observations"):
    """Checked pixel measurements ``uv`` (M, 2) with their encoder readings ``a``, ``e`` (M,) (scalars
    broadcast); raises InputError naming the family and the field."""
    uv = require_finite(f"{name}: uv_px", uv_px)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise InputError(f"{name}: uv_px must have shape (M, 2), got {uv.shape}")
    m = uv.shape[0]
    if m == 0:
        raise InputError(f"{name}: no {what}")
    a = require_finite(f"{name}: a_rad", np.broadcast_to(a_rad, (m,))).copy()
    e = require_finite(f"{name}: e_rad", np.broadcast_to(e_rad, (m,))).copy()
    return uv, a, e


def require_finite(name: str, array: np.ndarray) -> np.ndarray:
    a = np.asarray(array, dtype=float)
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise InputError(f"{name} contains a non-finite value at index {tuple(int(i) for i in bad)}: "
                         f"{a[tuple(bad)]!r}")
    return a
