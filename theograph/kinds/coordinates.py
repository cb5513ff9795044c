"""Kind ``coordinates``: observed world coordinates of points (GNSS positions, a total station's stake-out
record), some or all of x, y, z, with their covariance.

Unlike ``[control]`` (points whose coordinates *define* the frame) these are observations: they count in the
redundancy and the tests like any other measurement.  Coordinates are in the local frame (m).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.geodetic import CoordinateObservations as CoordinateFactors
from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Ref, ResidualSpec

_AXES = ("x", "y", "z")


@dataclass
class CoordinateObservations(Observations):
    """``point`` (M,) names of points or stations; ``components`` (k,) of 'x', 'y', 'z'; ``xyz_m`` (M, k)
    local frame; ``cov_m2`` (M, k, k)."""

    kind: ClassVar[str] = "coordinates"
    point: list[str]
    components: tuple[str, ...]
    xyz_m: np.ndarray
    cov_m2: np.ndarray

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {p}" for r, p in enumerate(self.point)]


class CoordinatesKind(ObservationKind):
    name = "coordinates"
    aliases = ("coordinate",)
    title = "observed coordinates x, y and/or z of points or stations in the local frame, with covariances"
    constrains = "the observed coordinates of the points (a datum where nothing else gives one)"
    columns = (
        Column("point", "text", ("point", "station"), True, "the point (or station) observed"),
        Column("x", "length", ("x",), doc="east (give any of x, y, z; every row gives the same ones)"),
        Column("y", "length", ("y",), doc="north"),
        Column("z", "length", ("z",), doc="up"),
        *_rows.covariance_columns(_AXES),
    )
    options = (Option("sigma", "length", "sigma of every component where the file has none", positive=True),)
    residuals = ResidualSpec("coordinates", "m", _AXES, "computed minus observed coordinate")
    table_class = CoordinateObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        comps = tuple(c for c in _AXES if t.has(c))
        if not comps:
            raise t.error("no coordinate columns: give x_m, y_m and/or z_m", column="x_m")
        for c in _AXES:
            if c not in comps and (t.has(f"sigma_{c}") or any(t.has(f"cov_{a}{b}") for a in _AXES for b in _AXES
                                                              if c in (a, b))):
                raise t.error(f"a sigma or covariance of {c} without a column {c}_m", column=f"sigma_{c}_m")
        xyz = np.column_stack([checked_values(t, c, "coordinate") for c in comps])
        cov = _rows.covariances(t, comps, source.options["sigma"])
        return CoordinateObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("point"),
                                      comps, xyz, cov)

    def references(self, obs):
        return [Ref("point", "place", obs.point, "point")]

    def positions(self, obs):
        if obs.components != _AXES:
            return {}
        return {p: x for p, x in zip(obs.point, obs.xyz_m)}

    def families(self, obs, ctx):
        return [CoordinateFactors(obs.point, obs.xyz_m, components=obs.components, cov_m2=obs.cov_m2,
                                  name=obs.name, group=self.residuals.group, robust=ctx.robust(obs),
                                  labels=obs.labels())]

    def rows_for_writing(self, obs):
        head, cov = _rows.covariance_rows(obs.cov_m2, obs.components)
        header = ["point"] + [f"{c}_m" for c in obs.components] + head
        return header, [[p, *map(float, x), *c] for p, x, c in zip(obs.point, obs.xyz_m, cov)]


KIND = CoordinatesKind()
