"""Angle and length units at the edges.

Inside theograph every angle is in radians and every length in metres.  Names at the edges carry the
unit (``hz_gon``, ``sigma_arcsec``, ``dist_m``); this module is the one place where they are converted.
Every function accepts scalars or numpy arrays of any shape and returns the same shape.
"""

from __future__ import annotations

import math
import re

import numpy as np

from theograph.errors import InputError

TWO_PI = 2.0 * math.pi
RAD_PER_DEG = math.pi / 180.0
RAD_PER_GON = math.pi / 200.0
RAD_PER_ARCSEC = math.pi / 648000.0
RAD_PER_CC = math.pi / 2.0e6  # centesimal second: 1e-4 gon
MILS_PER_CIRCLE = {"nato": 6400.0, "warsaw": 6000.0, "sweden": 6300.0, "mrad": 2000.0 * math.pi}


def rad_from_deg(deg):
    return np.multiply(deg, RAD_PER_DEG)


def deg_from_rad(rad):
    return np.divide(rad, RAD_PER_DEG)


def rad_from_gon(gon):
    return np.multiply(gon, RAD_PER_GON)


def gon_from_rad(rad):
    return np.divide(rad, RAD_PER_GON)


def rad_from_arcsec(arcsec):
    return np.multiply(arcsec, RAD_PER_ARCSEC)


def arcsec_from_rad(rad):
    return np.divide(rad, RAD_PER_ARCSEC)


def rad_from_cc(cc):
    """Centesimal seconds (1 cc = 1e-4 gon, GNU Gama's unit of angular residuals) to radians."""
    return np.multiply(cc, RAD_PER_CC)


def cc_from_rad(rad):
    return np.divide(rad, RAD_PER_CC)


def m_from_mm(mm):
    return np.multiply(mm, 1e-3)


def mm_from_m(m):
    return np.multiply(m, 1e3)


def m_from_um(um):
    return np.multiply(um, 1e-6)


def um_from_m(m):
    return np.multiply(m, 1e6)


def m_from_km(km):
    return np.multiply(km, 1e3)


def km_from_m(m):
    return np.multiply(m, 1e-3)


def s_from_ms(ms):
    return np.multiply(ms, 1e-3)


def ms_from_s(s):
    return np.multiply(s, 1e3)


def rad_from_mil(mil, system: str = "nato"):
    """Artillery mils to radians; ``system`` is 'nato' (6400/circle), 'warsaw' (6000), 'sweden' (6300)
    or 'mrad' (true milliradians)."""
    try:
        per_circle = MILS_PER_CIRCLE[system]
    except KeyError:
        raise InputError(f"unknown mil system {system!r}; expected one of {sorted(MILS_PER_CIRCLE)}") from None
    return np.multiply(mil, TWO_PI / per_circle)


def mil_from_rad(rad, system: str = "nato"):
    return np.divide(rad, rad_from_mil(1.0, system))


def rad_from_dms(degrees, minutes=0.0, seconds=0.0):
    """Degrees, minutes, seconds to radians.  The sign is taken from the first non-zero part, so
    (-0, 30, 0) cannot be written; pass the negative sign on ``degrees`` or use :func:`parse_dms`."""
    d = np.asarray(degrees, dtype=float)
    sign = np.where(np.signbit(d), -1.0, 1.0)
    total = np.abs(d) + np.abs(np.asarray(minutes, float)) / 60.0 + np.abs(np.asarray(seconds, float)) / 3600.0
    return rad_from_deg(sign * total)


_DMS_RE = re.compile(
    r"""^\s*(?P<sign>[-+])?\s*(?P<d>\d+(?:\.\d*)?)\s*(?:°|d|:|\s)\s*
        (?:(?P<m>\d+(?:\.\d*)?)\s*(?:'|′|m|:|\s)\s*)?
        (?:(?P<s>\d+(?:\.\d*)?)\s*(?:"|″|s|'')?\s*)?$""",
    re.VERBOSE,
)


def parse_dms(text: str) -> float:
    """Parse '12°34\\'56.7"', '12d34m56.7s', '-12:34:56.7' or '12 34 56.7' into radians."""
    m = _DMS_RE.match(text)
    if m is None:
        try:
            return float(rad_from_deg(float(text)))
        except ValueError:
            raise InputError(f"cannot read {text!r} as an angle in degrees-minutes-seconds") from None
    d = float(m.group("d"))
    mi = float(m.group("m") or 0.0)
    s = float(m.group("s") or 0.0)
    if mi >= 60 or s >= 60:
        raise InputError(f"minutes and seconds must be below 60 in {text!r}")
    sign = -1.0 if m.group("sign") == "-" else 1.0
    return sign * float(rad_from_deg(d + mi / 60.0 + s / 3600.0))


def format_dms(rad: float, decimals: int = 1) -> str:
    """Radians to a D°M'S" string, rounded to ``decimals`` of an arcsecond."""
    total = round(abs(float(deg_from_rad(rad))) * 3600.0, decimals)
    d, rem = divmod(total, 3600.0)
    m, s = divmod(rem, 60.0)
    sign = "-" if rad < 0 and total > 0 else ""
    return f"{sign}{int(d)}°{int(m):02d}'{s:0{3 + decimals if decimals else 2}.{decimals}f}\""


def wrap_pi(rad):
    """Wrap angles to [-pi, pi)."""
    return np.mod(np.add(rad, math.pi), TWO_PI) - math.pi


def wrap_two_pi(rad):
    """Wrap angles to [0, 2 pi)."""
    return np.mod(rad, TWO_PI)


LARGE_ANGLE_DEG = 1.0  # angles from here on are shown in degrees, smaller ones in arcseconds


def display_angle(rad: float, azimuth: bool = False) -> float:
    """The angle ``rad`` as shown to people (rad): wrapped to [-pi, pi), an ``azimuth`` to [0, 2 pi), so
    that a head turned by 180 deg reads -180 deg, not -625050"."""
    return float(wrap_two_pi(rad) if azimuth else wrap_pi(rad))


def is_large_angle(rad: float, azimuth: bool = False) -> bool:
    """True when :func:`display_angle` of ``rad`` is shown in degrees (an azimuth always is)."""
    return azimuth or abs(display_angle(rad)) >= float(rad_from_deg(LARGE_ANGLE_DEG))


def angle_text(rad: float, *, azimuth: bool = False, decimals_deg: int = 6, decimals_arcsec: int = 2,
               significant: int | None = None, signed: bool = False) -> str:
    """An angle (rad) as text for people: :func:`display_angle`, in degrees from 1 deg on (and every
    azimuth: ``72.190590 deg``), else in arcseconds, the mark right after the number (``12.34"``, never
    ``12.34 "``).  ``significant``: arcseconds to that many significant digits instead of
    ``decimals_arcsec`` (a sigma or an error: ``101"``, ``8.28"``, ``0.984"``); ``signed``: a ``+`` before
    positive values.  The one formatting of angle values on the command line."""
    shown = display_angle(rad, azimuth)
    sign = "+" if signed else ""
    if is_large_angle(rad, azimuth):
        return f"{float(deg_from_rad(shown)):{sign}.{decimals_deg}f} deg"
    arcsec = float(arcsec_from_rad(shown))
    decimals = decimals_arcsec
    if significant is not None:
        decimals = 0 if arcsec == 0 or not math.isfinite(arcsec) else \
            max(0, significant - 1 - math.floor(math.log10(abs(arcsec))))
    return f"{arcsec:{sign}.{decimals}f}\""


def significant_text(x: float, digits: int = 2, signed: bool = False) -> str:
    """The number ``x`` (already in the unit shown) to ``digits`` significant digits, without a unit (a table
    column whose header names it: ``0.075``, ``0.15``, ``1.2``, ``12``)."""
    return _significant(float(x), digits, "+" if signed else "")


def _significant(x: float, digits: int, sign: str) -> str:
    if x == 0 or not math.isfinite(x):
        return f"{x:{sign}g}"
    return f"{x:{sign}.{max(0, digits - 1 - math.floor(math.log10(abs(x))))}f}"


def quantity_text(value: float, unit: str, *, significant: int = 3, signed: bool = False) -> str:
    """A sigma- or error-sized quantity (internal ``unit``: 'rad', 'm', 'px', '1') as text for people, to
    ``significant`` digits: angles by :func:`angle_text` (``8.28"``), lengths in millimetres (``5.54 mm``),
    pixels in pixels (``0.418 px``)."""
    sign = "+" if signed else ""
    if unit == "rad":
        return angle_text(value, significant=significant, signed=signed, decimals_deg=4)
    if unit == "m":
        return f"{_significant(float(mm_from_m(value)), significant, sign)} mm"
    text = _significant(float(value), significant, sign)
    return f"{text} {unit}" if unit not in ("", "1", "internal") else text


ANGLE_UNITS = {
    "rad": 1.0,
    "deg": RAD_PER_DEG,
    "gon": RAD_PER_GON,
    "arcsec": RAD_PER_ARCSEC,
    "arcmin": RAD_PER_ARCSEC * 60.0,
    "cc": RAD_PER_CC,
    "mrad": 1e-3,
    "mil": TWO_PI / 6400.0,
    "urad": 1e-6,
}
LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "cm": 1e-2, "km": 1e3}


def to_internal(value, unit: str):
    """Convert ``value`` given in ``unit`` (an angle or length unit name) to radians or metres."""
    if unit in ANGLE_UNITS:
        return np.multiply(value, ANGLE_UNITS[unit])
    if unit in LENGTH_UNITS:
        return np.multiply(value, LENGTH_UNITS[unit])
    if unit in ("", "1", "px", "pixel"):
        return np.asarray(value, dtype=float) if np.ndim(value) else float(value)
    raise InputError(f"unknown unit {unit!r}; expected one of {sorted(ANGLE_UNITS) + sorted(LENGTH_UNITS)}")


def from_internal(value, unit: str):
    """Inverse of :func:`to_internal`."""
    if unit in ANGLE_UNITS:
        return np.divide(value, ANGLE_UNITS[unit])
    if unit in LENGTH_UNITS:
        return np.divide(value, LENGTH_UNITS[unit])
    if unit in ("", "1", "px", "pixel"):
        return np.asarray(value, dtype=float) if np.ndim(value) else float(value)
    raise InputError(f"unknown unit {unit!r}")


_SUFFIX_RE = re.compile(r"^(?P<base>.+?)_(?P<unit>rad|deg|gon|arcsec|arcmin|cc|mrad|mil|urad|m|mm|um|cm|km|px)$")


def split_unit_suffix(name: str) -> tuple[str, str | None]:
    """'hz_gon' -> ('hz', 'gon'); 'focal_px' -> ('focal', 'px'); 'name' -> ('name', None)."""
    m = _SUFFIX_RE.match(name)
    if m is None:
        return name, None
    return m.group("base"), m.group("unit")
