"""The registry of observation kinds: every type of measurement a project file can hold.

Each kind is one module of this package defining an :class:`~theograph.kinds.base.ObservationKind` and
registering an instance in :data:`MODULES` below; nothing else in theograph names kinds.  The loader reads an
``[[observations]]`` entry with ``type = "<kind>"`` through its kind, the builder asks the kind for its factor
families, the intersection for its lines of sight, and ``theograph kinds`` prints :func:`describe`.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from theograph.errors import InputError
from theograph.kinds.base import (
    COMMON_KEYS,
    ROLES,
    BuildContext,
    ObservationKind,
    Observations,
    Option,
    Pointings,
    Ref,
    ResidualSpec,
    Source,
)

#: The kind modules, in the order ``theograph kinds`` lists them.
MODULES = ("image", "free_image", "sighting", "pole", "collimator", "direction", "angle", "azimuth", "horizontal_distance",
           "slope_distance", "zenith_angle", "height_difference", "coordinates", "gnss_vector", "parameter_prior",
           "point_prior", "scale_bar", "coded_image")

KINDS: dict[str, ObservationKind] = {}
_ALIASES: dict[str, str] = {}


def register(kind: ObservationKind) -> ObservationKind:
    """Add ``kind`` to the registry (its name and aliases must be new)."""
    for n in (kind.name,) + tuple(kind.aliases):
        if n in KINDS or n in _ALIASES:
            raise InputError(f"observation kind {n!r} is registered twice")
    KINDS[kind.name] = kind
    for a in kind.aliases:
        _ALIASES[a] = kind.name
    return kind


def names() -> tuple[str, ...]:
    """Every name a project file may give as ``type`` (kinds and their aliases)."""
    return tuple(KINDS) + tuple(_ALIASES)


def get(name: str) -> ObservationKind:
    """The kind called ``name`` (or an alias); InputError naming the kinds otherwise."""
    kind = KINDS.get(_ALIASES.get(name, name))
    if kind is None:
        from theograph.files.toml import suggestion

        raise InputError(f"unknown observation kind {name!r}{suggestion(name, names())}; the kinds are "
                         f"{', '.join(KINDS)}")
    return kind


def kind_of(obs: Observations) -> ObservationKind:
    """The kind of an observation table."""
    return KINDS[obs.kind]


def free_image_tables(observations) -> list:
    """The free-image tables (:meth:`ObservationKind.free_images`) of the tables ``observations`` that have
    any, in their order."""
    return [f for f in (kind_of(o).free_images(o) for o in observations) if f is not None]


def describe() -> str:
    """The registry in words: each kind, its columns with units, its entry keys and what it constrains."""
    return "\n\n".join(k.describe() for k in KINDS.values())


def read_file(kind: str, path, *, name: str | None = None, role: str = "calibration", robust=None,
              **options) -> Observations:
    """The observations of one file of ``kind`` read outside a project (options by name, internal units;
    cameras are not resolved against any project)."""
    from theograph.files.csvfile import read_csv

    k = get(kind)
    known = {o.name: o.default for o in k.options}
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise InputError(f"{k.name}: unknown options {unknown}; it takes {', '.join(known) or 'none'}")
    known.update(options)
    path = Path(path)
    table = read_csv(path) if k.reads_csv else None
    return k.read(Source(table, known, name or path.stem, role, robust, path))


for _m in MODULES:
    register(importlib.import_module(f"theograph.kinds.{_m}").KIND)

__all__ = ["COMMON_KEYS", "KINDS", "MODULES", "ROLES", "BuildContext", "ObservationKind", "Observations", "Option",
           "Pointings", "Ref", "ResidualSpec", "Source", "describe", "get", "kind_of", "names", "read_file",
           "register"]
