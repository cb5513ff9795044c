"""Kind ``direction``: horizontal directions in sets, each set with its own orientation unknown.

A direction set is what a total station reads on its horizontal circle in one setup: the circle's zero has an
unknown azimuth, the set's *orientation*, estimated with the network.  Rows with the same ``from`` and ``set``
share one orientation (a vector variable ``ori:FROM:SET``); without a ``set`` column each station's rows in
the file are one set.  ``orientation = "station"`` instead reads the directions on a theodolite-camera
station's own circle: the station's ``orientation`` parameter is the set's orientation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.geodetic import Directions, azimuth_and_gradient
from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds._twopoint import FROM, TO
from theograph.kinds.base import (
    BuildContext,
    ObservationKind,
    Observations,
    Option,
    Ref,
    ResidualSpec,
    arcsec,
    degrees,
)
from theograph.units import wrap_pi, wrap_two_pi


@dataclass
class DirectionObservations(Observations):
    """``frm``, ``to`` (M,) places; ``set`` (M,) set names; ``direction_rad``, ``sigma_rad`` (M,);
    ``orientation``: 'set' or 'station'."""

    kind: ClassVar[str] = "direction"
    frm: list[str]
    to: list[str]
    set: list[str]
    direction_rad: np.ndarray
    sigma_rad: np.ndarray
    orientation: str = "set"

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {a} {b} set {s}" for r, (a, b, s) in
                enumerate(zip(self.frm, self.to, self.set))]

    def orientation_names(self) -> list[str]:
        if self.orientation == "station":
            return list(self.frm)
        return [f"ori:{a}:{s}" for a, s in zip(self.frm, self.set)]


class DirectionKind(ObservationKind):
    name = "direction"
    title = "horizontal directions read on a circle whose zero (the set's orientation) is unknown"
    constrains = "the horizontal angles between the targets of a set (not the azimuth: the orientation is free)"
    columns = (
        FROM, TO,
        Column("set", "text", ("set",), doc="set name (default: the entry's name); one orientation per from and set"),
        Column("direction", "angle", ("direction", "hz"), True, "horizontal circle reading"),
        Column("sigma", "angle", ("sigma",), doc="standard deviation"),
    )
    options = (
        Option("sigma", "angle", "standard deviation where the file has none", positive=True),
        Option("orientation", "text", "'set': one unknown per set; 'station': the theodolite-camera station's own "
               "orientation parameter", default="set", choices=("set", "station")),
    )
    residuals = ResidualSpec("direction", "rad", ("",), "computed minus observed direction")
    table_class = DirectionObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        s = _rows.value_sigmas(t, opt["sigma"], "angle")
        sets = [c or source.name for c in t.texts("set", required=False)] if t.has("set") else [source.name] * len(t)
        obs = DirectionObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("from"),
                                    t.texts("to"), sets, checked_values(t, "direction", "reading"), s, opt["orientation"] or "set")
        for r, (a, b) in enumerate(zip(obs.frm, obs.to)):
            if a == b:
                raise obs.error(f"a direction from {a!r} to itself", r, t.column_name("to"))
        return obs

    def references(self, obs):
        frm_what = "station" if obs.orientation == "station" else "place"
        return [Ref("from", frm_what, obs.frm, "from"), Ref("to", "place", obs.to, "to")]

    def prepare(self, obs, ctx):
        """One orientation variable per set, started at the circular mean of (azimuth - direction) over the
        set's rows at the starting coordinates."""
        if obs.orientation == "station":
            return
        prob = ctx.problem
        names = obs.orientation_names()
        for name in dict.fromkeys(names):
            if name in prob.by_name:
                continue
            rows = [r for r, n in enumerate(names) if n == name]
            d = np.array([_position(prob, obs.to[r]) - _position(prob, obs.frm[r]) for r in rows])
            az, _ = azimuth_and_gradient(d, obs.name)
            w = wrap_pi(az - obs.direction_rad[rows])
            w0 = float(np.arctan2(np.mean(np.sin(w)), np.mean(np.cos(w))))
            prob.add_vector(name, [w0], labels=[f"{name}.orientation"], units=["rad"])

    simulated_from_pairs = True

    def simulate(self, frm, to, sigma, problem, rng, name):
        """Directions of one set per station; each set's orientation (a vector in ``problem``, added here) is
        chosen so that its mean direction is 1 rad."""
        m = len(frm)
        obs = DirectionObservations("", name, "calibration", list(range(1, m + 1)), None, list(frm), list(to),
                                    [name] * m, np.ones(m), np.full(m, float(sigma)))
        self.prepare(obs, BuildContext(problem, None, "calibration"))
        raw = self.families(obs, BuildContext(problem, None, "calibration"))[0].evaluate(problem, jacobians=False).raw
        obs.direction_rad = wrap_two_pi(raw[:, 0] + 1.0 + rng.normal(0.0, sigma, m))
        return obs

    def approximations(self, obs):
        from theograph.geodesy.approximate import WorldObservation

        return [WorldObservation("direction", a, b, float(d), set_id=n)
                for a, b, d, n in zip(obs.frm, obs.to, obs.direction_rad, obs.orientation_names())]

    def families(self, obs, ctx):
        return [Directions(obs.frm, obs.to, obs.orientation_names(), obs.direction_rad, obs.sigma_rad,
                           name=obs.name, group=self.residuals.group, robust=ctx.robust(obs), labels=obs.labels())]

    def rows_for_writing(self, obs):
        header = ["from", "to", "set", "direction_deg", "sigma_arcsec"]
        cols = [obs.frm, obs.to, obs.set, degrees(obs.direction_rad), arcsec(obs.sigma_rad)]
        return header, [list(r) for r in zip(*cols)]


def _position(problem, name: str) -> np.ndarray:
    return problem.value(name)[:3]


KIND = DirectionKind()
