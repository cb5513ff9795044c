"""Conversions between the reference documents' parameters and theograph's station/camera model.

Document 000 (quasi-concentric theodolite-camera, :mod:`theograph.documents.doc000.baseline`), functions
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

"""

from __future__ import annotations

import numpy as np

from theograph.documents.doc000.baseline import (
    R_I,
    Doc000Params,
    angles_from_rotation_c0_g0,
    rot_a,
    rot_e,
    rot_rho,
)
from theograph.errors import InputError
from theograph.model.parameters import THEODOLITE_CAMERA_INDEX as STATION_INDEX
from theograph.model.parameters import THEODOLITE_CAMERA_NAMES as STATION_NAMES
from theograph.model.parameters import (
    ParameterSet,
    camera_index,
    camera_parameters,
    camera_specs,
    distortion_of,
    parameter_values,
)
from theograph.model.parameters import theodolite_camera_parameters as station_parameters
from theograph.rotations import exp_so3, log_so3, rot_x, rot_y

#: ``p_enu = R_ENU_DOC000 @ p_doc000``: X_W -> north (ENU y), Y_W -> up (ENU z), Z_W -> east (ENU x).
#: A proper rotation (a cyclic permutation of the axes).
R_ENU_DOC000 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

#: The document's parameters, in :data:`theograph.documents.doc000.baseline.PARAM_NAMES` order, and the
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


def doc000_from_parameters(station, camera, *, approximate: bool = False) -> tuple[Doc000Params, np.ndarray]:
    """theograph station and camera parameters -> (:class:`Doc000Params`, principal_point (2,) [px]).

    station: ParameterSet or (21,) values; camera: ParameterSet or (9,) values (k1 read as the document's k;
    the distortion model must be ``"image_radial"`` for the result to mean the same lens).  index_error and
    collimation are folded into the mount exactly (``R_telescope_camera' = rot_x(index_error)
    rot_y(collimation) R_telescope_camera``).  The document cannot represent axis tilts, encoder errors,
    eccentricity, a non-unit aspect or Brown's k2, p1, p2, k3: raises InputError naming any that are
    non-zero, unless ``approximate`` (then they are dropped, and O_C is the rotation centre)."""
    s = parameter_values(station, STATION_NAMES, "station")
    dist = distortion_of(camera.specs) if isinstance(camera, ParameterSet) else "image_radial"
    cidx = camera_index(dist)
    c = parameter_values(camera, tuple(sp.name for sp in camera_specs(dist)), "camera")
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
    s0 = parameter_values(station, STATION_NAMES, "station").copy()
    dist = distortion_of(camera.specs) if isinstance(camera, ParameterSet) else "image_radial"
    cidx = camera_index(dist)
    c0 = parameter_values(camera, tuple(cidx), "camera").copy()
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
