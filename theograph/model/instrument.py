"""The theodolite-camera model: encoder readings and named parameters -> camera pose -> pixels.

One model serves all three reference documents (see docs/conventions.md for the frames and signs).
Everything is batched over N observations, each with its own parameter vectors, so one call evaluates every
observation of a factor family:

- ``station`` (N, 15) station vectors in the order of :data:`~theograph.model.parameters.STATION_NAMES`;
- ``mount`` (N, 6) camera mount vectors in the order of :data:`~theograph.model.parameters.MOUNT_NAMES`;
- ``camera`` (N, K) camera vectors: the intrinsics, then the coefficients of the distortion model
  (:func:`~theograph.model.parameters.camera_specs`);
- ``a_read``, ``e_read`` (N,) raw encoder readings (rad), face right included (A + pi, pi - E);
- ``p_world`` (N, 3) object points in the world frame (m).

Per-station, per-mount and per-camera rows may instead be given once each, (S, 15), (K, 6), (C, K), with
an index (N,) per observation: their constant work is then done once per row.

The rotation chain from telescope to world (R_a_b maps b-coordinates to a):

``R_world_telescope = rot_z(-orientation) rot_x(tilt_x) rot_y(tilt_y)``  (station levelled and oriented)
``                    rot_z(-A) rot_y(trunnion_tilt) rot_x(E) rot_z(-collimation) P``

with ``A``, ``E`` the readings corrected for encoder scale/eccentricity (and ``E`` for the index error), and
``P`` the fixed permutation from the OpenCV-like telescope frame (x right along the trunnion, y down, z along
the line of sight) to the alidade frame (x right, y forward, z up).  The camera hangs on the telescope by
its mount: ``R_telescope_camera = exp_so3([mount_pitch, mount_yaw, mount_roll])``, projection centre at
``p_telescope_camera = [ecc_x, ecc_y, ecc_z]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import GeometryError, InputError
from theograph.model import distortion as _distortion
from theograph.model.parameters import INTRINSIC_INDEX, MOUNT_INDEX, N_INTRINSICS, N_MOUNT, N_STATION, STATION_INDEX
from theograph.rotations import (
    E_X,
    E_Y,
    E_Z,
    apply,
    apply_transpose,
    cross,
    exp_so3,
    right_jacobian_so3,
    rot_x,
    rot_y,
    rot_z,
    rotate_right,
    times_transpose,
)
from theograph.threads import map_chunks

# Columns: telescope x (right), y (down), z (line of sight) expressed in the alidade frame (x right,
# y forward, z up).
R_ALIDADE_TELESCOPE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_S = STATION_INDEX
_C = INTRINSIC_INDEX
_M = MOUNT_INDEX
# The seven angle rotations of the chain: (station parameter or reading, axis, sign of the angle).
_CHAIN = (("orientation", 2, -1.0), ("tilt_x", 0, 1.0), ("tilt_y", 1, 1.0), ("A", 2, -1.0),
          ("trunnion_tilt", 1, 1.0), ("E", 0, 1.0), ("collimation", 2, -1.0))
_AXES = (E_X, E_Y, E_Z)
_XYZ = [_S["x"], _S["y"], _S["z"]]  # the rotation centre's station columns
_ECC = [_M["ecc_x"], _M["ecc_y"], _M["ecc_z"]]  # the projection centre's offset on the telescope
_ROT = (rot_x, rot_y, rot_z)


def _rows(array, index):
    """Per-observation rows of a per-station (or per-camera) array; ``index`` None means one row each."""
    # np.take: ~3x faster than fancy indexing on these (N, 3, 3) gathers
    return array if index is None else np.take(array, index, axis=0)


def _rows_index(array, index, n: int, width: int, what: str):
    """Check per-observation rows (n, width), or per-item rows (K, width) with an index (n,)."""
    array = np.asarray(array, float)
    if index is not None:
        index = np.asarray(index, int).reshape(-1)
        if (array.ndim != 2 or array.shape[1] != width or index.shape != (n,)
                or (n and (index.min() < 0 or index.max() >= array.shape[0]))):
            raise InputError(f"{what} parameters must have shape (K, {width}) with a {what}_index of shape ({n},) "
                             f"and values below K; got {array.shape} and {index.shape}")
    elif array.shape != (n, width):
        raise InputError(f"{what} parameters must have shape ({n}, {width}), got {array.shape}")
    return array, index


def _check(station, a_read, e_read, p_world, station_index=None):
    station = np.asarray(station, float)
    if station.ndim != 2 or station.shape[1] != N_STATION:
        raise InputError(f"station parameters must have shape (N, {N_STATION}) or (S, {N_STATION}) with a "
                         f"station_index, got {station.shape}")
    a_read = np.asarray(a_read, float).reshape(-1)
    e_read = np.asarray(e_read, float).reshape(-1)
    n = a_read.shape[0] if station_index is not None else station.shape[0]
    station, station_index = _rows_index(station, station_index, n, N_STATION, "station")
    if a_read.shape != (n,) or e_read.shape != (n,):
        raise InputError(f"readings must have shape ({n},), got {a_read.shape} and {e_read.shape}")
    if p_world is not None:
        p_world = np.asarray(p_world, float)
        if p_world.shape != (n, 3):
            raise InputError(f"points must have shape ({n}, 3), got {p_world.shape}")
    return station, a_read, e_read, p_world, station_index


def corrected_readings(station: np.ndarray, a_read: np.ndarray, e_read: np.ndarray, columns=None):
    """Encoder readings corrected for scale, eccentricity and index error.

    ``station`` (N, P) parameter rows, or any (..., P) that broadcasts against the readings ``a_read``,
    ``e_read`` (N,) (e.g. (S, 1, P) for (S, n) readings of S stations).
    Returns ``(a, e, dA, dE)``: corrected angles (N,) and their derivatives as dicts name -> (N,) over
    the raw reading ('read') and the station parameters that enter.  ``columns`` (21,) bool: the station
    parameters whose derivatives are wanted (None: all); an eccentricity term that is zero and not wanted
    costs no trigonometry.
    """
    s = station

    def eccentricity(names, angle):
        cos_n, sin_n = names
        if (columns is None or columns[_S[cos_n]] or columns[_S[sin_n]] or s[..., _S[cos_n]].any()
                or s[..., _S[sin_n]].any()):
            c, sn = np.cos(angle), np.sin(angle)
            return (s[..., _S[cos_n]] * c + s[..., _S[sin_n]] * sn, -s[..., _S[cos_n]] * sn + s[..., _S[sin_n]] * c,
                    {cos_n: c, sin_n: sn})
        return 0.0, 0.0, {}

    ecc_a, decc_a, da = eccentricity(("ecc_a_cos", "ecc_a_sin"), a_read)
    ecc_e, decc_e, de = eccentricity(("ecc_e_cos", "ecc_e_sin"), e_read)
    a = a_read * (1.0 + s[..., _S["scale_a"]]) + ecc_a
    e = e_read * (1.0 + s[..., _S["scale_e"]]) + ecc_e + s[..., _S["index_error"]]
    dA = {"read": 1.0 + s[..., _S["scale_a"]] + decc_a, "scale_a": a_read, **da}
    dE = {"read": 1.0 + s[..., _S["scale_e"]] + decc_e, "scale_e": e_read, **de,
          "index_error": np.ones_like(e_read)}
    return a, e, dA, dE


def _chain(station_u, a, e, index=None, axes_wanted=()):
    """The rotation chain up to the telescope: ``(L (N,3,3) = M_1 ... M_7, axes (N,K,3))`` with
    ``axes[:, k]`` the world direction of the axis of rotation ``axes_wanted[k]`` (indices into the seven).
    Station-constant rotations are computed once per row of ``station_u`` (S, 21) and gathered by
    ``index`` (N,)."""
    su = station_u
    n = a.shape[0]
    slot = {j: k for k, j in enumerate(axes_wanted)}
    axes = np.empty((n, len(slot), 3))

    def axis(j, column):
        if j in slot:
            axes[:, slot[j]] = column

    def station_rot(name, rot_axis, sign):
        theta = su[:, _S[name]]
        return None if not theta.any() else _ROT[rot_axis](sign * theta)

    # station frame: rot_z(-orientation) rot_x(tilt_x) rot_y(tilt_y), per station
    L1 = rot_z(-su[:, _S["orientation"]])
    Rtx = station_rot("tilt_x", 0, 1.0)
    L2 = L1 if Rtx is None else L1 @ Rtx
    Rty = station_rot("tilt_y", 1, 1.0)
    L3 = L2 if Rty is None else L2 @ Rty
    axis(0, E_Z)
    if 1 in slot:
        axis(1, _rows(L1[:, :, 0], index))
    if 2 in slot:
        axis(2, _rows(L2[:, :, 1], index))
    L = _rows(L3, index)
    axis(3, L[:, :, 2])
    L = rotate_right(L, -a, 2)
    axis(4, L[:, :, 1])
    Rti = station_rot("trunnion_tilt", 1, 1.0)
    if Rti is not None:
        L = L @ _rows(Rti, index)
    axis(5, L[:, :, 0])
    L = rotate_right(L, e, 0)
    axis(6, L[:, :, 2])
    Rc = station_rot("collimation", 2, -1.0)
    if Rc is not None:
        L = L @ _rows(Rc, index)
    return L, axes


def _telescope_from_alidade_columns(L):
    """``L @ R_ALIDADE_TELESCOPE`` without a matrix product: the permutation picks (and negates) columns."""
    out = np.empty_like(L)
    out[..., 0] = L[..., 0]
    out[..., 1] = -L[..., 2]
    out[..., 2] = L[..., 1]
    return out


def world_from_station(station):
    """``R_world_station`` (N, 3, 3): the levelled, oriented station frame (x right of the circle zero,
    y towards the circle zero, z along the vertical axis) in the world."""
    station = np.asarray(station, float)
    return (rot_z(-station[:, _S["orientation"]]) @ rot_x(station[:, _S["tilt_x"]])
            @ rot_y(station[:, _S["tilt_y"]]))


def station_angles(R_world_station: np.ndarray) -> tuple[float, float, float]:
    """``(orientation, tilt_x, tilt_y)`` rad of a station frame (3, 3) in the world: the inverse of
    :func:`world_from_station` (``R = rot_z(-orientation) rot_x(tilt_x) rot_y(tilt_y)``), with
    ``tilt_x`` in [-pi/2, pi/2] and orientation in [0, 2 pi)."""
    R = np.asarray(R_world_station, float)
    tilt_x = float(np.arcsin(np.clip(R[2, 1], -1.0, 1.0)))
    tilt_y = float(np.arctan2(-R[2, 0], R[2, 2]))
    orientation = float(np.mod(-np.arctan2(-R[0, 1], R[1, 1]), 2.0 * np.pi))
    return orientation, tilt_x, tilt_y


def world_from_telescope(station, a_read, e_read, station_index=None):
    """``R_world_telescope`` (N, 3, 3) for raw readings (N,) and station vectors (N, 21) (or (S, 21) with a
    ``station_index`` (N,))."""
    station, a_read, e_read, _, idx = _check(station, a_read, e_read, None, station_index)
    a, e, _, _ = corrected_readings(_rows(station, idx), a_read, e_read)
    return _telescope_from_alidade_columns(_chain(station, a, e, idx)[0])


def camera_pose(station, mount, a_read, e_read):
    """World pose of the camera on its mount: ``(R_world_camera (N,3,3), p_world_camera (N,3))`` for
    station vectors (N, 15), mount vectors (N, 6) and raw readings (N,)."""
    station = np.asarray(station, float)
    mount = np.asarray(mount, float)
    R_wt = world_from_telescope(station, a_read, e_read)
    p_wc = station[:, _XYZ] + apply(R_wt, mount[:, _ECC])
    R_tc = exp_so3(mount[:, _MOUNT])
    return R_wt @ R_tc, p_wc


@dataclass
class TelescopeGeometry:
    """Target expressed in the telescope frame, and what its derivatives need (internal to the model).

    ``q`` (N,3): target minus rotation centre in the telescope frame (m);
    ``R_world_telescope`` (N,3,3); with Jacobians also ``d_world`` (N,3) target minus rotation centre in the
    world (m), ``axes`` (N,K,3) the world directions of the wanted chain rotations ``angles`` (K indices into
    ``_CHAIN``) times minus their sign, the derivatives ``dA``, ``dE`` of the corrected readings (dicts
    name -> (N,), see :func:`corrected_readings`), ``station_columns`` (15,) bool the station parameters whose
    derivatives are wanted and ``reading_jacobian`` whether the raw readings' is.  :meth:`pullback` turns
    the derivative of any output over ``q`` into its Jacobians.
    """

    q: np.ndarray
    R_world_telescope: np.ndarray
    d_world: np.ndarray | None = None
    axes: np.ndarray | None = None
    angles: tuple = ()
    dA: dict | None = None
    dE: dict | None = None
    station_columns: np.ndarray | None = None
    reading_jacobian: bool = True

    def pullback(self, G: np.ndarray):
        """Jacobians of an output ``y(q)`` from ``G = dy/dq`` (N, r, 3): ``(d_station (N, r, 15), d_point
        (N, r, 3), d_read (N, r, 2) or None)``; station columns not asked for are zero.

        With ``g = G R_telescope_world`` (the derivative over the world point) and ``d = d_world``, a chain
        rotation by ``theta = s phi`` (``s`` the sign with which the parameter ``phi`` enters the chain) about
        the world axis ``a`` moves ``q`` by ``-s R^T (a x d) dphi``, so
        ``dy/dphi = -s g.(a x d) = -s a.(d x g)``: one cross product and one product with the axes for
        every angle, instead of a derivative of ``q`` per angle.
        """
        cols = self.station_columns
        g = times_transpose(G, self.R_world_telescope)
        n, r = G.shape[:2]
        d_station = np.zeros((n, r, N_STATION))
        d_read = np.zeros((n, r, 2)) if self.reading_jacobian else None
        if self.angles:
            # a.(d x g) = g.(a x d): the axes crossed with d once per observation, not once per output row
            d_angle = times_transpose(g, cross(self.axes, self.d_world[:, None, :]))  # (N, r, K)
            direct, direct_cols = [], []
            for k, j in enumerate(self.angles):
                name = _CHAIN[j][0]
                if name in ("A", "E"):
                    dR, m = (self.dA, 0) if name == "A" else (self.dE, 1)
                    col = d_angle[:, :, k]
                    if d_read is not None:
                        d_read[:, :, m] = col * dR["read"][:, None]
                    for p in dR:
                        if p != "read" and cols[_S[p]]:
                            d_station[:, :, _S[p]] = col * dR[p][:, None]
                else:
                    direct.append(k)
                    direct_cols.append(_S[name])
            if direct:
                d_station[:, :, direct_cols] = d_angle[:, :, direct]
        if cols[_XYZ].all():
            d_station[:, :, _XYZ] = -g
        else:
            for k in np.flatnonzero(cols[_XYZ]):
                d_station[:, :, _XYZ[k]] = -g[:, :, k]
        return d_station, g, d_read


# Station parameters whose derivative runs through the corrected readings A and E.
_THROUGH_A = tuple(_S[p] for p in ("scale_a", "ecc_a_cos", "ecc_a_sin"))
_THROUGH_E = tuple(_S[p] for p in ("scale_e", "ecc_e_cos", "ecc_e_sin", "index_error"))


def _wanted_chain_angles(station_columns, reading_jacobian: bool) -> list[int]:
    """Indices into ``_CHAIN`` of the rotations whose derivative is needed."""
    out = []
    for j, (name, _, _) in enumerate(_CHAIN):
        if name == "A":
            need = reading_jacobian or station_columns[list(_THROUGH_A)].any()
        elif name == "E":
            need = reading_jacobian or station_columns[list(_THROUGH_E)].any()
        else:
            need = station_columns[_S[name]]
        if need:
            out.append(j)
    return out


def telescope_geometry(station, a_read, e_read, p_world, jacobians: bool = True, station_index=None,
                       station_columns=None, reading_jacobian: bool = True):
    """The target in the telescope frame, ready for :meth:`TelescopeGeometry.pullback`; arrays as in the
    module docstring.

    ``station`` is (N, 15), or (S, 15) with ``station_index`` (N,) (station-constant work done once per station).
    ``station_columns`` (15,) bool: the station parameters whose derivative is wanted (None: all); the
    columns of the others are zero.  ``reading_jacobian``: whether the reading Jacobian is wanted.
    """
    st = _rows(station, station_index)
    cols = np.ones(N_STATION, bool) if station_columns is None else np.asarray(station_columns, bool)
    wanted = _wanted_chain_angles(cols, reading_jacobian) if jacobians else []
    a, e, dA, dE = corrected_readings(st, a_read, e_read, cols if jacobians else np.zeros(N_STATION, bool))
    L, axes = _chain(station, a, e, station_index, wanted)
    R_wt = _telescope_from_alidade_columns(L)
    d = p_world - st[:, _XYZ]
    q = apply_transpose(R_wt, d)
    if not jacobians:
        return TelescopeGeometry(q, R_wt)
    if wanted:
        axes *= -np.array([_CHAIN[j][2] for j in wanted])[None, :, None]
    return TelescopeGeometry(q, R_wt, d, axes, tuple(wanted), dA, dE, cols, reading_jacobian)


@dataclass
class Projection:
    """Pixels and Jacobians of :func:`project`.

    ``uv`` (N,2) px; ``depth`` (N,) m along the camera z axis; Jacobians of ``uv``: ``d_station`` (N,2,15),
    ``d_mount`` (N,2,6), ``d_camera`` (N,2,K), ``d_point`` (N,2,3), ``d_read`` (N,2,2) with columns (A, E) of
    the raw readings.
    """

    uv: np.ndarray
    depth: np.ndarray
    d_station: np.ndarray | None = None
    d_mount: np.ndarray | None = None
    d_camera: np.ndarray | None = None
    d_point: np.ndarray | None = None
    d_read: np.ndarray | None = None


def check_in_front(z: np.ndarray, check_depth: bool = True) -> None:
    """Raise :class:`GeometryError` naming the observations whose depth ``z`` (N,) m along the camera axis
    is not positive (when ``check_depth``)."""
    if check_depth and np.any(z <= 0.0):
        bad = np.flatnonzero(z <= 0.0)
        raise GeometryError(f"{bad.size} point(s) behind the camera (depth <= 0), first at observation "
                            f"index {int(bad[0])} with depth {float(z[bad[0]]):.6g} m", rows=bad,
                            what=f"{bad.size} point(s) behind the camera (depth <= 0)")


@dataclass
class LensPixels:
    """Pixels ``uv`` (N, 2) of camera-frame points and their Jacobians: ``d_pc`` (N, 2, 3) w.r.t. the point in
    the camera frame (px/m), ``d_camera`` (N, 2, K) w.r.t. the camera vector (None without Jacobians)."""

    uv: np.ndarray
    d_pc: np.ndarray | None = None
    d_camera: np.ndarray | None = None


def camera_pixels(p_c: np.ndarray, camera: np.ndarray, model, ccols: np.ndarray, jacobians: bool = True) -> LensPixels:
    """OpenCV's pinhole and the lens model ``model`` (a :class:`~theograph.model.distortion.DistortionModel`):
    points ``p_c`` (N, 3) m in the camera frame (x right, y down, z forward), camera vectors ``camera``
    (N, K); ``ccols`` (K,) bool the camera columns whose derivatives are wanted (the others are zero).
    The one place pixels are made from camera-frame points (theodolite-cameras and free cameras)."""
    n = p_c.shape[0]
    k = camera.shape[1]
    z = p_c[:, 2]
    inv_z = 1.0 / np.where(z == 0.0, 1e-300, z)
    xn = p_c[:, :2] * inv_z[:, None]
    coef = camera[:, N_INTRINSICS:]
    xd, J_xn, J_coef = model.distort(xn, coef, jacobians, coef_jacobian=bool(ccols[N_INTRINSICS:].any()))
    f = camera[:, _C["focal_px"]]
    asp = camera[:, _C["aspect"]]
    fy = f * asp
    uv = np.stack([f * xd[:, 0] + camera[:, _C["cx_px"]], fy * xd[:, 1] + camera[:, _C["cy_px"]]], axis=-1)
    if not jacobians:
        return LensPixels(uv)
    # d_pc = F J_xn d_xn: pixels per camera-frame metre, F = diag(f, fy), d_xn = d(x/z, y/z)/d(x, y, z)
    FJ = J_xn * np.stack([f, fy], axis=-1)[:, :, None]
    d_pc = np.empty((n, 2, 3))
    d_pc[:, :, :2] = FJ * inv_z[:, None, None]
    d_pc[:, :, 2] = -(FJ[:, :, 0] * xn[:, 0, None] + FJ[:, :, 1] * xn[:, 1, None]) * inv_z[:, None]
    d_camera = np.zeros((n, 2, k))
    if ccols.any():
        d_camera[:, 0, _C["focal_px"]] = xd[:, 0]
        d_camera[:, 1, _C["focal_px"]] = asp * xd[:, 1]
        d_camera[:, 1, _C["aspect"]] = f * xd[:, 1]
        d_camera[:, 0, _C["cx_px"]] = 1.0
        d_camera[:, 1, _C["cy_px"]] = 1.0
        if J_coef is not None and model.size:
            d_camera[:, 0, N_INTRINSICS:] = f[:, None] * J_coef[:, 0]
            d_camera[:, 1, N_INTRINSICS:] = fy[:, None] * J_coef[:, 1]
        d_camera[:, :, ~ccols] = 0.0
    return LensPixels(uv, d_pc, d_camera)


_MOUNT = [_M["mount_pitch"], _M["mount_yaw"], _M["mount_roll"]]
_LAST_MOUNTS: list = [None]  # (the mounts' rotation vectors as bytes, their rotations), of the last call


def _mount_rotations(m_u: np.ndarray) -> np.ndarray:
    """``R_telescope_camera`` (K, 3, 3, read-only) of the mounts' rotation vectors ``m_u`` (K, 3).  The last
    ones are kept: the mounts rarely change between evaluations (a fixed mount never does), and the
    exponential of a few rows costs more in numpy calls than the comparison."""
    key = m_u.tobytes()
    last = _LAST_MOUNTS[0]
    if last is not None and last[0] == key:
        return last[1]
    R = exp_so3(m_u)
    R.flags.writeable = False
    _LAST_MOUNTS[0] = (key, R)
    return R


def project(station, mount, camera, a_read, e_read, p_world, distortion: str = "brown", jacobians: bool = True,
            check_depth: bool = True, station_index=None, mount_index=None, camera_index=None,
            station_columns=None, mount_columns=None, camera_columns=None,
            reading_jacobian: bool = True) -> Projection:
    """Pixel coordinates of world points imaged at encoder readings (a_read, e_read).

    Shapes as in the module docstring; with ``station_index``, ``mount_index``, ``camera_index`` (N,) the
    matching array holds one row per station (S, 15), mount (K, 6) or camera (C, K).  ``station_columns``
    (15,), ``mount_columns`` (6,) and ``camera_columns`` (K,) bool select the parameters whose derivatives
    are wanted (None: all; the other columns are zero), ``reading_jacobian`` whether ``d_read`` is (else
    None): a factor family asks only for what the adjustment estimates.  Raises :class:`GeometryError`
    naming the observations whose point is behind the camera (when ``check_depth``).
    """
    station, a_read, e_read, p_world, station_index = _check(station, a_read, e_read, p_world, station_index)
    n = a_read.shape[0]
    model = _distortion.get(distortion)
    k = N_INTRINSICS + model.size
    mount, mount_index = _rows_index(mount, mount_index, n, N_MOUNT, "mount")
    camera, camera_index = _rows_index(camera, camera_index, n, k, "camera")
    scols = np.ones(N_STATION, bool) if station_columns is None else np.asarray(station_columns, bool)
    mcols = np.ones(N_MOUNT, bool) if mount_columns is None else np.asarray(mount_columns, bool)
    ccols = np.ones(k, bool) if camera_columns is None else np.asarray(camera_columns, bool)
    args = (station, mount, camera, a_read, e_read, p_world, model, jacobians, station_index, mount_index,
            camera_index, scols, mcols, ccols, reading_jacobian)
    if n <= PROJECT_ROWS:
        return _project(*args, check_depth)
    # Rows in chunks that fit in the cache: every row is independent, and the ~30 temporaries of a chunk
    # then stay in cache instead of streaming (N, 2, 15) arrays through memory (the cost per observation
    # would grow with N).  Each chunk is a run of the unchunked evaluation on its rows, so the result is
    # identical to it.
    try:
        parts = map_chunks(lambda rows: _project(*_chunk_rows(args, rows), check_depth),
                           [slice(a, min(a + PROJECT_ROWS, n)) for a in range(0, n, PROJECT_ROWS)])
    except GeometryError:
        return _project(*args, check_depth)  # the message and rows of the whole batch
    # the Jacobians over parameters none of which is wanted are zeros: made so, not copied
    zero = {"d_mount": not mcols.any(), "d_camera": not ccols.any()}
    return Projection(*(None if parts[0].__dict__[f] is None
                        else np.zeros((n,) + parts[0].__dict__[f].shape[1:]) if zero.get(f, False)
                        else np.concatenate([q.__dict__[f] for q in parts])
                        for f in Projection.__dataclass_fields__))


PROJECT_ROWS = 4096  # observations projected at once (their temporaries, ~2 MB, stay in the L2/L3 cache)


def _chunk_rows(args, rows: slice):
    """The arguments of :func:`_project` for the observations ``rows``: per-observation arrays sliced,
    per-item rows (those with an index) kept whole."""
    (station, mount, camera, a_read, e_read, p_world, model, jacobians, station_index, mount_index,
     camera_index, scols, mcols, ccols, reading_jacobian) = args

    def cut(array, index):
        return (array, index[rows]) if index is not None else (array[rows], None)

    station, station_index = cut(station, station_index)
    mount, mount_index = cut(mount, mount_index)
    camera, camera_index = cut(camera, camera_index)
    return (station, mount, camera, a_read[rows], e_read[rows], p_world[rows], model, jacobians, station_index,
            mount_index, camera_index, scols, mcols, ccols, reading_jacobian)


def _project(station, mount, camera, a_read, e_read, p_world, model, jacobians, station_index, mount_index,
             camera_index, scols, mcols, ccols, reading_jacobian, check_depth) -> Projection:
    """:func:`project` on checked arguments."""
    n = a_read.shape[0]
    camera = _rows(camera, camera_index)
    geo = telescope_geometry(station, a_read, e_read, p_world, jacobians=jacobians, station_index=station_index,
                             station_columns=scols, reading_jacobian=reading_jacobian)
    m_u = mount[:, _MOUNT]
    R_tc = _rows(_mount_rotations(m_u), mount_index)
    q = geo.q - _rows(mount[:, _ECC], mount_index)  # from the projection centre
    p_c = apply_transpose(R_tc, q)
    z = p_c[:, 2]
    check_in_front(z, check_depth)
    lens = camera_pixels(p_c, camera, model, ccols, jacobians)
    if not jacobians:
        return Projection(lens.uv, z)
    d_pc = lens.d_pc
    d_q = times_transpose(d_pc, R_tc)  # p_c = R_tc^T (q - ecc)
    d_station, d_point, d_read = geo.pullback(d_q)
    d_mount = np.zeros((n, 2, N_MOUNT))
    rot = [j for j in range(3) if mcols[_MOUNT[j]]]
    if rot:
        # d_pc @ [p_c]x, row by row: g^T [p]x = (g x p)^T
        dm = cross(d_pc, p_c[:, None, :]) @ _rows(right_jacobian_so3(m_u), mount_index)
        d_mount[:, :, [_MOUNT[j] for j in rot]] = dm[:, :, rot]
    for j in np.flatnonzero(mcols[_ECC]):
        d_mount[:, :, _ECC[j]] = -d_q[:, :, j]
    uv, d_camera = lens.uv, lens.d_camera
    return Projection(uv, z, d_station, d_mount, d_camera, d_point, d_read)


@dataclass
class Sighting:
    """Angular offset of a target from the telescope's line of sight, and Jacobians.

    ``offset`` (N,2) rad: (right of the line of sight, above it), zero when the crosshair is on the target;
    ``d_station`` (N,2,15), ``d_point`` (N,2,3), ``d_read`` (N,2,2).
    """

    offset: np.ndarray
    distance: np.ndarray
    d_station: np.ndarray | None = None
    d_point: np.ndarray | None = None
    d_read: np.ndarray | None = None


def sight(station, a_read, e_read, p_world, jacobians: bool = True) -> Sighting:
    """Telescope sighting: how far the target is off the crosshair for the given readings.

    The telescope's own optics are centred on the rotation centre (no eccentricity, no camera mount):
    ``offset = (atan2(q_x, q_z), atan2(-q_y, q_z))`` with ``q`` the target in the telescope frame.
    """
    station, a_read, e_read, p_world, _ = _check(station, a_read, e_read, p_world)
    geo = telescope_geometry(station, a_read, e_read, p_world, jacobians=jacobians)
    qx, qy, qz = geo.q[:, 0], geo.q[:, 1], geo.q[:, 2]
    if np.any(qz <= 0.0):
        bad = int(np.flatnonzero(qz <= 0.0)[0])
        raise GeometryError(f"target behind the telescope at sighting index {bad}")
    offset = np.stack([np.arctan2(qx, qz), np.arctan2(-qy, qz)], axis=-1)
    dist = np.linalg.norm(geo.q, axis=-1)
    if not jacobians:
        return Sighting(offset, dist)
    n = qx.shape[0]
    G = np.zeros((n, 2, 3))
    dx = qx * qx + qz * qz
    dy = qy * qy + qz * qz
    G[:, 0, 0] = qz / dx
    G[:, 0, 2] = -qx / dx
    G[:, 1, 1] = -qz / dy
    G[:, 1, 2] = qy / dy
    return Sighting(offset, dist, *geo.pullback(G))


def _ideal_readings(station, p_world):
    """Raw readings (N,) that point the ideal line of sight (no axis errors, no eccentricity) at ``p_world``
    (N, 3): the direction in the station frame, its angles unscaled by the encoder scale errors (the
    azimuth taken in (-pi, pi] then: a head with a scale error counts from its zero).  Newton's method
    from here removes the small rest (index error, axis errors, eccentricity, mount)."""
    from theograph.rotations import angles_from_direction

    d = p_world - station[:, _XYZ]
    tilted = np.any(station[:, [_S["tilt_x"], _S["tilt_y"]]] != 0.0)
    if not tilted:
        az, el = angles_from_direction(d)
        az = az - station[:, _S["orientation"]]
    else:
        az, el = angles_from_direction(apply_transpose(world_from_station(station), d))
    scale_a, scale_e = station[:, _S["scale_a"]], station[:, _S["scale_e"]]
    az = np.where(scale_a != 0.0, np.mod(az + np.pi, 2.0 * np.pi) - np.pi, az)
    return az / (1.0 + scale_a), el / (1.0 + scale_e)


def readings_for_pixel(station, mount, camera, p_world, target_uv, distortion: str = "brown",
                       a0=None, e0=None, iterations: int = 20, tol_px: float = 1e-9):
    """Encoder readings (a_read, e_read) (N,) that image ``p_world`` (N,3) at ``target_uv`` (N,2) px.

    Newton's method on the projection; started at the readings that point the ideal line of sight at the
    point unless ``a0``, ``e0`` are given (pass face-right starting values to get face-right readings).
    """
    station = np.asarray(station, float)
    p_world = np.asarray(p_world, float)
    target_uv = np.asarray(target_uv, float)
    if a0 is None or e0 is None:
        a0, e0 = _ideal_readings(station, p_world)
    a = np.array(a0, float).reshape(-1).copy()
    e = np.array(e0, float).reshape(-1).copy()
    for _ in range(iterations):
        pr = project(station, mount, camera, a, e, p_world, distortion, jacobians=True, check_depth=False)
        r = pr.uv - target_uv
        if np.max(np.abs(r)) < tol_px:
            break
        step = np.linalg.solve(pr.d_read, r[..., None])[..., 0]
        a -= step[:, 0]
        e -= step[:, 1]
    return a, e


def readings_for_sighting(station, p_world, face, iterations: int = 20, tol_rad: float = 1e-14):
    """Telescope readings (a_read, e_read) (N,) rad that put the crosshair exactly on ``p_world`` (N, 3) m.

    ``station`` (N, 15) or (15,) station parameters (a theodolite-camera's first 15 values will do);
    ``face`` (N,) or one of 'left'/'right' (or booleans, True = face right; face right reads (A + pi, pi - E)).
    Newton's method on :func:`sight`, started at the pointing of the ideal instrument."""
    from theograph.errors import InputError
    from theograph.model.parameters import ParameterSet
    from theograph.rotations import angles_from_direction

    p_world = np.asarray(p_world, float).reshape(-1, 3)
    n = p_world.shape[0]
    station = np.asarray(station.values if isinstance(station, ParameterSet) else station, float)
    station = np.broadcast_to(station[..., :N_STATION], (n, N_STATION)) if station.ndim == 1 else \
        station[:, :N_STATION]
    face = np.broadcast_to(np.asarray(face), (n,))
    if face.dtype.kind in "US":
        if not set(face.tolist()) <= {"left", "right"}:
            raise InputError(f"face must be 'left' or 'right', got {sorted(set(face.tolist()))}")
        right = face == "right"
    else:
        right = face.astype(bool)
    az, el = angles_from_direction(p_world - station[:, _XYZ])
    a = az - station[:, _S["orientation"]]
    e = np.asarray(el, float) - station[:, _S["index_error"]]
    a = np.where(right, a + np.pi, a)
    e = np.where(right, np.pi - e, e)
    for _ in range(iterations):
        sg = sight(station, a, e, p_world, jacobians=True)
        if np.max(np.abs(sg.offset)) < tol_rad:
            break
        step = np.linalg.solve(sg.d_read, sg.offset[..., None])[..., 0]
        a, e = a - step[:, 0], e - step[:, 1]
    return a, e
