"""Collimator factors: the image of a collimator star (a direction, a point at infinity) at known turntable
readings, for a one- or two-axis turntable.

The camera sits on a turntable described by a *station* (docs/conventions.md): the azimuth axis is the
station's vertical axis (reading A), the elevation axis its trunnion (reading E); a one-axis turntable
simply holds one reading constant.  What a laboratory calibration estimates lives in the usual parameters:

- intrinsics: the camera's ``focal_px`` (principal distance in pixels), ``cx_px``, ``cy_px`` (principal
  point), ``aspect`` and distortion;
- the camera-to-turntable rotation: the mount's ``mount_pitch``, ``mount_yaw``, ``mount_roll`` (and the
  turntable's own axis errors ``trunnion_tilt``, ``collimation``);
- the turntable zero: ``orientation`` (world azimuth of the A-reading zero) and ``index_error`` (E zero);
- the collimator's elevation relative to the azimuth axis: ``tilt_x`` (the star is a fixed world direction,
  +y by default, so a tilted turntable base is the same as a tilted collimator).

The image is computed rigorously (:func:`theograph.model.directions.project_direction`, no translation, no
Taylor expansion).  Turntable angle noise (``reading_sigma_rad``) is propagated into each observation's
pixel covariance through the exact Jacobian, as in :class:`~theograph.factors.projection.ProjectionFactors`.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import image_measurements, require_finite
from theograph.factors.pixels import PixelFamily, default_mounts

from theograph.errors import InputError
from theograph.model.directions import project_direction

STAR_DIRECTION_WORLD = np.array([0.0, 1.0, 0.0])  # default: the collimator looks along world -y, star at +y


class CollimatorFactors(PixelFamily):
    """Star images ``uv_px`` (M, 2) px taken at turntable readings ``a_rad``, ``e_rad`` (M,) rad.

    ``station``, ``camera``: one name or M names of the turntable (station) and camera variables;
    ``mount``: the camera's mount on the turntable (default ``'STATION/CAMERA'``).
    ``direction_world``: (3,) or (M, 3) direction towards the star in the world frame (constant; default
    +y).  ``sigma_px``: scalar, (M,), (M, 2) or covariances (M, 2, 2) of the star centroids.
    ``reading_sigma_rad``: scalar, (2,) or (M, 2) turntable angle noise (A, E), propagated into the pixel
    covariance (held between reweightings, see :class:`~theograph.factors.base.FactorFamily`).
    """

    roles = (("station", "station"), ("mount", "mount"), ("camera", "camera"))

    def __init__(self, station, camera, a_rad, e_rad, uv_px, sigma_px=0.1, *, mount=None, direction_world=None,
                 reading_sigma_rad=None, name: str = "collimator", group: str = "collimator", robust=None,
                 labels=None):
        self.uv, self.a, self.e = image_measurements(name, uv_px, a_rad, e_rad, "star images")
        m = self.uv.shape[0]
        d = STAR_DIRECTION_WORLD if direction_world is None else np.asarray(direction_world, float)
        if d.shape not in ((3,), (m, 3)):
            raise InputError(f"{name}: direction_world must have shape (3,) or ({m}, 3), got {d.shape}")
        self.direction = require_finite(f"{name}: direction_world", np.broadcast_to(d, (m, 3))).copy()
        if np.any(np.linalg.norm(self.direction, axis=1) < 1e-12):
            raise InputError(f"{name}: direction_world contains a zero vector")
        self._pixels(name, self.uv, sigma_px, reading_sigma_rad)
        mount = default_mounts(station, camera, m) if mount is None else mount
        self._bind(name, group, robust, labels, station=station, mount=mount, camera=camera)

    def predict(self, problem, jacobians: bool = True, estimated_only: bool = False):
        """The rigorous star images (a :class:`~theograph.model.instrument.Projection`) at the current values."""
        distortion, rows = self._instrument(problem, False)
        take = lambda a, i: a[i]  # noqa: E731  (project_direction takes one row per observation)
        return project_direction(take(rows["station"], rows["station_index"]), take(rows["mount"], rows["mount_index"]),
                                 take(rows["camera"], rows["camera_index"]), self.a, self.e, self.direction,
                                 distortion, jacobians=jacobians)

    def observation_record(self, problem) -> dict:
        """The star images as a JSON-ready dict (kind 'collimator'; directions in the world frame)."""
        return {"name": self.name, "kind": self.kind or "collimator",
                "station": self.role_names(problem, "station"), "mount": self.role_names(problem, "mount"),
                "camera": self.role_names(problem, "camera"),
                "a_rad": self.a.tolist(), "e_rad": self.e.tolist(), "uv_px": self.uv.tolist(),
                "direction_world": self.direction.tolist(), "labels": list(self.labels())}
