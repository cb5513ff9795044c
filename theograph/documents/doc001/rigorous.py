"""Rigorous laboratory calibration of a camera's interior orientation with a collimator and a turntable.

The camera sits on a one- or two-axis turntable in front of a collimator (a star at infinity).  For every
turntable pointing the star's image centroid (u, v) px is measured.  This module builds the factor graph of
those readings (:class:`~theograph.factors.collimator.CollimatorFactors`, no linearisation of the model),
solves it, and reports the intrinsics with their covariance, what the data cannot determine, and the result
as a prior for a later field calibration.

Parameters (docs/experiment-001.md section 2 explains the choice):

- camera: ``focal_px``, ``cx_px``, ``cy_px``, optionally ``aspect`` and distortion terms;
- turntable ("station" ``turntable``): ``orientation`` (zero of the A reading relative to the star's
  azimuth), ``index_error`` (zero of the E reading), ``tilt_x`` (the star's elevation above the plane
  normal to the azimuth axis, with the sign of a base tilt), ``mount_yaw``, ``mount_roll`` and optionally
  ``trunnion_tilt``.  ``mount_pitch`` is exactly ``index_error`` and ``collimation`` exactly ``mount_yaw``
  for star images; they are held at zero and absorbed.

A one-axis turntable (``axes='one'``, here scanning A; ``scan='E'`` likewise) determines ``focal_px``,
``cx_px`` (along the scan), the A zero and the roll; ``cy_px`` only if the camera's pitch and the star's
elevation are assumed zero (freeing ``mount_pitch`` or ``index_error`` leaves ``cy_px - f * pitch`` as the
only determined combination), and the A zero only in combination with ``mount_yaw``.
:func:`observability_study` tabulates this.

Image coordinates are pixels (u right, v down; (0, 0) the centre of the top-left pixel); the pixel pitch
converts to millimetres at the edges (:meth:`LabCalibration.intrinsics_mm`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import InputError, ObservabilityError
from theograph.factors.collimator import STAR_DIRECTION_WORLD, CollimatorFactors
from theograph.factors.priors import JointParameterPrior
from theograph.graph import Problem
from theograph.model import distortion as distortion_models
from theograph.model.directions import project_direction
from theograph.model.parameters import (
    MOUNT_NAMES,
    STATION_NAMES,
    ParameterSet,
    camera_parameters,
    camera_specs,
    mount_name,
    mount_parameters,
    split_station_values,
    station_parameters,
)
from theograph.result import Result
from theograph.results import load_calibration, read_result, save_result
from theograph.solver import SolverSettings, solve

__all__ = [
    "CollimatorReadings",
    "JointParameterPrior",
    "LabCalibration",
    "LabSettings",
    "ObservabilityRow",
    "build_lab_problem",
    "format_observability",
    "initial_values",
    "lab_free_parameters",
    "lab_prior",
    "observability_study",
    "simulate_lab_readings",
    "solve_lab",
]

TURNTABLE = "turntable"
CAMERA = "camera"


# ----------------------------------------------------------------------------------------------------------
# Inputs
# ----------------------------------------------------------------------------------------------------------

@dataclass
class CollimatorReadings:
    """Star images at turntable pointings.

    a_rad, e_rad: (M,) raw turntable readings (rad; a one-axis table holds e_rad constant).  uv_px: (M, 2)
    star centroids (px).  sigma_px: centroid sigma, scalar, (M,) or (M, 2) px.  reading_sigma_rad: turntable
    angle noise, scalar or (2,) (A, E) or (M, 2) rad, or None.  direction_world: (3,) or (M, 3) direction
    towards the star (default +y; several collimators give several directions).  group: (M,) int zero
    group of each reading (only used with LabSettings(zeros='per_group')).  image_size_px: (width, height)
    or None; pixel_pitch_m: (m / px) or None, for millimetre results.
    """

    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    sigma_px: object = 0.1
    reading_sigma_rad: object = None
    direction_world: np.ndarray | None = None
    group: np.ndarray | None = None
    image_size_px: tuple[int, int] | None = None
    pixel_pitch_m: float | None = None

    def __post_init__(self):
        self.uv_px = np.array(self.uv_px, dtype=float)
        if self.uv_px.ndim != 2 or self.uv_px.shape[1] != 2:
            raise InputError(f"uv_px must have shape (M, 2), got {self.uv_px.shape}")
        m = self.uv_px.shape[0]
        self.a_rad = np.array(np.broadcast_to(np.asarray(self.a_rad, float), (m,)))
        self.e_rad = np.array(np.broadcast_to(np.asarray(self.e_rad, float), (m,)))
        if self.group is not None:
            self.group = np.array(np.broadcast_to(np.asarray(self.group), (m,)))
        if self.pixel_pitch_m is not None and not self.pixel_pitch_m > 0:
            raise InputError(f"pixel_pitch_m must be > 0, got {self.pixel_pitch_m!r}")

    def __len__(self) -> int:
        return self.uv_px.shape[0]

    def subset(self, mask) -> CollimatorReadings:
        """The readings selected by the boolean or index array ``mask``."""
        idx = np.arange(len(self))[mask]
        m = len(self)

        def per_obs(x, per_obs_ndim):
            arr = None if x is None else np.asarray(x)
            if arr is not None and arr.ndim == per_obs_ndim and arr.shape[0] == m:
                return arr[idx]
            return x

        sigma = self.sigma_px
        if np.ndim(sigma) >= 1 and np.shape(sigma)[0] == m and not (np.shape(sigma) == (2,) and m != 2):
            sigma = np.asarray(sigma)[idx]
        return CollimatorReadings(self.a_rad[idx], self.e_rad[idx], self.uv_px[idx], sigma,
                                  per_obs(self.reading_sigma_rad, 2), per_obs(self.direction_world, 2),
                                  per_obs(self.group, 1), self.image_size_px, self.pixel_pitch_m)

    @property
    def face_right(self) -> np.ndarray:
        """(M,) True where the reading is face right (cos E < 0: the telescope transited)."""
        return np.cos(self.e_rad) < 0.0


@dataclass
class LabSettings:
    """What the lab adjustment estimates.

    axes: 'two' (A and E vary) or 'one' (one reading varies: ``scan`` 'A', the default, or 'E').
    distortion: camera model ('brown' or 'image_radial'); distortion_terms: which of its coefficients to
    estimate (e.g. ('k1',) or ('k1', 'k2', 'p1', 'p2')).  aspect: estimate fy / fx.  trunnion_tilt:
    estimate the turntable's axis non-orthogonality (two-axis only).  collimator_elevation: estimate
    ``tilt_x`` (None: yes for two axes, no for one).  zeros: 'shared' (absolute encoder readings, one
    turntable zero for all readings) or 'per_group' (a zero per ``readings.group``, for tables re-zeroed
    between groups).  free / fix: further parameter names to free or fix ('mount_pitch', 'cy_px', ...),
    to explore what the data determine.
    on_deficiency: passed to the solver ('report' keeps undetermined parameters at their start with NaN
    sigmas; 'raise' raises :class:`ObservabilityError`).
    """

    axes: str = "two"
    scan: str = "A"
    distortion: str = "brown"
    distortion_terms: tuple[str, ...] = ()
    aspect: bool = False
    trunnion_tilt: bool = False
    collimator_elevation: bool | None = None
    zeros: str = "shared"
    free: tuple[str, ...] = ()
    fix: tuple[str, ...] = ()
    on_deficiency: str = "report"
    camera_name: str = CAMERA
    turntable_name: str = TURNTABLE

    def __post_init__(self):
        if self.axes not in ("one", "two"):
            raise InputError(f"axes must be 'one' or 'two', got {self.axes!r}")
        if self.scan not in ("A", "E"):
            raise InputError(f"scan must be 'A' or 'E', got {self.scan!r}")
        if self.zeros not in ("shared", "per_group"):
            raise InputError(f"zeros must be 'shared' or 'per_group', got {self.zeros!r}")
        uses = distortion_models.get(self.distortion).coefficient_names
        bad = [t for t in self.distortion_terms if t not in uses]
        if bad:
            raise InputError(f"distortion terms {bad} are not used by the {self.distortion!r} model (uses {uses})")
        known = set(STATION_NAMES) | set(MOUNT_NAMES) | {s.name for s in camera_specs(self.distortion)}
        unknown = [n for n in (*self.free, *self.fix) if n not in known]
        if unknown:
            raise InputError(f"unknown parameter names in free/fix: {unknown}")


def lab_free_parameters(settings: LabSettings) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """(turntable, mount, camera) parameters that the lab adjustment estimates under ``settings``."""
    camera = ["focal_px", "cx_px", "cy_px"]
    if settings.aspect:
        camera.append("aspect")
    camera += list(settings.distortion_terms)
    one_e = settings.axes == "one" and settings.scan == "E"
    # a one-axis scan about E determines the E zero; the A zero (the star's azimuth) plays the part the
    # star's elevation plays in an A scan and is held, like it, at its start value unless freed
    station = ["index_error" if one_e else "orientation"]
    mount = ["mount_roll"]
    elevation = settings.collimator_elevation
    if elevation is None:
        elevation = settings.axes == "two"
    if settings.axes == "two":
        station.append("index_error")
        mount.append("mount_yaw")
        if settings.trunnion_tilt:
            station.append("trunnion_tilt")
    if elevation and not one_e:
        station.append("tilt_x")
    cam_names = {s.name for s in camera_specs(settings.distortion)}
    for n in settings.free:
        (camera if n in cam_names else mount if n in MOUNT_NAMES else station).append(n)
    keep = lambda names: tuple(n for n in dict.fromkeys(names) if n not in settings.fix)  # noqa: E731
    return keep(station), keep(mount), keep(camera)


def _median_or(x, default):
    x = np.asarray(x, float)
    return float(np.median(x)) if x.size else default


def initial_values(readings: CollimatorReadings, settings: LabSettings, *, focal_px: float | None = None,
                   camera: ParameterSet | None = None, station: ParameterSet | None = None,
                   mount: ParameterSet | None = None) -> tuple[ParameterSet, ParameterSet, ParameterSet]:
    """Start values (turntable, mount, camera): the given ParameterSets, else a rough estimate from the
    readings (the mount: no rotation).

    focal_px: from the slope of u over A (v over E for a one-axis E scan; face-left readings) unless
    given; principal point at the image centre (or the median star position); A and E zeros from the
    median of the inverted small-angle relations ``u = cx - f tan(A + orientation)``,
    ``v = cy + f tan(E + index_error)``.
    """
    a, e, uv = readings.a_rad, readings.e_rad, readings.uv_px
    left = ~readings.face_right
    if not np.any(left):
        raise InputError("the start values need some face-left readings (cos E > 0)")
    al, el, ul, vl = a[left], e[left], uv[left, 0], uv[left, 1]
    if camera is None:
        if readings.image_size_px is not None:
            cx0, cy0 = (np.asarray(readings.image_size_px, float) - 1.0) / 2.0
        else:
            cx0, cy0 = float(np.median(ul)), float(np.median(vl))
        if focal_px is None:
            x, y = (el, vl) if settings.axes == "one" and settings.scan == "E" else (al, ul)
            if np.ptp(x) <= 0:
                raise InputError("cannot guess focal_px: the scanned readings do not vary; pass focal_px")
            focal_px = abs(float(np.polyfit(x, y, 1)[0]))
        camera = camera_parameters({"focal_px": focal_px, "cx_px": cx0, "cy_px": cy0}, settings.distortion)
    else:
        camera = camera.copy()
    if station is None:
        f, cx, cy = camera["focal_px"], camera["cx_px"], camera["cy_px"]
        from theograph.rotations import angles_from_direction

        d = STAR_DIRECTION_WORLD if readings.direction_world is None else np.asarray(readings.direction_world, float)
        d = d.reshape(-1, 3)[0]
        az, elev = (float(x) for x in angles_from_direction(d / np.linalg.norm(d)))
        # A one-axis scan does not determine the other zero: it is set so that the star lies in the scan
        # plane (the same assumption as the document's, which measures one image axis per scan).
        values = {"orientation": _median_or(np.arctan((cx - ul) / f) - al, 0.0)
                  if settings.axes == "two" or settings.scan == "A" else az - float(np.median(al)),
                  "index_error": _median_or(np.arctan((vl - cy) / f) - el, 0.0)
                  if settings.axes == "two" or settings.scan == "E" else elev - float(np.median(el))}
        station = station_parameters(values)
    else:
        station = station.copy()
    return station, (mount_parameters() if mount is None else mount.copy()), camera


def build_lab_problem(readings: CollimatorReadings, settings: LabSettings | None = None, *,
                      station: ParameterSet | None = None, mount: ParameterSet | None = None,
                      camera: ParameterSet | None = None, focal_px: float | None = None) -> Problem:
    """The factor graph of the collimator readings, with the parameters of ``settings`` free.

    ``station``, ``mount``, ``camera``: start values (their states are replaced by ``settings``'s).  With
    ``zeros='per_group'`` one turntable variable ``turntable[g]`` (with its own mount) per group g shares
    the camera.
    """
    settings = settings or LabSettings()
    if len(readings) < 3:
        raise InputError(f"a lab calibration needs at least 3 star images, got {len(readings)}")
    station0, mount0, camera0 = initial_values(readings, settings, focal_px=focal_px, camera=camera,
                                               station=station, mount=mount)
    st_free, mt_free, cam_free = lab_free_parameters(settings)
    station0 = station0.fix(*station0.names).free(*st_free)
    mount0 = mount0.fix(*mount0.names).free(*mt_free)
    camera0 = camera0.fix(*camera0.names).free(*cam_free)
    p = Problem()
    m = len(readings)
    if settings.zeros == "per_group":
        if readings.group is None:
            raise InputError("zeros='per_group' needs readings.group")
        groups = np.asarray(readings.group)
        names = [f"{settings.turntable_name}[{g}]" for g in groups]
        for g in dict.fromkeys(groups.tolist()):
            st_g = station0.copy()
            if station is None:
                # each group's zero from its own readings: the zeros of re-zeroed groups differ
                sel = readings.subset(groups == g)
                if np.any(~sel.face_right):
                    guess, _, _ = initial_values(sel, settings, camera=camera0)
                    for n in ("orientation", "index_error"):
                        st_g[n] = guess[n]
            name = f"{settings.turntable_name}[{g}]"
            p.add_station(name, st_g)
            p.add_mount(name, settings.camera_name, mount0.copy())
    else:
        names = settings.turntable_name
        p.add_station(names, station0)
        p.add_mount(names, settings.camera_name, mount0)
    p.add_camera(settings.camera_name, camera0, settings.distortion)
    labels = [f"star#{i}" + ("@FR" if fr else "") for i, fr in enumerate(readings.face_right)]
    p.add_family(CollimatorFactors(names, settings.camera_name, readings.a_rad, readings.e_rad, readings.uv_px,
                                   readings.sigma_px, direction_world=readings.direction_world,
                                   reading_sigma_rad=readings.reading_sigma_rad, labels=labels))
    n_free = len(st_free) + len(mt_free) + len(cam_free)
    if m * 2 < n_free:
        raise InputError(f"{m} star images cannot determine {n_free} parameters")
    return p


# ----------------------------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------------------------

@dataclass
class LabCalibration:
    """A solved lab calibration.

    result: the :class:`~theograph.result.Result`; camera: the camera ParameterSet at the solution
    (states as estimated); camera_labels, camera_covariance: labels ('camera.focal_px', ...) and (k, k)
    a-priori covariance (px^2, internal units) of the estimated camera parameters; settings; pixel_pitch_m,
    image_size_px as given with the readings.
    """

    result: Result
    camera: ParameterSet
    camera_labels: tuple[str, ...]
    camera_covariance: np.ndarray
    settings: LabSettings
    pixel_pitch_m: float | None = None
    image_size_px: tuple[int, int] | None = None

    @property
    def camera_name(self) -> str:
        return self.settings.camera_name

    def _label(self, parameter: str) -> str:
        if "." in parameter:
            return parameter
        tt = self.settings.turntable_name
        owner = (self.camera_name if parameter in self.camera.names
                 else mount_name(tt, self.camera_name) if parameter in MOUNT_NAMES else tt)
        return f"{owner}.{parameter}"

    def sigma(self, parameter: str, scaled: bool = False) -> float:
        """Standard deviation of one camera or (shared) turntable parameter: 'focal_px' or a full label
        such as 'turntable[2].orientation'."""
        return self.result.sigma(self._label(parameter), scaled)

    def value(self, parameter: str) -> float:
        """Estimate of one camera or turntable parameter (names as for :meth:`sigma`)."""
        return self.result.estimate(self._label(parameter))

    def intrinsics(self) -> dict[str, tuple[float, float]]:
        """{camera parameter: (value, a-priori sigma)} of the estimated camera parameters (internal units)."""
        out = {}
        for lab in self.camera_labels:
            name = lab.rpartition(".")[2]
            out[name] = (self.result.estimate(lab), self.result.sigma(lab))
        return out

    def intrinsics_mm(self) -> dict[str, tuple[float, float]]:
        """Principal distance and principal point in mm (document 001's f, x0, y0: the principal point from
        the sensor's geometric centre), with sigmas; needs pixel_pitch_m and image_size_px."""
        if self.pixel_pitch_m is None or self.image_size_px is None:
            raise InputError("intrinsics_mm needs the readings' pixel_pitch_m and image_size_px")
        from theograph.units import from_internal

        pitch = self.pixel_pitch_m
        centre = (np.asarray(self.image_size_px, float) - 1.0) / 2.0
        f, sf = self.result.estimate(f"{self.camera_name}.focal_px"), self.result.sigma(f"{self.camera_name}.focal_px")
        cx, scx = self.result.estimate(f"{self.camera_name}.cx_px"), self.result.sigma(f"{self.camera_name}.cx_px")
        cy, scy = self.result.estimate(f"{self.camera_name}.cy_px"), self.result.sigma(f"{self.camera_name}.cy_px")
        mm = lambda x: float(from_internal(x * pitch, "mm"))
        return {"f_mm": (mm(f), mm(sf)), "x0_mm": (mm(cx - centre[0]), mm(scx)),
                "y0_mm": (mm(cy - centre[1]), mm(scy))}

    def summary(self) -> dict:
        """JSON-ready summary: intrinsics (value, sigma, unit), sigma0, observability text."""
        res = self.result
        d = {"intrinsics": {k: {"value": v, "sigma": None if not np.isfinite(s) else s,
                                "unit": "px" if k.endswith("_px") else "1"}
                            for k, (v, s) in self.intrinsics().items()},
             "sigma0": res.sigma0, "dof": res.dof, "converged": res.converged,
             "observability": res.observability.text() if res.observability else "",
             "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.settings).items()}}
        if self.pixel_pitch_m is not None and self.image_size_px is not None:
            d["intrinsics_mm"] = {k: {"value": v, "sigma": s} for k, (v, s) in self.intrinsics_mm().items()}
        d["pixel_pitch_m"] = self.pixel_pitch_m
        d["image_size_px"] = list(self.image_size_px) if self.image_size_px is not None else None
        return _json_ready(d)

    def save(self, path) -> Path:
        """Write the result file (schema theograph.result/2) with a ``collimator_lab`` section."""
        return save_result(self.result, path, project={"kind": "collimator-lab"},
                           extra={"collimator_lab": self.summary()})


def _json_ready(x):
    if isinstance(x, dict):
        return {k: _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x


def solve_lab(readings: CollimatorReadings, settings: LabSettings | None = None, *,
              station: ParameterSet | None = None, mount: ParameterSet | None = None,
              camera: ParameterSet | None = None, focal_px: float | None = None,
              solver: SolverSettings | None = None) -> LabCalibration:
    """Build and solve the lab calibration; returns the intrinsics with their covariance.

    The observability report is in ``.result.observability``; with on_deficiency='report' (default)
    undetermined parameters keep their start values and get NaN sigmas.
    """
    settings = settings or LabSettings()
    problem = build_lab_problem(readings, settings, station=station, mount=mount, camera=camera, focal_px=focal_px)
    solver = solver or SolverSettings(on_deficiency=settings.on_deficiency, covariance="parameters")
    res = solve(problem, solver)
    cam_var = problem[settings.camera_name]
    labels, cov = res.covariance(settings.camera_name)
    cam = cam_var.params.copy()
    cam.values = problem.value(cam_var).copy()
    return LabCalibration(res, cam, tuple(labels), np.array(cov), settings, readings.pixel_pitch_m,
                          tuple(readings.image_size_px) if readings.image_size_px is not None else None)


# ----------------------------------------------------------------------------------------------------------
# The lab result as a prior
# ----------------------------------------------------------------------------------------------------------

def lab_prior(source, camera: str, parameters=None, *, scaled: bool = False, inflate: float = 1.0,
              lab_camera: str | None = None) -> JointParameterPrior:
    """The lab intrinsics as a joint prior on the field problem's camera ``camera``.

    source: a :class:`LabCalibration` or the path of its saved result file.  parameters: which camera
    parameters (default: all estimated in the lab).  scaled: multiply the covariance by the lab's
    a-posteriori variance factor.  inflate: multiply the sigmas by this factor (e.g. for a lens that may
    have moved between lab and field).  lab_camera: the camera's name in the lab result (default: its only
    camera).  Raises :class:`ObservabilityError` if a requested parameter was undetermined in the lab.
    """
    if not inflate > 0:
        raise InputError(f"inflate must be > 0, got {inflate!r}")
    if isinstance(source, LabCalibration):
        labels = [lab.rpartition(".")[2] for lab in source.camera_labels]
        values = {n: source.result.estimate(f"{source.camera_name}.{n}") for n in labels}
        cov = source.camera_covariance * (source.result.variance_factor if scaled else 1.0)
    else:
        cal = load_calibration(source)
        names = list(cal.cameras)
        if lab_camera is None:
            if len(names) != 1:
                raise InputError(f"{source}: {len(names)} cameras ({names}); say which with lab_camera=")
            lab_camera = names[0]
        if lab_camera not in cal.cameras or lab_camera not in cal.covariance:
            raise InputError(f"{source}: no camera {lab_camera!r} with a covariance (have {names})")
        full_labels, cov = cal.covariance[lab_camera]
        labels = [lab.rpartition(".")[2] for lab in full_labels]
        values = {n: cal.cameras[lab_camera][n] for n in labels}
        if scaled:
            vf = read_result(source)["statistics"].get("variance_factor")
            if vf is None:
                raise InputError(f"{source}: no variance factor to scale by")
            cov = cov * vf
    parameters = tuple(labels if parameters is None else parameters)
    missing = [n for n in parameters if n not in labels]
    if missing:
        raise InputError(f"the lab did not estimate {missing} (it estimated {labels})")
    idx = [labels.index(n) for n in parameters]
    sub = np.asarray(cov, float)[np.ix_(idx, idx)] * inflate ** 2
    bad = [n for n, i in zip(parameters, range(len(idx))) if not np.isfinite(sub[i, i])]
    if bad:
        raise ObservabilityError(f"the lab calibration did not determine {bad}; it cannot be a prior for them")
    return JointParameterPrior([(camera, n) for n in parameters], [values[n] for n in parameters], sub,
                               name="lab prior")


# ----------------------------------------------------------------------------------------------------------
# Simulation (our model; for examples, tests and the observability study)
# ----------------------------------------------------------------------------------------------------------

def simulate_lab_readings(camera: ParameterSet, station: ParameterSet, mount: ParameterSet | None = None, *,
                          axes: str = "two", scan: str = "A",
                          n_a: int = 9, n_e: int = 7, margin: float = 0.05, image_size_px=(1280, 1024),
                          sigma_px: float = 0.05, reading_sigma_rad: float = 0.0, face_right: bool = False,
                          direction_world=STAR_DIRECTION_WORLD, distortion: str = "brown",
                          pixel_pitch_m: float | None = None, noise: bool = True, seed=None) -> CollimatorReadings:
    """Star images of a true camera on a true turntable, over a grid of pointings that fills the sensor.

    The grid spans the field of view (less ``margin`` of it at each edge) in n_a azimuth x n_e elevation
    steps (one-axis: n_a * n_e steps of the ``scan`` reading, the other pointing at the star); pointings
    whose star falls off the
    sensor are dropped.  Turntable noise: the table stands at reading + N(0, reading_sigma_rad); centroid
    noise N(0, sigma_px) (both only if ``noise``; sigma_px and reading_sigma_rad are still recorded as
    the readings' a-priori sigmas).  face_right adds the same pointings in face right.
    """
    if axes not in ("one", "two") or scan not in ("A", "E"):
        raise InputError(f"axes must be 'one' or 'two' and scan 'A' or 'E', got {axes!r}, {scan!r}")
    rng = np.random.default_rng(seed)
    w, h = image_size_px
    f = camera["focal_px"]
    half_a = (1.0 - 2 * margin) * np.arctan(0.5 * w / f)
    half_e = (1.0 - 2 * margin) * np.arctan(0.5 * h / (f * camera["aspect"]))
    d = np.asarray(direction_world, float)
    from theograph.rotations import angles_from_direction

    az, el = angles_from_direction(d / np.linalg.norm(d))
    a_c = float(az) - station["orientation"]
    e_c = float(el) - station["index_error"]
    if axes == "two":
        g = np.array([(x, y) for x in np.linspace(-half_a, half_a, n_a) for y in np.linspace(-half_e, half_e, n_e)])
    elif scan == "A":
        g = np.column_stack([np.linspace(-half_a, half_a, n_a * n_e), np.zeros(n_a * n_e)])
    else:
        g = np.column_stack([np.zeros(n_a * n_e), np.linspace(-half_e, half_e, n_a * n_e)])
    a = a_c + g[:, 0]
    e = e_c + g[:, 1]
    if face_right:
        a = np.concatenate([a, a + np.pi])
        e = np.concatenate([e, np.pi - e])
    n = a.size
    k = 1.0 if noise else 0.0
    noisy_a = axes == "two" or scan == "A"
    noisy_e = axes == "two" or scan == "E"
    a_true = a + (k * reading_sigma_rad * rng.standard_normal(n) if noisy_a else 0.0)
    e_true = e + (k * reading_sigma_rad * rng.standard_normal(n) if noisy_e else 0.0)
    S = np.repeat(station.values[None], n, 0)
    M = np.repeat((mount_parameters() if mount is None else mount).values[None], n, 0)
    C = np.repeat(camera.values[None], n, 0)
    uv = project_direction(S, M, C, a_true, e_true, d, distortion, jacobians=False).uv
    uv = uv + k * sigma_px * rng.standard_normal(uv.shape)
    inside = (uv[:, 0] > -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < h - 0.5)
    rs = None
    if reading_sigma_rad > 0:
        rs = np.array([reading_sigma_rad if noisy_a else 0.0, reading_sigma_rad if noisy_e else 0.0])
    return CollimatorReadings(a[inside], e[inside], uv[inside], sigma_px, rs, None if d.shape == (3,) and
                              np.allclose(d, STAR_DIRECTION_WORLD) else d, None, (w, h), pixel_pitch_m)


# ----------------------------------------------------------------------------------------------------------
# Observability study
# ----------------------------------------------------------------------------------------------------------

@dataclass
class ObservabilityRow:
    """One configuration: name; axes; face_right; the extra parameter freed (or '' for the default set);
    ok: nothing undetermined; findings: the solver's words; sigmas: {parameter: a-priori sigma} of the
    camera parameters and the turntable zero (NaN when undetermined)."""

    name: str
    axes: str
    face_right: bool
    extra: str
    ok: bool
    findings: list[str] = field(default_factory=list)
    sigmas: dict[str, float] = field(default_factory=dict)


DEFAULT_STUDY_CAMERA = {"focal_px": 6000.0, "cx_px": 652.0, "cy_px": 498.0}
DEFAULT_STUDY_TURNTABLE = {"orientation": 0.01, "index_error": -0.004, "tilt_x": 0.002, "mount_pitch": 0.003,
                           "mount_yaw": -0.002, "mount_roll": 0.005}


def observability_study(*, camera: dict | None = None, turntable: dict | None = None, sigma_px: float = 0.05,
                        reading_sigma_rad: float = 4.8e-6, configurations=None) -> list[ObservabilityRow]:
    """What a one- and a two-axis turntable determine: the default parameter set of each, and the default
    set plus one more parameter at a time (noise-free data at the truth, a-priori sigmas for sigma_px and
    reading_sigma_rad).  configurations: list of (name, axes, face_right, extra parameter or '')."""
    cam = camera_parameters({**DEFAULT_STUDY_CAMERA, **(camera or {})})
    tt_values, mt_values = split_station_values({**DEFAULT_STUDY_TURNTABLE, **(turntable or {})})
    tt, mt = station_parameters(tt_values), mount_parameters(mt_values)
    if configurations is None:
        configurations = [("one-axis", "one", False, ""), ("one-axis", "one", False, "mount_pitch"),
                           ("one-axis", "one", False, "index_error"), ("one-axis", "one", False, "mount_yaw"),
                           ("one-axis", "one", False, "tilt_x"), ("one-axis", "one", False, "aspect"),
                           ("two-axis", "two", False, ""), ("two-axis", "two", False, "aspect"),
                           ("two-axis", "two", False, "trunnion_tilt"), ("two-axis", "two", False, "mount_pitch"),
                           ("two-axis", "two", False, "collimation"), ("two-axis", "two", False, "tilt_y"),
                           ("two-axis, both faces", "two", True, ""),
                           ("two-axis, both faces", "two", True, "collimation")]
    rows = []
    for name, axes, fr, extra in configurations:
        if fr and axes == "one":
            raise InputError("face_right needs a two-axis turntable")
        rd = simulate_lab_readings(cam, tt, mt, axes=axes, sigma_px=sigma_px, reading_sigma_rad=reading_sigma_rad,
                                   face_right=fr, noise=False)
        settings = LabSettings(axes=axes, free=(extra,) if extra else (), on_deficiency="report")
        lab = solve_lab(rd, settings, station=tt, mount=mt, camera=cam)
        res = lab.result
        rep = res.observability
        findings = [f.message for f in rep.findings] if rep else []
        sig = {}
        for lab_name in ("camera.focal_px", "camera.cx_px", "camera.cy_px", "camera.aspect",
                         "turntable.orientation", "turntable.index_error", "turntable/camera.mount_pitch",
                         "turntable/camera.mount_yaw", "turntable/camera.mount_roll", "turntable.tilt_x"):
            var = lab_name.rpartition(".")[0]
            v = res.problem[var]
            if v.mask[v.labels.index(lab_name)]:
                sig[lab_name] = res.sigma(lab_name)
        rows.append(ObservabilityRow(name, axes, fr, extra, bool(rep.ok) if rep else True, findings, sig))
    return rows


def format_observability(rows: list[ObservabilityRow]) -> str:
    """Plain-text table of :func:`observability_study` (sigmas in px and arcsec)."""
    from theograph.units import arcsec_from_rad

    lines = []
    for r in rows:
        head = (f"{r.name}{' + ' + r.extra if r.extra else ' (default set)'}: "
                + ("determined" if r.ok else "NOT determined"))
        parts = []
        for k, s in r.sigmas.items():
            short = k.split(".")[1]
            if k.startswith("camera.") and short != "aspect":
                parts.append(f"{short} {s:.3g} px")
            elif short == "aspect":
                parts.append(f"aspect {s:.2g}")
            else:
                parts.append(f"{short} {float(arcsec_from_rad(s)):.3g}\"")
        lines.append(head)
        lines.append("    sigma: " + ", ".join(parts))
        for f in r.findings:
            lines.append("    " + f)
    return "\n".join(lines)
