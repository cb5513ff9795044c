"""Telescope sighting factors: the theodolite's own horizontal and vertical readings on a target.

When the crosshair is on a target, the readings (face left or face right) are observations of the line of
sight.  The residual is the angular offset of the target from the line of sight that the model predicts for
those readings (:func:`theograph.model.sight`), zero for a perfect instrument; the reading noise
(``sigma_a_rad``, ``sigma_e_rad``) is propagated into that offset through the model's Jacobian, so an
azimuth error counts with cos(E) as it should.  ``centring_sigma_m`` adds target pointing/centring noise.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import Linearized, NamedFamily, require_finite

from theograph.errors import InputError
from theograph.model import sight
from theograph.model.parameters import N_STATION
from theograph.rotations import apply


class SightingFactors(NamedFamily):
    """Readings ``a_rad``, ``e_rad`` (M,) of ``station`` (1 or M names) pointed at ``point`` (M names)."""

    unit = "rad"
    roles = (("station", "station"), ("point", "point"))

    def __init__(self, station, point, a_rad, e_rad, sigma_a_rad, sigma_e_rad, *, centring_sigma_m=0.0,
                 name: str = "sightings", group: str = "sighting", robust=None, labels=None):
        self.a = require_finite(f"{name}: a_rad", np.atleast_1d(a_rad)).astype(float)
        m = self.a.shape[0]
        self.e = require_finite(f"{name}: e_rad", np.broadcast_to(e_rad, (m,))).astype(float)
        sa = np.broadcast_to(np.asarray(sigma_a_rad, float), (m,))
        se = np.broadcast_to(np.asarray(sigma_e_rad, float), (m,))
        if np.any(sa <= 0) or np.any(se <= 0):
            raise InputError(f"{name}: reading sigmas must be positive, got {sigma_a_rad!r}, {sigma_e_rad!r}")
        self.reading_var = np.stack([sa**2, se**2], axis=-1)
        self.centring_var = float(centring_sigma_m) ** 2
        self._bind(name, group, robust, labels, station=station, point=point)

    def __len__(self):
        return self.a.shape[0]

    @property
    def dim(self):
        return 2

    def _sight(self, problem):
        st_i, pt_i = self.indices(problem)
        return sight(problem.gather(st_i, N_STATION), self.a, self.e, problem.gather(pt_i, 3), jacobians=True)

    # the reading noise reaches the offset through the model's Jacobian, which depends on the state
    reweighted = True

    @property
    def components(self) -> tuple[str, ...]:
        return ("hz", "v")

    def whitening(self, problem) -> np.ndarray:
        """Per-observation whitening (M, 2, 2), held since the last :meth:`reweight`."""
        return self.held_whitening(problem)

    def whitening_at(self, problem) -> np.ndarray:
        """The reading noise propagated into the offset (plus centring noise) at the current values."""
        s = self._sight(problem)
        cov = (s.d_read * self.reading_var[:, None, :]) @ np.swapaxes(s.d_read, 1, 2)
        if self.centring_var:
            cov = cov + (self.centring_var / s.distance**2)[:, None, None] * np.eye(2)
        return np.linalg.inv(np.linalg.cholesky(cov))

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        st_i, pt_i = self.indices(problem)
        s = self._sight(problem)
        W = self.whitening(problem)
        r = apply(W, s.offset)
        if not jacobians:
            return Linearized(r, s.offset)
        return Linearized(r, s.offset, [(st_i, W @ s.d_station), (pt_i, W @ s.d_point)])

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": "sighting",
                "station": self.role_names(problem, "station"), "point": self.role_names(problem, "point"),
                "a_rad": self.a.tolist(), "e_rad": self.e.tolist(), "labels": list(self.labels())}
