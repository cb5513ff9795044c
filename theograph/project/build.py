"""From a validated project to a :class:`theograph.graph.Problem`.

``role="calibration"`` (what ``theograph calibrate`` solves): the project's stations and cameras with their
parameter states, control points (fixed, or estimated under their surveyed covariance), tie points as
unknowns, and one factor family per observation file of that role.

``role="intersection"``: the stations and cameras of a calibration (a result file read by
:func:`theograph.results.load_calibration`, or a finished :class:`~theograph.solver.SolveResult`), all
held fixed, and the points of the intersection files as unknowns: the targets' coordinates and their
covariances, with the calibration's own uncertainty neglected.

Unknown points start at the least-squares intersection of their rays (or ray and distance), computed
from the starting values of the stations (the project's, or the calibration's); ``[points]`` in the
project file may give approximate coordinates instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError, ObservabilityError
from theograph.factors.distance import DistanceFactors
from theograph.factors.priors import PointPriors, ReadingPriors
from theograph.factors.projection import ProjectionFactors
from theograph.factors.sighting import SightingFactors
from theograph.graph import Problem
from theograph.model import camera_pose, world_from_telescope
from theograph.model.parameters import INTRINSIC_INDEX, STATION_INDEX, ParameterSet, mount_name
from theograph.project.model import Project
from theograph.robust import kernel

_XYZ = [STATION_INDEX["x"], STATION_INDEX["y"], STATION_INDEX["z"]]


@dataclass
class Built:
    """A problem and what it was built from: ``tie_points`` are the unknown points (not control);
    ``mounts`` the mount variables as (station, camera) by name."""

    problem: Problem
    role: str
    stations: list[str]
    cameras: list[str]
    control_points: list[str]
    tie_points: list[str]
    families: list[str] = field(default_factory=list)
    mounts: dict[str, tuple[str, str]] = field(default_factory=dict)
    unused_stations: list[str] = field(default_factory=list)  # in the project, but without observations

    @property
    def station_cameras(self) -> dict[str, list[str]]:
        out: dict[str, list[str]] = {}
        for st, cam in self.mounts.values():
            out.setdefault(st, []).append(cam)
        return out


def _calibration_sets(calibration):
    """(stations, mounts {name: (station, camera, ParameterSet)}, cameras, distortion) from a Calibration or
    a Result."""
    from theograph.result import Result

    if not isinstance(calibration, Result):
        return calibration.stations, calibration.mounts, calibration.cameras, calibration.distortion
    prob = calibration.problem
    st, mt, cam, dist = {}, {}, {}, {}
    for v in prob.variables:
        if v.kind not in ("station", "mount", "camera"):
            continue
        ps = ParameterSet(v.params.specs, prob.value(v).copy(), dict(v.params.states))
        if v.kind == "station":
            st[v.name] = ps
        elif v.kind == "mount":
            s, _, c = v.name.partition("/")
            mt[v.name] = (s, c, ps)
        else:
            cam[v.name] = ps
            dist[v.name] = v.distortion
    return st, mt, cam, dist


def build_problem(project: Project, role: str = "calibration", calibration=None) -> Built:
    """The adjustment problem of the project's ``role`` observations (see the module docstring)."""
    observations = project.observations_for(role)
    if not observations:
        raise InputError(f"the project {project.name!r} has no observation files with role = {role!r}")
    used_stations = sorted({s for o in observations for s in o.station}, key=list(project.stations).index)
    prob = Problem()
    pairs = list(dict.fromkeys((s, c) for o in observations if o.kind == "image" for s, c in zip(o.station, o.camera)))
    used_cameras = sorted({c for _, c in pairs}, key=list(project.cameras).index)
    mounts = {mount_name(s, c): (s, c) for s, c in pairs}
    if role == "intersection":
        if calibration is None:
            raise InputError("an intersection needs a calibration (a result file of 'theograph calibrate')")
        cal_st, cal_mt, cal_cam, cal_dist = _calibration_sets(calibration)
        for s in used_stations:
            if s not in cal_st:
                raise InputError(f"station {s!r} is not in the calibration (it has {', '.join(cal_st) or 'none'})")
            prob.add_station(s, cal_st[s].copy().fix(*cal_st[s].names))
        for name, (s, c) in mounts.items():
            if name not in cal_mt:
                raise InputError(f"camera {c!r} on station {s!r} is not in the calibration (it has the mounts "
                                 f"{', '.join(cal_mt) or 'none'})")
            ps = cal_mt[name][2]
            prob.add_mount(s, c, ps.copy().fix(*ps.names))
        for c in used_cameras:
            if c not in cal_cam:
                raise InputError(f"camera {c!r} is not in the calibration (it has {', '.join(cal_cam) or 'none'})")
            prob.add_camera(c, cal_cam[c].copy().fix(*cal_cam[c].names), cal_dist.get(c, "brown"))
    else:
        for s in used_stations:
            prob.add_station(s, project.stations[s].params.copy())
        for name, (s, c) in mounts.items():
            prob.add_mount(s, c, project.stations[s].mounts[c].copy())
        for c in used_cameras:
            cam = project.cameras[c]
            prob.add_camera(c, cam.params.copy(), cam.distortion)
    # points
    observed = []
    for o in observations:
        for p in o.point:
            if p not in observed:
                observed.append(p)
    control = project.control
    cidx = control.index() if control is not None else {}
    control_names = [p for p in observed if p in cidx]
    tie = [p for p in observed if p not in cidx]
    for p in control_names:
        i = cidx[p]
        prob.add_point(p, control.xyz_m[i], fixed=bool(control.fixed[i]))
    start = initial_points(project, prob, observations, tie)
    for p in tie:
        prob.add_point(p, start[p])
    built = Built(prob, role, used_stations, used_cameras, control_names, tie, mounts=mounts,
                  unused_stations=[s for s in project.stations if s not in used_stations])
    prior = [p for p in control_names if not control.fixed[cidx[p]]]
    if prior:
        idx = [cidx[p] for p in prior]
        prob.add_family(PointPriors(prior, control.xyz_m[idx], control.cov_m2[idx], name="control points",
                                    labels=[f"{_base(control.path)}:{control.lines[i]} {p}" for p, i in zip(prior, idx)]))
        built.families.append("control points")
    for o in observations:
        for fam in _families(prob, o):
            prob.add_family(fam)
            built.families.append(fam.name)
    return built


def _base(path: str) -> str:
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def _robust(o):
    return None if o.robust is None else kernel(o.robust[0], o.robust[1])


def _families(problem: Problem, o) -> list:
    if o.kind == "image":
        cams = list(o.camera)
        if o.reading_sigma_rad is None:
            return [ProjectionFactors(o.station, cams, o.point, o.a_rad, o.e_rad, o.uv_px, o.sigma_px, name=o.name,
                                      robust=_robust(o), labels=o.labels())]
        # Encoder noise is one error per image, shared by all points of that image: the readings of each
        # image are a variable, observed once (errors in variables), not noise added to every point.
        per_row = [f"{o.name}:{s}/{c}/{i}" for s, c, i in zip(o.station, o.camera, o.image)]
        first: dict[str, int] = {}
        for row, name in enumerate(per_row):
            first.setdefault(name, row)
        rows = np.array(list(first.values()), int)
        for name, row in first.items():
            problem.add_readings(name, o.a_rad[row], o.e_rad[row])
        priors = ReadingPriors(list(first), o.a_rad[rows], o.e_rad[rows], o.reading_sigma_rad[rows],
                               name=f"{o.name} encoder readings")
        return [priors, ProjectionFactors(o.station, cams, o.point, o.a_rad, o.e_rad, o.uv_px, o.sigma_px,
                                          readings=per_row, name=o.name, robust=_robust(o), labels=o.labels())]
    if o.kind == "sighting":
        return [SightingFactors(o.station, o.point, o.a_rad, o.e_rad, o.sigma_a_rad, o.sigma_e_rad,
                                centring_sigma_m=o.centring_sigma_m, name=o.name, robust=_robust(o),
                                labels=o.labels())]
    return [DistanceFactors(o.station, o.point, o.dist_m, o.sigma_m, name=o.name, robust=_robust(o),
                            labels=o.labels())]


# ----------------------------------------------------------------------------------- starting values
def rays(problem: Problem, o) -> tuple[np.ndarray, np.ndarray]:
    """Origins (M, 3) and unit directions (M, 3), world frame, of the rays of image or sighting rows ``o``
    at the problem's current station (mount and camera) values.  Image rays ignore lens distortion."""
    st = np.stack([problem.value(s) for s in o.station])
    if o.kind == "sighting":
        R = world_from_telescope(st, o.a_rad, o.e_rad)
        return st[:, _XYZ], R[:, :, 2]
    mt = np.stack([problem.value(mount_name(s, c)) for s, c in zip(o.station, o.camera)])
    cam = np.stack([problem.value(c)[:4] for c in o.camera])
    R_wc, p_wc = camera_pose(st, mt, o.a_rad, o.e_rad)
    f = cam[:, INTRINSIC_INDEX["focal_px"]]
    x = (o.uv_px[:, 0] - cam[:, INTRINSIC_INDEX["cx_px"]]) / f
    y = (o.uv_px[:, 1] - cam[:, INTRINSIC_INDEX["cy_px"]]) / (f * cam[:, INTRINSIC_INDEX["aspect"]])
    d = np.einsum("nij,nj->ni", R_wc, np.column_stack([x, y, np.ones_like(x)]))
    return p_wc, d / np.linalg.norm(d, axis=1, keepdims=True)


def initial_points(project: Project, problem: Problem, observations, names) -> dict[str, np.ndarray]:
    """Starting coordinates (3,) m of the unknown points ``names``: from ``[points]`` when given, else
    intersected from the rays of ``observations``.  Raises ObservabilityError for a point that its
    observations cannot fix (one ray and no distance, or parallel rays)."""
    out = {}
    approx = project.approximate
    if approx is not None:
        for n, xyz in zip(approx.names, approx.xyz_m):
            if n in names:
                out[n] = np.asarray(xyz, float)
    todo = [n for n in names if n not in out]
    if not todo:
        return out
    want = set(todo)
    A = {n: np.zeros((3, 3)) for n in todo}
    b = {n: np.zeros(3) for n in todo}
    count = {n: 0 for n in todo}
    where: dict[str, str] = {}
    dist = {}
    for o in observations:
        if o.kind == "distance":
            for s, p, dm in zip(o.station, o.point, o.dist_m):
                dist.setdefault((s, p), float(dm))
    polar: dict[str, list[np.ndarray]] = {n: [] for n in todo}
    for o in observations:
        if o.kind == "distance":
            continue
        sel = [i for i, p in enumerate(o.point) if p in want]
        if not sel:
            continue
        origin, d = rays(problem, o)
        for i in sel:
            p = o.point[i]
            P = np.eye(3) - np.outer(d[i], d[i])
            A[p] += P
            b[p] += P @ origin[i]
            count[p] += 1
            where.setdefault(p, f"{_base(o.path)} line {o.lines[i]}")
            if (o.station[i], p) in dist:
                # ray plus distance (polar point): good even where rays from two stations are nearly parallel
                polar[p].append(origin[i] + d[i] * dist[(o.station[i], p)])
    for p in todo:
        if count[p] == 0:
            raise ObservabilityError(f"point {p!r} has only distances and no directions; it cannot be located")
        if polar[p]:
            out[p] = np.mean(polar[p], axis=0)
            continue
        w = np.linalg.eigvalsh(A[p])
        if count[p] >= 2 and w[0] > 1e-8 * count[p]:
            out[p] = np.linalg.solve(A[p], b[p])
            continue
        why = "only one ray" if count[p] < 2 else "only parallel rays"
        raise ObservabilityError(f"point {p!r} ({where[p]}) has {why} and no distance: it cannot be located; "
                                 "observe it from a second station or give its coordinates as control")
    return out
