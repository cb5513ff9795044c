"""Synthetic gama-local networks for the tests: :func:`theograph.simulate.gama.gkf_text` (observations
computed from world coordinates, x east, y north, z up, m, written in any of Gama's axes and angle senses,
with a small deterministic perturbation so that residuals are not zero), its azimuths computed here
independently of theograph.gama.axes."""

from __future__ import annotations

import math

import numpy as np

from theograph.simulate.gama import gkf_text as simulated_gkf_text

_UNIT = {"n": (0.0, 1.0), "e": (1.0, 0.0), "s": (0.0, -1.0), "w": (-1.0, 0.0)}
_X_NORTH_GON = {"en": 300, "es": 300, "nw": 400, "ne": 400, "se": 200, "sw": 200, "ws": 100, "wn": 100}


def gama_azimuth_value(axes: str, angles: str, a, b) -> float:
    """The azimuth (rad) gama-local expects between world points ``a`` and ``b``, computed the way its
    source does (independently of theograph.gama.axes): coordinates in the file's axes, y negated where
    the axes and the angles differ in handedness, bearing s = atan2(dy, dx), azimuth = s - xNorthAngle with
    xNorthAngle from ``PointData::xNorthAngle`` (400 - it for right-handed angles)."""
    ex, ey = (np.array(_UNIT[c]) for c in axes)
    d = np.asarray(b, float)[:2] - np.asarray(a, float)[:2]
    dx, dy = float(d @ ex), float(d @ ey)
    right_handed_axes = ex[0] * ey[1] - ex[1] * ey[0] > 0
    if right_handed_axes != (angles == "right-handed"):
        dy = -dy
    lh = _X_NORTH_GON[axes]
    if angles == "right-handed":
        lh = 400 - lh
    return (math.atan2(dy, dx) - lh * math.pi / 200) % (2 * math.pi)


def gkf_text(*args, **kwargs) -> str:
    """:func:`theograph.simulate.gama.gkf_text` with its azimuths computed the way gama-local's source does
    (:func:`gama_azimuth_value`), independently of theograph.gama.axes."""
    return simulated_gkf_text(*args, azimuth_value=gama_azimuth_value, **kwargs)
