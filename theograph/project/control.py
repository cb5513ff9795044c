"""The ``[control]``, ``[points]`` and ``[poses]`` tables of a project: surveyed points that define the frame
(fixed, or under their surveyed covariance), approximate coordinates of unknown points (starting values only),
and exterior orientations of free images (starting values, held, or under a prior)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError
from theograph.files.csvfile import Column, read_csv
from theograph.files.ranges import check_column, checked_values


@dataclass
class ControlPoints:
    """Surveyed points in the local frame: ``xyz_m`` (M, 3); ``cov_m2`` (M, 3, 3) (zeros where ``fixed``);
    ``fixed`` (M,) points held exactly; ``source_xyz`` (M, 3) as written in the file (``crs`` units)."""

    path: str
    names: list[str]
    xyz_m: np.ndarray
    cov_m2: np.ndarray
    fixed: np.ndarray
    lines: list[int]
    crs: str = "local"
    source_xyz: np.ndarray | None = None

    def __len__(self):
        return len(self.names)

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}


POSE_STATES = ("free", "fixed", "prior")


@dataclass
class GivenPoses:
    """Exterior orientations of free images (``[poses]``), local frame: ``pose`` (P, 6) pose vectors
    (:data:`~theograph.model.free_camera.POSE_PARAMETERS`), ``opk_rad`` (P, 3) omega, phi, kappa as written;
    ``state`` (P,) 'free' (a starting value), 'fixed' (held) or 'prior'; ``sigma`` (P, 6) the prior's sigmas of
    x, y, z (m) and omega, phi, kappa (rad), NaN where none (a group of three without sigmas is free)."""

    path: str
    images: list[str]
    pose: np.ndarray
    opk_rad: np.ndarray
    state: list[str]
    sigma: np.ndarray
    lines: list[int] = field(default_factory=list)

    def __len__(self):
        return len(self.images)

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.images)}


_POSE_POSITION = ("x", "y", "z")
_POSE_ANGLES = ("omega", "phi", "kappa")


def read_poses_file(path, state: str = "free") -> GivenPoses:
    """Columns: image, x_<length>, y_<length>, z_<length> (projection centre, local frame), omega_<angle>,
    phi_<angle>, kappa_<angle> (photogrammetry's ``R_world_photo = rot_x(omega) rot_y(phi) rot_z(kappa)``,
    :func:`~theograph.model.free_camera.pose_from_opk`); optional ``camera`` (read, not used: the observations
    say which camera took an image), ``state`` ('free', 'fixed', 'prior'; empty:
    ``state``, or 'prior' where the row has sigmas) and the prior's sigmas ``sigma_x_<length>``, ``sigma_y_``,
    ``sigma_z_`` and ``sigma_omega_<angle>``, ``sigma_phi_``, ``sigma_kappa_`` (each group all or none)."""
    from theograph.model.free_camera import gimbal_lock, pose_from_opk

    t = read_csv(path)
    t.match([Column("image", "text", ("image",), True), Column("state", "text", ("state",)),
             Column("camera", "text", ("camera",))]  # which camera took it (calibrate's poses.csv): for people
            + [Column(c, "length", (c,), True) for c in _POSE_POSITION]
            + [Column(c, "angle", (c,), True) for c in _POSE_ANGLES]
            + [Column(f"sigma_{c}", "length", (f"sigma_{c}",)) for c in _POSE_POSITION]
            + [Column(f"sigma_{c}", "angle", (f"sigma_{c}",)) for c in _POSE_ANGLES])
    images = t.unique_texts("image", "image")
    xyz = np.column_stack([checked_values(t, c, "coordinate") for c in _POSE_POSITION])
    opk = np.column_stack([checked_values(t, c, "angle") for c in _POSE_ANGLES])
    m = len(t)
    sigma = np.full((m, 6), np.nan)
    for k, (c, quantity) in enumerate([(c, "sigma_length") for c in _POSE_POSITION]
                                      + [(c, "sigma_angle") for c in _POSE_ANGLES]):
        if t.has(f"sigma_{c}"):
            sigma[:, k] = t.values(f"sigma_{c}", required=False)
            check_column(t, f"sigma_{c}", sigma[:, k], quantity)
    cells = t.texts("state", required=False) if t.has("state") else [""] * m
    states = []
    for r in range(m):
        for group in (_POSE_POSITION, _POSE_ANGLES):
            k0 = 0 if group is _POSE_POSITION else 3
            given = np.isfinite(sigma[r, k0:k0 + 3])
            if given.any() and not given.all():
                missing = f"sigma_{group[int(np.argmin(given))]}"
                named = t.column_name(missing) if t.has(missing) else None
                raise t.error(f"sigmas of {', '.join(group)} come together; {named or missing} is "
                              f"{'empty' if named else 'missing'}", r,
                              named or t.column_name(f"sigma_{group[int(np.argmax(given))]}"))
        has_sigma = bool(np.isfinite(sigma[r]).any())
        st = cells[r].strip().lower() or ("prior" if has_sigma else state)
        if st not in POSE_STATES:
            raise t.error(f"expected a state {' or '.join(map(repr, POSE_STATES))}, got {cells[r]!r}", r,
                          t.column_name("state"))
        if st == "prior" and not has_sigma:
            raise t.error("a prior needs sigmas: sigma_x/y/z, sigma_omega/phi/kappa or both groups", r,
                          t.column_name("state") if t.has("state") else "image")
        if st == "prior" and np.isfinite(sigma[r, 3]) and gimbal_lock(opk[r, 1]):
            raise t.error(f"phi = {t.cells('phi')[r].strip()} is at the gimbal lock of omega, phi, kappa (within "
                          "0.006 deg of +-90 deg: only omega + kappa or omega - kappa is defined there), so the "
                          "angles' sigmas cannot be applied; leave the row's sigma_omega/phi/kappa cells empty (a "
                          "prior on the centre only)", r, t.column_name("phi"))
        if st != "prior" and has_sigma:
            first = next(c for k, c in enumerate(_POSE_POSITION + _POSE_ANGLES) if np.isfinite(sigma[r, k]))
            raise t.error(f"the row has sigmas, which make a prior, and the state {st!r}; leave out the sigmas or "
                          "the state", r, t.column_name(f"sigma_{first}"))
        states.append(st)
    return GivenPoses(t.path, images, pose_from_opk(opk[:, 0], opk[:, 1], opk[:, 2], xyz), opk, states, sigma,
                      t.lines)


@dataclass
class ApproximatePoints:
    """Approximate coordinates of tie points and targets (starting values only), local frame, m."""

    path: str
    names: list[str]
    xyz_m: np.ndarray
    lines: list[int] = field(default_factory=list)


_COV = (("xx", 0, 0), ("xy", 0, 1), ("xz", 0, 2), ("yy", 1, 1), ("yz", 1, 2), ("zz", 2, 2))


def read_control_file(path, *, crs: str = "local", frame=None, sigma_m: float | None = None,
                      cov_units: str = "metric") -> ControlPoints:
    """Columns: point, x_<length>, y_<length>, z_<length> (local frame) or x_crs, y_crs, z_crs (in the
    units of ``crs``, longitude/easting first); optional sigma_x_<length>, sigma_y_, sigma_z_ or the six
    cov_xx_<area> ... cov_zz_<area> (m2, mm2).  Rows without any sigma are fixed points."""
    t = read_csv(path)
    local = crs == "local"
    cols = [Column("point", "text", ("point",), True)]
    if local:
        cols += [Column(c, "length", (c,), True) for c in ("x", "y", "z")]
    else:
        cols += [Column(c, "number", (f"{c}_crs",), True) for c in ("x", "y", "z")]
    cols += [Column(f"sigma_{c}", "length", (f"sigma_{c}",)) for c in ("x", "y", "z")]
    cols += [Column(f"cov_{k}", "area", (f"cov_{k}",)) for k, _, _ in _COV]
    t.match(cols)
    has_sig = [t.has(f"sigma_{c}") for c in "xyz"]
    has_cov = [t.has(f"cov_{k}") for k, _, _ in _COV]
    if any(has_sig) and any(has_cov):
        raise t.error("give either sigma_x/y/z or the covariance columns cov_xx ... cov_zz, not both",
                      column="sigma_x_m" if has_sig[0] else "cov_xx_m2")
    if any(has_sig) and not all(has_sig):
        raise t.error("sigma_x, sigma_y and sigma_z come together", column="sigma_x_m")
    if any(has_cov) and not all(has_cov):
        missing = [f"cov_{k}_m2" for (k, _, _), h in zip(_COV, has_cov) if not h]
        raise t.error(f"the covariance needs all six columns; missing {', '.join(missing)}", column=missing[0])
    names = t.unique_texts("point", "point")
    xyz = np.column_stack([checked_values(t, c, "coordinate") for c in ("x", "y", "z")])
    _check_apart(t, names, xyz)
    m = len(t)
    cov = np.zeros((m, 3, 3))
    fixed = np.ones(m, bool)
    if any(has_sig):
        s = np.column_stack([t.values(f"sigma_{c}", required=False, default=sigma_m) for c in "xyz"])
        for k, c in enumerate("xyz"):
            check_column(t, f"sigma_{c}", s[:, k], "sigma_length", skip_zero=True)
        for r in range(m):
            given = np.isfinite(s[r])
            if given.any() and not given.all():
                raise t.error("give all three sigmas or none (a fixed point)", r,
                              t.column_name(f"sigma_{'xyz'[int(np.argmin(given))]}"))
            if given.all():
                if np.any(s[r] < 0):
                    raise t.error(f"sigmas must be >= 0, got {s[r].tolist()}", r, t.column_name("sigma_x"))
                fixed[r] = bool(np.all(s[r] == 0))
                cov[r] = np.diag(s[r] ** 2)
                if not fixed[r] and np.any(s[r] == 0):
                    raise t.error("a sigma of 0 fixes a coordinate; fix the point (all sigmas 0) or give "
                                  "positive sigmas", r, t.column_name("sigma_x"))
    elif any(has_cov):
        vals = {k: t.values(f"cov_{k}", required=False) for k, _, _ in _COV}
        for r in range(m):
            given = [np.isfinite(vals[k][r]) for k, _, _ in _COV]
            if any(given) and not all(given):
                raise t.error("give all six covariance cells or none (a fixed point)", r,
                              t.column_name(f"cov_{_COV[given.index(False)][0]}"))
            if all(given):
                for k, i, j in _COV:
                    cov[r, i, j] = cov[r, j, i] = vals[k][r]
                fixed[r] = not np.any(cov[r])
                if not fixed[r] and np.min(np.linalg.eigvalsh(cov[r])) <= 0:
                    raise t.error(f"the covariance {cov[r].tolist()} m^2 is not positive definite", r,
                                  t.column_name("cov_xx"))
    elif sigma_m is not None:
        cov[:] = np.eye(3) * sigma_m**2
        fixed[:] = sigma_m == 0
    source = xyz.copy()
    if not local:
        try:
            xyz = frame.local_from_crs(source, crs)
            free = ~fixed
            if np.any(free):
                cov[free] = frame.cov_local_from_crs(source[free], cov[free], crs, cov_units=cov_units)
        except InputError as exc:
            raise t.error(f"cannot transform the coordinates from {crs!r} into the local frame: {exc}") from None
    return ControlPoints(t.path, names, xyz, cov, fixed, t.lines, crs, source)


def _check_apart(t, names: list[str], xyz: np.ndarray) -> None:
    """Distinct control points at identical coordinates (M, 3) are one mark copied under two names: their
    sightings cannot be told apart, and a network of such points is singular."""
    first: dict[tuple, int] = {}
    for r, p in enumerate(map(tuple, xyz)):
        r0 = first.setdefault(p, r)
        if r0 != r:
            raise t.error(f"points {names[r0]!r} (line {t.lines[r0]}) and {names[r]!r} have the same coordinates "
                          f"{list(map(float, p))}: two marks cannot stand at one place (a copied row?)", r,
                          t.column_name("x"))


# a result's points.csv (theograph.results) reads as approximate coordinates as it is: these columns of it
# are recognised and not used
_RESULT_POINT_COLUMNS = ([Column("fixed", "text", ("fixed",))]
                         + [Column(f"sigma_{c}", "length", (f"sigma_{c}",)) for c in "xyz"]
                         + [Column(f"cov_{ab}", "area", (f"cov_{ab}",)) for ab in ("xy", "xz", "yz")])


def read_approximate_file(path) -> ApproximatePoints:
    """Columns: point, x_<length>, y_<length>, z_<length> (local frame); a result's ``points.csv`` reads as it
    is (its ``fixed``, sigma and covariance columns are not used)."""
    t = read_csv(path)
    t.match([Column("point", "text", ("point",), True)] + [Column(c, "length", (c,), True) for c in "xyz"]
            + _RESULT_POINT_COLUMNS)
    xyz = np.column_stack([checked_values(t, c, "coordinate") for c in "xyz"])
    return ApproximatePoints(t.path, t.unique_texts("point", "point"), xyz, t.lines)
