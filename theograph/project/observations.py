"""Observation tables of a project, read from CSV into internal units (rad, m, px).

Four file types (docs/project-format.md lists their columns): image measurements, telescope sightings,
slope distances and control points.  Every reader checks each cell and names file, line and column of
the first problem; cross-references (station and point names) are checked by the project loader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError
from theograph.project.csvfile import Column, CsvTable, read_csv

ROLES = ("calibration", "intersection")
_FACES = {"left": "left", "l": "left", "i": "left", "1": "left", "fl": "left",
          "right": "right", "r": "right", "ii": "right", "2": "right", "fr": "right"}


@dataclass
class ImageObservations:
    """Pixel measurements of points in images taken at encoder readings.

    ``station``, ``image``, ``point``, ``face`` (M,) names; ``camera`` (M,) the camera of each row (from
    the file's ``camera`` column, else the station's one camera, filled in by the loader); ``a_rad``,
    ``e_rad`` (M,) raw encoder readings; ``uv_px`` (M, 2); ``sigma_px`` (M, 2); ``reading_sigma_rad`` (M, 2)
    or None; ``lines`` (M,) CSV lines.
    """

    path: str
    name: str
    role: str
    station: list[str]
    image: list[str]
    point: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    sigma_px: np.ndarray
    face: list[str]
    lines: list[int]
    reading_sigma_rad: np.ndarray | None = None
    robust: tuple[str, float | None] | None = None
    camera: list[str | None] = field(default_factory=list)
    kind: str = "image"

    def __len__(self):
        return len(self.point)

    def labels(self) -> list[str]:
        base = _basename(self.path)
        return [f"{base}:{ln} {s} {i} {p}" for ln, s, i, p in zip(self.lines, self.station, self.image, self.point)]


@dataclass
class Sightings:
    """Telescope readings on targets: ``a_rad`` horizontal, ``e_rad`` elevation readings (M,) (from
    zenith angles: E = 90 deg - V); ``sigma_a_rad``, ``sigma_e_rad`` (M,)."""

    path: str
    name: str
    role: str
    station: list[str]
    point: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    sigma_a_rad: np.ndarray
    sigma_e_rad: np.ndarray
    face: list[str]
    lines: list[int]
    centring_sigma_m: float = 0.0
    robust: tuple[str, float | None] | None = None
    kind: str = "sighting"

    def __len__(self):
        return len(self.point)

    def labels(self) -> list[str]:
        base = _basename(self.path)
        return [f"{base}:{ln} {s} {p} {f}" for ln, s, p, f in zip(self.lines, self.station, self.point, self.face)]


@dataclass
class Distances:
    """Slope distances ``dist_m`` (M,) from the station's rotation centre to points, ``sigma_m`` (M,)."""

    path: str
    name: str
    role: str
    station: list[str]
    point: list[str]
    dist_m: np.ndarray
    sigma_m: np.ndarray
    lines: list[int]
    robust: tuple[str, float | None] | None = None
    kind: str = "distance"

    def __len__(self):
        return len(self.point)

    def labels(self) -> list[str]:
        base = _basename(self.path)
        return [f"{base}:{ln} {s} {p}" for ln, s, p in zip(self.lines, self.station, self.point)]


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
    kind: str = "control"

    def __len__(self):
        return len(self.names)

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}


@dataclass
class ApproximatePoints:
    """Approximate coordinates of tie points and targets (starting values only), local frame, m."""

    path: str
    names: list[str]
    xyz_m: np.ndarray
    lines: list[int] = field(default_factory=list)


def _basename(path: str) -> str:
    return path.replace("\\", "/").rsplit("/", 1)[-1]


def _faces(table: CsvTable, e_rad: np.ndarray, what: str) -> list[str]:
    """Face of each row from the 'face' column (checked against the elevation reading) or the reading."""
    from_reading = ["left" if math.cos(e) >= 0 else "right" for e in e_rad]
    if not table.has("face"):
        return from_reading
    out = []
    for r, (text, guess) in enumerate(zip(table.cells("face"), from_reading)):
        if text == "":
            out.append(guess)
            continue
        face = _FACES.get(text.lower())
        if face is None:
            raise table.error(f"expected 'left' or 'right' (or L/R, I/II), got {text!r}", r, "face")
        if face != guess:
            deg = math.degrees(e_rad[r])
            raise table.error(
                f"face {text!r} does not match the {what} reading {deg:.4f} deg (face left has the "
                f"elevation in (-90, 90) deg, face right its supplement); check the column units", r, "face")
        out.append(face)
    return out


def _sigma(table: CsvTable, slot: str, default: float | None, what: str, file_key: str):
    if table.has(slot):
        vals = table.values(slot, required=default is None, default=default, positive=True)
        return vals
    if default is None:
        raise table.error(f"no {what}: add a column {file_key!r} or a default in the project file",
                          column=file_key)
    return np.full(len(table), float(default))


def read_image_file(path, *, name: str, role: str, sigma_px: float | None = None,
                    reading_sigma_rad: tuple[float, float] | None = None, robust=None) -> ImageObservations:
    """Columns: station, [camera,] image, point, a_<angle>, e_<angle>, u_px, v_px[, sigma_px | sigma_u_px,
    sigma_v_px][, sigma_a_<angle>, sigma_e_<angle>][, face]."""
    t = read_csv(path)
    t.match([
        Column("station", "text", ("station",), True), Column("camera", "text", ("camera",)),
        Column("image", "text", ("image",), True),
        Column("point", "text", ("point",), True), Column("a", "angle", ("a",), True),
        Column("e", "angle", ("e",), True), Column("u", "px", ("u",), True), Column("v", "px", ("v",), True),
        Column("sigma", "px", ("sigma",)), Column("sigma_u", "px", ("sigma_u",)),
        Column("sigma_v", "px", ("sigma_v",)), Column("sigma_a", "angle", ("sigma_a",)),
        Column("sigma_e", "angle", ("sigma_e",)), Column("face", "text", ("face",)),
    ])
    if t.has("sigma") and (t.has("sigma_u") or t.has("sigma_v")):
        raise t.error("give either 'sigma_px' or 'sigma_u_px' and 'sigma_v_px', not both", column="sigma_px")
    if t.has("sigma_u") != t.has("sigma_v"):
        raise t.error("'sigma_u_px' and 'sigma_v_px' come together", column="sigma_u_px")
    a, e = t.values("a"), t.values("e")
    uv = np.column_stack([t.values("u"), t.values("v")])
    if t.has("sigma_u"):
        sig = np.column_stack([_sigma(t, "sigma_u", sigma_px, "pixel sigma", "sigma_u_px"),
                               _sigma(t, "sigma_v", sigma_px, "pixel sigma", "sigma_v_px")])
    else:
        s = _sigma(t, "sigma", sigma_px, "pixel sigma", "sigma_px")
        sig = np.column_stack([s, s])
    rs = None
    if t.has("sigma_a") or t.has("sigma_e") or reading_sigma_rad is not None:
        da, de = reading_sigma_rad if reading_sigma_rad is not None else (None, None)
        rs = np.column_stack([_sigma(t, "sigma_a", da, "azimuth reading sigma", "sigma_a_arcsec"),
                              _sigma(t, "sigma_e", de, "elevation reading sigma", "sigma_e_arcsec")])
    face = _faces(t, e, "elevation")
    camera = [c or None for c in t.texts("camera")] if t.has("camera") else [None] * len(t)
    return ImageObservations(t.path, name, role, t.texts("station"), t.texts("image"), t.texts("point"), a, e,
                             uv, sig, face, t.lines, rs, robust, camera)


def read_sighting_file(path, *, name: str, role: str, sigma_hz_rad: float | None = None,
                       sigma_v_rad: float | None = None, centring_sigma_m: float = 0.0,
                       robust=None) -> Sightings:
    """Columns: station, point, hz_<angle> (or a_), v_<angle> | zenith_<angle> (zenith angle) or e_<angle>
    (elevation), [sigma_hz_<angle>, sigma_v_<angle>], [face]."""
    t = read_csv(path)
    t.match([
        Column("station", "text", ("station",), True), Column("point", "text", ("point",), True),
        Column("hz", "angle", ("hz", "a"), True), Column("v", "angle", ("v", "zenith", "e"), True),
        Column("sigma_hz", "angle", ("sigma_hz", "sigma_a")),
        Column("sigma_v", "angle", ("sigma_v", "sigma_zenith", "sigma_e")),
        Column("face", "text", ("face",)),
    ])
    a = t.values("hz")
    vert = t.values("v")
    e = vert if t.base("v") == "e" else math.pi / 2 - vert
    sa = _sigma(t, "sigma_hz", sigma_hz_rad, "horizontal reading sigma", "sigma_hz_arcsec")
    se = _sigma(t, "sigma_v", sigma_v_rad, "vertical reading sigma", "sigma_v_arcsec")
    face = _faces(t, e, "vertical")
    return Sightings(t.path, name, role, t.texts("station"), t.texts("point"), a, e, sa, se, face, t.lines,
                     centring_sigma_m, robust)


def read_distance_file(path, *, name: str, role: str, sigma_m: float | None = None, sigma_ppm: float = 0.0,
                       robust=None) -> Distances:
    """Columns: station, point, dist_<length>[, sigma_<length>].  The sigma is ``sigma + ppm * dist``."""
    t = read_csv(path)
    t.match([Column("station", "text", ("station",), True), Column("point", "text", ("point",), True),
             Column("dist", "length", ("dist",), True), Column("sigma", "length", ("sigma",))])
    d = t.values("dist", positive=True)
    s = _sigma(t, "sigma", sigma_m, "distance sigma", "sigma_m")
    return Distances(t.path, name, role, t.texts("station"), t.texts("point"), d, s + sigma_ppm * 1e-6 * d,
                     t.lines, robust)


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
    names = t.texts("point")
    seen: dict[str, int] = {}
    for r, n in enumerate(names):
        if n in seen:
            raise t.error(f"point {n!r} appears twice (first on line {t.lines[seen[n]]})", r, "point")
        seen[n] = r
    xyz = np.column_stack([t.values(c) for c in ("x", "y", "z")])
    m = len(t)
    cov = np.zeros((m, 3, 3))
    fixed = np.ones(m, bool)
    if any(has_sig):
        s = np.column_stack([t.values(f"sigma_{c}", required=False, default=sigma_m) for c in "xyz"])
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


def read_approximate_file(path) -> ApproximatePoints:
    """Columns: point, x_<length>, y_<length>, z_<length> (local frame)."""
    t = read_csv(path)
    t.match([Column("point", "text", ("point",), True)] + [Column(c, "length", (c,), True) for c in "xyz"])
    return ApproximatePoints(t.path, t.texts("point"), np.column_stack([t.values(c) for c in "xyz"]), t.lines)
