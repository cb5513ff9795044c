"""A simulated camera that renders what a theodolite-camera sees, from the simulated device's *true* pose.

The camera does not ask the driver where the instrument points: it reads the simulator's true state (a
:class:`DevicePose` around a simulated device from :mod:`theograph.instruments.simulated`, or an
:class:`IdealPointer`), so the angles a driver reports, interpolates or rounds are independent of what the
image shows -- as with a real camera on a real head.  Every target is projected through the instrument model
(:func:`theograph.model.project` with the true station and camera parameters) and drawn with the exact
renderers of :mod:`theograph.targets.render`, then sensor noise is added.

Targets (world frame ENU, metres):

* :class:`Star` -- a collimator star at infinity along ``direction`` (a Gaussian spot);
* :class:`DiscMarker` -- a circular control-point marker (dark disc on the background, or a ring); drawn as a
  disc of the imaged radius ``radius_m * focal / depth`` facing the camera (the perspective eccentricity of a
  tilted circle is not modelled: the disc's centre is the projected point);
* :class:`CheckerCorner` -- a checkerboard ("black-white block") corner in the plane of two world directions;
  the imaged edge directions come from projecting points along them;
* :class:`PoleTop` -- the flat top of a survey pole running ``down`` from ``p_world``; imaged width
  ``width_m * focal / depth``, image direction from projecting a point further down the pole (a face-right
  image shows the pole running *up* from its top: the camera is turned 180 deg about the line of sight).

Exposures are instantaneous (no motion blur) at the time of :meth:`SimulatedCamera.capture`; the exposure
time is returned in the same time base as the device's readings (:meth:`DevicePose.clock`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from theograph.errors import GeometryError, InputError
from theograph.instruments.base import AngleReading, face_from_elevation, wrap_azimuth, wrap_elevation
from theograph.model import camera_pose, project
from theograph.model.parameters import CAMERA_INDEX, N_MOUNT, N_STATION, ParameterSet, camera_size
from theograph.targets.render import (
    add_noise,
    render_checker_corner,
    render_disc,
    render_gaussian_spot,
    render_pole,
    render_ring,
)
from theograph.units import rad_from_arcsec, rad_from_deg

__all__ = [
    "Star", "DiscMarker", "CheckerCorner", "PoleTop", "SensorModel", "Exposure", "SimulatedCamera",
    "DevicePose", "IdealPointer", "SimulatedOperator", "STAR_DISTANCE_M", "MarkerWallScene", "marker_wall_scene",
]

#: distance at which a star "at infinity" is placed from the projection centre (exactly along its direction)
STAR_DISTANCE_M = 1.0e6


# ----------------------------------------------------------------------------------------------------------
# Targets
# ----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Star:
    """A collimator star at infinity.  direction (3,) world (need not be unit); sigma_px: spot sigma [px];
    peak: spot peak above the background [DN]."""

    name: str
    direction: tuple
    sigma_px: float = 1.0
    peak: float = 1000.0


@dataclass(frozen=True)
class DiscMarker:
    """A circular marker centred on ``p_world`` (3,) [m] of radius ``radius_m``; ``ink`` grey on the
    background.  ``inner_radius_m``: draw a ring (annulus) with this inner radius instead of a disc."""

    name: str
    p_world: tuple
    radius_m: float = 0.05
    ink: float = 30.0
    inner_radius_m: float | None = None


@dataclass(frozen=True)
class CheckerCorner:
    """A checkerboard corner at ``p_world`` (3,) [m] whose two edges run along the world directions
    ``edge1`` and ``edge2`` (3,); drawn within ``size_m`` of the corner, ``dark`` / ``bright`` grey."""

    name: str
    p_world: tuple
    edge1: tuple = (1.0, 0.0, 0.0)
    edge2: tuple = (0.0, 0.0, 1.0)
    size_m: float = 0.15
    dark: float = 20.0
    bright: float = 220.0


@dataclass(frozen=True)
class PoleTop:
    """A survey pole whose flat top end is centred at ``p_world`` (3,) [m], running along ``down`` (3,)
    for ``length_m``; ``width_m`` thick; ``grey`` on the background (sky)."""

    name: str
    p_world: tuple
    width_m: float = 0.05
    length_m: float = 30.0
    down: tuple = (0.0, 0.0, -1.0)
    grey: float = 40.0


Target = Star | DiscMarker | CheckerCorner | PoleTop


@dataclass(frozen=True)
class SensorModel:
    """Sensor size and noise.  width_px, height_px; background: grey level of the empty scene (sky, wall,
    collimator background) [DN]; read_noise_dn: Gaussian read noise sigma [DN]; photon: Poisson noise with
    ``gain`` e-/DN; saturation [DN] or None; dtype: e.g. np.uint16 (rounded and clipped) or None (float64);
    blur_sigma_px: optical blur of the edge targets (the star's own sigma is its spot size); supersample:
    cells per pixel of the edge renderers; max_extent_px: a pole is drawn at most this far from its top
    (rendering cost grows with its length; the measurement needs only the top)."""

    width_px: int
    height_px: int
    background: float = 180.0
    read_noise_dn: float = 2.0
    photon: bool = False
    gain: float = 1.0
    saturation: float | None = None
    dtype: object = None
    blur_sigma_px: float = 0.7
    supersample: int = 8
    max_extent_px: float = 100.0

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.height_px), int(self.width_px))


class Exposure:
    """One simulated image.

    t_s: exposure time (the device's time base); a_rad, e_rad: the device's true axis readings at t_s [rad]
    (what the image shows, not what any driver reported); face: 'left'/'right' from e; index: running number
    of the exposure.  image (H, W) grey values, truth_px (target name -> (2,) true image position [px]: the
    star's spot centre, the marker's centre, the corner, the pole's top) and depth_m (name -> depth along the
    optical axis [m]) are rendered on first access: taking an exposure only records the true pose, so a
    recording loop is not held up by the rendering (a real camera does not hold it up either).
    """

    def __init__(self, t_s: float, a_rad: float, e_rad: float, index: int, render: Callable | None = None, *,
                 image=None, truth_px=None, depth_m=None):
        self.t_s, self.a_rad, self.e_rad, self.index = float(t_s), float(a_rad), float(e_rad), int(index)
        self.face = face_from_elevation(self.e_rad)
        self._render = render
        self._result = None if image is None else (image, truth_px or {}, depth_m or {})

    def _get(self):
        if self._result is None:
            self._result = self._render()
            self._render = None
        return self._result

    @property
    def rendered(self) -> bool:
        return self._result is not None

    @property
    def image(self) -> np.ndarray:
        return self._get()[0]

    @property
    def truth_px(self) -> dict:
        return self._get()[1]

    @property
    def depth_m(self) -> dict:
        return self._get()[2]

    def __repr__(self):
        return (f"Exposure(index={self.index}, t_s={self.t_s!r}, a_rad={self.a_rad!r}, e_rad={self.e_rad!r}, "
                f"face={self.face!r}, rendered={self.rendered})")


# ----------------------------------------------------------------------------------------------------------
# Where the simulated device really points
# ----------------------------------------------------------------------------------------------------------

class DevicePose:
    """The true axis readings of a simulated device, in the driver's conventions and time base.

    ``pose(t_s=None) -> (a_rad, e_rad)`` at time ``t_s`` of :meth:`clock` (default now).  Supported:
    SimulatedGeoComStation (Hz, V -> a = Hz, e = pi/2 - V), SimulatedFlirPtu (steps x resolution, with the
    driver's ``pan_sign``/``tilt_sign``), SimulatedPelcoD (radians as they are), SimulatedEncoderStream
    (its trajectory; its time base is the stream's stamps ``t0_s + device time``) and :class:`IdealPointer`.

    ``clock()`` is the time base of the readings: the device time ``sim.now()`` for the polled simulators
    (construct the driver with ``clock=pose.clock`` so its stamps use it too) and the stream's own stamps
    for the encoder stream.
    """

    def __init__(self, device, *, pan_sign: int = 1, tilt_sign: int = 1):
        from theograph.instruments.simulated import (
            SimulatedEncoderStream,
            SimulatedFlirPtu,
            SimulatedGeoComStation,
            SimulatedPelcoD,
        )

        self.device = device
        self.pan_sign, self.tilt_sign = pan_sign, tilt_sign
        if isinstance(device, SimulatedGeoComStation):
            self.kind = "geocom"
        elif isinstance(device, SimulatedFlirPtu):
            self.kind = "ptu"
        elif isinstance(device, SimulatedPelcoD):
            self.kind = "pelco-d"
        elif isinstance(device, SimulatedEncoderStream):
            self.kind = "stream"
        elif isinstance(device, IdealPointer):
            self.kind = "ideal"
        else:
            raise InputError(f"DevicePose knows the simulated devices of theograph.instruments.simulated and "
                             f"IdealPointer; received {type(device).__name__}")

    def clock(self) -> float:
        d = self.device
        if self.kind == "stream":
            return d.t0_s + d.now()
        if self.kind == "ideal":
            return d.clock()
        return d.now()

    def _device_time(self, t_s: float) -> float:
        return t_s - self.device.t0_s if self.kind == "stream" else t_s

    def pose(self, t_s: float | None = None) -> tuple[float, float]:
        d = self.device
        t = self.clock() if t_s is None else float(t_s)
        if self.kind == "ideal":
            return d.true_pose()
        td = self._device_time(t)
        if self.kind == "geocom":
            hz, v = d.axes.pose(td)
            return wrap_azimuth(hz), wrap_elevation(0.5 * math.pi - v)
        if self.kind == "ptu":
            pan, tilt = d.axes.pose(td)
            a = self.pan_sign * float(rad_from_arcsec(pan * d.pan_resolution_arcsec))
            e = self.tilt_sign * float(rad_from_arcsec(tilt * d.tilt_resolution_arcsec))
            return wrap_azimuth(a), wrap_elevation(e)
        if self.kind == "pelco-d":
            a, e = d.axes.pose(td)
            return wrap_azimuth(a), wrap_elevation(e)
        a, e = d.trajectory(td)
        return wrap_azimuth(a), wrap_elevation(e)


class IdealPointer:
    """An in-memory motorised two-axis mount (a :class:`~theograph.instruments.base.Pointer` without a
    serial line), for fast Monte-Carlo runs of the procedures.

    ``resolution_rad``: positions are whole steps of this size (signed branch (-pi, pi] for the azimuth, as
    the PTU driver does); ``positioning_sigma_rad``: the axes stop at the target plus N(0, sigma) (the
    reading shows where they stopped); ``reading_sigma_rad``: each reading adds N(0, sigma) (the axes are
    where they are, the encoder reading is noisy).  Both scalars or (a, e) pairs.
    """

    def __init__(self, a_rad: float = 0.0, e_rad: float = 0.0, *, resolution_rad=None, positioning_sigma_rad=0.0,
                 reading_sigma_rad=0.0, clock: Callable[[], float] = time.monotonic, seed=None,
                 source: str = "ideal"):
        self.resolution = None if resolution_rad is None else np.broadcast_to(
            np.asarray(resolution_rad, float), (2,)).copy()
        self.positioning_sigma = np.broadcast_to(np.asarray(positioning_sigma_rad, float), (2,)).copy()
        self.reading_sigma = np.broadcast_to(np.asarray(reading_sigma_rad, float), (2,)).copy()
        self.clock = clock
        self.rng = np.random.default_rng(seed)
        self.source = source
        self._lock = threading.Lock()
        self._pose = self._quantise(a_rad, e_rad)
        self.moves = 0

    def _quantise(self, a, e) -> tuple[float, float]:
        if self.resolution is None:
            return wrap_azimuth(a), wrap_elevation(e)
        a = math.remainder(float(a), 2 * math.pi)
        e = math.remainder(float(e), 2 * math.pi)
        a = round(a / self.resolution[0]) * self.resolution[0]
        e = round(e / self.resolution[1]) * self.resolution[1]
        return wrap_azimuth(a), wrap_elevation(e)

    def point_to(self, a_rad: float, e_rad: float, *, wait: bool = True) -> None:
        if not (math.isfinite(a_rad) and math.isfinite(e_rad)):
            raise InputError(f"point_to needs finite angles, got a_rad={a_rad!r}, e_rad={e_rad!r}")
        a, e = self._quantise(a_rad, e_rad)
        da, de = self.rng.standard_normal(2) * self.positioning_sigma if np.any(self.positioning_sigma) else (0, 0)
        with self._lock:
            self._pose = (wrap_azimuth(a + da), wrap_elevation(e + de))
            self.moves += 1

    def true_pose(self) -> tuple[float, float]:
        with self._lock:
            return self._pose

    def read(self) -> AngleReading:
        a, e = self.true_pose()
        if np.any(self.reading_sigma):
            na, ne = self.rng.standard_normal(2) * self.reading_sigma
            a, e = wrap_azimuth(a + na), wrap_elevation(e + ne)
        return AngleReading(timestamp_s=self.clock(), a_rad=a, e_rad=e, face=face_from_elevation(e),
                            source=self.source)

    def close(self) -> None:
        pass


# ----------------------------------------------------------------------------------------------------------
# The camera
# ----------------------------------------------------------------------------------------------------------

def _instrument_vectors(station, mount=None) -> tuple[np.ndarray, np.ndarray]:
    """(station (15,), mount (6,)) of a theodolite-camera: ``station`` a station set (15, with ``mount``
    apart) or a theodolite-camera set (21: station and mount, :func:`theodolite_camera_parameters`)."""
    v = station.values if isinstance(station, ParameterSet) else np.asarray(station, float).reshape(-1)
    if v.shape == (N_STATION + N_MOUNT,) and mount is None:
        return np.asarray(v[:N_STATION], float).copy(), np.asarray(v[N_STATION:], float).copy()
    if v.shape != (N_STATION,):
        raise InputError(f"station must be {N_STATION} station values (with the mount apart) or "
                         f"{N_STATION + N_MOUNT} theodolite-camera values, received shape {v.shape}")
    m = np.zeros(N_MOUNT) if mount is None else (mount.values if isinstance(mount, ParameterSet) else
                                                 np.asarray(mount, float).reshape(-1))
    if m.shape != (N_MOUNT,):
        raise InputError(f"mount must be {N_MOUNT} values, received shape {m.shape}")
    return np.asarray(v, float).copy(), np.asarray(m, float).copy()


def _camera_vector(camera, distortion: str) -> np.ndarray:
    v = camera.values if isinstance(camera, ParameterSet) else np.asarray(camera, float).reshape(-1)
    k = camera_size(distortion)
    if v.shape != (k,):
        raise InputError(f"camera must be a camera ParameterSet or {k} values of the {distortion!r} model, "
                         f"received shape {v.shape}")
    return np.asarray(v, float).copy()


class SimulatedCamera:
    """Renders the targets the instrument sees at its true pose.

    station: true station parameters (a theodolite-camera ParameterSet or (21,), or a station's (15,) with
    ``mount``); camera: true camera parameters (ParameterSet or (K,)); targets: list of :class:`Star`, :class:`DiscMarker`, :class:`CheckerCorner`, :class:`PoleTop`;
    sensor: :class:`SensorModel`; pose: a :class:`DevicePose` (or anything with ``pose(t)`` and ``clock()``);
    distortion: the camera's distortion model; seed: noise generator seed.
    """

    def __init__(self, station, camera, targets, sensor: SensorModel, pose=None, *, distortion: str = "brown",
                 seed=None, mount=None):
        self.station, self.mount = _instrument_vectors(station, mount)
        self.camera = _camera_vector(camera, distortion)
        self.targets = list(targets)
        names = [t.name for t in self.targets]
        if len(set(names)) != len(names):
            raise InputError(f"target names must be unique, received {names}")
        self.sensor = sensor
        self.pose_source = pose
        self.distortion = distortion
        self.rng = np.random.default_rng(seed)
        self.count = 0

    # -- geometry ---------------------------------------------------------------------------------------
    @property
    def focal_px(self) -> float:
        return float(self.camera[CAMERA_INDEX["focal_px"]])

    def _project(self, a: float, e: float, points: np.ndarray):
        n = points.shape[0]
        pr = project(np.tile(self.station, (n, 1)), np.tile(self.mount, (n, 1)), np.tile(self.camera, (n, 1)),
                     np.full(n, a), np.full(n, e), points, self.distortion, jacobians=False, check_depth=False)
        return pr.uv, pr.depth

    def star_point(self, star: Star, a: float, e: float) -> np.ndarray:
        """A point (3,) [m] exactly along the star's direction from the projection centre at readings (a, e)."""
        d = np.asarray(star.direction, float)
        nrm = np.linalg.norm(d)
        if not nrm > 0:
            raise InputError(f"star {star.name!r} has a zero direction")
        _, p_c = camera_pose(self.station[None], self.mount[None], np.array([a]), np.array([e]))
        return p_c[0] + STAR_DISTANCE_M * d / nrm

    def expected_px(self, a_rad: float, e_rad: float) -> dict:
        """Target name -> (uv (2,) px, depth m) at readings (a, e), for targets in front of the camera."""
        out = {}
        for t in self.targets:
            p = self.star_point(t, a_rad, e_rad) if isinstance(t, Star) else np.asarray(t.p_world, float)
            uv, depth = self._project(a_rad, e_rad, p[None])
            if depth[0] > 0:
                out[t.name] = (uv[0], float(depth[0]))
        return out

    def _on_sensor(self, uv, margin: float) -> bool:
        w, h = self.sensor.width_px, self.sensor.height_px
        return -margin <= uv[0] <= w - 1 + margin and -margin <= uv[1] <= h - 1 + margin

    def _image_direction(self, a, e, p0, p1):
        uv, depth = self._project(a, e, np.stack([p0, p1]))
        if depth[1] <= 0:
            raise GeometryError("a target's direction point is behind the camera")
        d = uv[1] - uv[0]
        return d, float(np.hypot(*d)), uv[0]

    # -- rendering --------------------------------------------------------------------------------------
    def render(self, a_rad: float, e_rad: float, *, noise: bool = True) -> tuple[np.ndarray, dict, dict]:
        """(image (H, W), truth_px {name: (2,)}, depth_m {name: m}) at true readings (a, e) [rad]."""
        s = self.sensor
        shape = s.shape
        img = np.full(shape, float(s.background))
        truth, depths = {}, {}
        f = self.focal_px
        for t in self.targets:
            if isinstance(t, Star):
                p = self.star_point(t, a_rad, e_rad)
            else:
                p = np.asarray(t.p_world, float)
            uv, depth = self._project(a_rad, e_rad, p[None])
            uv, depth = uv[0], float(depth[0])
            if not depth > 0:
                continue
            if isinstance(t, Star):
                if not self._on_sensor(uv, 4 * t.sigma_px):
                    continue
                reach = 6.0 * t.sigma_px + 2.0
                img = _render_local(img, (uv[0] - reach, uv[1] - reach, uv[0] + reach, uv[1] + reach), uv,
                                    lambda sh, c, im: render_gaussian_spot(sh, c, t.sigma_px, peak=t.peak,
                                                                           image=im))
            elif isinstance(t, DiscMarker):
                r = t.radius_m * f / depth
                if not self._on_sensor(uv, r + 3):
                    continue
                aspect = float(self.camera[CAMERA_INDEX["aspect"]])
                reach = r * max(1.0, aspect) + 4.0 * s.blur_sigma_px + 3.0
                box = (uv[0] - reach, uv[1] - reach, uv[0] + reach, uv[1] + reach)
                if t.inner_radius_m is None:
                    img = _render_local(img, box, uv, lambda sh, c, im: render_disc(
                        sh, c, (r, r * aspect), ink=t.ink, blur_sigma_px=s.blur_sigma_px,
                        supersample=s.supersample, image=im))
                else:
                    ri = t.inner_radius_m * f / depth
                    img = _render_local(img, box, uv, lambda sh, c, im: render_ring(
                        sh, c, (r, r * aspect), (ri, ri * aspect), ink=t.ink, blur_sigma_px=s.blur_sigma_px,
                        supersample=s.supersample, image=im))
            elif isinstance(t, CheckerCorner):
                step = 0.01 * depth
                d1, _, _ = self._image_direction(a_rad, e_rad, p, p + step * _unit(t.edge1))
                d2, _, _ = self._image_direction(a_rad, e_rad, p, p + step * _unit(t.edge2))
                t1 = math.atan2(d1[1], d1[0])
                t2 = math.atan2(d2[1], d2[0])
                skew = math.remainder(t2 - t1 - 0.5 * math.pi, 2 * math.pi)
                if abs(skew) > 0.5 * math.pi:
                    # the second edge runs the other way round: describe the same corner from edge 2
                    t1, skew = t2, math.remainder(t1 - t2 - 0.5 * math.pi, 2 * math.pi)
                radius = t.size_m * f / depth
                if not self._on_sensor(uv, radius):
                    continue
                reach = radius + 4.0 * s.blur_sigma_px + 3.0
                img = _render_local(img, (uv[0] - reach, uv[1] - reach, uv[0] + reach, uv[1] + reach), uv,
                                    lambda sh, c, im: render_checker_corner(
                                        sh, c, angle_rad=t1, skew_rad=skew, dark=t.dark, bright=t.bright,
                                        blur_sigma_px=s.blur_sigma_px, supersample=s.supersample,
                                        radius_px=radius, image=im))
            elif isinstance(t, PoleTop):
                down = _unit(t.down)
                # the pole's image direction at its top (a long pole's image bends with the distortion)
                d, step_px, _ = self._image_direction(a_rad, e_rad, p, p + 0.01 * depth * down)
                if not self._on_sensor(uv, 2):
                    continue
                uv_far, depth_far = self._project(a_rad, e_rad, (p + t.length_m * down)[None])
                length_px = float(np.hypot(*(uv_far[0] - uv))) if depth_far[0] > 0 else math.inf
                length_px = min(length_px, float(s.max_extent_px))
                d = d * (length_px / step_px)
                width = t.width_m * f / depth
                tilt = math.atan2(d[0], d[1])
                end = uv + d
                m = 0.5 * width + 4.0 * s.blur_sigma_px + 3.0
                box = (min(uv[0], end[0]) - m, min(uv[1], end[1]) - m, max(uv[0], end[0]) + m,
                       max(uv[1], end[1]) + m)
                img = _render_local(img, box, uv, lambda sh, c, im: render_pole(
                    sh, c, width, tilt_rad=tilt, length_px=length_px, pole=t.grey, sky=s.background,
                    blur_sigma_px=s.blur_sigma_px, supersample=s.supersample, image=im))
            else:  # pragma: no cover - guarded by the type
                raise InputError(f"unknown target type {type(t).__name__}")
            truth[t.name] = uv
            depths[t.name] = depth
        if noise and (s.read_noise_dn > 0 or s.photon):
            img = add_noise(img, self.rng, read_noise=s.read_noise_dn, photon=s.photon, gain=s.gain,
                            saturation=s.saturation, dtype=s.dtype)
        elif s.dtype is not None or s.saturation is not None:
            img = add_noise(img, self.rng, saturation=s.saturation, dtype=s.dtype)
        return img, truth, depths

    def capture(self, *, noise: bool = True, lazy: bool = True) -> Exposure:
        """Expose now: the true pose from the pose source at the current time of its clock.  The image is
        rendered when first used (``lazy``; the noise generator is drawn in the order images are used) or
        at once."""
        if self.pose_source is None:
            raise InputError("this SimulatedCamera has no pose source; use render(a, e) or give pose=")
        t = float(self.pose_source.clock())
        a, e = self.pose_source.pose(t)
        self.count += 1
        shot = Exposure(t, a, e, self.count, lambda: self.render(a, e, noise=noise))
        if not lazy:
            shot.image  # noqa: B018 - render now
        return shot


def _render_local(img: np.ndarray, box, uv, draw) -> np.ndarray:
    """Draw one target into the window ``box`` = (u_min, v_min, u_max, v_max) [px] of ``img`` (in place).

    The renderers only touch the target's bounding box plus the blur's reach; rendering into a crop that
    holds all of it (clipped to the image, as a full-frame render is) gives the same pixels at a fraction
    of the cost.  ``draw(shape, centre_in_crop, crop)`` returns the rendered crop."""
    h, w = img.shape
    i0 = max(int(math.floor(box[0])), 0)
    j0 = max(int(math.floor(box[1])), 0)
    i1 = min(int(math.ceil(box[2])) + 1, w)
    j1 = min(int(math.ceil(box[3])) + 1, h)
    if i1 <= i0 or j1 <= j0:
        return img
    crop = img[j0:j1, i0:i1]
    img[j0:j1, i0:i1] = draw(crop.shape, np.array([uv[0] - i0, uv[1] - j0]), crop)
    return img


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    n = np.linalg.norm(v)
    if not n > 0:
        raise InputError(f"direction must be non-zero, received {v.tolist()}")
    return v / n


# ----------------------------------------------------------------------------------------------------------
# A simulated observer for telescope sightings
# ----------------------------------------------------------------------------------------------------------

@dataclass
class SimulatedOperator:
    """Aims the telescope crosshair at a target as an observer (or ATR) would, through the driver.

    station: true station parameters; pointer: the driver (a Pointer); sigma_rad: (a, e) pointing error
    of the observer [rad] (the telescope stops at the exact sighting readings plus N(0, sigma)); seed.
    ``aim(p_world, face)`` turns the instrument so that its line of sight hits ``p_world`` (3,) in ``face``.
    """

    station: object
    pointer: object
    sigma_rad: tuple = (0.0, 0.0)
    seed: int | None = None
    rng: np.random.Generator = field(init=False)

    def __post_init__(self):
        self.station = _instrument_vectors(self.station)[0]
        self.rng = np.random.default_rng(self.seed)

    def readings(self, p_world, face: str) -> tuple[float, float]:
        """Exact sighting readings (a, e) [rad] of ``p_world`` in ``face`` (Newton on the sighting model)."""
        from theograph.model import readings_for_sighting

        a, e = readings_for_sighting(self.station, np.asarray(p_world, float)[None], face)
        return float(a[0]), float(e[0])

    def aim(self, p_world, face: str) -> tuple[float, float]:
        a, e = self.readings(p_world, face)
        sa, se = np.broadcast_to(np.asarray(self.sigma_rad, float), (2,))
        a += sa * self.rng.standard_normal()
        e += se * self.rng.standard_normal()
        self.pointer.point_to(a, e)
        return a, e


# ----------------------------------------------------------------------------------------------------------
# A ready-made scene: one pan-tilt theodolite-camera scanning a wall of control-point markers
# ----------------------------------------------------------------------------------------------------------

@dataclass
class MarkerWallScene:
    """One station in front of a wall of circular markers, the head sweeping along ``trajectory``.

    station, camera: true ParameterSets (the station a theodolite-camera set, station and mount: at
    ``station_m``; orientation, mount pitch and roll not zero; the camera's focal length); start_station,
    start_camera: the truth perturbed (starting values,
    with the states a calibration would estimate: orientation, mount_pitch, mount_roll, focal_px free);
    sensor; markers: list of DiscMarker; control_m: name -> (3,) [m]; trajectory(t_s) -> (a_rad, e_rad)
    raw readings at device time t_s (a sweep of the pan axis with a nodding tilt).
    """

    station: ParameterSet
    camera: ParameterSet
    start_station: ParameterSet
    start_camera: ParameterSet
    sensor: SensorModel
    markers: list
    control_m: dict
    pan_amplitude_rad: float
    pan_period_s: float
    tilt_mean_rad: float
    tilt_amplitude_rad: float
    tilt_period_s: float

    def trajectory(self, t_s: float) -> tuple[float, float]:
        a = self.pan_amplitude_rad * math.sin(2 * math.pi * t_s / self.pan_period_s)
        e = self.tilt_mean_rad + self.tilt_amplitude_rad * math.sin(2 * math.pi * t_s / self.tilt_period_s + 0.5)
        return a, e

    def camera_for(self, pose, seed=None) -> SimulatedCamera:
        return SimulatedCamera(self.station, self.camera, self.markers, self.sensor, pose, seed=seed)

    def predict_px(self, a_rad: float, e_rad: float) -> dict:
        """Marker name -> (2,) predicted pixel from the *starting* values (what a field program knows)."""
        cam = SimulatedCamera(self.start_station, self.start_camera, self.markers, self.sensor)
        return {k: uv for k, (uv, _) in cam.expected_px(a_rad, e_rad).items()}


def marker_wall_scene(seed: int = 7, *, distance_m: float = 15.0, width_px: int = 640, height_px: int = 480,
                      focal_px: float = 1000.0, read_noise_dn: float = 3.0, pan_period_s: float = 4.0,
                      start_sigma_rad: float = 2e-4) -> MarkerWallScene:
    """A :class:`MarkerWallScene`: markers every 7.5 deg in azimuth (-30..30 deg) and 5 deg in elevation
    (-6..14 deg) at ``distance_m``, radius 0.06 m; truth drawn from ``seed``; starting values off by about
    ``start_sigma_rad`` in the angles and 0.2 % in the focal length."""
    from theograph.model import camera_parameters
    from theograph.model.parameters import theodolite_camera_parameters
    from theograph.rotations import direction_from_angles

    rng = np.random.default_rng(seed)
    st_xyz = np.array([0.0, 0.0, 1.5])
    truth = theodolite_camera_parameters({"x": st_xyz[0], "y": st_xyz[1], "z": st_xyz[2],
                                "orientation": float(rng.uniform(-0.01, 0.01)),
                                "mount_pitch": float(rng.uniform(-0.004, 0.004)),
                                "mount_roll": float(rng.uniform(-0.006, 0.006))})
    cam = camera_parameters({"focal_px": focal_px, "cx_px": (width_px - 1) / 2 + 2.5,
                             "cy_px": (height_px - 1) / 2 - 1.5})
    markers, control = [], {}
    k = 0
    for el_deg in np.arange(-6.0, 14.1, 5.0):
        for az_deg in np.arange(-30.0, 30.1, 7.5):
            k += 1
            p = st_xyz + distance_m * direction_from_angles(float(rad_from_deg(az_deg)), float(rad_from_deg(el_deg)))
            name = f"CP{k:02d}"
            control[name] = p
            markers.append(DiscMarker(name, tuple(p), 0.06, ink=30.0))
    start = truth.copy()
    for n in ("orientation", "mount_pitch", "mount_roll"):
        start[n] = truth[n] + float(rng.normal(0.0, start_sigma_rad))
    start.fix(*start.names).free("orientation", "mount_pitch", "mount_roll")
    start_cam = cam.copy()
    start_cam["focal_px"] = focal_px * (1.0 + float(rng.normal(0.0, 0.002)))
    start_cam.fix(*start_cam.names).free("focal_px")
    sensor = SensorModel(width_px, height_px, background=180.0, read_noise_dn=read_noise_dn)
    return MarkerWallScene(truth, cam, start, start_cam, sensor, markers, control, 0.3, pan_period_s, 0.07,
                           0.06, 0.63 * pan_period_s)
