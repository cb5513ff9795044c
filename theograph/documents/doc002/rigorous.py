"""Rigorous two-pole calibration of a T-type theodolite-camera (document 002's configuration) as a factor graph.

One :class:`~theograph.graph.Problem` over one station ``S`` (theograph's instrument model,
docs/conventions.md) combines

- camera images of the pole tops: :class:`~theograph.factors.projection.ProjectionFactors` (OpenCV pixels);
- telescope sightings of the pole tops, face left and face right: the theodolite's own readings with its
  crosshair on the pole, :class:`~theograph.factors.sighting.SightingFactors`;
- the surveyed coordinates: the pole tops are point variables under
  :class:`~theograph.factors.priors.PointPriors` (or fixed when their sigma is zero) and the rotation centre
  is under parameter priors (or fixed).

Estimated by default: ``orientation`` (document's g), ``index_error`` (h), the camera mount
``mount_pitch/yaw/roll`` (~ c_y, c_x, roll) and the projection centre ``ecc_x, ecc_y, ecc_z`` (t_z, -t_y,
t_x); the intrinsics are held (as in the document).  Images alone cannot separate the index error from the
mount pitch (in a rigid instrument both tilt the view about the trunnion axis by the same amount in both
faces; docs/observability-002.md): without sightings :func:`calibrate_two_pole` holds ``index_error`` at its
starting value and says so, and the result reports h + c_y, which the images do determine.

Input: :class:`TwoPoleMeasurementSet` (ENU world, OpenCV pixels), built in code, converted from the document's
frames with :func:`measurements_from_doc002`, or read from a project (``pole`` observations, the pole tops as
control) with :func:`load_two_pole_measurements`; :func:`write_two_pole_project` writes one
(docs/experiment-002.md section 8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from theograph.documents.doc002.baseline import Doc002Params, TwoPoleMeasurements
from theograph.documents.doc002.conversions import (
    DOC002_MODEL_PARAMETERS,
    DOC002_PARAM_NAMES,
    doc002_camera_to_parameters,
    doc002_from_parameters,
    doc002_jacobian,
    doc002_pixels_to_opencv,
    doc002_points_to_world,
)
from theograph.errors import FileFormatError, InputError
from theograph.factors.priors import ParameterPriors, PointPriors
from theograph.factors.projection import ProjectionFactors
from theograph.factors.sighting import SightingFactors
from theograph.graph import Problem
from theograph.model.parameters import (
    CAMERA_PARAMETERS,
    N_STATION,
    ParameterSet,
    Prior,
    join_theodolite_camera,
    split_theodolite_camera,
)
from theograph.model.parameters import THEODOLITE_CAMERA_INDEX as STATION_INDEX
from theograph.model.parameters import THEODOLITE_CAMERA_NAMES as STATION_NAMES
from theograph.model.parameters import theodolite_camera_parameters as station_parameters
from theograph.observability import (
    ObservabilityReport,
    analyse_with_priors,
    estimable,
    information_matrix,
    scaled_null_space,
)
from theograph.result import Result
from theograph.solver import SolverSettings, solve
from theograph.units import (
    arcsec_from_rad,
    deg_from_rad,
)

STATION = "S"
CAMERA = "C"
MOUNT = f"{STATION}/{CAMERA}"
IMAGES = "images"
SIGHTINGS = "sightings"
#: Document-parameter combinations the rigid model's images determine besides the parameters themselves.
DOC002_COMBINATIONS = ("h_plus_c_y",)


# --------------------------------------------------------------------------------------------------------------
# Measurements
# --------------------------------------------------------------------------------------------------------------

def _vec3(name, v):
    a = np.asarray(v, float).reshape(-1)
    if a.shape == (1,):
        a = np.repeat(a, 3)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be 3 finite values (or one), got {v!r}")
    return a


@dataclass
class TwoPoleMeasurementSet:
    """Everything the rigorous two-pole calibration uses, in theograph's frames (world ENU [m], OpenCV
    pixels, raw encoder readings [rad]; face right = readings (A + pi, pi - E)).

    - ``station_m`` (3,): surveyed rotation centre; ``station_sigma_m`` (3,): its standard deviation per axis
      (0 = exact: held fixed).
    - ``poles_m``: pole name -> (3,) surveyed pole top; ``pole_sigma_m``: name -> (3,) sigmas (0 = exact).
    - ``camera``: camera ParameterSet (intrinsics; states as given, normally all fixed), ``distortion``,
      ``image_size_px`` (width, height).
    - images (M rows): ``image_pole`` (M,) pole names, ``image_a_rad``, ``image_e_rad`` (M,),
      ``image_uv_px`` (M, 2), ``image_sigma_px`` (M, 2) [px] (or one scalar / (u, v) pair for all rows).
    - sightings (K rows, may be empty): ``sighting_pole`` (K,), ``sighting_a_rad``, ``sighting_e_rad`` (K,),
      ``sighting_sigma_rad`` (K, 2) reading sigmas (horizontal, vertical) [rad] (or a scalar / pair).
    - ``initial``: starting values of station parameters (name -> internal units; default zero).
    """

    station_m: np.ndarray
    poles_m: dict
    camera: ParameterSet
    image_pole: list = field(default_factory=list)
    image_a_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    image_e_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    image_uv_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    image_sigma_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    sighting_pole: list = field(default_factory=list)
    sighting_a_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sighting_e_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sighting_sigma_rad: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    station_sigma_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pole_sigma_m: dict = field(default_factory=dict)
    distortion: str = "brown"
    image_size_px: tuple = (0, 0)
    initial: dict = field(default_factory=dict)

    def __post_init__(self):
        self.station_m = _vec3("station_m", self.station_m)
        self.station_sigma_m = _vec3("station_sigma_m", self.station_sigma_m)
        if not self.poles_m:
            raise InputError("no poles given")
        self.poles_m = {str(k): _vec3(f"pole {k!r}", v) for k, v in self.poles_m.items()}
        self.pole_sigma_m = {k: _vec3(f"sigma of pole {k!r}", self.pole_sigma_m.get(k, 0.0)) for k in self.poles_m}
        if np.any(self.station_sigma_m < 0) or any(np.any(s < 0) for s in self.pole_sigma_m.values()):
            raise InputError("survey sigmas must be >= 0")
        if not isinstance(self.camera, ParameterSet) or self.camera.specs != CAMERA_PARAMETERS:
            raise InputError(f"camera must be a camera ParameterSet, got {type(self.camera).__name__}")
        m = len(self.image_pole)
        self.image_pole = [str(p) for p in self.image_pole]
        self.image_a_rad = np.asarray(self.image_a_rad, float).reshape(-1)
        self.image_e_rad = np.asarray(self.image_e_rad, float).reshape(-1)
        self.image_uv_px = np.asarray(self.image_uv_px, float).reshape(-1, 2)
        self.image_sigma_px = np.broadcast_to(np.asarray(self.image_sigma_px, float), (m, 2)).copy() \
            if np.size(self.image_sigma_px) in (1, 2) else np.asarray(self.image_sigma_px, float).reshape(-1, 2)
        k = len(self.sighting_pole)
        self.sighting_pole = [str(p) for p in self.sighting_pole]
        self.sighting_a_rad = np.asarray(self.sighting_a_rad, float).reshape(-1)
        self.sighting_e_rad = np.asarray(self.sighting_e_rad, float).reshape(-1)
        self.sighting_sigma_rad = np.broadcast_to(np.asarray(self.sighting_sigma_rad, float), (k, 2)).copy() \
            if np.size(self.sighting_sigma_rad) in (1, 2) else np.asarray(self.sighting_sigma_rad, float).reshape(-1, 2)
        for what, arrays, n in (("image", (self.image_a_rad, self.image_e_rad, self.image_uv_px,
                                           self.image_sigma_px), m),
                                ("sighting", (self.sighting_a_rad, self.sighting_e_rad, self.sighting_sigma_rad), k)):
            shapes = [a.shape[0] for a in arrays]
            if any(s != n for s in shapes):
                raise InputError(f"{what} rows disagree: {n} pole names but arrays of lengths {shapes}")
            for a in arrays:
                if not np.all(np.isfinite(a)):
                    raise InputError(f"{what} data contain non-finite values")
        if np.any(self.image_sigma_px <= 0) or np.any(self.sighting_sigma_rad <= 0):
            raise InputError("image and sighting sigmas must be positive")
        unknown = sorted(set(self.image_pole + self.sighting_pole) - set(self.poles_m))
        if unknown:
            raise InputError(f"observations refer to unknown poles {unknown}; known: {sorted(self.poles_m)}")
        if m + k == 0:
            raise InputError("no images and no sightings given")
        bad = [n for n in self.initial if n not in STATION_INDEX]
        if bad:
            raise InputError(f"unknown station parameters in initial: {bad}")

    @property
    def n_images(self) -> int:
        return len(self.image_pole)

    @property
    def n_sightings(self) -> int:
        return len(self.sighting_pole)

    def without_sightings(self) -> TwoPoleMeasurementSet:
        return replace(self, sighting_pole=[], sighting_a_rad=np.zeros(0), sighting_e_rad=np.zeros(0),
                       sighting_sigma_rad=np.zeros((0, 2)))

    def without_images(self) -> TwoPoleMeasurementSet:
        return replace(self, image_pole=[], image_a_rad=np.zeros(0), image_e_rad=np.zeros(0),
                       image_uv_px=np.zeros((0, 2)), image_sigma_px=np.zeros((0, 2)))

    def faces(self, which: str = "image") -> np.ndarray:
        """'left'/'right' per image (or sighting) row, from the vertical reading (face right: cos E < 0)."""
        e = self.image_e_rad if which == "image" else self.sighting_e_rad
        return np.where(np.cos(e) < 0.0, "right", "left")


def measurements_from_doc002(meas: TwoPoleMeasurements, *, sigma_px=1.0, raster: str = "mirrored",
                             station_sigma_m=0.0, pole_sigma_m=0.0, sightings=None,
                             sighting_sigma_rad=None) -> TwoPoleMeasurementSet:
    """The document's measurement set (W frame, the document's pixels) -> :class:`TwoPoleMeasurementSet`.

    Points -> ENU, pixels -> OpenCV (mirrored about u0 for ``raster='mirrored'``), readings unchanged, K ->
    camera parameters (fixed).  ``sigma_px``: image sigma (scalar or (u, v)); ``station_sigma_m``,
    ``pole_sigma_m``: survey sigmas (scalar or (3,), 0 = exact).  ``sightings``: optional list of
    (pole 'near'/'far', a_rad, e_rad) telescope readings, with ``sighting_sigma_rad`` (scalar or (2,))."""
    obs = meas.to_observations()
    uv = doc002_pixels_to_opencv(obs.uv, meas.camera, raster)
    poles = {"near": doc002_points_to_world(meas.near_pole), "far": doc002_points_to_world(meas.far_pole)}
    sig = np.broadcast_to(np.asarray(sigma_px, float), (2,))
    kw = {}
    if sightings:
        if sighting_sigma_rad is None:
            raise InputError("sightings given without sighting_sigma_rad")
        kw = dict(sighting_pole=[s[0] for s in sightings], sighting_a_rad=[s[1] for s in sightings],
                  sighting_e_rad=[s[2] for s in sightings],
                  sighting_sigma_rad=np.broadcast_to(np.asarray(sighting_sigma_rad, float), (len(sightings), 2)))
    return TwoPoleMeasurementSet(
        station_m=doc002_points_to_world(meas.station), poles_m=poles,
        camera=doc002_camera_to_parameters(meas.camera),
        image_pole=[im.pole for im in meas.images], image_a_rad=obs.a, image_e_rad=obs.e, image_uv_px=uv,
        image_sigma_px=np.tile(sig, (len(obs), 1)), station_sigma_m=station_sigma_m,
        pole_sigma_m={k: pole_sigma_m for k in poles}, image_size_px=(meas.camera.width, meas.camera.height),
        **kw)


# --------------------------------------------------------------------------------------------------------------
# The graph
# --------------------------------------------------------------------------------------------------------------

@dataclass
class TwoPoleSettings:
    """Choices of the rigorous calibration.

    ``free``: station parameters to estimate (default the document's eight: orientation, index_error,
    mount_pitch/yaw/roll, ecc_x/y/z).  ``telescope_collimation``: also estimate the telescope's own
    collimation (needs sightings in both faces; images see it only together with mount_yaw).
    ``hold_index_error``: 'auto' holds it at its starting value when there are no sightings (images alone
    determine only index_error + mount_pitch), True always, False never (the solver then reports the
    inseparable pair and, with ``on_deficiency='report'``, holds that direction instead).
    ``on_deficiency``, ``max_iterations``: passed to the solver.  ``scale_sigmas``: multiply the reported
    sigmas by the a-posteriori sigma0 (default: a-priori sigmas from the given observation sigmas)."""

    free: tuple = DOC002_MODEL_PARAMETERS
    telescope_collimation: bool = False
    hold_index_error: object = "auto"
    on_deficiency: str = "report"
    max_iterations: int = 100
    scale_sigmas: bool = False
    check_observability: bool = True


def _station_parameters(ms: TwoPoleMeasurementSet, free, hold) -> ParameterSet:
    st = station_parameters({"x": ms.station_m[0], "y": ms.station_m[1], "z": ms.station_m[2]})
    for name, v in ms.initial.items():
        st[name] = v
    st.fix(*st.names).free(*[n for n in free if n not in hold])
    for i, name in enumerate(("x", "y", "z")):
        if ms.station_sigma_m[i] > 0:
            st.prior(name, ms.station_m[i], ms.station_sigma_m[i])
    return st


def resolve_free(ms: TwoPoleMeasurementSet, settings: TwoPoleSettings) -> tuple[tuple, tuple]:
    """(free parameters, held parameters) for this data set and settings."""
    free = tuple(settings.free) + (("collimation",) if settings.telescope_collimation and
                                   "collimation" not in settings.free else ())
    unknown = [n for n in free if n not in STATION_INDEX]
    if unknown:
        raise InputError(f"unknown station parameters {unknown} in settings.free")
    hold = settings.hold_index_error
    if hold not in ("auto", True, False):
        raise InputError(f"hold_index_error must be 'auto', True or False, got {hold!r}")
    held = ()
    if "index_error" in free and (hold is True or (hold == "auto" and ms.n_sightings == 0 and ms.n_images > 0)):
        held = ("index_error",)
    return tuple(n for n in free if n not in held), held


def build_two_pole_problem(ms: TwoPoleMeasurementSet, settings: TwoPoleSettings | None = None) -> Problem:
    """The factor graph of a measurement set: station ``S``, camera ``C``, one point per pole (fixed when
    its survey sigma is zero, else under :class:`PointPriors`), the families ``images`` and
    ``sightings`` (those that have rows)."""
    settings = settings or TwoPoleSettings()
    free, held = resolve_free(ms, settings)
    problem = Problem()
    station, mount = split_theodolite_camera(_station_parameters(ms, free, held))
    problem.add_station(STATION, station)
    problem.add_mount(STATION, CAMERA, mount)
    problem.add_camera(CAMERA, ms.camera.copy(), ms.distortion)
    surveyed = []
    for name, p in ms.poles_m.items():
        exact = not np.any(ms.pole_sigma_m[name] > 0)
        problem.add_point(name, p, fixed=exact)
        if not exact:
            surveyed.append(name)
    if surveyed:
        if any(np.any(ms.pole_sigma_m[n] <= 0) for n in surveyed):
            raise InputError("a pole's survey sigma must be positive on all three axes or zero on all")
        problem.add_family(PointPriors(surveyed, np.array([ms.poles_m[n] for n in surveyed]),
                                       sigma_m=np.array([ms.pole_sigma_m[n] for n in surveyed]),
                                       name="surveyed poles"))
    if ms.n_images:
        faces = ms.faces("image")
        problem.add_family(ProjectionFactors(STATION, CAMERA, ms.image_pole, ms.image_a_rad, ms.image_e_rad,
                                             ms.image_uv_px, ms.image_sigma_px, name=IMAGES,
                                             labels=[f"{p}@{f}#{i}" for i, (p, f) in
                                                     enumerate(zip(ms.image_pole, faces))]))
    if ms.n_sightings:
        faces = ms.faces("sighting")
        problem.add_family(SightingFactors(STATION, ms.sighting_pole, ms.sighting_a_rad, ms.sighting_e_rad,
                                           ms.sighting_sigma_rad[:, 0], ms.sighting_sigma_rad[:, 1],
                                           name=SIGHTINGS, labels=[f"{p}@{f}#{i}" for i, (p, f) in
                                                                   enumerate(zip(ms.sighting_pole, faces))]))
    return problem


def _instrument_values(problem: Problem) -> np.ndarray:
    """The station's and its camera's mount's values (21,), as the document's conversions take them."""
    return np.concatenate([problem.value(STATION), problem.value(MOUNT)])


def _doc_rows(station_values, names):
    """Jacobian rows (9, n) of the document's parameters + h + c_y w.r.t. the station parameters ``names``."""
    J = doc002_jacobian(station_values, names)
    return np.vstack([J, J[1] + J[3]])


DOC_KEYS = DOC002_PARAM_NAMES + DOC002_COMBINATIONS


# --------------------------------------------------------------------------------------------------------------
# Observability
# --------------------------------------------------------------------------------------------------------------

@dataclass
class TwoPoleObservability:
    """Which parameters a measurement set determines (linearised at the starting values or a solution).

    ``report``: the framework's :class:`ObservabilityReport` (words); ``labels`` (n) estimated parameters,
    ``eigenvalues`` (n,) of the unit-diagonal information matrix; ``sigma``: label -> a-priori standard
    deviation (internal units; NaN where not determined); ``doc002_sigma``: the document's names (and
    'h_plus_c_y') -> sigma (NaN where not determined); ``determined``: those document names that are."""

    report: ObservabilityReport
    labels: list
    eigenvalues: np.ndarray
    sigma: dict
    doc002_sigma: dict
    determined: tuple


def two_pole_observability(ms: TwoPoleMeasurementSet, settings: TwoPoleSettings | None = None,
                           station_values=None) -> TwoPoleObservability:
    """Observability of a measurement set at ``station_values`` ((21,), default the starting values): the
    report in words (via :func:`theograph.observability.analyse_with_priors`), the scaled eigenvalues and the
    sigma of every estimated parameter and of the document's parameters where determined."""
    settings = settings or TwoPoleSettings(hold_index_error=False)
    problem = build_two_pole_problem(ms, settings)
    problem.add_family(ParameterPriors())   # the surveyed station position, as solve() would add it
    if station_values is not None:
        values = np.asarray(station_values, float)
        problem.value(STATION)[:] = values[:N_STATION]
        problem.value(MOUNT)[:] = values[N_STATION:]
    evaluated = problem.evaluate(jacobians=True, robust=False)
    report = analyse_with_priors(problem, evaluated)
    H, labels, _ = information_matrix(problem, evaluated)
    s, V0, ev = scaled_null_space(H)
    Hs = H * s[:, None] * s[None, :]
    C = np.linalg.pinv(Hs, rcond=1e-12, hermitian=True) * s[:, None] * s[None, :]
    est = estimable(np.eye(len(labels)), s, V0)
    sigma = {lab: (float(np.sqrt(C[i, i])) if est[i] else math.nan) for i, lab in enumerate(labels)}
    mine = (STATION + ".", MOUNT + ".")
    names = [lab.rpartition(".")[2] for lab in labels if lab.startswith(mine)]
    idx = [i for i, lab in enumerate(labels) if lab.startswith(mine)]
    rows = np.zeros((len(DOC_KEYS), len(labels)))
    rows[:, idx] = _doc_rows(_instrument_values(problem), names)
    ok = estimable(rows, s, V0) & (np.abs(rows).sum(axis=1) > 0)
    dsig = {k: (float(np.sqrt(max(rows[j] @ C @ rows[j], 0.0))) if ok[j] else math.nan)
            for j, k in enumerate(DOC_KEYS)}
    return TwoPoleObservability(report, labels, ev, sigma, dsig, tuple(k for k, o in zip(DOC_KEYS, ok) if o))


# --------------------------------------------------------------------------------------------------------------
# Calibration
# --------------------------------------------------------------------------------------------------------------

@dataclass
class TwoPoleResult:
    """Result of :func:`calibrate_two_pole`.

    ``solve``: the SolveResult; ``station``: estimated station ParameterSet; ``free``/``held``: estimated and
    held parameters; ``sigma``: station parameter -> sigma (internal units; NaN if undetermined, 0 if held);
    ``doc002``: the estimate in the document's parameters (:class:`Doc002Params`, mirrored raster) and
    ``doc002_sigma`` (document names and 'h_plus_c_y' -> sigma [rad, m], NaN if not determined);
    ``doc002_status``: name -> 'determined', 'held', 'given h' (determined only with h held at its start),
    or 'undetermined'; ``observability``: the solver's report; ``image_mean_abs_px`` (u, v) and
    ``image_rms_px``; ``sighting_rms_arcsec`` (horizontal, vertical) or None; ``notes`` in words."""

    solve: Result
    station: ParameterSet
    free: tuple
    held: tuple
    sigma: dict
    doc002: Doc002Params
    doc002_sigma: dict
    doc002_status: dict
    observability: ObservabilityReport | None
    image_mean_abs_px: tuple | None
    image_rms_px: tuple | None
    sighting_rms_arcsec: tuple | None
    notes: list

    @property
    def converged(self) -> bool:
        return self.solve.converged

    @property
    def h_plus_c_y(self) -> float:
        return self.doc002.h + self.doc002.c_y

    def table(self) -> list[dict]:
        """One row per document parameter: name, value and sigma in display units (deg / m), status."""
        out = []
        vals = dict(zip(DOC002_PARAM_NAMES, self.doc002.as_vector()))
        vals["h_plus_c_y"] = self.h_plus_c_y
        for k in DOC_KEYS:
            ang = k not in ("t_x", "t_y", "t_z")
            f = float(deg_from_rad(1.0)) if ang else 1.0
            out.append({"parameter": k, "unit": "deg" if ang else "m", "value": vals[k] * f,
                        "sigma": self.doc002_sigma[k] * f, "status": self.doc002_status[k]})
        return out

    def text(self) -> str:
        lines = [(f"two-pole calibration: {'converged' if self.converged else 'NOT converged'} "
                  f"({self.solve.reason}), sigma0 {self.solve.sigma0:.3f}, dof {self.solve.dof}")]
        lines.append(f"{'parameter':<11} {'value':>14} {'sigma':>12}  status")
        for r in self.table():
            u = "deg" if r["unit"] == "deg" else "m"
            lines.append(f"{r['parameter']:<11} {r['value']:>12.6f} {u:<3} {r['sigma']:>10.6f}  {r['status']}")
        if self.image_mean_abs_px is not None:
            lines.append(f"image residuals: mean |error| {self.image_mean_abs_px[0]:.4f} px horizontal, "
                         f"{self.image_mean_abs_px[1]:.4f} px vertical")
        if self.sighting_rms_arcsec is not None:
            lines.append(f"sighting residuals: rms {self.sighting_rms_arcsec[0]:.2f}\" horizontal, "
                         f"{self.sighting_rms_arcsec[1]:.2f}\" vertical")
        if self.observability is not None:
            lines.append("observability: " + self.observability.text())
        lines += self.notes
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """Plain data for a JSON summary (NaN and inf as None; internal units for the station, display
        units in ``doc002``).  The full result file: ``theograph.results.save_result(self.solve, path)``."""
        d = {"doc002": self.table(), "free": list(self.free), "held": list(self.held),
             "station": {n: {"value": self.station[n], "sigma": self.sigma.get(n, 0.0)} for n in self.free + self.held},
             "image_mean_abs_px": self.image_mean_abs_px, "sighting_rms_arcsec": self.sighting_rms_arcsec,
             "observability": None if self.observability is None else self.observability.to_dict(),
             "notes": list(self.notes), "converged": self.converged, "sigma0": self.solve.sigma0}
        return _strict(d)


def _strict(x):
    if isinstance(x, dict):
        return {k: _strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_strict(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.ndarray):
        return _strict(x.tolist())
    return x


def calibrate_two_pole(measurements: TwoPoleMeasurementSet, settings: TwoPoleSettings | None = None) -> TwoPoleResult:
    """Build the graph of ``measurements`` (a :class:`TwoPoleMeasurementSet` or a path for
    :func:`load_two_pole_measurements`), solve it, and express the result in the document's parameters with
    sigmas and a status per parameter."""
    ms = load_two_pole_measurements(measurements) if isinstance(measurements, (str, Path)) else measurements
    settings = settings or TwoPoleSettings()
    free, held = resolve_free(ms, settings)
    problem = build_two_pole_problem(ms, settings)
    result = solve(problem, SolverSettings(on_deficiency=settings.on_deficiency, covariance="parameters",
                                           max_iterations=settings.max_iterations,
                                           check_observability=settings.check_observability))
    st_var, mt_var = problem[STATION], problem[MOUNT]
    station = join_theodolite_camera(st_var.params, mt_var.params)
    station.values[:] = _instrument_values(problem)
    scale = result.sigma0 if settings.scale_sigmas and np.isfinite(result.sigma0) else 1.0
    labels = list(st_var.estimated_labels()) + list(mt_var.estimated_labels())
    names = [lab.rpartition(".")[2] for lab in labels]
    # The raw (gauge-constrained) covariance; the solver's marginals have NaN rows for undetermined labels.
    keys = [v.key for v in (st_var, mt_var) if v.dim]
    C = (result.covariances.joint(keys) if keys else np.zeros((0, 0))) * scale**2
    sigma = {}
    for i, n in enumerate(names):
        sigma[n] = math.nan if labels[i] in result.undetermined else float(np.sqrt(C[i, i]))
    for n in held:
        sigma[n] = 0.0
    doc, _ = doc002_from_parameters(station, approximate=True)
    rows = _doc_rows(_instrument_values(problem), names) if names else np.zeros((len(DOC_KEYS), 0))
    ok = np.abs(rows).sum(axis=1) > 0
    if result.undetermined:
        # which document parameters the undetermined directions leave alone (h + c_y, for one)
        H, hlabels, _ = information_matrix(problem)
        s, V0, _ = scaled_null_space(H)
        rows_h = np.zeros((len(DOC_KEYS), len(hlabels)))
        rows_h[:, [hlabels.index(lab) for lab in labels]] = rows
        ok &= estimable(rows_h, s, V0)
    dsig, status = {}, {}
    for j, k in enumerate(DOC_KEYS):
        touches_held = k in ("h",) and "index_error" in held
        if touches_held:
            dsig[k], status[k] = math.nan, "held"
        elif ok[j]:
            dsig[k] = float(np.sqrt(max(rows[j] @ C @ rows[j], 0.0)))
            status[k] = "given h" if ("index_error" in held and k in ("c_y", "t_x", "t_y")) else "determined"
        else:
            dsig[k], status[k] = math.nan, "undetermined"
    notes = []
    if "index_error" in held:
        notes.append(f"index_error (h) held at {deg_from_rad(station['index_error']):.6f} deg: without telescope "
                     "sightings the images determine only h + c_y (index_error + mount_pitch); c_y, t_x and t_y are "
                     "given for that h.")
    img = sig = None
    img_rms = None
    if ms.n_images:
        r = result.family(IMAGES).raw
        img = (float(np.mean(np.abs(r[:, 0]))), float(np.mean(np.abs(r[:, 1]))))
        img_rms = (float(np.sqrt(np.mean(r[:, 0] ** 2))), float(np.sqrt(np.mean(r[:, 1] ** 2))))
    if ms.n_sightings:
        r = arcsec_from_rad(result.family(SIGHTINGS).raw)
        sig = (float(np.sqrt(np.mean(r[:, 0] ** 2))), float(np.sqrt(np.mean(r[:, 1] ** 2))))
    return TwoPoleResult(result, station, free, held, sigma, doc, dsig, status, result.observability, img, img_rms,
                         sig, notes)


# --------------------------------------------------------------------------------------------------------------
# As an ordinary project
# --------------------------------------------------------------------------------------------------------------

def write_two_pole_project(ms: TwoPoleMeasurementSet, out_dir, *, name: str = "two-pole",
                           description: str = "", settings: TwoPoleSettings | None = None) -> Path:
    """``ms`` as an ordinary project in ``out_dir``: ``project.toml`` (station ``S`` carrying camera ``C``
    with fixed intrinsics, the station position under its survey sigma, the document's eight parameters
    free as :func:`resolve_free` decides), ``control.csv`` (the pole tops with their survey sigmas) and
    ``poles.csv`` (kind ``pole``: the images and the telescope readings).  ``theograph calibrate`` solves
    it as :func:`calibrate_two_pole` does."""
    from theograph.files.output import prepare_folder
    from theograph.files.writer import TomlWriter, parameter_lines, write_csv, write_text_atomic
    from theograph.kinds.pole import KIND as POLE
    from theograph.kinds.pole import PoleObservations

    settings = settings or TwoPoleSettings()
    out = Path(out_dir)
    prepare_folder(out)
    free, held = resolve_free(ms, settings)
    st = _station_parameters(ms, free, held)
    station, mount = split_theodolite_camera(st)
    m, k = ms.n_images, ms.n_sightings
    faces = list(ms.faces("image")) + list(ms.faces("sighting"))
    obs = PoleObservations("", "poles", "calibration", list(range(1, m + k + 1)), None, [STATION] * (m + k),
                           ms.image_pole + ms.sighting_pole, np.concatenate([ms.image_a_rad, ms.sighting_a_rad]),
                           np.concatenate([ms.image_e_rad, ms.sighting_e_rad]),
                           np.vstack([ms.image_uv_px, np.full((k, 2), np.nan)]),
                           np.vstack([ms.image_sigma_px, np.zeros((k, 2))]),
                           np.vstack([np.zeros((m, 2)), ms.sighting_sigma_rad]), faces,
                           np.arange(m + k) < m, [CAMERA] * m + [None] * k)
    POLE.write(obs, out / "poles.csv", "Document 002's pole observations: images (u, v) and telescope readings, "
                                       "both faces")
    rows = []
    for pole, xyz in ms.poles_m.items():
        sig = ms.pole_sigma_m[pole]
        rows.append([pole, *map(float, xyz), *(float(x) if x > 0 else None for x in sig)])
    write_csv(out / "control.csv", ["point", "x_m", "y_m", "z_m", "sigma_x_m", "sigma_y_m", "sigma_z_m"], rows,
              "Surveyed pole tops (rows without sigmas are exact)")
    w = TomlWriter()
    w.comment("Document 002 (Liu Yaodeng et al. 2024): a T-type theodolite-camera calibrated from two surveyed\n"
              "poles, face left and face right.  Written by theograph.documents.doc002.rigorous.write_two_pole_project.")
    w.set("schema", "theograph.project/1")
    w.set("name", name)
    if description:
        w.set("description", description)
    w.table("cameras", CAMERA)
    w.set("distortion", ms.distortion)
    if ms.image_size_px[0] and ms.image_size_px[1]:
        w.set("width_px", int(ms.image_size_px[0]))
        w.set("height_px", int(ms.image_size_px[1]))
    parameter_lines(w, ms.camera)
    w.table("stations", STATION)
    w.set("camera", CAMERA)
    parameter_lines(w, join_theodolite_camera(station, mount))
    w.table("control")
    w.set("file", "control.csv")
    w.array_table("observations")
    w.set("type", POLE.name)
    w.set("file", "poles.csv")
    return write_text_atomic(out / "project.toml", w.text())


def load_two_pole_measurements(path) -> TwoPoleMeasurementSet:
    """The measurement set of a two-pole project (one station carrying one camera, ``pole`` observations,
    the pole tops in ``[control]``), e.g. the one :func:`write_two_pole_project` writes; errors name the file,
    line and field."""
    from theograph.kinds.pole import PoleObservations
    from theograph.project import load_project

    project = load_project(path)
    poles = [o for o in project.observations if isinstance(o, PoleObservations)]
    where = str(project.path)
    if len(project.stations) != 1 or not poles:
        raise FileFormatError("a two-pole project has one station and 'pole' observations", path=where)
    (sname, spec), = project.stations.items()
    if spec.camera is None:
        raise FileFormatError(f"station {sname!r} carries {len(spec.mounts)} cameras; a two-pole project has one",
                              path=where, field=f"stations.{sname}")
    if project.control is None:
        raise FileFormatError("the pole tops belong in [control] (surveyed coordinates and sigmas)", path=where)
    c = project.control
    cam = project.cameras[spec.camera]
    st = join_theodolite_camera(spec.params, spec.mounts[spec.camera])
    sig = np.array([st.states[n].sigma if isinstance(st.states[n], Prior) else 0.0 for n in ("x", "y", "z")])
    pole_sig = {n: np.sqrt(np.diag(c.cov_m2[i])) for i, n in enumerate(c.names)}
    kw = {"image_pole": [], "image_a_rad": [], "image_e_rad": [], "image_uv_px": [], "image_sigma_px": [],
          "sighting_pole": [], "sighting_a_rad": [], "sighting_e_rad": [], "sighting_sigma_rad": []}
    for o in poles:
        img, tel = np.flatnonzero(o.image), np.flatnonzero(~o.image)
        kw["image_pole"] += [o.point[r] for r in img]
        kw["sighting_pole"] += [o.point[r] for r in tel]
        for key, arr in (("image_a_rad", o.a_rad[img]), ("image_e_rad", o.e_rad[img]), ("image_uv_px", o.uv_px[img]),
                         ("image_sigma_px", o.sigma_px[img]), ("sighting_a_rad", o.a_rad[tel]),
                         ("sighting_e_rad", o.e_rad[tel]), ("sighting_sigma_rad", o.sigma_read_rad[tel])):
            kw[key].append(arr)
    for key in ("image_a_rad", "image_e_rad", "sighting_a_rad", "sighting_e_rad"):
        kw[key] = np.concatenate(kw[key])
    for key in ("image_uv_px", "image_sigma_px", "sighting_sigma_rad"):
        kw[key] = np.vstack(kw[key])
    initial = {n: float(st[n]) for n in st.names if st[n] != 0.0 and n not in ("x", "y", "z")}
    try:
        return TwoPoleMeasurementSet(station_m=np.array([st[n] for n in ("x", "y", "z")]),
                                     poles_m={n: c.xyz_m[i] for i, n in enumerate(c.names)}, camera=cam.params.copy(),
                                     station_sigma_m=sig, pole_sigma_m=pole_sig, distortion=cam.distortion,
                                     image_size_px=(cam.width_px or 0, cam.height_px or 0), initial=initial, **kw)
    except InputError as exc:
        raise FileFormatError(str(exc), path=where) from None


__all__ = [
    "DOC_KEYS",
    "STATION_NAMES",
    "TwoPoleMeasurementSet",
    "TwoPoleObservability",
    "TwoPoleResult",
    "TwoPoleSettings",
    "build_two_pole_problem",
    "calibrate_two_pole",
    "information_matrix",
    "load_two_pole_measurements",
    "measurements_from_doc002",
    "resolve_free",
    "write_two_pole_project",
    "two_pole_observability",
]
