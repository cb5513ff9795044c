"""Images of directions (points at infinity, e.g. a collimator star) through the theodolite-camera chain.

A star from a collimator is a direction ``d`` (world frame), not a point: its image does not depend on where
the camera is, only on how it is turned.  With ``R_world_camera`` from the usual chain
(docs/conventions.md)

    p_camera ∝ R_world_camera^T d        (no translation, no eccentricity)

and the pixel follows from OpenCV's pinhole and distortion, which only use the ratios x/z, y/z.  Because the
pinhole is scale-invariant, :func:`project_direction` evaluates :func:`theograph.model.instrument.project`
with the rotation centre and the mount's eccentricity set to zero and the "point" at ``d`` itself: then
``q = R_world_telescope^T d`` exactly, and every angular Jacobian is the one of the direction.  The Jacobian
columns of the station's position (x, y, z) and of the mount's eccentricity (ecc_x, ecc_y, ecc_z) are
exactly zero for a point at infinity and are set so.  (A far point ``p_station + 1e9 d`` would lose about nine digits in
``p_world - p_station``; nothing of that kind happens here.)
"""

from __future__ import annotations

import numpy as np

from theograph.errors import GeometryError, InputError
from theograph.model.instrument import Projection, project
from theograph.model.parameters import MOUNT_INDEX, N_STATION, STATION_INDEX

# Station and mount parameters a direction's image cannot depend on.
TRANSLATION_PARAMETERS = ("x", "y", "z", "ecc_x", "ecc_y", "ecc_z")
_STATION_TRANSLATION = [STATION_INDEX[n] for n in ("x", "y", "z")]
_MOUNT_TRANSLATION = [MOUNT_INDEX[n] for n in ("ecc_x", "ecc_y", "ecc_z")]


def _directions(d_world, n: int) -> np.ndarray:
    d = np.asarray(d_world, dtype=float)
    if d.shape == (3,):
        d = np.broadcast_to(d, (n, 3))
    if d.shape != (n, 3):
        raise InputError(f"directions must have shape ({n}, 3) or (3,), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise InputError("directions must be finite")
    norm = np.linalg.norm(d, axis=-1)
    if np.any(norm < 1e-12):
        bad = int(np.flatnonzero(norm < 1e-12)[0])
        raise InputError(f"direction {bad} has zero length: {d[bad].tolist()!r}")
    return np.array(d)


def project_direction(station, mount, camera, a_read, e_read, d_world, distortion: str = "brown",
                      jacobians: bool = True, check_depth: bool = True) -> Projection:
    """Pixel coordinates of the directions ``d_world`` imaged at encoder readings (a_read, e_read).

    station (N, 15), mount (N, 6), camera (N, K): parameter vectors (theograph.model.parameters order); a_read,
    e_read (N,) raw readings (rad), face right included; d_world (N, 3) or (3,): directions towards the stars
    in the world frame (any non-zero length; the image depends on the direction only).

    Returns a :class:`~theograph.model.instrument.Projection`: ``uv`` (N, 2) px, ``depth`` (N,) the camera-z
    component of ``R_camera_world d`` (positive in front; ``|d| cos`` of the angle off the optical axis),
    ``d_station`` (N, 2, 15) with zero columns for x, y, z, ``d_mount`` (N, 2, 6) with zero columns for
    ecc_*, ``d_camera`` (N, 2, K), ``d_point`` (N, 2, 3) the Jacobian w.r.t. ``d_world``, ``d_read``
    (N, 2, 2) w.r.t. the raw readings (A, E).  Raises :class:`GeometryError` if a star lies behind the camera
    (when ``check_depth``).
    """
    station = np.asarray(station, dtype=float)
    if station.ndim != 2 or station.shape[1] != N_STATION:
        raise InputError(f"station parameters must have shape (N, {N_STATION}), got {station.shape}")
    n = station.shape[0]
    d = _directions(d_world, n)
    centred = station.copy()
    centred[:, _STATION_TRANSLATION] = 0.0
    mount_c = np.array(mount, dtype=float)
    if mount_c.ndim == 2 and mount_c.shape[1] > max(_MOUNT_TRANSLATION):
        mount_c[:, _MOUNT_TRANSLATION] = 0.0
    pr = project(centred, mount_c, camera, a_read, e_read, d, distortion, jacobians=jacobians, check_depth=False)
    if check_depth and np.any(pr.depth <= 0.0):
        bad = np.flatnonzero(pr.depth <= 0.0)
        raise GeometryError(f"{bad.size} star direction(s) behind the camera (more than 90 deg off the optical "
                            f"axis), first at observation index {int(bad[0])} "
                            f"(camera-z component {float(pr.depth[bad[0]]):.6g})")
    if jacobians:
        pr.d_station[:, :, _STATION_TRANSLATION] = 0.0
        pr.d_mount[:, :, _MOUNT_TRANSLATION] = 0.0
    return pr


def off_axis_angle(station, a_read, e_read, d_world) -> np.ndarray:
    """Angle (N,) rad between the telescope's line of sight and each direction (the 'field angle' of a star
    for a camera mounted without rotation); for choosing turntable plans."""
    from theograph.model.instrument import world_from_telescope

    station = np.asarray(station, dtype=float)
    d = _directions(d_world, station.shape[0])
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    los = world_from_telescope(station, a_read, e_read)[:, :, 2]
    return np.arccos(np.clip(np.sum(los * d, axis=-1), -1.0, 1.0))
