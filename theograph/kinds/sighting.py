"""Kind ``sighting``: a theodolite's own horizontal and vertical readings with the crosshair on a target."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.sighting import SightingFactors
from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Pointings, Ref, ResidualSpec, arcsec, degrees
from theograph.units import wrap_two_pi


@dataclass
class Sightings(Observations):
    """``station``, ``point``, ``face`` (M,) names; ``a_rad`` horizontal and ``e_rad`` elevation readings
    (M,) (from zenith readings V: E = 90 deg - V); ``sigma_a_rad``, ``sigma_e_rad`` (M,) reading sigmas;
    ``centring_sigma_m`` target centring noise."""

    kind: ClassVar[str] = "sighting"
    station: list[str]
    point: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    sigma_a_rad: np.ndarray
    sigma_e_rad: np.ndarray
    face: list[str]
    centring_sigma_m: float = 0.0

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {s} {p} {f}" for r, (s, p, f) in
                enumerate(zip(self.station, self.point, self.face))]


class SightingKind(ObservationKind):
    name = "sighting"
    title = "telescope readings Hz and V (or E) on a target, face left or right"
    constrains = ("the station's orientation, index error, collimation and trunnion tilt (both faces), and the "
                  "direction to the point")
    columns = (
        Column("station", "text", ("station",), True, "the station"),
        Column("point", "text", ("point",), True, "the target"),
        Column("hz", "angle", ("hz", "a"), True, "horizontal circle reading"),
        Column("v", "angle", ("v", "zenith", "e"), True, "zenith reading V (v_, zenith_) or elevation E (e_)"),
        Column("sigma_hz", "angle", ("sigma_hz", "sigma_a"), doc="horizontal reading sigma"),
        Column("sigma_v", "angle", ("sigma_v", "sigma_zenith", "sigma_e"), doc="vertical reading sigma"),
        Column("face", "text", ("face",), doc="left | right (checked against the vertical reading)"),
    )
    options = (
        Option("sigma_hz", "angle", "horizontal reading sigma where the file has none", positive=True),
        Option("sigma_v", "angle", "vertical reading sigma where the file has none", positive=True),
        Option("centring_sigma", "length", "target centring and pointing noise, added to every sighting"),
    )
    residuals = ResidualSpec("sighting", "rad", ("hz", "v"), "angular offset of the target from the line of sight")
    table_class = Sightings

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        a = checked_values(t, "hz", "reading")
        vert = checked_values(t, "v", "elevation_reading" if t.base("v") == "e" else "zenith_reading")
        e = vert if t.base("v") == "e" else math.pi / 2 - vert
        sa = _rows.sigmas(t, "sigma_hz", opt["sigma_hz"], "horizontal reading sigma", "sigma_hz_arcsec")
        se = _rows.sigmas(t, "sigma_v", opt["sigma_v"], "vertical reading sigma", "sigma_v_arcsec")
        return Sightings(t.path, source.name, source.role, t.lines, source.robust, t.texts("station"),
                         t.texts("point"), a, e, sa, se, _rows.faces(t, e, "vertical"), opt["centring_sigma"] or 0.0)

    def references(self, obs):
        return [Ref("station", "station", obs.station, "station"), Ref("point", "point", obs.point, "point")]

    def pointings(self, obs):
        m = len(obs)
        notes = []
        if obs.centring_sigma_m > 0:
            notes.append(f"centring_sigma = {obs.centring_sigma_m} m is not modelled (reading noise only)")
        return Pointings(np.arange(m), list(obs.station), [None] * m, list(obs.point), [None] * m, obs.a_rad,
                         obs.e_rad, np.full((m, 2), np.nan), np.zeros((m, 2)),
                         np.column_stack([obs.sigma_a_rad, obs.sigma_e_rad]), obs.labels(), notes)

    def families(self, obs, ctx):
        return [SightingFactors(obs.station, obs.point, obs.a_rad, obs.e_rad, obs.sigma_a_rad, obs.sigma_e_rad,
                                centring_sigma_m=obs.centring_sigma_m, name=obs.name, robust=ctx.robust(obs),
                                labels=obs.labels())]

    def rows_for_writing(self, obs):
        header = ["station", "point", "hz_deg", "zenith_deg", "sigma_hz_arcsec", "sigma_v_arcsec", "face"]
        # zenith readings as a theodolite shows them: face right in (180, 360) deg
        cols = [obs.station, obs.point, degrees(obs.a_rad), degrees(wrap_two_pi(np.pi / 2 - obs.e_rad)),
                arcsec(obs.sigma_a_rad),
                arcsec(obs.sigma_e_rad), obs.face]
        return header, [list(r) for r in zip(*cols)]


KIND = SightingKind()
