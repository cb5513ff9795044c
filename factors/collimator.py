"""Collimator factors: the image of a collimator star (a direction, a point at infinity) at known turntable
readings, for a one- or two-axis turntable.

The camera sits on a turntable described by a *station* (docs/conventions.md): the azimuth axis is the
station's vertical axis (reading A), the elevation axis its trunnion (reading E); a one-axis turntable
simply holds one reading constant.  What a laboratory calibration estimates lives in the usual parameters:

- intrinsics: the camera's ``focal_px`` (principal distance in pixels), ``cx_px``, ``cy_px`` (principal
  point), ``aspect`` and distortion;
- the camera-to-turntable rotation: the station's ``mount_pitch``, ``mount_yaw``, ``mount_roll`` (and the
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
from theograph.factors.base import (
    Linearized,
    NamedFamily,
    image_measurements,
    require_finite,
    shared_distortion,
    whitening_from_sigma,
)

from theograph.errors import InputError
from theograph.model.directions import project_direction
from theograph.model.parameters import CAMERA_INDEX, N_CAMERA, N_STATION
from theograph.rotations import apply

STAR_DIRECTION_WORLD = np.array([0.0, 1.0, 0.0])  # default: the collimator looks along world -y, star at +y


class CollimatorFactors(NamedFamily):
    """Star images ``uv_px`` (M, 2) px taken at turntable readings ``a_rad``, ``e_rad`` (M,) rad.

    ``station``, ``camera``: one name or M names of the turntable (station) and camera variables.
    ``direction_world``: (3,) or (M, 3) direction towards the star in the world frame (constant; default
    +y).  ``sigma_px``: scalar, (M,), (M, 2) or covariances (M, 2, 2) of the star centroids.
    ``reading_sigma_rad``: scalar, (2,) or (M, 2) turntable angle noise (A, E), propagated into the pixel
    covariance (held between reweightings, see :class:`~theograph.factors.base.FactorFamily`).
    """

    unit = "px"
    roles = (("station", "station"), ("camera", "camera"))

    def __init__(self, station, camera, a_rad, e_rad, uv_px, sigma_px=0.1, *, direction_world=None,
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
        self.W = whitening_from_sigma(sigma_px, m, 2)
        self.pixel_cov = np.linalg.inv(np.swapaxes(self.W, 1, 2) @ self.W)
        self.reading_cov = None
        if reading_sigma_rad is not None:
            rs = np.asarray(reading_sigma_rad, float)
            try:
                rs = np.broadcast_to(rs, (m, 2))
            except ValueError:
                raise InputError(f"{name}: reading_sigma_rad must be a scalar, (2,) or ({m}, 2); got shape "
                                 f"{rs.shape}") from None
            if np.any(rs < 0) or not np.all(np.isfinite(rs)):
                raise InputError(f"{name}: reading sigmas must be finite and >= 0; got {rs.min()!r}..{rs.max()!r}")
            self.reading_cov = rs ** 2
        self._bind(name, group, robust, labels, station=station, camera=camera)

    def __len__(self):
        return self.uv.shape[0]

    @property
    def dim(self):
        return 2

    def _derived(self, problem, indices):
        return shared_distortion(problem, indices[1], self.name)

    def predict(self, problem, jacobians: bool = True):
        """The rigorous star images (a :class:`~theograph.model.instrument.Projection`) at the current values."""
        st_i, cam_i = self.indices(problem)
        distortion = self.derived(problem)
        st = problem.gather(st_i, N_STATION)
        cam = problem.gather(cam_i, N_CAMERA)
        return project_direction(st, cam, self.a, self.e, self.direction, distortion, jacobians=jacobians)

    @property
    def reweighted(self) -> bool:
        return self.reading_cov is not None  # turntable noise propagated: the covariance depends on the state

    @property
    def components(self) -> tuple[str, ...]:
        return ("u", "v")

    def whitening(self, problem) -> np.ndarray:
        return self.held_whitening(problem) if self.reading_cov is not None else self.W

    def whitening_at(self, problem) -> np.ndarray:
        pr = self.predict(problem, jacobians=True)
        cov = self.pixel_cov + (pr.d_read * self.reading_cov[:, None, :]) @ np.swapaxes(pr.d_read, 1, 2)
        return np.linalg.inv(np.linalg.cholesky(cov))

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        st_i, cam_i = self.indices(problem)
        pr = self.predict(problem, jacobians=jacobians)
        raw = pr.uv - self.uv
        W = self.whitening(problem)
        r = apply(W, raw)
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(st_i, W @ pr.d_station), (cam_i, W @ pr.d_camera)])

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray:
        """Residuals as angles (M, 2) arcsec: ``atan(du / fx), atan(dv / fy)``."""
        from theograph.units import arcsec_from_rad

        _, cam_i = self.indices(problem)
        cam = problem.gather(cam_i, N_CAMERA)
        fx = cam[:, CAMERA_INDEX["focal_px"]]
        fy = fx * cam[:, CAMERA_INDEX["aspect"]]
        return arcsec_from_rad(np.arctan(raw / np.stack([fx, fy], axis=-1)))

    def observation_record(self, problem) -> dict:
        """The star images as a JSON-ready dict (kind 'collimator'; directions in the world frame)."""
        return {"name": self.name, "kind": "collimator",
                "station": self.role_names(problem, "station"), "camera": self.role_names(problem, "camera"),
                "a_rad": self.a.tolist(), "e_rad": self.e.tolist(), "uv_px": self.uv.tolist(),
                "direction_world": self.direction.tolist(), "labels": list(self.labels())}
