"""Kind ``point-prior``: approximate knowledge of points (from a map, an earlier adjustment) as priors.

Each row is a prior N(xyz, cov) on one point's coordinates.  Unlike ``coordinates`` a prior is not counted as
an observation by the data-only observability analysis: it says what was known before, so a point that only
its prior determines is reported as such.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.priors import PointPriors
from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Ref, ResidualSpec

_AXES = ("x", "y", "z")


@dataclass
class PointPriorObservations(Observations):
    """``point`` (M,); ``xyz_m`` (M, 3) local frame; ``cov_m2`` (M, 3, 3)."""

    kind: ClassVar[str] = "point-prior"
    point: list[str]
    xyz_m: np.ndarray
    cov_m2: np.ndarray

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {p}" for r, p in enumerate(self.point)]


class PointPriorKind(ObservationKind):
    name = "point-prior"
    title = "prior coordinates x, y, z of points in the local frame, with covariances"
    constrains = "the points, as far as nothing else does"
    columns = (
        Column("point", "text", ("point",), True, "the point"),
        *[Column(c, "length", (c,), True, f"{c} in the local frame") for c in _AXES],
        *_rows.covariance_columns(_AXES),
    )
    options = (Option("sigma", "length", "sigma of every coordinate where the file has none", positive=True),)
    residuals = ResidualSpec("point priors", "m", _AXES, "estimated minus prior coordinate")
    table_class = PointPriorObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        xyz = np.column_stack([checked_values(t, c, "coordinate") for c in _AXES])
        cov = _rows.covariances(t, _AXES, source.options["sigma"])
        obs = PointPriorObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("point"),
                                     xyz, cov)
        _rows.check_unique(obs, [(p,) for p in obs.point], lambda k: f"point {k[0]!r} has two priors")
        return obs

    def references(self, obs):
        return [Ref("point", "point", obs.point, "point")]

    def positions(self, obs):
        return {p: x for p, x in zip(obs.point, obs.xyz_m)}

    def families(self, obs, ctx):
        fam = PointPriors(obs.point, obs.xyz_m, obs.cov_m2, name=obs.name, labels=obs.labels())
        fam.group = self.residuals.group
        return [fam]

    def rows_for_writing(self, obs):
        head, cov = _rows.covariance_rows(obs.cov_m2, _AXES)
        return ["point", "x_m", "y_m", "z_m"] + head, [[p, *map(float, x), *c] for p, x, c in
                                                     zip(obs.point, obs.xyz_m, cov)]


KIND = PointPriorKind()
