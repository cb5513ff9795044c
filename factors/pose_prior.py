"""Free images' given exterior orientations as priors (GNSS/INS, an earlier adjustment): the projection
centres, and the rotations as omega, phi, kappa, each image with its sigmas.

Two families, as the two quantities have their own units: :class:`PoseCentrePriors` (m) and
:class:`PoseRotationPriors` (rad), one observation of three components per image.

The rotation's residual is the turn from the given rotation to the estimated one, not a difference of
rotation vectors: the pose's rotation vector is kept at most a half turn long, so near a half turn two
vectors of nearly the same rotation differ by nearly a full turn, and a nadir image is there (omega, phi,
kappa near 0: R_world_camera turns the photo frame's z up into the camera's z forward, a half turn about x).
The turn ``theta = Log(R R_given^T)`` (world frame, rad) is expressed in omega, phi, kappa at the given
angles, ``d = B theta`` with ``B`` the inverse of their turn axes
(:func:`~theograph.model.free_camera.world_turn_jacobian_opk`), so that each angle's sigma applies to its
own component.
"""

from __future__ import annotations

import numpy as np
from theograph.factors._resolve import resolve
from theograph.factors.base import FactorFamily, Linearized, whitening_from_sigma

from theograph.errors import InputError
from theograph.model.free_camera import (
    N_POSE,
    POSE_INDEX,
    camera_rotation_from_opk,
    gimbal_lock,
    world_turn_jacobian_opk,
)
from theograph.rotations import exp_so3, left_jacobian_so3, log_so3
from theograph.units import deg_from_rad

_XYZ = slice(POSE_INDEX["x"], POSE_INDEX["z"] + 1)
_ROT = slice(POSE_INDEX["rx"], POSE_INDEX["rz"] + 1)


class _PosePriors(FactorFamily):
    """What the two families share: ``images`` (M names of pose variables), values (M, 3), sigmas (M, 3),
    labels (M; default the image names)."""

    group = "priors"
    is_prior = True

    def __init__(self, images, values, sigma, name: str, labels=None):
        self.images = [str(i) for i in images]
        m = len(self.images)
        if m == 0:
            raise InputError(f"{name}: no image given")
        self.given = np.asarray(values, float).reshape(m, 3)
        if not np.all(np.isfinite(self.given)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(self.given), axis=1))[0])
            raise InputError(f"{name}: the given values of {self.images[bad]} must be finite, got {self.given[bad].tolist()}")
        self.sigma = np.broadcast_to(np.asarray(sigma, float), (m, 3)).copy()
        self.W = whitening_from_sigma(self.sigma, m, 3)
        self.name = name
        self._labels = list(labels) if labels is not None else list(self.images)
        self._idx = None

    def __len__(self):
        return len(self.images)

    @property
    def dim(self):
        return 3

    def labels(self):
        return list(self._labels)

    def whitening(self, problem) -> np.ndarray:
        return self.W

    def _poses(self, problem) -> tuple[np.ndarray, np.ndarray]:
        """The pose variables' indices (M,) and values (M, 6)."""
        if self._idx is None or self._idx[0] is not problem:
            self._idx = (problem, resolve(problem, self.images, "pose", len(self), self.name))
        idx = self._idx[1]
        return idx, problem.gather(idx, N_POSE)

    def _linearized(self, idx, raw, J_raw, jacobians: bool) -> Linearized:
        r = raw / self.sigma
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(idx, J_raw / self.sigma[:, :, None])])

    def _record(self, key: str) -> dict:
        return {"name": self.name, "kind": "pose-prior", "image": list(self.images), key: self.given.tolist(),
                "sigma": self.sigma.tolist(), "labels": self.labels()}


class PoseCentrePriors(_PosePriors):
    """Given projection centres ``p_world`` (M, 3) m (local frame) of the poses ``images`` with sigmas
    ``sigma_m`` (scalar, (3,) or (M, 3)); residual: estimated minus given (m)."""

    unit = "m"

    def __init__(self, images, p_world, sigma_m, *, name: str = "pose priors: centres", labels=None):
        super().__init__(images, p_world, sigma_m, name, labels)

    @property
    def components(self) -> tuple[str, ...]:
        return ("x", "y", "z")

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        idx, pose = self._poses(problem)
        J = np.zeros((len(self), 3, N_POSE))
        J[:, :, _XYZ] = np.eye(3)
        return self._linearized(idx, pose[:, _XYZ] - self.given, J, jacobians)

    def observation_record(self, problem) -> dict:
        return self._record("xyz_m")


class PoseRotationPriors(_PosePriors):
    """Given rotations ``opk_rad`` (M, 3) (omega, phi, kappa of R_world_photo) of the poses ``images`` with
    sigmas ``sigma_rad`` (scalar, (3,) or (M, 3)); residual: the turn from the given rotation to the
    estimated one in omega, phi, kappa at the given angles (rad).  A given phi at +-90 deg (gimbal lock:
    only omega + kappa or omega - kappa is defined there) is refused."""

    unit = "rad"

    def __init__(self, images, opk_rad, sigma_rad, *, name: str = "pose priors: rotations", labels=None):
        super().__init__(images, opk_rad, sigma_rad, name, labels)
        locked = np.flatnonzero(gimbal_lock(self.given[:, 1]))
        if locked.size:
            i = int(locked[0])
            raise InputError(f"{name}: {self._labels[i]}: phi = {float(deg_from_rad(self.given[i, 1])):.6g} deg is at "
                             "the gimbal lock of omega, phi, kappa (within 0.006 deg of +-90 deg: only omega + kappa "
                             "or omega - kappa is defined there), so their sigmas cannot be applied; give that "
                             "rotation no prior")
        omega, phi, kappa = self.given.T
        self.R_given = camera_rotation_from_opk(omega, phi, kappa)  # R_world_camera
        self.B = np.linalg.inv(world_turn_jacobian_opk(omega, phi, kappa))  # world turn -> omega, phi, kappa

    @property
    def components(self) -> tuple[str, ...]:
        return ("omega", "phi", "kappa")

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        idx, pose = self._poses(problem)
        w = pose[:, _ROT]
        theta = log_so3(exp_so3(w) @ np.swapaxes(self.R_given, 1, 2))  # the world-frame turn from the given
        raw = np.einsum("mij,mj->mi", self.B, theta)
        J = None
        if jacobians:
            # exp(w + dw) R_given^T ~ exp(Jl(w) dw) exp(theta): d theta = Jl(theta)^-1 Jl(w) dw
            J = np.zeros((len(self), 3, N_POSE))
            J[:, :, _ROT] = self.B @ np.linalg.solve(left_jacobian_so3(theta), left_jacobian_so3(w))
        return self._linearized(idx, raw, J, jacobians)

    def observation_record(self, problem) -> dict:
        return self._record("omega_phi_kappa_rad")
