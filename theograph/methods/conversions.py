"""Conversions between the reference documents' parameters and theograph's station/camera model.

Document 000 (quasi-concentric theodolite-camera, :mod:`theograph.methods.quasi_concentric`), functions
``doc000_*``.  The document's model (eq 15, 24)::

    X_c = R_I R_rho(rho) R_e(beta) R_a(gamma) R_e(E) R_a(A) R_a(alpha) (X_W - O_C),   x = c + f d,
    d (1 - k |d|^2) = (X_c/Z_c, Y_c/Z_c)

is theograph's model (docs/conventions.md) exactly, with

- world: the document's W (X forward/horizontal, **Y up**, Z right-handed = to the right when facing +X) is
  identified with ENU by ``p_enu = R_ENU_DOC000 @ p_w`` with **X_W = north, Y_W = up, Z_W = east**.  The
  document's azimuth rotation R_a (clockwise seen from above, from +X_W towards +Z_W) is then the ENU azimuth
  from north, so ``orientation = alpha`` with no offset;
- encoder readings unchanged: ``a_read = A``, ``e_read = E`` (both documents' A is clockwise seen from above
  and E positive upwards; ``test_readings_have_the_same_sign``);
- station position = ``R_ENU_DOC000 @ O_C``, eccentricity zero (the document's optical centre does not move
  with the turntable: that is its quasi-concentric assumption);
- mount: ``R_camera_telescope = R_I R_rho R_e(beta) R_a(gamma) R_I^T``, i.e. the mount rotation vector is
  ``log_so3(R_telescope_camera)``; every other station parameter is zero;
- camera: ``focal_px = f``, ``aspect = 1``, principal point as given, distortion ``"image_radial"`` with
  ``k1 = k``.

Another document's functions may live here under their own prefix (``doc002_*``).
"""

from __future__ import annotations

import numpy as np

from theograph.errors import InputError
from theograph.methods.quasi_concentric import (
    R_I,
    Doc000Params,
    angles_from_rotation_c0_g0,
    rot_a,
    rot_e,
    rot_rho,
)
from theograph.methods.two_pole import N_PARAMS as _DOC002_N_PARAMS
from theograph.methods.two_pole import PARAM_NAMES as _DOC002_PARAM_NAMES
from theograph.methods.two_pole import (
    Doc002Camera,
    Doc002Params,
)
from theograph.methods.two_pole import rotation_c_t1 as _doc002_rotation_c_t1
from theograph.model.parameters import THEODOLITE_CAMERA_INDEX as STATION_INDEX
from theograph.model.parameters import THEODOLITE_CAMERA_NAMES as STATION_NAMES
from theograph.model.parameters import (
    ParameterSet,
    camera_index,
    camera_parameters,
    camera_specs,
    distortion_of,
)
from theograph.model.parameters import theodolite_camera_parameters as station_parameters
from theograph.rotations import exp_so3, log_so3, rot_x, rot_y

#: ``p_enu = R_ENU_DOC000 @ p_doc000``: X_W -> north (ENU y), Y_W -> up (ENU z), Z_W -> east (ENU x).
#: A proper rotation (a cyclic permutation of the axes).
R_ENU_DOC000 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

#: The document's parameters, in :data:`theograph.methods.quasi_concentric.PARAM_NAMES` order, and the
#: theograph parameters they map to (station parameters unprefixed, camera parameters prefixed "camera.").
DOC000_MODEL_PARAMETERS = ("x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll",
                           "camera.focal_px", "camera.k1")

# Station parameters the document's model has no counterpart for.  index_error and collimation are not
# among them: both are rotations of the camera about telescope axes and fold exactly into the mount.
_NOT_IN_DOC000 = ("tilt_x", "tilt_y", "trunnion_tilt", "scale_a", "ecc_a_cos", "ecc_a_sin", "scale_e",
                  "ecc_e_cos", "ecc_e_sin", "ecc_x", "ecc_y", "ecc_z")


# ----- frames ---------------------------------------------------------------------------------------------

def doc000_points_to_world(points_doc) -> np.ndarray:
    """Points (..., 3) in the document's W [m] -> theograph's ENU world (..., 3) [m]."""
    return np.asarray(points_doc, float) @ R_ENU_DOC000.T


def doc000_points_from_world(p_world) -> np.ndarray:
    """Points (..., 3) in the ENU world [m] -> the document's W (..., 3) [m]."""
    return np.asarray(p_world, float) @ R_ENU_DOC000


def doc000_covariance_to_world(cov_doc) -> np.ndarray:
    """Point covariances (..., 3, 3) [m^2] in W -> ENU world."""
    return R_ENU_DOC000 @ np.asarray(cov_doc, float) @ R_ENU_DOC000.T


def doc000_covariance_from_world(cov_world) -> np.ndarray:
    """Point covariances (..., 3, 3) [m^2] in the ENU world -> W."""
    return R_ENU_DOC000.T @ np.asarray(cov_world, float) @ R_ENU_DOC000


def doc000_readings_to_model(enc_az, enc_el):
    """The document's turntable readings (A, E) [rad] -> theograph's raw readings (a_read, e_read) [rad].

    The identity (same sign, same zero), written out so that callers say what they mean."""
    return np.asarray(enc_az, float).copy(), np.asarray(enc_el, float).copy()


def doc000_readings_from_model(a_read, e_read):
    """Inverse of :func:`doc000_readings_to_model` (the identity)."""
    return np.asarray(a_read, float).copy(), np.asarray(e_read, float).copy()


# ----- rotations --------------------------------------------------------------------------------------

def doc000_telescope_from_camera(beta: float, gamma: float, rho: float) -> np.ndarray:
    """``R_telescope_camera`` (3, 3) of the document's mount angles [rad]: the transpose of
    ``R_I R_rho(rho) R_e(beta) R_a(gamma) R_I^T``."""
    return (R_I @ rot_rho(rho) @ rot_e(beta) @ rot_a(gamma) @ R_I.T).T


def doc000_mount_from_telescope_camera(R_telescope_camera) -> tuple[float, float, float]:
    """Inverse of :func:`doc000_telescope_from_camera`: (beta, gamma, rho) [rad] of a (3, 3) rotation.

    ``R_c0_g0 = R_telescope_camera^T R_I`` is the document's R_{G0C0}, decomposed as in eq (17)."""
    R = np.asarray(R_telescope_camera, float)
    return angles_from_rotation_c0_g0(R.T @ R_I)


# ----- parameters -------------------------------------------------------------------------------------

def doc000_to_parameters(params: Doc000Params, principal_point, *, station_free=None,
                         camera_free=None) -> tuple[ParameterSet, ParameterSet]:
    """The document's parameters -> (theodolite-camera ParameterSet (21: station and mount), camera ParameterSet, distortion
    ``"image_radial"``).

    params: :class:`Doc000Params` (f [px], k, alpha, beta, gamma, rho [rad], O_C (3,) [m] in W);
    principal_point (2,) [px].  States: by default the parameters the document estimates are free (station
    x, y, z, orientation, mount_pitch/yaw/roll; camera focal_px, k1) and everything else is fixed; give
    ``station_free`` / ``camera_free`` (names) to choose otherwise."""
    if not isinstance(params, Doc000Params):
        params = Doc000Params.from_vector(params)
    pp = np.asarray(principal_point, float).reshape(-1)
    if pp.shape != (2,):
        raise InputError(f"principal_point must have 2 components, got shape {pp.shape}")
    pos = R_ENU_DOC000 @ params.o_c
    mount = log_so3(doc000_telescope_from_camera(params.beta, params.gamma, params.rho))
    st = station_parameters({"x": pos[0], "y": pos[1], "z": pos[2], "orientation": params.alpha,
                             "mount_pitch": mount[0], "mount_yaw": mount[1], "mount_roll": mount[2]})
    cam = camera_parameters({"focal_px": params.f, "cx_px": pp[0], "cy_px": pp[1], "k1": params.k},
                            distortion="image_radial")
    st.fix(*st.names).free(*(station_free if station_free is not None else
                             ("x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll")))
    cam.fix(*cam.names).free(*(camera_free if camera_free is not None else ("focal_px", "k1")))
    return st, cam


def _vector(ps, names, what):
    if isinstance(ps, ParameterSet):
        if ps.names != names:
            raise InputError(f"expected {what} parameters, got {list(ps.names)}")
        return ps.values
    v = np.asarray(ps, float).reshape(-1)
    if v.shape != (len(names),):
        raise InputError(f"expected {len(names)} {what} parameter values, got shape {v.shape}")
    return v


def doc000_from_parameters(station, camera, *, approximate: bool = False) -> tuple[Doc000Params, np.ndarray]:
    """theograph station and camera parameters -> (:class:`Doc000Params`, principal_point (2,) [px]).

    station: ParameterSet or (21,) values; camera: ParameterSet or (9,) values (k1 read as the document's k;
    the distortion model must be ``"image_radial"`` for the result to mean the same lens).  index_error and
    collimation are folded into the mount exactly (``R_telescope_camera' = rot_x(index_error)
    rot_y(collimation) R_telescope_camera``).  The document cannot represent axis tilts, encoder errors,
    eccentricity, a non-unit aspect or Brown's k2, p1, p2, k3: raises InputError naming any that are
    non-zero, unless ``approximate`` (then they are dropped, and O_C is the rotation centre)."""
    s = _vector(station, STATION_NAMES, "station")
    dist = distortion_of(camera.specs) if isinstance(camera, ParameterSet) else "image_radial"
    cidx = camera_index(dist)
    c = _vector(camera, tuple(sp.name for sp in camera_specs(dist)), "camera")
    lost = [n for n in _NOT_IN_DOC000 if s[STATION_INDEX[n]] != 0.0]
    lost += [n for n in cidx if n not in ("focal_px", "aspect", "cx_px", "cy_px", "k1") and c[cidx[n]] != 0.0]
    if dist not in ("image_radial", "brown", "pinhole"):
        lost.append(f"the {dist!r} distortion model")
    if c[cidx["aspect"]] != 1.0:
        lost.append("aspect")
    if lost and not approximate:
        raise InputError("document 000's model has no counterpart for the non-zero parameters "
                         f"{', '.join(lost)} (pass approximate=True to drop them)")
    R_tc = exp_so3(s[[STATION_INDEX["mount_pitch"], STATION_INDEX["mount_yaw"], STATION_INDEX["mount_roll"]]])
    R_tc = rot_x(s[STATION_INDEX["index_error"]]) @ rot_y(s[STATION_INDEX["collimation"]]) @ R_tc
    beta, gamma, rho = doc000_mount_from_telescope_camera(R_tc)
    o_c = R_ENU_DOC000.T @ s[[STATION_INDEX["x"], STATION_INDEX["y"], STATION_INDEX["z"]]]
    params = Doc000Params(float(c[cidx["focal_px"]]), float(c[cidx["k1"]]) if "k1" in cidx else 0.0,
                          float(s[STATION_INDEX["orientation"]]), beta, gamma, rho, o_c)
    return params, c[[cidx["cx_px"], cidx["cy_px"]]].copy()


def doc000_jacobian(station, camera, labels, *, step: float = 1e-7) -> np.ndarray:
    """d(document parameters)/d(theograph parameters): (9, len(labels)), by central differences.

    labels: station parameter names (``"x"``, ``"mount_yaw"``, ...) or camera names prefixed ``"camera."``
    (``"camera.focal_px"``); columns in that order, rows in PARAM_NAMES order (f [px], k, angles [rad],
    O_C [m]).  Steps are ``step`` times max(1, |value|), in internal units."""
    s0 = _vector(station, STATION_NAMES, "station").copy()
    dist = distortion_of(camera.specs) if isinstance(camera, ParameterSet) else "image_radial"
    cidx = camera_index(dist)
    c0 = _vector(camera, tuple(cidx), "camera").copy()
    J = np.zeros((9, len(labels)))
    for j, lab in enumerate(labels):
        if lab.startswith("camera."):
            vec, i = c0, cidx[lab[len("camera."):]]
        elif lab in STATION_INDEX:
            vec, i = s0, STATION_INDEX[lab]
        else:
            raise InputError(f"unknown parameter label {lab!r}: station names or 'camera.<name>'")
        h = step * max(1.0, abs(vec[i]))
        out = []
        for sign in (1.0, -1.0):
            v = vec.copy()
            v[i] += sign * h
            s, c = (s0, v) if vec is c0 else (v, c0)
            c = ParameterSet(camera_specs(dist), c) if not isinstance(c, ParameterSet) else c
            out.append(doc000_from_parameters(s, c, approximate=True)[0].as_vector())
        J[:, j] = (out[0] - out[1]) / (2.0 * h)
    return J


def doc000_covariance_from_parameters(station, camera, labels, cov) -> np.ndarray:
    """Covariance (9, 9) of the document's parameters (PARAM_NAMES order, internal units) from a covariance
    ``cov`` (n, n) of theograph parameters named by ``labels`` (as in :func:`doc000_jacobian`)."""
    cov = np.asarray(cov, float)
    if cov.shape != (len(labels), len(labels)):
        raise InputError(f"covariance must be ({len(labels)}, {len(labels)}) for labels {list(labels)}, "
                         f"got {cov.shape}")
    J = doc000_jacobian(station, camera, labels)
    return J @ cov @ J.T


# --- document 002 ---------------------------------------------------------------------------------------
# Document 002 (T-type photoelectric theodolite, two poles; :mod:`theograph.methods.two_pole`), functions
# ``doc002_*``.  The baseline's reading of eq (5) (``model="rigid"``, docs/method-002.md section 2)::
#
#     p_T1 = rot_z(-(e + h)) rot_y(a + g) (X_W - station),   p_C = R_C_T1 (p_T1 - t),
#     R_C_T1 = rot_x(-roll) rot_y(c_x) rot_z(-c_y),          u = u0 - f_x z_C / x_C,  v = v0 - f_y y_C / x_C
#
# is theograph's model exactly, with
#
# - world: W (X north, Y up, Z east) -> ENU by ``p_enu = R_ENU_DOC002 @ p_w`` (the same cyclic permutation
#   as document 000's); the document's azimuth (clockwise from north) is the ENU azimuth, so
#   ``orientation = g`` and ``index_error = h``, readings unchanged (``a_read = a``, ``e_read = e``; face
#   right is e in (90, 270) deg in both);
# - telescope frame = T1 re-labelled, ``p_telescope = M_TELESCOPE_T1 @ p_T1`` (x = Z_T1 right, y = -Y_T1
#   down, z = X_T1 the sight axis); the document's sight axis (照准轴) is theograph's line of sight with zero
#   telescope collimation;
# - camera: the OpenCV camera frame is C re-labelled the same way (x = Z_C, y = -Y_C, z = X_C), so
#   ``R_telescope_camera = M R_C_T1^T M^T = rot_x(c_y) rot_y(c_x) rot_z(roll)`` (mount rotation vector =
#   its log, ~ (c_y, c_x, roll)) and the projection centre ``[ecc_x, ecc_y, ecc_z] = M t = (t_z, -t_y, t_x)``;
# - pixels: the document's raster is mirrored left-right relative to OpenCV's (docs/method-002.md section 7):
#   ``u_opencv = 2 u0 - u_doc``, ``v_opencv = v_doc`` ("mirrored", the default).  The other reading,
#   ``raster="unmirrored"``, takes the document's pixels as OpenCV pixels; then g, c_x, roll and t_z change
#   sign (orientation = -g, ...): the document's eqs (7)-(13), which are local to a pole, hold for OpenCV
#   pixels, while its eq (5) holds for the mirror-image site (east and azimuths negated).  Which reading the
#   real instrument followed cannot be decided from the text.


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
    s = _vector(station, STATION_NAMES, "station")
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
    s0 = _vector(station, STATION_NAMES, "station").copy()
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
