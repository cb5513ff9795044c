"""Shared machinery of the kinds that observe one value between two places (a station's rotation centre or a
point): horizontal and slope distances, zenith angles, azimuths, height differences."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds.base import BuildContext, ObservationKind, Observations, Option, Ref, arcsec, degrees
from theograph.units import from_internal, wrap_two_pi

FROM = Column("from", "text", ("from", "station"), True, "the instrument's place: a station or a point")
TO = Column("to", "text", ("to", "point"), True, "the target: a station or a point")
BAR_FROM = Column("from", "text", ("from", "station"), True, "one end of the bar: a point")
BAR_TO = Column("to", "text", ("to", "point"), True, "the other end of the bar: a point")
HEIGHTS = (Column("from_height", "length", ("from_height", "instrument_height"),
                  doc="instrument height above the from place"),
           Column("to_height", "length", ("to_height", "target_height"), doc="target height above the to place"))


@dataclass
class TwoPointObservations(Observations):
    """``frm``, ``to`` (M,) names of stations or points; ``value`` (M,) in rad or m; ``sigma`` (M,) same
    unit; ``from_dh``, ``to_dh`` (M,) m instrument and target heights along world z."""

    frm: list[str]
    to: list[str]
    value: np.ndarray
    sigma: np.ndarray
    from_dh: np.ndarray
    to_dh: np.ndarray

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {a} {b}" for r, (a, b) in enumerate(zip(self.frm, self.to))]


class TwoPointKind(ObservationKind):
    """A kind of one value between two places.  Subclasses set ``quantity`` ('angle' or 'length'), ``value``
    (the value column's base name), ``family`` (the factor family class), ``heights`` (whether instrument
    and target heights apply) and ``ppm`` (whether a sigma grows with the value)."""

    quantity = "length"
    value = "value"
    value_doc = ""
    family = None
    heights = False
    ppm = False
    positive = False
    circular = False  # values are angles around the full circle (azimuths), written in [0, 360) deg
    plausible = None  # the value's range in theograph.files.ranges.RANGES (default: 'angle' or 'length')
    ends = (FROM, TO)  # the two columns naming the places the value lies between

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.family is None:
            return
        cols = [*cls.ends, Column("value", cls.quantity, (cls.value,), True, cls.value_doc),
                Column("sigma", cls.quantity, ("sigma",), doc="standard deviation")]
        opts = [Option("sigma", cls.quantity, "standard deviation where the file has none", positive=True)]
        if cls.ppm:
            opts.append(Option("sigma_ppm", "ppm", "distance-proportional part of the sigma (mm/km)", default=0.0))
        if cls.heights:
            cols += list(HEIGHTS)
            opts += [Option("from_height", "length", "instrument height where the file has none", default=0.0),
                     Option("to_height", "length", "target height where the file has none", default=0.0)]
        cls.columns = tuple(cols)
        cls.options = tuple(opts)

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        v = checked_values(t, "value", self.plausible or self.quantity, positive=self.positive)
        s = _rows.value_sigmas(t, opt["sigma"], self.quantity)
        if self.ppm:
            s = s + (opt["sigma_ppm"] or 0.0) * 1e-6 * np.abs(v)
        m = len(t)
        dh = [np.zeros(m), np.zeros(m)]
        if self.heights:
            for k, slot in enumerate(("from_height", "to_height")):
                default = opt[slot] or 0.0
                dh[k] = t.values(slot, required=False, default=default) if t.has(slot) else np.full(m, default)
        obs = self.table_class(t.path, source.name, source.role, t.lines, source.robust, t.texts("from"),
                               t.texts("to"), v, s, dh[0], dh[1])
        for r, (a, b) in enumerate(zip(obs.frm, obs.to)):
            if a == b:
                raise obs.error(f"from and to are the same place {a!r}", r, t.column_name("to"))
        return obs

    simulated_from_pairs = True

    def simulate(self, frm, to, sigma, problem, rng, name):
        m = len(frm)
        obs = self.table_class("", name, "calibration", list(range(1, m + 1)), None, list(frm), list(to), np.ones(m),
                               np.full(m, float(sigma)), np.zeros(m), np.zeros(m))
        fam = self.families(obs, BuildContext(problem, None, "calibration"))[0]
        # raw = predicted - 1 for every value of these kinds (angles wrapped)
        value = fam.evaluate(problem, jacobians=False).raw[:, 0] + 1.0 + rng.normal(0.0, sigma, m)
        obs.value = wrap_two_pi(value) if self.circular else value
        return obs

    approximation = None  # the measurement in theograph.geodesy.approximate's terms, if it helps it

    def approximations(self, obs):
        if self.approximation is None:
            return []
        from theograph.geodesy.approximate import WorldObservation

        return [WorldObservation(self.approximation, a, b, float(v), from_dh=float(h0), to_dh=float(h1))
                for a, b, v, h0, h1 in zip(obs.frm, obs.to, obs.value, obs.from_dh, obs.to_dh)]

    def references(self, obs):
        return [Ref("from", "place", obs.frm, "from"), Ref("to", "place", obs.to, "to")]

    def families(self, obs, ctx):
        kw = {"from_dh": obs.from_dh, "to_dh": obs.to_dh} if self.heights else {}
        return [self.family(obs.frm, obs.to, obs.value, obs.sigma, name=obs.name, group=self.residuals.group,
                            robust=ctx.robust(obs), labels=obs.labels(), **kw)]

    def rows_for_writing(self, obs):
        if self.quantity == "angle":
            header = ["from", "to", f"{self.value}_deg", "sigma_arcsec"]
            cols = [obs.frm, obs.to, degrees(obs.value), arcsec(obs.sigma)]
        else:
            header = ["from", "to", f"{self.value}_m", "sigma_m"]
            cols = [obs.frm, obs.to, [float(v) for v in obs.value], [float(v) for v in obs.sigma]]
        if self.heights and (np.any(obs.from_dh) or np.any(obs.to_dh)):
            header += ["from_height_m", "to_height_m"]
            cols += [[float(from_internal(v, "m")) for v in obs.from_dh], [float(v) for v in obs.to_dh]]
        return header, [list(r) for r in zip(*cols)]
