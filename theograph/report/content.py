"""What a report shows, read and checked from a result file (schema ``theograph.result/2``).

:func:`load_content` reads the file with :func:`theograph.results.read_result` and turns the sections the
report uses into plain objects (numpy arrays, internal units).  Every malformed field raises
:class:`~theograph.errors.FileFormatError` naming the file and the field (``stations.S1.parameters.x.value``),
so a report is never written from a file it misunderstood.  Sections a result may lack (observability,
residuals, iterations, covariance) become empty, and the report says so.

Which station and image an observation belongs to: a residual entry may carry optional per-observation
lists ``stations`` (M,), ``images`` (M,) and ``uv_px`` (M, 2) (the observed pixel), or a top-level
``observations`` section (``theograph.observations/1``) may hold the family's observation record
(``name``, ``station``, ``image``, ``camera``, ``uv_px``, as ``FactorFamily.observation_record`` makes it;
a free image's record names its image as the ``pose`` variable); without them the station is the label's
token that names a station of the result (or the only station), and the image is the token after it in the
project files' label format ``"<file>:<line> <station> <image> <point>"`` (for free images
``"<file>:<line> <image> <point>"``).  Optional
``redundancy`` (M, m) (redundancy numbers) and ``w_test`` (M, m) (Baarda's w) are shown where present; a
row whose redundancy number is below the ``tests`` section's ``min_redundancy`` (calibrate's
:data:`theograph.results.MIN_REDUNDANCY` where the file has none) is not tested, and has no test value.

A family of unit ``internal`` (parameter priors) has a unit per residual row, found from the result itself
(:func:`_row_units`): a row named ``VARIABLE.PARAMETER`` (or a record's ``entries``) has that parameter's
unit; a result file that carries the rows' units (``row_units``, ``components``) gives them itself; a row
it cannot place keeps the unit ``internal``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError, InputError
from theograph.model.parameters import INTRINSIC_PARAMETERS, MOUNT_PARAMETERS, STATION_PARAMETERS, camera_specs
from theograph.results import MIN_REDUNDANCY, read_result

STATES = ("free", "fixed", "prior")


def descriptions(kind: str, distortion: str | None = None) -> dict[str, str]:
    """Parameter name -> meaning for a variable of ``kind`` ('station', 'mount' or 'camera').  A camera's
    coefficients are described by its own distortion model (``k1`` means different things in different
    models); without a model this version knows, only the intrinsics are described."""
    if kind == "station":
        specs = STATION_PARAMETERS
    elif kind == "mount":
        specs = MOUNT_PARAMETERS
    else:
        try:
            specs = camera_specs(distortion) if distortion is not None else INTRINSIC_PARAMETERS
        except InputError:
            specs = INTRINSIC_PARAMETERS
    return {s.name: s.description for s in specs}


@dataclass
class Parameter:
    """One station or camera parameter; ``value``, ``sigma`` (None when unknown) in internal ``unit``."""

    name: str
    value: float
    sigma: float | None
    unit: str
    state: str
    prior_value: float | None = None
    prior_sigma: float | None = None
    undetermined: bool = False
    description: str = ""

    @property
    def estimated(self) -> bool:
        return self.state != "fixed"


@dataclass
class Variable:
    """A station, camera mount or camera: its parameters, the cameras it carries (stations), its station and
    camera (mounts) or its distortion model (cameras), and the correlation matrix of its estimated
    parameters where the result holds the covariance block."""

    name: str
    kind: str
    parameters: list[Parameter]
    cameras: list[str] = field(default_factory=list)
    distortion: str | None = None
    station: str | None = None
    camera: str | None = None
    corr_labels: list[str] = field(default_factory=list)
    correlation: np.ndarray | None = None

    def get(self, name: str) -> Parameter | None:
        return next((p for p in self.parameters if p.name == name), None)


@dataclass
class Point:
    """``xyz_m`` (3,) world frame (m); ``cov_m2`` (3, 3) or None; ``kind`` 'control', 'unknown' or ''."""

    name: str
    xyz_m: np.ndarray
    fixed: bool
    kind: str
    cov_m2: np.ndarray | None


@dataclass
class Family:
    """Residuals of one factor family.  ``raw`` (M, m) in internal ``unit`` (predicted - observed),
    ``whitened`` (M, m) normalised by the a-priori sigmas, ``weights`` (M,) robust-kernel weights,
    ``angular_arcsec`` (M, m) or None; per observation ``stations``/``images`` (None where unknown) and
    ``cameras`` (None without an observation record); optional ``uv_px`` (M, 2), ``redundancy`` and
    ``w_test`` (M, m).  ``min_redundancy``: the redundancy number below which a residual row is not tested
    (the other observations hardly check it).  ``row_units`` (M, m) the internal unit of every row ('rad',
    'm', 'px', '1'; ``unit`` everywhere but in families of unit 'internal', 'internal' where unknown);
    ``components`` (m,) the rows' names where the family gives them ('x', 'omega', 'C1.focal_px'), else
    None."""

    index: int
    name: str
    group: str
    unit: str
    labels: list[str]
    raw: np.ndarray
    whitened: np.ndarray
    weights: np.ndarray
    angular_arcsec: np.ndarray | None
    stations: list[str | None]
    images: list[str | None]
    uv_px: np.ndarray | None = None
    redundancy: np.ndarray | None = None
    w_test: np.ndarray | None = None
    kind: str = ""  # the observation kind that made the family ('' for priors made in code)
    min_redundancy: float = MIN_REDUNDANCY
    cameras: list[str | None] | None = None
    row_units: np.ndarray | None = None
    components: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.row_units is None:
            self.row_units = np.full(self.raw.shape, self.unit, dtype=object)

    def __len__(self):
        return len(self.labels)

    @property
    def dim(self) -> int:
        return self.raw.shape[1]

    @property
    def tested(self) -> np.ndarray:
        """(M, m) bool: the residual rows that are tested, those whose redundancy number is at least
        ``min_redundancy`` (every row without redundancy numbers)."""
        if self.redundancy is None:
            return np.ones(self.raw.shape, bool)
        return np.nan_to_num(self.redundancy) >= self.min_redundancy

    @property
    def normalised(self) -> np.ndarray:
        """(M, m) test values: Baarda's w where the result holds it (or redundancy numbers to compute it),
        else the whitened residual v / sigma (smaller than w, since sigma_v < sigma); NaN for the rows that
        are not tested (:attr:`tested`)."""
        if self.w_test is not None:
            values = self.w_test
        elif self.redundancy is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                values = np.where(self.redundancy > 1e-12, self.whitened / np.sqrt(self.redundancy), np.nan)
        else:
            return self.whitened
        return np.where(self.tested, values, np.nan)


@dataclass
class Content:
    path: Path
    data: dict
    project: dict
    solver: dict
    statistics: dict
    observability: dict | None
    stations: list[Variable]
    cameras: list[Variable]
    points: list[Point]
    families: list[Family]
    mounts: list[Variable] = field(default_factory=list)

    @property
    def name(self) -> str:
        if self.project.get("name"):
            return str(self.project["name"])
        return self.path.stem if self.path.suffix.lower() == ".json" else "unnamed project"


# ----------------------------------------------------------------------------------- checked access
class _Reader:
    def __init__(self, path: Path):
        self.path = path

    def fail(self, field_name: str, message: str):
        raise FileFormatError(message, path=str(self.path), field=field_name)

    def section(self, data: dict, key: str, kind=dict, default=None):
        v = data.get(key, default)
        if v is None:
            return default
        if not isinstance(v, kind):
            self.fail(key, f"expected {_kind_name(kind)}, got {type(v).__name__}")
        return v

    def number(self, obj: dict, key: str, where: str, optional: bool = False) -> float | None:
        v = obj.get(key) if isinstance(obj, dict) else None
        if v is None:
            if optional:
                return None
            self.fail(f"{where}.{key}", "missing number")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(f"{where}.{key}", f"expected a number, got {v!r}")
        return float(v)

    def array(self, obj: dict, key: str, where: str, shape: tuple, optional: bool = False) -> np.ndarray | None:
        """``obj[key]`` as a float array of ``shape`` (None: any size); JSON nulls become NaN."""
        v = obj.get(key)
        if v is None:
            if optional:
                return None
            self.fail(f"{where}.{key}", "missing")
        try:
            a = np.array(_nan_for_none(v), dtype=float)
        except (TypeError, ValueError):
            self.fail(f"{where}.{key}", "expected numbers" + (" (a list of lists)" if len(shape) > 1 else ""))
        if a.ndim == 1 and len(shape) == 2 and shape[1] in (None, 1):
            a = a.reshape(-1, 1)  # a one-component family may be stored flat
        if a.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, a.shape)):
            self.fail(f"{where}.{key}", f"expected shape {_shape_text(shape)}, got {_shape_text(a.shape)}")
        return a

    def strings(self, obj: dict, key: str, where: str, n: int, optional: bool = True) -> list | None:
        v = obj.get(key)
        if v is None:
            if optional:
                return None
            self.fail(f"{where}.{key}", "missing")
        if not isinstance(v, list) or len(v) != n:
            got = f"{len(v)} entries" if isinstance(v, list) else type(v).__name__
            self.fail(f"{where}.{key}", f"expected a list of {n} names, got {got}")
        return [None if s is None else str(s) for s in v]


def _kind_name(kind) -> str:
    return {dict: "an object", list: "a list", str: "a string"}.get(kind, getattr(kind, "__name__", str(kind)))


def _shape_text(shape) -> str:
    return "(" + ", ".join("m" if s is None else str(s) for s in shape) + ")"


def _nan_for_none(v):
    if v is None:
        return math.nan
    if isinstance(v, list):
        return [_nan_for_none(x) for x in v]
    return v


# ----------------------------------------------------------------------------------- sections
def _parameters(rd: _Reader, entries, meanings: dict[str, str], where: str) -> list[Parameter]:
    if not isinstance(entries, dict):
        rd.fail(where, f"expected an object of parameters, got {type(entries).__name__}")
    out = []
    for name, e in entries.items():
        w = f"{where}.{name}"
        if not isinstance(e, dict):
            rd.fail(w, f"expected an object with value, sigma, unit, state; got {e!r}")
        value = rd.number(e, "value", w)
        sigma = rd.number(e, "sigma", w, optional=True)
        unit = e.get("unit")
        if not isinstance(unit, str):
            rd.fail(f"{w}.unit", f"expected a unit name, got {unit!r}")
        state = e.get("state", "free")
        if state not in STATES:
            rd.fail(f"{w}.state", f"expected one of {', '.join(STATES)}; got {state!r}")
        p = Parameter(name, value, sigma, unit, state, undetermined=bool(e.get("undetermined", False)),
                      description=meanings.get(name, ""))
        if state == "prior":
            p.prior_value = rd.number(e, "prior_value", w, optional=True)
            p.prior_sigma = rd.number(e, "prior_sigma", w, optional=True)
        if p.undetermined:
            p.sigma = None
        out.append(p)
    return out


def _correlation(rd: _Reader, cov: dict, name: str):
    c = cov.get(name)
    if c is None:
        return [], None
    where = f"covariance.{name}"
    labels = c.get("labels") if isinstance(c, dict) else None
    if not isinstance(labels, list):
        rd.fail(f"{where}.labels", "expected a list of labels")
    m = rd.array(c, "matrix", where, (len(labels), len(labels)))
    d = np.sqrt(np.clip(np.diag(m), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        r = m / np.outer(d, d)
    return [str(x) for x in labels], r


def _variables(rd: _Reader, data: dict, section: str, kind: str, cov: dict) -> list[Variable]:
    out = []
    for name, entry in rd.section(data, section, default={}).items():
        where = f"{section}.{name}"
        if not isinstance(entry, dict):
            rd.fail(where, f"expected an object, got {type(entry).__name__}")
        distortion = entry.get("distortion")
        if distortion is not None and not isinstance(distortion, str):
            rd.fail(f"{where}.distortion", f"expected the name of a distortion model, got {distortion!r}")
        params = _parameters(rd, entry.get("parameters", {}), descriptions(kind, distortion),
                             f"{where}.parameters")
        labels, corr = _correlation(rd, cov, name)
        out.append(Variable(name, kind, params, cameras=list(entry.get("cameras") or []),
                            distortion=distortion, station=entry.get("station"),
                            camera=entry.get("camera"), corr_labels=labels, correlation=corr))
    return out


def _points(rd: _Reader, data: dict) -> list[Point]:
    out = []
    for name, e in rd.section(data, "points", default={}).items():
        where = f"points.{name}"
        if not isinstance(e, dict):
            rd.fail(where, f"expected an object, got {type(e).__name__}")
        xyz = rd.array(e, "xyz_m", where, (3,))
        cov = rd.array(e, "cov_m2", where, (3, 3), optional=True)
        out.append(Point(name, xyz, bool(e.get("fixed", False)), str(e.get("kind", "")), cov))
    return out


FREE_IMAGE_KINDS = ("free-image", "coded-image")  # kinds whose observations are free images' (no station)


def _image_token(label: str, station: str | None, kind: str = "") -> str | None:
    tokens = label.split()
    if station is not None and len(tokens) == 4 and ":" in tokens[0] and tokens[1] == station:
        return tokens[2]
    if station is None and kind in FREE_IMAGE_KINDS and len(tokens) == 3 and ":" in tokens[0]:
        return tokens[1]
    return None


def _parameter_units(data: dict) -> dict[tuple[str, str], str]:
    """(variable, parameter) -> internal unit of every station, mount, camera and free image's parameter in
    the result (a free image's omega, phi, kappa too)."""
    out = {}
    for section in ("stations", "mounts", "cameras", "poses"):
        entries = data.get(section)
        if not isinstance(entries, dict):
            continue
        for var, entry in entries.items():
            if not isinstance(entry, dict):
                continue
            for key in ("parameters", "omega_phi_kappa"):
                params = entry.get(key)
                if isinstance(params, dict):
                    out.update({(var, n): p["unit"] for n, p in params.items()
                                if isinstance(p, dict) and isinstance(p.get("unit"), str)})
    return out


def _row_units(labels: list[str], m: int, rec: dict | None, units: dict[tuple[str, str], str]):
    """((M, m) units, (m,) component names or None) of a family of unit 'internal' from the result itself:
    the parameters its record's ``entries`` name (a joint parameter prior), the parameter each row's label
    names (``S1.index_error``: one row per parameter); 'internal' where none of these applies (result files
    that carry the rows' units themselves, ``row_units``, are read from those)."""
    out = np.full((len(labels), m), "internal", dtype=object)
    entries = rec.get("entries") if rec else None
    if isinstance(entries, list) and len(entries) == m and all(isinstance(x, list) and len(x) == 2 for x in entries):
        names = tuple(f"{v}.{p}" for v, p in entries)
        out[:] = [units.get((str(v), str(p)), "internal") for v, p in entries]
        return out, names
    if m == 1:
        for i, lab in enumerate(labels):
            var, _, param = lab.rpartition(".")
            out[i, 0] = units.get((var, param), "internal")
    return out, None


def _records(rd: _Reader, data: dict) -> dict:
    """Observation records (family name -> record) of the ``observations`` section (schema
    ``theograph.observations/1``: ``{"families": [record, ...]}``), where present."""
    obs = data.get("observations")
    recs = obs.get("families") if isinstance(obs, dict) else obs
    if recs is None:
        return {}
    if not isinstance(recs, list):
        rd.fail("observations.families", f"expected a list of observation records, got {type(recs).__name__}")
    return {r["name"]: r for r in recs if isinstance(r, dict) and isinstance(r.get("name"), str)}


def image_sizes(data: dict) -> dict[str, tuple[float, float]]:
    """Camera name -> (width, height) px from the observations section or the project section."""
    out = {}
    cams = data.get("project", {}).get("cameras") if isinstance(data.get("project"), dict) else None
    if isinstance(cams, dict):
        for name, c in cams.items():
            if isinstance(c, dict) and c.get("width_px") and c.get("height_px"):
                out[name] = (float(c["width_px"]), float(c["height_px"]))
    obs = data.get("observations")
    sizes = obs.get("image_size_px") if isinstance(obs, dict) else None
    if isinstance(sizes, dict):
        for name, wh in sizes.items():
            if isinstance(wh, list) and len(wh) == 2 and all(isinstance(v, (int, float)) for v in wh):
                out[name] = (float(wh[0]), float(wh[1]))
    return out


def _families(rd: _Reader, data: dict, station_names: list[str]) -> list[Family]:
    entries = rd.section(data, "residuals", kind=list, default=[])
    names = set(station_names)
    records = _records(rd, data)
    units = _parameter_units(data)
    # the minimum the file's tests used (calibrate writes it), else the one calibrate uses now
    min_r = rd.number(rd.section(data, "tests", default={}), "min_redundancy", "tests", optional=True)
    min_r = MIN_REDUNDANCY if min_r is None else min_r
    out = []
    for i, e in enumerate(entries):
        where = f"residuals[{i}]"
        if not isinstance(e, dict):
            rd.fail(where, f"expected an object, got {type(e).__name__}")
        rec = records.get(e.get("family"))
        if rec is not None and len(rec.get("labels", e.get("labels", []))) != len(e.get("labels", [])):
            rec = None  # a record of another family of the same name
        if rec is not None:
            # Per-observation stations, images, cameras and pixels from the observation record of the family
            # (a free image is the pose variable of its name).
            image = "image" if isinstance(rec.get("image"), list) else "pose"
            e = {**{k: rec[v] for k, v in (("stations", "station"), ("images", image), ("cameras", "camera"),
                                           ("uv_px", "uv_px"))
                    if isinstance(rec.get(v), list) and (k != "uv_px" or e.get("unit") == "px")}, **e}
        labels = e.get("labels")
        if not isinstance(labels, list):
            rd.fail(f"{where}.labels", "expected a list of observation labels")
        labels = [str(x) for x in labels]
        n = len(labels)
        raw = rd.array(e, "raw", where, (n, None))
        m = raw.shape[1]
        whitened = rd.array(e, "whitened", where, (n, m))
        weights = rd.array(e, "weights", where, (n,), optional=True)
        if weights is None:
            weights = np.ones(n)
        ang = rd.array(e, "angular_arcsec", where, (n, m), optional=True)
        red = rd.array(e, "redundancy", where, (n, m), optional=True)
        wt = rd.array(e, "w_test", where, (n, m), optional=True)
        uv = rd.array(e, "uv_px", where, (n, 2), optional=True)
        group = str(e.get("group", ""))
        stations = rd.strings(e, "stations", where, n)
        if stations is None:
            stations = [_station_of(lab, names, group) for lab in labels]
        kind = str(e.get("kind") or "")
        images = rd.strings(e, "images", where, n)
        if images is None:
            images = [_image_token(lab, s, kind) for lab, s in zip(labels, stations)]
        cameras = rd.strings(e, "cameras", where, n)
        unit = str(e.get("unit", ""))
        row_units, components = _row_units(labels, m, rec, units) if unit == "internal" else (None, None)
        given = e.get("row_units")
        if unit == "internal" and isinstance(given, list) and len(given) == n * m:
            row_units = np.array([str(u) for u in given], dtype=object).reshape(n, m)
            components = tuple(str(c) for c in e.get("components") or ()) or components
        out.append(Family(i, str(e.get("family", f"family {i + 1}")), group, unit, labels, raw,
                          whitened, weights, ang, stations, images, uv, red, wt, kind, min_r, cameras, row_units,
                          components))
    return out


_STATION_GROUPS = ("image", "sighting", "encoder")


def _station_of(label: str, names: set[str], group: str) -> str | None:
    hits = [t for t in label.split() if t in names]
    if len(set(hits)) == 1:
        return hits[0]
    if len(names) == 1 and group in _STATION_GROUPS:
        return next(iter(names))
    return None


def content_from_dict(data: dict, path) -> Content:
    """A :class:`Content` from a result dictionary already read (``path`` names it in messages)."""
    rd = _Reader(Path(path))
    cov = rd.section(data, "covariance", default={})
    stations = _variables(rd, data, "stations", "station", cov)
    cameras = _variables(rd, data, "cameras", "camera", cov)
    mounts = _variables(rd, data, "mounts", "mount", cov)
    points = _points(rd, data)
    families = _families(rd, data, [s.name for s in stations])
    solver = rd.section(data, "solver", default={})
    iters = solver.get("iterations", [])
    if not isinstance(iters, list) or any(not isinstance(it, dict) for it in iters):
        rd.fail("solver.iterations", "expected a list of objects {iteration, cost, lambda, step, accepted}")
    for j, it in enumerate(iters):
        rd.number(it, "cost", f"solver.iterations[{j}]")
    stats = rd.section(data, "statistics", default={})
    for key in ("dof", "n_rows", "n_parameters", "variance_factor", "sigma0"):
        rd.number(stats, key, "statistics", optional=True)
    obs = rd.section(data, "observability", default=None)
    if obs is not None:
        f = obs.get("findings", [])
        if not isinstance(f, list) or any(not isinstance(x, dict) or not isinstance(x.get("message"), str)
                                          for x in f):
            rd.fail("observability.findings", "expected a list of objects with a 'message'")
    notes = rd.section(data, "starting_values", default={}).get("notes") or []
    if not isinstance(notes, list) or any(
            not isinstance(n, dict) or not isinstance(n.get("variable"), str) or not isinstance(n.get("how"), str)
            or not isinstance(n.get("parameters"), list) for n in notes):
        rd.fail("starting_values.notes", "expected a list of objects {variable, parameters, how}")
    project = rd.section(data, "project", default={})
    return Content(Path(path), data, project, solver, stats, obs, stations, cameras, points, families, mounts)


def load_content(path) -> Content:
    """Read and check the result file ``path`` (FileFormatError naming the file and field when malformed)."""
    return content_from_dict(read_result(path), path)
