"""GNU Gama's local axes and angle sense, mapped to theograph's world frame (x east, y north, z up).

Gama's ``axes-xy`` names the world directions of its x and y axes ('ne': x north, y east, the geodetic
default; 'en': x east, y north; 'sw', ...), z is always up.  ``angles`` gives the sense in which directions,
angles and azimuths are counted: 'left-handed' = clockwise seen from above, 'right-handed' = counter-
clockwise.

Azimuths count from north for every ``axes-xy``: gama-local compares an observed azimuth ``a`` with the
bearing ``s`` of its (internal, for inconsistent axes and angles y-reflected) x axis towards y as
``s = a + xNorthAngle``, where xNorthAngle is 0, 100, 200, 300 gon for x pointing north, west, south, east
(``PointData::xNorthAngle``, negated for right-handed angles), which makes ``a`` the angle from north in
the sense of ``angles``.  So a Gama azimuth ``a`` is the world azimuth ``sense * a`` (world azimuths
clockwise from north; checked on the Krumm azimuths ('en') and Gama's 'sw' example azimuths), and a Gama
direction or angle ``a`` is the world angle ``sense * a``.  Gama prints orientation shifts as bearings
from its +x towards +y in the input axes (:meth:`GamaAxes.orientation_from_world`, checked on 'en', 'sw'
and 'ne' results).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError
from theograph.units import wrap_two_pi

_WORLD = {"n": (0.0, 1.0), "e": (1.0, 0.0), "s": (0.0, -1.0), "w": (-1.0, 0.0)}


@dataclass(frozen=True)
class GamaAxes:
    axes_xy: str = "ne"
    angles: str = "left-handed"

    def __post_init__(self):
        if len(self.axes_xy) != 2 or any(c not in _WORLD for c in self.axes_xy):
            raise InputError(f"axes-xy must be two of n/e/s/w, got {self.axes_xy!r}")
        ex, ey = (np.array(_WORLD[c]) for c in self.axes_xy)
        if abs(float(ex @ ey)) > 0:
            raise InputError(f"axes-xy {self.axes_xy!r} names two parallel axes")
        if self.angles not in ("left-handed", "right-handed"):
            raise InputError(f"angles must be 'left-handed' or 'right-handed', got {self.angles!r}")

    @property
    def sense(self) -> float:
        """+1: Gama counts angles clockwise (like world azimuths), -1: counter-clockwise."""
        return 1.0 if self.angles == "left-handed" else -1.0

    @property
    def right_handed(self) -> bool:
        """True for 'en', 'nw', 'se', 'ws' (x turns counter-clockwise into y seen from above)."""
        return bool(np.linalg.det(self.T[:2, :2]) > 0)

    @property
    def T(self) -> np.ndarray:
        """(3, 3) signed permutation: world = T @ gama, for coordinates and coordinate differences."""
        ex, ey = (_WORLD[c] for c in self.axes_xy)
        return np.array([[ex[0], ey[0], 0.0], [ex[1], ey[1], 0.0], [0.0, 0.0, 1.0]])

    def to_world(self, xyz) -> np.ndarray:
        """Gama (..., 3) -> world (..., 3)."""
        return np.asarray(xyz, float) @ self.T.T

    def from_world(self, xyz) -> np.ndarray:
        return np.asarray(xyz, float) @ self.T

    def world_azimuth(self, azimuth_rad):
        """World azimuth (rad, clockwise from north) of a Gama azimuth (rad, from north in Gama's sense)."""
        return wrap_two_pi(self.sense * np.asarray(azimuth_rad, float))

    def gama_azimuth(self, azimuth_rad):
        """Inverse of :meth:`world_azimuth`."""
        return wrap_two_pi(self.sense * np.asarray(azimuth_rad, float))

    def orientation_from_world(self, azimuth_rad):
        """Gama's printed orientation shift (rad) of a circle zero with world azimuth ``azimuth_rad``: its
        bearing from Gama's +x towards +y in the input axes (checked on 'en', 'sw' and 'ne' results)."""
        az = np.asarray(azimuth_rad, float)
        u = np.stack([np.sin(az), np.cos(az)], axis=-1)
        ex, ey = (np.array(_WORLD[c]) for c in self.axes_xy)
        return wrap_two_pi(np.arctan2(u @ ey, u @ ex))

    def world_from_orientation(self, orientation_rad):
        """Inverse of :meth:`orientation_from_world`: the world azimuth (rad) of a Gama orientation shift
        (e.g. the ``orientation`` attribute of a direction set)."""
        t = np.asarray(orientation_rad, float)
        ex, ey = (np.array(_WORLD[c]) for c in self.axes_xy)
        u = np.cos(t)[..., None] * ex + np.sin(t)[..., None] * ey
        return wrap_two_pi(np.arctan2(u[..., 0], u[..., 1]))

    def world_index(self, axis: str) -> tuple[int, float]:
        """(world component, sign) of Gama's 'x', 'y' or 'z'."""
        col = "xyz".index(axis)
        T = self.T
        i = int(np.flatnonzero(T[:, col])[0])
        return i, float(T[i, col])
