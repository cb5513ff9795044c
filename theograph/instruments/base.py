"""The common interface of angle-measuring devices.

A driver turns one device's protocol into :class:`AngleReading` objects: the two axis angles of the
instrument, in radians, with the host-clock time at which they were sampled.

Angle conventions (the same for every driver):

* ``a_rad`` -- the horizontal (azimuth / pan) axis reading, increasing clockwise seen from above, as
  :func:`theograph.rotations.direction_from_angles` expects.  Drivers report it in [0, 2 pi).
* ``e_rad`` -- the vertical (elevation / tilt) axis reading as an axis angle, increasing upwards: 0 is
  horizontal in face left, pi/2 the zenith, and readings past the zenith (face right) continue above pi/2,
  so one axis angle covers the whole circle.  Drivers report it in [-pi/2, 3 pi/2).  A total station's
  zenith distance V maps to ``e = pi/2 - V`` (wrapped).  A pan-tilt head reports its tilt here.
* ``face`` -- 'left' (face I) or 'right' (face II) where the device reports one, else ``None``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from theograph.errors import InputError
from theograph.units import TWO_PI, wrap_two_pi

FACES = ("left", "right")
#: what a reading flag looks like (a word, so that a list of them fits one CSV cell, separated by spaces)
FLAG_NAME = re.compile(r"[A-Za-z0-9_]+")


@dataclass(frozen=True)
class AngleReading:
    """One complete reading of both axes.

    Attributes
    ----------
    timestamp_s: time of the sample [s].  For polled devices it is the host clock (``time.time`` unless the
        driver was given another ``clock``) at the middle of the request/answer exchange; for streaming
        devices it is the device's own timestamp from the stream.
    a_rad, e_rad: axis angles [rad], see the module docstring for the conventions.
    face: 'left', 'right' or None.
    compensator: (cross_incline_rad, length_incline_rad) of a dual-axis compensator when the device has one
        and it is switched on, else None.
    source: which driver and port produced the reading, e.g. ``'geocom:/dev/ttyUSB0'``.
    seq: the device's own sequence number when the protocol carries one, else None.
    time_window_s: the width of the interval in which the angles were sampled; the sample instant lies in
        [timestamp_s - w/2, timestamp_s + w/2].  0 for streams that timestamp on the device.
    flags: what the device said about this reading that does not make it wrong but may make it less good,
        e.g. ``'TMC_ACCURACY_GUARANTEE'`` (a GeoCOM warning code) or ``'pan_limit'`` (a PTU limit notice
        seen during the reading); empty for a plain reading.  Written into the readings file.
    """

    timestamp_s: float
    a_rad: float
    e_rad: float
    face: str | None = None
    compensator: tuple[float, float] | None = None
    source: str = ""
    seq: int | None = None
    time_window_s: float = 0.0
    flags: tuple[str, ...] = ()

    def __post_init__(self):
        if self.face is not None and self.face not in FACES:
            raise InputError(f"face must be 'left', 'right' or None, got {self.face!r}")
        bad = [f for f in self.flags if not isinstance(f, str) or not FLAG_NAME.fullmatch(f)]
        if bad or isinstance(self.flags, str):
            raise InputError(f"flags must be a tuple of words (letters, digits, '_'), got {self.flags!r}")


@runtime_checkable
class AngleReader(Protocol):
    """Anything that returns complete angle readings.

    ``read()`` returns one whole :class:`AngleReading` or raises an
    :class:`theograph.errors.InstrumentError`; it never returns half a reading.
    """

    def read(self) -> AngleReading: ...

    def close(self) -> None: ...


@runtime_checkable
class Pointer(Protocol):
    """A motorised instrument that can be sent to axis angles.

    ``point_to`` commands the axes to (a_rad, e_rad) in the conventions of :class:`AngleReading`; with
    ``wait=True`` it returns only once the device reports it has arrived (or raises).
    """

    def point_to(self, a_rad: float, e_rad: float, *, wait: bool = True) -> None: ...

    def read(self) -> AngleReading: ...


def wrap_azimuth(a_rad: float) -> float:
    """Azimuth to [0, 2 pi) as a Python float (rounding can make wrap give exactly 2 pi; fold that to 0)."""
    a = float(wrap_two_pi(a_rad))
    return 0.0 if a >= TWO_PI else a


def wrap_elevation(e_rad: float) -> float:
    """Elevation axis angle to [-pi/2, 3 pi/2) (face left below pi/2, face right above)."""
    e = float(wrap_two_pi(e_rad + 0.5 * math.pi)) - 0.5 * math.pi
    return -0.5 * math.pi if e >= 1.5 * math.pi else e


def face_from_elevation(e_rad: float) -> str:
    """'left' for an elevation axis angle in [-pi/2, pi/2), 'right' for [pi/2, 3 pi/2)."""
    return "left" if wrap_elevation(e_rad) < 0.5 * math.pi else "right"
