"""What a recording shows, gathered from a result (and its observations) into plain numpy tables.

A :class:`Scene` is built from a result file, a result dictionary or a live
:class:`~theograph.solver.SolveResult`.  It never imports rerun: the layers in
:mod:`theograph.viz.layers` turn it into a recording, and the same tables could feed a report.

Estimates, covariances, robust weights and the iteration log come from the result.  A result file holds no
observations (readings, pixels, which station saw which point), so those come from, in this order:
the ``problem=`` given (a SolveResult brings its own), the result file's ``observations`` section (written
by passing ``extra={"observations": observations_section(problem)}`` to
:func:`theograph.results.save_result`), the project file the result names (``project.file``, loaded and
built again), or nowhere (the recording then shows stations, points, ellipsoids and convergence only,
and its summary says so).
Reprojections are computed here from the result's estimates with :func:`theograph.model.project` and
checked against the residuals stored in the result.

Frames and units: world frame (local ENU, metres), pixels (u right, v down), radians.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import GeometryError, InputError
from theograph.model import camera_parameters, corrected_readings, mount_parameters, project, station_parameters
from theograph.model.parameters import CAMERA_INDEX, MOUNT_NAMES, STATION_INDEX, STATION_NAMES, camera_specs, mount_name
from theograph.result import Result
from theograph.results import OBSERVATIONS_SCHEMA
from theograph.units import deg_from_rad

BLUNDER_WEIGHT = 0.5  # robust weight below which an observation is drawn as a blunder
_XYZ = [STATION_INDEX["x"], STATION_INDEX["y"], STATION_INDEX["z"]]


# ---------------------------------------------------------------------------------------------- tables
@dataclass
class StationView:
    """One station: ``params`` (15,) internal units; ``cov_xyz_m2`` (3, 3) world-frame covariance of its
    rotation centre (None when the position was not estimated); ``cameras`` it carries, where known."""

    name: str
    params: np.ndarray
    cov_xyz_m2: np.ndarray | None = None
    cameras: list[str] = field(default_factory=list)

    @property
    def p_world_m(self) -> np.ndarray:
        return self.params[_XYZ]


@dataclass
class CameraView:
    """One camera: ``params`` (K,) (focal_px, aspect, cx_px, cy_px, then the distortion model's
    coefficients); image size in px (``size_assumed``: taken as twice the principal point because nothing
    gave it)."""

    name: str
    params: np.ndarray
    distortion: str
    width_px: float
    height_px: float
    size_assumed: bool = False

    @property
    def image_from_camera(self) -> np.ndarray:
        """The pinhole matrix K (3, 3) (distortion not included)."""
        f = self.params[CAMERA_INDEX["focal_px"]]
        return np.array([[f, 0.0, self.params[CAMERA_INDEX["cx_px"]]],
                         [0.0, f * self.params[CAMERA_INDEX["aspect"]], self.params[CAMERA_INDEX["cy_px"]]],
                         [0.0, 0.0, 1.0]])


@dataclass
class PointTable:
    """Points: ``names`` (P,), ``xyz_m`` (P, 3) world, ``fixed`` (P,) (surveyed constants), ``cov_m2``
    (P, 3, 3) world-frame covariance (NaN where none was computed, e.g. fixed points); ``control`` (P,)
    fixed or under a surveyed prior; ``surveyed_xyz_m`` (P, 3) the prior's coordinates (NaN where none);
    ``target`` (P,) unknowns of an intersection."""

    names: list[str]
    xyz_m: np.ndarray
    fixed: np.ndarray
    cov_m2: np.ndarray
    control: np.ndarray | None = None
    surveyed_xyz_m: np.ndarray | None = None
    target: np.ndarray | None = None

    def __post_init__(self):
        if self.control is None:
            self.control = self.fixed.copy()
        if self.surveyed_xyz_m is None:
            self.surveyed_xyz_m = np.where(self.fixed[:, None], self.xyz_m, np.nan)
        if self.target is None:
            self.target = np.zeros(len(self.names), bool)

    @property
    def group(self) -> np.ndarray:
        """(P,) 'control' (fixed or under a surveyed prior), 'target' (unknowns of an intersection) or
        'tie' (unknowns of a calibration or network)."""
        return np.where(self.control, "control", np.where(self.target, "target", "tie"))

    def __len__(self):
        return len(self.names)

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    @property
    def has_cov(self) -> np.ndarray:
        return np.all(np.isfinite(self.cov_m2.reshape(len(self), 9)), axis=1)


class _ObservationRows:
    """What every observation table has: one row per label, and the rows flagged as blunders (robust
    weight below BLUNDER_WEIGHT, or a residual row flagged by the w-test: ``w_flagged``, by
    :func:`theograph.results.w_test_flags`, the rule of calibrate's count)."""

    def __len__(self):
        return len(self.labels)

    @property
    def flagged(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return (self.weight < BLUNDER_WEIGHT) | self.w_flagged


class _PixelRows(_ObservationRows):
    """An observation table of image points: ``uv_observed_px``, ``uv_reprojected_px`` (M, 2) px."""

    @property
    def residual_px(self) -> np.ndarray:
        """Reprojected minus observed (M, 2) px: the solver's residual convention."""
        return self.uv_reprojected_px - self.uv_observed_px


@dataclass
class ImageTable(_PixelRows):
    """Every image observation (one row each, all projection families), M rows.

    ``station``, ``camera``, ``mount``, ``point``, ``family``, ``labels`` (M,) names; ``a_rad``, ``e_rad`` (M,) raw
    encoder readings of the image (the adjusted ones for reading variables); ``uv_observed_px`` and
    ``uv_reprojected_px`` (M, 2) px; ``weight`` (M,) robust weight (1 without a kernel); ``w_test`` (M,)
    largest |w| of the row, NaN when the result has none; ``w_flagged`` (M,) bool: one of the row's residuals
    is flagged by the w-test (:func:`theograph.results.w_test_flags`); ``face`` (M,) 'left'/'right'; ``image`` (M,)
    index of the image the row belongs to (rows with the same station, camera and readings).
    """

    family: np.ndarray
    labels: list[str]
    station: np.ndarray
    camera: np.ndarray
    mount: np.ndarray
    point: np.ndarray
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_observed_px: np.ndarray
    uv_reprojected_px: np.ndarray
    weight: np.ndarray
    w_test: np.ndarray
    w_flagged: np.ndarray
    face: np.ndarray
    image: np.ndarray

    @property
    def n_images(self) -> int:
        return int(self.image.max()) + 1 if len(self) else 0


@dataclass
class SightingTable(_ObservationRows):
    """Telescope sightings (M rows): ``station``, ``point`` names, raw readings ``a_rad``, ``e_rad``,
    ``weight``, ``w_test``, ``face`` as in :class:`ImageTable`."""

    family: np.ndarray
    labels: list[str]
    station: np.ndarray
    point: np.ndarray
    a_rad: np.ndarray
    e_rad: np.ndarray
    weight: np.ndarray
    w_test: np.ndarray
    w_flagged: np.ndarray
    face: np.ndarray



@dataclass
class LinkTable(_ObservationRows):
    """Observations between two places, one row per line to draw (M rows): distances, directions, zenith
    angles, height differences, GNSS baselines, and an angle's two sights.  ``kind`` (M,) the observation
    kind, ``frm``, ``to`` (M,) station or point names, ``text`` (M,) the observed value in words, ``weight``
    and ``w_test`` (M,) as in :class:`ImageTable` (an angle's two rows share its w-test)."""

    family: np.ndarray
    labels: list[str]
    kind: np.ndarray
    frm: np.ndarray
    to: np.ndarray
    text: np.ndarray
    weight: np.ndarray
    w_test: np.ndarray
    w_flagged: np.ndarray



@dataclass
class FreeImageTable(_PixelRows):
    """Every free-camera image observation (M rows): ``image`` (its pose's name), ``camera``, ``point``,
    ``family``, ``labels`` (M,); ``uv_observed_px``, ``uv_reprojected_px`` (M, 2) px; ``weight``, ``w_test`` (M,)
    as in :class:`ImageTable`."""

    family: np.ndarray
    labels: list[str]
    image: np.ndarray
    camera: np.ndarray
    point: np.ndarray
    uv_observed_px: np.ndarray
    uv_reprojected_px: np.ndarray
    weight: np.ndarray
    w_test: np.ndarray
    w_flagged: np.ndarray


@dataclass
class FamilySummary:
    """One factor family of the solve: ``name``, observation ``kind`` ('' for priors made in code),
    ``group``, ``rows`` residual rows and the RMS of its whitened residuals."""

    name: str
    kind: str
    group: str
    rows: int
    rms_whitened: float


def _families(data: dict) -> list[FamilySummary]:
    out = []
    for r in data.get("residuals") or []:
        w = np.asarray([np.nan if x is None else x for x in np.asarray(r.get("whitened", []), object).ravel()], float)
        rms = float(np.sqrt(np.nanmean(w**2))) if w.size and np.isfinite(w).any() else float("nan")
        out.append(FamilySummary(str(r.get("family", "?")), str(r.get("kind") or ""), str(r.get("group", "")),
                                 int(w.size), rms))
    return out


@dataclass
class Convergence:
    """The solver's iterations (K rows): ``cost`` (half the sum of squared whitened residuals, robust
    rho for robust kernels), Marquardt ``lambda_``, scaled ``step`` norm, ``accepted``; ``dof`` and the
    final a-posteriori ``variance_factor``."""

    iteration: np.ndarray
    cost: np.ndarray
    lambda_: np.ndarray
    step: np.ndarray
    accepted: np.ndarray
    dof: int | None
    variance_factor: float | None
    cost_initial: float | None = None

    @property
    def variance_factor_series(self) -> np.ndarray:
        """2 cost / dof per iteration: the variance factor the estimate of that iteration would give."""
        if not self.dof:
            return np.full(self.cost.shape, np.nan)
        return 2.0 * self.cost / self.dof


@dataclass
class Trajectory:
    """An intersected target over time: ``epochs_s`` (N,) seconds on the project's clock, ``xyz_m``
    (N, 3) world, ``cov_m2`` (N, 3, 3) world-frame covariance or None."""

    name: str
    epochs_s: np.ndarray
    xyz_m: np.ndarray
    cov_m2: np.ndarray | None = None

    def __post_init__(self):
        self.epochs_s = np.asarray(self.epochs_s, float).reshape(-1)
        n = self.epochs_s.size
        self.xyz_m = np.asarray(self.xyz_m, float)
        if self.xyz_m.shape != (n, 3):
            raise InputError(f"trajectory {self.name!r}: xyz_m must have shape ({n}, 3) for {n} epochs, "
                             f"got {self.xyz_m.shape}")
        if self.cov_m2 is not None:
            self.cov_m2 = np.asarray(self.cov_m2, float)
            if self.cov_m2.shape != (n, 3, 3):
                raise InputError(f"trajectory {self.name!r}: cov_m2 must have shape ({n}, 3, 3), "
                                 f"got {self.cov_m2.shape}")
        if not (np.all(np.isfinite(self.epochs_s)) and np.all(np.isfinite(self.xyz_m))):
            raise InputError(f"trajectory {self.name!r} has non-finite epochs or coordinates")


@dataclass
class Solve:
    """One adjustment shown in the scene: ``label`` ('calibration', 'intersection' or 'adjustment'),
    its statistics section and iteration log; ``w_test_flagged`` its residual rows flagged by the w-test
    (:func:`theograph.results.flagged_count`: the number calibrate prints), None without test values."""

    label: str
    statistics: dict
    convergence: Convergence | None
    source: str = ""
    w_test_flagged: int | None = None


@dataclass
class Scene:
    """Everything a recording shows (see the module docstring)."""

    stations: dict[str, StationView]
    cameras: dict[str, CameraView]
    points: PointTable
    mounts: dict[str, np.ndarray] = field(default_factory=dict)  # mount name -> (6,) parameters
    images: ImageTable | None = None
    poses: dict[str, np.ndarray] = field(default_factory=dict)  # free image -> pose (6,) (theograph.model.free_camera)
    free_images: FreeImageTable | None = None
    sightings: SightingTable | None = None
    links: LinkTable | None = None
    families: list[FamilySummary] = field(default_factory=list)
    solves: list[Solve] = field(default_factory=list)
    trajectories: list[Trajectory] = field(default_factory=list)
    project: dict = field(default_factory=dict)
    covariance_scaled: bool = False
    notes: list[str] = field(default_factory=list)
    source: str = ""
    direction_uncertainty: dict = field(default_factory=dict)  # the result's section of that name

    @property
    def statistics(self) -> dict:
        return self.solves[0].statistics if self.solves else {}

    @property
    def convergence(self) -> Convergence | None:
        return self.solves[0].convergence if self.solves else None

    def extent_m(self) -> float:
        """A length that sizes axes and frusta: the median station-to-point distance (or the spread of
        everything when there are no stations or no points), at least 1 m."""
        st = np.array([s.p_world_m for s in self.stations.values()]).reshape(-1, 3)
        pts = self.points.xyz_m
        if len(st) and len(pts):
            d = np.linalg.norm(pts[None, :, :] - st[:, None, :], axis=-1)
            return max(1.0, float(np.median(d)))
        allp = np.concatenate([st, pts] + [t.xyz_m for t in self.trajectories])
        if len(allp) < 2:
            return 1.0
        return max(1.0, float(np.linalg.norm(np.ptp(allp, axis=0))))


# ------------------------------------------------------------------------------- observations section
def observations_section(problem, image_size_px: dict | None = None) -> dict:
    """The observations of ``problem`` (see :func:`theograph.results.observations_section`)."""
    from theograph.results import observations_section as core_section

    return core_section(problem, image_size_px)


# ---------------------------------------------------------------------------------------- building
def _result_dict(result_or_path):
    """(data dict, problem or None, w-tests by family name, source string)."""
    from theograph.results import read_result, result_to_dict

    if isinstance(result_or_path, (str, os.PathLike)):
        return read_result(result_or_path), None, {}, str(result_or_path)
    if isinstance(result_or_path, dict):
        for key in ("stations", "cameras", "points"):
            if not isinstance(result_or_path.get(key), dict):
                raise InputError(f"a result dictionary needs a {key!r} section; got keys {sorted(result_or_path)}")
        return result_or_path, None, {}, "<dict>"
    if isinstance(result_or_path, Result):
        from theograph.results import add_test_values

        data = add_test_values(result_to_dict(result_or_path), result_or_path)  # with its w-tests
        return data, result_or_path.problem, {}, "<Result>"
    raise InputError(f"expected a result file path, a result dictionary or a Result, got "
                     f"{type(result_or_path).__name__}")


def _params(entries: dict, names, make, where: str) -> np.ndarray:
    vals = {}
    for n in names:
        e = entries.get(n)
        if e is None:
            continue
        try:
            vals[n] = float(e["value"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}.{n} needs a numeric 'value', got {e!r}") from None
    return make(vals).values


def _covariance_block(data: dict, var: str, labels: list[str]) -> np.ndarray | None:
    c = (data.get("covariance") or {}).get(var)
    if not c:
        return None
    have = list(c.get("labels", []))
    if not all(lab in have for lab in labels):
        return None
    idx = [have.index(lab) for lab in labels]
    m = np.array([[np.nan if x is None else x for x in row] for row in c["matrix"]], float)
    block = m[np.ix_(idx, idx)]
    return block if np.all(np.isfinite(block)) else None


def _image_size(name, cam_params, data, obs_section, image_size_px):
    if image_size_px is not None:
        sz = image_size_px.get(name) if isinstance(image_size_px, dict) else image_size_px
        if sz is not None:
            return float(sz[0]), float(sz[1]), False
    pc = ((data.get("project") or {}).get("cameras") or {}).get(name) or {}
    if pc.get("width_px") and pc.get("height_px"):
        return float(pc["width_px"]), float(pc["height_px"]), False
    sz = ((obs_section or {}).get("image_size_px") or {}).get(name)
    if sz:
        return float(sz[0]), float(sz[1]), False
    return (round(2 * cam_params[CAMERA_INDEX["cx_px"]]), round(2 * cam_params[CAMERA_INDEX["cy_px"]]), True)


def _residual_info(data: dict, w_tests: dict, name: str, m: int):
    """(weights (m,), largest |w| (m,), w-test flag (m,) bool, stored raw (m, k) or None) of family ``name``;
    an observation is flagged when one of its residual rows is (:func:`theograph.results.w_test_flags`, with
    the result's critical value: as calibrate counts them)."""
    from theograph.results import w_test_flags

    redundancy = None
    for r in data.get("residuals") or []:
        if r.get("family") == name and len(r.get("weights", [])) == m:
            w = np.asarray(r["weights"], float)
            wt = w_tests.get(name, r.get("w_test"))
            redundancy = r.get("redundancy")
            raw = np.asarray(r["raw"], float) if r.get("raw") is not None else None
            break
    else:
        w, wt, raw = np.ones(m), w_tests.get(name), None
    critical = (data.get("tests") or {}).get("critical_w")
    if wt is None:
        return w, np.full(m, np.nan), np.zeros(m, bool), raw
    wt = np.array(wt, dtype=float).reshape(m, -1)  # None -> NaN
    flags = np.zeros(m, bool)
    if critical is not None and redundancy is not None:
        flags = w_test_flags(wt, np.array(redundancy, dtype=float).reshape(m, -1), critical).any(axis=1)
    with np.errstate(invalid="ignore"):
        return w, np.max(np.abs(wt), axis=1), flags, raw


def _faces(stations: dict, st_names, a, e) -> np.ndarray:
    S = np.array([stations[s].params for s in st_names]).reshape(-1, len(STATION_NAMES))
    _, e_corr, _, _ = corrected_readings(S, np.asarray(a, float), np.asarray(e, float))
    return np.where(np.cos(e_corr) < 0, "right", "left")


def _project_problem(data: dict, source: str, calibration=None):
    """The Problem of the project file a result names (``project.file``), for its observations; None
    (with the reason) when the file is not found or cannot be built."""
    from theograph.errors import TheographError

    proj = data.get("project") or {}
    given = proj.get("file")
    if not given:
        return None, None
    candidates = [Path(given)]
    if source and not source.startswith("<"):
        here = Path(source).resolve().parent
        candidates += [here / given, here / Path(given).name, here / "project" / Path(given).name]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        return None, f"the project file {given!r} named in the result was not found"
    try:
        from theograph.project import build_problem, load_project
        from theograph.results import load_calibration

        role = proj.get("role", "calibration")
        if role == "intersection" and calibration is None:
            # an intersection's result holds the (fixed) calibrated stations and cameras itself
            calibration = load_calibration(source) if source and not source.startswith("<") else None
        return build_problem(load_project(found), role, calibration).problem, None
    except TheographError as exc:
        return None, f"the observations of {found} could not be loaded: {exc}"


def scene_from(result_or_path, problem=None, *, trajectories=None, image_size_px=None,
               scaled_covariance: bool = False, project_observations: bool = True) -> Scene:
    """Gather a :class:`Scene` from a result file path, a result dictionary or a SolveResult.

    ``problem``: a :class:`~theograph.graph.Problem` whose factor families give the observations (a
    SolveResult brings its own); without one, the result's ``observations`` section is used, else (with
    ``project_observations``) the project file the result names is loaded and built.  ``trajectories``:
    :class:`Trajectory` objects or dicts with ``name``, ``epochs_s``, ``xyz_m``, ``cov_m2`` (added to those
    of the result's ``trajectories`` section); ``image_size_px``: (width, height) or camera name ->
    (width, height); ``scaled_covariance``: multiply the result's (a-priori) covariances by its
    a-posteriori variance factor.
    """
    from theograph.results import flagged_count

    data, own_problem, w_tests, source = _result_dict(result_or_path)
    problem = problem if problem is not None else own_problem
    notes: list[str] = []
    stats = dict(data.get("statistics") or {})
    scale = 1.0
    if scaled_covariance:
        vf = stats.get("variance_factor")
        if vf is None:
            notes.append("covariances not scaled: the result has no variance factor")
        else:
            scale = float(vf)
    project_sec = data.get("project") or {}

    obs = None
    if problem is None and isinstance(data.get("observations"), dict):
        obs = data["observations"]
        if obs.get("schema") != OBSERVATIONS_SCHEMA:
            raise InputError(f"{source}: observations section has schema {obs.get('schema')!r}, expected "
                             f"{OBSERVATIONS_SCHEMA!r}")
    elif problem is None and project_observations:
        problem, why = _project_problem(data, source)
        if why:
            notes.append(why)
    if problem is not None:
        obs = observations_section(problem)
    if obs is None:
        notes.append("no observations: the result has no 'observations' section, no problem was given and no "
                     "project file was found, so images, residuals and rays are not shown")

    stations = {}
    for name, st in data["stations"].items():
        params = _params(st.get("parameters", {}), STATION_NAMES, station_parameters, f"stations.{name}")
        cov = _covariance_block(data, name, [f"{name}.x", f"{name}.y", f"{name}.z"])
        cams = list(st.get("cameras") or ((project_sec.get("stations") or {}).get(name) or {}).get("cameras") or [])
        stations[name] = StationView(name, params, None if cov is None else cov * scale, cams)
    mounts = {name: _params(m.get("parameters", {}), MOUNT_NAMES, mount_parameters, f"mounts.{name}")
              for name, m in (data.get("mounts") or {}).items()}
    cameras = {}
    for name, c in data["cameras"].items():
        dist = c.get("distortion", "brown")
        params = _params(c.get("parameters", {}), [sp.name for sp in camera_specs(dist)],
                         lambda v, d=dist: camera_parameters(v, d), f"cameras.{name}")
        w, h, assumed = _image_size(name, params, data, obs, image_size_px)
        cameras[name] = CameraView(name, params, dist, w, h, assumed)
        if assumed:
            notes.append(f"camera {name}: image size not given, assumed {w:.0f} x {h:.0f} px (twice the "
                         f"principal point)")

    names = list(data["points"])
    entries = [data["points"][n] for n in names]
    xyz = np.array([e["xyz_m"] for e in entries], float).reshape(-1, 3)
    fixed = np.array([bool(e.get("fixed", False)) for e in entries], bool)
    cov = np.full((len(names), 3, 3), np.nan)
    for i, e in enumerate(entries):
        if e.get("cov_m2") is not None:
            cov[i] = np.array([[np.nan if x is None else x for x in row] for row in e["cov_m2"]], float) * scale
    role = project_sec.get("role")
    control = fixed | np.array([e.get("kind") == "control" for e in entries], bool)
    target = ~control & (role == "intersection")
    points = PointTable(names, xyz, fixed, cov, control=control, target=np.asarray(target, bool).reshape(-1))

    label = role if role in ("calibration", "intersection") else "adjustment"
    solve = Solve(label, stats, _convergence(data), source, flagged_count(data))
    from theograph.model.free_camera import POSE_NAMES

    poses = {n: np.array([p["parameters"][k]["value"] for k in POSE_NAMES], float)
             for n, p in (data.get("poses") or {}).items()}
    scene = Scene(stations, cameras, points, mounts, solves=[solve], project=project_sec,
                  covariance_scaled=scale != 1.0, notes=notes, source=source, families=_families(data),
                  direction_uncertainty=dict(data.get("direction_uncertainty") or {}), poses=poses)
    if obs is not None:
        _add_observations(scene, data, obs, w_tests)
    for s in scene.stations.values():
        if not s.cameras and scene.images is not None:
            s.cameras = sorted(set(scene.images.camera[scene.images.station == s.name]))
    trajs = [_trajectory(n, t) for n, t in (data.get("trajectories") or {}).items()]
    for t in trajectories or []:
        trajs.append(t if isinstance(t, Trajectory) else _trajectory(t.get("name", f"target{len(trajs) + 1}"), t))
    scene.trajectories = trajs
    return scene


def merge(first: Scene, second: Scene) -> Scene:
    """One scene of two solves (a calibration and the intersection that used it).

    Stations and cameras of ``first`` win (an intersection holds them fixed at the calibration's values);
    points of ``second`` are added (and replace those of the same name); observations, solves,
    trajectories and notes are concatenated.
    """
    stations = {**second.stations, **first.stations}
    cameras = {**second.cameras, **first.cameras}
    mounts = {**second.mounts, **first.mounts}
    a, b = first.points, second.points
    keep = [i for i, n in enumerate(a.names) if n not in set(b.names)]

    def cat(x, y):
        return np.concatenate([x[keep], y])

    points = PointTable([a.names[i] for i in keep] + list(b.names), cat(a.xyz_m, b.xyz_m), cat(a.fixed, b.fixed),
                        cat(a.cov_m2, b.cov_m2), cat(a.control, b.control), cat(a.surveyed_xyz_m, b.surveyed_xyz_m),
                        cat(a.target, b.target))
    out = Scene(stations, cameras, points, mounts, solves=first.solves + second.solves,
                trajectories=first.trajectories + second.trajectories, project=first.project or second.project,
                families=first.families + second.families,
                covariance_scaled=first.covariance_scaled, notes=first.notes + second.notes,
                source=f"{first.source} + {second.source}",
                direction_uncertainty=first.direction_uncertainty or second.direction_uncertainty)
    out.images = _concat_tables(first.images, second.images, ImageTable, offset="image")
    out.sightings = _concat_tables(first.sightings, second.sightings, SightingTable)
    out.links = _concat_tables(first.links, second.links, LinkTable)
    return out


def _concat_tables(x, y, cls, offset: str | None = None):
    if x is None or y is None:
        return x if y is None else y
    parts = {}
    for f in dataclasses.fields(cls):
        u, v = getattr(x, f.name), getattr(y, f.name)
        if f.name == offset:
            v = v + (x.n_images if len(x) else 0)
        parts[f.name] = list(u) + list(v) if isinstance(u, list) else np.concatenate([u, v])
    return cls(**parts)


def _trajectory(name, t) -> Trajectory:
    try:
        cov = t.get("cov_m2")
        return Trajectory(name, t["epochs_s"], t["xyz_m"], None if cov is None else cov)
    except KeyError as exc:
        raise InputError(f"trajectory {name!r} needs {exc.args[0]!r} (epochs_s (N,), xyz_m (N, 3), optional "
                         f"cov_m2 (N, 3, 3))") from None


def _convergence(data: dict) -> Convergence | None:
    its = (data.get("solver") or {}).get("iterations") or []
    stats = data.get("statistics") or {}
    if not its:
        return None

    def col(key, default=np.nan):
        return np.array([default if i.get(key) is None else i[key] for i in its], float)

    return Convergence(col("iteration").astype(int), col("cost"), col("lambda"), col("step"),
                       col("accepted", 1.0).astype(bool), stats.get("dof"), stats.get("variance_factor"),
                       stats.get("cost_initial"))


#: Roles of an observation record between two places: (from role, to role) pairs, one line each.
_LINK_ROLES = ((("from", "to"),), (("at", "bs"), ("at", "fs")), (("station", "point"),))


def _link_roles(fam: dict):
    for roles in _LINK_ROLES:
        if all(fam.get(r) is not None for pair in roles for r in pair):
            return roles
    return None


def _value_text(fam: dict, i: int) -> str:
    value = fam.get("value", fam.get("dist_m"))
    if value is None:
        return ""
    v = value[i]
    if isinstance(v, list):
        return "(" + ", ".join(f"{x:.4f}" for x in v) + ") m"
    if fam.get("unit") == "rad":
        return f"{float(deg_from_rad(v)):.5f} deg"
    return f"{v:.4f} m"


def _add_observations(scene: Scene, data: dict, obs: dict, w_tests: dict) -> None:
    """Rows of the result's observation records, by what they hold: pixels and a camera (images), readings
    of a station on a point (sightings), two places (links), surveyed points (control)."""
    vectors = data.get("vectors") or {}
    pidx = scene.points.index()
    img_rows, sig_rows, link_rows, free_rows = [], [], [], []
    for fam in obs.get("families", []):
        kind, name = fam.get("kind"), fam.get("name", "?")
        if fam.get("pose") is not None:
            _add_free_images(scene, data, w_tests, fam, free_rows)
            continue
        if kind == "control":
            for p, x in zip(fam["point"], np.asarray(fam["xyz_m"], float).reshape(-1, 3)):
                if p in pidx:
                    scene.points.control[pidx[p]] = True
                    scene.points.target[pidx[p]] = False
                    scene.points.surveyed_xyz_m[pidx[p]] = x
            continue
        pointing = fam.get("a_rad") is not None and fam.get("station") is not None and fam.get("point") is not None
        if not pointing:
            roles = _link_roles(fam)
            if roles is not None:
                _add_links(scene, data, w_tests, fam, roles, link_rows)
            continue
        image = fam.get("uv_px") is not None and fam.get("camera") is not None
        m = len(fam["point"])
        if m == 0:
            continue
        w, wt, wf, raw = _residual_info(data, w_tests, name, m)
        known = np.array([p in pidx for p in fam["point"]]) & np.array([s in scene.stations for s in fam["station"]])
        if image:
            if fam.get("mount") is None:
                fam = {**fam, "mount": [mount_name(s_, c) for s_, c in zip(fam["station"], fam["camera"])]}
            known &= np.array([c in scene.cameras for c in fam["camera"]])
            known &= np.array([mt in scene.mounts for mt in fam["mount"]])
        if not np.all(known):
            scene.notes.append(f"family {name}: {int((~known).sum())} observations refer to stations, cameras "
                               f"or points not in the result; not shown")
        rows = {}
        for k in ("station", "camera", "mount", "point"):
            if fam.get(k) is not None:
                rows[k] = np.asarray(fam[k], object)
        for k in ("a_rad", "e_rad"):
            rows[k] = np.asarray(fam[k], float).copy()
        if image:
            rows["uv_px"] = np.asarray(fam["uv_px"], float).reshape(m, 2)
        rows["labels"] = np.asarray(fam.get("labels") or [f"{name}[{i}]" for i in range(m)], object)
        rows["weight"], rows["w_test"], rows["w_flagged"] = w, wt, wf
        rows["family"] = np.full(m, name, object)
        rows["raw"] = raw if raw is not None and raw.shape[0] == m else np.full((m, 2), np.nan)
        if image and fam.get("readings"):
            # the adjusted readings, when the result holds the reading variables
            for i, r in enumerate(fam["readings"]):
                if r in vectors:
                    rows["a_rad"][i], rows["e_rad"][i] = vectors[r]["values"][:2]
        sel = {k: v[known] for k, v in rows.items()}
        (img_rows if image else sig_rows).append(sel)
    if img_rows:
        scene.images = _image_table(scene, img_rows)
    if free_rows:
        r = _concat(free_rows)
        scene.free_images = FreeImageTable(r["family"], list(r["labels"]), r["image"], r["camera"], r["point"],
                                           r["uv_obs"], r["uv_rep"], r["weight"], r["w_test"], r["w_flagged"])
    if sig_rows:
        r = _concat(sig_rows)
        scene.sightings = SightingTable(r["family"], list(r["labels"]), r["station"], r["point"], r["a_rad"],
                                        r["e_rad"], r["weight"], r["w_test"], r["w_flagged"],
                                        _faces(scene.stations, r["station"], r["a_rad"], r["e_rad"]))
    if link_rows:
        r = _concat(link_rows)
        scene.links = LinkTable(r["family"], list(r["labels"]), r["kind"], r["frm"], r["to"], r["text"], r["weight"],
                                r["w_test"], r["w_flagged"])


def _add_free_images(scene: Scene, data: dict, w_tests: dict, fam: dict, out: list) -> None:
    """Rows of a free-camera image family, reprojected from the result's poses, cameras and points."""
    from theograph.model.free_camera import project_free

    name = fam.get("name", "?")
    m = len(fam["point"])
    pidx = scene.points.index()
    known = np.array([i in scene.poses and c in scene.cameras and p in pidx
                      for i, c, p in zip(fam["pose"], fam["camera"], fam["point"])], bool)
    if not np.all(known):
        scene.notes.append(f"family {name}: {int((~known).sum())} observations refer to images, cameras or points "
                           "not in the result; not shown")
    if m == 0 or not known.any():
        return
    w, wt, wf, _ = _residual_info(data, w_tests, name, m)
    sel = np.flatnonzero(known)
    image = np.asarray(fam["pose"], object)[sel]
    camera = np.asarray(fam["camera"], object)[sel]
    point = np.asarray(fam["point"], object)[sel]
    pose = np.array([scene.poses[i] for i in image]).reshape(sel.size, -1)
    pts = scene.points.xyz_m[[pidx[p] for p in point]].reshape(sel.size, 3)
    uv_rep = _reproject_by_model(scene, camera, lambda rows, cam, model: project_free(
        pose[rows], cam, pts[rows], model, jacobians=False).uv, f"family {name}, ")
    labels = np.asarray(fam.get("labels") or [f"{name}[{i}]" for i in range(m)], object)[sel]
    out.append({"family": np.full(sel.size, name, object), "labels": labels, "image": image, "camera": camera,
                "point": point, "uv_obs": np.asarray(fam["uv_px"], float).reshape(m, 2)[sel], "uv_rep": uv_rep,
                "weight": w[sel], "w_test": wt[sel], "w_flagged": wf[sel]})


def _reproject_by_model(scene: Scene, camera: np.ndarray, reproject, where: str) -> np.ndarray:
    """Reprojected pixels (M, 2) px of observation rows taken by ``camera`` (M,) names, each row through its
    own camera's lens model and parameters: ``reproject(rows, cam, model)`` gives the pixels (R, 2) of the
    rows ``rows`` (R,) indices, whose cameras' parameters are ``cam`` (R, K), all of lens model ``model``.
    NaN where a model's reprojection fails (with a note, ``where`` before the model's name)."""
    uv_rep = np.full((len(camera), 2), np.nan)
    dist = np.array([scene.cameras[c].distortion for c in camera])
    for model in np.unique(dist):
        rows = np.flatnonzero(dist == model)
        cam = np.array([scene.cameras[c].params for c in np.asarray(camera)[rows]]).reshape(rows.size, -1)
        try:
            uv_rep[rows] = reproject(rows, cam, str(model))
        except GeometryError as exc:
            scene.notes.append(f"reprojection failed for {where}{model!r} images: {exc}")
    return uv_rep


def _add_links(scene: Scene, data: dict, w_tests: dict, fam: dict, roles, out: list) -> None:
    name = fam.get("name", "?")
    m = len(fam[roles[0][0]])
    if m == 0:
        return
    w, wt, wf, _ = _residual_info(data, w_tests, name, m)
    if len(w) != m:  # a family with one joint observation (a cluster): no per-row weights
        w = np.ones(m)
    pidx = scene.points.index()
    labels = fam.get("labels") or [f"{name}[{i}]" for i in range(m)]
    known = lambda n: n in pidx or n in scene.stations  # noqa: E731
    for a_role, b_role in roles:
        frm, to = fam[a_role], fam[b_role]
        keep = np.array([known(x) and known(y) for x, y in zip(frm, to)], bool)
        if not np.all(keep):
            scene.notes.append(f"family {name}: {int((~keep).sum())} observations refer to places not in the result; "
                               "not shown")
        idx = np.flatnonzero(keep)
        out.append({"family": np.full(idx.size, name, object), "labels": np.asarray(labels, object)[idx],
                    "kind": np.full(idx.size, str(fam.get("kind")), object),
                    "frm": np.asarray(frm, object)[idx], "to": np.asarray(to, object)[idx],
                    "text": np.array([_value_text(fam, i) for i in idx], object), "weight": w[idx],
                    "w_test": wt[idx], "w_flagged": wf[idx]})


def _concat(parts: list[dict]) -> dict:
    keys = set.intersection(*(set(p) for p in parts))
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def _image_table(scene: Scene, parts: list[dict]) -> ImageTable:
    r = _concat(parts)
    m = len(r["labels"])
    st = np.array([scene.stations[s].params for s in r["station"]]).reshape(m, -1)
    mt = np.array([scene.mounts[k] for k in r["mount"]]).reshape(m, -1)
    pidx = scene.points.index()
    pts = scene.points.xyz_m[[pidx[p] for p in r["point"]]].reshape(m, 3)
    uv_obs = r["uv_px"].reshape(m, 2)
    uv_rep = _reproject_by_model(scene, r["camera"], lambda rows, cam, model: project(
        st[rows], mt[rows], cam, r["a_rad"][rows], r["e_rad"][rows], pts[rows], model, jacobians=False).uv, "")
    diff = np.abs((uv_rep - uv_obs) - r["raw"].reshape(m, 2))
    if np.any(np.isfinite(diff)) and float(np.nanmax(diff)) > 1e-3:
        scene.notes.append(f"reprojections from the result's estimates differ from its stored residuals by up to "
                           f"{float(np.nanmax(diff)):.3g} px: the observations may not be those of this result")
    # an image = one station, camera and pair of readings; numbered in order of first appearance
    keys = [f"{s}\x00{c}\x00{round(a * 1e9)}\x00{round(e * 1e9)}"
            for s, c, a, e in zip(r["station"], r["camera"], r["a_rad"], r["e_rad"])]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    rank = np.empty(first.size, int)
    rank[np.argsort(first)] = np.arange(first.size)
    image = rank[inverse.reshape(-1)]
    face = _faces(scene.stations, r["station"], r["a_rad"], r["e_rad"])
    return ImageTable(r["family"], list(r["labels"]), r["station"], r["camera"], r["mount"], r["point"], r["a_rad"],
                      r["e_rad"], uv_obs, uv_rep, r["weight"], r["w_test"], r["w_flagged"], face,
                      image)
