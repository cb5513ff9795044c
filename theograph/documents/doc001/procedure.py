"""Document 001's lab procedure on real (or simulated) hardware: a :class:`CollimatorBench` that turns a
turntable through a :class:`~theograph.instruments.base.Pointer` driver and measures the collimator star in
camera images with :mod:`theograph.targets`.

``run_pagm(TurntableBench(pointer, camera, settings), pagm_settings)`` then runs the document's PAGM
(:func:`theograph.documents.doc001.baseline.run_pagm`) unchanged.

Geometry.  One image axis is scanned by one turntable axis: ``axis='x'`` (image u) by the azimuth / pan
axis (a), ``axis='y'`` (image v) by the elevation / tilt axis (e); the other axis stays at
``settings.home_rad``.  The document's model (eq 1) is ``x = x0 + f tan(alpha - d_alpha)`` with x growing
with alpha; the sign that makes it so, ``alpha = angle_sign * (reading - zero)``, is found by a probe move
unless given (a pan to the right moves the star to the left in a camera looking along the line of sight, so
``angle_sign`` is -1 for 'x' and +1 for 'y' in theograph's conventions).  Image positions are metres in the
fixed CCD frame along the axis, from the CCD geometric centre: ``x = (u - (W - 1)/2) * pixel_pitch``.

Zeroing (``set_zero_to_image_position``) is a closed loop: measure the star, turn by
``(x_target - x) / (f_guess * (1 + (x / f_guess)^2))``, repeat until within ``zero_tolerance_m`` or twice
the single image's sigma (or ``zero_max_iterations``); the last position is measured ``zero_exposures``
times and corrected once more, and the zero is the mean of ``zero_readings`` readings there.  What is
left is the document's zero-setting error: the image noise over the root of ``zero_exposures`` plus the
reading noise over the root of ``zero_readings`` (a common angle offset of the group, equivalent to an
image offset of f times it), plus the axis' step; :attr:`TurntableBench.zero_log` records each zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from theograph.errors import InputError, InstrumentError
from theograph.instruments.base import Pointer
from theograph.procedures.measure import measure_star
from theograph.units import wrap_pi

__all__ = ["ImageSource", "TurntableBenchSettings", "StarRecord", "ZeroRecord", "TurntableBench"]


@runtime_checkable
class ImageSource(Protocol):
    """A camera: ``capture()`` returns an object with ``image`` ((H, W) grey) and ``t_s`` (exposure time)."""

    def capture(self): ...


@dataclass
class TurntableBenchSettings:
    """Settings of :class:`TurntableBench`.

    axis: 'x' (image u, scanned by the azimuth axis) or 'y' (image v, scanned by the elevation axis).
    pixel_pitch_m: sensor pixel pitch [m/px]; sensor_size_px: (W, H) -- the CCD frame's origin is the
    geometric centre ((W - 1)/2, (H - 1)/2) px.  focal_guess_m: approximate principal distance [m] for the
    zeroing steps.  home_rad: (a, e) [rad] where the turntable starts; the unscanned axis stays there.
    angle_sign: +1/-1 or None (probe).  probe_rad: size of the probe move [rad].
    zero_tolerance_m, zero_max_iterations, zero_exposures: the zeroing loop; zero_readings: readings
    averaged for the zero itself (its reading noise is common to the whole group).  exposures: images averaged
    per sampling position.  spot_method: 'gaussian' or 'centroid'; roi_half_px: spot ROI half size.
    """

    pixel_pitch_m: float
    sensor_size_px: tuple
    focal_guess_m: float
    axis: str = "x"
    home_rad: tuple = (0.0, 0.0)
    angle_sign: int | None = None
    probe_rad: float = 1e-3
    zero_tolerance_m: float = 0.05e-6
    zero_max_iterations: int = 10
    zero_exposures: int = 4
    zero_readings: int = 4
    exposures: int = 1
    spot_method: str = "gaussian"
    roi_half_px: int = 8

    def __post_init__(self):
        if self.axis not in ("x", "y"):
            raise InputError(f"axis must be 'x' or 'y', received {self.axis!r}")
        if not (self.pixel_pitch_m > 0 and self.focal_guess_m > 0):
            raise InputError(f"pixel_pitch_m and focal_guess_m must be > 0, received {self.pixel_pitch_m!r}, "
                             f"{self.focal_guess_m!r}")
        if len(self.sensor_size_px) != 2 or min(self.sensor_size_px) <= 0:
            raise InputError(f"sensor_size_px must be (width, height), received {self.sensor_size_px!r}")
        if self.angle_sign not in (None, 1, -1):
            raise InputError(f"angle_sign must be +1, -1 or None, received {self.angle_sign!r}")
        for name in ("zero_max_iterations", "zero_exposures", "zero_readings", "exposures"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, received {getattr(self, name)!r}")


@dataclass(frozen=True)
class StarRecord:
    """One star measurement: t_s (exposure time of the last image), reading_rad (scan-axis reading),
    uv_px (2,) mean position, sigma_px (2,) its standard deviation (reported / sqrt(exposures)),
    x_m (CCD frame coordinate along the axis), phase ('probe', 'zero' or 'sample')."""

    t_s: float
    reading_rad: float
    uv_px: np.ndarray
    sigma_px: np.ndarray
    x_m: float
    phase: str


@dataclass(frozen=True)
class ZeroRecord:
    """One zero: target_m (requested image position), measured_m (mean of the final exposures, before the
    last correction), zero_rad (scan-axis reading declared zero), iterations (of the single-image loop)."""

    target_m: float
    measured_m: float
    zero_rad: float
    iterations: int


class TurntableBench:
    """:class:`theograph.documents.doc001.baseline.CollimatorBench` on a turntable driver and a camera.

    pointer: a :class:`~theograph.instruments.base.Pointer` (FlirPtu, PelcoD, LeicaGeoCom, IdealPointer);
    camera: an :class:`ImageSource`; settings: :class:`TurntableBenchSettings`.
    """

    def __init__(self, pointer: Pointer, camera: ImageSource, settings: TurntableBenchSettings):
        if not hasattr(pointer, "point_to") or not hasattr(pointer, "read"):
            raise InputError(f"pointer must have point_to() and read(), received {type(pointer).__name__}")
        if not hasattr(camera, "capture"):
            raise InputError(f"camera must have capture(), received {type(camera).__name__}")
        self.pointer = pointer
        self.camera = camera
        self.settings = settings
        self.index = 0 if settings.axis == "x" else 1
        self.home = (float(settings.home_rad[0]), float(settings.home_rad[1]))
        self.sign: int | None = settings.angle_sign
        self.zero_rad: float | None = None
        self.scan_rad = self.home[self.index]
        self.records: list[StarRecord] = []
        self.zero_log: list[ZeroRecord] = []
        self._last_reading = math.nan

    # -- low level --------------------------------------------------------------------------------------
    def _goto(self, scan_rad: float) -> float:
        """Point the scan axis to ``scan_rad`` (the other at home); return the scan axis' reading."""
        target = list(self.home)
        target[self.index] = scan_rad
        self.pointer.point_to(target[0], target[1])
        r = self.pointer.read()
        self.scan_rad = scan_rad
        return r.a_rad if self.index == 0 else r.e_rad

    def _scan_reading(self) -> float:
        r = self.pointer.read()
        return r.a_rad if self.index == 0 else r.e_rad

    def _coordinate(self, uv) -> float:
        w, h = self.settings.sensor_size_px
        centre = (w - 1) / 2.0 if self.index == 0 else (h - 1) / 2.0
        return float((uv[self.index] - centre) * self.settings.pixel_pitch_m)

    def _measure(self, n: int, phase: str, reading: float) -> float:
        uvs, sig, t = [], [], math.nan
        for _ in range(n):
            shot = self.camera.capture()
            p = measure_star(shot.image, method=self.settings.spot_method, roi_half_px=self.settings.roi_half_px)
            uvs.append(p.uv_px)
            sig.append(p.sigma_px)
            t = float(getattr(shot, "t_s", math.nan))
        uv = np.mean(uvs, axis=0)
        s = np.sqrt(np.mean(np.square(sig), axis=0) / n)
        x = self._coordinate(uv)
        self.records.append(StarRecord(t, reading, uv, s, x, phase))
        return x

    def _slope(self, x_m: float) -> float:
        f = self.settings.focal_guess_m
        return f * (1.0 + (x_m / f) ** 2)

    def _probe_sign(self, reading: float) -> int:
        x1 = self._measure(1, "probe", reading)
        r2 = self._goto(self.scan_rad + self.settings.probe_rad)
        x2 = self._measure(1, "probe", r2)
        moved = x2 - x1
        expected = self._slope(x1) * self.settings.probe_rad
        if not abs(moved) > 0.2 * expected:
            raise InstrumentError(f"probe move of {self.settings.probe_rad!r} rad moved the star by {moved!r} m "
                                  f"along axis {self.settings.axis!r}; expected about {expected!r} m (wrong axis, "
                                  "turntable not moving, or focal_guess_m far off?)")
        return 1 if moved > 0 else -1

    # -- CollimatorBench --------------------------------------------------------------------------------
    def set_zero_to_image_position(self, x_m: float) -> None:
        s = self.settings
        start = self.scan_rad if self.zero_rad is None else self.zero_rad
        reading = self._goto(start)
        if self.sign is None:
            self.sign = self._probe_sign(reading)
            reading = self._goto(start)
        it = 0
        for it in range(1, s.zero_max_iterations + 1):
            x = self._measure(1, "zero", reading)
            err = float(x_m) - x
            # a single image cannot tell an offset below its own noise: stop there
            noise_m = float(self.records[-1].sigma_px[self.index]) * s.pixel_pitch_m
            if abs(err) <= max(s.zero_tolerance_m, 2.0 * noise_m):
                break
            reading = self._goto(self.scan_rad + self.sign * err / self._slope(x))
        x = self._measure(s.zero_exposures, "zero", reading)
        err = float(x_m) - x
        if abs(err) > s.zero_tolerance_m:
            reading = self._goto(self.scan_rad + self.sign * err / self._slope(x))
        if s.zero_readings > 1:
            # every angle of the group is read against this zero: average its reading noise down
            extra = [self._scan_reading() for _ in range(s.zero_readings - 1)]
            reading = reading + float(np.sum([wrap_pi(r - reading) for r in extra])) / s.zero_readings
        self.zero_rad = reading
        self.zero_log.append(ZeroRecord(float(x_m), x, reading, it))

    def move_to(self, alpha_rad: float) -> float:
        if self.zero_rad is None or self.sign is None:
            raise InputError("set_zero_to_image_position must come before move_to")
        reading = self._goto(self.zero_rad + self.sign * float(alpha_rad))
        self._last_reading = reading
        return self.sign * float(wrap_pi(reading - self.zero_rad))

    def measure_star(self) -> float:
        return self._measure(self.settings.exposures, "sample", self._last_reading)
