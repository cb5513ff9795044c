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

import functools
from dataclasses import dataclass, field

import numpy as np

from theograph import kinds
from theograph.errors import GeometryError, InputError, ObservabilityError
from theograph.factors.priors import PointPriors
from theograph.graph import Problem
from theograph.kinds.base import basename
from theograph.model import camera_pose, world_from_telescope
from theograph.model.parameters import INTRINSIC_INDEX, STATION_INDEX, ParameterSet, mount_name
from theograph.project.model import Project, held_as_a_place
from theograph.units import deg_from_rad, rad_from_deg

_XYZ = [STATION_INDEX["x"], STATION_INDEX["y"], STATION_INDEX["z"]]
_MISFIT_RAD = float(rad_from_deg(10.0))  # a given pose whose rays miss the points by more does not fit its image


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
    starts: object = None  # theograph.project.starting.Starts of a calibration: how its starting values were found
    warnings: list[str] = field(default_factory=list)  # what the build found suspicious (a misnamed point)
    notes: list[str] = field(default_factory=list)  # what the user should know (control observed by nothing)
    poses: list[str] = field(default_factory=list)  # the free images' pose variables
    start_notes: list = field(default_factory=list)  # StartNote: where the free images' poses started
    # what the build found suspicious about the start (a given pose off its images): a doubt about the
    # starting values, not about a solution that converged plausibly from them
    start_warnings: list[str] = field(default_factory=list)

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


def _used(project: Project, observations):
    """(stations, mounts {name: (station, camera)}, cameras, points, pointed) the observations name, in
    project order (stations, cameras) and order of first appearance (mounts, points); ``pointed``: the
    stations whose readings something observes (images, sightings), not only their position."""
    stations, points, pointed, named_cameras = set(), {}, set(), set()
    pairs: dict[tuple[str, str], None] = {}
    for o in observations:
        kind = kinds.kind_of(o)
        for ref in kind.references(o):
            for n in ref.names:
                if ref.what == "station" or (ref.what in ("place", "variable") and n in project.stations):
                    stations.add(n)
                    if ref.what != "place":
                        pointed.add(n)
                elif ref.what in ("point", "place"):
                    points.setdefault(n, None)
                elif ref.what == "camera":
                    named_cameras.add(n)
        for pair in kind.mounts(o):
            pairs.setdefault(pair, None)
            stations.add(pair[0])
    order = list(project.stations)
    used_stations = sorted(stations, key=order.index)
    used_cameras = sorted({c for _, c in pairs} | named_cameras, key=list(project.cameras).index)
    pointed |= {s for s, _ in pairs}
    return used_stations, {mount_name(s, c): (s, c) for s, c in pairs}, used_cameras, list(points), pointed


def build_problem(project: Project, role: str = "calibration", calibration=None, starts=None) -> Built:
    """The adjustment problem of the project's ``role`` observations (see the module docstring).  A
    calibration starts from ``starts`` (:class:`theograph.project.starting.Starts`; default: the values the
    project gives, the others computed by :func:`theograph.project.starting.starting_values`)."""
    if not project.observations_for(role):
        raise InputError(f"the project {project.name!r} has no observation files with role = {role!r}")
    if role != "intersection":
        from theograph.project.starting import starting_values

        starts = starts if starts is not None else starting_values(project, role)
        project = starts.project
    observations = project.observations_for(role)
    used_stations, mounts, used_cameras, observed, pointed = _used(project, observations)
    prob = Problem()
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
            spec = project.stations[s]
            prob.add_station(s, spec.params.copy() if s in pointed else held_as_a_place(spec.params, spec.stated))
        for name, (s, c) in mounts.items():
            prob.add_mount(s, c, project.stations[s].mounts[c].copy())
        for c in used_cameras:
            cam = project.cameras[c]
            prob.add_camera(c, cam.params.copy(), cam.distortion)
    # points
    control = project.control
    cidx = control.index() if control is not None else {}
    control_names = [p for p in observed if p in cidx]
    tie = [p for p in observed if p not in cidx]
    for p in control_names:
        i = cidx[p]
        prob.add_point(p, control.xyz_m[i], fixed=bool(control.fixed[i]))
    # the stations' lines of sight, made and intersected once (when first needed) for both starts
    sight = functools.cache(lambda: station_rays(prob, observations))
    bundle = _free_images_start(project, prob, observations, tie, control_names, sight)
    start = initial_points(project, prob, observations, tie, located=bundle.points if bundle else None,
                           sightings=sight)
    for p in tie:
        prob.add_point(p, start[p])
    built = Built(prob, role, used_stations, used_cameras, control_names, tie, mounts=mounts,
                  unused_stations=[s for s in project.stations if s not in used_stations], starts=starts,
                  **(_unobserved_control(project, tie, control_names) if role != "intersection" else {}))
    prior = [p for p in control_names if not control.fixed[cidx[p]]]
    if prior:
        idx = [cidx[p] for p in prior]
        prob.add_family(PointPriors(prior, control.xyz_m[idx], control.cov_m2[idx], name="control points",
                                    labels=[f"{basename(control.path)}:{control.lines[i]} {p}" for p, i in
                                            zip(prior, idx)]))
        built.families.append("control points")
    ctx = kinds.BuildContext(prob, project, role)
    if bundle is not None:
        built.poses = list(bundle.poses)
        _add_poses(project, built, bundle, observations)
    for o in observations:
        kinds.kind_of(o).prepare(o, ctx)
    for o in observations:
        kind = kinds.kind_of(o)
        for fam in kind.families(o, ctx):
            fam.kind = kind.name
            prob.add_family(fam)
            built.families.append(fam.name)
    if role != "intersection" and project.datum.kind == "free":
        try:
            _free_network(project, built)
        except GeometryError as exc:  # evaluated at the start: a given pose that does not fit shows here
            if not built.warnings + built.start_warnings:
                raise
            raise GeometryError(f"{exc}; {'; '.join(built.warnings + built.start_warnings)}") from None
    return built


def _free_network(project: Project, built: Built) -> None:
    """Inner constraints (:class:`theograph.datum.InnerConstraints`) on the datum points of ``[datum]``: they
    remove exactly the similarity transformations the data leave free (with ``scale``: checked as stated)."""
    from theograph.datum import InnerConstraints, datum_defect

    spec, prob = project.datum, built.problem
    points = list(spec.points) if spec.points is not None else [v.name for v in prob.variables
                                                               if v.kind == "point" and v.dim > 0]
    doc, path = spec.where
    fixed = [p for p in points if prob[p].dim == 0]
    if fixed:
        raise doc.error(f"datum point(s) {', '.join(fixed)} are fixed control points: a free network's datum "
                        "points are estimated", path + ("points",))
    ev = prob.evaluate(jacobians=True, robust=False)
    defect = datum_defect(prob, ev)
    if spec.scale == "free" and "scale" not in defect.names:
        raise doc.error("scale = \"free\", but the data (scale bars, distances) determine the scale; use "
                        "\"auto\" or \"observed\"", path + ("scale",))
    if spec.scale == "observed" and "scale" in defect.names:
        raise doc.error("scale = \"observed\", but nothing observes the scale: add a scale bar or a distance, or "
                        "use \"auto\"", path + ("scale",))
    if defect.size == 0:
        from theograph.factors.pose_prior import PoseCentrePriors, PoseRotationPriors

        under_prior = {i for f in prob.families if isinstance(f, (PoseCentrePriors, PoseRotationPriors)) for i in f.images}
        held = [i for i in built.poses if prob[i].dim < 6 or i in under_prior]
        why = (["control"] if built.control_points or not held else []) + (
            [f"the poses [poses] holds or puts under a prior ({', '.join(held)})"] if held else [])
        built.notes.append(f"[datum] type = \"free\": the network has no datum defect ({' and '.join(why)} "
                           f"{'fix' if len(why) > 1 or held else 'fixes'} it); no inner constraints were needed")
        return
    if spec.scale == "auto" and "scale" in defect.names:
        # said once, in words: the lengths of the result are not metres (the datum line names 'scale' only)
        built.warnings.append("nothing observes the scale of this free network (no control point, scale bar or "
                              "distance): its lengths are in the arbitrary unit of its starting values, not metres; "
                              "add a scale bar (kind scale-bar) or control points, or state scale = \"free\" in "
                              "[datum] if no scale is wanted")
    ic = prob.add_family(InnerConstraints(prob, defect, points, ev))
    built.families.append(ic.name)


# ----------------------------------------------------------------------------------- starting values
def rays(problem: Problem, pt) -> tuple[np.ndarray, np.ndarray]:
    """Origins (K, 3) and unit directions (K, 3), world frame, of the lines of sight ``pt``
    (:class:`~theograph.kinds.base.Pointings`) at the problem's current station, mount and camera values:
    the telescope's for rows without a camera, the camera's (lens distortion ignored) for the others."""
    k = len(pt)
    st = np.stack([problem.value(s) for s in pt.station]).reshape(k, -1)
    origin = st[:, _XYZ].copy()
    R = world_from_telescope(st, pt.a_rad, pt.e_rad)
    d = R[:, :, 2].copy()
    cam_rows = np.array([c is not None for c in pt.camera], bool)
    if np.any(cam_rows):
        sel = np.flatnonzero(cam_rows)
        mt = np.stack([problem.value(mount_name(pt.station[i], pt.camera[i])) for i in sel])
        cam = np.stack([problem.value(pt.camera[i])[:4] for i in sel])
        R_wc, p_wc = camera_pose(st[sel], mt, pt.a_rad[sel], pt.e_rad[sel])
        f = cam[:, INTRINSIC_INDEX["focal_px"]]
        x = (pt.uv_px[sel, 0] - cam[:, INTRINSIC_INDEX["cx_px"]]) / f
        y = (pt.uv_px[sel, 1] - cam[:, INTRINSIC_INDEX["cy_px"]]) / (f * cam[:, INTRINSIC_INDEX["aspect"]])
        dc = np.einsum("nij,nj->ni", R_wc, np.column_stack([x, y, np.ones_like(x)]))
        origin[sel], d[sel] = p_wc, dc / np.linalg.norm(dc, axis=1, keepdims=True)
    return origin, d


@dataclass
class StationRays:
    """The stations' lines of sight of a set of observations (:func:`station_rays`) and their least-squares
    intersection per point.

    Rows (K): ``station``, ``point`` names, ``origin`` (K, 3) m and unit ``direction`` (K, 3) in the world frame
    (:func:`rays`), ``group`` (K,) each row's index into ``names``.  Points (n): ``names`` in order of first
    appearance, ``xyz`` (n, 3) m their intersections (NaN where the rays do not determine one), ``angle`` (n,)
    rad the widest angle between two of a point's rays, ``normal`` (n, 3, 3) the sum of its rays' projections
    ``I - d d^T`` (:func:`theograph.starting.bundle.ray_normal_equations`), ``count`` (n,) its rays,
    ``first`` (n,) the row of its first ray; ``blocks`` the (observations, their rows) the rows come from, one
    after the other."""

    station: list[str]
    point: list[str]
    origin: np.ndarray
    direction: np.ndarray
    group: np.ndarray
    names: list[str]
    xyz: np.ndarray
    angle: np.ndarray
    normal: np.ndarray
    count: np.ndarray
    first: np.ndarray
    blocks: list[tuple]

    def where(self, j: int) -> str:
        """Where point ``j``'s first ray is (file and line)."""
        k = int(self.first[j])
        for o, rows in self.blocks:
            if k < len(rows):
                return o.where(int(rows[k]))
            k -= len(rows)
        raise IndexError(j)


def station_rays(problem: Problem, observations) -> StationRays:
    """The lines of sight of ``observations`` (:meth:`~theograph.kinds.base.ObservationKind.pointings`) at the
    problem's current station, mount and camera values, intersected per point (:class:`StationRays`)."""
    from theograph.starting.bundle import intersect_rays, ray_normal_equations

    origin, direction, station, point, blocks = [np.zeros((0, 3))], [np.zeros((0, 3))], [], [], []
    for o in observations:
        pt = kinds.kind_of(o).pointings(o)
        if pt is not None and len(pt):
            org, d = rays(problem, pt)
            origin.append(org)
            direction.append(d)
            station += list(pt.station)
            point += list(pt.point)
            blocks.append((o, pt.rows))
    names = list(dict.fromkeys(point))
    index = {n: j for j, n in enumerate(names)}
    group = np.array([index[p] for p in point], int)
    origin, direction = np.vstack(origin), np.vstack(direction)
    normal = ray_normal_equations(origin, direction, group, len(names))
    xyz, angle = intersect_rays(origin, direction, group, len(names), normal)
    _, first = np.unique(group, return_index=True)
    return StationRays(station, point, origin, direction, group, names, xyz, angle, normal[0],
                       np.bincount(group, minlength=len(names)), first, blocks)


def _free_images_start(project: Project, problem: Problem, observations, tie: list[str], control: list[str],
                       sightings=None):
    """The poses and points of the free images (:class:`theograph.starting.bundle.BundleStart`) from the
    images and the poses ``[poses]`` gives, moved onto the control points, the points the stations locate and
    the approximate coordinates (or scaled by scale bars) unless started from given poses in the world frame;
    each given pose's misfit to the points placed (``misfit_rad``); None without free images.  Raises
    ObservabilityError naming images that cannot be oriented.  ``sightings``: a callable giving the stations'
    :class:`StationRays` of ``observations`` (default: made here)."""
    from theograph.starting.bundle import MIN_RAY_ANGLE_RAD, bundle_start, normalised, ray_misfit, to_world

    free = kinds.free_image_tables(observations)
    if not free:
        return None
    image = [i for f in free for i in f.image]
    cams = [c for f in free for c in f.camera]
    vec = {c: problem.value(c) for c in dict.fromkeys(cams)}
    k = min(v.size for v in vec.values())
    given = _given_poses(project, image)
    free_point = [p for f in free for p in f.point]
    uv = np.vstack([f.uv_px for f in free])
    camera_of_row = np.stack([vec[c][:k] for c in cams])
    start = bundle_start(image, free_point, uv, camera_of_row, given=given)
    if start.unplaced:
        raise ObservabilityError(f"{len(start.unplaced)} free image(s) see fewer than 6 points that other images "
                                 f"place ({', '.join(start.unplaced[:6])}): they cannot be oriented")
    known = {p: np.asarray(problem.value(p), float) for p in control}
    # points the stations' lines of sight intersect at a clear angle (many rays from one station meet near
    # the station, not at the point)
    lines = sightings() if sightings is not None else station_rays(problem, observations)
    known.update({n: lines.xyz[j] for j, n in enumerate(lines.names) if n not in known
                  and lines.angle[j] > MIN_RAY_ANGLE_RAD and np.isfinite(lines.xyz[j, 0])})
    if project.approximate is not None:
        # approximate coordinates ([points]) place the reconstruction too: without them the points would start
        # where they say and the images where the reconstruction's own frame puts them
        tied = set(tie)
        known.update({n: np.asarray(x, float) for n, x in zip(project.approximate.names, project.approximate.xyz_m)
                      if n not in known and n in tied})
    bars = [r for o in observations for r in kinds.kind_of(o).ranges(o)]
    world = to_world(start, known, bars, given)
    # how well each given pose fits the points placed by the images: a wrong convention or unit shows here
    xn = normalised(uv, camera_of_row)
    image_rows, point_rows = np.asarray(image), np.asarray(free_point)
    for n in world.given:
        rows = np.flatnonzero((image_rows == n) & np.isin(point_rows, list(world.points)))
        if rows.size:
            world.misfit_rad[n] = ray_misfit(world.poses[n], xn[rows],
                                             np.array([world.points[p] for p in point_rows[rows]]))
    return world


def _given_poses(project: Project, images: list[str]) -> dict[str, np.ndarray]:
    """image -> pose vector (6,) of the ``[poses]`` rows of the free images ``images``."""
    if project.poses is None:
        return {}
    at = set(images)
    return {n: project.poses.pose[r] for r, n in enumerate(project.poses.images) if n in at}


def _add_poses(project: Project, built: Built, bundle, observations) -> None:
    """The free images' pose variables (in the order of the observations' images) at the bundle's starting
    values, held or under a prior where ``[poses]`` says so, and the notes on where each pose started."""
    from theograph.factors.pose_prior import PoseCentrePriors, PoseRotationPriors
    from theograph.model.free_camera import POSE_NAMES, pose_parameters
    from theograph.project.starting import StartNote

    prob = built.problem
    images = [i for f in kinds.free_image_tables(observations) for i in f.image]
    images = [i for i in dict.fromkeys(images) if i in bundle.poses and i not in prob.by_name]
    given = project.poses
    row = given.index() if given is not None else {}
    held, priors = [], []
    for i in images:
        ps = pose_parameters(dict(zip(POSE_NAMES, bundle.poses[i])))
        r = row.get(i) if i in bundle.given else None
        if r is not None and given.state[r] == "fixed":
            ps.fix(*POSE_NAMES)
            held.append(i)
        prob.add_pose(i, ps)
        if r is not None and given.state[r] == "prior":
            priors.append(i)
    if priors:
        # one family per quantity for the table, an observation per image (sigmas NaN: no prior on that group)
        name = basename(given.path)
        rows = [row[i] for i in priors]
        for family, cols, values in ((PoseCentrePriors, slice(0, 3), given.pose[:, :3]),
                                     (PoseRotationPriors, slice(3, 6), given.opk_rad)):
            on = [r for r in rows if np.all(np.isfinite(given.sigma[r, cols]))]
            if on:
                what = "centres" if family is PoseCentrePriors else "rotations"
                added = prob.add_family(family([given.images[r] for r in on], values[on], given.sigma[on, cols],
                                               name=f"pose priors: {what} ({name})",
                                               labels=[f"{given.images[r]} ({name}:{given.lines[r]})" for r in on]))
                built.families.append(added.name)
    from_file = [i for i in images if i in bundle.given]
    computed = [i for i in images if i not in bundle.given]
    # worst first: a wrong pose also moves the points its neighbours are measured against
    off = dict(sorted(((i, a) for i, a in bundle.misfit_rad.items() if a > _MISFIT_RAD), key=lambda t: -t[1]))
    if off:
        name = basename(given.path)
        check = ("check the angle convention (omega, phi, kappa of R_world_photo, the photo frame's z backwards) "
                 "and the units of the file: a mistaken one misses by tens of degrees")
        if len(off) == 1:
            (i, a), = off.items()
            built.start_warnings.append(f"pose {i} ({name} line {given.lines[row[i]]}): its rays miss the points placed "
                                  f"from the images by {deg_from_rad(a):.0f} deg (median); {check}")
        else:
            shown = ", ".join(f"{i} (line {given.lines[row[i]]}) by {deg_from_rad(a):.0f} deg" for i, a in off.items())
            built.start_warnings.append(f"{len(off)} poses of {name} start off their images: their rays miss the points "
                                  f"placed from the images (median) {shown}; {check}")
    if from_file:
        how = [f"given in {basename(given.path)}"]
        if held:
            how.append(f"held: {', '.join(held)}")
        if priors:
            def which(group: slice) -> str:
                on = [i for i in priors if np.all(np.isfinite(given.sigma[row[i], group]))]
                return "" if not on else "all" if on == from_file and len(on) > 1 else ", ".join(on)

            centres, rotations = which(slice(0, 3)), which(slice(3, 6))
            if centres == rotations:
                how.append(f"centres and rotations under a prior: {centres}")
            else:
                how += [f"{what} under a prior: {names}" for what, names in (("centres", centres), ("rotations", rotations))
                        if names]
        built.start_notes.append(StartNote(", ".join(from_file), POSE_NAMES, "; ".join(how), given=True))
    if computed:
        built.start_notes.append(StartNote(", ".join(computed), POSE_NAMES,
                                           "from the images: " + "; ".join(bundle.notes)))


def initial_points(project: Project, problem: Problem, observations, names, located=None,
                   required: bool = True, sightings=None) -> dict[str, np.ndarray]:
    """Starting coordinates (3,) m of the unknown points ``names``: from ``[points]``, else from what the
    kinds give (coordinates, priors), else from ``located`` (name -> (3,) m, e.g. the free images' start), else
    intersected from the lines of sight of ``observations`` (with a measured distance: the polar point), else
    carried along GNSS baselines from known places.  Raises ObservabilityError for a point that its
    observations cannot locate (``required``; else leaves it out).  ``sightings``: a callable giving the
    stations' :class:`StationRays` of ``observations`` (default: made here)."""
    out = {}
    approx = project.approximate
    if approx is not None:
        for n, xyz in zip(approx.names, approx.xyz_m):
            if n in names:
                out[n] = np.asarray(xyz, float)
    for o in observations:
        for n, xyz in kinds.kind_of(o).positions(o).items():
            if n in names and n not in out:
                out[n] = np.asarray(xyz, float)
    for n, xyz in (located or {}).items():
        if n in names and n not in out:
            out[n] = np.asarray(xyz, float)
    todo = [n for n in names if n not in out]
    if not todo:
        return out
    lines = sightings() if sightings is not None else station_rays(problem, observations)
    index = {n: j for j, n in enumerate(lines.names)}
    dist = {}
    for o in observations:
        for frm, to, dm in kinds.kind_of(o).ranges(o):
            dist.setdefault((frm, to), float(dm))
    polar: dict[str, list[np.ndarray]] = {n: [] for n in todo}
    if dist:
        wanted = np.zeros(len(lines.names) + 1, bool)  # the last for the points no line of sight reaches
        wanted[[index.get(n, -1) for n in todo]] = True
        for k in np.flatnonzero(wanted[lines.group]):
            p, s = lines.point[k], lines.station[k]
            if (s, p) in dist:
                # ray plus distance (polar point): good even where rays from two stations are nearly parallel
                polar[p].append(lines.origin[k] + lines.direction[k] * dist[(s, p)])
    unresolved = {}
    for p in todo:
        if polar[p]:
            out[p] = np.mean(polar[p], axis=0)
            continue
        j = index.get(p)
        count = 0 if j is None else int(lines.count[j])
        if count >= 2 and np.linalg.eigvalsh(lines.normal[j])[0] > 1e-8 * count:
            out[p] = lines.xyz[j].copy()  # determined, so not NaN (det(normal) > 1e-12)
            continue
        unresolved[p] = ("no line of sight" if count == 0 else "only one ray" if count < 2
                         else "only parallel rays")
    if unresolved:
        _approximate(problem, observations, out, unresolved)
    left = [p for p in unresolved if p not in out] if required else []
    if left:  # the first named in full, the others counted, so that one run shows them all
        p = left[0]
        _cannot_locate(project, observations, p, unresolved[p], lines.where(index[p]) if p in index else None,
                       left[1:])
    return out


def _approximate(problem, observations, out, unresolved) -> None:
    """Place points along geodetic observations from places already placed: polar points from oriented
    direction sets (or azimuths, angles) and distances, intersections of two directions, GNSS baselines,
    heights from zenith angles and levelling (:func:`theograph.geodesy.approximate.approximate`)."""
    from theograph.geodesy.approximate import approximate

    wobs = [w for o in observations for w in kinds.kind_of(o).approximations(o)]
    if not wobs:
        return
    xy, z, orientation = {}, {}, {}
    for v in problem.variables:
        if v.kind in ("station", "point"):
            xyz = problem.value(v)[:3]
            xy[v.name], z[v.name] = xyz[:2].copy(), float(xyz[2])
        if v.kind == "station":
            orientation[v.name] = float(problem.value(v)[STATION_INDEX["orientation"]])
    for n, xyz in out.items():
        xy[n], z[n] = np.asarray(xyz[:2], float), float(xyz[2])
    for n in unresolved:  # not yet placed: the problem has no variable for them
        xy.pop(n, None)
        z.pop(n, None)
    approximate(xy, z, wobs, orientation)
    for n in unresolved:
        if n in xy:
            # a point placed in plan only (no zenith angle, levelling or baseline): at the height of the place
            # it was observed from
            height = z.get(n)
            if height is None:
                frm = next((w.frm for w in wobs if w.to == n and w.frm in z), None)
                height = z[frm] if frm is not None else 0.0
            out[n] = np.array([xy[n][0], xy[n][1], height])


def _unobserved_control(project: Project, tie: list[str], observed_control: list[str]) -> dict:
    """``{"notes": [...], "warnings": [...]}``: control points that nothing observes while unknown points are
    adjusted (a note), and unknown points whose name is close to such a control point (a warning: probably
    the control point misspelt in the observations, adjusted as an unknown and its control lost)."""
    import difflib

    if project.control is None or not tie:
        return {}
    unobserved = [c for c in project.control.names if c not in set(observed_control)]
    if not unobserved:
        return {}
    warnings = []
    for p in tie:
        close = [c for c in unobserved if c.lower() == p.lower()] or difflib.get_close_matches(p, unobserved, n=1,
                                                                                               cutoff=0.6)
        if close:
            warnings.append(f"point {p!r} is adjusted as an unknown point, and the control point {close[0]!r} is "
                            "observed by nothing: a misspelling in the observations?")
    shown = ", ".join(unobserved[:6]) + (", ..." if len(unobserved) > 6 else "")
    notes = [f"{len(unobserved)} control point(s) are observed by nothing ({shown}) while {len(tie)} unknown "
             f"point(s) are adjusted ({', '.join(tie[:6])}{', ...' if len(tie) > 6 else ''})"]
    return {"notes": notes, "warnings": warnings}


def _cannot_locate(project, observations, name: str, why: str, where: str | None, others=()):
    """Raise the error for a point nothing locates: a FileFormatError (exit code 2) where its name is
    probably a misspelt station or control point, else an ObservabilityError naming the first row and the
    ``others`` that are not located either."""
    import difflib

    more = (f". {len(others)} more point(s) are not located either: {', '.join(others[:8])}"
            f"{', ...' if len(others) > 8 else ''}") if others else ""

    first = None
    for o in observations:
        for ref in kinds.kind_of(o).references(o):
            for r, n in enumerate(ref.names):
                if n == name:
                    first = (o, r, ref.column)
                    break
            if first:
                break
        if first:
            break
    known = list(project.stations) + (list(project.control.names) if project.control is not None else [])
    # 't1' for 'T1' is a misspelling too: compare without case first
    close = [k for k in known if k.lower() == name.lower()] or difflib.get_close_matches(name, known, n=1,
                                                                                           cutoff=0.6)
    if close and first is not None:
        o, r, column = first
        what = "station" if close[0] in project.stations else "control point"
        raise o.error(f"{name!r} is no station or control point and nothing else locates it; did you mean "
                      f"the {what} {close[0]!r}?", r, column)
    at = where or (first[0].where(first[1]) if first else None)
    # the free images that see it: their rays are no station's lines of sight, so they are named apart
    images = list(dict.fromkeys(i for f in kinds.free_image_tables(observations)
                                for i, p in zip(f.image, f.point) if p == name))
    if images:
        from theograph.starting.bundle import MIN_RAY_ANGLE_RAD

        shown = ", ".join(images[:6]) + (", ..." if len(images) > 6 else "")
        if len(images) < 2:
            seen, advice = f"only 1 image ({shown})", "measure it in a second image or remove its rows"
        else:  # the start from the images places a point whose rays meet at a clear angle
            seen = (f"{len(images)} images ({shown}) whose rays meet at less than "
                    f"{deg_from_rad(MIN_RAY_ANGLE_RAD):g} deg")
            advice = "measure it in an image taken from another direction or remove its rows"
        also = "" if why == "no line of sight" else f", has {why} from a station,"
        raise ObservabilityError(f"point {name!r}{f' ({at})' if at else ''} is seen in {seen}{also} and no polar "
                                 f"measurement, intersection or baseline from a known place locates it: {advice}, "
                                 f"or give its coordinates (as control, or in [points]){more}")
    raise ObservabilityError(f"point {name!r}{f' ({at})' if at else ''} has {why} and no polar measurement, "
                             "intersection or baseline from a known place: it cannot be located; observe it "
                             f"from a second station or give its coordinates (as control, or in [points]){more}")


