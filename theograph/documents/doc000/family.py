"""Document 000's residual (eqs 24-32) as a factor family, so that the document's own LM runs in the graph.

The document's parameters (f, k, alpha, beta, gamma, rho, O_C) are one *vector* variable of the problem
(9 components in :data:`theograph.documents.doc000.baseline.PARAM_NAMES` order, units px, 1, rad x 4, m x 3);
the family evaluates :func:`theograph.documents.doc000.baseline.residuals_doc000` for all images at once,
with the document's analytic Jacobian.  Control points and readings are constants here, exactly as in the
document (its residual takes ``d`` from the measured image point, see docs/method-000.md 4.3).
"""

from __future__ import annotations

import numpy as np

from theograph.documents.doc000.baseline import (
    N_PARAMS,
    PARAM_NAMES,
    Doc000Observations,
    Doc000Params,
    residuals_doc000,
)
from theograph.errors import InputError
from theograph.factors.base import Linearized, NamedFamily, whitening_from_sigma
from theograph.units import arcsec_from_rad

DOC000_UNITS = ("px", "1", "rad", "rad", "rad", "rad", "m", "m", "m")


class Doc000Residuals(NamedFamily):
    """One 2-row factor per image: ``(xbar - x) / sigma_px`` of eq (24)-(25), computed minus measured.

    parameters: name of a vector variable of 9 components (see :func:`add_doc000_parameters`);
    obs: :class:`Doc000Observations` (N images); sigma_px: scalar, (N,), (N, 2) [px] (the document weights
    all image points equally; the value only scales the covariance)."""

    group = "image"
    unit = "px"
    roles = (("parameters", "vector"),)

    def __init__(self, parameters: str, obs: Doc000Observations, sigma_px=1.0, *, name: str = "doc000 images",
                 robust=None, labels=None):
        if not isinstance(obs, Doc000Observations):
            raise InputError(f"{name}: obs must be Doc000Observations, got {type(obs).__name__}")
        if np.asarray(sigma_px).ndim == 3:
            raise InputError(f"{name}: sigma_px must be standard deviations, not covariances")
        self.obs = obs
        W = whitening_from_sigma(sigma_px, len(obs), 2)
        self._w = np.stack([W[:, 0, 0], W[:, 1, 1]], axis=-1)  # (N, 2): W is diagonal for sigmas
        self._bind(name, self.group, robust, labels, parameters=parameters)

    def __len__(self):
        return len(self.obs)

    @property
    def dim(self):
        return 2

    def _derived(self, problem, indices):
        size = problem.variables[indices[0][0]].size
        if size != N_PARAMS:
            raise InputError(f"{self.name}: {self._role_names['parameters']!r} must have {N_PARAMS} components "
                             f"{PARAM_NAMES}, has {size}")

    def whitening(self, problem) -> np.ndarray:
        W = np.zeros((len(self), 2, 2))
        W[:, 0, 0], W[:, 1, 1] = self._w[:, 0], self._w[:, 1]
        return W

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        idx, = self.indices(problem)
        self.derived(problem)
        p = problem.value(problem.variables[idx[0]])
        raw, J = residuals_doc000(p, self.obs)
        r = raw * self._w
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(idx, J * self._w[:, :, None])])

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray:
        """Eq (33): ``atan(residual / f)`` (N, 2) [arcsec] with the current f."""
        p = problem.value(problem.variables[self.indices(problem)[0][0]])
        return arcsec_from_rad(np.arctan(raw / p[0]))


def add_doc000_parameters(problem, name: str, initial, *, fixed=()):
    """Add the document's 9 parameters as a vector variable ``name`` (labels ``name.f`` ... ``name.o_cz``);
    ``fixed`` names parameters held at their initial value (e.g. ``("k",)``)."""
    if isinstance(initial, Doc000Params):
        initial = initial.as_vector()
    initial = np.asarray(initial, float).reshape(-1)
    unknown = [f for f in fixed if f not in PARAM_NAMES]
    if unknown:
        raise InputError(f"unknown document 000 parameters {unknown}; expected some of {PARAM_NAMES}")
    mask = np.array([n not in fixed for n in PARAM_NAMES])
    return problem.add_vector(name, initial, [f"{name}.{n}" for n in PARAM_NAMES], list(DOC000_UNITS), mask)


def doc000_problem(obs: Doc000Observations, initial, *, fixed=(), sigma_px=1.0, name: str = "doc000"):
    """A :class:`~theograph.graph.Problem` holding the document's calibration: the parameter vector ``name``
    and one :class:`Doc000Residuals` family ``"<name> images"``.  Solve it with :func:`theograph.solver.solve`."""
    from theograph.graph import Problem

    problem = Problem()
    add_doc000_parameters(problem, name, initial, fixed=fixed)
    problem.add_family(Doc000Residuals(name, obs, sigma_px, name=f"{name} images"))
    return problem


def doc000_params_from_result(result, name: str = "doc000") -> Doc000Params:
    """The solved parameter vector ``name`` of a :class:`~theograph.solver.SolveResult` as Doc000Params."""
    return Doc000Params.from_vector(result.problem.value(name))
