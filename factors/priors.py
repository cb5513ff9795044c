"""Prior factors: named parameters under a prior, surveyed points with a full 3x3 covariance, and
encoder readings treated as observations (errors in variables)."""

from __future__ import annotations

import numpy as np
from theograph.factors._resolve import resolve
from theograph.factors.base import (
    FactorFamily,
    Linearized,
    names_per_observation,
    require_finite,
    whitening_from_sigma,
)

from theograph.errors import InputError
from theograph.model.parameters import Prior
from theograph.rotations import apply


class ParameterPriors(FactorFamily):
    """One row per named parameter under a :class:`~theograph.model.parameters.Prior` (value, sigma).

    Built from the parameter states of every station and camera of the problem when first evaluated.
    """

    name = "parameter priors"
    group = "priors"
    unit = "internal"
    is_prior = True

    def __init__(self):
        self._built = None

    def _build(self, problem):
        if self._built is not None and self._built[0] is problem:
            return self._built[1:]
        var, comp, mu, sig, labels, units = [], [], [], [], [], []
        for v in problem.variables:
            if v.params is None:
                continue
            for i, n in enumerate(v.params.names):
                st = v.params.states[n]
                if isinstance(st, Prior):
                    var.append(v.index)
                    comp.append(i)
                    mu.append(st.value)
                    sig.append(st.sigma)
                    labels.append(v.labels[i])
                    units.append(v.units[i])
        self._built = (problem, np.array(var, int), np.array(comp, int), np.array(mu), np.array(sig), labels, units)
        return self._built[1:]

    problem_caches = ()

    def detached(self) -> ParameterPriors:
        c = super().detached()
        if c._built is not None:  # keep the rows (len, labels) but not the problem they were made for
            c._built = (None,) + c._built[1:]
        return c

    def __len__(self):
        return len(self._built[1]) if self._built else 0

    @property
    def dim(self):
        return 1

    def labels(self):
        return list(self._built[5]) if self._built else []

    def row_units(self) -> list[str]:
        """Each row's parameter's unit (internal: rad, m, px or '' for a coefficient)."""
        return list(self._built[6]) if self._built else []

    def whitening(self, problem) -> np.ndarray:
        sig = self._build(problem)[3]
        return (1.0 / sig)[:, None, None]

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        var, comp, mu, sig, _, _ = self._build(problem)
        m = var.size
        offsets = np.array([problem.variables[k].offset for k in var], int)
        x = problem.full[offsets + comp] if m else np.zeros(0)
        raw = (x - mu)[:, None]
        r = raw / sig[:, None]
        if not jacobians:
            return Linearized(r, raw)
        slots = []
        # Variables have different lengths; one slot per variable length keeps Jacobians rectangular.
        sizes = np.array([problem.variables[k].size for k in var], int)
        for size in np.unique(sizes):
            sel = sizes == size
            J = np.zeros((m, 1, size))
            rows = np.flatnonzero(sel)
            J[rows, 0, comp[sel]] = 1.0 / sig[sel]
            slots.append((np.where(sel, var, -1), J))
        return Linearized(r, raw, slots)


class PointPriors(FactorFamily):
    """Surveyed coordinates of point variables: ``p_world`` (M, 3) m with covariance ``cov_m2`` (M, 3, 3),
    (M, 3) sigmas, or a scalar sigma."""

    group = "control"
    unit = "m"
    is_prior = True

    def __init__(self, point, p_world, cov_m2=None, *, sigma_m=None, name: str = "control points",
                 labels=None):
        self.p = require_finite(f"{name}: p_world", p_world)
        if self.p.ndim != 2 or self.p.shape[1] != 3:
            raise InputError(f"{name}: p_world must have shape (M, 3), got {self.p.shape}")
        m = self.p.shape[0]
        if (cov_m2 is None) == (sigma_m is None):
            raise InputError(f"{name}: give exactly one of cov_m2 (M, 3, 3) and sigma_m")
        if cov_m2 is not None:
            cov = np.asarray(cov_m2, float)
            if cov.ndim == 2:
                cov = np.broadcast_to(cov, (m, 3, 3))
            self.W = whitening_from_sigma(cov, m, 3)
        else:
            self.W = whitening_from_sigma(sigma_m, m, 3)
        self._names = point
        self.name = name
        self._labels = labels if labels is not None else ([point] * m if isinstance(point, str) else list(point))
        self._idx = None

    def __len__(self):
        return self.p.shape[0]

    @property
    def dim(self):
        return 3

    def labels(self):
        return list(self._labels)

    @property
    def components(self) -> tuple[str, ...]:
        return ("x", "y", "z")

    def whitening(self, problem) -> np.ndarray:
        return self.W

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": "control",
                "point": names_per_observation(problem, self._names, "point", len(self), self.name),
                "xyz_m": self.p.tolist(), "labels": list(self.labels())}

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        if self._idx is None or self._idx[0] is not problem:
            self._idx = (problem, resolve(problem, self._names, "point", len(self), self.name))
        idx = self._idx[1]
        raw = problem.gather(idx, 3) - self.p
        r = apply(self.W, raw)
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(idx, self.W.copy())])


class ReadingPriors(FactorFamily):
    """Encoder readings as observations: reading variables ``readings`` (M names) measured as
    ``a_rad``, ``e_rad`` (M,) with ``sigma_rad`` (scalar, (2,), (M,) or (M, 2))."""

    group = "encoder"
    unit = "rad"

    def __init__(self, readings, a_rad, e_rad, sigma_rad, name: str = "encoder readings"):
        self.obs = np.stack([np.atleast_1d(require_finite(f"{name}: a_rad", a_rad)),
                             np.atleast_1d(require_finite(f"{name}: e_rad", e_rad))], axis=-1)
        m = self.obs.shape[0]
        self.W = whitening_from_sigma(sigma_rad, m, 2)
        self._names = readings
        self.name = name
        self._idx = None

    def __len__(self):
        return self.obs.shape[0]

    @property
    def dim(self):
        return 2

    def labels(self):
        return list(self._names) if not isinstance(self._names, str) else [self._names]

    @property
    def components(self) -> tuple[str, ...]:
        return ("A", "E")

    def whitening(self, problem) -> np.ndarray:
        return self.W

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        if self._idx is None or self._idx[0] is not problem:
            self._idx = (problem, resolve(problem, self._names, "readings", len(self), self.name))
        idx = self._idx[1]
        raw = problem.gather(idx, 2) - self.obs
        r = apply(self.W, raw)
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(idx, self.W.copy())])


class JointParameterPrior(FactorFamily):
    """A Gaussian prior N(mean, cov) on k parameters of station, mount or camera variables with one full
    covariance (unlike the independent :class:`~theograph.model.parameters.Prior` states): an earlier
    calibration carried into this problem.

    ``entries``: k (variable name, parameter name) pairs; ``mean`` (k,) internal units; ``cov`` (k, k).
    Residual ``L^-1 (x - mean)`` with ``cov = L L^T``; one observation of dimension k.
    """

    group = "priors"
    unit = "internal"
    is_prior = True

    def __init__(self, entries, mean, cov, *, name: str = "parameter prior"):
        self.entries = [(str(v), str(p)) for v, p in entries]
        self.mean = np.asarray(mean, float).reshape(-1)
        cov = np.asarray(cov, float)
        k = len(self.entries)
        if k == 0 or self.mean.shape != (k,) or cov.shape != (k, k):
            raise InputError(f"{name}: {k} parameters need a mean ({k},) and a covariance ({k}, {k}); got "
                             f"{self.mean.shape} and {cov.shape}")
        if not (np.all(np.isfinite(self.mean)) and np.all(np.isfinite(cov))):
            raise InputError(f"{name}: mean and covariance must be finite")
        try:
            L = np.linalg.cholesky(0.5 * (cov + cov.T))
        except np.linalg.LinAlgError:
            raise InputError(f"{name}: the covariance is not positive definite") from None
        self.cov = 0.5 * (cov + cov.T)
        self.W = np.linalg.inv(L)
        self.name = name
        self._idx = None

    def __len__(self):
        return 1

    @property
    def dim(self):
        return len(self.entries)

    @property
    def components(self) -> tuple[str, ...]:
        return tuple(f"{v}.{p}" for v, p in self.entries)

    def labels(self):
        return [self.name]

    def row_labels(self) -> list[str]:
        return [f"{self.name}: {c}" for c in self.components]

    def row_units(self) -> list[str]:
        return list(self._units) if self._idx is not None else super().row_units()

    def _resolve(self, problem):
        if self._idx is None or self._idx[0] is not problem:
            blocks: dict[int, list[tuple[int, int]]] = {}
            units = []
            for row, (vname, pname) in enumerate(self.entries):
                var = problem.by_name.get(vname)
                if var is None:
                    raise InputError(f"{self.name}: no variable {vname!r} in the problem (no observation uses it)")
                if var.params is None:
                    raise InputError(f"{self.name}: {vname!r} is a {var.kind}, not a station, mount or camera")
                if pname not in var.params.names:
                    raise InputError(f"{self.name}: {vname!r} has no parameter {pname!r}")
                c = var.params.index(pname)
                if not var.mask[c]:
                    raise InputError(f"{self.name}: {vname}.{pname} is fixed; free it to use the prior")
                blocks.setdefault(var.index, []).append((row, c))
                units.append(var.units[c])
            self._units = units
            self._idx = (problem, blocks)
        return self._idx[1]

    def whitening(self, problem) -> np.ndarray:
        return self.W[None]

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        blocks = self._resolve(problem)
        x = np.empty(self.dim)
        for vi, pairs in blocks.items():
            val = problem.value(problem.variables[vi])
            for row, c in pairs:
                x[row] = val[c]
        raw = (x - self.mean)[None, :]
        r = raw @ self.W.T
        if not jacobians:
            return Linearized(r, raw)
        slots = []
        for vi, pairs in blocks.items():
            J = np.zeros((1, self.dim, problem.variables[vi].size))
            for row, c in pairs:
                J[0, :, c] = self.W[:, row]
            slots.append((np.array([vi]), J))
        return Linearized(r, raw, slots)

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": self.kind or "parameter-prior", "entries": [list(e) for e in self.entries],
                "mean": self.mean.tolist(), "covariance": self.cov.tolist(), "labels": self.labels()}
