"""Reading angles typed by people: decimal degrees, DMS strings, gon, arcseconds, mils -> radians."""

from __future__ import annotations

import math
import re

from theograph import units
from theograph.errors import InputError

_MIL_SYSTEMS = {"mil": "nato", "mil_nato": "nato", "mil_warsaw": "warsaw", "mil_sweden": "sweden"}
# Symbols a number may carry when it already says its unit; a different symbol is an error, not a guess.
_SUFFIXES = {
    "deg": ("°", "deg", "d"),
    "gon": ("gon", "grad", "gr", "g", "ᵍ"),
    "arcsec": ('"', "″", "''", "arcsec", "s"),
    "arcmin": ("'", "′", "arcmin"),
    "rad": ("rad",),
    "mrad": ("mrad",),
    "urad": ("urad", "µrad"),
    "cc": ("cc",),
    "mil": ("mil", "mils", "‰"),
}
_NUMBER_RE = re.compile(r"^\s*(?P<num>[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*(?P<suffix>\S*)\s*$")
# Upper case only: a lower-case 's' is the seconds mark of '12d30m15s'.
_HEMISPHERE_RE = re.compile(r"^\s*(?P<pre>[NSEW])?\s*(?P<body>.*?)\s*(?P<post>[NSEW])?\s*$")

ANGLE_TEXT_UNITS = ("dms", *sorted(set(units.ANGLE_UNITS) | set(_MIL_SYSTEMS)))


def parse_angle(text: str, unit: str) -> float:
    """Angle written as ``text`` in ``unit`` -> radians.

    ``unit``: 'deg' (decimal degrees; a DMS string such as 12°30'15" is also read), 'dms' (degrees,
    minutes, seconds: '12°30\\'15.5"', '12d30m15.5s', '-12:30:15.5', '12 30 15.5', with an optional N/E
    (positive) or S/W (negative) hemisphere letter), 'gon', 'arcsec', 'arcmin', 'cc', 'rad', 'mrad',
    'urad', 'mil' (NATO, 6400 per circle), 'mil_warsaw' (6000), 'mil_sweden' (6300), 'mil_nato'.
    A number may end with its unit's own symbol ('100.5g', '12.5°', '3.2"', '1600 mil').
    Raises :class:`InputError` quoting ``text``.
    """
    if not isinstance(text, str):
        raise InputError(f"expected the angle as text, got {text!r} of type {type(text).__name__}")
    if unit not in ANGLE_TEXT_UNITS:
        raise InputError(f"unknown angle unit {unit!r} for {text!r}; expected one of {list(ANGLE_TEXT_UNITS)}")
    if not text.strip():
        raise InputError(f"empty angle text {text!r} (unit {unit!r})")
    if unit == "dms" or (unit == "deg" and _looks_like_dms(text)):
        return _parse_dms_hemisphere(text)
    m = _NUMBER_RE.match(text)
    if m is None:
        raise InputError(f"cannot read {text!r} as an angle in {unit}")
    value = float(m.group("num"))
    suffix = m.group("suffix")
    base = "mil" if unit in _MIL_SYSTEMS else unit
    if suffix and suffix.lower() not in (s.lower() for s in _SUFFIXES.get(base, ())):
        raise InputError(f"angle {text!r} ends in {suffix!r}, which is not a symbol of the unit {unit!r}")
    if not math.isfinite(value):
        raise InputError(f"angle {text!r} is not finite")
    if unit in _MIL_SYSTEMS:
        return float(units.rad_from_mil(value, _MIL_SYSTEMS[unit]))
    return float(units.to_internal(value, unit))


def _looks_like_dms(text: str) -> bool:
    m = _NUMBER_RE.match(text)
    # A plain number, perhaps with a degree symbol, is decimal degrees; anything else is tried as DMS.
    return not (m and m.group("suffix").lower() in ("", *_SUFFIXES["deg"]))


def _parse_dms_hemisphere(text: str) -> float:
    m = _HEMISPHERE_RE.match(text)
    pre, body, post = m.group("pre"), m.group("body"), m.group("post")
    if pre and post:
        raise InputError(f"angle {text!r} has two hemisphere letters")
    hemi = (pre or post or "").upper()
    if hemi and body.lstrip().startswith(("-", "+")):
        raise InputError(f"angle {text!r} has both a sign and a hemisphere letter")
    try:
        value = units.parse_dms(body)
    except InputError as exc:  # its words name the body (the text without its hemisphere letter)
        if str(exc).startswith("cannot read "):  # no more to say than that
            raise InputError(f"cannot read {text!r} as an angle in degrees-minutes-seconds") from None
        raise InputError(f"cannot read {text!r} as degrees-minutes-seconds ({exc})") from None
    if not math.isfinite(value):
        raise InputError(f"angle {text!r} is not finite")
    return -value if hemi in ("S", "W") else value
