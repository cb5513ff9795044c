"""Reading GNU Gama's adjustment results (``gama-local-adjustment`` XML) for comparison.

Everything stays in Gama's units and axes: coordinates in m, their covariance in mm^2 (cc^2 for
orientation shifts, scaled by the standard deviation Gama 'used'), observations in m or gon, their standard
deviations in mm or cc.  The covariance matrix rows are the adjusted coordinates in the order listed under
``<adjusted>`` (x, y, z of each point as present), followed by the orientation shifts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError
from theograph.gama.gkf import _Node, _parse_xml


@dataclass
class GamaResultObservation:
    """One adjusted observation: ``kind`` as in the input ('direction', 'distance', 'angle', 's-distance',
    'z-angle', 'azimuth', 'dh', 'vector', 'coordinates') with ``component`` 'x'/'y'/'z' for vectors and
    coordinates; ``obs``, ``adj`` in m or gon; ``stdev`` of the adjusted value (mm or cc); ``qrr``
    (residual cofactor), ``f`` (%), ``std_residual``, ``err_obs``, ``err_adj`` as Gama prints them."""

    kind: str
    frm: str | None
    to: str | None
    bs: str | None = None
    fs: str | None = None
    component: str | None = None
    obs: float = float("nan")
    adj: float = float("nan")
    stdev: float = float("nan")
    qrr: float = float("nan")
    f: float = float("nan")
    std_residual: float | None = None
    err_obs: float | None = None
    err_adj: float | None = None

    @property
    def key(self) -> tuple:
        return (self.kind, self.frm, self.to, self.bs, self.fs, self.component)


@dataclass
class GamaResult:
    path: str
    version: str
    algorithm: str
    axes_xy: str
    angles: str
    equations: int
    unknowns: int
    dof: int
    defect: int
    sum_of_squares: float
    sigma_apriori: float
    sigma_aposteriori: float
    used: str
    probability: float
    ratio: float | None
    lower: float | None
    upper: float | None
    test: str  # 'passed', 'failed', 'not-applicable'
    confidence_scale: float
    fixed: dict = field(default_factory=dict)
    approximate: dict = field(default_factory=dict)
    adjusted: dict = field(default_factory=dict)  # id -> {axis: value}
    constrained: dict = field(default_factory=dict)  # id -> set of constrained axes
    orientations: list = field(default_factory=list)  # (id, approx gon, adjusted gon)
    cov: np.ndarray | None = None
    cov_labels: list = field(default_factory=list)  # (id, 'x'|'y'|'z') or (id, 'orientation', k)
    observations: list = field(default_factory=list)

    def sigma_mm(self, pid: str, axis: str) -> float:
        """Standard deviation of an adjusted coordinate (mm) from the covariance matrix."""
        i = self.cov_labels.index((pid, axis))
        return float(np.sqrt(self.cov[i, i]))


_OBS_TAGS = {"direction": "direction", "distance": "distance", "angle": "angle",
             "slope-distance": "s-distance", "zenith-angle": "z-angle", "azimuth": "azimuth",
             "height-diff": "dh", "dx": "vector", "dy": "vector", "dz": "vector",
             "coordinate-x": "coordinates", "coordinate-y": "coordinates", "coordinate-z": "coordinates"}


def _child(node: _Node | None, tag: str) -> _Node | None:
    for c in (node.children if node is not None else []):
        if c.tag == tag:
            return c
    return None


def _text(node: _Node | None, tag: str, default=None):
    c = _child(node, tag) if node is not None else None
    return c.text.strip() if c is not None else default


def _float(node, tag, path, default=None):
    t = _text(node, tag)
    if t is None:
        if default is not None:
            return default
        raise FileFormatError(f"missing <{tag}>", path=path, line=node.line if node else None)
    try:
        return float(t)
    except ValueError:
        raise FileFormatError(f"<{tag}> {t!r} is not a number", path=path, line=node.line) from None


def _number(node: _Node, path: str) -> float:
    try:
        return float(node.text)
    except ValueError:
        raise FileFormatError(f"<{node.tag}> {node.text.strip()!r} is not a number", path=path, line=node.line) from None


def _points(node: _Node | None, path: str):
    out, constrained, order = {}, {}, []
    if node is None:
        return out, constrained, order
    for p in node.children:
        if p.tag != "point":
            continue
        pid = _text(p, "id")
        vals = {}
        for c in p.children:
            if c.tag.lower() in ("x", "y", "z"):
                ax = c.tag.lower()
                vals[ax] = _number(c, path)
                order.append((pid, ax))
                if c.tag.isupper():
                    constrained.setdefault(pid, set()).add(ax)
        out[pid] = vals
    return out, constrained, order


def read_gama_result(path) -> GamaResult:
    """Read a ``gama-local-adjustment`` XML file."""
    path = Path(path)
    p = str(path)
    root = _parse_xml(path)
    if root.tag != "gama-local-adjustment":
        raise FileFormatError(f"expected <gama-local-adjustment>, got <{root.tag}>", path=p)
    gp = _child(root, "network-general-parameters")
    attrs = gp.attrib if gp is not None else {}
    summary = _child(root, "network-processing-summary")
    eq = _child(summary, "project-equations")
    sd = _child(summary, "standard-deviation")
    test = "passed" if _child(sd, "passed") else "failed" if _child(sd, "failed") else "not-applicable"
    res = GamaResult(
        path=p, version=attrs.get("gama-local-version", ""), algorithm=attrs.get("gama-local-algorithm", ""),
        axes_xy=attrs.get("axes-xy", "ne"), angles=attrs.get("angles", "left-handed"),
        equations=int(_float(eq, "equations", p)), unknowns=int(_float(eq, "unknowns", p)),
        dof=int(_float(eq, "degrees-of-freedom", p)), defect=int(_float(eq, "defect", p)),
        sum_of_squares=_float(eq, "sum-of-squares", p), sigma_apriori=_float(sd, "apriori", p),
        sigma_aposteriori=_float(sd, "aposteriori", p), used=_text(sd, "used", "aposteriori"),
        probability=_float(sd, "probability", p), ratio=_float(sd, "ratio", p, 0.0),
        lower=_float(sd, "lower", p, 0.0), upper=_float(sd, "upper", p, 0.0), test=test,
        confidence_scale=_float(sd, "confidence-scale", p, 0.0))
    coords = _child(root, "coordinates")
    res.fixed, _, _ = _points(_child(coords, "fixed"), p)
    res.approximate, _, _ = _points(_child(coords, "approximate"), p)
    res.adjusted, res.constrained, order = _points(_child(coords, "adjusted"), p)
    oris = _child(coords, "orientation-shifts")
    counts: dict[str, int] = {}
    for o in (oris.children if oris else []):
        if o.tag != "orientation":
            continue
        pid = _text(o, "id")
        res.orientations.append((pid, _float(o, "approx", p), _float(o, "adj", p)))
        k = counts.get(pid, 0)
        counts[pid] = k + 1
    cm = _child(coords, "cov-mat")
    if cm is not None:
        dim = int(_float(cm, "dim", p))
        band = int(_float(cm, "band", p))
        vals = [_number(c, p) for c in cm.children if c.tag == "flt"]
        cells = [(i, j) for i in range(dim) for j in range(i, min(i + band, dim - 1) + 1)]
        if dim < 0 or band < 0 or len(cells) != len(vals):
            raise FileFormatError(f"cov-mat dim={dim} band={band} holds {len(vals)} numbers", path=p, line=cm.line)
        C = np.zeros((max(dim, 0), max(dim, 0)))
        for (i, j), v in zip(cells, vals):
            C[i, j] = C[j, i] = v
        res.cov = C
        labels = list(order)
        seen: dict[str, int] = {}
        for pid, _, _ in res.orientations:
            labels.append((pid, "orientation", seen.get(pid, 0)))
            seen[pid] = seen.get(pid, 0) + 1
        if len(labels) != dim:
            raise FileFormatError(f"cov-mat dim={dim} but {len(labels)} adjusted unknowns are listed",
                                  path=p, line=cm.line)
        res.cov_labels = labels
    obs = _child(root, "observations")
    for o in (obs.children if obs else []):
        kind = _OBS_TAGS.get(o.tag)
        if kind is None:
            raise FileFormatError(f"unknown observation element <{o.tag}>", path=p, line=o.line)
        comp = None
        if o.tag in ("dx", "dy", "dz"):
            comp = o.tag[1]
        elif o.tag.startswith("coordinate-"):
            comp = o.tag[-1]
        frm = _text(o, "from") or _text(o, "id")
        r = GamaResultObservation(kind, frm, _text(o, "to"), _text(o, "left"), _text(o, "right"), comp,
                                  _float(o, "obs", p), _float(o, "adj", p), _float(o, "stdev", p),
                                  _float(o, "qrr", p), _float(o, "f", p))
        for tag, attr in (("std-residual", "std_residual"), ("err-obs", "err_obs"), ("err-adj", "err_adj")):
            t = _text(o, tag)
            if t is not None:
                setattr(r, attr, float(t))
        res.observations.append(r)
    return res
