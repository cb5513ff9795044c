"""Words for a Gama network: observation kinds, the datum and what ``--ignore-approximate`` leaves out, in
Gama's axes (the x, y, z of ``axes-xy``, not theograph's world frame)."""

from __future__ import annotations

from theograph.gama.axes import GamaAxes
from theograph.gama.gkf import ApproximateValues, GamaNetwork

KIND_WORDS = {"direction": "direction", "distance": "distance", "s-distance": "slope distance", "angle": "angle",
              "z-angle": "zenith angle", "azimuth": "azimuth", "dh": "height difference", "vector": "vector",
              "coordinates": "coordinate"}
_AXES_WORDS = {"xy": "x, y", "z": "z", "xyz": "x, y, z"}


def kind_text(kind: str, component: str | None = None) -> str:
    """An observation kind in words: 'direction', 'zenith angle', 'vector dx', 'coordinate y', ..."""
    word = KIND_WORDS.get(kind, kind)
    if component is None:
        return word
    return f"{word} d{component}" if kind == "vector" else f"{word} {component}"


def id_list(ids, limit: int = 8) -> str:
    """'A, B and C'; beyond ``limit`` ids 'A, B, ... and 12 more'."""
    ids = [str(i) for i in ids]
    if len(ids) > limit:
        return f"{', '.join(ids[:limit])} and {len(ids) - limit} more"
    return ids[0] if len(ids) == 1 else f"{', '.join(ids[:-1])} and {ids[-1]}"


def _points(items) -> str:
    """(point id, 'xy' | 'z') pairs as 'x, y of points 1 and 2; z of point 3', grouped by point."""
    per: dict = {}
    for pid, axes in items:
        per.setdefault(pid, set()).add(axes)
    groups: dict = {}
    for pid, axes in per.items():
        groups.setdefault("".join(a for a in ("xy", "z") if a in axes), []).append(pid)
    return "; ".join(f"{_AXES_WORDS[axes]} of point{'s' if len(ids) > 1 else ''} {id_list(ids)}"
                     for axes, ids in groups.items())


def defect_text(names, axes: GamaAxes) -> str:
    """The datum defect's transformations (world names 'tx', 'rz', 'scale', ...) in words in Gama's axes."""
    gama = {"xyz"[axes.world_index(a)[0]]: a for a in "xyz"}  # world component -> Gama axis
    moves = [n[1] for n in names if n.startswith("t")]
    turns = [n[1] for n in names if n.startswith("r")]
    parts = []
    for what, comps, prep in (("translation", moves, "in"), ("rotation", turns, "about")):
        if comps:
            letters = sorted(gama[c] for c in comps)
            parts.append(f"{what}{'s' if len(letters) > 1 else ''} {prep} {id_list(letters)}")
    if "scale" in names:
        parts.append("scale")
    return ", ".join(parts)


def datum_text(network: GamaNetwork, axes: GamaAxes, used, inner=None) -> str:
    """The datum in words: the fixed coordinates of the points the adjustment uses (ids in ``used``) and,
    for a free network, the inner constraints ``inner`` (:class:`theograph.datum.InnerConstraints`) on the
    constrained coordinates."""
    fixed = [(pid, a) for pid, p in network.points.items() if pid in used for a in ("xy", "z") if a in p.fixed]
    parts = [f"fixed coordinates {_points(fixed)}"] if fixed else []
    if inner is not None:
        held = [(pid, a) for pid, p in network.points.items() if pid in used for a in ("xy", "z")
                if a in p.constrained]
        parts.append(f"free network: inner constraints (minimum norm of the corrections) on the constrained "
                     f"coordinates {_points(held)}, removing the datum defect ("
                     f"{defect_text(inner.defect_names, axes)}: {inner.k} condition{'s' if inner.k > 1 else ''})")
    return "; ".join(parts) if parts else "no fixed or constrained coordinates: the observations determine them all"


def approximate_text(values: ApproximateValues) -> str:
    """What ``--ignore-approximate`` left out and kept (:func:`theograph.gama.gkf.approximate_values`), and
    why nothing was left out where that is so."""
    dropped = []
    if values.dropped:
        dropped.append(f"the approximate coordinates {_points(values.dropped)}")
    if values.orientations:
        n = len(values.orientations)
        dropped.append(f"the orientation{'s' if n > 1 else ''} of {n} direction set{'s' if n > 1 else ''}")
    held = _points(values.constrained) if values.constrained else ""
    if dropped:
        return (f"ignored {' and '.join(dropped)}: computed from the observations"
                + (f"; the constrained coordinates ({held}; adj in capitals) keep their values: they are the "
                   "free network's datum, which the inner constraints hold" if values.constrained else ""))
    if values.constrained:
        return (f"no approximate values were ignored: every coordinate of an adjusted point the file gives is "
                f"constrained ({held}; adj in capitals), and constrained coordinates keep their values because "
                "they are the free network's datum (the inner constraints hold them); the file gives no "
                "orientations of direction sets either")
    return ("no approximate values were ignored: the file gives no coordinates of adjusted points that are not "
            "fixed or constrained, and no orientations of direction sets")
