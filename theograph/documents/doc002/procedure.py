"""Document 002's two-face pole procedure (section 3.4) on a motorised theodolite-camera.

For each surveyed pole top the theodolite is pointed, through its driver (any
:class:`~theograph.instruments.base.Pointer`, e.g. :class:`~theograph.instruments.LeicaGeoCom`), at the
pole's direction from the surveyed rotation centre (eq 6: azimuth clockwise from north, elevation) in face
left, and at the face-right pointing of eq (10) (``a + 180 deg``, ``180 deg - e``), each optionally on a grid
of small offsets; at every pointing the angles are read, an image is taken, and the pole top is measured in
it (:func:`theograph.procedures.measure.measure_pole`).  Optionally the telescope's own sightings are taken
too: an ``aim(pole, p_world, face)`` callback puts the crosshair on the pole top (an observer, ATR, or
:class:`theograph.simulate.camera_images.SimulatedOperator`) and the readings are recorded.

The result, :class:`TwoFaceSession`, gives the measurement set of the rigorous calibration
(:meth:`TwoFaceSession.measurement_set` -> :class:`theograph.documents.doc002.rigorous.TwoPoleMeasurementSet`: ENU world,
OpenCV pixels, raw readings) and of the document's own method (:meth:`TwoFaceSession.doc002_measurements`
-> :class:`theograph.documents.doc002.baseline.TwoPoleMeasurements`: the document's frame W (X north, Y up, Z east)
and its pixel raster, mirrored left-right about u0 relative to OpenCV's -- docs/method-002.md section 7).

The readings used for an image are the mean of one reading just before and one just after the exposure;
when they differ by more than ``max_motion_rad`` the instrument was still moving and the image is skipped.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from theograph.documents.doc002.baseline import (
    Doc002Camera,
    PoleImage,
    TwoPoleMeasurements,
    face_right_pointing,
    pole_direction,
)
from theograph.errors import ConvergenceError, InputError, InstrumentError
from theograph.instruments.base import AngleReading, wrap_azimuth, wrap_elevation
from theograph.model.parameters import ParameterSet
from theograph.procedures.measure import measure_pole
from theograph.units import rad_from_arcsec, rad_from_deg, wrap_pi

__all__ = ["Pointing", "TwoFaceSettings", "PoleObservation", "PoleSighting", "TwoFaceSession",
           "pole_pointings", "grid_offsets_rad", "run_two_face"]


def grid_offsets_rad(step_a_deg: float = 1.0, step_e_deg: float = 0.6, n: int = 3) -> list[tuple[float, float]]:
    """n x n pointing offsets (da, de) [rad] centred on the nominal pointing, nominal first."""
    if n < 1 or n % 2 == 0:
        raise InputError(f"n must be odd and >= 1, received {n!r}")
    k = np.arange(n) - n // 2
    out = [(0.0, 0.0)]
    for i in k:
        for j in k:
            if i or j:
                out.append((float(rad_from_deg(i * step_a_deg)), float(rad_from_deg(j * step_e_deg))))
    return out


@dataclass(frozen=True)
class Pointing:
    """One planned pointing: pole name, face, readings a_rad, e_rad to command, offset (da, de) [rad] from
    the nominal pointing of eq (6) / eq (10) (in face-left terms: the line of sight is da to the right and
    de above the pole's direction), nominal (offset zero)."""

    pole: str
    face: str
    a_rad: float
    e_rad: float
    offset_rad: tuple
    nominal: bool


def _directions(station_m, poles_m: dict) -> dict:
    """Eq (6) for every pole, computed in the document's frame (it is the ENU azimuth and elevation)."""
    from theograph.documents.doc002.conversions import doc002_points_from_world

    st_w = doc002_points_from_world(np.asarray(station_m, float))
    return {name: pole_direction(st_w, doc002_points_from_world(np.asarray(p, float)))
            for name, p in poles_m.items()}


def pole_pointings(station_m, poles_m: dict, offsets_rad=((0.0, 0.0),), faces=("left", "right"),
                   face_right_poles=None) -> list[Pointing]:
    """The pointing plan: every face in ``faces`` (face left first, so the instrument transits once), every
    pole, every offset.  ``face_right_poles``: names of the poles imaged in face right (default all).
    station_m (3,), poles_m {name: (3,)} in the world frame (ENU) [m]."""
    if not poles_m:
        raise InputError("no poles given")
    for f in faces:
        if f not in ("left", "right"):
            raise InputError(f"faces must be 'left'/'right', received {f!r}")
    right_poles = set(poles_m if face_right_poles is None else face_right_poles)
    unknown = right_poles - set(poles_m)
    if unknown:
        raise InputError(f"face_right_poles names unknown poles {sorted(unknown)}; known: {sorted(poles_m)}")
    dirs = _directions(station_m, poles_m)
    plan = []
    for face in faces:
        for name, d in dirs.items():
            if face == "right" and name not in right_poles:
                continue
            for da, de in offsets_rad:
                a, e = d.azimuth + da, d.elevation + de
                if face == "right":
                    a, e = face_right_pointing(a, e)
                plan.append(Pointing(name, face, wrap_azimuth(a), wrap_elevation(e), (float(da), float(de)),
                                     da == 0.0 and de == 0.0))
    return plan


@dataclass
class TwoFaceSettings:
    """Choices of :func:`run_two_face`.

    offsets_rad: pointing offsets per pole and face (default: the nominal pointing only, as the document's
    linear method needs; :func:`grid_offsets_rad` for a grid).  faces; face_right_poles (None: all).
    measure_method: 'edge_fit' or 'profiles' (:func:`theograph.targets.measure_pole_top`); roi_options
    for :func:`theograph.procedures.measure.pole_top_roi`.  max_motion_rad: largest change of a reading
    across an exposure.  sighting_sigma_rad: (a, e) sigma given to telescope sightings [rad].
    """

    offsets_rad: list = field(default_factory=lambda: [(0.0, 0.0)])
    faces: tuple = ("left", "right")
    face_right_poles: tuple | None = None
    measure_method: str = "edge_fit"
    roi_options: dict = field(default_factory=dict)
    max_motion_rad: float = float(rad_from_arcsec(5.0))
    sighting_sigma_rad: tuple = (float(rad_from_arcsec(1.0)), float(rad_from_arcsec(1.0)))


@dataclass(frozen=True)
class PoleObservation:
    """One image of a pole top: the pointing, the readings (a_rad, e_rad) [rad] (mean around the exposure),
    t_s (exposure time), uv_px (2,) OpenCV pixels, cov_px2 (2, 2), ok (quality flags clear), notes."""

    pointing: Pointing
    a_rad: float
    e_rad: float
    t_s: float
    uv_px: np.ndarray
    cov_px2: np.ndarray | None
    ok: bool
    notes: str = ""

    @property
    def pole(self) -> str:
        return self.pointing.pole

    @property
    def face(self) -> str:
        return "right" if math.cos(self.e_rad) < 0 else "left"


@dataclass(frozen=True)
class PoleSighting:
    """A telescope sighting of a pole top: pole, face, reading (the driver's AngleReading), sigma_rad (2,)."""

    pole: str
    face: str
    reading: AngleReading
    sigma_rad: tuple


@dataclass
class TwoFaceSession:
    """Everything the procedure measured.

    station_m (3,), poles_m {name: (3,)}: the surveyed geometry (ENU) [m]; camera: the camera ParameterSet
    (intrinsics, as known); image_size_px (W, H); observations: list of :class:`PoleObservation`;
    sightings: list of :class:`PoleSighting`; skipped: list of (Pointing, reason) that gave no measurement.
    """

    station_m: np.ndarray
    poles_m: dict
    camera: ParameterSet
    image_size_px: tuple
    distortion: str = "brown"
    observations: list = field(default_factory=list)
    sightings: list = field(default_factory=list)
    skipped: list = field(default_factory=list)

    def measurement_set(self, *, sigma_px=None, sigma_floor_px: float = 0.0, station_sigma_m=0.0,
                        pole_sigma_m=0.0, with_sightings: bool = True):
        """The :class:`theograph.documents.doc002.rigorous.TwoPoleMeasurementSet` of the session (ENU, OpenCV pixels).

        sigma_px: image sigma (scalar or (u, v)) for every image; None (default): each measurement's own
        sigma, with ``sigma_floor_px`` added in quadrature (pointing and model errors the fit cannot see).
        station_sigma_m, pole_sigma_m: survey sigmas (0 = exact)."""
        from theograph.documents.doc002.rigorous import TwoPoleMeasurementSet

        obs = [o for o in self.observations]
        if not obs and not self.sightings:
            raise InputError("the session holds no pole images and no sightings")
        if sigma_px is None:
            sig = []
            for o in obs:
                if o.cov_px2 is None:
                    raise InputError(f"image of pole {o.pole!r} ({o.face}) has no covariance; pass sigma_px")
                sig.append(np.sqrt(np.diag(o.cov_px2) + sigma_floor_px ** 2))
            sig = np.array(sig).reshape(-1, 2)
        else:
            sig = np.tile(np.broadcast_to(np.asarray(sigma_px, float), (2,)), (len(obs), 1))
        kw = {}
        if with_sightings and self.sightings:
            kw = dict(sighting_pole=[s.pole for s in self.sightings],
                      sighting_a_rad=[s.reading.a_rad for s in self.sightings],
                      sighting_e_rad=[s.reading.e_rad for s in self.sightings],
                      sighting_sigma_rad=np.array([s.sigma_rad for s in self.sightings], float))
        return TwoPoleMeasurementSet(
            station_m=self.station_m, poles_m=dict(self.poles_m), camera=self.camera.copy(),
            image_pole=[o.pole for o in obs], image_a_rad=[o.a_rad for o in obs],
            image_e_rad=[o.e_rad for o in obs], image_uv_px=np.array([o.uv_px for o in obs]).reshape(-1, 2),
            image_sigma_px=sig, station_sigma_m=station_sigma_m,
            pole_sigma_m={k: pole_sigma_m for k in self.poles_m}, distortion=self.distortion,
            image_size_px=tuple(self.image_size_px), **kw)

    def doc002_measurements(self, *, raster: str = "mirrored") -> TwoPoleMeasurements:
        """The document's :class:`TwoPoleMeasurements`: the nearer pole is 'near', the farther 'far'; points
        in W (X north, Y up, Z east); pixels in the document's raster (``raster='mirrored'``: u_doc = 2 u0 -
        u, v_doc = v; 'unmirrored': as measured).  Needs exactly two poles and a distortion-free camera
        (the document's K has no distortion)."""
        from theograph.documents.doc002.conversions import doc002_pixels_from_opencv, doc002_points_from_world

        if len(self.poles_m) != 2:
            raise InputError(f"document 002's method uses exactly two poles; the session has {sorted(self.poles_m)}")
        c = self.camera
        dist = [n for n in ("k1", "k2", "p1", "p2", "k3") if c[n] != 0.0]
        if dist:
            raise InputError(f"document 002's camera has no distortion; this camera has non-zero {dist} "
                             "(undistort the pixels first)")
        names = sorted(self.poles_m, key=lambda n: float(np.linalg.norm(np.asarray(self.poles_m[n]) - self.station_m)))
        role = {names[0]: "near", names[1]: "far"}
        w, h = self.image_size_px
        cam = Doc002Camera(c["focal_px"], c["focal_px"] * c["aspect"], c["cx_px"], c["cy_px"], int(w), int(h))
        if not self.observations:
            raise InputError("the session holds no pole images")
        uv = doc002_pixels_from_opencv(np.array([o.uv_px for o in self.observations]), cam, raster)
        images = [PoleImage(role[o.pole], o.a_rad, o.e_rad, o.face, u, v)
                  for o, (u, v) in zip(self.observations, uv)]
        return TwoPoleMeasurements(doc002_points_from_world(self.station_m),
                                   doc002_points_from_world(np.asarray(self.poles_m[names[0]], float)),
                                   doc002_points_from_world(np.asarray(self.poles_m[names[1]], float)), cam, images)


def _mean_reading(r0: AngleReading, r1: AngleReading) -> tuple[float, float, float]:
    da = float(wrap_pi(r1.a_rad - r0.a_rad))
    de = float(wrap_pi(r1.e_rad - r0.e_rad))
    a = wrap_azimuth(r0.a_rad + 0.5 * da)
    e = wrap_elevation(r0.e_rad + 0.5 * de)
    return a, e, max(abs(da), abs(de))


def run_two_face(pointer, camera, station_m, poles_m: dict, camera_params: ParameterSet, *,
                 settings: TwoFaceSettings | None = None, image_size_px=None, distortion: str = "brown",
                 aim: Callable | None = None, progress: Callable[[str], None] | None = None) -> TwoFaceSession:
    """Run the two-face pole procedure.

    pointer: the theodolite's driver (point_to / read); camera: an image source (``capture()`` -> object
    with ``image`` and ``t_s``); station_m (3,) and poles_m {name: (3,)}: surveyed rotation centre and pole
    tops (ENU) [m]; camera_params: the camera's intrinsics (ParameterSet); image_size_px (W, H) (default:
    from the first image); aim(pole, p_world, face): optional crosshair aiming for telescope sightings (one
    per pole and face, after the images); progress(message): optional.
    """
    settings = settings or TwoFaceSettings()
    station_m = np.asarray(station_m, float).reshape(3)
    poles = {str(k): np.asarray(v, float).reshape(3) for k, v in poles_m.items()}
    if not isinstance(camera_params, ParameterSet):
        raise InputError(f"camera_params must be a camera ParameterSet, received {type(camera_params).__name__}")
    plan = pole_pointings(station_m, poles, settings.offsets_rad, settings.faces, settings.face_right_poles)
    session = TwoFaceSession(station_m, poles, camera_params.copy(), tuple(image_size_px or (0, 0)), distortion)
    for k, p in enumerate(plan, 1):
        if progress:
            progress(f"pointing {k}/{len(plan)}: pole {p.pole}, face {p.face}")
        pointer.point_to(p.a_rad, p.e_rad)
        r0 = pointer.read()
        shot = camera.capture()
        r1 = pointer.read()
        a, e, moved = _mean_reading(r0, r1)
        if session.image_size_px == (0, 0):
            session.image_size_px = (shot.image.shape[1], shot.image.shape[0])
        if moved > settings.max_motion_rad:
            session.skipped.append((p, f"the instrument moved {moved:.3g} rad during the exposure"))
            continue
        try:
            m = measure_pole(shot.image, p.face, method=settings.measure_method, **settings.roi_options)
        except (InputError, ConvergenceError) as exc:
            session.skipped.append((p, str(exc)))
            continue
        session.observations.append(PoleObservation(p, a, e, float(getattr(shot, "t_s", math.nan)), m.uv_px,
                                                    m.cov_px2, m.ok, m.notes))
    if aim is not None:
        for face in settings.faces:
            for name, xyz in poles.items():
                if progress:
                    progress(f"sighting pole {name}, face {face}")
                aim(name, xyz, face)
                try:
                    r = pointer.read()
                except InstrumentError as exc:
                    session.skipped.append((Pointing(name, face, math.nan, math.nan, (0.0, 0.0), True),
                                            f"sighting reading failed: {exc}"))
                    continue
                session.sightings.append(PoleSighting(name, face, r, tuple(settings.sighting_sigma_rad)))
    return session
