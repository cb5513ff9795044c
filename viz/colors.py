"""Colours of the recording: one palette for the whole story, and a colour map for sigma magnitudes.

- face left: blue, face right: orange (images, frusta, residual arrows); free-camera frusta: green;
- flagged blunders (robust weight < 0.5, or a residual the w-test flags: theograph.results.w_test_flags): red,
  drawn larger;
- control (fixed) points: white; estimated points and stations: coloured by their largest 1-sigma
  semi-axis on a viridis-like map (dark purple = most precise, yellow = least), logarithmic between the
  smallest and the largest sigma of the recording (the summary states the range in mm).
"""

from __future__ import annotations

import numpy as np

FACE_LEFT = (31, 119, 180)
FACE_RIGHT = (255, 127, 14)
FLAGGED = (214, 39, 40)
REPROJECTED = (230, 230, 230)
CONTROL = (255, 255, 255)
STATION = (200, 200, 200)
SIGHTING = (44, 160, 44)
FREE_CAMERA = (60, 200, 120)
DISTANCE = (188, 189, 34)
#: Lines between two places, by observation kind (others: DISTANCE).
LINKS = {"direction": (23, 190, 207), "angle": (23, 190, 207), "azimuth": (23, 190, 207), "zenith-angle": (227, 119, 194),
         "height-difference": (140, 86, 75), "gnss-vector": (148, 103, 189)}
RAY = (150, 150, 170)
TRAJECTORY = (148, 103, 189)
AXES = ((220, 50, 50), (50, 180, 50), (50, 90, 230))  # x, y, z

# Five samples of matplotlib's viridis (0, 0.25, 0.5, 0.75, 1), interpolated linearly between.
_VIRIDIS = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float)


def face_colors(face) -> np.ndarray:
    """(M, 3) uint8 colours of 'left'/'right' faces."""
    right = np.asarray(face) == "right"
    return np.where(right[:, None], np.array(FACE_RIGHT), np.array(FACE_LEFT)).astype(np.uint8)


def with_flags(colors: np.ndarray, flagged) -> np.ndarray:
    """``colors`` (M, 3) with flagged rows (M,) bool turned red."""
    out = np.array(colors, np.uint8, copy=True)
    out[np.asarray(flagged, bool)] = FLAGGED
    return out


def sigma_range(sigmas) -> tuple[float, float]:
    """(low, high) of the finite positive values of ``sigmas``; (1, 1) when there are none."""
    s = np.asarray(sigmas, float)
    s = s[np.isfinite(s) & (s > 0)]
    if s.size == 0:
        return 1.0, 1.0
    return float(s.min()), float(s.max())


def sigma_colors(sigmas, low: float, high: float) -> np.ndarray:
    """(N, 3) uint8 colours of ``sigmas`` (N,) on the viridis-like map, log scale from ``low`` to
    ``high``; non-finite sigmas are grey."""
    s = np.asarray(sigmas, float)
    ok = np.isfinite(s) & (s > 0)
    t = np.zeros(s.shape)
    if high > low:
        t[ok] = (np.log(s[ok]) - np.log(low)) / (np.log(high) - np.log(low))
    t = np.clip(t, 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(np.floor(t).astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[:, None]
    rgb = (1 - f) * _VIRIDIS[i] + f * _VIRIDIS[i + 1]
    rgb[~ok] = 128
    return np.round(rgb).astype(np.uint8)
