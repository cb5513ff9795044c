"""Numbers for people: values and sigmas with the unit a reader expects.

Internal units are rad, m, px and 1 (see docs/conventions.md).  In the report angles appear in degrees
(with D°M'S") when they are large and in arcseconds when they are small, sigmas of angles in arcseconds,
lengths in metres with sigmas in millimetres, pixels in pixels.  A value is given with as many decimals
as its sigma justifies (two significant digits of the sigma), so a table does not claim precision it has
not got.
"""

from __future__ import annotations

import math

import numpy as np

from theograph.units import arcsec_from_rad, deg_from_rad, display_angle, format_dms, from_internal, rad_from_deg
from theograph.units import is_large_angle as _large

ARCSEC = "\u2033"  # double prime
DEG = "\u00b0"
MINUS = "\u2212"
LARGE_ANGLE_RAD = float(rad_from_deg(1.0))  # angles at least this large are shown in degrees


def _minus(text: str) -> str:
    # A typographic minus sign lines up with digits in tables; the hyphen looks like a dash.
    return text.replace("-", MINUS) if text.startswith("-") or "e-" in text else text


def number(x: float | None, decimals: int) -> str:
    """``x`` with ``decimals`` decimals ('n/a' for None or NaN)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    decimals = max(0, min(int(decimals), 12))
    s = f"{x:.{decimals}f}"
    if float(s) == 0.0:
        s = s.lstrip("-")
    return _minus(s)


def significant(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant digits, without exponent between 1e-4 and 1e6."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    a = abs(x)
    if a < 1e-4 or a >= 1e6:
        m, e = f"{x:.{digits - 1}e}".split("e")
        return _minus(f"{m}e{int(e)}")
    dec = max(0, digits - 1 - math.floor(math.log10(a)))
    return number(x, dec)


def decimals_for(sigma: float | None, default: int) -> int:
    """Decimals that show two significant digits of ``sigma`` (``default`` without a usable sigma)."""
    if sigma is None or not math.isfinite(sigma) or sigma <= 0:
        return default
    return max(0, min(9, 1 - math.floor(math.log10(sigma))))


def sigma_text(s: float | None) -> str:
    """A sigma in its display unit: three significant digits, no exponent for ordinary sizes."""
    if s is None or not math.isfinite(s):
        return "n/a"
    if s >= 100:
        return f"{s:.0f}"
    if s >= 10:
        return f"{s:.1f}"
    if s >= 1:
        return f"{s:.2f}"
    return significant(s, 3)


def is_large_angle(name: str, value: float) -> bool:
    return _large(value, azimuth=name == "orientation")


def _trim(text: str) -> str:
    if "." in text and "e" not in text:
        text = text.rstrip("0").rstrip(".")
    return text


def value_text(name: str, value: float, sigma: float | None, unit: str) -> str:
    """The estimate of parameter ``name`` (internal ``unit``) as shown in a table, with its unit.
    Without a sigma (fixed parameters) trailing zeros are dropped: ``0``, not ``0.00``."""
    if sigma is None or not math.isfinite(sigma) or sigma <= 0:
        return _value_no_sigma(name, value, unit)
    if unit == "rad":
        if is_large_angle(name, value):
            shown = display_angle(value, azimuth=name == "orientation")
            s_deg = None if sigma is None else float(deg_from_rad(sigma))
            d = number(float(deg_from_rad(shown)), decimals_for(s_deg, 6))
            return f"{d}{DEG} ({_minus(format_dms(shown, 1))})"
        value = display_angle(value)
        s_as = None if sigma is None else float(arcsec_from_rad(sigma))
        return f"{number(float(arcsec_from_rad(value)), decimals_for(s_as, 2))}{ARCSEC}"
    if unit == "m":
        return f"{number(value, decimals_for(sigma, 4))} m"
    if unit == "px":
        return f"{number(value, decimals_for(sigma, 3))} px"
    if sigma is not None and math.isfinite(sigma) and sigma > 0:
        dec = decimals_for(sigma, 6)
        if abs(value) < 1e-4 and dec > 8:
            return significant(value, 4)
        return number(value, dec)
    return significant(value, 6)


def _value_no_sigma(name: str, value: float, unit: str) -> str:
    if unit == "rad":
        shown = display_angle(value, azimuth=name == "orientation")
        if is_large_angle(name, value):
            return f"{_trim(number(float(deg_from_rad(shown)), 6))}{DEG} ({_minus(format_dms(shown, 1))})"
        return f"{_trim(number(float(arcsec_from_rad(shown)), 2))}{ARCSEC}"
    if unit == "m":
        return f"{_trim(number(value, 4))} m"
    if unit == "px":
        return f"{_trim(number(value, 3))} px"
    return _trim(significant(value, 6))


def sigma_with_unit(sigma: float | None, unit: str) -> str:
    """A sigma (internal ``unit``) in the display unit: arcsec for angles, mm for lengths."""
    if sigma is None or not math.isfinite(sigma):
        return "n/a"
    if unit == "rad":
        return f"{sigma_text(float(arcsec_from_rad(sigma)))}{ARCSEC}"
    if unit == "m":
        return f"{sigma_text(mm(sigma))} mm"
    if unit == "px":
        return f"{sigma_text(sigma)} px"
    return significant(sigma, 3)


def quantity(value: float | None, unit: str) -> str:
    """A residual-sized quantity in the display unit (angles in arcsec, lengths in mm)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if unit == "rad":
        return f"{significant(float(arcsec_from_rad(value)), 3)}{ARCSEC}"
    if unit == "m":
        return f"{significant(mm(value), 3)} mm"
    if unit == "px":
        return f"{significant(value, 3)} px"
    return significant(value, 3)


def mm(length_m: float) -> float:
    """A length in metres in millimetres."""
    return float(from_internal(length_m, "mm"))


def _display(value: float, unit: str) -> tuple[float, str]:
    """(number, suffix) of a quantity of any size in its display unit."""
    if unit == "rad":
        if abs(value) >= LARGE_ANGLE_RAD:
            return float(deg_from_rad(value)), DEG
        return float(arcsec_from_rad(value)), ARCSEC
    if unit == "m":
        return mm(value), " mm"
    return value, "" if unit in ("1", "", "internal") else f" {unit}"


def amount(value: float | None, unit: str) -> str:
    """A quantity of any size in the display unit: angles in arcseconds, from 1° on in degrees;
    lengths in millimetres; pixels in pixels (three significant digits)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    x, suffix = _display(value, unit)
    return significant(x, 3) + suffix


def shift_terms(coefficients, units) -> list[str]:
    """A direction in parameter space in the units people read: one signed term per component.

    ``coefficients`` (n,) in the parameters' internal ``units`` (n,) ('rad', 'm', 'px', '1'); a direction
    has no size of its own, so it is scaled to make its largest component one display unit (1″, 1 mm,
    1 px, 1), and each component is shown in its display unit with up to three significant digits."""
    c = np.asarray(coefficients, float)
    k = int(np.argmax(np.abs(c)))
    c = c / display_scale(units[k])[0]
    out = []
    for v, u in zip(c, units):
        x, suffix = _display(float(v), u)
        out.append(_signed(_trim(significant(x, 3)) + suffix))
    return out


def _signed(text: str) -> str:
    return text if text.startswith((MINUS, "n/a")) else "+" + text


def display_scale(unit: str) -> tuple[float, str]:
    """(factor, label): multiply an internal ``unit`` value by factor to get the display unit label."""
    if unit == "rad":
        return float(arcsec_from_rad(1.0)), "arcsec"
    if unit == "m":
        return mm(1.0), "mm"
    if unit == "px":
        return 1.0, "px"
    return 1.0, "" if unit in ("1", "", "internal") else unit
