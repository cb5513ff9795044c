"""Free-camera projection factors: the pixel of a 3-D point in an image whose camera has its own 6-DoF pose.

One family holds any number of images of any number of cameras (of one distortion model): each observation
names the image's pose variable (:meth:`theograph.graph.Problem.add_pose`), the camera whose intrinsics the
image shares with the camera's other images, and the point.  Evaluated in one batched call of
:func:`theograph.model.free_camera.project_free`.  Noise, whitening and angular residuals are those of every
pixel family (:class:`~theograph.factors.pixels.PixelFamily`).
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import Linearized, estimated_columns, require_finite, shared_distortion
from theograph.factors.pixels import PixelFamily

from theograph.errors import InputError
from theograph.model.free_camera import N_POSE, project_free
from theograph.model.parameters import INTRINSIC_INDEX, camera_size


class FreeCameraImages(PixelFamily):
    """Image observations ``uv_px`` (M, 2) of ``point`` (M names) in images of pose ``pose`` (1 or M names)
    taken by ``camera`` (1 or M names); ``sigma_px`` scalar, (M,), (M, 2) or covariances (M, 2, 2)."""

    roles = (("pose", "pose"), ("camera", "camera"), ("point", "point"))
    slot_of_role = {"pose": "d_pose", "camera": "d_camera", "point": "d_point"}

    def __init__(self, pose, camera, point, uv_px, sigma_px=0.5, *, name: str = "free images", group: str = "image",
                 robust=None, labels=None):
        self.uv = require_finite(f"{name}: uv_px", uv_px)
        if self.uv.ndim != 2 or self.uv.shape[1] != 2 or self.uv.shape[0] == 0:
            raise InputError(f"{name}: uv_px must have shape (M, 2) with M > 0, got {self.uv.shape}")
        self._pixels(name, self.uv, sigma_px, None)
        self.sigma_px = sigma_px
        self._bind(name, group, robust, labels, pose=pose, camera=camera, point=point)

    def _derived(self, problem, indices):
        pose_i, cam_i, _ = indices
        out = [shared_distortion(problem, cam_i, self.name)]
        for idx in (pose_i, cam_i):
            u, local = np.unique(idx, return_inverse=True)
            out += [u, local.reshape(-1)]
        return tuple(out)

    def predict(self, problem, jacobians: bool = True, estimated_only: bool = False):
        distortion, pose_u, pose_l, cam_u, cam_l = self.derived(problem)
        pt_i = self.indices(problem)[2]
        return project_free(problem.gather(pose_u, N_POSE), problem.gather(cam_u, camera_size(distortion)),
                            problem.gather(pt_i, 3), distortion, jacobians=jacobians, pose_index=pose_l,
                            camera_index=cam_l,
                            camera_columns=estimated_columns(problem, cam_u) if estimated_only else None)

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        indices = self.indices(problem)
        pr = self.predict(problem, jacobians=jacobians, estimated_only=True)
        raw = pr.uv - self.uv
        r = (self.W @ raw[:, :, None])[:, :, 0]
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(idx, self.W @ getattr(pr, self.slot_of_role[role]))
                                   for idx, (role, _) in zip(indices, self.roles)])

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray:
        """Residuals as angles (M, 2) arcsec: ``atan(du / fx), atan(dv / fy)``."""
        from theograph.units import arcsec_from_rad

        distortion, _, _, cam_u, cam_l = self.derived(problem)
        cam = problem.gather(cam_u, camera_size(distortion))[cam_l]
        fx = cam[:, INTRINSIC_INDEX["focal_px"]]
        fy = fx * cam[:, INTRINSIC_INDEX["aspect"]]
        return arcsec_from_rad(np.arctan(raw / np.stack([fx, fy], axis=-1)))

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": self.kind or "free-image", "pose": self.role_names(problem, "pose"),
                "camera": self.role_names(problem, "camera"), "point": self.role_names(problem, "point"),
                "uv_px": self.uv.tolist(), "labels": list(self.labels())}
