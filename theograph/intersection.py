"""Forward intersection: 3-D target positions and their covariances from calibrated stations, batched.

Every target-epoch (one target at one epoch) is seen by two or more calibrated stations, each either
a theodolite-camera (an image point ``uv`` px at encoder readings ``a``, ``e``) or a theodolite (readings of
the telescope pointed at the target).  All target-epochs of a trajectory are solved together in numpy:
Gauss-Newton on the 3 coordinates of each target-epoch, its 3x3 normal equations accumulated over the
stations that see it, all target-epochs vectorised (no Python loop over epochs), processed in chunks;
stations of one kind (cameras of one distortion model, or theodolites) are evaluated together, their
observations end to end in one array, so that the cost of a numpy call is paid once per kind.

Model (the same as :mod:`theograph.model`, specialised for fixed stations): per observation the camera (or
telescope) pose ``R_world_camera``, ``p_world_camera`` from the station's calibration and the readings is
computed once; each iteration projects the current point through it (pinhole + distortion from
:mod:`theograph.model.distortion`).  Encoder noise ``sigma_read_rad`` is propagated into each observation's
2x2 covariance through the derivative of the image (or the sighting offset) with respect to the readings,
a rotation about the vertical axis / the trunnion axis through the station's rotation centre.  The test
suite checks this specialisation against :func:`theograph.model.project` and :func:`~theograph.model.sight`.

Calibration uncertainty: ``calibration='neglect'`` reports ``N^-1`` (measurement noise only);
``'propagate'`` adds ``G Sigma_cal G^T`` with ``G = -N^-1 sum_k J_k^T P_k dr_k/dcal`` the first-order
sensitivity of the point to the calibration parameters (from the model's analytic Jacobians at the
solution) and ``Sigma_cal`` their covariance (from a result file or a :class:`~theograph.result.Result`).
Calibration errors are common to all epochs, so the propagated parts of different epochs are correlated;
``return_sensitivity=True`` gives ``G`` to form those cross-covariances.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from theograph.blas import single_threaded
from theograph.errors import InputError
from theograph.model import camera_parameters
from theograph.model import distortion as distortion_models
from theograph.model.instrument import R_ALIDADE_TELESCOPE, corrected_readings, world_from_station
from theograph.model.parameters import (
    INTRINSIC_INDEX,
    MOUNT_INDEX,
    MOUNT_NAMES,
    N_INTRINSICS,
    N_MOUNT,
    N_STATION,
    STATION_INDEX,
    STATION_NAMES,
    camera_specs,
    mount_name,
)
from theograph.rotations import cos_sin, exp_so3, right_jacobian_so3, rot_x, rot_y, rot_z

_S = STATION_INDEX
_M = MOUNT_INDEX
_C = INTRINSIC_INDEX
# the station parameters of each circle's reading correction (theograph.model.instrument.corrected_readings)
_A_TERMS = ("scale_a", "ecc_a_cos", "ecc_a_sin")
_E_TERMS = ("scale_e", "ecc_e_cos", "ecc_e_sin", "index_error")


@dataclass
class IntersectionStation:
    """A calibrated station.  ``station`` (15,) parameter vector, and for a camera station its ``mount``
    (6,) and ``camera`` (K,) vectors (internal units; ``camera=None`` for a theodolite that observes by
    pointing its telescope); ``camera_name`` names the camera variable in a calibration covariance
    (default ``<name>.camera``); the mount is the variable :func:`~theograph.model.parameters.mount_name`
    of the two."""

    name: str
    station: np.ndarray
    camera: np.ndarray | None = None
    distortion: str = "brown"
    camera_name: str | None = None
    mount: np.ndarray | None = None

    def __post_init__(self):
        self.station = np.asarray(self.station, float).reshape(-1)
        if self.station.shape != (N_STATION,):
            raise InputError(f"station {self.name!r}: expected {N_STATION} station parameters, got "
                             f"{self.station.shape}")
        if self.camera is not None:
            k = len(camera_specs(self.distortion))
            self.camera = np.asarray(self.camera, float).reshape(-1)
            if self.camera.shape != (k,):
                raise InputError(f"station {self.name!r}: expected {k} camera parameters for the "
                                 f"{self.distortion!r} model, got {self.camera.shape}")
            self.mount = np.zeros(N_MOUNT) if self.mount is None else np.asarray(self.mount, float).reshape(-1)
            if self.mount.shape != (N_MOUNT,):
                raise InputError(f"station {self.name!r}: expected {N_MOUNT} mount parameters, got "
                                 f"{self.mount.shape}")
        if self.camera_name is None:
            self.camera_name = f"{self.name}.camera"

    @property
    def is_camera(self) -> bool:
        return self.camera is not None

    @property
    def mount_name(self) -> str:
        return mount_name(self.name, self.camera_name)

    def labels(self) -> list[str]:
        """Labels of this station's calibration parameters as they appear in a calibration covariance, in
        the order of :meth:`_Kernel.calibration_jacobian`'s columns."""
        out = [f"{self.name}.{n}" for n in STATION_NAMES]
        if self.is_camera:
            out += [f"{self.mount_name}.{n}" for n in MOUNT_NAMES]
            out += [f"{self.camera_name}.{s.name}" for s in camera_specs(self.distortion)]
        return out


@dataclass
class CalibrationCovariance:
    """Joint covariance ``matrix`` (n, n) of calibration parameters ``labels`` ('STATION.param',
    'CAMERA.param'; internal units).  Parameters not listed are taken as exact."""

    labels: list[str]
    matrix: np.ndarray

    @classmethod
    def from_blocks(cls, blocks: dict) -> CalibrationCovariance:
        """From per-variable blocks {name: (labels, matrix)} (as in :class:`theograph.results.Calibration`),
        without cross-covariances between variables."""
        labels, mats = [], []
        for _, (lab, m) in blocks.items():
            m = np.asarray(m, float)
            ok = np.all(np.isfinite(m), axis=0) & np.all(np.isfinite(m), axis=1)
            labels += [l for l, k in zip(lab, ok) if k]
            mats.append(m[np.ix_(ok, ok)])
        n = len(labels)
        M = np.zeros((n, n))
        i = 0
        for m in mats:
            M[i:i + m.shape[0], i:i + m.shape[0]] = m
            i += m.shape[0]
        return cls(labels, M)

    def propagate(self, G: np.ndarray, labels=None) -> np.ndarray:
        """``G Sigma G^T`` (N, r, r) for first-order sensitivities ``G`` (N, r, p) of r quantities over the
        parameters ``labels`` (p,) (default: this covariance's own, in its order); parameters this
        covariance does not list are taken as exact.  Sigma is used as it is (symmetrised), not through a
        factor: a factor of a near-singular Sigma (tightly correlated parameters) would clip its
        round-off-negative eigenvalues and move the result by more than the round-off."""
        G = np.asarray(G, float)
        S = 0.5 * (self.matrix + self.matrix.T)
        if labels is not None:
            pos = {lab: i for i, lab in enumerate(self.labels)}
            loc = [k for k, lab in enumerate(labels) if lab in pos]
            glob = [pos[labels[k]] for k in loc]
            G, S = G[:, :, loc], S[np.ix_(glob, glob)]
        n, r = G.shape[:2]
        C = np.einsum("nik,njk->nij", (G.reshape(n * r, -1) @ S).reshape(n, r, -1), G)
        return 0.5 * (C + np.swapaxes(C, 1, 2))


def stations_from_calibration(cal, names=None, station_camera: dict | None = None):
    """Stations and their calibration covariance from a :class:`theograph.results.Calibration`
    (:func:`theograph.results.load_calibration`).  ``station_camera`` maps station -> camera name where
    the station carries several (or the file does not say); stations without a camera are theodolites."""
    names = list(cal.stations) if names is None else list(names)
    out = []
    for n in names:
        if n not in cal.stations:
            raise InputError(f"calibration {cal.source!r} has no station {n!r}; it has {sorted(cal.stations)}")
        cams = cal.station_cameras(n)
        cam = (station_camera or {}).get(n, cams[0] if len(cams) == 1 else None)
        if cam is None and len(cams) > 1:
            raise InputError(f"calibration {cal.source!r}: station {n!r} carries the cameras {cams}; say which")
        if cam is not None and (cam not in cal.cameras or mount_name(n, cam) not in cal.mounts):
            raise InputError(f"calibration {cal.source!r}: station {n!r} carries no calibrated camera {cam!r}")
        out.append(IntersectionStation(n, cal.stations[n].values, None if cam is None else cal.cameras[cam].values,
                                       cal.distortion.get(cam, "brown") if cam else "brown", cam,
                                       None if cam is None else cal.mounts[mount_name(n, cam)][2].values))
    return out, CalibrationCovariance.from_blocks(cal.covariance)


def stations_from_result(result, station_camera: dict) -> tuple[list, CalibrationCovariance]:
    """Stations (``station_camera``: station -> camera name or None) and the *joint* covariance of their
    estimated parameters from a :class:`~theograph.result.Result`."""
    prob = result.problem
    out, names = [], []
    for s, cam in station_camera.items():
        v = prob[s]
        if v.kind != "station":
            raise InputError(f"{s!r} is a {v.kind}, not a station")
        c = prob[cam] if cam else None
        mt = mount_name(s, cam) if cam else None
        out.append(IntersectionStation(s, prob.value(s).copy(), None if c is None else prob.value(cam).copy(),
                                       c.distortion if c is not None else "brown", cam,
                                       None if mt is None else prob.value(mt).copy()))
        names += [s] + ([mt, cam] if cam else [])
    names = [n for n in dict.fromkeys(names) if prob[n].dim]
    labels, C = result.joint_covariance(names)
    return out, CalibrationCovariance(list(labels), C)


@dataclass
class Intersection:
    """Intersected targets: ``points`` (T, 3) world m, ``cov`` (T, 3, 3) m^2 (measurement + calibration if
    propagated), ``cov_measurement`` and ``cov_calibration`` (None when neglected) separately,
    ``chi2`` (T,) of the whitened residuals, ``dof`` (T,) = 2 n_obs - 3, ``n_obs`` (T,), ``converged``
    (T,); ``sensitivity`` (T, 3, n_cal) d point / d calibration over ``calibration_labels`` when asked."""

    points: np.ndarray
    cov: np.ndarray
    cov_measurement: np.ndarray
    cov_calibration: np.ndarray | None
    chi2: np.ndarray
    dof: np.ndarray
    n_obs: np.ndarray
    converged: np.ndarray
    iterations: int
    calibration: str
    seconds: float
    sensitivity: np.ndarray | None = None
    calibration_labels: list | None = None

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviations (T, 3) m."""
        return np.sqrt(np.diagonal(self.cov, axis1=1, axis2=2))


# ----- fast fixed-station kernel -------------------------------------------------------------------
# Arrays are component-major for speed: vectors (3, n), matrices (3, 3, n), Jacobians (2, 3, n).
def _trig_decomposition(rot):
    """Constant matrices (C, S, O) with rot(-t) = C cos t + S sin t + O for an axis rotation of
    :mod:`theograph.rotations` (so the convention is taken from there, not re-derived here)."""
    f0, fpi, fhalf = rot(-0.0), rot(-np.pi), rot(-np.pi / 2)
    O = 0.5 * (f0 + fpi)
    return 0.5 * (f0 - fpi), fhalf - O, O


_ZC, _ZS, _Z1 = _trig_decomposition(lambda t: rot_z(t))
_XC, _XS, _X1 = _trig_decomposition(lambda t: rot_x(-t))  # rot_x(+E) = XC cos E + XS sin E + X1


class _Kernel:
    """One station's constant part of the rotation chain (docs/conventions.md), expanded in the
    readings: ``R(A, E) = sum_ab K_ab a(A) b(E)`` with a in (cos A, sin A, 1), b in (cos E, sin E, 1)."""

    def __init__(self, st: IntersectionStation):
        s = st.station
        self.st = st
        U = world_from_station(s[None])[0]  # R_world_station
        V = rot_y(s[_S["trunnion_tilt"]])
        Wt = rot_z(-s[_S["collimation"]]) @ R_ALIDADE_TELESCOPE
        self.centre = s[[_S["x"], _S["y"], _S["z"]]].copy()
        self.axis_A = -U[:, 2]  # the alidade turns by -A about the station's vertical axis
        if st.is_camera:
            mt = st.mount
            Rtc = exp_so3(mt[[_M["mount_pitch"], _M["mount_yaw"], _M["mount_roll"]]])
            Wp = Wt @ Rtc
            ecc_t = Wt @ mt[[_M["ecc_x"], _M["ecc_y"], _M["ecc_z"]]]
            c = st.camera
            self.f, self.asp = c[_C["focal_px"]], c[_C["aspect"]]
            self.cx, self.cy = c[_C["cx_px"]], c[_C["cy_px"]]
            self.coef = c[N_INTRINSICS:]
            self.distort = distortion_models.get(st.distortion).distort
        else:
            Wp, ecc_t = Wt, np.zeros(3)
        Ma = [U @ X @ V for X in (_ZC, _ZS, _Z1)]  # M = U rot_z(-A) V
        self.M_col0 = [m[:, 0] for m in Ma]  # the trunnion axis (world) = M e_x
        self.M_col1 = [m[:, 1] for m in Ma]  # axis of the trunnion tilt (world) = M e_y
        # world axes of the levelling rotations (rot_x(tilt_x) is applied after rot_z(-orientation))
        self.axis_tilt_x = rot_z(-s[_S["orientation"]])[:, 0]
        self.axis_tilt_y = U[:, 1]
        # collimation turns about -(M rot_x(E)) e_z = -R (Wp^T e_z)
        self.coll_w = Wp.T[:, 2].copy()
        if st.is_camera:
            self.Jr_mount = right_jacobian_so3(mt[[_M["mount_pitch"], _M["mount_yaw"], _M["mount_roll"]]])
            self.Rtc = Rtc
        # one matrix gives the pose from the basis a(A) b(E) (column 3 ia + ib): rows 0-8 R (row-major),
        # 9-11 the origin's offset from the centre, 12-14 the trunnion axis (world) per unit dE/d read;
        # terms below round-off (a theodolite's eccentricity) are left out
        self.W_pose = np.zeros((15, 9))
        for ia, Ka in enumerate(Ma):
            self.W_pose[12:, 3 * ia + 2] = self.M_col0[ia]
            for ib, Xb in enumerate((_XC, _XS, _X1)):
                K = Ka @ Xb
                KR = K @ Wp
                if np.any(np.abs(KR) > 1e-15):
                    self.W_pose[:9, 3 * ia + ib] = KR.reshape(9)
                Ko = K @ ecc_t
                if np.any(np.abs(Ko) > 1e-15):
                    self.W_pose[9:12, 3 * ia + ib] = Ko

    @property
    def is_camera(self) -> bool:
        return self.st.is_camera

    def poses(self, a, e):
        """(R (3,3,n), origin (3,n), axis_A (3,n), axis_E (3,n)) for raw readings a, e (n,)."""
        R, origin, axis_A, axis_E, self._last = _Batch([self], a.size).poses(a, e)
        return R, origin, axis_A, axis_E

    def calibration_jacobian(self, p, a, e, uv):
        """d residual / d [station (15), mount (6), camera (K)] (2, 21 + K, n) (only the station's 15 for a
        theodolite) at point p (3, n) for raw readings a, e (n,) and image points uv (2, n); columns in the
        order of :meth:`IntersectionStation.labels`."""
        pose = self.poses(a, e)
        return self._calibration_jacobian(p, pose, self._last, uv, False)[0]

    def _calibration_jacobian(self, p, pose, last: dict, uv, readings: bool, wanted=None, out=None):
        """:meth:`calibration_jacobian` at the ``pose`` :meth:`poses` gave (with what it kept, ``last``),
        and the residuals' d / d point and, with ``readings``, d / d readings (:meth:`residuals`).
        ``wanted`` (21 + K,) bool: the columns to compute (None: all); the others are left zero.  ``out``
        (2, 21 + K, n): the array to write into (None: a new one)."""
        R, origin, axis_A, axis_E = pose
        fa, dA, dE = last["fa"], last["dA"], last["dE"]
        n = p.shape[1]
        r, Jp, Jr = self.residuals(p, R, origin, axis_A, axis_E, uv, {}, readings)
        n_cols = len(self.st.labels())
        if out is None:
            out = np.zeros((2, n_cols, n))
        else:
            out.fill(0.0)
        want = np.ones(n_cols, bool) if wanted is None else np.asarray(wanted, bool)

        def turn(axis, centre=self.centre):  # d r / d angle of the pose turning about axis (3, n) through centre
            dc = p - centre[:, None]
            u = np.stack([axis[1] * dc[2] - axis[2] * dc[1], axis[2] * dc[0] - axis[0] * dc[2],
                          axis[0] * dc[1] - axis[1] * dc[0]])
            return -(Jp[:, 0] * u[0] + Jp[:, 1] * u[1] + Jp[:, 2] * u[2])

        def any_of(names, index=_S, offset=0):
            return any(want[offset + index[q]] for q in names)

        ones = np.ones(n)
        for k, name in enumerate(("x", "y", "z")):
            if want[_S[name]]:
                out[:, _S[name]] = -Jp[:, k]
        if want[_S["orientation"]]:
            out[:, _S["orientation"]] = turn(np.array([0.0, 0.0, -1.0])[:, None] * ones)
        if want[_S["tilt_x"]]:
            out[:, _S["tilt_x"]] = turn(self.axis_tilt_x[:, None] * ones)
        if want[_S["tilt_y"]]:
            out[:, _S["tilt_y"]] = turn(self.axis_tilt_y[:, None] * ones)
        if want[_S["trunnion_tilt"]]:
            out[:, _S["trunnion_tilt"]] = turn(self.M_col1[0][:, None] * fa[0] + self.M_col1[1][:, None] * fa[1]
                                              + self.M_col1[2][:, None])
        if want[_S["collimation"]]:
            out[:, _S["collimation"]] = turn(-(R[:, 0] * self.coll_w[0] + R[:, 1] * self.coll_w[1]
                                               + R[:, 2] * self.coll_w[2]))
        if any_of(_A_TERMS):
            dr_A = turn(self.axis_A[:, None] * ones)  # per radian of corrected A
            for name in _A_TERMS:
                out[:, _S[name]] = dr_A * dA[name]
        if any_of(_E_TERMS):
            dr_E = turn(self.M_col0[0][:, None] * fa[0] + self.M_col0[1][:, None] * fa[1] + self.M_col0[2][:, None])
            for name in _E_TERMS:
                out[:, _S[name]] = dr_E * dE[name]
        if self.st.is_camera and np.any(want[N_STATION:]):
            om = N_STATION  # the mount's columns
            o = N_STATION + N_MOUNT  # the camera's columns
            d = p - origin
            q = np.stack([R[0, i] * d[0] + R[1, i] * d[1] + R[2, i] * d[2] for i in range(3)])
            if np.any(want[om:o]):
                # d r / d q (camera frame) = Jp R
                Jq = np.stack([sum(Jp[:, k] * R[k, j] for k in range(3)) for j in range(3)], axis=1)  # (2, 3, n)
                for k, name in enumerate(("mount_pitch", "mount_yaw", "mount_roll")):
                    if not want[om + _M[name]]:
                        continue
                    v = self.Jr_mount[:, k]
                    dq = np.stack([q[1] * v[2] - q[2] * v[1], q[2] * v[0] - q[0] * v[2], q[0] * v[1] - q[1] * v[0]])
                    out[:, om + _M[name]] = Jq[:, 0] * dq[0] + Jq[:, 1] * dq[1] + Jq[:, 2] * dq[2]
                for k, name in enumerate(("ecc_x", "ecc_y", "ecc_z")):
                    if not want[om + _M[name]]:
                        continue
                    dq = -self.Rtc.T[:, k]  # p_world_camera moves by R_world_telescope e_k
                    out[:, om + _M[name]] = Jq[:, 0] * dq[0] + Jq[:, 1] * dq[1] + Jq[:, 2] * dq[2]
            xn = np.stack([q[0] / q[2], q[1] / q[2]], axis=-1)
            coefficients = bool(np.any(want[o + N_INTRINSICS:]))
            xd, _, Jc = self.distort(xn, self.coef, coefficients)
            fy = self.f * self.asp
            out[0, o + _C["focal_px"]] = xd[:, 0]
            out[1, o + _C["focal_px"]] = self.asp * xd[:, 1]
            out[1, o + _C["aspect"]] = self.f * xd[:, 1]
            out[0, o + _C["cx_px"]] = 1.0
            out[1, o + _C["cy_px"]] = 1.0
            if coefficients:
                for i in range(self.coef.size):
                    out[0, o + N_INTRINSICS + i] = self.f * Jc[:, 0, i]
                    out[1, o + N_INTRINSICS + i] = fy * Jc[:, 1, i]
        return out, Jp, Jr

    def rays(self, R, uv):
        """Unit ray directions (3, n) of image points uv (2, n) (cameras) or lines of sight."""
        return _Batch([self], uv.shape[1]).rays(R, uv)

    def residuals(self, p, R, origin, axis_A, axis_E, uv, cache: dict, readings: bool):
        """Residual (2, n) (px or rad), d residual / d point (2, 3, n), d residual / d raw readings
        (2, 2, n) or None (:meth:`_Batch.residuals`)."""
        # the station's own batch for this n, kept from the last call (taken out while in use: a concurrent
        # call builds its own); its results are fresh copies only where the caller keeps them
        b = self.__dict__.pop("_own_batch", None)
        if b is None or b.n != p.shape[1]:
            b = _Batch([self], p.shape[1])
        try:
            r, Jp, Jr = b.residuals(p, R, origin, axis_A, axis_E, uv, cache, readings)
            return r.copy(), Jp.copy(), Jr
        finally:
            if p.shape[1] <= 65536:  # (a chunk's worth: larger work arrays are not kept)
                self._own_batch = b


class _Batch:
    """Stations of one kind (cameras of one distortion model, or theodolites) observing a chunk of n
    target-epochs, taken together so that one numpy operation serves them all: station i's n observations
    are columns i n ... (i + 1) n - 1 of every (..., s n) array, and the stations' constants are repeated
    to match (for one station they stay (..., 1) and broadcast)."""

    def __init__(self, kernels: list, n: int, index=None):
        self.kernels = kernels
        self.index = index  # the stations' positions in intersect()'s list
        self.s, self.n = len(kernels), n
        self.m = self.s * n
        k0 = kernels[0]
        self.is_camera = k0.is_camera

        def per_obs(values):  # (..., s) per-station constants -> (..., s n) (or (..., 1) for one station)
            values = np.asarray(values, float)
            return values if self.s == 1 else np.repeat(values, n, axis=-1)

        self.per_obs = per_obs
        self._buffers = {}
        self.centre = per_obs(np.stack([k.centre for k in kernels], axis=1))  # (3, m)
        self.axis_A = per_obs(np.stack([k.axis_A for k in kernels], axis=1))
        # (s, 1, 15): broadcasts against the (s, n) readings in corrected_readings
        self.station_rows = np.stack([k.st.station for k in kernels])[:, None, :]
        if self.is_camera:
            self.f = per_obs([k.f for k in kernels])
            self.asp = per_obs([k.asp for k in kernels])
            self.cx = per_obs([k.cx for k in kernels])
            self.cy = per_obs([k.cy for k in kernels])
            # (m, K), a view of (K, m): each coefficient's column is contiguous for the distortion model
            self.coef = per_obs(np.stack([k.coef for k in kernels], axis=1)).T
            self.fxy = np.stack([self.f, self.f * self.asp])  # (2, m) px per unit of the image plane
            self.cxy = np.stack([self.cx, self.cy])  # (2, m) principal point px
            self.distort = k0.distort

    def buffer(self, name: str, shape: tuple) -> np.ndarray:
        """Work array ``name`` (uninitialised), kept with the batch: a batch that intersect() keeps between
        calls reuses its memory (fresh pages cost more than the arithmetic on them).  A result in a
        buffer is valid until the batch's next call of the same method."""
        out = self._buffers.get(name)
        if out is None or out.shape != shape:
            out = self._buffers[name] = np.empty(shape)
        return out

    def poses(self, a, e, columns=None, axes=True):
        """(R (3,3,m), origin (3,m), axis_A (3,m), axis_E (3,m), kept) for raw readings a, e (s, n) (or (n,)
        for one station); ``kept`` holds what :meth:`_Kernel._calibration_jacobian` needs (the
        trigonometry of the corrected A and the readings' derivatives over the station parameters
        ``columns`` (15,) bool, None: all; see :func:`_reading_columns`).  ``axes=False``: the axes
        (which only the reading noise needs) are None."""
        m, n = self.m, self.n
        sn = (self.s, n)
        A, E, dA, dE = corrected_readings(self.station_rows, np.reshape(a, sn), np.reshape(e, sn), columns)
        # (m,) each, as the observations are laid out (a constant of a station repeated over its n)
        dA, dE = ({q: np.broadcast_to(v, sn).reshape(m) for q, v in d.items()} for d in (dA, dE))
        AE = self.buffer("AE", (2, m))
        AE[0], AE[1] = A.reshape(m), E.reshape(m)
        # (cos, sin, 1) of A and E: row k of trig[:, 0] (= fa) and of trig[:, 1] (= fb)
        trig = self.buffer("trig", (3, 2, m))
        cos_sin(AE, trig[0], trig[1])
        trig[2] = 1.0
        fa, fb = trig[:, 0], trig[:, 1]
        B = np.multiply(fa[:, None], fb[None], out=self.buffer("basis", (3, 3, m))).reshape(9, m)
        rows = 15 if axes else 12
        Y = self.buffer("pose", (rows, m))
        with single_threaded():  # thin products: BLAS's threads cost far more than they save
            for i, k in enumerate(self.kernels):
                np.matmul(k.W_pose[:rows], B[:, i * n:(i + 1) * n], out=Y[:, i * n:(i + 1) * n])
        R = Y[:9].reshape(3, 3, m)
        origin = np.add(Y[9:12], self.centre, out=Y[9:12])
        axis_A = axis_E = None
        if axes:
            axis_E = np.multiply(Y[12:], dE["read"], out=Y[12:])
            axis_A = np.multiply(self.axis_A, dA["read"], out=self.buffer("axis_A", (3, m)))
        return R, origin, axis_A, axis_E, dict(fa=(fa[0], fa[1], None), dA=dA, dE=dE)

    def station(self, i, pose, kept, uv):
        """Station i's part of a :meth:`poses` result (``pose`` its first four, ``kept`` the fifth) and of
        the image points ``uv`` (2, m)."""
        if self.s == 1:
            return pose, kept, uv
        return _observations(pose, kept, uv, slice(i * self.n, (i + 1) * self.n))

    def rays(self, R, uv):
        """Unit ray directions (3, n) of image points uv (2, n) (cameras) or lines of sight."""
        if not self.is_camera:
            return R[:, 2]
        m = uv.shape[1]
        xd = np.subtract(uv, self.cxy, out=self.buffer("ray_xd", (2, m)))
        xd = np.divide(xd, self.fxy, out=xd).T  # (m, 2)
        xn = xd
        for _ in range(2):  # invert the distortion by fixed-point iteration (good enough for a start)
            x, _, _ = self.distort(xn, self.coef, False)
            dx = np.subtract(x, xd, out=self.buffer("ray_dx", (2, m)).T)
            xn = np.subtract(xn, dx, out=self.buffer("ray_xn", (2, m)).T)
        d = np.multiply(R[:, 0], xn[:, 0], out=self.buffer("ray", (3, m)))
        d += R[:, 1] * xn[:, 1]
        d += R[:, 2]
        d /= np.sqrt(np.sum(d * d, axis=0))
        return d

    def residuals(self, p, R, origin, axis_A, axis_E, uv, cache: dict, readings: bool):
        """Residual (2, m) (px or rad), d residual / d point (2, 3, m), d residual / d raw readings
        (2, 2, m) or None, for the batch's m = s n observations (points ``p`` (3, m)), in its work arrays.
        ``cache`` keeps the distortion Jacobian scaled by the focal lengths (``fJx``, px per normalised
        unit) of the first call (it hardly changes over the few millimetres the point moves; the residual
        itself is always exact)."""
        shape = p.shape
        d = np.subtract(p, origin, out=self.buffer("d", shape))
        q = np.einsum("jim,jm->im", R, d, out=self.buffer("q", shape))  # R^T d
        z = np.where(q[2] > 0, q[2], np.nan)  # behind the camera: this target-epoch fails
        Jq = self.buffer("Jq", (2, 3, z.size))
        if self.is_camera:
            xn = np.divide(q[:2], z, out=self.buffer("xn", (2, z.size))).T  # (m, 2)
            fJx = cache.get("fJx")
            if fJx is None:
                xd, Jx, _ = self.distort(xn, self.coef, True, False)
                Jx = Jx.transpose(1, 2, 0)  # (2, 2, m)
                cache["fJx"] = fJx = (self.fxy * Jx[:, 0], self.fxy * Jx[:, 1])  # d px / d xn, (2, m) each
            else:
                xd, _, _ = self.distort(xn, self.coef, False)
            r = np.multiply(self.fxy, xd.T, out=self.buffer("r", (2, z.size)))
            r += self.cxy
            r -= uv
            a0 = np.divide(fJx[0], z, out=Jq[:, 0])
            a1 = np.divide(fJx[1], z, out=Jq[:, 1])
            Jz = np.multiply(a0, xn[:, 0], out=Jq[:, 2])
            Jz += a1 * xn[:, 1]
            np.negative(Jz, out=Jz)
        else:
            qx, qy = q[0], q[1]
            r = np.stack([np.arctan2(qx, z), np.arctan2(-qy, z)])
            dx = qx * qx + z * z
            dy = qy * qy + z * z
            Jq[0, 0], Jq[0, 1], Jq[0, 2] = z / dx, 0.0, -qx / dx
            Jq[1, 0], Jq[1, 1], Jq[1, 2] = 0.0, -z / dy, qy / dy
        # d q / d p = R^T, so d r / d p_k = sum_j Jq_j R[k, j]
        Jp = np.einsum("ijm,kjm->ikm", Jq, R, out=self.buffer("Jp", Jq.shape))
        if not readings:
            return r, Jp, None
        dc = p - self.centre
        Jr = np.empty((2, 2, z.size))
        for j, ax in enumerate((axis_A, axis_E)):
            u = np.stack([ax[1] * dc[2] - ax[2] * dc[1], ax[2] * dc[0] - ax[0] * dc[2], ax[0] * dc[1] - ax[1] * dc[0]])
            # the pose turns about ax through the rotation centre: d q = -R^T (ax x (p - centre))
            Jr[:, j] = -(Jp[:, 0] * u[0] + Jp[:, 1] * u[1] + Jp[:, 2] * u[2])
        return r, Jp, Jr



def _observations(pose, kept, uv, at):
    """The observations ``at`` (a slice or indices of the last axis) of a :meth:`_Batch.poses` result
    (``pose`` its first four, whose None stay None; ``kept`` the fifth) and of the image points ``uv`` (2, m)."""
    def part(x):
        return None if x is None else x[..., at]

    kept = {"fa": tuple(map(part, kept["fa"])), "dA": {q: part(v) for q, v in kept["dA"].items()},
            "dE": {q: part(v) for q, v in kept["dE"].items()}}
    return tuple(map(part, pose)), kept, part(uv)


def _kernel(st: IntersectionStation) -> _Kernel:
    """The station's kernel, cached on the station object while its parameters do not change."""
    key = (st.station.tobytes(), None if st.camera is None else st.camera.tobytes(), st.distortion,
           None if st.mount is None else st.mount.tobytes())
    cached = getattr(st, "_kernel_cache", None)
    if cached is None or cached[0] != key:
        cached = (key, _Kernel(st))
        st._kernel_cache = cached
    return cached[1]


def line_of_sight(station: IntersectionStation, a_rad, e_rad, uv_px, p_world):
    """One station's lines of sight and their sensitivities, for single-ray use (a tracker's epochs seen by
    one station).  ``a_rad``, ``e_rad`` (n,) raw readings, ``uv_px`` (n, 2) image points (ignored for a
    theodolite), ``p_world`` (n, 3) m a point near the target (where the Jacobians are evaluated).

    Returns ``(origin (n, 3) m, direction (n, 3) unit, world; residual (n, 2) px (rad for a theodolite) of
    ``p_world``: projected - observed; J_point (n, 2, 3) px/m: d residual / d point; J_read (n, 2, 2)
    px/rad: d residual / d raw readings (a, e))``.
    The direction is the starting ray of :func:`intersect` (distortion inverted by fixed-point steps)."""
    k = _kernel(station)
    a = np.asarray(a_rad, float).reshape(-1)
    e = np.asarray(e_rad, float).reshape(-1)
    n = a.size
    uv = (np.asarray(uv_px, float).reshape(n, 2).T if station.is_camera else np.zeros((2, n)))
    p = np.asarray(p_world, float).reshape(n, 3).T
    b = _Batch([k], n)  # one batch for the poses, the rays and the residuals (the results copied out of it)
    R, origin, axis_A, axis_E, _ = b.poses(a, e)
    d = b.rays(R, uv)
    r, Jp, Jr = b.residuals(p, R, origin, axis_A, axis_E, uv, {}, True)
    return (origin.T.copy(), d.T.copy(), r.T.copy(), np.moveaxis(Jp, 2, 0).copy(),
            np.moveaxis(Jr, 2, 0).copy())


# the upper triangle of a symmetric 3x3 matrix row by row (a b c; d e; f), and where each of the nine
# entries is in it
_UPPER_K, _UPPER_L = np.triu_indices(3)
_FULL_FROM_UPPER = np.array([0, 1, 2, 1, 3, 4, 2, 4, 5])
# the cofactors A..F of (a b c; b d e; c e f) as x0 x1 - x2 x3 over its upper triangle
_COFACTORS = np.array([[3, 5, 4, 4], [2, 4, 1, 5], [1, 4, 2, 3], [0, 5, 2, 2], [1, 2, 0, 4], [0, 3, 1, 1]]).T


def _inv3_sym(N, work=None):
    """Inverses (3, 3, n) of symmetric 3x3 matrices (3, 3, n) by cofactors (NaN where singular); ``work``
    as :func:`_accumulate`'s (the result is its work array 'inverse')."""
    if work is None:
        def work(name, shape):
            return np.empty(shape)
    n = N.shape[-1]
    U = N[_UPPER_K, _UPPER_L]  # (6, n): a b c d e f
    x, y = work("cofactor_x", (6, n)), work("cofactor_y", (6, n))
    np.multiply(U.take(_COFACTORS[0], axis=0, out=x), U.take(_COFACTORS[1], axis=0, out=y), out=x)
    y = np.multiply(U.take(_COFACTORS[2], axis=0, out=y), U[_COFACTORS[3]], out=y)
    cof = np.subtract(x, y, out=x)  # (6, n): A B C D E F
    a, d, f = U[0], U[3], U[5]
    det = a * cof[0] + U[1] * cof[1] + U[2] * cof[2]
    scale = np.maximum(np.abs(a * d * f), 1e-300)
    det = np.where(np.abs(det) > 1e-13 * scale, det, np.nan)
    cof *= 1.0 / det
    return cof.take(_FULL_FROM_UPPER, axis=0, out=work("inverse", (9, n))).reshape((3, 3) + det.shape)


def _precision(Jr, sig_px2, var_a, var_e, is_camera, n):
    """2x2 precision (p00, p01, p11) (n,) of the observations: pixel noise plus reading noise."""
    if Jr is None:
        w = np.full(n, 1.0 / sig_px2)
        return w, np.zeros(n), w
    s00 = Jr[0, 0] ** 2 * var_a + Jr[0, 1] ** 2 * var_e
    s01 = Jr[0, 0] * Jr[1, 0] * var_a + Jr[0, 1] * Jr[1, 1] * var_e
    s11 = Jr[1, 0] ** 2 * var_a + Jr[1, 1] ** 2 * var_e
    if is_camera:
        s00 = s00 + sig_px2
        s11 = s11 + sig_px2
    det = s00 * s11 - s01 * s01
    return s11 / det, -s01 / det, s00 / det


def _tiled(p, s, out):
    """The points p (3, n) repeated for s stations laid end to end (:class:`_Batch`), into ``out`` (3, s n)."""
    np.copyto(out.reshape(3, s, p.shape[1]), p[:, None])
    return out


def _any_per_epoch(x, s):
    """Per target-epoch (n,) whether any of the s stations' observations x (s n,) bool, laid end to end
    (:class:`_Batch`), is set."""
    return x if s == 1 else x.reshape(s, -1).any(axis=0)


def _ray_normals(d, o, w, s, work):
    """The normal equations ``A p = b`` of the rays' intersection, sum_k w_k (I - d_k d_k^T) (p - o_k) = 0
    over the s stations' rays (directions ``d`` (3, s n) unit, origins ``o`` (3, s n), laid end to end as in
    :class:`_Batch`) of each target-epoch: ``A`` (3, 3, n), ``b`` (3, n); ``w`` (s n,) weights (0 for
    missing; None: all 1); ``work`` as :func:`_accumulate`'s.  Each sum over the stations is one einsum."""
    m = d.shape[1]
    n = m // s
    wd = d if w is None else np.multiply(d, w, out=work("ray_wd", (3, m)))
    d3, wd3, o3 = d.reshape(3, s, n), wd.reshape(3, s, n), o.reshape(3, s, n)
    A = np.einsum("ksn,lsn->kln", wd3, d3, out=work("rays_epoch", (3, 3, n)))  # sum w d d^T
    np.negative(A, out=A)
    w_sum = float(s) if w is None else w.reshape(s, n).sum(axis=0)
    for k in range(3):
        A[k, k] += w_sum
    d_o = np.einsum("ksn,ksn->sn", d3, o3, out=work("ray_d_o", (s, n)))  # d . o per ray
    b = np.einsum("ksn,sn->kn", wd3, d_o, out=work("rays_rhs_epoch", (3, n)))  # sum w d (d . o)
    w_o = o3.sum(axis=1) if w is None else np.einsum("ksn,sn->kn", o3, w.reshape(s, n))  # sum w o
    return A, np.subtract(w_o, b, out=b)


def _accumulate(N, g, chi, J, P, r, w, s=1, work=None, add=True):
    """Add J^T P J, J^T P r, r^T P r of observations weighted by ``w`` (s n,) (0 for missing; None: all 1)
    in place (``add=False``: write them), the observations of s stations laid end to end (:class:`_Batch`)
    summed per target-epoch.  ``P`` (p00, p01, p11) as :func:`_precision` gives it, or (p, None, p) for
    p I; ``work`` a :meth:`_Batch.buffer` for the work arrays, or None.
    Returns whether every term was finite (so were the residuals, of the missing observations too)."""
    if P[1] is None:  # uncorrelated components of equal weight (pixel noise alone)
        p00 = p11 = P[0] if w is None else P[0] * w
        p01 = None
    else:
        p00, p01, p11 = P if w is None else (x * w for x in P)
    if work is None:
        def work(name, shape):
            return np.empty(shape)
    out = (N, g, chi) if not add else (work("N_add", N.shape), work("g_add", g.shape), work("chi_add", chi.shape))
    _normal_equations(out, J, p00, p01, p11, r, s, work)
    # every input enters a term as a factor, so a missing observation's NaN shows in its epoch's sums: then
    # again with the missing zeroed (the finite ones are left as they are)
    finite = bool(np.isfinite(out[0].sum() + out[1].sum() + out[2].sum()))
    if not finite:
        _normal_equations(out, np.nan_to_num(J), np.nan_to_num(p00), None if p01 is None else np.nan_to_num(p01),
                          np.nan_to_num(p11), np.nan_to_num(r), s, work)
    if add:
        N += out[0]
        g += out[1]
        chi += out[2]
    return finite


def _normal_equations(out, J, p00, p01, p11, r, s, work):
    """J^T P J (3, 3, n), J^T P r (3, n), r^T P r (n,) into ``out`` (their three arrays), summed over the
    s stations' observations of each target-epoch, for Jacobians ``J`` (2, 3, s n) and residuals ``r``
    (2, s n) (``work`` as :func:`_accumulate`'s).  Each sum over the two residual components and the
    stations is one einsum: no per-observation products are stored."""
    m = r.shape[1]
    PJ, Pr = work("PJ", (2, 3, m)), work("Pr", (2, m))
    if p01 is None:  # p00 = p11
        np.multiply(J, p00, out=PJ)
        np.multiply(r, p00, out=Pr)
    else:
        PJ[0] = p00 * J[0] + p01 * J[1]
        PJ[1] = p01 * J[0] + p11 * J[1]
        Pr[0] = p00 * r[0] + p01 * r[1]
        Pr[1] = p01 * r[0] + p11 * r[1]
    n = m // s
    J4, PJ4 = J.reshape(2, 3, s, n), PJ.reshape(2, 3, s, n)
    np.einsum("iksn,ilsn->kln", J4, PJ4, out=out[0])
    np.einsum("iksn,isn->kn", PJ4, r.reshape(2, s, n), out=out[1])
    np.einsum("isn,isn->n", Pr.reshape(2, s, n), r.reshape(2, s, n), out=out[2])


def _reading_columns(wanted):
    """The station parameters (15,) bool whose reading derivatives :meth:`_Batch.poses` must give for the
    calibration Jacobian columns ``wanted`` (15,) bool: all of a circle's terms when one of them is wanted
    (:meth:`_Kernel._calibration_jacobian` takes them together)."""
    out = np.zeros(N_STATION, bool)
    for terms in (_A_TERMS, _E_TERMS):
        if any(wanted[_S[q]] for q in terms):
            out[[_S[q] for q in terms]] = True
    return out


def _batch_of(kernels, index, n, sig_px, sig_read) -> _Batch:
    """The :class:`_Batch` of the stations ``index`` for chunks of n target-epochs, with their noise:
    ``var_px`` (px^2), ``var_a``, ``var_e`` (rad^2) per observation and ``readings`` (whether the reading
    noise enters)."""
    b = _Batch([kernels[j] for j in index], n, index)
    b.var_px = b.per_obs(sig_px[index] ** 2)
    b.w_px = 1.0 / b.var_px
    b.var_a = b.per_obs(sig_read[index, 0] ** 2)
    b.var_e = b.per_obs(sig_read[index, 1] ** 2)
    b.readings = bool(np.any(sig_read[index] > 0))
    return b


def intersect(stations, a_rad, e_rad, uv_px=None, *, mask=None, sigma_px=0.5, sigma_read_rad=0.0,
              calibration: str = "neglect", calibration_covariance: CalibrationCovariance | None = None,
              max_iterations: int = 10, tol_sigma: float = 1e-3, tol_m: float = 1e-12, chunk: int = 4096,
              return_sensitivity: bool = False) -> Intersection:
    """Intersect T target-epochs observed by S ``stations``.

    ``a_rad``, ``e_rad`` (T, S) raw encoder readings; ``uv_px`` (T, S, 2) image points (only used for
    camera stations; may be None when every station is a theodolite); ``mask`` (T, S) which observations
    exist (default: where the readings, and for cameras the pixels, are finite); ``sigma_px`` scalar or
    (S,); ``sigma_read_rad`` scalar, (2,), (S,) or (S, 2) encoder noise (A, E).  ``calibration``:
    'neglect' or 'propagate' (needs ``calibration_covariance``).  Target-epochs seen fewer than twice,
    or whose rays do not intersect, get NaN.  Gauss-Newton stops for a target-epoch when its last step is
    below ``tol_sigma`` of its own standard deviation (step^T N step < tol_sigma^2) or below ``tol_m``.
    ``chunk`` target-epochs are solved at a time: a few thousand keep the temporaries small enough to reuse
    the memory the process already has, where fresh pages cost more than the arithmetic on them (a
    target-epoch that converges before others of its chunk keeps its point; its covariance is then evaluated
    there once more).  The stations' constants and work arrays are kept on the first station for the next
    call with the same stations and noise.
    """
    t0 = time.perf_counter()
    stations = list(stations)
    S = len(stations)
    a = np.asarray(a_rad, float)
    e = np.asarray(e_rad, float)
    if a.ndim == 1 and S == 1:
        a, e = a[:, None], e[:, None]
    if a.ndim != 2 or a.shape[1] != S or e.shape != a.shape:
        raise InputError(f"readings must have shape (T, {S}) for {S} stations, got {a.shape} and {e.shape}")
    T = a.shape[0]
    cams = [s.is_camera for s in stations]
    if any(cams):
        if uv_px is None:
            raise InputError("camera stations need image points uv_px (T, S, 2)")
        uv = np.asarray(uv_px, float)
        if uv.shape != (T, S, 2):
            raise InputError(f"uv_px must have shape ({T}, {S}, 2), got {uv.shape}")
    else:
        uv = np.zeros((T, S, 2))
    if mask is None:
        mask = np.isfinite(a) & np.isfinite(e)
        if any(cams):
            finite_uv = np.isfinite(uv)
            finite_uv = finite_uv[..., 0] & finite_uv[..., 1]
            mask &= finite_uv if all(cams) else finite_uv | ~np.array(cams, bool)
    mask = np.asarray(mask, bool)
    if mask.shape != (T, S):
        raise InputError(f"mask must have shape ({T}, {S}), got {mask.shape}")
    if calibration not in ("neglect", "propagate"):
        raise InputError(f"calibration must be 'neglect' or 'propagate', got {calibration!r}")
    if calibration == "propagate" and calibration_covariance is None:
        raise InputError("calibration='propagate' needs calibration_covariance (from a result or result file)")
    sig_px = np.broadcast_to(np.asarray(sigma_px, float), (S,))
    sr = np.asarray(sigma_read_rad, float)
    sig_read = (np.broadcast_to(sr, (S, 2)) if sr.ndim < 2 and sr.shape != (S,) else
                np.broadcast_to(sr[:, None], (S, 2)) if sr.shape == (S,) else np.broadcast_to(sr, (S, 2)))
    if any(cams) and np.any(sig_px[np.array(cams, bool)] <= 0):
        raise InputError(f"sigma_px must be positive, got {sigma_px!r}")
    if not all(cams) and np.any(np.all(sig_read[~np.array(cams, bool)] == 0, axis=1)):
        raise InputError("theodolite stations need a positive sigma_read_rad (their only noise)")
    kernels = [_kernel(s) for s in stations]
    with_read = (sig_read > 0).any(axis=1).tolist()
    cal_cols = None
    if calibration == "propagate":
        cc = calibration_covariance
        pos = {lab: i for i, lab in enumerate(cc.labels)}
        labels_of = [s.labels() for s in stations]
        cal_cols = [[(k, pos[lab]) for k, lab in enumerate(labs) if lab in pos] for labs in labels_of]
        # per station, the parameters the covariance has (the others are exact)
        wanted_of = [np.zeros(len(labs), bool) for labs in labels_of]
        for wanted, cols in zip(wanted_of, cal_cols):
            wanted[[c for c, _ in cols]] = True
        if not any(cal_cols):
            raise InputError("the calibration covariance names none of the stations' parameters; labels look "
                             f"like {cc.labels[:3]}, expected e.g. {stations[0].labels()[:2]}")
        # the one exception to CalibrationCovariance.propagate: here G is built component-major (3, n_cal, n)
        # for speed, and Sigma is used as it is there (symmetrised, not factored)
        Scal = 0.5 * (cc.matrix + cc.matrix.T)
    # every chunk writes all of its rows (NaN where it fails)
    pts = np.empty((T, 3))
    cov_m = np.empty((T, 3, 3))
    cov_c = np.empty((T, 3, 3)) if calibration == "propagate" else None
    sens = np.empty((T, 3, len(calibration_covariance.labels))) if (
        return_sensitivity and calibration == "propagate") else None
    chi2 = np.empty(T)
    conv = np.zeros(T, bool)
    # per epoch, station by station: a bool sum along the short axis costs several times more
    n_obs = mask[:, 0].astype(np.intp)
    for j in range(1, S):
        n_obs += mask[:, j]
    iters = 0
    # stations of one kind are solved together (_Batch): their observations end to end in one array
    kinds = {}
    for j, k in enumerate(kernels):
        kinds.setdefault((k.is_camera, k.st.distortion if k.is_camera else None, with_read[j]), []).append(j)
    # the reading derivatives the calibration Jacobian needs, per kind (none when neglected)
    columns = [_reading_columns(np.any([wanted_of[j][:N_STATION] for j in idx], axis=0)) if
               calibration == "propagate" else np.zeros(N_STATION, bool) for idx in kinds.values()]
    # chunk length -> the batches (the last chunk may be shorter), kept on the first station's kernel from
    # the last call with the same stations and noise: taken out while in use (a concurrent call builds its own)
    store = kernels[0].__dict__.setdefault("_kept_batches", {})
    key = (tuple(map(id, kernels)), tuple(map(tuple, kinds.values())), sig_px.tobytes(), sig_read.tobytes(),
           tuple(c.tobytes() for c in columns))
    batches_of, used = store.pop(key, {}), {}
    with single_threaded():  # thin products throughout: BLAS's threads cost far more than they save
        for c0 in range(0, T, chunk):
            sl = slice(c0, min(T, c0 + chunk))
            n = sl.stop - sl.start
            m = mask[sl]
            batches = used.get(n) or batches_of.get(n)
            if batches is None:
                batches = [_batch_of(kernels, idx, n, sig_px, sig_read) for idx in kinds.values()]
                for b, c in zip(batches, columns):
                    b.columns = c
            used[n] = batches
            Aray = bray = None
            work = []  # per batch: (pose, kept, image points, weights)
            for b in batches:
                cols = slice(None) if b.index == list(range(S)) else b.index
                mb = m[:, cols]  # (n, s)
                every = bool(mb.all())
                # missing observations: readings 0 and image points at the principal point, weight 0
                # (s, n) each, contiguous, in the batch's work arrays
                ab, eb = b.buffer("a_read", (b.s, n)), b.buffer("e_read", (b.s, n))
                if every:
                    ab[:], eb[:] = a[sl, cols].T, e[sl, cols].T
                else:
                    np.copyto(ab, 0.0)
                    np.copyto(eb, 0.0)
                    np.copyto(ab, a[sl, cols].T, where=mb.T)
                    np.copyto(eb, e[sl, cols].T, where=mb.T)
                w = None if every else mb.T.reshape(b.m).astype(float)  # None: all weights 1
                R, o, axA, axE, kept = b.poses(ab, eb, b.columns, b.readings)
                if b.is_camera:
                    uvb = uv[sl, cols] if every else np.where(mb[..., None], uv[sl, cols], b.cxy[:, ::b.n].T)
                    uvk = b.buffer("uv", (2, b.s, n))
                    uvk[:] = uvb.transpose(2, 1, 0)
                    uvb = uvk.reshape(2, b.m)
                else:
                    uvb = np.zeros((2, b.m))
                work.append(((R, o, axA, axE), kept if calibration == "propagate" else None, uvb, w))
                del kept  # (neglected calibration: its memory is free for what follows)
                A_b, b_b = _ray_normals(b.rays(R, uvb), o, w, b.s, b.buffer)
                Aray, bray = (A_b, b_b) if Aray is None else (Aray + A_b, bray + b_b)
            Ainv = _inv3_sym(Aray, batches[0].buffer)
            p = np.einsum("ijn,jn->in", Ainv, bray)
            ok = (n_obs[sl] >= 2) & np.isfinite(p).all(axis=0)
            if not ok.all():
                p = np.where(ok[None, :], p, 0.0)
            caches = [dict() for _ in batches]
            done = ~ok
            for it in range(max_iterations):
                N = batches[0].buffer("N", (3, 3, n))
                g = batches[0].buffer("g", (3, n))
                chi = np.empty(n)  # (returned)
                for i, (b, (pose, _, uvb, w), cache) in enumerate(zip(batches, work, caches)):
                    pb = p if b.s == 1 else _tiled(p, b.s, b.buffer("point", (3, b.m)))
                    r, Jp, Jr = b.residuals(pb, *pose, uvb, cache, b.readings)
                    P = (b.w_px, None, b.w_px) if Jr is None else _precision(Jr, b.var_px, b.var_a, b.var_e, b.is_camera,
                                                                                 b.m)
                    if not _accumulate(N, g, chi, Jp, P, r, w, b.s, b.buffer, add=i > 0):
                        bad_obs = ~np.isfinite(r[0] + r[1]) & (True if w is None else w > 0)
                        ok &= ~_any_per_epoch(bad_obs, b.s)
                Ninv = _inv3_sym(N, batches[0].buffer)
                # the step is -N^-1 g: subtracted, not negated (the tests below are even in it)
                step = np.einsum("ijn,jn->in", Ninv, g, out=batches[0].buffer("step", (3, n)))
                bad = ~np.isfinite(step).all(axis=0)
                stop = bad | done
                if stop.any():
                    step[:, stop] = 0.0
                p = p - step
                iters = max(iters, it + 1)
                # converged: the step is tiny against the point's own precision (or absolutely tiny)
                mahal = np.einsum("in,ijn,jn->n", step, N, step)
                small = (mahal <= tol_sigma**2) | (np.einsum("in,in->n", step, step) <= tol_m * tol_m)
                done = done | small | bad
                if done.all():
                    break
            # N (and chi2) were evaluated before the last step, which is below tol_m: a new evaluation would
            # change them by second-order amounts only.
            good = ok & np.isfinite(Ninv.reshape(9, n)).all(axis=0)
            conv[sl] = good & done
            pts[sl], cov_m[sl], chi2[sl] = p.T, Ninv.transpose(2, 0, 1), chi
            if not good.all():
                bad_epochs = np.flatnonzero(~good) + sl.start
                pts[bad_epochs], cov_m[bad_epochs], chi2[bad_epochs] = np.nan, np.nan, np.nan
            if calibration == "propagate":
                G = batches[0].buffer("G", (3, Scal.shape[0], n))  # d point / d calibration, component-major
                G.fill(0.0)
                place = {j: (b, i, wk) for b, wk in zip(batches, work) for i, j in enumerate(b.index)}
                for j, (k, cols) in enumerate(zip(kernels, cal_cols)):
                    if not cols:
                        continue
                    sel = np.flatnonzero(m[:, j] & good)
                    if sel.size == 0:
                        continue
                    # the poses of the solve, at the observations that count (the readings of the others
                    # were replaced by zeros there)
                    b, i, (pose_b, kept_b, uvb, _) = place[j]
                    pose, last, uvj = b.station(i, pose_b, kept_b, uvb)
                    if sel.size < n:
                        pose, last, uvj = _observations(pose, last, uvj, sel)
                    psel = p[:, sel] if sel.size < n else p
                    loc = np.array([c for c, _ in cols])
                    glob = np.array([g_ for _, g_ in cols])
                    Jcal, Jp_, Jread = k._calibration_jacobian(psel, pose, last, uvj, with_read[j], wanted_of[j],
                                                               b.buffer("Jcal", (2, wanted_of[j].size, sel.size)))
                    P = _precision(Jread, sig_px[j] ** 2, sig_read[j, 0] ** 2, sig_read[j, 1] ** 2, k.st.is_camera,
                                   sel.size)
                    # -N^-1 J_p^T P J_cal into the station's columns of G, the 3x2 product -N^-1 J_p^T P (M0, M1 its
                    # columns, (3, n) each) first: fewer operations than J_p^T P J_cal (3, p, n) first
                    if Jread is None:  # pixel noise alone: P = p I
                        PJ0, PJ1 = P[0] * Jp_[0], P[2] * Jp_[1]
                    else:
                        PJ0 = P[0] * Jp_[0] + P[1] * Jp_[1]
                        PJ1 = P[1] * Jp_[0] + P[2] * Jp_[1]
                    Ni = Ninv[:, :, sel] if sel.size < n else Ninv
                    M0 = Ni[:, 0] * PJ0[0] + Ni[:, 1] * PJ0[1] + Ni[:, 2] * PJ0[2]
                    M1 = Ni[:, 0] * PJ1[0] + Ni[:, 1] * PJ1[1] + Ni[:, 2] * PJ1[2]
                    contiguous = np.all(np.diff(loc) == 1)
                    Jc = Jcal[:, loc[0]:loc[-1] + 1] if contiguous else Jcal[:, loc]  # (2, p, n)
                    for i in range(3):  # (p, n) each
                        Gk = M0[i] * Jc[0] + M1[i] * Jc[1]
                        if sel.size == n and np.all(np.diff(glob) == 1):  # a slice, not a scatter
                            G[i, glob[0]:glob[-1] + 1] -= Gk
                        else:
                            G[i, glob[:, None], sel[None, :]] -= Gk
                # thin products, inside the chunk loop's single_threaded(): BLAS's threads cost more than they save
                SG = np.matmul(Scal, G, out=batches[0].buffer("SG", G.shape))  # (3, n_cal, n): Sigma G_i per i
                # G Sigma G^T per target-epoch, (3, 3, n), symmetric by construction of its halves' mean
                cc_ = np.einsum("ikn,jkn->ijn", G, SG)
                cc_ = 0.5 * (cc_ + np.swapaxes(cc_, 0, 1))
                cov_c[sl] = cc_.transpose(2, 0, 1)
                if sens is not None:
                    sens[sl] = G.transpose(2, 0, 1)
                if not good.all():
                    cov_c[bad_epochs] = np.nan
                    if sens is not None:
                        sens[bad_epochs] = np.nan
    while len(store) >= 2:  # the batches of two station sets at most (tens of MB at the default chunk)
        store.pop(next(iter(store)))
    store[key] = used  # the chunk lengths of this call only
    cov = cov_m + cov_c if cov_c is not None else cov_m
    return Intersection(pts, cov, cov_m, cov_c, chi2, 2 * n_obs - 3, n_obs, conv, iters, calibration,
                        time.perf_counter() - t0, sens,
                        list(calibration_covariance.labels) if sens is not None else None)


def ideal_camera(focal_px: float = 2500.0, cx_px: float = 640.0, cy_px: float = 512.0) -> np.ndarray:
    """A distortion-free camera vector (9,) of the Brown model for examples and tests."""
    return camera_parameters({"focal_px": focal_px, "cx_px": cx_px, "cy_px": cy_px}).values
