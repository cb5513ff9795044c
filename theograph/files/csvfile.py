"""Observation CSV files: one row per measurement, units in the column names, errors naming line and column.

A file is read as text (``#`` comment lines and blank lines are skipped; the first other line is the
header).  The reader of each observation type declares its columns as :class:`Column` slots; a slot's
header name is its base plus a unit suffix (``a_deg``, ``dist_mm``, ``sigma_hz_arcsec``), and the
values are converted to radians and metres here, through :mod:`theograph.units`.  Angle cells may also
be written as DMS strings (``12°30'15.2"``) in ``_deg`` or ``_dms`` columns.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError, InputError
from theograph.files.reading import read_input_text
from theograph.files.toml import suggestion
from theograph.geodesy.angles import parse_angle
from theograph.units import ANGLE_UNITS, LENGTH_UNITS

ANGLE_SUFFIXES = tuple(sorted(ANGLE_UNITS)) + ("dms",)
LENGTH_SUFFIXES = tuple(sorted(LENGTH_UNITS))
AREA_SUFFIXES = tuple(f"{u}2" for u in LENGTH_SUFFIXES)  # covariances: m2, mm2, ...
SUFFIXES = {"angle": ANGLE_SUFFIXES, "length": LENGTH_SUFFIXES, "area": AREA_SUFFIXES, "px": ("px",),
            "text": ("",), "number": ("",)}


@dataclass(frozen=True)
class Column:
    """One column slot: ``bases`` are alternative names (the first is the canonical one), ``kind`` the
    quantity ('angle', 'length', 'area', 'px', 'text', 'number'), ``doc`` what it holds."""

    slot: str
    kind: str
    bases: tuple[str, ...]
    required: bool = False
    doc: str = ""

    def names(self) -> list[str]:
        out = []
        for b in self.bases:
            for s in SUFFIXES[self.kind]:
                out.append(f"{b}_{s}" if s else b)
        return out


@dataclass
class Matched:
    index: int
    name: str
    base: str
    unit: str


@dataclass
class CsvTable:
    """Rows of one CSV file as text, with the physical line number of every row."""

    path: str
    header: list[str]
    header_line: int
    rows: list[list[str]]
    lines: list[int]
    matched: dict[str, Matched] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.rows)

    def error(self, message: str, row: int | None = None, column: str | None = None) -> FileFormatError:
        line = self.header_line if row is None else self.lines[row]
        return FileFormatError(message, path=self.path, line=line, field=column)

    # --------------------------------------------------------------------- columns
    def match(self, columns: list[Column], extra_ok: tuple[str, ...] = ("note", "comment")) -> None:
        """Assign header columns to slots; unknown, duplicate and missing columns are errors."""
        by_name = {}
        for col in columns:
            for b in col.bases:
                for s in SUFFIXES[col.kind]:
                    by_name[f"{b}_{s}" if s else b] = (col, b, s)
        allowed = list(by_name) + list(extra_ok)
        seen: dict[str, int] = {}
        for i, name in enumerate(self.header):
            if name in extra_ok:
                continue
            if name == "":
                raise self.error(f"column {i + 1} has no name", column=f"column {i + 1}")
            if name in seen:
                raise self.error(f"column {name!r} appears twice", column=name)
            seen[name] = i
            hit = by_name.get(name)
            if hit is None:
                raise self.error(f"unknown column {name!r}{suggestion(name, allowed)}", column=name)
            col, base, unit = hit
            if col.slot in self.matched:
                other = self.matched[col.slot].name
                raise self.error(f"columns {other!r} and {name!r} give the same quantity; keep one",
                                 column=name)
            self.matched[col.slot] = Matched(i, name, base, unit)
        for col in columns:
            if col.required and col.slot not in self.matched:
                raise self.error(f"missing column: {' or '.join(repr(n) for n in _examples(col))}",
                                 column=col.bases[0])

    def has(self, slot: str) -> bool:
        return slot in self.matched

    def column_name(self, slot: str) -> str:
        return self.matched[slot].name

    def base(self, slot: str) -> str:
        return self.matched[slot].base

    def cells(self, slot: str) -> list[str]:
        i = self.matched[slot].index
        return [r[i] for r in self.rows]

    # --------------------------------------------------------------------- values
    def texts(self, slot: str, required: bool = True) -> list[str]:
        out = self.cells(slot)
        if required:
            for r, v in enumerate(out):
                if v == "":
                    raise self.error("empty cell; a name is needed", r, self.column_name(slot))
        return out

    def unique_texts(self, slot: str, what: str) -> list[str]:
        """The names in ``slot`` (none empty), refusing one that appears twice with both its lines."""
        out = self.texts(slot)
        seen: dict[str, int] = {}
        for r, v in enumerate(out):
            if v in seen:
                raise self.error(f"{what} {v!r} appears twice (first on line {self.lines[seen[v]]})", r,
                                 self.column_name(slot))
            seen[v] = r
        return out

    def values(self, slot: str, *, required: bool = True, default: float | None = None,
               positive: bool = False) -> np.ndarray:
        """Cells of ``slot`` in internal units (rad, m, m^2, px), (N,).  Empty cells take ``default``
        (NaN when none and not ``required``)."""
        m = self.matched[slot]
        kind = _kind_of(m.unit)
        fast = self._fast_values(m, kind)
        if fast is not None:
            bad = ~np.isfinite(fast) | ((fast <= 0) if positive else False)
            if not np.any(bad):
                return fast
        out = np.empty(len(self.rows))
        for r, row in enumerate(self.rows):
            text = row[m.index]
            if text == "":
                if default is not None:
                    out[r] = default
                    continue
                if required:
                    raise self.error("empty cell; a number is needed", r, m.name)
                out[r] = math.nan
                continue
            out[r] = self._convert(text, m, kind, r)
            if not math.isfinite(out[r]):
                raise self.error(f"expected a finite number, got {text!r}", r, m.name)
            if positive and out[r] <= 0:
                raise self.error(f"expected a positive number, got {text!r}", r, m.name)
        return out

    def _fast_values(self, m: Matched, kind: str) -> np.ndarray | None:
        """The whole column at once when every cell is a plain number (the common case); else None and
        the cell-by-cell path finds and names the problem."""
        if m.unit == "dms":
            return None
        try:
            v = np.array([row[m.index] for row in self.rows], dtype=float)
        except ValueError:
            return None
        if kind == "angle":
            return v * ANGLE_UNITS[m.unit]
        if kind == "length":
            return v * LENGTH_UNITS[m.unit]
        if kind == "area":
            return v * LENGTH_UNITS[m.unit[:-1]] ** 2
        return v

    def _convert(self, text: str, m: Matched, kind: str, r: int) -> float:
        if kind == "angle":
            try:
                return float(text) * ANGLE_UNITS[m.unit] if m.unit != "dms" else parse_angle(text, "dms")
            except ValueError:
                try:
                    return parse_angle(text, m.unit)
                except InputError as exc:
                    raise self.error(f"expected an angle in {m.unit}, got {text!r} ({exc})", r, m.name) from None
        try:
            value = float(text)
        except ValueError:
            raise self.error(f"expected a number{_unit_words(m.unit)}, got {text!r}", r, m.name) from None
        if kind == "length":
            return value * LENGTH_UNITS[m.unit]
        if kind == "area":
            return value * LENGTH_UNITS[m.unit[:-1]] ** 2
        return value


def _kind_of(unit: str) -> str:
    if unit in ANGLE_SUFFIXES:
        return "angle"
    if unit in LENGTH_SUFFIXES:
        return "length"
    if unit in AREA_SUFFIXES:
        return "area"
    return "plain"


def _unit_words(unit: str) -> str:
    return f" in {unit}" if unit else ""


def _examples(col: Column) -> list[str]:
    if col.kind == "angle":
        return [f"{col.bases[0]}_deg", f"{col.bases[0]}_gon", f"{col.bases[0]}_rad"]
    if col.kind == "length":
        return [f"{col.bases[0]}_m", f"{col.bases[0]}_mm"]
    return col.names()[:3]


def read_csv(path) -> CsvTable:
    """Read ``path``; raises :class:`FileFormatError` for a missing file, no header, ragged rows."""
    path = Path(path)
    text = read_input_text(path)
    header, header_line, rows, lines = None, None, [], []
    for no, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        # one row per line; only lines with quotes need the csv module
        raw = next(csv.reader([line], skipinitialspace=True)) if '"' in line else line.split(",")
        cells = [c.strip() for c in raw]
        if header is None:
            header, header_line = cells, no
            continue
        if len(cells) != len(header):
            raise FileFormatError(f"expected {len(header)} cells like the header, got {len(cells)}",
                                  path=str(path), line=no)
        rows.append(cells)
        lines.append(no)
    if header is None:
        raise FileFormatError("no header line (the file is empty)", path=str(path), line=1)
    if not rows:
        raise FileFormatError("no data rows after the header", path=str(path), line=header_line)
    return CsvTable(str(path), header, header_line, rows, lines)
