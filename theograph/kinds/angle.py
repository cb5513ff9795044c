"""Kind ``angle``: horizontal angles at a place from a back sight clockwise to a fore sight."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.geodetic import Angles
from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Ref, ResidualSpec, arcsec, degrees


@dataclass
class AngleObservations(Observations):
    """``at``, ``bs``, ``fs`` (M,) places; ``angle_rad``, ``sigma_rad`` (M,)."""

    kind: ClassVar[str] = "angle"
    at: list[str]
    bs: list[str]
    fs: list[str]
    angle_rad: np.ndarray
    sigma_rad: np.ndarray

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {b}-{a}-{f}" for r, (a, b, f) in enumerate(zip(self.at, self.bs, self.fs))]


class AngleKind(ObservationKind):
    name = "angle"
    title = "horizontal angle at a place, clockwise from the back sight to the fore sight"
    constrains = "the horizontal angle between two targets (independent of any circle orientation)"
    columns = (
        Column("at", "text", ("at", "station", "from"), True, "the instrument's place"),
        Column("bs", "text", ("bs", "back"), True, "back sight (the angle's zero)"),
        Column("fs", "text", ("fs", "fore"), True, "fore sight"),
        Column("angle", "angle", ("angle",), True, "horizontal angle, clockwise"),
        Column("sigma", "angle", ("sigma",), doc="standard deviation"),
    )
    options = (Option("sigma", "angle", "standard deviation where the file has none", positive=True),)
    residuals = ResidualSpec("angle", "rad", ("",), "computed minus observed angle")
    table_class = AngleObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        s = _rows.value_sigmas(t, opt["sigma"], "angle")
        obs = AngleObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("at"),
                                t.texts("bs"), t.texts("fs"), checked_values(t, "angle", "angle"), s)
        for r, trio in enumerate(zip(obs.at, obs.bs, obs.fs)):
            if len(set(trio)) < 3:
                raise obs.error(f"an angle needs three different places, got {', '.join(trio)}", r,
                                t.column_name("fs"))
        return obs

    def references(self, obs):
        return [Ref("at", "place", obs.at, "at"), Ref("bs", "place", obs.bs, "bs"), Ref("fs", "place", obs.fs, "fs")]

    def approximations(self, obs):
        from theograph.geodesy.approximate import WorldObservation

        return [WorldObservation("angle", a, None, float(v), bs=b, fs=f)
                for a, b, f, v in zip(obs.at, obs.bs, obs.fs, obs.angle_rad)]

    def families(self, obs, ctx):
        return [Angles(obs.at, obs.bs, obs.fs, obs.angle_rad, obs.sigma_rad, name=obs.name,
                       group=self.residuals.group, robust=ctx.robust(obs), labels=obs.labels())]

    def rows_for_writing(self, obs):
        header = ["at", "bs", "fs", "angle_deg", "sigma_arcsec"]
        cols = [obs.at, obs.bs, obs.fs, degrees(obs.angle_rad), arcsec(obs.sigma_rad)]
        return header, [list(r) for r in zip(*cols)]


KIND = AngleKind()
