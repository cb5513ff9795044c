"""AICON-style flat files: interior orientations (``.ior``), exterior orientations (``.eor``), object
coordinates (``.obc``), photo coordinates (``.phc``) and scale bars (``.scale``), read into a project folder
and written from a project or a result.

The layout is that read by M. Lösler's JAiCov (applied-geodesy/bundle-adjustment, "Import procedure for
Aicon-specific flat files", 2025) and shown by its example files; it is not verified against files written
by AICON's own software.  docs/close-range.md states every column with its unit.  Whitespace separates the
fields; lines starting with ``#`` and blank lines are skipped.  Lengths are millimetres (sensor and object),
angles radians, image coordinates x right and y up from the sensor's centre; the collinearity equations are
those of the ``photogrammetric`` lens model (corrections evaluated at the ideal image point and added), with
``R_world_photo = rot_x(omega) rot_y(phi) rot_z(kappa)`` and the camera constant negative (image plane at
``z = ck < 0``).  AICON's balanced radial distortion (its second zero crossing ``r0``) is folded exactly into
the principal distance on reading (see :func:`camera_of`); files are written with ``r0 = 0``.

Cameras and images are numbered from 1, scale bars from 0, as JAiCov's example files number them (its
``.scale`` holds bar 0).  Every error is a :class:`~theograph.errors.FileFormatError` naming the file, the line
and the field (a short line: its first missing field).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError, InputError
from theograph.files.reading import read_input_text
from theograph.units import mm_from_m

EXTENSIONS = ("ior", "eor", "obc", "phc", "scale")
REQUIRED = ("ior", "eor", "phc")
IOR_LINES = (("camera", "internal", "ck_mm", "xh_mm", "yh_mm", "A1", "A2", "r0_mm"), ("A3",), ("B1", "B2"),
             ("C1", "C2"), ("sensor_width_mm", "sensor_height_mm", "width_px", "height_px"))
EOR_FIELDS = ("image", "camera", "X_mm", "Y_mm", "Z_mm", "omega_rad", "phi_rad", "kappa_rad", "rotation_order",
              "image_status", "orientation_status")
OBC_FIELDS = ("point", "X_mm", "Y_mm", "Z_mm", "sigma_X_mm", "sigma_Y_mm", "sigma_Z_mm", "rays", "status", "new",
              "datum")
PHC_FIELDS = ("image", "point", "x_mm", "y_mm", "sigma_x_mm", "sigma_y_mm", "residual_x_mm", "residual_y_mm",
              "code", "status", "internal")
SCALE_FIELDS = ("bar", "name", "from", "to", "length_mm", "sigma_mm", "status")
DEFAULT_FREE = ("focal_px", "cx_px", "cy_px", "a1", "a2", "b1", "b2")
"""Camera parameters an import estimates unless told otherwise: principal distance and point, A1, A2, B1, B2
(A3, C1, C2 held, as JAiCov's flat-file example does)."""


@dataclass
class Camera:
    """An interior orientation: ``c_mm`` > 0 the principal distance (``-ck``), the rest as in the file."""

    number: str
    c_mm: float
    x0_mm: float
    y0_mm: float
    A: tuple[float, float, float]
    B: tuple[float, float]
    C: tuple[float, float]
    r0_mm: float
    sensor_mm: tuple[float, float]
    size_px: tuple[int, int]
    line: int = 0

    @property
    def pixel_mm(self) -> tuple[float, float]:
        """Pixel width and height (mm)."""
        return self.sensor_mm[0] / self.size_px[0], self.sensor_mm[1] / self.size_px[1]


@dataclass
class Image:
    """An exterior orientation: ``p_mm`` (3,) projection centre, ``opk_rad`` (3,) omega, phi, kappa."""

    number: str
    camera: str
    p_mm: np.ndarray
    opk_rad: np.ndarray
    active: bool
    oriented: bool
    line: int = 0


@dataclass
class Point:
    """An object point: ``xyz_mm`` (3,), ``sigma_mm`` (3,); ``new`` an unknown point (its coordinates are
    approximate), else a control point under its sigmas (all zero: fixed)."""

    name: str
    xyz_mm: np.ndarray
    sigma_mm: np.ndarray
    rays: int
    active: bool
    new: bool
    datum: bool
    line: int = 0


@dataclass
class Photo:
    """One image measurement: ``xy_mm`` (2,), ``sigma_mm`` (2,), ``residual_mm`` (2,)."""

    image: str
    point: str
    xy_mm: np.ndarray
    sigma_mm: np.ndarray
    residual_mm: np.ndarray
    active: bool
    line: int = 0


@dataclass
class Bar:
    number: str
    name: str
    ends: tuple[str, str]
    length_mm: float
    sigma_mm: float
    active: bool
    line: int = 0


@dataclass
class FlatFiles:
    """The content of one set of flat files; ``paths`` extension -> file."""

    cameras: dict[str, Camera] = field(default_factory=dict)
    images: dict[str, Image] = field(default_factory=dict)
    points: dict[str, Point] = field(default_factory=dict)
    photos: list[Photo] = field(default_factory=list)
    bars: list[Bar] = field(default_factory=list)
    paths: dict[str, Path] = field(default_factory=dict)


# ----------------------------------------------------------------------------------- reading
class _Line:
    """The whitespace-separated fields of one line, each converted with its file, line and field in errors."""

    def __init__(self, path, no: int, tokens: list[str], names: tuple[str, ...]):
        self.path, self.no, self.tokens, self.names = str(path), no, tokens, names

    def error(self, message: str, i: int | None = None) -> FileFormatError:
        return FileFormatError(message, path=self.path, line=self.no, field=None if i is None else self.names[i])

    def text(self, i: int) -> str:
        return self.tokens[i]

    def number(self, i: int, positive: bool = False) -> float:
        return self._value(i, float, "a number", positive)

    def integer(self, i: int, positive: bool = False) -> int:
        return self._value(i, int, "an integer", positive)

    def _value(self, i: int, kind, words: str, positive: bool):
        t = self.tokens[i]
        try:
            v = kind(t)
        except ValueError:
            raise self.error(f"expected {words}, got {t!r}", i) from None
        if not np.isfinite(v):
            raise self.error(f"expected a finite number, got {t!r}", i)
        if positive and not v > 0:
            raise self.error(f"expected a positive {words.split()[-1]}, got {t!r}", i)
        return v


def _lines(path, counts: tuple[int, ...], names: tuple[str, ...], split=str.split):
    """The data lines of ``path`` as :class:`_Line`, each with one of ``counts`` fields (else an error)."""
    for no, raw in enumerate(read_input_text(path).splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        tokens = split(s)
        if len(tokens) not in counts:
            raise _count_error(path, no, s, len(tokens), counts, names)
        yield _Line(path, no, tokens, names)


def _count_error(path, no: int, text: str, got: int, counts: tuple[int, ...], names: tuple[str, ...],
                 what: str = "") -> FileFormatError:
    """A line of ``got`` fields where one of ``counts`` is expected: the error names the first missing field
    (and says which are missing), or the last expected one when there are too many."""
    want = " or ".join(str(c) for c in counts)
    full = max(counts)
    short = [c for c in counts if c > got]
    if short:  # the fields after the last one given are missing
        missing = names[got:min(short)]
        which = (f"the last field ({missing[0]}) is missing" if len(missing) == 1 else
                 f"the last {len(missing)} fields ({', '.join(missing)}) are missing")
        field = missing[0]
    else:
        which = f"{got - full} field(s) too many after {names[full - 1]}"
        field = names[full - 1]
    return FileFormatError(f"expected {want} fields{what} ({', '.join(names[:full])}), got {got}: {which}: "
                           f"{text[:80]!r}", path=str(path), line=no, field=field)


def read_ior(path) -> dict[str, Camera]:
    """Cameras of an ``.ior`` file: blocks of five lines (:data:`IOR_LINES`), one block per camera."""
    out: dict[str, Camera] = {}
    block: list[_Line] = []
    for no, raw in enumerate(read_input_text(path).splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        names = IOR_LINES[len(block)]
        tokens = s.split()
        if len(tokens) != len(names):
            raise _count_error(path, no, s, len(tokens), (len(names),), names,
                               f" on line {len(block) + 1} of a camera's five")
        block.append(_Line(path, no, tokens, names))
        if len(block) == len(IOR_LINES):
            cam = _camera(block)
            if cam.number in out:
                raise block[0].error(f"camera {cam.number!r} appears twice (first on line {out[cam.number].line})", 0)
            out[cam.number] = cam
            block = []
    if block:
        raise FileFormatError(f"the last camera has {len(block)} of its five lines", path=str(path),
                              line=block[-1].no)
    if not out:
        raise FileFormatError("no camera in the file", path=str(path), line=1)
    return out


def _camera(b: list[_Line]) -> Camera:
    first = b[0]
    first.integer(0)
    ck = first.number(2)
    if not ck < 0:
        raise first.error(f"expected a negative camera constant (the image plane at z = ck < 0), got {ck!r}", 2)
    width_px, height_px = b[4].integer(2, positive=True), b[4].integer(3, positive=True)
    return Camera(first.text(0), -ck, first.number(3), first.number(4), (first.number(5), first.number(6),
                  b[1].number(0)), (b[2].number(0), b[2].number(1)), (b[3].number(0), b[3].number(1)),
                  first.number(7), (b[4].number(0, positive=True), b[4].number(1, positive=True)),
                  (width_px, height_px), first.no)


def read_eor(path, cameras: dict[str, Camera]) -> dict[str, Image]:
    out: dict[str, Image] = {}
    for ln in _lines(path, (11,), EOR_FIELDS):
        number, cam = ln.text(0), ln.text(1)
        ln.integer(0)
        if cam not in cameras:
            raise ln.error(f"camera {cam!r} is not in the interior orientations (cameras {sorted(cameras)})", 1)
        if ln.integer(8) != 0:
            raise ln.error(f"rotation order {ln.text(8)!r} is not supported (0: omega, phi, kappa)", 8)
        status = ln.integer(10)
        if status not in (1, 2, 3):
            raise ln.error(f"expected 1 (not oriented), 2 (pre-oriented) or 3 (adjusted), got {ln.text(10)!r}", 10)
        if number in out:
            raise ln.error(f"image {number!r} appears twice (first on line {out[number].line})", 0)
        out[number] = Image(number, cam, np.array([ln.number(i) for i in (2, 3, 4)]),
                            np.array([ln.number(i) for i in (5, 6, 7)]), ln.integer(9) != 0, status != 1, ln.no)
    return out


def read_obc(path) -> dict[str, Point]:
    """Object points; a line of 4 fields (point and coordinates only) is a new point."""
    out: dict[str, Point] = {}
    for ln in _lines(path, (4, 11), OBC_FIELDS):
        name = ln.text(0)
        xyz = np.array([ln.number(i) for i in (1, 2, 3)])
        if len(ln.tokens) == 4:
            p = Point(name, xyz, np.zeros(3), 0, True, True, False, ln.no)
        else:
            sig = np.array([ln.number(i) for i in (4, 5, 6)])
            if np.any(sig < 0):
                i = 4 + int(np.argmax(sig < 0))
                raise ln.error(f"expected a sigma of 0 or more, got {ln.text(i)!r}", i)
            p = Point(name, xyz, sig, ln.integer(7), ln.integer(8) != 0, ln.integer(9) != 0, ln.integer(10) != 0,
                      ln.no)
        if name in out:
            raise ln.error(f"point {name!r} appears twice (first on line {out[name].line})", 0)
        out[name] = p
    return out


def read_phc(path, images: dict[str, Image]) -> list[Photo]:
    out = []
    for ln in _lines(path, (11,), PHC_FIELDS):
        image = ln.text(0)
        if image not in images:
            raise ln.error(f"image {image!r} is not in the exterior orientations", 0)
        sig = np.array([ln.number(4, positive=True), ln.number(5, positive=True)])
        ln.integer(8)
        ln.integer(10)
        out.append(Photo(image, ln.text(1), np.array([ln.number(2), ln.number(3)]), sig,
                         np.array([ln.number(6), ln.number(7)]), ln.integer(9) > 0, ln.no))
    return out


_QUOTED = re.compile(r'^(\S+)\s+"([^"]*)"\s*(.*)$')


def _split_scale(s: str) -> list[str]:
    m = _QUOTED.match(s)
    return [m.group(1), m.group(2), *m.group(3).split()] if m else s.split()


def read_scale(path) -> list[Bar]:
    """Scale bars: ``bar "name" from to length_mm sigma_mm status`` (the name in double quotes)."""
    out = []
    for ln in _lines(path, (7,), SCALE_FIELDS, split=_split_scale):
        out.append(Bar(ln.text(0), ln.text(1), (ln.text(2), ln.text(3)), ln.number(4, positive=True),
                       ln.number(5, positive=True), ln.integer(6) != 0, ln.no))
    return out


def find_files(folder) -> dict[str, Path]:
    """The flat files in ``folder`` by extension: one each of .ior, .eor, .phc, at most one .obc and .scale."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: expected a folder of AICON-style flat files (.ior, .eor, .phc, .obc, .scale)")
    out = {}
    for ext in EXTENSIONS:
        found = sorted(p for p in folder.iterdir() if p.suffix.lower() == f".{ext}")
        if len(found) > 1:
            raise InputError(f"{folder}: {len(found)} .{ext} files ({', '.join(p.name for p in found)}); keep one")
        if found:
            out[ext] = found[0]
        elif ext in REQUIRED:
            raise InputError(f"{folder}: no .{ext} file (needed: {', '.join('.' + e for e in REQUIRED)})")
    return out


def read_flat_files(folder) -> FlatFiles:
    """Read and cross-check the flat files in ``folder``; inactive images, points, measurements and bars are
    dropped (with the measurements of inactive images and points)."""
    paths = find_files(folder)
    ff = FlatFiles(paths=paths)
    ff.cameras = read_ior(paths["ior"])
    ff.images = read_eor(paths["eor"], ff.cameras)
    ff.points = read_obc(paths["obc"]) if "obc" in paths else {}
    photos = read_phc(paths["phc"], ff.images)
    ff.photos = [p for p in photos if p.active and ff.images[p.image].active
                 and (p.point not in ff.points or ff.points[p.point].active)]
    seen: dict[tuple[str, str], int] = {}
    for p in ff.photos:
        key = (p.image, p.point)
        if key in seen:
            raise FileFormatError(f"point {p.point!r} is measured twice in image {p.image!r} (first on line "
                                  f"{seen[key]})", path=str(paths["phc"]), line=p.line, field="point")
        seen[key] = p.line
    if not ff.photos:
        raise FileFormatError("no active measurement of an active image", path=str(paths["phc"]))
    measured = {p.point for p in ff.photos}
    for b in (read_scale(paths["scale"]) if "scale" in paths else []):
        if not b.active:
            continue
        for end, fld in zip(b.ends, ("from", "to")):
            if end not in measured:
                raise FileFormatError(f"point {end!r} is measured in no active image", path=str(paths["scale"]),
                                      line=b.line, field=fld)
        ff.bars.append(b)
    return ff


# ----------------------------------------------------------------------------------- conversions
def camera_of(cam: Camera):
    """The ``photogrammetric`` camera :class:`~theograph.model.parameters.ParameterSet` of an interior orientation.

    AICON's radial term ``x (A1 (r^2 - r0^2) + A2 (r^4 - r0^4) + A3 (r^6 - r0^6))`` is the unbalanced one minus
    ``K0 x`` with ``K0 = A1 r0^2 + A2 r0^4 + A3 r0^6``: a scale of the whole image about the principal point, so
    exactly a principal distance ``c (1 - K0)`` with every correction divided by ``1 - K0``."""
    from theograph.model.photogrammetric_camera import camera_from_sensor

    r2 = cam.r0_mm**2
    s = 1.0 - (cam.A[0] * r2 + cam.A[1] * r2**2 + cam.A[2] * r2**3)
    c = cam.c_mm * s
    # a1 = A1 c0^2 / s = A1' c^2: the coefficients with respect to the scaled principal distance
    A = [a * cam.c_mm ** (2 * k) / s / c ** (2 * k) for k, a in enumerate(cam.A, start=1)]
    B = [b * cam.c_mm / s / c for b in cam.B]
    C = [x / s for x in cam.C]
    px, py = cam.pixel_mm
    return camera_from_sensor(c, cam.x0_mm, cam.y0_mm, px, cam.size_px[0], cam.size_px[1], *A, *B, *C,
                              pixel_y_mm=py)


def pixels_of(xy_mm: np.ndarray, cam: Camera) -> np.ndarray:
    """Pixel ``(u, v)`` (N, 2) of image coordinates ``xy_mm`` (N, 2) (sensor centre, y up)."""
    px, py = cam.pixel_mm
    w, h = cam.size_px
    return np.column_stack([(w - 1) / 2.0 + xy_mm[:, 0] / px, (h - 1) / 2.0 - xy_mm[:, 1] / py])


def mm_of(uv_px: np.ndarray, pixel_mm: tuple[float, float], size_px: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`pixels_of`."""
    px, py = pixel_mm
    w, h = size_px
    return np.column_stack([(uv_px[:, 0] - (w - 1) / 2.0) * px, ((h - 1) / 2.0 - uv_px[:, 1]) * py])


def write_project(ff: FlatFiles, out_dir, name: str, free=DEFAULT_FREE,
                  overwrite: bool = False) -> tuple[Path, list[Path]]:
    """Write ``ff`` as a project folder (``project.toml`` and its CSV files, staged: all or nothing); returns the
    project file and the files it replaced (refused, an OutputError naming them, unless ``overwrite``).
    Cameras are named ``K<number>``, images ``I<number>``; points keep their names; the exterior orientations
    of the oriented images (status 2 or 3) are the free images' starting poses (``[poses]``, ``poses.csv``)."""
    from theograph.files.output import check_replacing, staged
    from theograph.files.writer import TomlWriter, parameter_lines, write_csv, write_text_atomic

    cam_name = {n: f"K{n}" for n in ff.cameras}
    used = dict.fromkeys(ff.images[p.image].camera for p in ff.photos)
    measured = dict.fromkeys(p.point for p in ff.photos)
    control = [p for n, p in ff.points.items() if p.active and not p.new]
    approx = [ff.points[n] for n in measured if n in ff.points and ff.points[n].new]
    w = TomlWriter()
    w.comment("Imported from AICON-style flat files by theograph import-aicon (docs/close-range.md).")
    w.set("schema", "theograph.project/1")
    w.set("name", name)
    w.set("description", f"imported from {', '.join(p.name for p in ff.paths.values())}")
    with staged(out_dir) as stage:
        for n in used:
            cam = ff.cameras[n]
            ps = camera_of(cam)
            bad = [f for f in free if f not in ps.names]
            if bad:
                raise InputError(f"--free: {bad} are not parameters of the 'photogrammetric' model ({list(ps.names)})")
            ps.fix(*ps.names).free(*free)
            w.table("cameras", cam_name[n])
            w.set("distortion", "photogrammetric")
            w.set("width_px", cam.size_px[0])
            w.set("height_px", cam.size_px[1])
            w.set("description", f"AICON camera {n}: ck {-cam.c_mm!r} mm, pixel {cam.pixel_mm[0]!r} x "
                                 f"{cam.pixel_mm[1]!r} mm" + (f", r0 {cam.r0_mm!r} mm folded into the principal "
                                                               "distance" if cam.r0_mm else ""))
            parameter_lines(w, ps)
        if control:
            w.table("control")
            w.set("file", "control.csv")
            write_csv(stage / "control.csv", ["point", "x_mm", "y_mm", "z_mm", "sigma_x_mm", "sigma_y_mm",
                                              "sigma_z_mm"],
                      [[p.name, *map(float, p.xyz_mm), *map(float, p.sigma_mm)] for p in control],
                      "Control points (AICON object points that are not new points)")
        if approx:
            w.table("points")
            w.set("file", "points.csv")
            write_csv(stage / "points.csv", ["point", "x_mm", "y_mm", "z_mm"],
                      [[p.name, *map(float, p.xyz_mm)] for p in approx],
                      "Approximate coordinates of the new points")
        if not control:
            w.table("datum")
            w.set("type", "free")
        # the exterior orientations as the free images' starting poses: AICON's omega, phi, kappa are the
        # project's (R = rot_x(omega) rot_y(phi) rot_z(kappa), photo frame x right, y up, z back)
        oriented = [ff.images[i] for i in dict.fromkeys(p.image for p in ff.photos) if ff.images[i].oriented]
        if oriented:
            w.table("poses")
            w.set("file", "poses.csv")
            write_csv(stage / "poses.csv", ["image", "x_mm", "y_mm", "z_mm", "omega_rad", "phi_rad", "kappa_rad"],
                      [[f"I{img.number}", *map(float, img.p_mm), *map(float, img.opk_rad)] for img in oriented],
                      "Exterior orientations of the oriented images (starting values)")
        rows = []
        for p in ff.photos:
            img = ff.images[p.image]
            cam = ff.cameras[img.camera]
            uv = pixels_of(p.xy_mm[None], cam)[0]
            px, py = cam.pixel_mm
            rows.append([f"I{p.image}", cam_name[img.camera], p.point, float(uv[0]), float(uv[1]),
                         float(p.sigma_mm[0] / px), float(p.sigma_mm[1] / py)])
        write_csv(stage / "free_images.csv", ["image", "camera", "point", "u_px", "v_px", "sigma_u_px",
                                              "sigma_v_px"], rows,
                  "Photo coordinates in pixels (u right, v down) of the cameras' sensors")
        w.array_table("observations")
        w.set("type", "free-image")
        w.set("file", "free_images.csv")
        if ff.bars:
            write_csv(stage / "scale_bars.csv", ["from", "to", "length_mm", "sigma_mm", "note"],
                      [[*b.ends, b.length_mm, b.sigma_mm, b.name] for b in ff.bars], "Scale bars")
            w.array_table("observations")
            w.set("type", "scale-bar")
            w.set("file", "scale_bars.csv")
        write_text_atomic(stage / "project.toml", w.text())
        written = sorted(Path(out_dir) / p.relative_to(stage) for p in stage.rglob("*") if p.is_file())
        replaced = check_replacing(written, overwrite, "import-aicon")  # before anything is moved into place
    return Path(out_dir) / "project.toml", replaced


# ----------------------------------------------------------------------------------- writing
def _number_text(v: float) -> str:
    return repr(float(v) + 0.0)  # no "-0.0"


def _row(*cells, widths=None) -> str:
    return " ".join(f"{c:>{w}}" for c, w in zip(cells, widths or [12] * len(cells)))


def export_flat_files(project, out_dir, pixel_mm: dict[str, float], result: dict | None = None,
                      name: str | None = None, free_images: list | None = None) -> tuple[list[Path], list[str]]:
    """Write the free images of ``project`` (and their scale bars) as flat files ``NAME.ior`` ... into ``out_dir``
    (staged: all or nothing); values from ``result`` (a result-file dictionary) where given, else the project's
    starting values (images 'pre-oriented' where ``[poses]`` gives them, else 'not oriented'; points only where
    the project states coordinates).

    ``pixel_mm``: camera name -> pixel width in mm (``"*"`` for every camera).  ``free_images``: the
    project's observation tables that are images of free cameras (``image``, ``camera``, ``point``,
    ``uv_px``, ``sigma_px``; the caller asks the kinds registry, so that e.g. coded-image rows are included),
    else its ``free-image`` entries.  Returns (files, notes: what the files cannot hold and were left out)."""
    from theograph.files.output import staged
    from theograph.files.writer import write_text_atomic
    from theograph.model.free_camera import POSE_NAMES, opk_from_pose
    from theograph.model.parameters import camera_parameters
    from theograph.model.photogrammetric_camera import photogrammetric_from_brown, sensor_from_camera

    name = name or project.name
    notes = []
    if free_images is None:
        free_images = [o for o in project.observations if o.kind == "free-image"]
    free = [o for o in free_images if o.role == "calibration"]
    bars = [o for o in project.observations if o.kind == "scale-bar" and o.role == "calibration"]
    exported = {id(o) for o in free + bars}
    left: dict[tuple[str, str], int] = {}  # (kind, role) -> rows
    for o in project.observations:
        if id(o) not in exported:
            left[o.kind, o.role] = left.get((o.kind, o.role), 0) + len(o)
    if left:
        notes.append("left out, as the flat files hold only the calibration's images of free cameras (a pose of "
                     "their own) and its scale bars: " + ", ".join(
                         f"{n} {kind!r}" + (f" ({role})" if role != "calibration" else "") + " row(s)"
                         + (" (images of theodolite-cameras)" if kind in ("image", "coded-image") else "")
                         for (kind, role), n in left.items()))
    if not free:
        raise InputError(f"{project.path}: no free-image observations to export")
    res_cams = (result or {}).get("cameras", {})
    cameras = list(dict.fromkeys(c for o in free for c in o.camera))
    cam_number = _numbers(cameras, "K")
    images = list(dict.fromkeys(i for o in free for i in o.image))
    img_number = _numbers(images, "I")
    stated, sizes = {}, {}
    ior = []
    for c in cameras:
        spec = project.cameras[c]
        if c in res_cams:
            entries = res_cams[c]["parameters"]
            ps = camera_parameters({n: e["value"] for n, e in entries.items()}, res_cams[c]["distortion"])
        else:
            ps = spec.params
        if spec.distortion in ("brown", "pinhole"):
            values = dict(zip(ps.names, ps.values))
            ps = photogrammetric_from_brown(camera_parameters(values, "brown"))
        elif spec.distortion != "photogrammetric":
            raise InputError(f"camera {c!r}: its lens model {spec.distortion!r} has no AICON statement (use "
                             "'photogrammetric' or 'brown')")
        if spec.width_px is None or spec.height_px is None:
            raise InputError(f"camera {c!r}: the flat files need its sensor size (width_px, height_px)")
        p = pixel_mm.get(c, pixel_mm.get("*"))
        if p is None or not p > 0:
            raise InputError(f"camera {c!r}: give its pixel size (--pixel-um {c}=SIZE or --pixel-um SIZE)")
        s = sensor_from_camera(ps, p, spec.width_px, spec.height_px, non_square=True)
        stated[c] = (p, s["pixel_y_mm"])
        sizes[c] = (spec.width_px, spec.height_px)
        f = _number_text
        ior += [_row(cam_number[c], "-999", f(-s["c_mm"]), f(s["x0_mm"]), f(s["y0_mm"]), f(s["A1"]), f(s["A2"]),
                     "0.0", widths=[8, 6, 24, 24, 24, 24, 24, 6]),
                " " * 47 + f(s["A3"]), " " * 47 + _row(f(s["B1"]), f(s["B2"]), widths=[24, 24]),
                " " * 47 + _row(f(s["C1"]), f(s["C2"]), widths=[24, 24]),
                " " * 47 + _row(f(spec.width_px * p), f(spec.height_px * s["pixel_y_mm"]), str(spec.width_px),
                                str(spec.height_px), widths=[24, 24, 8, 8])]
    image_camera = {i: c for o in free for i, c in zip(o.image, o.camera)}
    res_poses = (result or {}).get("poses", {})
    given = project.poses.index() if project.poses is not None and result is None else {}
    eor = []
    for i in images:
        if i in res_poses:
            pose = np.array([res_poses[i]["parameters"][n]["value"] for n in POSE_NAMES])
            om, ph, ka, p = opk_from_pose(pose)
            vals, status = [*(mm_from_m(np.asarray(p))), float(om), float(ph), float(ka)], "3"
        elif i in given:  # the project's [poses] row, as written: pre-oriented
            r = given[i]
            pose = project.poses.pose[r]
            vals, status = [*mm_from_m(pose[:3]), *map(float, project.poses.opk_rad[r])], "2"
        else:
            vals, status = [0.0] * 6, "1"
        eor.append(_row(img_number[i], cam_number[image_camera[i]], *map(_number_text, vals), "0", "1", status,
                        widths=[8, 6] + [24] * 6 + [2, 2, 2]))
    residual = _residuals(result, free) if result else {}
    phc, rays = [], {}
    for o in free:
        for r in range(len(o)):
            c, pt = o.camera[r], o.point[r]
            if not pt or any(ch.isspace() for ch in pt) or '"' in pt:
                raise InputError(f"{o.path}, line {o.lines[r]}: point {pt!r}: a flat file needs a name without "
                                 "spaces or quotes")
            xy = mm_of(o.uv_px[r][None], stated[c], sizes[c])[0]
            sig = o.sigma_px[r] * np.array(stated[c])
            res = residual.get((o.image[r], pt))
            v = (0.0, 0.0) if res is None else (res[0] * stated[c][0], -res[1] * stated[c][1])
            phc.append(_row(img_number[o.image[r]], pt, *map(_number_text, (*xy, *sig, *v)), "1", "1", "1",
                            widths=[8, 10] + [24] * 6 + [2, 2, 2]))
            rays[pt] = rays.get(pt, 0) + 1
    obc = _object_lines(project, result, rays)
    scale = []
    k = 0  # bars from 0, as JAiCov's example .scale numbers its bar (cameras and images from 1)
    for o in bars:
        for r in range(len(o)):
            a, b = o.frm[r], o.to[r]
            if a not in rays or b not in rays:
                notes.append(f"scale bar {a}-{b} ({o.path}, line {o.lines[r]}) left out: its ends are not both in "
                             "free images")
                continue
            scale.append(f'{k:>8} "{a}-{b}" {a:>10} {b:>10} {_number_text(mm_from_m(o.value[r])):>24} '
                         f'{_number_text(mm_from_m(o.sigma[r])):>24} 1')
            k += 1
    texts = {"ior": ior, "eor": eor, "obc": obc, "phc": phc, "scale": scale}
    written = []
    with staged(out_dir) as stage:
        for ext, lines in texts.items():
            if lines:
                write_text_atomic(stage / f"{name}.{ext}", "\n".join(lines) + "\n")
                written.append(Path(out_dir) / f"{name}.{ext}")
    return written, notes


def _numbers(names: list[str], prefix: str) -> dict[str, str]:
    """Flat-file numbers of cameras or images: their own when every name is an imported one (``K3``,
    ``I101``), else 1, 2, ... in their order."""
    found = [re.fullmatch(prefix + r"([1-9][0-9]*)", n) for n in names]
    if all(found):
        return {n: m.group(1) for n, m in zip(names, found)}
    return {n: str(k) for k, n in enumerate(names, start=1)}


def _residuals(result: dict, free) -> dict[tuple[str, str], np.ndarray]:
    """(image, point) -> reprojected minus measured (2,) px of the free-image families of a result file."""
    names = {o.name for o in free}
    out = {}
    for entry in result.get("residuals", []):
        if entry.get("kind") != "free-image" and entry.get("family", "").split(" (")[0] not in names:
            continue
        for label, raw in zip(entry["labels"], entry["raw"]):
            parts = str(label).split()
            if len(parts) >= 2 and len(raw) == 2:
                out[(parts[-2], parts[-1])] = np.asarray(raw, float)
    return out


def _object_lines(project, result: dict | None, rays: dict[str, int]) -> list[str]:
    """OBC lines: the result's points (with sigmas), else the project's control and approximate points."""
    lines = []
    control = {}
    if project.control is not None:
        for k, n in enumerate(project.control.names):
            sig = np.sqrt(np.clip(np.diag(project.control.cov_m2[k]), 0.0, None))
            control[n] = (project.control.xyz_m[k], sig)
    approx = {}
    if project.approximate is not None:
        approx = dict(zip(project.approximate.names, project.approximate.xyz_m))
    res_points = (result or {}).get("points", {})
    for n in dict.fromkeys([*rays, *control]):
        if n in res_points:
            e = res_points[n]
            xyz = np.asarray(e["xyz_m"], float)
            sig = np.asarray([s if s is not None else 0.0 for s in e.get("sigma_m", [0.0] * 3)], float)
            new = n not in control
        elif n in control:
            xyz, sig = control[n]
            new = False
        elif n in approx:
            xyz, sig, new = np.asarray(approx[n]), np.zeros(3), True
        else:
            continue
        lines.append(_row(n, *map(_number_text, (*mm_from_m(xyz), *mm_from_m(sig))), str(rays.get(n, 0)), "1",
                          "1" if new else "0", "0", widths=[10] + [24] * 6 + [4, 2, 2, 2]))
    return lines
