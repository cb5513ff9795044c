"""Document 002 (Liu Yaodeng et al., Acta Optica Sinica 44(2), 2024, DOI 10.3788/AOS231284): projection
centre and "triple differences" (orientation error g, index error h, collimation c_x, c_y) of a T-type
photoelectric theodolite from two surveyed poles -- the document's own imaging model (eq 5), its linear
two-pole method (eqs 6-13, section 3.4) and its LM refinement (eq 14), faithfully in pure numpy as a baseline.
See docs/method-002.md for every sign decision, the evidence for it, and where the printed equations fail.

Frames are the document's, not theograph's (the rigorous model and the conversions are elsewhere):

- ``W``  the document's world frame: **X north, Y up, Z east** (right-handed; ENU = (Z_W, X_W, Y_W)).
- ``T``  theodolite frame, eq (2): R_WT = I, origin at the station; ``p_T = X_W - station``.
- ``T1`` theodolite frame after the rotations of eq (3): X_T1 = sight axis, Y_T1 = vertical axis of the
  telescope (up in face left), Z_T1 = horizontal (trunnion) axis (right in face left).
- ``C``  camera frame of section 2.1: X_C = optical axis, Y_C up and Z_C right in face left.
- pixels (u, v): the document's, with **u increasing towards -Z_C (left) and v towards -Y_C (down)**, i.e.
  ``u = u0 - f_x z_C / x_C``, ``v = v0 - f_y y_C / x_C`` -- the image-side signs that eqs (7), (9), (11) and
  (13) require (a mirrored raster relative to an OpenCV camera; see the docs).

Interpretation of eq (5) (``model="rigid"``, the default)::

    p_T1 = R_E(e + h) R_A(a + g) (X_W - station),   R_A(t) = rot_y(t),   R_E(t) = rot_z(-t)
    p_C  = R_C_T1 (p_T1 - t),                        R_C_T1 = rot_x(-roll) rot_y(c_x) rot_z(-c_y)

``a`` is the horizontal encoder reading, clockwise from north seen from above (the azimuth of eq 6), ``e`` the
vertical reading, elevation up positive (e in (90, 270) deg is face right).  ``t = (t_x, t_y, t_z)`` is the
projection centre in T1 [m] (t_x along the sight axis, t_y up, t_z right in face left).  ``c_x > 0``: the
optical axis points c_x to the right of the sight axis; ``c_y > 0``: c_y above it; the printed R_A is the
transpose of the one used here (it turns the other way than eq 6's azimuth).  In this model h and c_y enter
only as h + c_y (exactly), so eq (13)'s separation of h from c_y, and eq (11)'s sign of the parallax term, are
*not* consequences of eq (5); ``model="face_signed"`` is the variant (h, t_y, t_z change sign in face right)
in which eqs (6)-(13) are all exact to first order.

Parameter vector (8,), order :data:`PARAM_NAMES`: ``(g, h, c_x, c_y, roll [rad], t_x, t_y, t_z [m])``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.documents._marquardt import a_posteriori_covariance, marquardt
from theograph.errors import GeometryError, InputError, ObservabilityError
from theograph.rotations import generator, rot_x, rot_y, rot_z
from theograph.units import deg_from_rad, wrap_pi, wrap_two_pi

PARAM_NAMES = ("g", "h", "c_x", "c_y", "roll", "t_x", "t_y", "t_z")
PARAM_UNITS = ("rad", "rad", "rad", "rad", "rad", "m", "m", "m")
N_PARAMS = len(PARAM_NAMES)
MODELS = ("rigid", "face_signed")
LINEAR_VARIANTS = ("document", "eq5")
FACES = ("left", "right")
POLES = ("near", "far")



# --------------------------------------------------------------------------------------------------------------
# Parameters, camera, observations
# --------------------------------------------------------------------------------------------------------------

@dataclass
class Doc002Camera:
    """Pinhole intrinsics of eq (1) (no distortion, as in the document): focal lengths f_x, f_y [px], principal
    point (u0, v0) [px], image size width x height [px] (only used to flag points outside the sensor)."""

    f_x: float
    f_y: float
    u0: float
    v0: float
    width: int
    height: int

    def __post_init__(self):
        for name in ("f_x", "f_y", "u0", "v0"):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise InputError(f"camera {name} must be finite, got {value!r}")
            setattr(self, name, value)
        if self.f_x <= 0 or self.f_y <= 0:
            raise InputError(f"focal lengths must be positive, got f_x={self.f_x}, f_y={self.f_y}")

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix of eq (1) [px]."""
        return np.array([[self.f_x, 0.0, self.u0], [0.0, self.f_y, self.v0], [0.0, 0.0, 1.0]])

    @property
    def angle_per_pixel(self) -> tuple[float, float]:
        """(Delta_x, Delta_y) of eq (7) in rad/px: dx / f = 1 / f_x (the document writes it in degrees)."""
        return 1.0 / self.f_x, 1.0 / self.f_y

    def in_image(self, uv) -> np.ndarray:
        """(N,) bool: pixel (N, 2) inside [0, width] x [0, height]."""
        uv = np.asarray(uv, float)
        return (uv[:, 0] >= 0) & (uv[:, 0] <= self.width) & (uv[:, 1] >= 0) & (uv[:, 1] <= self.height)


@dataclass
class Doc002Params:
    """Calibration parameters of the document: orientation error g, index error h, collimation c_x, c_y,
    camera roll about the optical axis [rad]; projection centre t = (t_x, t_y, t_z) in T1 [m]."""

    g: float = 0.0
    h: float = 0.0
    c_x: float = 0.0
    c_y: float = 0.0
    roll: float = 0.0
    t_x: float = 0.0
    t_y: float = 0.0
    t_z: float = 0.0

    def as_vector(self) -> np.ndarray:
        """(8,) vector in :data:`PARAM_NAMES` order."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    @classmethod
    def from_vector(cls, v) -> Doc002Params:
        v = np.asarray(v, dtype=float).reshape(-1)
        if v.shape != (N_PARAMS,):
            raise InputError(f"expected a vector of {N_PARAMS} values {PARAM_NAMES}, got shape {v.shape}")
        return cls(*(float(x) for x in v))


def _param_vector(params) -> np.ndarray:
    if isinstance(params, Doc002Params):
        return params.as_vector()
    v = np.asarray(params, dtype=float).reshape(-1)
    if v.shape != (N_PARAMS,):
        raise InputError(f"expected Doc002Params or a vector of {N_PARAMS} values {PARAM_NAMES}, "
                         f"got shape {v.shape}")
    return v


def _check_model(model: str):
    if model not in MODELS:
        raise InputError(f"unknown model {model!r}; expected one of {MODELS}")


def face_sign(e) -> np.ndarray:
    """+1 in face left, -1 in face right, from the vertical reading e [rad] (face right: cos e < 0); (N,)."""
    return np.where(np.cos(np.asarray(e, float)) < 0.0, -1.0, 1.0)


@dataclass
class Doc002Observations:
    """Batched input of :func:`residuals_doc002`: one row per image point.

    a, e: (N,) encoder readings [rad]; points_w: (N, 3) point (pole top) in W [m]; uv: (N, 2) measured pixel;
    camera: intrinsics (held fixed, as in the document); station: (3,) rotation centre in W [m]."""

    a: np.ndarray
    e: np.ndarray
    points_w: np.ndarray
    uv: np.ndarray
    camera: Doc002Camera
    station: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self):
        self.a = np.asarray(self.a, float).reshape(-1)
        self.e = np.asarray(self.e, float).reshape(-1)
        self.points_w = np.asarray(self.points_w, float).reshape(-1, 3)
        self.uv = np.asarray(self.uv, float).reshape(-1, 2)
        self.station = np.asarray(self.station, float).reshape(-1)
        n = self.a.shape[0]
        if self.e.shape != (n,) or self.points_w.shape != (n, 3) or self.uv.shape != (n, 2) \
                or self.station.shape != (3,):
            raise InputError(f"inconsistent observation shapes: a {self.a.shape}, e {self.e.shape}, points_w "
                             f"{self.points_w.shape} (want (N,3)), uv {self.uv.shape} (want (N,2)), station "
                             f"{self.station.shape} (want (3,))")
        for name in ("a", "e", "points_w", "uv", "station"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise InputError(f"observations field {name!r} contains non-finite values")

    def __len__(self) -> int:
        return self.a.shape[0]


@dataclass
class PoleImage:
    """One image of a pole top: which pole ('near'/'far'), encoder readings a, e [rad], face ('left'/'right')
    and the measured pixel (u, v) of the pole top."""

    pole: str
    a: float
    e: float
    face: str
    u: float
    v: float

    def __post_init__(self):
        if self.pole not in POLES:
            raise InputError(f"pole must be one of {POLES}, got {self.pole!r}")
        if self.face not in FACES:
            raise InputError(f"face must be one of {FACES}, got {self.face!r}")
        self.a, self.e, self.u, self.v = (float(x) for x in (self.a, self.e, self.u, self.v))
        if not np.all(np.isfinite([self.a, self.e, self.u, self.v])):
            raise InputError(f"non-finite value in pole image {self}")
        if (self.face == "right") != (np.cos(self.e) < 0.0):
            raise InputError(f"face {self.face!r} contradicts the vertical reading e = {float(deg_from_rad(self.e)):.4f} deg "
                             "(face right has e in (90, 270) deg)")


@dataclass
class TwoPoleMeasurements:
    """Input of the document's algorithm (section 3.4): station and pole tops in W [m] (3,), the camera, and
    the images (any number, both poles, both faces; the linear method needs at least the face-left images of
    both poles and one face-right image at the nominal pointings of eqs 6 and 10)."""

    station: np.ndarray
    near_pole: np.ndarray
    far_pole: np.ndarray
    camera: Doc002Camera
    images: list[PoleImage]

    def __post_init__(self):
        for name in ("station", "near_pole", "far_pole"):
            v = np.asarray(getattr(self, name), float).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InputError(f"{name} must be 3 finite coordinates, got {getattr(self, name)!r}")
            setattr(self, name, v)
        self.images = list(self.images)
        if not self.images:
            raise InputError("no pole images given")

    def pole_point(self, pole: str) -> np.ndarray:
        return self.near_pole if pole == "near" else self.far_pole

    def to_observations(self) -> Doc002Observations:
        return Doc002Observations(
            a=[im.a for im in self.images], e=[im.e for im in self.images],
            points_w=np.array([self.pole_point(im.pole) for im in self.images]),
            uv=[[im.u, im.v] for im in self.images], camera=self.camera, station=self.station)


# --------------------------------------------------------------------------------------------------------------
# Forward model, eq (5)
# --------------------------------------------------------------------------------------------------------------

def rotation_a(theta):
    """R_A of eq (3) as used here: passive turn of the alidade, clockwise from X towards Z seen from above
    (the azimuth of eq 6); rot_y(theta) -- the transpose of the printed matrix.  (...) -> (..., 3, 3)."""
    return rot_y(theta)


def rotation_e(theta):
    """R_E of eq (3), as printed: passive turn of the telescope, X towards Y (up) positive; rot_z(-theta)."""
    return rot_z(-np.asarray(theta, float))


def rotation_c_t1(c_x, c_y, roll):
    """R_C_T1 (document's R_CT): T1 -> camera.  The optical axis, turned by pitch c_y and then yaw c_x about
    T1's axes, falls on the sight axis; roll turns about the optical axis.  Optical axis in T1 =
    (cos c_x cos c_y, cos c_x sin c_y, sin c_x).  Scalars [rad] -> (3, 3)."""
    return rot_x(-roll) @ rot_y(c_x) @ rot_z(-c_y)


def _split_params(p):
    return (p[0], p[1], p[2], p[3], p[4], p[5:8])


def camera_points_doc002(params, a, e, points_w, *, station=(0.0, 0.0, 0.0), model: str = "rigid"):
    """Pole tops in the camera frame C of section 2.1 [m]: (N, 3) from readings a, e (N,) [rad] and points_w
    (N, 3) in W [m]."""
    _check_model(model)
    p = _param_vector(params)
    g, h, c_x, c_y, roll, t = _split_params(p)
    a = np.asarray(a, float).reshape(-1)
    e = np.asarray(e, float).reshape(-1)
    q = np.asarray(points_w, float).reshape(-1, 3) - np.asarray(station, float).reshape(3)
    s = face_sign(e) if model == "face_signed" else np.ones_like(e)
    p_t1 = np.einsum("nij,nj->ni", rotation_e(e + s * h) @ rotation_a(a + g), q)
    t_eff = np.stack([np.full_like(s, t[0]), s * t[1], s * t[2]], axis=-1)
    return (p_t1 - t_eff) @ rotation_c_t1(c_x, c_y, roll).T


def _pixels(pc, camera: Doc002Camera):
    if np.any(pc[:, 0] <= 0.0):
        bad = np.flatnonzero(pc[:, 0] <= 0.0)
        raise GeometryError(f"{bad.size} point(s) behind the camera (depth along X_C <= 0), "
                            f"first rows {bad[:5].tolist()}")
    return np.stack([camera.u0 - camera.f_x * pc[:, 2] / pc[:, 0],
                     camera.v0 - camera.f_y * pc[:, 1] / pc[:, 0]], axis=-1)


def project_doc002(params, a, e, points_w, *, camera: Doc002Camera, station=(0.0, 0.0, 0.0),
                   model: str = "rigid") -> np.ndarray:
    """Eq (5) in the interpretation of this module: pixel (N, 2) of points_w (N, 3) in W [m] seen at readings
    a, e (N,) [rad].  ``model`` 'rigid' (eq 5, a rigid instrument) or 'face_signed' (h, t_y, t_z change sign in
    face right: the model under which the document's eqs 11 and 13 hold).  Raises GeometryError for points
    behind the camera."""
    return _pixels(camera_points_doc002(params, a, e, points_w, station=station, model=model), camera)


def project_doc002_as_printed(params, a, e, points_w, *, camera: Doc002Camera,
                              station=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Eq (5) literally as printed, for comparison only: (N, 2) pixels, possibly non-finite or huge.

    s [u v 1]^T = K [R_CT t_CT] R_E(e+h) R_A'(a+g) [I t_WT] X_W with the printed R_A' = rot_y(-(a+g))
    (counter-clockwise, unlike eq 6), t_WT = -station, R_CT = :func:`rotation_c_t1`, t_CT = (t_x, t_y, t_z)
    and K applied to eq (4)'s camera coordinates (x_C = optical axis), so the depth s is z_C, the horizontal
    image coordinate."""
    p = _param_vector(params)
    g, h, c_x, c_y, roll, t = _split_params(p)
    a = np.asarray(a, float).reshape(-1)
    e = np.asarray(e, float).reshape(-1)
    q = np.asarray(points_w, float).reshape(-1, 3) - np.asarray(station, float).reshape(3)
    p_t1 = np.einsum("nij,nj->ni", rotation_e(e + h) @ rot_y(-(a + g)), q)
    pc = p_t1 @ rotation_c_t1(c_x, c_y, roll).T + t
    m = pc @ camera.K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return m[:, :2] / m[:, 2:3]


def residuals_doc002(params, obs: Doc002Observations, *, model: str = "rigid"):
    """Reprojection residuals of eq (14) and their Jacobian, batched.

    Returns ``r`` (N, 2) = projected - measured [px] and ``J`` (N, 2, 8) = d r / d params in
    :data:`PARAM_NAMES` order [px/rad, px/m] (analytic)."""
    _check_model(model)
    p = _param_vector(params)
    g, h, c_x, c_y, roll, t = _split_params(p)
    cam = obs.camera
    s = face_sign(obs.e) if model == "face_signed" else np.ones(len(obs))
    q = obs.points_w - obs.station
    MA = rotation_a(obs.a + g)
    ME = rotation_e(obs.e + s * h)
    qa = np.einsum("nij,nj->ni", MA, q)
    p1 = np.einsum("nij,nj->ni", ME, qa)
    t_eff = np.stack([np.full_like(s, t[0]), s * t[1], s * t[2]], axis=-1)
    d = p1 - t_eff
    Rr, Rcx, Rcy = rot_x(-roll), rot_y(c_x), rot_z(-c_y)
    C = Rr @ Rcx @ Rcy
    pc = d @ C.T
    uv = _pixels(pc, cam)
    Gx, Gy, Gz = generator(0), generator(1), generator(2)
    dpc = np.empty((len(obs), 3, N_PARAMS))
    dpc[:, :, 0] = np.einsum("ij,njk,kl,nl->ni", C, ME, Gy, qa)          # d rot_y(a+g)/dg = rot_y Gy = Gy rot_y
    dpc[:, :, 1] = -s[:, None] * (p1 @ (C @ Gz).T)                      # d rot_z(-psi)/dpsi = -Gz rot_z(-psi)
    dpc[:, :, 2] = d @ (Rr @ Gy @ Rcx @ Rcy).T
    dpc[:, :, 3] = -(d @ (Rr @ Rcx @ Gz @ Rcy).T)
    dpc[:, :, 4] = -(pc @ Gx.T)
    dpc[:, :, 5] = -C[:, 0]
    dpc[:, :, 6] = -s[:, None] * C[:, 1]
    dpc[:, :, 7] = -s[:, None] * C[:, 2]
    x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
    dproj = np.zeros((len(obs), 2, 3))
    dproj[:, 0, 0] = cam.f_x * z / x**2
    dproj[:, 0, 2] = -cam.f_x / x
    dproj[:, 1, 0] = cam.f_y * y / x**2
    dproj[:, 1, 1] = -cam.f_y / x
    J = dproj @ dpc
    return uv - obs.uv, J


# --------------------------------------------------------------------------------------------------------------
# Linear method, eqs (6)-(13)
# --------------------------------------------------------------------------------------------------------------

@dataclass
class PoleDirection:
    """Eq (6): azimuth theta_AP [rad, clockwise from north, in [0, 2 pi)], elevation theta_EP [rad] and
    distance L [m] of a pole top from the station."""

    azimuth: float
    elevation: float
    distance: float


def pole_direction(station, pole) -> PoleDirection:
    """Eq (6) with atan2: direction of ``pole`` (3,) seen from ``station`` (3,), both in W [m]."""
    d = np.asarray(pole, float).reshape(3) - np.asarray(station, float).reshape(3)
    L = float(np.linalg.norm(d))
    if L == 0.0:
        raise GeometryError(f"pole {np.asarray(pole).tolist()} coincides with the station")
    return PoleDirection(float(wrap_two_pi(np.arctan2(d[2], d[0]))), float(np.arcsin(d[1] / L)), L)


def face_right_pointing(azimuth, elevation) -> tuple[float, float]:
    """Eq (10): face-right readings (theta_AI, theta_EI) = (theta_AP + pi, pi - theta_EP) [rad], azimuth
    wrapped to [0, 2 pi)."""
    return float(wrap_two_pi(azimuth + np.pi)), float(np.pi - elevation)


def nominal_pointing(direction: PoleDirection, face: str) -> tuple[float, float]:
    """Readings (a, e) [rad] that point the sight axis at the pole in ``face`` (eqs 6 and 10)."""
    if face == "left":
        return direction.azimuth, direction.elevation
    return face_right_pointing(direction.azimuth, direction.elevation)


def t_z_from_face_left(A_p1, A_p2, L1, L2, camera: Doc002Camera) -> float:
    """Eq (8) solved for t_z [m]: A_p1 - t_z/L1 / Delta_x = A_p2 - t_z/L2 / Delta_x, from the face-left
    horizontal pixel coordinates A_p1 (near, L1 [m]) and A_p2 (far, L2 [m])."""
    if L1 == L2:
        raise ObservabilityError(f"eq (8) needs two poles at different distances, got L1 = L2 = {L1} m")
    dx, _ = camera.angle_per_pixel
    return float((A_p1 - A_p2) * dx * L1 * L2 / (L2 - L1))


def t_y_from_face_left(C_p1, C_p2, L1, L2, camera: Doc002Camera) -> float:
    """Eq (9): t_y = (C_p1 - C_p2) Delta_y L1 L2 / (L2 - L1) [m] from the face-left vertical pixel coordinates."""
    if L1 == L2:
        raise ObservabilityError(f"eq (9) needs two poles at different distances, got L1 = L2 = {L1} m")
    _, dy = camera.angle_per_pixel
    return float((C_p1 - C_p2) * dy * L1 * L2 / (L2 - L1))


def face_right_errors(A_p, A_p_r, C_p, C_p_r, t_y, t_z, L, camera: Doc002Camera, *,
                      variant: str = "document") -> tuple[float, float, float, float]:
    """Eqs (12)-(13): (g, c_x, h, c_y) [rad] from the face-left (A_p, C_p) and face-right (A'_p, C'_p) pixel
    coordinates of the same pole (distance L [m]) and the projection centre t_y, t_z [m].

    ``variant='document'``: as printed (the parallax angle atan(t_z/L) resp. atan(t_y/L) enters g resp. h).
    ``variant='eq5'``: the first-order consequence of the rigid eq (5): g = (A - A') Dx / 2,
    c_x = (A + A' - 2 u0) Dx / 2 - atan(t_z/L); only h + c_y = (C + C' - 2 v0) Dy / 2 - atan(t_y/L) is
    determined, returned as h = 0, c_y = h + c_y."""
    dx, dy = camera.angle_per_pixel
    ang_z = np.arctan(t_z / L)
    ang_y = np.arctan(t_y / L)
    if variant == "document":
        g = ((A_p - A_p_r) * dx - 2.0 * ang_z) / 2.0
        c_x = (A_p + A_p_r - 2.0 * camera.u0) * dx / 2.0
        h = ((C_p - C_p_r) * dy - 2.0 * ang_y) / 2.0
        c_y = (C_p + C_p_r - 2.0 * camera.v0) * dy / 2.0
    elif variant == "eq5":
        g = (A_p - A_p_r) * dx / 2.0
        c_x = (A_p + A_p_r - 2.0 * camera.u0) * dx / 2.0 - ang_z
        h = 0.0
        c_y = (C_p + C_p_r - 2.0 * camera.v0) * dy / 2.0 - ang_y
    else:
        raise InputError(f"unknown linear variant {variant!r}; expected one of {LINEAR_VARIANTS}")
    return float(g), float(c_x), float(h), float(c_y)


@dataclass
class LinearEstimate:
    """Result of :func:`two_pole_linear`: ``params`` (t_x = 0 and roll = 0 by construction, section 3.4),
    the pole directions of eq (6), the reduced pixel coordinates used (keys 'near_left', 'far_left', and
    '<pole>_right'), the face-right pole and the variant.  With variant 'eq5' only h + c_y is determined
    (``h_identified`` False)."""

    params: Doc002Params
    near: PoleDirection
    far: PoleDirection
    pixels: dict
    face_right_pole: str
    variant: str
    h_identified: bool


def _nominal_image(meas: TwoPoleMeasurements, pole: str, face: str, direction: PoleDirection,
                   reduce_pointing: bool, max_offset: float):
    """The image of (pole, face) nearest the nominal pointing, its pixel reduced to the nominal pointing to
    first order: the sight turned by (da, de) moves the pole by (+-f_x da cos(theta_EP), +-f_y de)."""
    cands = [im for im in meas.images if im.pole == pole and im.face == face]
    if not cands:
        raise ObservabilityError(f"the linear method needs a face-{face} image of the {pole} pole; none given")
    a0, e0 = nominal_pointing(direction, face)
    s = 1.0 if face == "left" else -1.0
    offs = [(float(wrap_pi(im.a - a0)), s * (im.e - e0)) for im in cands]   # (da, reduced elevation offset)
    k = int(np.argmin([np.hypot(da * np.cos(direction.elevation), de) for da, de in offs]))
    im, (da, de) = cands[k], offs[k]
    if np.hypot(da * np.cos(direction.elevation), de) > max_offset:
        raise InputError(f"no face-{face} image of the {pole} pole near the nominal pointing of eq "
                         f"({'6' if face == 'left' else '10'}); nearest is off by (da, de) = "
                         f"({float(deg_from_rad(da)):.4f}, {float(deg_from_rad(de)):.4f}) deg > {float(deg_from_rad(max_offset)):.4f} deg")
    u, v = im.u, im.v
    if reduce_pointing:
        u -= s * meas.camera.f_x * da * np.cos(direction.elevation)
        v -= s * meas.camera.f_y * de
    return u, v


def two_pole_linear(meas: TwoPoleMeasurements, *, variant: str = "document", face_right_pole: str = "near",
                    reduce_pointing: bool = True, max_pointing_offset: float = 1e-3) -> LinearEstimate:
    """Algorithm of section 3.4, steps 1-3: eq (6) for both poles, eqs (8)-(9) from the face-left images of
    the near and far poles (t_x = 0), eqs (12)-(13) from the face-left and face-right images of
    ``face_right_pole``.  Uses, per (pole, face), the image nearest the nominal pointing (within
    ``max_pointing_offset`` [rad]); with ``reduce_pointing`` its pixel is first reduced to the exact nominal
    pointing (a no-op for exact pointing, as in the document)."""
    if variant not in LINEAR_VARIANTS:
        raise InputError(f"unknown linear variant {variant!r}; expected one of {LINEAR_VARIANTS}")
    if face_right_pole not in POLES:
        raise InputError(f"face_right_pole must be one of {POLES}, got {face_right_pole!r}")
    near = pole_direction(meas.station, meas.near_pole)
    far = pole_direction(meas.station, meas.far_pole)
    if near.distance >= far.distance:
        raise InputError(f"near pole ({near.distance:.3f} m) is not nearer than the far pole ({far.distance:.3f} m)")
    px = {"near_left": _nominal_image(meas, "near", "left", near, reduce_pointing, max_pointing_offset),
          "far_left": _nominal_image(meas, "far", "left", far, reduce_pointing, max_pointing_offset)}
    cam = meas.camera
    t_z = t_z_from_face_left(px["near_left"][0], px["far_left"][0], near.distance, far.distance, cam)
    t_y = t_y_from_face_left(px["near_left"][1], px["far_left"][1], near.distance, far.distance, cam)
    sel = near if face_right_pole == "near" else far
    key = f"{face_right_pole}_right"
    px[key] = _nominal_image(meas, face_right_pole, "right", sel, reduce_pointing, max_pointing_offset)
    A_p, C_p = px[f"{face_right_pole}_left"]
    A_r, C_r = px[key]
    g, c_x, h, c_y = face_right_errors(A_p, A_r, C_p, C_r, t_y, t_z, sel.distance, cam, variant=variant)
    params = Doc002Params(g=g, h=h, c_x=c_x, c_y=c_y, roll=0.0, t_x=0.0, t_y=t_y, t_z=t_z)
    return LinearEstimate(params, near, far, px, face_right_pole, variant, variant == "document")


# --------------------------------------------------------------------------------------------------------------
# LM refinement, eq (14)
# --------------------------------------------------------------------------------------------------------------

@dataclass
class Doc002Refinement:
    """Result of :func:`refine_doc002`: ``params``; residuals (N, 2) [px] and Jacobian (N, 2, 8) at the
    solution; ``cost`` = 0.5 sum r^2 [px^2]; ``sigma0`` [px]; ``iterations``; ``converged``; ``rank`` of the
    column-scaled Jacobian of the free parameters and ``n_free`` (rank < n_free: some combination, e.g.
    h + c_y in the rigid model, is not determined and kept at its initial split by the damping);
    ``covariance`` (8, 8) ``sigma0^2 (J^T J)^-1`` (zero rows for held parameters, inf for the ``unbounded``
    ones, in a combination the data do not determine; not reported by the document); ``reason`` why the LM
    stopped; ``warnings`` in words: no convergence, parameters the data cannot (or can hardly) separate."""

    params: Doc002Params
    residuals: np.ndarray
    jacobian: np.ndarray
    cost: float
    sigma0: float
    iterations: int
    converged: bool
    rank: int
    n_free: int
    covariance: np.ndarray | None = None
    reason: str = ""
    unbounded: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def refine_doc002(obs: Doc002Observations, initial: Doc002Params, *, model: str = "rigid",
                  t_x: str = "free", t_x_bounds: tuple[float, float] = (0.0, 0.5), fixed: tuple[str, ...] = (),
                  max_iter: int = 200, lambda0: float = 1e-3, step_tol: float = 1e-12,
                  cost_rtol: float = 1e-15) -> Doc002Refinement:
    """Levenberg-Marquardt on eq (14) (sum of *squared* reprojection errors; the printed sum of norms is not
    an LM objective) over (g, h, c_x, c_y, roll, t_x, t_y, t_z), started at ``initial`` (the linear estimate).

    ``t_x``: 'free', 'fixed' (held at its initial value) or 'bounded' (projected onto ``t_x_bounds`` [m]
    after every step; the document limits t_x to [0, 0.5] m).  ``fixed``: further names from
    :data:`PARAM_NAMES` to hold.  Marquardt damping J^T J + lambda diag(J^T J) on column-scaled Jacobians, so
    degenerate directions stay where they start.  Raises ConvergenceError on a non-finite cost."""
    _check_model(model)
    if t_x not in ("free", "fixed", "bounded"):
        raise InputError(f"t_x must be 'free', 'fixed' or 'bounded', got {t_x!r}")
    unknown = [n for n in fixed if n not in PARAM_NAMES]
    if unknown:
        raise InputError(f"unknown parameter names {unknown} in fixed; expected some of {PARAM_NAMES}")
    lo, hi = (float(b) for b in t_x_bounds)
    if t_x == "bounded" and not lo <= hi:
        raise InputError(f"t_x_bounds must be (low, high) with low <= high, got {t_x_bounds}")
    fixed = set(fixed) | ({"t_x"} if t_x == "fixed" else set())
    free = np.array([n not in fixed for n in PARAM_NAMES])
    n_free = int(free.sum())
    if 2 * len(obs) < n_free:
        raise ObservabilityError(f"{len(obs)} image points give {2 * len(obs)} equations for {n_free} parameters")

    def project_bounds(p):
        if t_x == "bounded":
            p[5] = min(max(p[5], lo), hi)
        return p

    def fn(p):
        r, J = residuals_doc002(p, obs, model=model)
        return r.reshape(-1), J[:, :, free].reshape(-1, n_free)

    run = marquardt(fn, initial.as_vector(), free, lambda0=lambda0, max_iter=max_iter, step_tol=step_tol,
                    cost_rtol=cost_rtol, project=project_bounds, grad_rtol=1e-9)
    p, J, cost, it = run.p, run.J, run.cost, run.iterations
    # a stall of the bounded t_x: no descent within the bounds, a bounded minimum
    converged = run.converged or (run.stalled and t_x == "bounded")
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0.0] = 1.0
    sv = np.linalg.svd(J / scale, compute_uv=False)
    rank = int(np.sum(sv > 1e-7 * sv[0])) if sv.size else 0
    dof = 2 * len(obs) - n_free
    sigma0 = float(np.sqrt(2.0 * cost / dof)) if dof > 0 else float("nan")
    prec = a_posteriori_covariance(J, sigma0, free, PARAM_NAMES, PARAM_UNITS)
    warning = "" if converged else run.warning(PARAM_NAMES, "the document's LM")
    r_full, J_full = residuals_doc002(p, obs, model=model)
    return Doc002Refinement(Doc002Params.from_vector(p), r_full, J_full, cost, sigma0, it, converged, rank, n_free,
                            prec.covariance, run.reason, prec.unbounded, ((warning,) if warning else ()) + prec.warnings)


# --------------------------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------------------------

def reprojection_mean_abs(params, obs: Doc002Observations, *, model: str = "rigid") -> tuple[float, float]:
    """Section 4.2 statistic: mean |reprojection error| horizontally and vertically [px] over all images."""
    r, _ = residuals_doc002(params, obs, model=model)
    return float(np.mean(np.abs(r[:, 0]))), float(np.mean(np.abs(r[:, 1])))


def rigid_invariants(params) -> dict:
    """The combinations the rigid eq (5) determines [rad, m]: g, c_x, roll, h + c_y and the projection centre
    in the sight frame pitched by c_y, ``t_pitched = rot_z(-c_y) t`` (3,) -- (h + d, c_y - d, rot_z(-d) t)
    gives exactly the same images for every d, so h, c_y, t_x, t_y are not separately determined."""
    p = Doc002Params.from_vector(_param_vector(params))
    return {"g": p.g, "c_x": p.c_x, "roll": p.roll, "h_plus_c_y": p.h + p.c_y,
            "t_pitched": rot_z(-p.c_y) @ np.array([p.t_x, p.t_y, p.t_z])}


def parameter_errors(estimate: Doc002Params, truth: Doc002Params) -> dict:
    """Absolute errors |estimate - truth| per name of :data:`PARAM_NAMES` [rad, m], plus 'h_plus_c_y' (the
    combination the rigid model determines)."""
    out = {n: abs(getattr(estimate, n) - getattr(truth, n)) for n in PARAM_NAMES}
    out["h_plus_c_y"] = abs((estimate.h + estimate.c_y) - (truth.h + truth.c_y))
    return out
