"""Document 002's reprojection residual (eq 14) as a factor family, so that the document's own LM runs in the
graph: one vector variable holds the document's eight parameters (g, h, c_x, c_y, roll [rad], t_x, t_y,
t_z [m]), and every pole-top image is one 2-row factor on it, evaluated in one batched call of
:func:`theograph.documents.doc002.baseline.residuals_doc002` (analytic Jacobian).

Use :func:`add_doc002_parameters` to create the vector variable (labels ``NAME.g`` ... ``NAME.t_z``, units
rad/m, chosen components held fixed), then add a :class:`Doc002ReprojectionFactors`.  The solver's
observability analysis then speaks about the document's own parameters: in the rigid reading of eq (5) it
reports that h and c_y (with t_x, t_y) cannot be separated.
"""

from __future__ import annotations

import numpy as np

from theograph.documents.doc002.baseline import (
    MODELS,
    N_PARAMS,
    PARAM_NAMES,
    Doc002Observations,
    Doc002Params,
    residuals_doc002,
)
from theograph.errors import InputError
from theograph.factors.base import Linearized, NamedFamily, whitening_from_sigma
from theograph.rotations import apply

#: Units of the document's parameters, in PARAM_NAMES order.
DOC002_UNITS = ("rad",) * 5 + ("m",) * 3


def add_doc002_parameters(problem, name: str, initial, fixed=()):
    """Add the vector variable ``name`` with the document's parameters ``initial`` (Doc002Params or (8,));
    ``fixed``: names from PARAM_NAMES held at their initial values.  Returns the variable."""
    values = initial.as_vector() if isinstance(initial, Doc002Params) else Doc002Params.from_vector(initial).as_vector()
    unknown = [n for n in fixed if n not in PARAM_NAMES]
    if unknown:
        raise InputError(f"unknown document-002 parameter(s) {unknown}; expected some of {PARAM_NAMES}")
    mask = np.array([n not in fixed for n in PARAM_NAMES])
    return problem.add_vector(name, values, labels=[f"{name}.{n}" for n in PARAM_NAMES], units=list(DOC002_UNITS),
                              mask=mask)


class Doc002ReprojectionFactors(NamedFamily):
    """Pole-top images of :class:`Doc002Observations` ``obs`` (N rows, the document's pixels and frames) on
    the document-parameter vector variable ``parameters``; residual = projected - measured [px], whitened by
    ``sigma_px`` (scalar, (2,), (N,), (N, 2) or (N, 2, 2)); ``model`` 'rigid' or 'face_signed'."""

    unit = "px"
    roles = (("parameters", "vector"),)

    def __init__(self, parameters: str, obs: Doc002Observations, sigma_px=1.0, *, model: str = "rigid",
                 name: str = "doc002 images", group: str = "image", robust=None, labels=None):
        if model not in MODELS:
            raise InputError(f"{name}: unknown model {model!r}; expected one of {MODELS}")
        if not isinstance(obs, Doc002Observations):
            raise InputError(f"{name}: expected Doc002Observations, got {type(obs).__name__}")
        if len(obs) == 0:
            raise InputError(f"{name}: no image observations")
        self.obs = obs
        self.model = model
        self.W = whitening_from_sigma(sigma_px, len(obs), 2)
        self._bind(name, group, robust, labels, parameters=parameters)

    def __len__(self):
        return len(self.obs)

    @property
    def dim(self):
        return 2

    def _derived(self, problem, indices):
        var = problem.variables[indices[0][0]]
        if var.size != N_PARAMS:
            raise InputError(f"{self.name}: {self._role_names['parameters']!r} is not a document-002 parameter "
                             f"vector (add it with add_doc002_parameters)")
        return var

    def whitening(self, problem) -> np.ndarray:
        return self.W

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        var = self.derived(problem)
        p = problem.value(var)
        raw, J = residuals_doc002(p, self.obs, model=self.model)
        r = apply(self.W, raw)
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(np.full(len(self), var.index), self.W @ J)])

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray:
        """Residuals as angles (N, 2) arcsec: atan(du / f_x), atan(dv / f_y)."""
        from theograph.units import arcsec_from_rad

        cam = self.obs.camera
        return arcsec_from_rad(np.arctan(raw / np.array([cam.f_x, cam.f_y])))
