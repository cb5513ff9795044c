"""What an observation kind declares, and the tables every kind's observations share.

A kind (:class:`ObservationKind`) is the one place that knows a type of measurement end to end: the keys of
its ``[[observations]]`` entry (:class:`Option`, with units in the key names), the columns of its CSV file
(:class:`~theograph.files.csvfile.Column`, units in the column names), how the rows become observations in
internal units (rad, m, px), which stations, cameras and points they name (:class:`Ref`), the factor
families they make in a :class:`~theograph.graph.Problem`, and what the solver reports about them
(:class:`ResidualSpec`).  Optional capabilities let the rest of the package use a kind without naming it:

- :meth:`ObservationKind.pointings`: rows that are lines of sight from a station (images, sightings); they
  give starting values of unknown points and are what ``theograph intersect`` intersects;
- :meth:`ObservationKind.free_images`: rows that are images of cameras with their own poses (their poses
  and points start from the images alone);
- :meth:`ObservationKind.ranges`: distances from a station or point to a point (polar starting values);
- :meth:`ObservationKind.positions`, :meth:`ObservationKind.offsets`, :meth:`ObservationKind.approximations`:
  approximate coordinates of points, coordinate differences between places and geodetic measurements
  (starting values);
- :meth:`ObservationKind.prepare`: extra variables (a direction set's orientation, an image's readings);
- :meth:`ObservationKind.write`: the observations as the kind's CSV file (simulators and converters).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from theograph.errors import FileFormatError
from theograph.files.csvfile import Column, CsvTable
from theograph.files.entries import ANGLE_KEY_UNITS, LENGTH_KEY_UNITS
from theograph.files.writer import write_csv
from theograph.units import from_internal

ROLES = ("calibration", "intersection")
#: Keys every [[observations]] entry may have (``type`` names the kind).
COMMON_KEYS = ("type", "file", "name", "role", "robust")
_UNIT_SUFFIXES = {"angle": tuple(u for u in ANGLE_KEY_UNITS if u != "dms"), "length": LENGTH_KEY_UNITS}


@dataclass(frozen=True)
class Option:
    """One key of a kind's ``[[observations]]`` entry.

    ``quantity``: 'angle' or 'length' (the key takes a unit suffix: ``sigma_hz_arcsec``, ``sigma_mm``; the
    value is converted to rad or m), 'px', 'ppm' (plain numbers), 'number', 'text' (one of ``choices`` when
    given), 'bool', 'table' (a TOML table, checked by the kind), 'list' (of names).  ``positive``: the
    value must be > 0 (else >= 0 for numbers).
    """

    name: str
    quantity: str
    doc: str
    default: object = None
    choices: tuple[str, ...] = ()
    positive: bool = False

    def keys(self) -> tuple[str, ...]:
        """The TOML keys that give this option."""
        if self.quantity in _UNIT_SUFFIXES:
            return tuple(f"{self.name}_{u}" for u in _UNIT_SUFFIXES[self.quantity])
        return (self.name,)

    def spelled(self) -> str:
        """How the key is written: ``sigma_hz_<angle>``, ``sigma_px``."""
        if self.quantity in _UNIT_SUFFIXES:
            return f"{self.name}_<{self.quantity}>"
        return self.name


@dataclass(frozen=True)
class ResidualSpec:
    """What the solver reports per observation of the kind: the residual ``components`` in ``unit``
    (predicted minus observed), the ``group`` its families belong to (variance components and robust
    kernels act per group), and ``what`` in words."""

    group: str
    unit: str
    components: tuple[str, ...]
    what: str

    @property
    def shown_unit(self) -> str:
        """The unit people read these residuals in (``theograph kinds``, residuals.csv, calibrate's output
        and the report): arc seconds for angles (``unit`` 'rad'), else ``unit``."""
        return " | ".join("arcsec" if u == "rad" else u for u in self.unit.split(" | "))


@dataclass(frozen=True)
class Ref:
    """Names one role of a kind's rows refers to: ``what`` is 'station', 'camera', 'point' (a point, never a
    station), 'place' (a station's rotation centre or a point) or 'variable' (a station, mount or camera
    by name); ``names`` (M,); ``column`` names the CSV column (or entry key) for errors."""

    role: str
    what: str
    names: list
    column: str


@dataclass
class Observations:
    """The rows of one ``[[observations]]`` entry, in internal units.  Every kind's table has these
    fields; ``lines`` (M,) are the rows' lines in ``path`` (0 for observations made in code)."""

    path: str
    name: str
    role: str
    lines: list[int]
    robust: tuple[str, float | None, str] | None  # kernel, threshold, scaling (theograph.robust.kernel)

    kind: ClassVar[str] = "observations"  # the kind's name, set by each kind's table class

    def __len__(self) -> int:
        return len(self.lines)

    def where(self, r: int) -> str:
        return f"{basename(self.path)} line {self.lines[r]}"

    def error(self, message: str, r: int, column: str) -> FileFormatError:
        """An error about row ``r``, naming the header of the column with slot ``column`` when the
        observations were read from a file (:meth:`attach_header`), else ``column`` itself."""
        header = self.__dict__.get("header", {})
        return FileFormatError(message, path=self.path, line=self.lines[r] or None, field=header.get(column, column))

    def attach_header(self, table: CsvTable) -> None:
        """Remember how the file named each column slot (``a`` -> ``a_gon``), for errors found later."""
        self.header = {slot: m.name for slot, m in table.matched.items()}

    def attach_entry(self, doc, key_path: tuple) -> None:
        """Remember where the ``[[observations]]`` entry stands in the project file, for errors about its
        keys found later (:meth:`entry_error`)."""
        self.entry = (doc, key_path)

    def entry_error(self, message: str, key: str) -> FileFormatError:
        """An error about the entry's key ``key`` (its project-file line where known, else this file)."""
        doc, key_path = self.__dict__.get("entry", (None, ()))
        if doc is not None:
            return doc.error(message, key_path + (key,))
        return FileFormatError(message, path=self.path, field=key)

    def row_label(self, r: int) -> str:
        return f"{basename(self.path)}:{self.lines[r]}"

    def with_reading_signs(self, signs: dict) -> Observations:
        """A copy whose encoder readings ``a_rad``, ``e_rad`` (M,) are multiplied by their station's
        ``signs`` (station -> (azimuth sign, elevation sign)); the observations themselves when the kind has
        no readings.  ``station`` is one name or (M,) names."""
        if not all(hasattr(self, f) for f in ("station", "a_rad", "e_rad")):
            return self
        st = [self.station] * len(self) if isinstance(self.station, str) else list(self.station)
        sa = np.array([signs.get(s, (1.0, 1.0))[0] for s in st])
        se = np.array([signs.get(s, (1.0, 1.0))[1] for s in st])
        out = copy.copy(self)  # keeps the remembered header and entry (instance attributes)
        out.a_rad, out.e_rad = np.asarray(self.a_rad) * sa, np.asarray(self.e_rad) * se
        return out


@dataclass
class Pointings:
    """Rows of a kind that are lines of sight from a station: K rows ``rows`` (K,) into the observations.

    ``station``, ``point`` (K,) names; ``camera`` (K,) the camera of an image row, None for a telescope
    reading; ``image`` (K,) image names (None for telescope rows); ``a_rad``, ``e_rad`` (K,) raw readings;
    ``uv_px`` (K, 2) pixels (NaN for telescope rows); ``sigma_px`` (K, 2) (0 for telescope rows);
    ``sigma_read_rad`` (K, 2) reading noise (A, E), 0 where the kind gives none; ``labels`` (K,).
    """

    rows: np.ndarray
    station: list[str]
    camera: list[str | None]
    point: list[str]
    image: list[str | None]
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    sigma_px: np.ndarray
    sigma_read_rad: np.ndarray
    labels: list[str]
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.rows)


@dataclass
class BuildContext:
    """What a kind's :meth:`~ObservationKind.prepare` and :meth:`~ObservationKind.families` see: the
    problem being built (its station, mount, camera and point variables exist), the project and the
    role."""

    problem: object
    project: object
    role: str

    def robust(self, obs: Observations):
        from theograph.robust import kernel

        return None if obs.robust is None else kernel(*obs.robust)


@dataclass
class Source:
    """What a kind's :meth:`~ObservationKind.read` receives: the entry's CSV ``table`` (None for kinds that
    read no CSV), its ``options`` (option name -> value in internal units, None when not given; ``given``
    option name -> the key it was given by), the entry's ``name``, ``role``, ``robust`` kernel and ``file``;
    ``doc`` and ``key_path`` locate the entry in the project file, ``frame`` is the project's
    :class:`~theograph.project.model.FrameSpec` (or None), ``progress`` what the loader reports progress
    through (:mod:`theograph.progress`; None for none)."""

    table: CsvTable | None
    options: dict
    name: str
    role: str
    robust: tuple | None
    file: Path
    given: dict = field(default_factory=dict)
    doc: object = None
    key_path: tuple = ()
    frame: object = None
    progress: object = None  # a progress callable for long reading (theograph.progress), None for none

    def entry_error(self, message: str, option: str) -> FileFormatError:
        """An error about the entry's option ``option`` (naming the key it was given by)."""
        key = self.given.get(option, option)
        if self.doc is not None:
            return self.doc.error(message, self.key_path + (key,))
        return FileFormatError(message, path=str(self.file), field=key)


class ObservationKind:
    """Base of every observation kind; a kind module defines one subclass and registers an instance
    (:func:`theograph.kinds.register`)."""

    name: str = ""
    aliases: tuple[str, ...] = ()
    title: str = ""  # what the rows are, in a surveyor's words
    constrains: str = ""  # what the kind determines
    columns: tuple[Column, ...] = ()
    options: tuple[Option, ...] = ()
    residuals: ResidualSpec | None = None
    reads_csv = True
    roles: tuple[str, ...] = ROLES
    table_class: type = Observations

    # --------------------------------------------------------------- reading
    def option_keys(self) -> tuple[str, ...]:
        return tuple(k for o in self.options for k in o.keys())

    def read(self, source: Source) -> Observations:
        raise NotImplementedError

    def references(self, obs) -> list[Ref]:
        """The stations, cameras and points the rows name (checked by the loader, made variables by the
        builder)."""
        return []

    def mounts(self, obs) -> list[tuple[str, str]]:
        """(station, camera) per row of rows taken through a camera (the mounts the rows need)."""
        return []

    def check(self, obs, project) -> None:
        """Checks beyond the references (sensor bounds, one pointing per image); raise FileFormatError."""

    # --------------------------------------------------------------- building
    def positions(self, obs) -> dict[str, np.ndarray]:
        """Approximate world coordinates (3,) m of points the rows give (starting values)."""
        return {}

    def pointings(self, obs) -> Pointings | None:
        return None

    def free_images(self, obs):
        """The rows as images of free cameras (``image``, ``camera``, ``point`` (M,), ``uv_px`` (M, 2)), whose
        poses and points start from the images alone (:mod:`theograph.starting.bundle`); None otherwise."""
        return None

    def ranges(self, obs) -> list[tuple[str, str, float]]:
        """(from, to, slope distance m) of rows that measure one, for polar starting values."""
        return []

    def offsets(self, obs) -> list[tuple[str, str, np.ndarray]]:
        """(from, to, p_to - p_from (3,) m) of rows that measure a coordinate difference (starting values)."""
        return []

    def approximations(self, obs) -> list:
        """The rows as :class:`theograph.geodesy.approximate.WorldObservation` objects, for approximate
        coordinates of points that no line of sight locates (polar points from oriented direction sets and
        distances, intersections of directions, heights from zenith angles)."""
        return []

    def prepare(self, obs, ctx: BuildContext) -> None:
        """Add variables the rows need beyond stations, mounts, cameras and points (after the points have
        their starting values)."""

    def families(self, obs, ctx: BuildContext) -> list:
        raise NotImplementedError

    # --------------------------------------------------------------- simulating
    simulated_from_pairs = False  # whether :meth:`simulate` can make the kind's rows from (from, to) pairs

    def simulate(self, frm: list[str], to: list[str], sigma: float, problem, rng, name: str) -> Observations:
        """Rows from ``frm`` to ``to`` (M,) with the values ``problem`` predicts at its current state plus
        Gaussian noise of ``sigma`` (the kind's unit), for simulators (``theograph simulate``)."""
        raise NotImplementedError(f"observation kind {self.name!r} is not simulated from pairs of places")

    # --------------------------------------------------------------- writing
    def write(self, obs, path, comment: str | None = None) -> Path:
        """The observations as this kind's CSV file (canonical columns; angles in degrees, arcseconds for
        sigmas; lengths in m), readable by :meth:`read`."""
        header, rows = self.rows_for_writing(obs)
        return write_csv(path, header, rows, comment)

    def rows_for_writing(self, obs) -> tuple[list[str], list[list]]:
        raise NotImplementedError

    # --------------------------------------------------------------- description
    def describe(self) -> str:
        """Columns, options and residuals in words (``theograph kinds``)."""
        lines = [f"{self.name}" + (f" (also: {', '.join(self.aliases)})" if self.aliases else "")
                 + f": {self.title}", f"  constrains: {self.constrains}"]
        if self.reads_csv:
            lines.append("  columns:")
            for c in self.columns:
                lines.append(_row(spelled(c), f"{'required' if c.required else 'optional':8s}  {c.doc}"))
        lines.append("  entry keys (besides type, file, name, role, robust):" if self.options else
                     "  entry keys: type, file, name, role, robust")
        for o in self.options:
            choices = f": {' | '.join(o.choices)}" if o.choices else ""
            default = "" if o.default is None else f" (default {o.default!r})"
            lines.append(_row(o.spelled(), f"{o.doc}{choices}{default}"))
        if self.residuals is not None:
            r = self.residuals
            comps = ", ".join(c for c in r.components if c) or "one value"
            unit = "the parameters' own units" if r.unit == "internal" else r.shown_unit
            lines.append(f"  residuals: {r.what}; {comps} in {unit}; group {r.group!r}")
        return "\n".join(lines)


def _row(name: str, text: str) -> str:
    if len(name) <= 28:
        return f"    {name:28s} {text}"
    return f"    {name}\n    {'':28s} {text}"


def spelled(c: Column) -> str:
    """A column as written in a header: ``a_<angle>``, ``u_px``, ``station``."""
    suffix = {"angle": "_<angle>", "length": "_<length>", "area": "_<length>2", "px": "_px"}.get(c.kind, "")
    return " | ".join(f"{b}{suffix}" for b in c.bases)


def basename(path: str) -> str:
    return str(path).replace("\\", "/").rsplit("/", 1)[-1]


def degrees(x) -> list[float]:
    return [float(v) for v in from_internal(np.asarray(x, float), "deg")]


def arcsec(x) -> list[float]:
    return [float(v) for v in from_internal(np.asarray(x, float), "arcsec")]
