"""Checks of the values in a TOML document's tables, each raising the document's error (file, line, key).

Every function takes the :class:`~theograph.files.toml.TomlDocument`, the table and the key path of the
table, so a wrong value is reported as ``project.toml line 12 (observations[2].sigma_mm): ...``.
"""

from __future__ import annotations

import math
from pathlib import Path

from theograph.errors import InputError
from theograph.files.reading import input_problem
from theograph.files.toml import TomlDocument, suggestion
from theograph.geodesy.angles import parse_angle
from theograph.robust import ESTIMATED, SCALINGS
from theograph.units import ANGLE_UNITS, LENGTH_UNITS

ROBUST_KERNELS = ("huber", "cauchy", "tukey")
ANGLE_KEY_UNITS = tuple(sorted(ANGLE_UNITS)) + ("dms",)
LENGTH_KEY_UNITS = tuple(sorted(LENGTH_UNITS))


def number(doc: TomlDocument, value, path: tuple, unit: str) -> float:
    """A TOML number (or, for angles, a string such as DMS) in ``unit`` -> internal units."""
    if isinstance(value, bool):
        raise doc.error(f"expected a number, got {value!r}", path)
    if isinstance(value, str):
        if unit in ANGLE_KEY_UNITS:
            try:
                return parse_angle(value, unit)
            except InputError as exc:
                raise doc.error(str(exc), path) from None
        raise doc.error(f"expected a number{' in ' + unit if unit else ''}, got the text {value!r}", path)
    if not isinstance(value, (int, float)):
        raise doc.error(f"expected a number{' in ' + unit if unit else ''}, got {value!r}", path)
    if unit == "dms":
        raise doc.error(f"a _dms value is text such as \"12°30'15.5\\\"\", got {value!r}", path)
    v = float(value)
    if not math.isfinite(v):
        raise doc.error(f"expected a finite number, got {value!r}", path)
    if unit in ANGLE_UNITS:
        return v * ANGLE_UNITS[unit]
    if unit in LENGTH_UNITS:
        return v * LENGTH_UNITS[unit]
    return v


def check_keys(doc: TomlDocument, table: dict, allowed, path: tuple) -> None:
    for key in table:
        if key not in allowed:
            raise doc.error(f"unknown key {key!r}{suggestion(key, allowed)}", path + (key,))


def table(doc: TomlDocument, parent: dict, key: str, path: tuple, required: bool = False) -> dict | None:
    value = parent.get(key)
    if value is None:
        if required:
            raise doc.error(f"missing table [{'.'.join(str(p) for p in path + (key,))}]", path + (key,))
        return None
    if not isinstance(value, dict):
        raise doc.error(f"expected a table, got {value!r}", path + (key,))
    return value


def string(doc, table, key, path, default=None, choices=None) -> str | None:
    value = table.get(key, default)
    if value is None:
        return None
    if not isinstance(value, str):
        raise doc.error(f"expected text, got {value!r}", path + (key,))
    if choices is not None and value not in choices:
        hint = suggestion(value, choices)
        raise doc.error(f"expected one of {', '.join(repr(c) for c in choices)}, got {value!r}"
                        f"{hint if hint.startswith('; did') else ''}", path + (key,))
    return value


def integer(doc, table, key, path, default=None, minimum=1) -> int | None:
    value = table.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise doc.error(f"expected a whole number >= {minimum}, got {value!r}", path + (key,))
    return value


def unit_value(doc, table, prefix: str, units, path, *, positive=False, what="value") -> float | None:
    """The one key ``<prefix>_<unit>`` present in ``table`` -> internal units (None when absent)."""
    found = [(f"{prefix}_{u}", u) for u in units if f"{prefix}_{u}" in table]
    if not found:
        return None
    if len(found) > 1:
        raise doc.error(f"{what} given twice: {', '.join(k for k, _ in found)}", path + (found[1][0],))
    key, unit = found[0]
    v = number(doc, table[key], path + (key,), unit)
    if positive and v <= 0:
        raise doc.error(f"expected a positive {what}, got {table[key]!r}", path + (key,))
    if v < 0:
        raise doc.error(f"expected a {what} >= 0, got {table[key]!r}", path + (key,))
    return v


def file(doc: TomlDocument, table: dict, path: tuple, base: Path) -> Path:
    name = string(doc, table, "file", path)
    if name is None:
        raise doc.error("missing key 'file' (a CSV file, relative to the project file)", path)
    p = Path(name)
    p = p if p.is_absolute() else base / p
    problem = input_problem(p)
    if problem == "file not found":
        raise doc.error(f"the file {str(p)!r} does not exist", path + ("file",))
    if problem is not None:
        raise doc.error(f"the file {str(p)!r}: {problem}", path + ("file",))
    return p


def robust(doc, table, path):
    """The entry's ``robust`` key: ``(kernel, k or None, scaling)``, or None without one."""
    value = table.get("robust")
    if value is None:
        return None
    where = path + ("robust",)
    scaling = ESTIMATED
    if isinstance(value, str):
        kernel, k = value, None
    elif isinstance(value, dict):
        check_keys(doc, value, ("kernel", "k", "scale"), where)
        kernel = string(doc, value, "kernel", where)
        k = value.get("k")
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, float)) or k <= 0):
            raise doc.error(f"expected a positive number, got {k!r}", where + ("k",))
        scaling = string(doc, value, "scale", where, ESTIMATED, SCALINGS)
    else:
        raise doc.error(f"expected a kernel name or {{kernel = .., k = .., scale = ..}}, got {value!r}", where)
    if kernel not in ROBUST_KERNELS:
        raise doc.error(f"unknown robust kernel {kernel!r}; expected one of {', '.join(ROBUST_KERNELS)}", where)
    return (kernel, None if k is None else float(k), scaling)

