"""Writing project files: a small TOML emitter for the project schema, and observation CSV files.

Used by ``theograph simulate`` and by anyone who converts data into a project.  Values are written with
the units in the keys that the loader reads back (``orientation_deg``, ``x_m``, ``mount_yaw_arcsec``), with
``repr`` precision so that a write-read round trip is exact to the last bit of the unit conversion.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np

from theograph.files.output import write_text_atomic
from theograph.files.params import preferred_key
from theograph.model.parameters import Fixed, Free, ParameterSet, Prior
from theograph.units import from_internal

__all__ = ["TomlWriter", "parameter_lines", "toml_key", "write_csv", "write_text_atomic"]

_BARE_RE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    return key if _BARE_RE.match(key) else json.dumps(key)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


class TomlWriter:
    """Line-by-line TOML: ``table(name)``, ``array_table(name)``, ``set(key, value)``, ``comment(text)``."""

    def __init__(self):
        self.lines: list[str] = []

    def comment(self, text: str) -> None:
        for line in text.splitlines() or [""]:
            self.lines.append(f"# {line}".rstrip())

    def blank(self) -> None:
        if self.lines and self.lines[-1] != "":
            self.lines.append("")

    def table(self, *path: str) -> None:
        self.blank()
        self.lines.append("[" + ".".join(toml_key(p) for p in path) + "]")

    def array_table(self, *path: str) -> None:
        self.blank()
        self.lines.append("[[" + ".".join(toml_key(p) for p in path) + "]]")

    def set(self, key: str, value, comment: str | None = None) -> None:
        line = f"{key} = {toml_value(value)}"
        self.lines.append(line + (f"  # {comment}" if comment else ""))

    def text(self) -> str:
        return "\n".join(self.lines).rstrip() + "\n"


def parameter_lines(w: TomlWriter, ps: ParameterSet, default_free: dict[str, bool] | None = None,
                    omit=()) -> None:
    """Values (non-zero ones, and every estimated one, except those named in ``omit``) and states of ``ps``
    into the current table.

    ``default_free``: what the loader assumes for parameters not named (defaults: the specs' own)."""
    default_free = default_free or {s.name: s.default_free for s in ps.specs}
    for spec, value in zip(ps.specs, ps.values):
        st = ps.states[spec.name]
        if spec.name in omit or (value == 0.0 and isinstance(st, Fixed) and spec.name != "aspect"):
            continue
        if spec.name == "aspect" and value == 1.0:
            continue
        key, unit = preferred_key(spec)
        w.set(key, float(from_internal(value, unit)) if unit else float(value))
    free = [n for n in ps.names if isinstance(ps.states[n], Free)]
    fixed = [n for n in ps.names if isinstance(ps.states[n], Fixed) and default_free.get(n, False)]
    w.set("free", free)
    if fixed:
        w.set("fixed", fixed)
    for n in ps.names:
        st = ps.states[n]
        if isinstance(st, Prior):
            spec = ps.specs[ps.index(n)]
            _, unit = preferred_key(spec)
            if unit:
                entry = {f"value_{unit}": float(from_internal(st.value, unit)),
                         f"sigma_{unit}": float(from_internal(st.sigma, unit))}
            else:
                entry = {"value": st.value, "sigma": st.sigma}
            w.set(f"prior.{n}", entry)


def write_csv(path, header: list[str], rows, comment: str | None = None) -> Path:
    """A CSV file with an optional leading ``#`` comment; floats written with repr precision."""
    import io

    buf = io.StringIO()
    if comment:
        for line in comment.splitlines():
            buf.write(f"# {line}\n")
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(header)
    for row in rows:
        wr.writerow(["" if v is None else (repr(float(v)) if isinstance(v, (float, np.floating)) else v)
                     for v in row])
    return write_text_atomic(path, buf.getvalue())
