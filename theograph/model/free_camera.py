"""Free cameras: an image taken by a camera with its own 6-DoF pose (no station, no encoder readings).

A free image's pose is one parameter vector (:data:`POSE_PARAMETERS`): the projection centre
``p_world_camera`` (x, y, z in m) and the rotation vector ``(rx, ry, rz)`` (rad) of ``R_world_camera``, the
rotation from the OpenCV camera frame (x right, y down, z forward) to the world.  Several images share one
camera's intrinsics and lens model (the camera vector of :func:`~theograph.model.parameters.camera_specs`);
pixels are made by the same lens code as a theodolite-camera's (:func:`~theograph.model.instrument.camera_pixels`).

The two conventions a user meets are converted here and nowhere else (docs/conventions.md, "Free cameras"):

- OpenCV's ``rvec, tvec`` (``cv2.solvePnP``, ``cv2.projectPoints``): ``p_camera = R(rvec) p_world + tvec``,
  so ``R_world_camera = R(rvec)^T`` and ``p_world_camera = -R(rvec)^T tvec``;
- photogrammetry's omega, phi, kappa with a camera frame x right, y up, z backwards (the camera looks along
  -z): ``R_world_photo = rot_x(omega) rot_y(phi) rot_z(kappa)`` and ``R_photo_camera = diag(1, -1, -1)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError
from theograph.model import distortion as _distortion
from theograph.model.instrument import _rows, _rows_index, camera_pixels, check_in_front
from theograph.model.parameters import N_INTRINSICS, ParameterSet, ParameterSpec, _vector
from theograph.rotations import (
    apply,
    apply_transpose,
    cross,
    exp_so3,
    left_jacobian_so3,
    log_so3,
    right_jacobian_so3,
    rot_x,
    rot_y,
    rot_z,
)

POSE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("x", "m", "world x of the projection centre, p_world_camera[0]", True),
    ParameterSpec("y", "m", "world y of the projection centre", True),
    ParameterSpec("z", "m", "world z of the projection centre", True),
    ParameterSpec("rx", "rad", "rotation vector of R_world_camera (OpenCV camera frame), x component", True),
    ParameterSpec("ry", "rad", "rotation vector of R_world_camera, y component", True),
    ParameterSpec("rz", "rad", "rotation vector of R_world_camera, z component", True),
)
POSE_NAMES = tuple(p.name for p in POSE_PARAMETERS)
POSE_INDEX = {n: i for i, n in enumerate(POSE_NAMES)}
N_POSE = len(POSE_PARAMETERS)
_XYZ = slice(0, 3)
_ROT = slice(3, 6)
# photogrammetric camera frame (x right, y up, z back) -> OpenCV camera frame (x right, y down, z forward)
R_PHOTO_CAMERA = np.diag([1.0, -1.0, -1.0])


def pose_parameters(values: dict[str, float] | None = None, **states) -> ParameterSet:
    """A free image's pose :class:`ParameterSet` (all six estimated by default)."""
    return ParameterSet(POSE_PARAMETERS, _vector(POSE_PARAMETERS, POSE_INDEX, values, "pose", "pose_parameters"), dict(states))


def pose_vector(R_world_camera, p_world_camera) -> np.ndarray:
    """Pose vectors (..., 6) of rotations ``R_world_camera`` (..., 3, 3) and centres ``p_world_camera`` (..., 3) m."""
    R = np.asarray(R_world_camera, float)
    p = np.asarray(p_world_camera, float)
    if R.shape[-2:] != (3, 3) or p.shape[-1:] != (3,):
        raise InputError(f"expected rotations (..., 3, 3) and centres (..., 3), got {R.shape} and {p.shape}")
    return np.concatenate([p, log_so3(R)], axis=-1)


def pose_matrices(pose) -> tuple[np.ndarray, np.ndarray]:
    """(R_world_camera (..., 3, 3), p_world_camera (..., 3) m) of pose vectors (..., 6)."""
    pose = np.asarray(pose, float)
    if pose.shape[-1:] != (N_POSE,):
        raise InputError(f"expected pose vectors of shape (..., {N_POSE}), got {pose.shape}")
    return exp_so3(pose[..., _ROT]), pose[..., _XYZ].copy()


def pose_from_opencv(rvec, tvec) -> np.ndarray:
    """Pose vectors (..., 6) of OpenCV's extrinsics ``rvec`` (..., 3) rad and ``tvec`` (..., 3) m
    (``p_camera = R(rvec) p_world + tvec``)."""
    R_camera_world = exp_so3(np.asarray(rvec, float).reshape(np.shape(tvec)))
    R_world_camera = np.swapaxes(R_camera_world, -1, -2)
    return pose_vector(R_world_camera, -apply(R_world_camera, np.asarray(tvec, float)))


def opencv_from_pose(pose) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's ``(rvec (..., 3) rad, tvec (..., 3) m)`` of pose vectors (..., 6)."""
    R_world_camera, p_world_camera = pose_matrices(pose)
    R_camera_world = np.swapaxes(R_world_camera, -1, -2)
    return log_so3(R_camera_world), -apply(R_camera_world, p_world_camera)


def camera_rotation_from_opk(omega, phi, kappa) -> np.ndarray:
    """``R_world_camera`` (..., 3, 3) (OpenCV camera frame) of photogrammetric angles ``omega, phi, kappa``
    (...) rad: ``R_world_photo = rot_x(omega) rot_y(phi) rot_z(kappa)``, then ``R_PHOTO_CAMERA``."""
    return rot_x(omega) @ rot_y(phi) @ rot_z(kappa) @ R_PHOTO_CAMERA


def pose_from_opk(omega, phi, kappa, p_world_camera) -> np.ndarray:
    """Pose vectors (..., 6) of photogrammetric angles ``omega, phi, kappa`` (...) rad
    (:func:`camera_rotation_from_opk`) and the projection centre (..., 3) m."""
    return pose_vector(camera_rotation_from_opk(omega, phi, kappa), p_world_camera)


def world_turn_jacobian_opk(omega, phi, kappa) -> np.ndarray:
    """World-frame turn (..., 3, 3) of R_world_photo per unit change of omega, phi, kappa (columns), at those
    angles (rad): ``R(angles + d) ~ exp(G d) R(angles)``.  Singular where phi = +-pi/2."""
    Rx = rot_x(omega)
    return np.stack([np.broadcast_to(np.eye(3)[0], np.shape(omega) + (3,)), Rx[..., :, 1],
                     (Rx @ rot_y(phi))[..., :, 2]], axis=-1)


# |cos(phi)| below which omega and kappa are treated as one rotation: phi within 0.006 deg (21") of +-90 deg.
# Closer, the turn per degree of omega or kappa has no stable direction: a prior of theirs at phi = 89.9999 deg
# made the images' rotations inseparable, one 3 deg off at 89.999 deg kept the solve from converging (at
# 89.99 deg it converged in 3 iterations).
GIMBAL_COS = 1e-4


def gimbal_lock(phi) -> np.ndarray:
    """Where omega, phi, kappa are at or next to their gimbal lock, phi = +-90 deg (bool, shape of ``phi``,
    rad; :data:`GIMBAL_COS`): only omega + kappa (or omega - kappa) is defined there, and
    :func:`world_turn_jacobian_opk` is singular or nearly so."""
    return np.abs(np.cos(np.asarray(phi, float))) < GIMBAL_COS


def opk_jacobian_rotation_vector(w) -> np.ndarray:
    """Derivatives (..., 3, 3) of ``(omega, phi, kappa)`` (rows) w.r.t. a pose's rotation vector ``w`` (..., 3)
    rad (columns), for any vector of the rotation (also one longer than a half turn, as additive updates can
    leave it): the covariance of the angles is ``B cov_w B^T``.  Singular where phi = +-pi/2."""
    w = np.asarray(w, float)
    omega, phi, kappa, _ = opk_from_pose(np.concatenate([np.zeros(w.shape), w], axis=-1))
    return np.linalg.solve(world_turn_jacobian_opk(omega, phi, kappa), left_jacobian_so3(w))


def canonical_rotation_vector(w) -> tuple[np.ndarray, np.ndarray]:
    """The rotation vector (..., 3) rad of the same rotation as ``w`` (..., 3) with length at most pi, and its
    derivatives (..., 3, 3) w.r.t. ``w`` (a covariance of ``w`` becomes ``D cov_w D^T``)."""
    from theograph.units import wrap_pi

    w = np.asarray(w, float)
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    c = w * np.where(theta > np.pi, wrap_pi(theta) / np.where(theta > 0, theta, 1.0), 1.0)
    # one world-frame turn of both: Jl(c) dc = Jl(w) dw
    return c, np.linalg.solve(left_jacobian_so3(c), left_jacobian_so3(w))


def opk_from_pose(pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(omega, phi, kappa)`` (...) rad and ``p_world_camera`` (..., 3) m of pose vectors (..., 6); phi in
    [-pi/2, pi/2] (at phi = +-pi/2 omega and kappa are one rotation: kappa is returned 0)."""
    R_world_camera, p = pose_matrices(pose)
    R = R_world_camera @ R_PHOTO_CAMERA
    phi = np.arcsin(np.clip(R[..., 0, 2], -1.0, 1.0))
    gimbal = np.abs(np.cos(phi)) < 1e-12
    omega = np.where(gimbal, np.arctan2(R[..., 2, 1], R[..., 1, 1]), np.arctan2(-R[..., 1, 2], R[..., 2, 2]))
    kappa = np.where(gimbal, 0.0, np.arctan2(-R[..., 0, 1], R[..., 0, 0]))
    return omega, phi, kappa, p


@dataclass
class FreeProjection:
    """Pixels and Jacobians of :func:`project_free`: ``uv`` (N, 2) px, ``depth`` (N,) m along the camera z
    axis, ``d_pose`` (N, 2, 6), ``d_camera`` (N, 2, K), ``d_point`` (N, 2, 3) (None without Jacobians)."""

    uv: np.ndarray
    depth: np.ndarray
    d_pose: np.ndarray | None = None
    d_camera: np.ndarray | None = None
    d_point: np.ndarray | None = None


def project_free(pose, camera, p_world, distortion: str = "brown", jacobians: bool = True, check_depth: bool = True,
                 pose_index=None, camera_index=None, camera_columns=None) -> FreeProjection:
    """Pixels of world points ``p_world`` (N, 3) m in images of poses ``pose`` (N, 6) (or (P, 6) with
    ``pose_index`` (N,)) by cameras ``camera`` (N, K) (or (C, K) with ``camera_index`` (N,)).

    ``camera_columns`` (K,) bool: the camera parameters whose derivatives are wanted (None: all).  The
    rotation columns of ``d_pose`` are derivatives w.r.t. the rotation vector itself (additive updates),
    through SO(3)'s right Jacobian.  Raises GeometryError for points behind a camera (``check_depth``).
    """
    p_world = np.asarray(p_world, float)
    if p_world.ndim != 2 or p_world.shape[1] != 3:
        raise InputError(f"p_world must have shape (N, 3), got {p_world.shape}")
    n = p_world.shape[0]
    model = _distortion.get(distortion)
    k = N_INTRINSICS + model.size
    pose, pose_index = _rows_index(pose, pose_index, n, N_POSE, "pose")
    camera, camera_index = _rows_index(camera, camera_index, n, k, "camera")
    ccols = np.ones(k, bool) if camera_columns is None else np.asarray(camera_columns, bool)
    R_u = exp_so3(pose[:, _ROT])
    R_wc = _rows(R_u, pose_index)
    p_c = apply_transpose(R_wc, p_world - _rows(pose[:, _XYZ], pose_index))
    check_in_front(p_c[:, 2], check_depth)
    lens = camera_pixels(p_c, _rows(camera, camera_index), model, ccols, jacobians)
    if not jacobians:
        return FreeProjection(lens.uv, p_c[:, 2])
    d_point = lens.d_pc @ np.swapaxes(R_wc, 1, 2)  # p_c = R_wc^T (p - c)
    d_pose = np.empty((n, 2, N_POSE))
    d_pose[:, :, _XYZ] = -d_point
    # R exp(Jr dw): p_c -> p_c - [Jr dw]x p_c = p_c + [p_c]x Jr dw; row by row g^T [p]x = (g x p)^T
    d_pose[:, :, _ROT] = cross(lens.d_pc, p_c[:, None, :]) @ _rows(right_jacobian_so3(pose[:, _ROT]), pose_index)
    return FreeProjection(lens.uv, p_c[:, 2], d_pose, lens.d_camera, d_point)
