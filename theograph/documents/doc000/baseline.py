"""Document 000 (Yuan Yun et al., Acta Optica Sinica 32(7) 0715003, 2012): the quasi-concentric general
theodolite-camera -- the document's own imaging model and calibration method, reproduced faithfully in pure
numpy as a baseline (see docs/method-000.md for the equation map and the document's inconsistencies).

Frames are the document's, not theograph's (conversion to the rigorous model is done elsewhere):

- ``W``   world, **Y up**, X and Z horizontal, right-handed; points ``points_w`` (N, 3) in metres.
- ``W'``  W translated to the optical centre ``O_C`` (eq 3): ``X_W' = X_W - O_C``.
- ``G0``  virtual body frame of the turntable at zero encoder reading, ``G_i`` at reading (A, E) (eqs 16-18).
- ``C``   camera: z optical axis, x right, y down (after the axis swap ``R_I`` of eq 9); pixels u right, v down.

Rotation variables follow the house rule ``R_a_b`` (``p_a = R_a_b @ p_b``).  The document writes the same
matrices as ``R_{ba}`` ("X_C0 = R_{G0C0} X_G0"), so its ``R_{G0C0}`` is ``R_c0_g0`` here, its ``R_{G0Gi}`` is
``R_gi_g0``, its ``R_{W'G0}`` is ``R_g0_wp`` and its ``R`` of eq (15) is ``R_c_wp``.

Elementary rotations of eqs (6) and (9), written with :mod:`theograph.rotations`:
``R_a(t) = rot_y(t)`` (azimuth, "clockwise positive" seen from above), ``R_e(t) = rot_z(-t)`` (elevation, up
positive), ``R_rho(t) = rot_x(t)`` (roll about the optical axis before the axis swap).

Parameter vector (9,) in the document's order [F k A O_C] of eq (25), single focal length:
``(f [px], k [1], alpha, beta, gamma, rho [rad], O_cx, O_cy, O_cz [m])``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.documents._marquardt import a_posteriori_covariance, marquardt
from theograph.errors import GeometryError, InputError, ObservabilityError
from theograph.rotations import generator, nearest_rotation, rot_x, rot_y, rot_z, skew
from theograph.units import arcsec_from_rad, mm_from_m, wrap_pi

PARAM_NAMES = ("f", "k", "alpha", "beta", "gamma", "rho", "o_cx", "o_cy", "o_cz")
PARAM_UNITS = ("px", "1", "rad", "rad", "rad", "rad", "m", "m", "m")
N_PARAMS = len(PARAM_NAMES)

#: Axis swap of eq (9): camera z = auxiliary x (optical axis), camera y = -auxiliary y, camera x = auxiliary z.
#: A proper rotation (det +1): 180 deg about (1, 0, 1)/sqrt(2).
R_I = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])

#: One identification of the document's Y-up world with a z-up ENU frame (X_W east, Y_W up, Z_W south):
#: p_enu = R_ENU_DOCW @ p_w.  A document azimuth a (clockwise from +X_W) is then the ENU azimuth a + 90 deg
#: (clockwise from north) of :func:`theograph.rotations.direction_from_angles`; elevations are equal.
R_ENU_DOCW = rot_x(np.pi / 2.0)


# --------------------------------------------------------------------------------------------------------------
# Elementary rotations, eqs (6), (9), and their derivatives (eq 32)
# --------------------------------------------------------------------------------------------------------------

def rot_a(theta):
    """Document's R_a(theta), eq (6): horizontal rotation about Y; (...) rad -> (..., 3, 3)."""
    return rot_y(theta)


def rot_e(theta):
    """Document's R_e(theta), eq (6): vertical rotation about Z; (...) rad -> (..., 3, 3)."""
    return rot_z(-np.asarray(theta, dtype=float))


def rot_rho(theta):
    """Document's R_rho, eq (9): roll about the auxiliary X (optical) axis; (...) rad -> (..., 3, 3)."""
    return rot_x(theta)


def d_rot_a(theta):
    """dR_a/dtheta, (...) -> (..., 3, 3).  Equals the printed eq (32) matrix for alpha and gamma."""
    return rot_a(theta) @ generator(1)


def d_rot_e(theta):
    """dR_e/dtheta, (...) -> (..., 3, 3).  Equals the printed eq (32) matrix for beta."""
    return -rot_e(theta) @ generator(2)


def d_rot_rho(theta):
    """dR_rho/dtheta, (...) -> (..., 3, 3).  Equals the printed eq (32) matrix for rho."""
    return rot_rho(theta) @ generator(0)


# --------------------------------------------------------------------------------------------------------------
# Parameters and observations
# --------------------------------------------------------------------------------------------------------------

@dataclass
class Doc000Params:
    """The document's calibration parameters (eq 25): f [px], k [1] (eq 24), angles [rad] (eq 15), O_C in W [m]."""

    f: float
    k: float
    alpha: float
    beta: float
    gamma: float
    rho: float
    o_c: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.o_c = np.asarray(self.o_c, dtype=float).reshape(-1)
        if self.o_c.shape != (3,):
            raise InputError(f"o_c must have 3 components, got shape {self.o_c.shape}")

    def as_vector(self) -> np.ndarray:
        """(9,) vector in :data:`PARAM_NAMES` order."""
        return np.concatenate([[self.f, self.k, self.alpha, self.beta, self.gamma, self.rho], self.o_c])

    @classmethod
    def from_vector(cls, v) -> Doc000Params:
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.shape != (N_PARAMS,):
            raise InputError(f"expected a parameter vector of {N_PARAMS} values {PARAM_NAMES}, got shape {v.shape}")
        return cls(float(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4]), float(v[5]), v[6:9].copy())

    @property
    def angles(self) -> np.ndarray:
        """(4,) angle vector A = (alpha, beta, gamma, rho) [rad] of eq (15)."""
        return np.array([self.alpha, self.beta, self.gamma, self.rho])


def _as_param_vector(params) -> np.ndarray:
    if isinstance(params, Doc000Params):
        return params.as_vector()
    v = np.asarray(params, dtype=float).reshape(-1)
    if v.shape != (N_PARAMS,):
        raise InputError(f"expected Doc000Params or a vector of {N_PARAMS} values {PARAM_NAMES}, got shape {v.shape}")
    return v


@dataclass
class Doc000Observations:
    """One row per image: a control point, its measured image point and the turntable readings (section 4 input).

    points_w: (N, 3) control point in W [m] (the *given* coordinates); uv: (N, 2) measured image point [px];
    enc_az, enc_el: (N,) turntable readings A, E [rad]; principal_point: (2,) [px] (held fixed, eq 24).
    The same control point may appear in several rows (imaged at several turntable positions).
    """

    points_w: np.ndarray
    uv: np.ndarray
    enc_az: np.ndarray
    enc_el: np.ndarray
    principal_point: np.ndarray

    def __post_init__(self):
        self.points_w = np.asarray(self.points_w, dtype=float)
        self.uv = np.asarray(self.uv, dtype=float)
        self.enc_az = np.asarray(self.enc_az, dtype=float).reshape(-1)
        self.enc_el = np.asarray(self.enc_el, dtype=float).reshape(-1)
        self.principal_point = np.asarray(self.principal_point, dtype=float).reshape(-1)
        n = self.enc_az.shape[0]
        if (self.points_w.shape != (n, 3) or self.uv.shape != (n, 2) or self.enc_el.shape != (n,)
                or self.principal_point.shape != (2,)):
            raise InputError(
                "inconsistent observation shapes: points_w %s (want (N,3)), uv %s (want (N,2)), enc_az %s, "
                "enc_el %s, principal_point %s (want (2,))" % (self.points_w.shape, self.uv.shape,
                                                                self.enc_az.shape, self.enc_el.shape,
                                                                self.principal_point.shape))
        for name in ("points_w", "uv", "enc_az", "enc_el", "principal_point"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise InputError(f"observations field {name!r} contains non-finite values")

    def __len__(self) -> int:
        return self.enc_az.shape[0]


# --------------------------------------------------------------------------------------------------------------
# Forward model, eq (15) and (24)
# --------------------------------------------------------------------------------------------------------------

def rotation_c0_g0(beta, gamma, rho):
    """Document's R_{G0C0} = R_I R_rho R_e(beta) R_a(gamma), eq (17); angles [rad] (...) -> (..., 3, 3)."""
    return R_I @ rot_rho(rho) @ rot_e(beta) @ rot_a(gamma)


def rotation_gi_g0(enc_az, enc_el):
    """Document's R_{G0Gi} = R_e(E) R_a(A), eq (18); readings [rad] (...) -> (..., 3, 3)."""
    return rot_e(enc_el) @ rot_a(enc_az)


def rotation_c_wp(alpha, beta, gamma, rho, enc_az, enc_el):
    """Document's R of eq (15): R_I R_rho R_e(beta) R_a(gamma) R_e(E) R_a(A) R_a(alpha), mapping W' to C.

    Angles [rad] scalars; readings (N,) [rad] -> (N, 3, 3)."""
    return rotation_c0_g0(beta, gamma, rho) @ rotation_gi_g0(enc_az, enc_el) @ rot_a(alpha)


def camera_points_doc000(params, points_w, enc_az, enc_el) -> np.ndarray:
    """X_c = R (X_W - O_C) of eq (15); points_w (N, 3) [m], readings (N,) [rad] -> (N, 3) in C [m]."""
    p = _as_param_vector(params)
    R = rotation_c_wp(p[2], p[3], p[4], p[5], np.asarray(enc_az, float), np.asarray(enc_el, float))
    return np.einsum("nij,nj->ni", R, np.asarray(points_w, float) - p[6:9])


def distorted_from_ideal(m, k) -> np.ndarray:
    """Solve the document's implicit radial model d (1 - k |d|^2) = m per point (Newton on |d|).

    m: (N, 2) ideal normalised image point X_c/Z_c, Y_c/Z_c; k [1]; returns d (N, 2), the normalised *image*
    point of eq (24) (d = (x - c)/f).  Exact inverse of what the document's residual assumes: with
    x = c + f d, eq (24) reproduces x exactly.  Raises GeometryError where no root exists (k > 0 and
    |m| > 2 / (3 sqrt(3 k)), beyond the fold of s - k s^3)."""
    m = np.asarray(m, dtype=float)
    t = np.linalg.norm(m, axis=-1)
    if k == 0.0:
        return m.copy()
    if k > 0.0:
        t_max = 2.0 / (3.0 * np.sqrt(3.0 * k))
        if np.any(t >= t_max):
            raise GeometryError(f"radial model d(1 - k|d|^2) = m has no solution for k = {k} and |m| up to "
                                f"{t.max():.6g} (fold at {t_max:.6g})")
    s = t.copy()
    for _ in range(50):
        g = s - k * s**3 - t
        step = g / (1.0 - 3.0 * k * s * s)
        s = s - step
        if np.all(np.abs(step) <= 1e-16 * np.maximum(1.0, s)):
            break
    scale = np.where(t > 0.0, s / np.where(t > 0.0, t, 1.0), 1.0)
    return m * scale[..., None]


def project_doc000(params, points_w, enc_az, enc_el, principal_point) -> np.ndarray:
    """Image points of the document's model with the radial distortion applied consistently (for simulation).

    params: Doc000Params or (9,); points_w (N, 3) in W [m]; readings (N,) [rad]; principal_point (2,) [px].
    Returns uv (N, 2) [px] with uv = c + f d, d (1 - k |d|^2) = (X_c/Z_c, Y_c/Z_c).  Raises GeometryError for a
    point on or behind the image plane (Z_c <= 0)."""
    p = _as_param_vector(params)
    xc = camera_points_doc000(p, points_w, enc_az, enc_el)
    if np.any(xc[:, 2] <= 0.0):
        bad = int(np.flatnonzero(xc[:, 2] <= 0.0)[0])
        raise GeometryError(f"point {bad} is behind the camera: X_c = {xc[bad].tolist()}")
    m = xc[:, :2] / xc[:, 2:3]
    d = distorted_from_ideal(m, p[1])
    return np.asarray(principal_point, float) + p[0] * d


def pointing_for_pixel_doc000(params, points_w, uv_target, principal_point):
    """Turntable readings (A, E) that image each point at its target pixel, in closed form.

    points_w (N, 3) [m], uv_target (N, 2) [px] -> (enc_az (N,), enc_el (N,)) [rad].  Of the two solutions the one
    looking forward (positive G-frame x) is returned.  Raises GeometryError when no pointing exists."""
    p = _as_param_vector(params)
    pts = np.asarray(points_w, float)
    uv_target = np.asarray(uv_target, float)
    d = (uv_target - np.asarray(principal_point, float)) / p[0]
    m = d * (1.0 - p[1] * np.sum(d * d, axis=-1, keepdims=True))
    ray_c = np.concatenate([m, np.ones((m.shape[0], 1))], axis=1)
    ray_c /= np.linalg.norm(ray_c, axis=1, keepdims=True)
    # R_e(E) R_a(A) v = w: R_a keeps the Y component, R_e keeps the Z component.
    w = ray_c @ rotation_c0_g0(p[3], p[4], p[5])  # = R_c0_g0^T ray_c, target direction in G_i
    v = (pts - p[6:9]) @ rot_a(p[2]).T
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    ux2 = 1.0 - v[:, 1] ** 2 - w[:, 2] ** 2
    if np.any(ux2 < 0.0):
        raise GeometryError("no turntable pointing images the point at the requested pixel for rows "
                            f"{np.flatnonzero(ux2 < 0.0).tolist()}")
    ux = np.sqrt(ux2)
    enc_az = np.arctan2(v[:, 2], v[:, 0]) - np.arctan2(w[:, 2], ux)
    enc_el = np.arctan2(v[:, 1], ux) - np.arctan2(w[:, 1], w[:, 0])
    return wrap_pi(enc_az), wrap_pi(enc_el)


# --------------------------------------------------------------------------------------------------------------
# The document's residual and analytic Jacobian, eqs (24)-(32)
# --------------------------------------------------------------------------------------------------------------

def residuals_doc000(params, obs: Doc000Observations):
    """The document's residual and its analytic Jacobian (eqs 24-32), batched.

    params: Doc000Params or (9,) vector (f, k, alpha, beta, gamma, rho, O_cx, O_cy, O_cz) [px, 1, rad x4, m x3].
    obs: :class:`Doc000Observations` with N rows.

    Returns ``r`` (N, 2) [px] and ``J = dr/dparams`` (N, 2, 9).  ``r = xbar - x`` is *computed minus measured*
    (the document's eps_i = x_i - xbar_i of eq 25 is ``-r``; the LM step J delta = eps is the Gauss-Newton step
    for this r).  As in eq (24) and its derivative eq (27), the distortion term f d |d|^2 k takes
    d = (x - c)/f from the *measured* point x, so it depends on f and k but not on the pose; the printed
    derivatives eqs (27)-(32) are used, with the two focal columns of eq (27) merged (single f, section 3.2).
    """
    p = _as_param_vector(params)
    f, k = p[0], p[1]
    alpha, beta, gamma, rho = p[2], p[3], p[4], p[5]
    n = len(obs)
    c = obs.principal_point

    Ra_al, Re_be, Ra_ga, Rr = rot_a(alpha), rot_e(beta), rot_a(gamma), rot_rho(rho)
    G = rotation_gi_g0(obs.enc_az, obs.enc_el)                      # (N,3,3) R_e(E) R_a(A)
    xw = obs.points_w - p[6:9]                                        # X_W - O_C, (N,3)
    left_rho = R_I @ Rr                                               # R_I R_rho
    left_be = left_rho @ Re_be                                        # R_I R_rho R_e(beta)
    R_c0g0 = left_be @ Ra_ga
    tail = np.einsum("nij,jk,nk->ni", G, Ra_al, xw)                   # R_e(E) R_a(A) R_a(alpha) (X_W - O_C)
    xc = tail @ R_c0g0.T                                              # X_c (N,3)

    zc = xc[:, 2]
    m = xc[:, :2] / zc[:, None]
    d = (obs.uv - c) / f                                              # from the measured point (eq 24)
    r2 = np.sum(d * d, axis=1)
    pred = f * m + c + f * d * (r2 * k)[:, None]
    r = pred - obs.uv

    J = np.empty((n, 2, N_PARAMS))
    J[:, :, 0] = m - 2.0 * k * d * r2[:, None]                        # eq (27), columns merged
    J[:, :, 1] = f * d * r2[:, None]                                  # eq (28)
    dx_dxc = np.zeros((n, 2, 3))                                      # eq (30), pinhole part only
    dx_dxc[:, 0, 0] = f / zc
    dx_dxc[:, 1, 1] = f / zc
    dx_dxc[:, :, 2] = -f * m / zc[:, None]
    # eq (32): each angle's derivative keeps the other factors in place.
    d_alpha = np.einsum("ij,njk,kl,nl->ni", R_c0g0, G, d_rot_a(alpha), xw)
    d_beta = tail @ (left_rho @ d_rot_e(beta) @ Ra_ga).T
    d_gamma = tail @ (left_be @ d_rot_a(gamma)).T
    d_rho = tail @ (R_I @ d_rot_rho(rho) @ Re_be @ Ra_ga).T
    dxc_dA = np.stack([d_alpha, d_beta, d_gamma, d_rho], axis=-1)     # (N,3,4)
    J[:, :, 2:6] = dx_dxc @ dxc_dA                                    # eq (31)
    R_full = np.einsum("ij,njk,kl->nil", R_c0g0, G, Ra_al)
    J[:, :, 6:9] = -dx_dxc @ R_full                                   # eqs (29)-(30): dX_c/dO_C = -R
    return r, J


# --------------------------------------------------------------------------------------------------------------
# Initial values, section 3.1 and algorithm steps 1-2
# --------------------------------------------------------------------------------------------------------------

def principal_point_from_image_size(width_px: int, height_px: int) -> np.ndarray:
    """Principal point at the image centre (section 2.1, step 1): (width/2, height/2) [px], as the document's
    simulation uses (512, 512) for 1024 x 1024 (i.e. pixel coordinates measured from the image corner)."""
    if width_px <= 0 or height_px <= 0:
        raise InputError(f"image size must be positive, got {width_px} x {height_px}")
    return np.array([width_px / 2.0, height_px / 2.0])


def focal_from_two_points_doc000(uv1, uv2, point1_w, point2_w, o_c) -> float:
    """Initial focal length [px] from two distant points on a plane roughly parallel to the image plane,
    seen in one image (section 3.1; the document gives no formula).

    Similar triangles: f = |uv1 - uv2| * D / |X1 - X2| with D = |(X1 + X2)/2 - O_C| the distance of the
    segment's midpoint.  Exact when the segment is parallel to the image plane and its midpoint lies on the
    optical axis (no distortion); otherwise a first approximation for the LM.
    uv1, uv2: (2,) [px]; point1_w, point2_w, o_c: (3,) in W [m]."""
    uv1, uv2 = np.asarray(uv1, float), np.asarray(uv2, float)
    p1, p2, o = np.asarray(point1_w, float), np.asarray(point2_w, float), np.asarray(o_c, float)
    base = np.linalg.norm(p1 - p2)
    if base <= 0.0:
        raise InputError(f"the two points coincide: {p1.tolist()} and {p2.tolist()}")
    dist = np.linalg.norm(0.5 * (p1 + p2) - o)
    return float(np.linalg.norm(uv1 - uv2) * dist / base)


def normalised_rays(obs: Doc000Observations, f: float, o_c):
    """x' = K^-1 x / |K^-1 x| (camera frame) and X'_W = (X_W - O_C)/|.| (W') of eq (20); both (N, 3)."""
    d = (obs.uv - obs.principal_point) / f
    x = np.concatenate([d, np.ones((len(obs), 1))], axis=1)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    X = obs.points_w - np.asarray(o_c, float)
    X = X / np.linalg.norm(X, axis=1, keepdims=True)
    return x, X


@dataclass
class LinearSolution:
    """Result of the linear solution eqs (20)-(22).

    alpha [rad] = atan2(sin, cos) of the solved pair; cos_sin (2,) the raw pair (its norm is 1 only for exact
    data); R_c0_g0_raw (3, 3) the unconstrained solution of eq (21) (columns R_G0C0_1..3); R_c0_g0 (3, 3) its
    nearest rotation eq (22); beta, gamma, rho [rad] decomposed from R_c0_g0; singular_values (11,) of the
    eq (21) design matrix (their ratio shows how weakly the roll is determined)."""

    alpha: float
    cos_sin: np.ndarray
    R_c0_g0_raw: np.ndarray
    R_c0_g0: np.ndarray
    beta: float
    gamma: float
    rho: float
    singular_values: np.ndarray


def linear_system_doc000(obs: Doc000Observations, f: float, o_c):
    """Design matrix (3N, 11) and right-hand side (3N,) of eq (21).

    Unknowns: (R_G0C0_1, R_G0C0_2, R_G0C0_3, cos alpha, sin alpha), R_G0C0_j the j-th column of the document's
    R_{G0C0} (= R_c0_g0).  Row block of point i: [R_gi_g0^T diag(x'^T, x'^T, x'^T) | -P(X')], rhs (0, Y', 0),
    with P(X') = [[X', Z'], [0, 0], [Z', -X']] from the right-hand side of eq (20)."""
    x, X = normalised_rays(obs, f, o_c)
    n = len(obs)
    G = rotation_gi_g0(obs.enc_az, obs.enc_el)
    blockdiag = np.zeros((n, 3, 9))
    for j in range(3):
        blockdiag[:, j, 3 * j:3 * j + 3] = x
    A = np.zeros((n, 3, 11))
    A[:, :, :9] = np.swapaxes(G, 1, 2) @ blockdiag
    A[:, 0, 9], A[:, 0, 10] = -X[:, 0], -X[:, 2]
    A[:, 2, 9], A[:, 2, 10] = -X[:, 2], X[:, 0]
    b = np.zeros((n, 3))
    b[:, 1] = X[:, 1]
    return A.reshape(3 * n, 11), b.reshape(3 * n)


def linear_solution_doc000(obs: Doc000Observations, f: float, o_c, *, rcond: float = 1e-10) -> LinearSolution:
    """Linear solution of eqs (20)-(21) for (cos alpha, sin alpha) and R_G0C0 from >= 4 rows (one control point
    per image with its readings), then eq (22) (nearest rotation by SVD) and the angles beta, gamma, rho.

    f [px] and o_c (3,) [m] (the rough optical centre) are held; distortion is ignored (k = 0).
    Raises ObservabilityError if the 11 unknowns are not determined (e.g. every image point exactly at the
    principal point, which leaves the roll free)."""
    if len(obs) < 4:
        raise ObservabilityError(f"eq (21) needs at least 4 control-point images, got {len(obs)}")
    A, b = linear_system_doc000(obs, f, o_c)
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] <= rcond * sv[0]:
        raise ObservabilityError(
            f"eq (21) is rank deficient: singular values {np.array2string(sv, precision=3)}; image points must not "
            "all lie at the principal point and the control points must be in general position")
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    R_raw = sol[:9].reshape(3, 3).T                                   # unknowns are stacked columns
    R = nearest_rotation(R_raw)
    beta, gamma, rho = angles_from_rotation_c0_g0(R)
    return LinearSolution(float(np.arctan2(sol[10], sol[9])), sol[9:11].copy(), R_raw, R, beta, gamma, rho, sv)


def angles_from_rotation_c0_g0(R_c0_g0):
    """Decompose R_c0_g0 = R_I R_rho R_e(beta) R_a(gamma) (eq 17) into (beta, gamma, rho) [rad].

    With M = R_I^T R_c0_g0: M[0] = (cos b cos g, sin b, cos b sin g) and M[:, 1] = (sin b, cos r cos b,
    sin r cos b), so beta in [-pi/2, pi/2].  R_c0_g0: (3, 3)."""
    M = R_I.T @ np.asarray(R_c0_g0, float)
    beta = np.arctan2(M[0, 1], np.hypot(M[0, 0], M[0, 2]))
    gamma = np.arctan2(M[0, 2], M[0, 0])
    rho = np.arctan2(M[2, 1], M[1, 1])
    return float(beta), float(gamma), float(rho)


def cayley_rotation(a, b, *, rcond: float = 1e-12) -> np.ndarray:
    """Rotation R with b_i = R a_i from >= 2 pairs of unit vectors by the Cayley transform, eq (23).

    Solves [a_i + b_i]_x Omega = a_i - b_i (least squares, 3N x 3) and returns
    R = (I - [Omega]_x)^-1 (I + [Omega]_x), the rotation by 2 atan|Omega| about Omega (Omega is the Gibbs vector
    tan(theta/2) n; this orientation of the transform is the one eq (23)'s sign implies).  a, b: (N, 3).
    Singular for a rotation by 180 deg (|Omega| infinite); raises ObservabilityError then."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 2:
        raise InputError(f"cayley_rotation needs two (N>=2, 3) arrays, got {a.shape} and {b.shape}")
    A = skew(a + b).reshape(-1, 3)
    rhs = (a - b).reshape(-1)
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] <= rcond * max(sv[0], 1e-300):
        raise ObservabilityError(f"Cayley system eq (23) is singular (singular values {sv}); rotation near "
                                 "180 deg or parallel directions")
    omega, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    S = skew(omega)
    eye = np.eye(3)
    return np.linalg.solve(eye - S, eye + S)


def rotation_c0_g0_cayley_doc000(obs: Doc000Observations, alpha: float, f: float, o_c, *,
                                 factor_out_axis_swap: bool = True) -> np.ndarray:
    """R_G0C0 (= R_c0_g0, (3, 3)) from eq (23) when alpha [rad] is known (>= 2 rows), x' = R_c0_g0 X_G with
    X_G = R_gi_g0 R_a(alpha) X'_W.

    R_c0_g0 contains the axis swap R_I, a 180 deg rotation, so applied literally eq (23) solves for a Gibbs
    vector of magnitude tan(~90 deg): singular when beta = gamma = rho = 0 and ill-conditioned near.  With
    ``factor_out_axis_swap`` (default) the known R_I is taken out first: solve R' with R_I^T x' = R' X_G and
    return R_I R'.  ``False`` applies eq (23) to R_c0_g0 as printed."""
    if len(obs) < 2:
        raise ObservabilityError(f"eq (23) needs at least 2 control-point images, got {len(obs)}")
    x, X = normalised_rays(obs, f, o_c)
    XG = np.einsum("nij,jk,nk->ni", rotation_gi_g0(obs.enc_az, obs.enc_el), rot_a(alpha), X)
    if factor_out_axis_swap:
        return R_I @ cayley_rotation(XG, x @ R_I)                     # rows of x @ R_I are R_I^T x'
    return cayley_rotation(XG, x)


def initial_values_doc000(obs: Doc000Observations, f_init: float, o_c, *, rotation: str = "cayley",
                          factor_out_axis_swap: bool = True) -> tuple[Doc000Params, LinearSolution]:
    """Algorithm steps 1-2: alpha from eq (21); beta, gamma, rho from eq (23) (``rotation='cayley'``, the
    algorithm of section 4) or from eq (21)+(22) (``rotation='svd'``, section 3.1).  k = 0, O_C = o_c.

    Returns the initial Doc000Params and the LinearSolution of eq (21)."""
    lin = linear_solution_doc000(obs, f_init, o_c)
    if rotation == "cayley":
        R = rotation_c0_g0_cayley_doc000(obs, lin.alpha, f_init, o_c, factor_out_axis_swap=factor_out_axis_swap)
        beta, gamma, rho = angles_from_rotation_c0_g0(R)
    elif rotation == "svd":
        beta, gamma, rho = lin.beta, lin.gamma, lin.rho
    else:
        raise InputError(f"rotation must be 'cayley' or 'svd', got {rotation!r}")
    return Doc000Params(float(f_init), 0.0, lin.alpha, beta, gamma, rho, np.asarray(o_c, float).copy()), lin


# --------------------------------------------------------------------------------------------------------------
# LM refinement, section 3.2 / step 3
# --------------------------------------------------------------------------------------------------------------

@dataclass
class Doc000Refinement:
    """LM result.  params: estimate; residuals (N, 2) [px] (computed - measured); jacobian (N, 2, 9);
    cost = 0.5 sum r^2 [px^2]; sigma0_px = sqrt(sum r^2 / (2N - 9)); covariance (9, 9) = sigma0^2 (J^T J)^-1
    in PARAM_NAMES units (zero rows and columns for held parameters, inf for ``unbounded`` ones: those in a
    combination the data do not determine); iterations; converged; ``reason`` why the LM stopped;
    ``warnings`` in words: no convergence, parameters the data cannot (or can hardly) separate."""

    params: Doc000Params
    residuals: np.ndarray
    jacobian: np.ndarray
    cost: float
    sigma0_px: float
    covariance: np.ndarray
    iterations: int
    converged: bool
    reason: str = ""
    unbounded: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def refine_doc000(obs: Doc000Observations, initial: Doc000Params, *, max_iter: int = 100,
                  step_tol_px: float = 1e-10, cost_rtol: float = 1e-15, lambda0: float = 1e-3,
                  fixed: tuple[str, ...] = (), residual_fn=residuals_doc000) -> Doc000Refinement:
    """Levenberg-Marquardt on the document's residuals (eqs 25-26) over (f, k, alpha, beta, gamma, rho, O_C).

    Marquardt damping (J^T J + lambda diag(J^T J)), so the step does not depend on the parameters' units.
    Stops when every parameter's scaled step |delta_j| * |J_j| is below ``step_tol_px`` or the cost decreases
    by less than ``cost_rtol`` relatively.  ``residual_fn(params_vector, obs) -> (r, J)`` may be replaced (it
    defaults to :func:`residuals_doc000`).  ``fixed`` names parameters (from :data:`PARAM_NAMES`) held at
    their initial values, e.g. ``("k",)``; their rows/columns of the covariance are zero.
    Raises ConvergenceError on a non-finite cost."""
    unknown = [name for name in fixed if name not in PARAM_NAMES]
    if unknown:
        raise InputError(f"unknown parameter names {unknown} in fixed; expected some of {PARAM_NAMES}")
    free = np.array([name not in fixed for name in PARAM_NAMES])
    n_free = int(free.sum())
    n_obs = 2 * len(obs)
    if n_obs < n_free:
        raise ObservabilityError(f"{len(obs)} image points give {n_obs} equations for {n_free} parameters")

    def fn(p):
        r, J = residual_fn(p, obs)
        return r, J[:, :, free]

    # no descent step at any damping: converged only where the gradient has vanished
    run = marquardt(fn, initial.as_vector(), free, lambda0=lambda0, max_iter=max_iter, step_tol=step_tol_px,
                    cost_rtol=cost_rtol, grad_rtol=1e-9)
    p, J, cost, it = run.p, run.J, run.cost, run.iterations
    dof = n_obs - n_free
    sigma0 = float(np.sqrt(2.0 * cost / dof)) if dof > 0 else float("nan")
    prec = a_posteriori_covariance(J, sigma0, free, PARAM_NAMES, PARAM_UNITS)
    warning = run.warning(PARAM_NAMES, "the document's LM")
    warnings = ((warning,) if warning else ()) + prec.warnings
    r_full, J_full = residual_fn(p, obs)
    return Doc000Refinement(Doc000Params.from_vector(p), r_full, J_full, cost, sigma0, prec.covariance, it,
                            run.converged, run.reason, prec.unbounded, warnings)


# --------------------------------------------------------------------------------------------------------------
# Whole method and metrics
# --------------------------------------------------------------------------------------------------------------

@dataclass
class Doc000Calibration:
    """Algorithm of section 4: ``initial`` (steps 1-2), ``linear`` (eq 21 result), ``refinement`` (step 3),
    and the angular reprojection RMS of eq (33) [arcsec] after refinement."""

    initial: Doc000Params
    linear: LinearSolution
    refinement: Doc000Refinement
    reproj_rms_x_arcsec: float
    reproj_rms_y_arcsec: float

    @property
    def params(self) -> Doc000Params:
        return self.refinement.params


def calibrate_doc000(obs: Doc000Observations, o_c_rough, f_init: float, *, rotation: str = "cayley",
                     factor_out_axis_swap: bool = True, fixed: tuple[str, ...] = (),
                     max_iter: int = 100) -> Doc000Calibration:
    """The document's algorithm (section 4): inputs control points, image points, readings, rough O_C [m] (3,)
    and an initial f [px] (step 1, e.g. :func:`focal_from_two_points_doc000`); principal point fixed at
    ``obs.principal_point``.  Linear initial values (step 2), then LM (step 3) over all 9 parameters except
    ``fixed`` (see :func:`refine_doc000`)."""
    init, lin = initial_values_doc000(obs, f_init, o_c_rough, rotation=rotation,
                                      factor_out_axis_swap=factor_out_axis_swap)
    ref = refine_doc000(obs, init, max_iter=max_iter, fixed=fixed)
    tx, ty = angular_reprojection_rms_arcsec(ref.residuals, ref.params.f)
    return Doc000Calibration(init, lin, ref, tx, ty)


def angular_reprojection_rms_arcsec(residuals_px, f_px: float):
    """Eq (33): theta_x = arctan(dx / f), theta_y = arctan(dy / f); returns their RMS (theta_x, theta_y)
    [arcsec].  residuals_px: (N, 2) reprojection errors [px]; f_px the (equal) focal length [px]."""
    res = np.asarray(residuals_px, float).reshape(-1, 2)
    theta = np.arctan(res / f_px)
    rms = np.sqrt(np.mean(theta * theta, axis=0))
    return float(arcsec_from_rad(rms[0])), float(arcsec_from_rad(rms[1]))


def parameter_errors_doc000(estimate: Doc000Params, truth: Doc000Params, prefix: str = "") -> dict:
    """Signed errors estimate - truth: f [px], k [1], angles [arcsec] (wrapped), O_C [mm]."""
    out = {prefix + "f_px": estimate.f - truth.f, prefix + "k": estimate.k - truth.k}
    for name in ("alpha", "beta", "gamma", "rho"):
        out[prefix + name + "_arcsec"] = float(arcsec_from_rad(wrap_pi(getattr(estimate, name) - getattr(truth, name))))
    for i, axis in enumerate("xyz"):
        out[prefix + f"o_c{axis}_mm"] = float(mm_from_m(estimate.o_c[i] - truth.o_c[i]))
    return out


def run_trial_doc000(scenario, *, rotation: str = "cayley", factor_out_axis_swap: bool = True,
                     estimate_k: bool = True, max_iter: int = 100) -> dict:
    """One Monte-Carlo trial: the document's algorithm (linear init + LM) on a scenario from
    :func:`theograph.documents.doc000.scenario.make_quasi_concentric_scenario`.

    Returns a flat dict of floats: signed final errors (``f_px``, ``k``, ``alpha_arcsec`` ... ``rho_arcsec``,
    ``o_cx_mm`` ...), the same for the initial values with prefix ``init_``, ``reproj_x_arcsec`` and
    ``reproj_y_arcsec`` (eq 33 RMS), ``sigma0_px``, ``iterations`` and ``converged`` (1.0 / 0.0).
    ``estimate_k=False`` holds k at 0 (the document's simulated lens has no distortion, and section 2.1 says
    long-focus lenses need none; whether its section 5.1 estimated k is not stated)."""
    cal = calibrate_doc000(scenario.observations(), scenario.o_c_given, scenario.f_init, rotation=rotation,
                           factor_out_axis_swap=factor_out_axis_swap, fixed=() if estimate_k else ("k",),
                           max_iter=max_iter)
    out = parameter_errors_doc000(cal.params, scenario.truth)
    out.update(parameter_errors_doc000(cal.initial, scenario.truth, prefix="init_"))
    out["reproj_x_arcsec"] = cal.reproj_rms_x_arcsec
    out["reproj_y_arcsec"] = cal.reproj_rms_y_arcsec
    out["sigma0_px"] = cal.refinement.sigma0_px
    out["iterations"] = float(cal.refinement.iterations)
    out["converged"] = 1.0 if cal.refinement.converged else 0.0
    return out
