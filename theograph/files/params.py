"""Parameter values and states of stations and cameras as written in a project file.

Values carry their unit in the key: ``orientation_deg = 30.5``, ``x_m = 12.0``, ``ecc_z_mm = 35``,
``index_error_arcsec = -4``, ``orientation_dms = "30°30'00\\""``, ``focal_px = 3000``, ``k1 = -0.05``.
States: ``free = [...]``, ``fixed = [...]`` and ``prior.<name> = {value_<unit> = .., sigma_<unit> = ..}``;
parameters not named keep their default state (docs/project-format.md).
"""

from __future__ import annotations

from theograph.files.entries import ANGLE_KEY_UNITS, LENGTH_KEY_UNITS, number
from theograph.files.ranges import check_value, parameter_quantity, sigma_quantity
from theograph.files.toml import TomlDocument, suggestion
from theograph.model.parameters import Fixed, Free, ParameterSet, ParameterSpec, Prior
from theograph.units import from_internal

STATE_KEYS = ("free", "fixed", "prior")


def value_keys(spec: ParameterSpec) -> list[tuple[str, str]]:
    """Every key that may give ``spec``'s value, with its unit: [('orientation_deg', 'deg'), ...]."""
    if spec.unit == "rad":
        return [(f"{spec.name}_{u}", u) for u in ANGLE_KEY_UNITS]
    if spec.unit == "m":
        return [(f"{spec.name}_{u}", u) for u in LENGTH_KEY_UNITS]
    return [(spec.name, "")]  # px parameters already end in _px; '1' parameters have no unit


def preferred_key(spec: ParameterSpec) -> tuple[str, str]:
    """The key a writer uses for ``spec``: angles in degrees (arcsec for small ones), lengths in m."""
    if spec.unit == "rad":
        return (f"{spec.name}_deg", "deg") if spec.name == "orientation" else (f"{spec.name}_arcsec", "arcsec")
    if spec.unit == "m":
        return f"{spec.name}_m", "m"
    return spec.name, ""


def stated_parameters(table: dict) -> set[str]:
    """The parameters whose state a table gives (named in ``free``, ``fixed`` or ``prior``)."""
    out = set()
    for key in ("free", "fixed"):
        v = table.get(key, [])
        out.update([v] if isinstance(v, str) else [n for n in v if isinstance(n, str)] if isinstance(v, list) else [])
    if isinstance(table.get("prior"), dict):
        out.update(table["prior"])
    return out


def given_values(table: dict, specs) -> set[str]:
    """The parameters of ``specs`` whose value a table gives (by any of their unit keys)."""
    return {spec.name for spec in specs if any(key in table for key, _ in value_keys(spec))}


def parameter_set(doc: TomlDocument, table: dict, path: tuple, base: ParameterSet,
                  other_keys: tuple[str, ...], unknown_hint: str = "") -> ParameterSet:
    """Read values and states of ``base``'s parameters from ``table`` (a station or camera table).

    ``other_keys`` are the table's non-parameter keys (checked by the caller).  Unknown keys are errors
    with a suggestion.
    """
    ps = base.copy()
    keymap = {}
    for spec in ps.specs:
        for key, unit in value_keys(spec):
            keymap[key] = (spec, unit)
    allowed = list(keymap) + list(STATE_KEYS) + list(other_keys)
    given: dict[str, str] = {}
    for key, value in table.items():
        if key in other_keys or key in STATE_KEYS:
            continue
        hit = keymap.get(key)
        if hit is None:
            hint = suggestion(key, allowed)
            bare = [s for s in ps.specs if s.name == key and s.unit in ("rad", "m")]
            if bare:
                hint = f"; the key needs a unit, e.g. {preferred_key(bare[0])[0]!r}"
            raise doc.error(f"unknown key {key!r}{hint}{unknown_hint if not hint else ''}", path + (key,))
        spec, unit = hit
        if spec.name in given:
            raise doc.error(f"{spec.name!r} is given twice ({given[spec.name]!r} and {key!r})", path + (key,))
        given[spec.name] = key
        ps[spec.name] = check_value(doc, number(doc, value, path + (key,), unit), path + (key,),
                                    parameter_quantity(spec.name, spec.unit), unit)
    names = ps.names
    stated: dict[str, str] = {}
    for state in ("free", "fixed"):
        if state not in table:
            continue
        lst = table[state]
        if isinstance(lst, str):
            lst = [lst]
        if not isinstance(lst, list) or not all(isinstance(n, str) for n in lst):
            raise doc.error(f"expected a list of parameter names, got {table[state]!r}", path + (state,))
        for n in lst:
            if n not in names:
                raise doc.error(f"unknown parameter {n!r} in {state!r}{suggestion(n, names)}", path + (state,))
            if n in stated:
                raise doc.error(f"parameter {n!r} is both {stated[n]!r} and {state!r}", path + (state,))
            stated[n] = state
            ps.set_state(n, Free() if state == "free" else Fixed())
    priors = table.get("prior", {})
    if not isinstance(priors, dict):
        raise doc.error("expected a table: prior.<parameter> = {value_<unit> = .., sigma_<unit> = ..}",
                        path + ("prior",))
    for n, entry in priors.items():
        p = path + ("prior", n)
        if n not in names:
            raise doc.error(f"unknown parameter {n!r} in 'prior'{suggestion(n, names)}", p)
        if n in stated:
            raise doc.error(f"parameter {n!r} is both {stated[n]!r} and 'prior'", p)
        spec = ps.specs[ps.index(n)]
        if not isinstance(entry, dict):
            raise doc.error("expected {value_<unit> = .., sigma_<unit> = ..}", p)
        value, sigma = None, None
        units = _units_for(spec)
        allowed_keys = [f"{w}_{u}" if u else w for w in ("value", "sigma") for u in units]
        for k, v in entry.items():
            what, _, unit = k.partition("_")
            if what not in ("value", "sigma") or unit not in units:
                raise doc.error(f"unknown key {k!r}{suggestion(k, allowed_keys)}", p + (k,))
            x = number(doc, v, p + (k,), unit)
            if what == "value":
                check_value(doc, x, p + (k,), parameter_quantity(spec.name, spec.unit), unit)
                if value is not None:
                    raise doc.error("the prior value is given twice", p + (k,))
                value = x
            else:
                if sigma is not None:
                    raise doc.error("the prior sigma is given twice", p + (k,))
                if x <= 0:
                    raise doc.error(f"a prior sigma must be positive, got {v!r}", p + (k,))
                if spec.unit != "1":
                    check_value(doc, x, p + (k,), sigma_quantity(unit or spec.unit), unit)
                sigma = x
        if sigma is None:
            example = {"rad": "sigma_arcsec", "m": "sigma_m"}.get(spec.unit, "sigma")
            raise doc.error(f"the prior needs a sigma, e.g. {example!r}", p)
        ps.set_state(n, Prior(ps[n] if value is None else value, sigma))
    return ps


def _units_for(spec: ParameterSpec) -> tuple[str, ...]:
    if spec.unit == "rad":
        return tuple(u for u in ANGLE_KEY_UNITS if u != "dms") + ("dms",)
    if spec.unit == "m":
        return LENGTH_KEY_UNITS
    if spec.unit == "px":
        return ("", "px")
    return ("",)


def display(spec: ParameterSpec, value: float) -> float:
    """``value`` (internal) in the unit of :func:`preferred_key`."""
    _, unit = preferred_key(spec)
    return float(from_internal(value, unit)) if unit else float(value)
