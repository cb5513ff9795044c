"""Reading coordinate reference systems and building the pyproj transformers theograph trusts.

Every transformer is made with ``always_xy=True`` (longitude/easting first) and checked before use:

- PROJ's network access is switched off on import: theograph never downloads grids.
- If the best transformation PROJ knows needs a grid that is not installed (a geoid model, an NTv2 file),
  :class:`InputError` names the grid instead of letting PROJ fall back silently to a worse operation
  (for geoid heights that fallback treats them as ellipsoidal heights, tens of metres off).
- A "ballpark" operation (datums assumed identical, e.g. CGCS2000 <-> WGS 84) is refused unless the
  caller allows it, because it can be metres off for old datums.  A ballpark *vertical* operation
  (gravity-related height used as ellipsoidal height) is always refused.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pyproj
import pyproj.network
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError, ProjError
from pyproj.transformer import TransformerGroup

from theograph.errors import InputError
from theograph.geodesy.ellipsoid import Ellipsoid
from theograph.units import deg_from_rad

# Global PROJ context switch: geodesy must give the same answer with or without a network.
pyproj.network.set_network_enabled(False)

_HORIZONTAL_EAST = ("east", "west")
_HORIZONTAL_NORTH = ("north", "south")
_SIGN = {"east": 1.0, "north": 1.0, "up": 1.0, "west": -1.0, "south": -1.0, "down": -1.0}


def as_crs(crs) -> CRS:
    """Any input ``pyproj.CRS.from_user_input`` takes ("EPSG:4490", WKT, PROJ string, CRS)."""
    if isinstance(crs, CRS):
        return crs
    try:
        return CRS.from_user_input(crs)
    except (CRSError, TypeError, ValueError) as exc:
        raise InputError(f"cannot read {crs!r} as a coordinate reference system: {exc}") from None


def crs_label(crs: CRS) -> str:
    """Name and, when PROJ can identify it, authority code of a CRS (for messages)."""
    try:
        code = crs.to_authority(min_confidence=70)
    except ProjError:
        code = None
    return f"{crs.name!r}" + (f" ({code[0]}:{code[1]})" if code else "")


def to_3d(crs: CRS) -> CRS:
    """The CRS with three axes: 2D geographic/projected CRSs get an ellipsoidal height axis (m)."""
    n = len(crs.axis_info)
    if n == 3:
        return crs
    if n == 2:
        try:
            out = crs.to_3d()
        except (CRSError, ProjError, AttributeError) as exc:
            raise InputError(f"cannot add an ellipsoidal height axis to {crs_label(crs)}: {exc}") from None
        if len(out.axis_info) == 3:
            return out
    raise InputError(f"{crs_label(crs)} has {n} axes; theograph needs a 3D CRS or a 2D horizontal one "
                     "(its third coordinate is then an ellipsoidal height in metres)")


def core_crs(crs: CRS) -> CRS:
    """The CRS without a BoundCRS wrapper (the +towgs84 / +geoidgrids hint)."""
    return crs.source_crs if crs.is_bound and crs.source_crs is not None else crs


def crs_kind(crs: CRS) -> str:
    """'compound', 'geocentric', 'projected' or 'geographic'; anything else is refused."""
    core = core_crs(crs)
    if core.is_compound:
        return "compound"
    if core.is_geocentric:
        return "geocentric"
    if core.is_projected:
        return "projected"
    if core.is_geographic:
        return "geographic"
    raise InputError(f"unsupported CRS {crs_label(crs)} of type {crs.type_name!r}: expected a geographic, "
                     "geocentric, projected or compound (horizontal + vertical) CRS")


def _datum_json(crs: CRS) -> dict:
    geod = crs.geodetic_crs
    if geod is None:
        raise InputError(f"{crs_label(crs)} has no geodetic datum")
    j = geod.to_json_dict()
    out = {k: j[k] for k in ("datum", "datum_ensemble") if k in j}
    if not out:
        raise InputError(f"{crs_label(crs)} has no geodetic datum")
    return out


def _axis(name, abbrev, direction, unit):
    return {"name": name, "abbreviation": abbrev, "direction": direction, "unit": unit}


def geographic_3d(crs: CRS) -> CRS:
    """Geographic 3D CRS (lon, lat in degrees, ellipsoidal height in m) on the datum of ``crs``."""
    j = {"$schema": "https://proj.org/schemas/v0.7/projjson.schema.json", "type": "GeographicCRS",
         "name": f"{crs.geodetic_crs.name} (geographic 3D)", **_datum_json(crs),
         "coordinate_system": {"subtype": "ellipsoidal", "axis": [
             _axis("Geodetic longitude", "Lon", "east", "degree"),
             _axis("Geodetic latitude", "Lat", "north", "degree"),
             _axis("Ellipsoidal height", "h", "up", "metre")]}}
    return CRS.from_json_dict(j)


def geocentric(crs: CRS) -> CRS:
    """Geocentric (Earth-centred, Earth-fixed) CRS in metres on the datum of ``crs``."""
    j = {"$schema": "https://proj.org/schemas/v0.7/projjson.schema.json", "type": "GeodeticCRS",
         "name": f"{crs.geodetic_crs.name} (geocentric)", **_datum_json(crs),
         "coordinate_system": {"subtype": "Cartesian", "axis": [
             _axis("Geocentric X", "X", "geocentricX", "metre"),
             _axis("Geocentric Y", "Y", "geocentricY", "metre"),
             _axis("Geocentric Z", "Z", "geocentricZ", "metre")]}}
    return CRS.from_json_dict(j)


def prime_meridian_deg(crs: CRS) -> float:
    pm = crs.geodetic_crs.prime_meridian
    return float(deg_from_rad(float(pm.longitude) * float(pm.unit_conversion_factor)))


def ellipsoid_of(crs: CRS) -> Ellipsoid:
    ell = crs.ellipsoid if crs.ellipsoid is not None else crs.geodetic_crs.ellipsoid
    if ell is None:
        raise InputError(f"{crs_label(crs)} has no ellipsoid")
    return Ellipsoid.from_pyproj(ell)


@dataclass(frozen=True)
class AxisSpec:
    """One coordinate column as an always_xy transformer reads it.

    ``role``: 'lon', 'lat', 'angle' (angular) or 'linear'; ``direction`` as PROJ names it; ``factor``: radians or
    metres per CRS unit; ``sign``: +1 for east/north/up, -1 for west/south/down, 0 if neither.
    """

    role: str
    direction: str
    factor: float
    sign: float


def horizontal_is_geographic(crs: CRS) -> bool:
    """True if the horizontal coordinates of ``crs`` are longitude and latitude (angles)."""
    core = core_crs(crs)
    if core.is_compound:
        sub = core_crs(core.sub_crs_list[0])
        return bool(sub.is_geographic)
    return bool(core.is_geographic)


def normalized_axes(crs: CRS) -> tuple[AxisSpec, ...]:
    """Axis specs in the order an ``always_xy=True`` transformer uses (PROJ's normalisation for
    visualisation swaps the first two axes when the CRS lists latitude/northing first)."""
    axes = list(crs.axis_info)
    if len(axes) >= 2 and axes[0].direction.lower() in _HORIZONTAL_NORTH \
            and axes[1].direction.lower() in _HORIZONTAL_EAST:
        axes[0], axes[1] = axes[1], axes[0]
    angular = horizontal_is_geographic(crs)
    out = []
    for i, ax in enumerate(axes):
        d = ax.direction.lower()
        role = "linear"
        if angular and i < 2:
            role = "lon" if d in _HORIZONTAL_EAST else "lat" if d in _HORIZONTAL_NORTH else "angle"
        out.append(AxisSpec(role, d, float(ax.unit_conversion_factor), _SIGN.get(d, 0.0)))
    return tuple(out)


def _missing_grids(group: TransformerGroup) -> list[str]:
    names = []
    for op in group.unavailable_operations:
        for g in op.grids:
            if not g.available and g.short_name not in names:
                names.append(g.short_name)
    return names


def _is_ballpark(t: Transformer) -> bool:
    ops = t.operations or ()
    return any(getattr(op, "has_ballpark_transformation", False) for op in ops) \
        or "ballpark" in (t.description or "").lower()


def _is_ballpark_vertical(t: Transformer) -> bool:
    names = [t.description or ""] + [op.name for op in (t.operations or ())]
    return any("ballpark vertical" in n.lower() for n in names)


def checked_transformer(src: CRS, dst: CRS, *, allow_ballpark: bool = False) -> Transformer:
    """The best transformer from ``src`` to ``dst`` (always_xy), refusing missing grids and, unless
    ``allow_ballpark``, ballpark operations.  Raises :class:`InputError` naming both CRSs."""
    with warnings.catch_warnings():
        # pyproj warns about a missing grid and then picks a worse operation; we refuse instead.
        warnings.simplefilter("ignore", UserWarning)
        try:
            group = TransformerGroup(src, dst, always_xy=True, allow_ballpark=True)
        except (ProjError, CRSError) as exc:
            raise InputError(f"no transformation from {crs_label(src)} to {crs_label(dst)}: {exc}") from None
    if not group.best_available:
        grids = _missing_grids(group)
        op = group.unavailable_operations[0].name if group.unavailable_operations else "?"
        fallback = ""
        if group.transformers:
            t = group.transformers[0]
            acc = f", accuracy {t.accuracy} m" if t.accuracy is not None and t.accuracy >= 0 else ""
            fallback = f"; without it PROJ would use {t.description!r}{acc}, which theograph refuses"
        raise InputError(
            f"the transformation from {crs_label(src)} to {crs_label(dst)} ({op!r}) needs the grid(s) "
            f"{', '.join(repr(g) for g in grids) or '(unnamed)'}, which are not installed{fallback}. "
            "theograph does not download grids: install them with PROJ's projsync or into the PROJ data "
            f"directory ({pyproj.datadir.get_data_dir()!r}), or give ellipsoidal heights / coordinates on "
            "the frame's datum instead")
    if not group.transformers:
        raise InputError(f"no usable transformation from {crs_label(src)} to {crs_label(dst)}")
    t = group.transformers[0]
    if _is_ballpark(t) and _is_ballpark_vertical(t):
        # Never acceptable: it would use gravity-related heights as ellipsoidal ones (geoid undulation,
        # up to ~100 m, ignored), so allow_ballpark does not cover it.
        raise InputError(
            f"PROJ has no geoid model between the heights of {crs_label(src)} and {crs_label(dst)} "
            f"({t.description!r}); it would take gravity-related heights as ellipsoidal heights. Give ellipsoidal "
            "heights (h = H + N with your geoid model) or a compound CRS whose geoid grid is installed")
    if _is_ballpark(t) and not allow_ballpark:
        raise InputError(
            f"the only transformation from {crs_label(src)} to {crs_label(dst)} is a ballpark one "
            f"({t.description!r}): PROJ knows no datum shift between them and would treat them as identical; "
            "convert the data yourself or pass allow_ballpark=True if that error is acceptable")
    return t


def transform_points(t: Transformer, pts: np.ndarray, what: str) -> np.ndarray:
    """Apply an always_xy transformer to (N, 3) points; non-finite output raises InputError."""
    try:
        x, y, z = t.transform(pts[:, 0], pts[:, 1], pts[:, 2], errcheck=True)
    except ProjError as exc:
        raise InputError(f"cannot transform {what} from {crs_label(t.source_crs)} to "
                         f"{crs_label(t.target_crs)}: {exc}") from None
    out = np.column_stack([np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(z)]).astype(float)
    bad = ~np.all(np.isfinite(out), axis=1)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError(f"{what} {i} = {pts[i].tolist()} cannot be transformed from "
                         f"{crs_label(t.source_crs)} to {crs_label(t.target_crs)} (outside the domain?)")
    return out


def as_points(points, what: str = "points", ncols: tuple[int, ...] = (3,)) -> tuple[np.ndarray, bool]:
    """(N, k) or (k,) finite float array -> ((N, k), was_single)."""
    p = np.asarray(points, dtype=float)
    single = p.ndim == 1
    p2 = p[None, :] if single else p
    if p2.ndim != 2 or p2.shape[1] not in ncols:
        want = " or ".join(f"(N, {k})" for k in ncols)
        raise InputError(f"{what} must have shape {want} (or a single row), got {p.shape}")
    if not np.all(np.isfinite(p2)):
        i = int(np.argmax(~np.all(np.isfinite(p2), axis=1)))
        raise InputError(f"{what} row {i} is not finite: {p2[i].tolist()}")
    return p2, single
