"""Theodolite-camera projection factors: the pixel of a 3-D point in an image taken at encoder readings.

One family holds any number of image observations of any number of stations; it is evaluated in one
batched call of :func:`theograph.model.project`.  The point of each observation is a variable or (when the
point variable is fixed) a surveyed constant.  Encoder readings are either constants, optionally with their
noise propagated into the pixel covariance (``reading_sigma_rad``), or variables of the adjustment
(``readings=`` names of reading variables, which then need a :class:`~theograph.factors.priors.ReadingPriors`).
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import (
    Linearized,
    NamedFamily,
    estimated_columns,
    image_measurements,
    shared_distortion,
    whitening_from_sigma,
)

from theograph.errors import InputError
from theograph.model import project
from theograph.model.parameters import N_CAMERA, N_STATION
from theograph.rotations import apply


class ProjectionFactors(NamedFamily):
    """Image observations ``uv_px`` (M, 2) of points at readings ``a_rad``, ``e_rad`` (M,).

    ``station``, ``camera``: one name or M names; ``point``: M point-variable names; ``sigma_px``: scalar,
    (M,), (M, 2) or covariances (M, 2, 2).  ``reading_sigma_rad``: scalar or (M, 2) encoder noise,
    propagated through the model when readings are constants.  ``readings``: M reading-variable names
    (errors in variables) instead of constants.
    """

    unit = "px"
    roles = (("station", "station"), ("camera", "camera"), ("point", "point"), ("readings", "readings"))

    def __init__(self, station, camera, point, a_rad, e_rad, uv_px, sigma_px=0.5, *, readings=None,
                 reading_sigma_rad=None, name: str = "images", group: str = "image", robust=None,
                 labels=None):
        self.uv, self.a, self.e = image_measurements(name, uv_px, a_rad, e_rad, "image observations")
        m = self.uv.shape[0]
        self.W = whitening_from_sigma(sigma_px, m, 2)
        self.sigma_px = sigma_px
        if reading_sigma_rad is not None and readings is not None:
            raise InputError(f"{name}: give either reading variables or reading_sigma_rad, not both")
        self.reading_cov = None
        if reading_sigma_rad is not None:
            rs = np.broadcast_to(np.asarray(reading_sigma_rad, float), (m, 2))
            if np.any(rs < 0) or not np.all(np.isfinite(rs)):
                raise InputError(f"{name}: reading sigmas must be finite and >= 0")
            self.reading_cov = rs**2
        self.pixel_cov = np.linalg.inv(np.swapaxes(self.W, 1, 2) @ self.W)
        off_diagonal = self.W[:, 0, 1] != 0.0
        off_diagonal |= self.W[:, 1, 0] != 0.0
        self._diagonal_w = None if off_diagonal.any() else np.stack([self.W[:, 0, 0], self.W[:, 1, 1]], axis=-1)
        self._bind(name, group, robust, labels, station=station, camera=camera, point=point, readings=readings)

    def __len__(self):
        return self.uv.shape[0]

    @property
    def dim(self):
        return 2

    def _derived(self, problem, indices):
        st, cam, _, _ = indices
        # station- and camera-constant work is done once per station/camera, not per observation
        st_u, st_local = np.unique(st, return_inverse=True)
        cam_u, cam_local = np.unique(cam, return_inverse=True)
        return (shared_distortion(problem, cam, self.name), st_u, st_local.reshape(-1), cam_u,
                cam_local.reshape(-1))

    def predict(self, problem, jacobians: bool = True, estimated_only: bool = False):
        """The model's projection; ``estimated_only``: Jacobian columns only for what the problem estimates
        (zero elsewhere) and reading Jacobians only where they are used."""
        _, _, pt_i, rd_i = self.indices(problem)
        distortion, st_u, st_local, cam_u, cam_local = self.derived(problem)
        wanted = {}
        if estimated_only:
            wanted = dict(station_columns=estimated_columns(problem, st_u),
                          camera_columns=estimated_columns(problem, cam_u),
                          reading_jacobian=rd_i is not None)
        st = problem.gather(st_u, N_STATION)
        cam = problem.gather(cam_u, N_CAMERA)
        pts = problem.gather(pt_i, 3)
        if rd_i is not None:
            rd = problem.gather(rd_i, 2)
            a, e = rd[:, 0], rd[:, 1]
        else:
            a, e = self.a, self.e
        return project(st, cam, a, e, pts, distortion, jacobians=jacobians, station_index=st_local,
                       camera_index=cam_local, **wanted)

    @property
    def reweighted(self) -> bool:
        # encoder noise propagated through the model: the pixel covariance depends on the state
        return self.reading_cov is not None

    @property
    def components(self) -> tuple[str, ...]:
        return ("u", "v")

    def whitening(self, problem) -> np.ndarray:
        """Per-observation whitening (M, 2, 2): ``L^-1`` of the pixel covariance, plus (with
        ``reading_sigma_rad``) the encoder noise propagated through the model, held since the last
        :meth:`reweight`."""
        return self.held_whitening(problem) if self.reading_cov is not None else self.W

    def whitening_at(self, problem) -> np.ndarray:
        pr = self.predict(problem, jacobians=True)
        cov = self.pixel_cov + (pr.d_read * self.reading_cov[:, None, :]) @ np.swapaxes(pr.d_read, 1, 2)
        return np.linalg.inv(np.linalg.cholesky(cov))

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        st_i, cam_i, pt_i, rd_i = self.indices(problem)
        pr = self.predict(problem, jacobians=jacobians, estimated_only=True)
        raw = pr.uv - self.uv
        if self.reading_cov is None and self._diagonal_w is not None:
            # Diagonal whitening (independent u, v sigmas): scale rows instead of 2x2 products.
            w = self._diagonal_w
            r = raw * w
            if not jacobians:
                return Linearized(r, raw)
            wj = w[:, :, None]
            # The prediction's arrays are this call's own: whiten them in place (at 1e5 observations the
            # station Jacobian alone is 34 MB).  A fixed camera's Jacobian is all zeros: no slot matrix.
            d_camera = np.multiply(pr.d_camera, wj, out=pr.d_camera) if pr.d_camera.any() else None
            slots = [(st_i, np.multiply(pr.d_station, wj, out=pr.d_station)), (cam_i, d_camera),
                     (pt_i, np.multiply(pr.d_point, wj, out=pr.d_point))]
            if rd_i is not None:
                slots.append((rd_i, np.multiply(pr.d_read, wj, out=pr.d_read)))
            return Linearized(r, raw, slots)
        W = self.whitening(problem)
        r = apply(W, raw)
        if not jacobians:
            return Linearized(r, raw)
        slots = [(st_i, W @ pr.d_station), (cam_i, W @ pr.d_camera), (pt_i, W @ pr.d_point)]
        if rd_i is not None:
            slots.append((rd_i, W @ pr.d_read))
        return Linearized(r, raw, slots)

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray:
        """Residuals as angles (M, 2) arcsec: ``atan(du / fx), atan(dv / fy)`` (document 000 eq 33)."""
        from theograph.model.parameters import CAMERA_INDEX
        from theograph.units import arcsec_from_rad

        _, cam_i, _, _ = self.indices(problem)
        cam = problem.gather(cam_i, N_CAMERA)
        fx = cam[:, CAMERA_INDEX["focal_px"]]
        fy = fx * cam[:, CAMERA_INDEX["aspect"]]
        return arcsec_from_rad(np.arctan(raw / np.stack([fx, fy], axis=-1)))

    def observation_record(self, problem) -> dict:
        rd = self.role_names(problem, "readings")
        a, e = self.a, self.e
        if rd is not None:
            vals = np.array([problem.value(r) for r in rd])
            a, e = vals[:, 0], vals[:, 1]
        return {"name": self.name, "kind": "image",
                "station": self.role_names(problem, "station"), "camera": self.role_names(problem, "camera"),
                "point": self.role_names(problem, "point"),
                "readings": rd, "a_rad": np.asarray(a).tolist(), "e_rad": np.asarray(e).tolist(),
                "uv_px": self.uv.tolist(), "labels": list(self.labels())}
