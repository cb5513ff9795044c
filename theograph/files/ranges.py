"""Physically plausible ranges of input values: the one table every reader checks its numbers against.

A value outside its range is a typing or unit mistake (a zenith angle of 500 deg, a sigma of 1e-300 m, a
focal length of 1e308 px) that would otherwise be wrapped silently or end in a singular normal matrix far
from the file.  The ranges are wide on purpose: they refuse what no instrument measures, not what is merely
unusual.  Bounds are in internal units (rad, m, px); messages give them in the unit the value was written in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theograph.units import ANGLE_UNITS, LENGTH_UNITS, from_internal


@dataclass(frozen=True)
class Range:
    """Plausible values ``low`` .. ``high`` (internal units, inclusive) of one quantity; ``what`` names it
    in a message, ``why`` says where the bounds come from, ``unit`` is the display unit when the value was
    written without one (px, plain numbers)."""

    what: str
    low: float
    high: float
    why: str
    unit: str = ""

    def refuses(self, value: float) -> bool:
        return not (self.low <= value <= self.high)

    def words(self, value: float, unit: str | None) -> str:
        """``value`` and the range in ``unit`` (None: the range's own unit)."""
        u = self.unit if unit is None or unit not in ANGLE_UNITS and unit not in LENGTH_UNITS else unit
        show = (lambda x: float(from_internal(x, u))) if u in ANGLE_UNITS or u in LENGTH_UNITS else float
        suffix = f" {u}" if u else ""
        return (f"{show(value):.6g}{suffix} is outside the plausible range of {self.what} "
                f"[{show(self.low):g} .. {show(self.high):g}]{suffix} ({self.why})")


_DEG = ANGLE_UNITS["deg"]
_ARCSEC = ANGLE_UNITS["arcsec"]

#: quantity -> plausible range; the one place the bounds are written.
RANGES: dict[str, Range] = {
    "sigma_px": Range("a pixel sigma", 1e-6, 1e4,
                      "a millionth of a pixel is beyond any centroid, 1e4 px beyond any sensor", "px"),
    "sigma_angle": Range("an angle sigma", 1e-6 * _ARCSEC, 10 * _DEG,
                         "1e-6 arcsec is far below the best theodolite (0.1 arcsec); 10 deg carries no "
                         "angle information", "arcsec"),
    "sigma_length": Range("a length sigma", 1e-7, 1e3,
                          "0.1 um is below interferometric distance meters; 1 km below no survey", "m"),
    "focal_px": Range("a focal length", 1.0, 1e7,
                      "1 px is a pinhole; 1e7 px a field of view below 0.01 deg on a 1e3-px sensor", "px"),
    "coordinate": Range("a coordinate", -1e8, 1e8,
                        "1e8 m is a quarter of the way to the Moon: beyond any local frame or geocentric coordinate", "m"),
    "length": Range("a length", -1e8, 1e8, "1e8 m is beyond any instrument's reach", "m"),
    "distance": Range("a distance", 0.0, 1e8, "a distance is >= 0; 1e8 m is beyond any instrument's reach", "m"),
    "reading": Range("an encoder reading", -1e4 * _DEG, 1e4 * _DEG,
                     "1e4 deg is 28 turns: no encoder counts further", "deg"),
    "elevation_reading": Range("an elevation reading", -360 * _DEG, 360 * _DEG,
                               "face left is in (-90, 90) deg and face right its supplement (180 deg or "
                               "-180 deg minus it): one turn either way", "deg"),
    "angle": Range("an angle", -1e4 * _DEG, 1e4 * _DEG, "1e4 deg is 28 turns", "deg"),
    "longitude": Range("a longitude", -180 * _DEG, 360 * _DEG, "one turn, east or west of Greenwich", "deg"),
    "zenith": Range("a zenith angle", 0.0, math.pi, "from the zenith (0) to the nadir (180 deg, 200 gon)", "deg"),
    "zenith_reading": Range("a vertical circle reading", -360 * _DEG, 360 * _DEG,
                            "face left reads the zenith angle (0 .. 180 deg), face right 360 deg (or 0) minus "
                            "it: one turn either way", "deg"),
    "latitude": Range("a latitude", -90 * _DEG, 90 * _DEG, "from the south to the north pole", "deg"),
    "sensor_px": Range("an image side", 1.0, 1e6, "1e6 px is beyond any sensor", "px"),
    "focal_over_size": Range("a focal length over the image's larger side", 0.05, 1e4,
                             "below 0.05 the field of view is wider than a 180 deg fisheye's (f = side / pi); "
                             "above 1e4 narrower than 0.006 deg"),
    "pixel": Range("a pixel coordinate", -1e6, 1e6, "1e6 px is beyond any sensor", "px"),
    "coefficient": Range("a distortion coefficient", -1e6, 1e6,
                         "1e6 bends a ray by more than any lens in normalised coordinates"),
}


def refusal(value: float, quantity: str, unit: str | None = None) -> str | None:
    """Why ``value`` (internal units) is not a plausible ``quantity`` (a key of :data:`RANGES`), in words
    with the range in ``unit``; None when it is plausible (or not a number the caller checks elsewhere)."""
    rng = RANGES[quantity]
    if not math.isfinite(value) or not rng.refuses(value):
        return None
    return rng.words(value, unit)


def check_column(table, slot: str, values: np.ndarray, quantity: str, skip_zero: bool = False) -> None:
    """Raise the table's error naming the line and column of the first of ``values`` (N,) (the column
    ``slot`` of ``table`` in internal units) outside its range; NaN (empty cells) and, with ``skip_zero``,
    zeros (a fixed point's sigma) pass."""
    rng = RANGES[quantity]
    v = np.asarray(values, float)
    bad = np.isfinite(v) & ((v < rng.low) | (v > rng.high))
    if skip_zero:
        bad &= v != 0
    if np.any(bad):
        r = int(np.argmax(bad))
        m = table.matched[slot]
        raise table.error(rng.words(float(v[r]), m.unit), r, m.name)


def checked_values(table, slot: str, quantity: str, **kw) -> np.ndarray:
    """``table.values(slot, **kw)`` (N,) internal units, each inside the range of ``quantity``."""
    v = table.values(slot, **kw)
    check_column(table, slot, v, quantity)
    return v


def check_value(doc, value: float, path: tuple, quantity: str, unit: str | None = None) -> float:
    """``value`` (internal units) when plausible, else the project file's error at ``path``."""
    why = refusal(value, quantity, unit)
    if why is not None:
        raise doc.error(why, path)
    return value


def parameter_quantity(name: str, unit: str) -> str:
    """The range of the station or camera parameter ``name`` whose internal unit is ``unit`` ('rad', 'm',
    'px' or '1')."""
    if name == "focal_px":
        return "focal_px"
    if unit == "m":
        return "coordinate" if name in ("x", "y", "z") else "length"
    return {"rad": "angle", "px": "pixel"}.get(unit, "coefficient")


def check_camera_size(doc, path: tuple, focal_px: float | None, width_px, height_px) -> None:
    """The image size (px) of the camera table at ``path`` and the focal length (px, None when the table
    gives none) against it: a focal length far from the image size is a unit mistake (mm for px)."""
    for key, size in (("width_px", width_px), ("height_px", height_px)):
        if size is not None:
            check_value(doc, float(size), path + (key,), "sensor_px")
    if focal_px is None or width_px is None or height_px is None:
        return
    why = refusal(focal_px / max(width_px, height_px), "focal_over_size")
    if why is not None:
        raise doc.error(f"focal_px = {focal_px:g} on a {width_px} x {height_px} px image: {why}", path + ("focal_px",))


def sigma_quantity(unit: str) -> str:
    """The sigma range for a value written in ``unit`` (an angle, length or pixel suffix)."""
    if unit in ANGLE_UNITS or unit == "dms":
        return "sigma_angle"
    if unit in LENGTH_UNITS:
        return "sigma_length"
    return "sigma_px"
