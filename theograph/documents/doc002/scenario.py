"""Scenarios of document 002 (two-pole T-type theodolite calibration): the section 4.1 simulation, the section
4.2 field geometry, one Monte-Carlo trial of the three studies of section 4.1, and the section 4.2 reprojection
statistics.  Geometry is in the document's frames (W: X north, Y up, Z east; see
:mod:`theograph.documents.doc002.baseline`).

Pointings: every pole is imaged in each face at the nominal pointing of eq (6) / eq (10) (needed by the linear
method) plus at the other offsets of a grid (section 3.4 step 4 says only "according to the field of view";
the grid is this module's choice).  An offset (da, de) turns the sight by da in azimuth and de in elevation
(reduced to face left), so the pole moves across the image.  Image noise: independent zero-mean Gaussian per
coordinate with standard deviation ``sigma_px`` (the document's "variance delta" in pixels is read as a
standard deviation).  Points that fall outside the sensor are kept (the document does not discuss it) and
flagged in ``in_image``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.documents.doc002.baseline import (
    MODELS,
    Doc002Camera,
    Doc002Params,
    Doc002Refinement,
    LinearEstimate,
    PoleImage,
    TwoPoleMeasurements,
    nominal_pointing,
    parameter_errors,
    pole_direction,
    project_doc002,
    refine_doc002,
    reprojection_mean_abs,
    two_pole_linear,
)
from theograph.errors import InputError
from theograph.units import rad_from_deg, wrap_two_pi


def grid_offsets_deg(step_a_deg: float, step_e_deg: float) -> tuple:
    """3 x 3 pointing grid (da, de) [deg] around the pole, nominal (0, 0) first."""
    grid = [(0.0, 0.0)] + [(i * step_a_deg, j * step_e_deg) for i in (-1, 0, 1) for j in (-1, 0, 1)
                           if (i, j) != (0, 0)]
    return tuple(grid)


@dataclass
class TwoPoleScenario:
    """A simulated data set: ``truth`` parameters, the ``measurements`` (noisy pixels), the noise-free pixels
    ``uv_true`` (N, 2) [px] in the order of ``measurements.images``, ``in_image`` (N,) bool, the pointing
    offsets (N, 2) (da, de) [rad], the generating ``model`` and noise ``sigma_px`` (u, v)."""

    truth: Doc002Params
    measurements: TwoPoleMeasurements
    uv_true: np.ndarray
    in_image: np.ndarray
    offsets: np.ndarray
    model: str
    sigma_px: tuple[float, float]


def _direction_w(azimuth, elevation):
    """Unit vector in W (X north, Y up, Z east) for azimuth clockwise from north and elevation [rad]."""
    return np.array([np.cos(elevation) * np.cos(azimuth), np.sin(elevation), np.cos(elevation) * np.sin(azimuth)])


def _sigma_pair(sigma_px) -> tuple[float, float]:
    s = np.broadcast_to(np.asarray(sigma_px, float), (2,))
    if np.any(s < 0) or not np.all(np.isfinite(s)):
        raise InputError(f"image noise sigma must be finite and >= 0, got {sigma_px!r}")
    return float(s[0]), float(s[1])


def build_scenario(rng: np.random.Generator, truth: Doc002Params, station, near_pole, far_pole,
                   camera: Doc002Camera, *, offsets_deg, sigma_px=0.0, model: str = "rigid") -> TwoPoleScenario:
    """Image both poles in both faces at every pointing offset (da, de) [deg] of ``offsets_deg`` (P, 2) and add
    Gaussian noise ``sigma_px`` (scalar or (u, v) pair) [px].  Images are ordered pole (near, far), face (left,
    right), offset."""
    if model not in MODELS:
        raise InputError(f"unknown model {model!r}; expected one of {MODELS}")
    sig = _sigma_pair(sigma_px)
    offs = rad_from_deg(np.asarray(offsets_deg, float).reshape(-1, 2))
    station = np.asarray(station, float).reshape(3)
    rows = []
    for pole, point in (("near", np.asarray(near_pole, float)), ("far", np.asarray(far_pole, float))):
        direction = pole_direction(station, point)
        for face in ("left", "right"):
            a0, e0 = nominal_pointing(direction, face)
            s = 1.0 if face == "left" else -1.0
            for da, de in offs:
                rows.append((pole, face, float(wrap_two_pi(a0 + da)), e0 + s * de, point, da, de))
    a = np.array([r[2] for r in rows])
    e = np.array([r[3] for r in rows])
    X = np.array([r[4] for r in rows])
    uv_true = project_doc002(truth, a, e, X, camera=camera, station=station, model=model)
    uv = uv_true + rng.normal(size=uv_true.shape) * np.array(sig)
    images = [PoleImage(r[0], r[2], r[3], r[1], float(uv[k, 0]), float(uv[k, 1])) for k, r in enumerate(rows)]
    meas = TwoPoleMeasurements(station, near_pole, far_pole, camera, images)
    return TwoPoleScenario(truth, meas, uv_true, camera.in_image(uv_true),
                           np.array([[r[5], r[6]] for r in rows]), model, sig)


# --------------------------------------------------------------------------------------------------------------
# Section 4.1: numerical simulation
# --------------------------------------------------------------------------------------------------------------

@dataclass
class SimulationSettings:
    """Section 4.1 (defaults are the document's; units in the names).  Station at the origin (t_WT = 0).

    g, h, c_x, c_y ~ U(-error_range_deg, error_range_deg); t_y, t_z ~ U(-t_range_m, t_range_m); t_x = t_x_m
    (given); roll = roll_deg (the document has none); pole tops at near_dist_m / far_dist_m from the station,
    azimuths ~ U(azimuth_range_deg), elevations ~ U(elevation_range_deg), independently per pole.
    offsets_deg: pointing grid (this module's choice, +-1.5 deg, inside the 11.5 deg field of view)."""

    f_px: float = 10000.0
    image_size_px: tuple[int, int] = (2000, 2000)
    principal_point_px: tuple[float, float] = (1000.0, 1000.0)
    error_range_deg: float = 2.0
    t_range_m: float = 0.5
    t_x_m: float = 0.0
    roll_deg: float = 0.0
    near_dist_m: float = 90.0
    far_dist_m: float = 270.0
    azimuth_range_deg: tuple[float, float] = (0.0, 180.0)
    elevation_range_deg: tuple[float, float] = (-1.0, 3.0)
    sigma_px: float = 0.0
    offsets_deg: tuple = field(default_factory=lambda: grid_offsets_deg(1.5, 1.5))
    model: str = "rigid"

    def camera(self) -> Doc002Camera:
        return Doc002Camera(self.f_px, self.f_px, *self.principal_point_px, *self.image_size_px)


def simulate_section41(rng: np.random.Generator, settings: SimulationSettings | None = None) -> TwoPoleScenario:
    """One random section 4.1 data set (truth drawn from ``rng``, then image noise)."""
    s = settings or SimulationSettings()
    if not 0 < s.near_dist_m < s.far_dist_m:
        raise InputError(f"need 0 < near_dist_m < far_dist_m, got {s.near_dist_m}, {s.far_dist_m}")
    ang = rad_from_deg(rng.uniform(-s.error_range_deg, s.error_range_deg, 4))
    t_yz = rng.uniform(-s.t_range_m, s.t_range_m, 2)
    truth = Doc002Params(g=ang[0], h=ang[1], c_x=ang[2], c_y=ang[3], roll=float(rad_from_deg(s.roll_deg)),
                         t_x=s.t_x_m, t_y=t_yz[0], t_z=t_yz[1])
    az = rad_from_deg(rng.uniform(*s.azimuth_range_deg, 2))
    el = rad_from_deg(rng.uniform(*s.elevation_range_deg, 2))
    near = s.near_dist_m * _direction_w(az[0], el[0])
    far = s.far_dist_m * _direction_w(az[1], el[1])
    return build_scenario(rng, truth, np.zeros(3), near, far, s.camera(), offsets_deg=s.offsets_deg,
                          sigma_px=s.sigma_px, model=s.model)


# --------------------------------------------------------------------------------------------------------------
# Section 4.2: field geometry
# --------------------------------------------------------------------------------------------------------------

#: Table 1, optimised values (t_x was not optimised; taken as 0).
TABLE1_OPTIMISED = dict(t_y_m=0.0143, t_z_m=0.1444, g_deg=0.3771, c_x_deg=0.2756, h_deg=0.0183, c_y_deg=0.0351)
#: Table 1, linear values.
TABLE1_LINEAR = dict(t_y_m=0.0145, t_z_m=0.1450, g_deg=0.3765, c_x_deg=0.2765, h_deg=0.0191, c_y_deg=0.0346)
#: Section 4.2 mean |reprojection error| [px] (horizontal, vertical), linear and optimised.
FIELD_MEAN_ABS_LINEAR_PX = (0.7321, 0.7146)
FIELD_MEAN_ABS_OPTIMISED_PX = (0.2744, 0.2287)


def table1_params(values: dict = TABLE1_OPTIMISED, t_x_m: float = 0.0) -> Doc002Params:
    """Doc002Params from a Table 1 row (degrees and metres)."""
    return Doc002Params(g=float(rad_from_deg(values["g_deg"])), h=float(rad_from_deg(values["h_deg"])),
                        c_x=float(rad_from_deg(values["c_x_deg"])), c_y=float(rad_from_deg(values["c_y_deg"])),
                        roll=0.0, t_x=t_x_m, t_y=values["t_y_m"], t_z=values["t_z_m"])


@dataclass
class FieldSettings:
    """Section 4.2: station and pole tops in the document's world frame [m] (printed as "WGS84 ECEF", but the
    numbers are a local frame with Y up: heights 190-193 m, 93 m and 272 m to the poles), K = 9750 px,
    1280 x 800 px, principal point (640, 400); 9 images per pole per face (3 x 3 pointing grid of +-2 deg in
    azimuth and +-1.2 deg in elevation, this module's choice); truth = Table 1 optimised values, t_x = 0.

    sigma_px (u, v): chosen so that the optimised mean |error| matches the document's 0.2744 / 0.2287 px
    (see docs/method-002.md): E|r| = sigma sqrt(2/pi) sqrt(1 - P/N) with N = 72 equations, P = 7."""

    station_m: tuple = (-220.32, 190.044, 4745.37)
    near_pole_m: tuple = (-192.79, 191.34, 4834.15)
    far_pole_m: tuple = (47.28, 192.66, 4791.45)
    f_px: float = 9750.0
    image_size_px: tuple[int, int] = (1280, 800)
    principal_point_px: tuple[float, float] = (640.0, 400.0)
    truth: Doc002Params = field(default_factory=table1_params)
    offsets_deg: tuple = field(default_factory=lambda: grid_offsets_deg(2.0, 1.2))
    sigma_px: tuple[float, float] = (0.36, 0.30)
    model: str = "rigid"

    def camera(self) -> Doc002Camera:
        return Doc002Camera(self.f_px, self.f_px, *self.principal_point_px, *self.image_size_px)


def field_section42(rng: np.random.Generator, settings: FieldSettings | None = None) -> TwoPoleScenario:
    """The section 4.2 data set simulated from the Table 1 truth (36 images) with image noise."""
    s = settings or FieldSettings()
    return build_scenario(rng, s.truth, s.station_m, s.near_pole_m, s.far_pole_m, s.camera(),
                          offsets_deg=s.offsets_deg, sigma_px=s.sigma_px, model=s.model)


# --------------------------------------------------------------------------------------------------------------
# Trials
# --------------------------------------------------------------------------------------------------------------

@dataclass
class TrialResult:
    """One trial: truth, linear estimate, LM refinement (or None) and their absolute errors (dicts of
    :func:`theograph.documents.doc002.baseline.parameter_errors`, rad and m)."""

    truth: Doc002Params
    linear: LinearEstimate
    lm: Doc002Refinement | None
    linear_errors: dict
    lm_errors: dict | None


@dataclass
class StudySpec:
    """One study of section 4.1: the swept keyword of :func:`run_trial` and its values, the fixed keywords and
    the number of trials per value (200 in the document)."""

    parameter: str
    values: tuple
    fixed: dict
    trials: int = 200


#: The three studies of section 4.1 (figures 5, 6, 7).
STUDIES = {
    "noise": StudySpec("sigma_px", tuple(np.round(np.arange(0.0, 2.0001, 0.1), 10)),
                       dict(t_x_m=0.0, near_dist_m=90.0)),
    "t_x": StudySpec("t_x_m", tuple(np.round(np.arange(-2.0, 2.0001, 0.1), 10)),
                     dict(sigma_px=1.0, near_dist_m=90.0)),
    "near_distance": StudySpec("near_dist_m", tuple(float(x) for x in np.arange(9.0, 225.0001, 9.0)),
                               dict(sigma_px=1.0, t_x_m=0.5)),
}


def default_lm_fixed(model: str) -> tuple[str, ...]:
    """Parameters the trials hold in the LM: ('h',) for the rigid model, where only h + c_y is determined
    (with h free, image noise walks h and c_y tens of degrees along the null direction), else ()."""
    return ("h",) if model == "rigid" else ()


def run_trial(rng: np.random.Generator, *, sigma_px: float = 0.0, t_x_m: float = 0.0, near_dist_m: float = 90.0,
              far_dist_m: float = 270.0, model: str = "rigid", lm_model: str | None = None,
              linear_variant: str = "document", face_right_pole: str = "near", run_lm: bool = True,
              lm_t_x: str = "free", lm_fixed: tuple[str, ...] | None = None,
              settings: SimulationSettings | None = None) -> TrialResult:
    """One trial of the section 4.1 studies: simulate (``model``), run the linear method (``linear_variant``)
    and, if ``run_lm``, the document's LM (``lm_model``, default = ``model``; t_x per ``lm_t_x``; parameters
    ``lm_fixed`` held, default :func:`default_lm_fixed`) from it."""
    base = settings or SimulationSettings()
    s = SimulationSettings(**{**base.__dict__, "sigma_px": sigma_px, "t_x_m": t_x_m, "near_dist_m": near_dist_m,
                              "far_dist_m": far_dist_m, "model": model})
    sc = simulate_section41(rng, s)
    lin = two_pole_linear(sc.measurements, variant=linear_variant, face_right_pole=face_right_pole)
    lin_err = parameter_errors(lin.params, sc.truth)
    lm = lm_err = None
    if run_lm:
        lm_model = lm_model or model
        lm = refine_doc002(sc.measurements.to_observations(), lin.params, model=lm_model, t_x=lm_t_x,
                           fixed=default_lm_fixed(lm_model) if lm_fixed is None else lm_fixed)
        lm_err = parameter_errors(lm.params, sc.truth)
    return TrialResult(sc.truth, lin, lm, lin_err, lm_err)


@dataclass
class FieldReprojection:
    """Section 4.2 statistics: mean |reprojection error| (horizontal, vertical) [px] with the linear and the
    LM parameters, the two parameter sets and the scenario."""

    linear_mean_abs_px: tuple[float, float]
    lm_mean_abs_px: tuple[float, float]
    linear: LinearEstimate
    lm: Doc002Refinement
    scenario: TwoPoleScenario


def field_reprojection(rng: np.random.Generator, settings: FieldSettings | None = None, *,
                       linear_variant: str = "document", lm_model: str | None = None, lm_t_x: str = "fixed",
                       lm_fixed: tuple[str, ...] | None = None, face_right_pole: str = "near") -> FieldReprojection:
    """Simulate section 4.2 and compute its statistics (the document did not optimise t_x: ``lm_t_x='fixed'``
    at the linear value 0; 'bounded' projects onto [0, 0.5] m; ``lm_fixed`` as in :func:`run_trial`)."""
    s = settings or FieldSettings()
    sc = field_section42(rng, s)
    obs = sc.measurements.to_observations()
    model = lm_model or s.model
    lin = two_pole_linear(sc.measurements, variant=linear_variant, face_right_pole=face_right_pole)
    lm = refine_doc002(obs, lin.params, model=model, t_x=lm_t_x,
                       fixed=default_lm_fixed(model) if lm_fixed is None else lm_fixed)
    return FieldReprojection(reprojection_mean_abs(lin.params, obs, model=model),
                             reprojection_mean_abs(lm.params, obs, model=model), lin, lm, sc)
