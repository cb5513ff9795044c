"""Conversions between document 002's parameters and theograph's station/camera model.

Document 002 (T-type photoelectric theodolite, two poles; :mod:`theograph.documents.doc002.baseline`),
functions ``doc002_*``.  The baseline's reading of eq (5) (``model="rigid"``, docs/method-002.md section 2)::

    p_T1 = rot_z(-(e + h)) rot_y(a + g) (X_W - station),   p_C = R_C_T1 (p_T1 - t),
    R_C_T1 = rot_x(-roll) rot_y(c_x) rot_z(-c_y),          u = u0 - f_x z_C / x_C,  v = v0 - f_y y_C / x_C

is theograph's model exactly, with

- world: W (X north, Y up, Z east) -> ENU by ``p_enu = R_ENU_DOC002 @ p_w`` (the same cyclic permutation
  as document 000's); the document's azimuth (clockwise from north) is the ENU azimuth, so
  ``orientation = g`` and ``index_error = h``, readings unchanged (``a_read = a``, ``e_read = e``; face
  right is e in (90, 270) deg in both);
- telescope frame = T1 re-labelled, ``p_telescope = M_TELESCOPE_T1 @ p_T1`` (x = Z_T1 right, y = -Y_T1
  down, z = X_T1 the sight axis); the document's sight axis (照准轴) is theograph's line of sight with zero
  telescope collimation;
- camera: the OpenCV camera frame is C re-labelled the same way (x = Z_C, y = -Y_C, z = X_C), so
  ``R_telescope_camera = M R_C_T1^T M^T = rot_x(c_y) rot_y(c_x) rot_z(roll)`` (mount rotation vector =
  its log, ~ (c_y, c_x, roll)) and the projection centre ``[ecc_x, ecc_y, ecc_z] = M t = (t_z, -t_y, t_x)``;
- pixels: the document's raster is mirrored left-right relative to OpenCV's (docs/method-002.md section 7):
  ``u_opencv = 2 u0 - u_doc``, ``v_opencv = v_doc`` ("mirrored", the default).  The other reading,
  ``raster="unmirrored"``, takes the document's pixels as OpenCV pixels; then g, c_x, roll and t_z change
  sign (orientation = -g, ...): the document's eqs (7)-(13), which are local to a pole, hold for OpenCV
  pixels, while its eq (5) holds for the mirror-image site (east and azimuths negated).  Which reading the
  real instrument followed cannot be decided from the text.
"""

from __future__ import annotations

import numpy as np

from theograph.documents.doc002.baseline import N_PARAMS as _DOC002_N_PARAMS
from theograph.documents.doc002.baseline import PARAM_NAMES as _DOC002_PARAM_NAMES
from theograph.documents.doc002.baseline import Doc002Camera, Doc002Params
from theograph.documents.doc002.baseline import rotation_c_t1 as _doc002_rotation_c_t1
from theograph.errors import InputError
from theograph.model.parameters import THEODOLITE_CAMERA_INDEX as STATION_INDEX
from theograph.model.parameters import THEODOLITE_CAMERA_NAMES as STATION_NAMES
from theograph.model.parameters import (
    ParameterSet,
    camera_parameters,
    parameter_values,
)
from theograph.model.parameters import theodolite_camera_parameters as station_parameters
from theograph.rotations import exp_so3, log_so3, rot_y

#: The document's parameter names, (g, h, c_x, c_y, roll, t_x, t_y, t_z).
DOC002_PARAM_NAMES = _DOC002_PARAM_NAMES
#: ``p_enu = R_ENU_DOC002 @ p_w``: X_W (north) -> ENU y, Y_W (up) -> ENU z, Z_W (east) -> ENU x.
R_ENU_DOC002 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: ``p_telescope = M_TELESCOPE_T1 @ p_T1`` and ``p_opencv_camera = M_TELESCOPE_T1 @ p_C`` (a proper rotation).
M_TELESCOPE_T1 = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
DOC002_RASTERS = ("mirrored", "unmirrored")
DOC002_COLLIMATION = ("mount", "telescope")
#: The station parameters the document's eight parameters map to (free by default in :func:`doc002_to_parameters`).
DOC002_MODEL_PARAMETERS = ("orientation", "index_error", "mount_pitch", "mount_yaw", "mount_roll",
                           "ecc_x", "ecc_y", "ecc_z")
# Station parameters with no counterpart in the document's model (collimation has one: it folds into c_x).
_NOT_IN_DOC002 = ("tilt_x", "tilt_y", "trunnion_tilt", "scale_a", "ecc_a_cos", "ecc_a_sin", "scale_e",
                  "ecc_e_cos", "ecc_e_sin")
# Parameters whose sign flips between the two raster readings (the mirror symmetry east -> west).
_DOC002_MIRROR_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0, -1.0])


def _doc002_check(name, value, allowed):
    if value not in allowed:
        raise InputError(f"{name} must be one of {allowed}, got {value!r}")


def doc002_points_to_world(points_w) -> np.ndarray:
    """Points (..., 3) in the document's W (X north, Y up, Z east) [m] -> theograph's ENU world [m]."""
    return np.asarray(points_w, float) @ R_ENU_DOC002.T


def doc002_points_from_world(p_world) -> np.ndarray:
    """ENU world points (..., 3) [m] -> the document's W (..., 3) [m]."""
    return np.asarray(p_world, float) @ R_ENU_DOC002


def doc002_pixels_to_opencv(uv, camera: Doc002Camera, raster: str = "mirrored") -> np.ndarray:
    """The document's pixels (N, 2) -> OpenCV pixels (N, 2) [px]: ``(2 u0 - u, v)`` for the mirrored raster,
    unchanged for the unmirrored one.  An involution: the same call converts back."""
    _doc002_check("raster", raster, DOC002_RASTERS)
    uv = np.array(uv, float)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise InputError(f"pixels must have shape (N, 2), got {uv.shape}")
    if raster == "mirrored":
        uv[:, 0] = 2.0 * camera.u0 - uv[:, 0]
    return uv


doc002_pixels_from_opencv = doc002_pixels_to_opencv


def doc002_camera_to_parameters(camera: Doc002Camera, *, free=()) -> ParameterSet:
    """Camera ParameterSet (OpenCV convention) of the document's K: focal_px = f_x, aspect = f_y / f_x,
    principal point (u0, v0) (mirroring about u0 leaves it in place), no distortion.  All fixed (the document
    holds K) unless named in ``free``."""
    cam = camera_parameters({"focal_px": camera.f_x, "aspect": camera.f_y / camera.f_x, "cx_px": camera.u0,
                             "cy_px": camera.v0}, distortion="brown")
    return cam.fix(*cam.names).free(*free)


def doc002_telescope_from_camera(c_x: float, c_y: float, roll: float) -> np.ndarray:
    """``R_telescope_camera`` (3, 3) of the document's collimation and roll [rad]:
    ``M R_C_T1^T M^T = rot_x(c_y) rot_y(c_x) rot_z(roll)``."""
    return M_TELESCOPE_T1 @ _doc002_rotation_c_t1(c_x, c_y, roll).T @ M_TELESCOPE_T1.T


def doc002_angles_from_telescope_camera(R_telescope_camera) -> tuple[float, float, float]:
    """Inverse of :func:`doc002_telescope_from_camera`: (c_x, c_y, roll) [rad] of a (3, 3) rotation.

    From ``R_C_T1 = M^T R^T M``: its first row is the optical axis in T1,
    (cos c_x cos c_y, cos c_x sin c_y, sin c_x); its last column gives the roll."""
    R = M_TELESCOPE_T1.T @ np.asarray(R_telescope_camera, float).T @ M_TELESCOPE_T1
    c_x = float(np.arcsin(np.clip(R[0, 2], -1.0, 1.0)))
    c_y = float(np.arctan2(R[0, 1], R[0, 0]))
    roll = float(np.arctan2(R[1, 2], R[2, 2]))
    return c_x, c_y, roll


def doc002_to_parameters(params, *, station_w=(0.0, 0.0, 0.0), raster: str = "mirrored",
                         collimation: str = "mount", station_free=None) -> ParameterSet:
    """The document's (g, h, c_x, c_y, roll [rad], t_x, t_y, t_z [m]) -> a theodolite-camera ParameterSet (21: station and mount).

    station_w (3,): rotation centre in W [m] (-> x, y, z in ENU).  ``raster``: see the section comment.
    ``collimation``: 'mount' (default) puts c_x into the camera mount (the document's reading: c_x is the
    camera's deviation from the theodolite's sight axis, and telescope sightings do not see it); 'telescope'
    puts it into theograph's ``collimation`` of the line of sight (an instrument whose crosshair shares the
    camera's optics) and turns the mount and eccentricity back by it, so that the images are identical
    (``R_world_telescope(c) = R_world_telescope(0) rot_y(c)``).  States: the parameters of
    :data:`DOC002_MODEL_PARAMETERS` free (plus collimation for 'telescope'), all others fixed, unless
    ``station_free`` names them."""
    _doc002_check("raster", raster, DOC002_RASTERS)
    _doc002_check("collimation", collimation, DOC002_COLLIMATION)
    p = params.as_vector() if isinstance(params, Doc002Params) else Doc002Params.from_vector(params).as_vector()
    if raster == "unmirrored":
        p = p * _DOC002_MIRROR_SIGNS
    g, h, c_x, c_y, roll = p[:5]
    R_tc = doc002_telescope_from_camera(c_x, c_y, roll)
    ecc = M_TELESCOPE_T1 @ p[5:8]
    coll = 0.0
    if collimation == "telescope":
        coll = c_x
        R_tc = rot_y(-c_x) @ R_tc
        ecc = rot_y(-c_x) @ ecc
    mount = log_so3(R_tc)
    pos = R_ENU_DOC002 @ np.asarray(station_w, float).reshape(3)
    st = station_parameters({"x": pos[0], "y": pos[1], "z": pos[2], "orientation": g, "index_error": h,
                             "collimation": coll, "mount_pitch": mount[0], "mount_yaw": mount[1],
                             "mount_roll": mount[2], "ecc_x": ecc[0], "ecc_y": ecc[1], "ecc_z": ecc[2]})
    free = station_free if station_free is not None else (
        DOC002_MODEL_PARAMETERS + (("collimation",) if collimation == "telescope" else ()))
    return st.fix(*st.names).free(*free)


def doc002_from_parameters(station, *, raster: str = "mirrored",
                           approximate: bool = False) -> tuple[Doc002Params, np.ndarray]:
    """A station (ParameterSet or (21,) values) -> (:class:`Doc002Params`, station_w (3,) in W [m]).

    The telescope collimation folds exactly into c_x (with the mount and eccentricity turned by it, the
    inverse of ``collimation='telescope'``).  Axis tilts and encoder errors have no counterpart: raises
    InputError naming the non-zero ones, unless ``approximate`` (then they are dropped)."""
    _doc002_check("raster", raster, DOC002_RASTERS)
    s = parameter_values(station, STATION_NAMES, "station")
    lost = [n for n in _NOT_IN_DOC002 if s[STATION_INDEX[n]] != 0.0]
    if lost and not approximate:
        raise InputError("document 002's model has no counterpart for the non-zero parameters "
                         f"{', '.join(lost)} (pass approximate=True to drop them)")
    idx = lambda *names: [STATION_INDEX[n] for n in names]  # noqa: E731
    coll = s[STATION_INDEX["collimation"]]
    R_tc = rot_y(coll) @ exp_so3(s[idx("mount_pitch", "mount_yaw", "mount_roll")])
    ecc = rot_y(coll) @ s[idx("ecc_x", "ecc_y", "ecc_z")]
    c_x, c_y, roll = doc002_angles_from_telescope_camera(R_tc)
    t = M_TELESCOPE_T1.T @ ecc
    p = np.array([s[STATION_INDEX["orientation"]], s[STATION_INDEX["index_error"]], c_x, c_y, roll, *t])
    if raster == "unmirrored":
        p = p * _DOC002_MIRROR_SIGNS
    return Doc002Params.from_vector(p), R_ENU_DOC002.T @ s[idx("x", "y", "z")]


def doc002_jacobian(station, labels, *, raster: str = "mirrored", step: float = 1e-7) -> np.ndarray:
    """d(document parameters)/d(station parameters ``labels``): (8, n), by central differences; rows in
    DOC002_PARAM_NAMES order [rad, m], columns per unit of the station parameter."""
    s0 = parameter_values(station, STATION_NAMES, "station").copy()
    J = np.zeros((_DOC002_N_PARAMS, len(labels)))
    for j, lab in enumerate(labels):
        if lab not in STATION_INDEX:
            raise InputError(f"unknown station parameter {lab!r}; known: {', '.join(STATION_NAMES)}")
        i = STATION_INDEX[lab]
        hstep = step * max(1.0, abs(s0[i]))
        out = []
        for sign in (1.0, -1.0):
            v = s0.copy()
            v[i] += sign * hstep
            out.append(doc002_from_parameters(v, raster=raster, approximate=True)[0].as_vector())
        J[:, j] = (out[0] - out[1]) / (2.0 * hstep)
    return J


def doc002_covariance_from_parameters(station, labels, cov, *, raster: str = "mirrored") -> np.ndarray:
    """Covariance (8, 8) of the document's parameters (DOC002_PARAM_NAMES order, rad and m) from a
    covariance ``cov`` (n, n) of the station parameters ``labels``."""
    cov = np.asarray(cov, float)
    if cov.shape != (len(labels), len(labels)):
        raise InputError(f"covariance must be ({len(labels)}, {len(labels)}) for labels {list(labels)}, "
                         f"got {cov.shape}")
    J = doc002_jacobian(station, labels, raster=raster)
    return J @ cov @ J.T
