"""Starting values of a theodolite-camera station from its lines of sight to control points.

Each image row gives a pixel and the encoder readings; each telescope row the readings alone.  Through the
instrument model (the station's stated axis and encoder errors, the mount's stated rotation, eccentricity
taken as zero) they give the direction to a control point in the *station* frame; a central resection
(:func:`theograph.starting.bearings.central_resection`) of those directions gives the station's position
and its rotation in the world (orientation and levelling).  What the readings alone do not fix is found by
trying: the encoder senses (a pan-tilt head may count its pan either way and its tilt up or down) and, when
a camera's focal length is not known, the focal length (scanned over fields of view of 2 to 150 deg, each
local minimum refined).  Every hypothesis is kept, best first, so that a solve that ends implausibly can
restart from the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import GeometryError
from theograph.model import camera_pose, world_from_telescope
from theograph.model import distortion as distortion_models
from theograph.model.parameters import INTRINSIC_INDEX, STATION_INDEX
from theograph.starting.bearings import Resection, central_resection
from theograph.units import rad_from_deg

SENSES = ((1.0, 1.0), (-1.0, 1.0), (1.0, -1.0), (-1.0, -1.0))
_POSE = [STATION_INDEX[n] for n in ("x", "y", "z", "orientation", "tilt_x", "tilt_y")]
_FIELDS_OF_VIEW = np.geomspace(rad_from_deg(2.0), rad_from_deg(150.0), 40)
_MAX_ROWS = 600  # rows used in the scan (evenly spread); every row is used for the final fit


@dataclass(frozen=True)
class CameraStart:
    """What is known of a camera when the station is started: its parameter vector (K,) (``focal_px``
    meaningful only when ``focal_known``), its distortion model and its image width in pixels (for the
    scan of focal lengths)."""

    vector: np.ndarray
    distortion: str
    focal_known: bool
    width_px: float


@dataclass(frozen=True)
class Lines:
    """The station's lines of sight to control points: ``camera`` (N,) the camera of an image row (None for
    a telescope row), ``a_rad``, ``e_rad`` (N,) raw readings, ``uv_px`` (N, 2) (NaN on telescope rows),
    ``point_xyz_m`` (N, 3) the points in the world frame."""

    camera: list
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    point_xyz_m: np.ndarray

    def __len__(self) -> int:
        return len(self.a_rad)

    def subset(self, idx) -> Lines:
        return Lines([self.camera[i] for i in idx], self.a_rad[idx], self.e_rad[idx], self.uv_px[idx],
                     self.point_xyz_m[idx])


@dataclass(frozen=True)
class StationHypothesis:
    """One way the lines of sight fit: the encoder ``senses`` (+1/-1 for azimuth, elevation), the focal
    lengths (camera -> px) used, and the resection (station frame in the world, its position, the fit)."""

    senses: tuple
    focal_px: dict
    resection: Resection

    @property
    def rms_rad(self) -> float:
        return self.resection.rms_rad


def undistort(xd: np.ndarray, coef: np.ndarray, distortion: str, iterations: int = 20) -> np.ndarray:
    """Normalised undistorted coordinates (N, 2) of distorted ones ``xd`` (N, 2), by fixed-point iteration
    of the model's ``distort`` (exact enough for starting values: a few iterations converge for the
    distortions of ordinary lenses)."""
    model = distortion_models.get(distortion)
    if model.size == 0 or not np.any(coef):
        return xd
    xn = xd.copy()
    for _ in range(iterations):
        est, _, _ = model.distort(xn, np.broadcast_to(coef, (len(xn), len(coef))), jacobians=False)
        xn = xn + (xd - est)
    return xn


class _Bearings:
    """Station-frame unit directions of ``lines`` under one encoder sense, for any focal lengths."""

    def __init__(self, station, mounts, cameras, lines: Lines, senses):
        st0 = np.array(station, float)
        st0[_POSE] = 0.0  # the station frame itself: no position, orientation or levelling
        n = len(lines)
        a, e = senses[0] * lines.a_rad, senses[1] * lines.e_rad
        self.lines, self.cameras = lines, cameras
        self.tele = np.array([c is None for c in lines.camera], bool)
        self.fixed = np.zeros((n, 3))
        if np.any(self.tele):
            R = world_from_telescope(np.tile(st0, (int(self.tele.sum()), 1)), a[self.tele], e[self.tele])
            self.fixed[self.tele] = R[:, :, 2]
        self.R_sc = {}
        self.rows = {}
        for c in {c for c in lines.camera if c is not None}:
            idx = np.flatnonzero([x == c for x in lines.camera])
            R, _ = camera_pose(np.tile(st0, (len(idx), 1)), np.tile(mounts[c], (len(idx), 1)), a[idx], e[idx])
            self.R_sc[c], self.rows[c] = R, idx

    def __call__(self, focal: dict) -> np.ndarray:
        b = self.fixed.copy()
        for c, idx in self.rows.items():
            cam = self.cameras[c]
            v = cam.vector
            f = focal[c]
            xd = np.column_stack([(self.lines.uv_px[idx, 0] - v[INTRINSIC_INDEX["cx_px"]]) / f,
                                  (self.lines.uv_px[idx, 1] - v[INTRINSIC_INDEX["cy_px"]])
                                  / (f * v[INTRINSIC_INDEX["aspect"]])])
            xn = undistort(xd, v[len(INTRINSIC_INDEX):], cam.distortion)
            d = np.column_stack([xn, np.ones(len(idx))])
            b[idx] = np.einsum("nij,nj->ni", self.R_sc[c], d / np.linalg.norm(d, axis=1, keepdims=True))
        return b


def _fit(bearings: _Bearings, focal: dict) -> Resection | None:
    try:
        return central_resection(bearings(focal), bearings.lines.point_xyz_m)
    except GeometryError:
        return None


def _scan(bearings: _Bearings, unknown: list, known: dict) -> list[tuple[dict, Resection]]:
    """Fits over a common field of view of the cameras in ``unknown``: each local minimum of the RMS over the
    grid of fields of view, refined by golden-section search (best first)."""
    def focal_for(fov):
        return {**known, **{c: bearings.cameras[c].width_px / 2.0 / np.tan(fov / 2.0) for c in unknown}}

    def rms(fov):
        r = _fit(bearings, focal_for(fov))
        return np.inf if r is None else r.score

    grid = [rms(f) for f in _FIELDS_OF_VIEW]
    out = []
    for i, v in enumerate(grid):
        if not np.isfinite(v) or (i > 0 and grid[i - 1] < v) or (i + 1 < len(grid) and grid[i + 1] < v):
            continue
        lo, hi = _FIELDS_OF_VIEW[max(i - 1, 0)], _FIELDS_OF_VIEW[min(i + 1, len(grid) - 1)]
        g = (np.sqrt(5.0) - 1.0) / 2.0
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = rms(x1), rms(x2)
        for _ in range(25):
            if f1 < f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = rms(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = rms(x2)
        focal = focal_for((lo + hi) / 2.0)
        r = _fit(bearings, focal)
        if r is not None:
            out.append((focal, r))
    return sorted(out, key=lambda fr: fr[1].score)


def station_hypotheses(station: np.ndarray, mounts: dict, cameras: dict, lines: Lines,
                       senses=SENSES) -> list[StationHypothesis]:
    """Every fit of the station to ``lines`` (best first): per encoder sense in ``senses``, with the
    cameras' focal lengths known or scanned.  ``station`` (15,) and ``mounts`` (camera -> (6,)) hold the
    stated values (position, orientation and levelling are ignored); ``cameras``: camera ->
    :class:`CameraStart`.  Raises GeometryError when the lines of sight cannot resect the station (fewer than
    4 distinct control points)."""
    n = len(lines)
    scan = lines.subset(np.unique(np.linspace(0, n - 1, min(n, _MAX_ROWS)).astype(int)))
    used = {c for c in lines.camera if c is not None}
    unknown = sorted(c for c in used if not cameras[c].focal_known)
    known = {c: float(cameras[c].vector[INTRINSIC_INDEX["focal_px"]]) for c in used if cameras[c].focal_known}
    out = []
    for sense in senses:
        b = _Bearings(station, mounts, cameras, scan, sense)
        fits = _scan(b, unknown, known) if unknown else [(known, r) for r in [_fit(b, known)] if r is not None]
        full = _Bearings(station, mounts, cameras, lines, sense) if len(scan) < n else b
        for focal, _ in fits:
            r = _fit(full, focal)
            if r is not None:
                out.append(StationHypothesis(tuple(sense), focal, r))
    if not out:
        # the same test central_resection makes, for its message
        central_resection(_Bearings(station, mounts, cameras, lines, senses[0])(
            {**known, **{c: cameras[c].width_px for c in unknown}}), lines.point_xyz_m)
        raise GeometryError("the lines of sight to the control points fit no station position and rotation")
    return sorted(out, key=lambda h: h.resection.score)
