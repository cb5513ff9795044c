"""Kind ``gnss-vector``: GNSS baselines, coordinate differences between two places with a 3x3 covariance.

A baseline is ``p_to - p_from`` between the antenna reference points (``from_height``/``to_height`` above
the places, along world z).  Components are in the local frame (east, north, up; ``frame = "local"``) or
geocentric dX, dY, dZ (``frame = "ecef"``, as GNSS software exports them), rotated with their covariance into
the project's local frame (which then needs a ``[frame]``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.geodetic import Vectors
from theograph.files.csvfile import Column
from theograph.files.ranges import checked_values
from theograph.kinds import _rows
from theograph.kinds._twopoint import FROM, HEIGHTS, TO
from theograph.kinds.base import BuildContext, ObservationKind, Observations, Option, Ref, ResidualSpec

_AXES = ("x", "y", "z")


@dataclass
class GnssVectorObservations(Observations):
    """``frm``, ``to`` (M,); ``d_m`` (M, 3) local frame; ``cov_m2`` (M, 3, 3); ``from_dh``, ``to_dh`` (M,) m."""

    kind: ClassVar[str] = "gnss-vector"
    frm: list[str]
    to: list[str]
    d_m: np.ndarray
    cov_m2: np.ndarray
    from_dh: np.ndarray
    to_dh: np.ndarray

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {a} {b}" for r, (a, b) in enumerate(zip(self.frm, self.to))]


class GnssVectorKind(ObservationKind):
    name = "gnss-vector"
    aliases = ("vector",)
    title = "GNSS baselines dx, dy, dz between two places, with their 3x3 covariance"
    constrains = "the relative position of the two places (scale and orientation of the network)"
    columns = (
        FROM, TO,
        Column("dx", "length", ("dx",), True, "x (east, or ECEF X) component of p_to - p_from"),
        Column("dy", "length", ("dy",), True, "y (north, or ECEF Y) component"),
        Column("dz", "length", ("dz",), True, "z (up, or ECEF Z) component"),
        *_rows.covariance_columns(_AXES, "baseline"),
        *HEIGHTS,
    )
    options = (
        Option("sigma", "length", "sigma of every component where the file has none", positive=True),
        Option("frame", "text", "the components' frame", default="local", choices=("local", "ecef")),
    )
    residuals = ResidualSpec("gnss", "m", _AXES, "computed minus observed baseline (local frame)")
    table_class = GnssVectorObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        d = np.column_stack([checked_values(t, c, "coordinate") for c in ("dx", "dy", "dz")])
        cov = _rows.covariances(t, _AXES, source.options["sigma"])
        if (source.options["frame"] or "local") == "ecef":
            if source.frame is None:
                raise source.entry_error("ECEF baselines need a [frame] (crs and origin) to reach the local frame",
                                         "frame")
            R = source.frame.frame.R_local_ecef
            d = d @ R.T
            cov = R @ cov @ R.T
        m = len(t)
        dh = [t.values(s, required=False, default=0.0) if t.has(s) else np.zeros(m) for s in ("from_height", "to_height")]
        obs = GnssVectorObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("from"),
                                     t.texts("to"), d, cov, dh[0], dh[1])
        for r, (a, b) in enumerate(zip(obs.frm, obs.to)):
            if a == b:
                raise obs.error(f"a baseline from {a!r} to itself", r, t.column_name("to"))
        return obs

    def references(self, obs):
        return [Ref("from", "place", obs.frm, "from"), Ref("to", "place", obs.to, "to")]

    simulated_from_pairs = True

    def simulate(self, frm, to, sigma, problem, rng, name):
        m = len(frm)
        cov = np.broadcast_to(np.eye(3) * float(sigma) ** 2, (m, 3, 3)).copy()
        obs = GnssVectorObservations("", name, "calibration", list(range(1, m + 1)), None, list(frm), list(to),
                                     np.zeros((m, 3)), cov, np.zeros(m), np.zeros(m))
        raw = self.families(obs, BuildContext(problem, None, "calibration"))[0].evaluate(problem, jacobians=False).raw
        obs.d_m = raw + rng.normal(0.0, sigma, (m, 3))
        return obs

    def offsets(self, obs):
        up = np.zeros((len(obs), 3))
        up[:, 2] = obs.to_dh - obs.from_dh
        return list(zip(obs.frm, obs.to, obs.d_m - up))

    def approximations(self, obs):
        from theograph.geodesy.approximate import WorldObservation

        return [WorldObservation("vector", a, b, d) for a, b, d in self.offsets(obs)]

    def families(self, obs, ctx):
        return [Vectors(obs.frm, obs.to, obs.d_m, cov_m2=obs.cov_m2, from_dh=obs.from_dh, to_dh=obs.to_dh,
                        name=obs.name, group=self.residuals.group, robust=ctx.robust(obs), labels=obs.labels())]

    def rows_for_writing(self, obs):
        head, cov = _rows.covariance_rows(obs.cov_m2, _AXES)
        header = ["from", "to", "dx_m", "dy_m", "dz_m"] + head + ["from_height_m", "to_height_m"]
        return header, [[a, b, *map(float, d), *c, float(h0), float(h1)] for a, b, d, c, h0, h1 in
                        zip(obs.frm, obs.to, obs.d_m, cov, obs.from_dh, obs.to_dh)]


KIND = GnssVectorKind()
