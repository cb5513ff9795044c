"""Slope-distance factors: an EDM/laser distance from a station's rotation centre to a point.

The instrument's distance meter is assumed centred on the rotation centre (the intersection of the axes),
as in a total station, so the predicted distance is ``|p_world_point - p_world_station|`` and does not
depend on the readings.  Residual: predicted minus measured, in metres, whitened by ``sigma_m``.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import Linearized, NamedFamily, require_finite

from theograph.errors import GeometryError, InputError
from theograph.model.parameters import N_STATION, STATION_INDEX

_XYZ = [STATION_INDEX["x"], STATION_INDEX["y"], STATION_INDEX["z"]]


class DistanceFactors(NamedFamily):
    """Slope distances ``dist_m`` (M,) from ``station`` (1 or M names) to ``point`` (M names);
    ``sigma_m``: scalar or (M,)."""

    unit = "m"
    roles = (("station", "station"), ("point", "point"))

    def __init__(self, station, point, dist_m, sigma_m, *, name: str = "distances", group: str = "distance",
                 robust=None, labels=None):
        self.d = require_finite(f"{name}: dist_m", np.atleast_1d(dist_m)).astype(float)
        m = self.d.shape[0]
        if m == 0:
            raise InputError(f"{name}: no distances")
        if np.any(self.d <= 0):
            raise InputError(f"{name}: distances must be positive, got min {float(self.d.min())!r}")
        s = np.broadcast_to(np.asarray(sigma_m, float), (m,)).copy()
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InputError(f"{name}: distance sigmas must be finite and positive, got {sigma_m!r}")
        self.sigma = s
        self._bind(name, group, robust, labels, station=station, point=point)

    def __len__(self):
        return self.d.shape[0]

    @property
    def dim(self):
        return 1

    def whitening(self, problem) -> np.ndarray:
        return (1.0 / self.sigma)[:, None, None]

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        st_i, pt_i = self.indices(problem)
        st = problem.gather(st_i, N_STATION)
        diff = problem.gather(pt_i, 3) - st[:, _XYZ]
        rng = np.linalg.norm(diff, axis=1)
        if np.any(rng == 0.0):
            bad = int(np.flatnonzero(rng == 0.0)[0])
            raise GeometryError(f"{self.name}: point and station coincide at distance index {bad}")
        raw = (rng - self.d)[:, None]
        w = 1.0 / self.sigma
        r = raw * w[:, None]
        if not jacobians:
            return Linearized(r, raw)
        u = diff / rng[:, None]  # unit vector station -> point: d range / d point
        J_point = (u * w[:, None])[:, None, :]
        J_station = np.zeros((len(self), 1, N_STATION))
        J_station[:, 0, _XYZ] = -u * w[:, None]
        return Linearized(r, raw, [(st_i, J_station), (pt_i, J_point)])

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": "distance",
                "station": self.role_names(problem, "station"), "point": self.role_names(problem, "point"),
                "dist_m": self.d.tolist(), "labels": list(self.labels())}
