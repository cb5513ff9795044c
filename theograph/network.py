"""Joint multi-station calibration: several stations, tie points, control, one graph, one solve, a datum.

A network problem holds several stations (theodolite-cameras, theodolites, total stations; each with its own
instrument parameters), cameras, unknown tie points seen by more than one station and, optionally,
surveyed control points with their covariance; images, telescope sightings, EDM distances and geodetic
observations (:mod:`theograph.factors.geodetic`) are its factor families.  :func:`adjust_network` gives it a
datum and solves it:

- ``control``: control point coordinates as observations with their covariance (:class:`PointPriors`);
- ``stations``: positions (and orientations) of chosen stations held fixed;
- ``free``: a free network: inner constraints (minimum norm of the corrections) on chosen points, default
  all estimated points, removing exactly the defect the data leave (:mod:`theograph.datum`);
- ``auto``: control if the problem has control or fixed points, else fixed stations if named, else free.

The result says which datum was used; covariances are given in it (for ``free``, the exact
inner-constraint covariances).  Datum-invariant quantities (residuals, s0, distances and angles between
points) do not depend on the choice; the tests check that.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.datum import InnerConstraints, datum_defect, with_inner_constraints
from theograph.errors import InputError, ObservabilityError
from theograph.factors.priors import PointPriors
from theograph.graph import Problem
from theograph.model.parameters import STATION_INDEX, Fixed
from theograph.solver import SolverSettings, solve

DATUM_KINDS = ("auto", "control", "stations", "free", "given")


@dataclass
class Datum:
    """How to fix the network.  ``kind`` one of :data:`DATUM_KINDS`; ``control``: name -> (xyz (3,) m,
    cov (3, 3) m^2 or sigma m) control point coordinates to add as priors; ``stations``: stations whose
    ``station_parameters`` are held at their current values; ``points``: datum points of a free network
    (default: every estimated point)."""

    kind: str = "auto"
    control: dict | None = None
    stations: tuple = ()
    station_parameters: tuple = ("x", "y", "z", "orientation")
    points: tuple | None = None

    def __post_init__(self):
        if self.kind not in DATUM_KINDS:
            raise InputError(f"datum must be one of {DATUM_KINDS}, got {self.kind!r}")


@dataclass
class NetworkResult:
    """``result`` (:class:`~theograph.solver.SolveResult`), the datum used (``datum_kind``, ``datum_text``),
    the inner constraints if any, and the statistics (global test, per-observation tests) if computed."""

    result: object
    datum_kind: str
    datum_text: str
    inner_constraints: InnerConstraints | None = None
    global_test: object = None
    statistics: object = None
    notes: list = field(default_factory=list)

    def summary(self) -> str:
        r = self.result
        lines = [f"datum: {self.datum_text}",
                 f"{r.n_rows} residual rows, {r.n_parameters} parameters, {r.dof} degrees of freedom, "
                 f"s0 = {r.sigma0:.4g}"]
        if self.global_test is not None:
            lines.append(self.global_test.text())
        if self.statistics is not None:
            flagged = self.statistics.flagged("w")
            lines.append(f"{flagged.size} observation row(s) fail Baarda's w-test at alpha "
                         f"{self.statistics.alpha:g}")
            if flagged.size:
                lines.append(self.statistics.table(flagged, limit=10))
        return "\n".join(lines + self.notes)


def build_network(stations: dict, points: dict, families: list, cameras: dict | None = None,
                  fixed_points=(), mounts: dict | None = None) -> Problem:
    """A network problem: ``stations`` name -> :class:`ParameterSet`, ``cameras`` name -> (ParameterSet,
    distortion), ``mounts`` (station, camera) -> mount ParameterSet, ``points`` name -> approximate world
    coordinates (3,) m (``fixed_points`` held constant), ``families`` the observation families."""
    p = Problem()
    for name, ps in stations.items():
        p.add_station(name, ps)
    for (st, cam), ps in (mounts or {}).items():
        p.add_mount(st, cam, ps)
    for name, (ps, dist) in (cameras or {}).items():
        p.add_camera(name, ps, dist)
    for name, xyz in points.items():
        p.add_point(name, xyz, fixed=name in fixed_points)
    for f in families:
        p.add_family(f)
    return p


def _has_control(problem) -> bool:
    if any(f.group == "control" and len(f) for f in problem.families):
        return True
    return any(v.kind == "point" and v.dim == 0 for v in problem.variables)


def adjust_network(problem: Problem, datum: Datum | str = "auto", settings: SolverSettings | None = None,
                   statistics: bool = True, alpha: float = 0.001) -> NetworkResult:
    """Give ``problem`` a datum, solve it, and compute the adjustment statistics."""
    datum = Datum(datum) if isinstance(datum, str) else datum
    kind = datum.kind
    if kind == "auto":
        kind = ("control" if (datum.control or _has_control(problem)) else "stations" if datum.stations
                else "free")
    notes = []
    ic = None
    if kind == "control":
        if datum.control:
            names = list(datum.control)
            xyz = np.array([np.asarray(datum.control[n][0], float) for n in names])
            covs = []
            for n in names:
                c = np.asarray(datum.control[n][1], float)
                covs.append(c if c.ndim == 2 else np.diag(np.broadcast_to(c, (3,)) ** 2))
            problem.add_family(PointPriors(names, xyz, np.stack(covs), name="control points"))
        if not _has_control(problem):
            raise InputError("datum 'control' needs control points: give Datum(control={...}) or control priors")
        text = "control points: " + ", ".join(
            [f"{f.name} ({len(f)})" for f in problem.families if f.group == "control"]
            + [f"{v.name} fixed" for v in problem.variables if v.kind == "point" and v.dim == 0])
    elif kind == "stations":
        if not datum.stations:
            raise InputError("datum 'stations' needs the names of the stations to hold fixed")
        for s in datum.stations:
            v = problem[s]
            if v.kind != "station":
                raise InputError(f"datum station {s!r} is a {v.kind}, not a station")
            for par in datum.station_parameters:
                if par not in STATION_INDEX:
                    raise InputError(f"unknown station parameter {par!r}")
                v.mask[STATION_INDEX[par]] = False
                if v.params is not None:
                    v.params.states[par] = Fixed()
        problem.invalidate()
        text = f"fixed stations: {', '.join(datum.stations)} ({', '.join(datum.station_parameters)} held)"
    elif kind == "free":
        pts = list(datum.points) if datum.points is not None else [
            v.name for v in problem.variables if v.kind == "point" and v.dim > 0]
        if not pts:
            raise InputError("a free network needs datum points; the problem has no estimated points")
        ev = problem.evaluate(jacobians=True, robust=False)
        defect = datum_defect(problem, ev)
        if defect.size == 0:
            notes.append("the network has no datum defect; no inner constraints were needed")
            text = "as given (no datum defect)"
        else:
            ic = problem.add_family(InnerConstraints(problem, defect, pts, ev))
            text = ic.describe()
    else:
        text = "as given"
    if kind != "free":
        defect = datum_defect(problem)
        if defect.size:
            raise ObservabilityError(
                f"the datum ({text}) leaves the network free to move: {', '.join(defect.names)} "
                f"({defect.size} condition(s)) are not fixed; add control, fix more, or use a free network")
    res = solve(problem, settings or SolverSettings())
    res = with_inner_constraints(res)
    out = NetworkResult(res, kind, text, ic, notes=notes)
    if statistics and res.dof > 0 and res.marginals is not None:
        from theograph.statistics import global_test, observation_statistics

        out.global_test = global_test(res)
        out.statistics = observation_statistics(res, alpha=alpha)
    return out
