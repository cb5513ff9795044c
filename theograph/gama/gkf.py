"""Reading GNU Gama's ``gama-local`` XML input (``*.gkf``) into plain data, in Gama's own units and axes.

What is read (GNU Gama manual, chapter "XML input data format for gama-local"):

- ``<network axes-xy= angles=>``: the orientation of Gama's x and y axes ('ne' default: x north, y east)
  and the sense of angles ('left-handed' = clockwise, the default);
- ``<parameters sigma-apr= conf-pr= sigma-act= ...>``;
- ``<points-observations>`` with default standard deviations (``distance-stdev="a [b [c]]"`` meaning
  ``a + b D_km^c`` mm, ``direction-stdev``, ``angle-stdev``, ``zenith-angle-stdev``, ``azimuth-stdev``);
- ``<point id= x= y= z= fix= adj=>``: ``fix`` fixed coordinates, ``adj`` adjusted ones, capital letters in
  ``adj`` (``XY``, ``Z``) mark *constrained* coordinates (the datum of a free network);
- clusters: ``<obs [from=] [orientation=]>`` with ``direction``, ``distance``, ``angle``, ``s-distance``,
  ``z-angle``, ``azimuth``, ``dh``; ``<height-differences>`` with ``dh`` (``dist`` km: sigma = sigma-apr
  sqrt(D)); ``<vectors>`` with ``vec``; ``<coordinates>`` with ``point`` (as in gama-local, also a
  declaration of the point: its ``fix``/``adj`` count); each optionally with a ``<cov-mat dim= band=>``
  (upper band by rows, positive definite).

Values stay as Gama writes them: metres, gons (or degrees for 'd-m-s' strings), standard deviations in mm
and cc (arc seconds for angles given in degrees), covariances in mm^2/cc^2.  :mod:`theograph.gama.build`
converts to internal units and the world frame.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import xml.parsers.expat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError
from theograph.files.reading import read_input_bytes
from theograph.files.toml import suggestion
from theograph.units import km_from_m, m_from_mm, rad_from_arcsec, rad_from_cc, rad_from_dms, rad_from_gon

_OBS_TAGS = ("angle", "direction", "distance", "s-distance", "z-angle", "azimuth", "dh", "cov-mat")
_OBS_ATTRIBUTES = ("from", "to", "val", "stdev", "from_dh", "to_dh", "bs", "fs", "dist", "extern")


# ----- a small XML tree with line numbers ----------------------------------------------------------
@dataclass
class _Node:
    tag: str
    attrib: dict
    line: int
    children: list = field(default_factory=list)
    text: str = ""


def _parse_xml(path: Path) -> _Node:
    """The element tree of ``path`` with line numbers.  Entity declarations are refused (no expansion: an
    entity bomb or an external entity ends in a message, not in memory or a file read), and character data
    is collected in pieces and joined once per element (a long text is read in linear time)."""
    root = _Node("#document", {}, 0)
    stack = [root]
    pieces: list[list[str]] = [[]]
    parser = xml.parsers.expat.ParserCreate(namespace_separator=" ")
    parser.buffer_text = True

    def start(tag, attrib):
        node = _Node(tag.rpartition(" ")[2], dict(attrib), parser.CurrentLineNumber)
        stack[-1].children.append(node)
        stack.append(node)
        pieces.append([])

    def end(tag):
        stack.pop().text = "".join(pieces.pop())

    def chars(data):
        pieces[-1].append(data)

    def entity(name, *_):
        raise FileFormatError(f"entity declarations are not accepted (<!ENTITY {name} ...>): gama-local input "
                              "needs none", path=str(path), line=parser.CurrentLineNumber)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    parser.EntityDeclHandler = entity
    data = read_input_bytes(path)
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as exc:
        raise FileFormatError(f"not well-formed XML: {xml.parsers.expat.ErrorString(exc.code)}",
                              path=str(path), line=exc.lineno) from None
    if len(root.children) != 1:
        raise FileFormatError("expected one root element", path=str(path))
    return root.children[0]


# ----- data ----------------------------------------------------------------------------------------
@dataclass
class GamaPoint:
    """A point as Gama gives it: coordinates in Gama's axes (m, None where absent) and which of x/y
    ('xy') and z are fixed, adjusted, or constrained (a subset of the adjusted)."""

    id: str
    x: float | None = None
    y: float | None = None
    z: float | None = None
    fixed: set = field(default_factory=set)
    adjusted: set = field(default_factory=set)
    constrained: set = field(default_factory=set)
    line: int = 0


@dataclass
class GamaObservation:
    """One observation.  ``kind``: 'direction', 'distance', 'angle', 's-distance', 'z-angle', 'azimuth',
    'dh', 'vector', 'coordinates'.  ``value``: m, or rad for angles; a (3,) array for vectors and a
    dict axis -> m for coordinates.  ``stdev`` in Gama units (mm, cc or arc seconds, see ``angle_unit``),
    None when the cluster's covariance or a default applies."""

    kind: str
    frm: str | None
    to: str | None
    value: object
    stdev: float | None = None
    bs: str | None = None
    fs: str | None = None
    from_dh: float = 0.0
    to_dh: float = 0.0
    dist_km: float | None = None
    angle_unit: str | None = None  # 'cc' (value in gon) or 'arcsec' (value in d-m-s)
    text_value: str = ""
    line: int = 0

    @property
    def n_rows(self) -> int:
        if self.kind == "vector":
            return 3
        if self.kind == "coordinates":
            return len(self.value)
        return 1


@dataclass
class GamaCluster:
    """Observations sharing a covariance matrix: ``kind`` 'obs', 'height-differences', 'vectors' or
    'coordinates'; ``cov`` (n, n) in Gama units over the observations' rows, or None."""

    kind: str
    observations: list[GamaObservation]
    frm: str | None = None
    orientation: float | None = None  # approximate orientation (rad), Gama's 'orientation' attribute
    cov: np.ndarray | None = None
    line: int = 0


@dataclass
class GamaDefaults:
    distance: tuple[float, float, float] | None = None  # a [mm], b [mm/km^c], c
    direction: float | None = None
    angle: float | None = None
    zenith: float | None = None
    azimuth: float | None = None

    def distance_stdev_mm(self, dist_m: float) -> float | None:
        if self.distance is None:
            return None
        a, b, c = self.distance
        return a + b * float(km_from_m(dist_m)) ** c


@dataclass
class GamaNetwork:
    """A gama-local network as read from a ``.gkf`` file (Gama units and axes)."""

    path: str
    description: str
    axes_xy: str
    angles: str
    sigma_apr: float
    conf_pr: float
    sigma_act: str
    points: dict[str, GamaPoint]
    clusters: list[GamaCluster]
    defaults: GamaDefaults
    parameters: dict

    @property
    def observations(self) -> list[GamaObservation]:
        return [o for c in self.clusters for o in c.observations]

    @property
    def free(self) -> bool:
        """True when some coordinates are constrained (the datum is then given by inner constraints)."""
        return any(p.constrained for p in self.points.values())

    def kinds(self) -> set[str]:
        return {o.kind for o in self.observations}


AXES = ("ne", "sw", "es", "wn", "en", "nw", "se", "ws")
_DMS = re.compile(r"^\s*([+-])?(\d+)-(\d+)-(\d+(?:\.\d*)?)\s*$")


class _Reader:
    def __init__(self, path: Path):
        self.path = path

    def error(self, msg, node=None, field_=None):
        return FileFormatError(msg, path=str(self.path), line=node.line if node else None, field=field_)

    def number(self, node, name, required=True, default=None):
        raw = node.attrib.get(name)
        if raw is None or raw.strip() == "":
            if required:
                raise self.error(f"<{node.tag}> needs the attribute {name!r}", node, name)
            return default
        try:
            v = float(raw)
        except ValueError:
            raise self.error(f"<{node.tag}> {name}={raw!r} is not a number", node, name) from None
        if not math.isfinite(v):
            raise self.error(f"<{node.tag}> {name}={raw!r} is not finite", node, name)
        return v

    def angle(self, node, name="val"):
        """An angle attribute: gons, or degrees as 'd-m-s'.  Returns (rad, unit of its stdev)."""
        raw = node.attrib.get(name)
        if raw is None:
            raise self.error(f"<{node.tag}> needs the attribute {name!r}", node, name)
        m = _DMS.match(raw)
        if m:
            sign = -1.0 if m.group(1) == "-" else 1.0
            d, mi, s = float(m.group(2)), float(m.group(3)), float(m.group(4))
            # 60 itself is a rounded 59.99...; gama-local reads any value, beyond 60 is a typing error
            if mi > 60 or s > 60:
                raise self.error(f"minutes and seconds must not exceed 60 in {raw!r}", node, name)
            return sign * float(rad_from_dms(d, mi, s)), "arcsec"
        return float(rad_from_gon(self.number(node, name))), "cc"

    def ident(self, node, name, required=True, default=None):
        v = node.attrib.get(name)
        if v is None or v.strip() == "":
            if required and default is None:
                raise self.error(f"<{node.tag}> needs the attribute {name!r}", node, name)
            return default
        return v.strip()

    # ---------------------------------------------------------------------------------------------
    def read(self) -> GamaNetwork:
        root = _parse_xml(self.path)
        if root.tag != "gama-local":
            raise self.error(f"expected a <gama-local> document, got <{root.tag}>", root)
        nets = [c for c in root.children if c.tag == "network"]
        if len(nets) != 1:
            raise self.error(f"expected one <network> element, found {len(nets)}", root)
        net = nets[0]
        axes = net.attrib.get("axes-xy", "ne").strip()
        if axes not in AXES:
            raise self.error(f"axes-xy={axes!r}; expected one of {AXES}", net, "axes-xy")
        angles = net.attrib.get("angles", "left-handed").strip()
        if angles not in ("left-handed", "right-handed"):
            raise self.error(f"angles={angles!r}; expected 'left-handed' or 'right-handed'", net, "angles")
        description = "".join(c.text for c in net.children if c.tag == "description").strip()
        params = {}
        for c in net.children:
            if c.tag == "parameters":
                params.update({k: v.strip() for k, v in c.attrib.items()})
        try:
            sigma_apr = float(params.get("sigma-apr", 10.0))
            conf_pr = float(params.get("conf-pr", 0.95))
        except ValueError:
            raise self.error("sigma-apr and conf-pr must be numbers", net, "parameters") from None
        if not sigma_apr > 0 or not 0 < conf_pr < 1:
            raise self.error(f"sigma-apr={sigma_apr:g} must be positive and conf-pr={conf_pr:g} between 0 and 1",
                             net, "parameters")
        sigma_act = params.get("sigma-act", "aposteriori")
        if sigma_act not in ("apriori", "aposteriori"):
            raise self.error(f"sigma-act={sigma_act!r}; expected 'apriori' or 'aposteriori'", net, "sigma-act")
        pos = [c for c in net.children if c.tag == "points-observations"]
        if len(pos) != 1:
            raise self.error(f"expected one <points-observations> element, found {len(pos)}", net)
        po = pos[0]
        defaults = self.defaults(po)
        points: dict[str, GamaPoint] = {}
        clusters: list[GamaCluster] = []
        declared: dict[str, int] = {}  # <point> elements: id -> line
        for c in po.children:
            if c.tag == "point":
                self.point(c, points, declared)
            elif c.tag == "obs":
                clusters.append(self.obs_cluster(c, defaults, sigma_apr))
            elif c.tag == "height-differences":
                clusters.append(self.simple_cluster(c, "height-differences", "dh", sigma_apr))
            elif c.tag == "vectors":
                clusters.append(self.simple_cluster(c, "vectors", "vec", sigma_apr))
            elif c.tag == "coordinates":
                clusters.append(self.simple_cluster(c, "coordinates", "point", sigma_apr, points))
            else:
                raise self.error(f"unsupported element <{c.tag}> in <points-observations>", c)
        for cl in clusters:
            for o in cl.observations:
                for pid in (o.frm, o.to, o.bs, o.fs):
                    if pid is not None and pid not in points:
                        points[pid] = GamaPoint(pid, line=o.line)
        return GamaNetwork(str(self.path), description, axes, angles, sigma_apr, conf_pr, sigma_act, points,
                           clusters, defaults, params)

    def defaults(self, po) -> GamaDefaults:
        d = GamaDefaults()
        raw = po.attrib.get("distance-stdev")
        if raw:
            try:
                parts = [float(x) for x in raw.split()]
            except ValueError:
                raise self.error(f"distance-stdev={raw!r}: expected 'a [b [c]]'", po, "distance-stdev") from None
            if not 1 <= len(parts) <= 3:
                raise self.error(f"distance-stdev={raw!r}: expected 'a [b [c]]'", po, "distance-stdev")
            parts += [0.0, 1.0][len(parts) - 1:]
            d.distance = tuple(parts[:3])
        for attr, name in (("direction-stdev", "direction"), ("angle-stdev", "angle"),
                           ("zenith-angle-stdev", "zenith"), ("azimuth-stdev", "azimuth")):
            v = self.number(po, attr, required=False)
            setattr(d, name, v)
        return d

    def point(self, node, points, declared=None):
        pid = self.ident(node, "id")
        if declared is not None:
            # a repeated id is most often a copy-paste slip (new coordinates under the wrong id), and
            # letting the later coordinates win moves the whole network without a word
            if pid in declared:
                raise self.error(f"point {pid!r} is declared twice (first on line {declared[pid]}); give each "
                                 "point one <point> element", node, "id")
            declared[pid] = node.line
        p = points.get(pid) or GamaPoint(pid, line=node.line)
        given = {ax: self.number(node, ax, required=False) for ax in "xyz"}
        if (given["x"] is None) != (given["y"] is None):
            raise self.error(f"point {pid!r} gives only one of x and y", node, "y" if given["x"] is not None else "x")
        for ax, v in given.items():
            if v is not None:
                setattr(p, ax, v)
        for attr in ("fix", "adj"):
            raw = node.attrib.get(attr)
            if raw is None:
                continue
            raw = raw.strip()
            if raw.lower() not in ("", "xy", "z", "xyz"):
                raise self.error(f"{attr}={raw!r}; expected 'xy', 'z', 'xyz' (capitals: constrained)", node, attr)
            groups = []
            if raw[:2].lower() == "xy":
                groups.append(("xy", raw[:2]))
            if raw[-1:].lower() == "z":
                groups.append(("z", raw[-1:]))
            for g, text in groups:
                if attr == "fix":
                    p.fixed.add(g)
                else:
                    p.adjusted.add(g)
                    if text.isupper():
                        p.constrained.add(g)
        p.line = node.line
        points[pid] = p

    def covariance(self, node, n_rows) -> np.ndarray | None:
        covs = [c for c in node.children if c.tag == "cov-mat"]
        if not covs:
            return None
        if len(covs) > 1:
            raise self.error("more than one <cov-mat> in a cluster", covs[1])
        c = covs[0]
        dim = int(self.number(c, "dim"))
        band = int(self.number(c, "band"))
        if dim != n_rows:
            raise self.error(f"cov-mat dim={dim} but the cluster has {n_rows} observation rows", c, "dim")
        if band < 0 or band >= max(dim, 1):
            band = dim - 1
        try:
            vals = [float(t) for t in c.text.split()]
        except ValueError:
            raise self.error("cov-mat holds something that is not a number", c) from None
        need = sum(min(band, dim - 1 - i) + 1 for i in range(dim))
        if len(vals) != need:
            raise self.error(f"cov-mat dim={dim} band={band} needs {need} numbers, got {len(vals)}", c)
        C = np.zeros((dim, dim))
        k = 0
        for i in range(dim):
            for j in range(i, min(i + band, dim - 1) + 1):
                C[i, j] = C[j, i] = vals[k]
                k += 1
        try:
            np.linalg.cholesky(C)
        except np.linalg.LinAlgError:
            raise self.error(f"cov-mat dim={dim} band={band} is not positive definite", c) from None
        return C

    def check(self, o: GamaObservation, node) -> GamaObservation:
        """Refuse what no adjustment can use: sights from a point to itself, lengths that are not positive."""
        ends = [o.frm, o.bs, o.fs] if o.kind == "angle" else [o.frm, o.to]
        if len(set(ends)) < len(ends):
            raise self.error(f"<{node.tag}> from {o.frm!r} names the same point twice ({', '.join(map(repr, ends))})",
                             node)
        if o.kind in ("distance", "s-distance") and not o.value > 0:
            raise self.error(f"<{node.tag}> val={o.text_value!r} must be a positive length", node, "val")
        return o

    def _stdev(self, node):
        return self.number(node, "stdev", required=False)

    def _misspelt_attributes(self, node) -> None:
        """Refuse an attribute that is not gama-local's but close to one of its names (``stdv`` for ``stdev``):
        read as unknown, it would be silently ignored.  Attributes far from every known name are left alone."""
        for name in node.attrib:
            if name in _OBS_ATTRIBUTES:
                continue
            close = difflib.get_close_matches(name, _OBS_ATTRIBUTES, n=1, cutoff=0.75)
            if close:
                raise self.error(f"unknown attribute {name!r} of <{node.tag}>; did you mean {close[0]!r}?", node, name)

    def obs_cluster(self, node, defaults: GamaDefaults, sigma_apr: float) -> GamaCluster:
        frm = self.ident(node, "from", required=False)
        ori = self.number(node, "orientation", required=False)
        orientation = float(rad_from_gon(ori)) if ori is not None else None
        from_dh = self.number(node, "from_dh", False, 0.0)  # the instrument height of the whole set
        obs = []
        for c in node.children:
            if c.tag == "cov-mat":
                continue
            self._misspelt_attributes(c)
            f = self.ident(c, "from", required=False, default=frm)
            if c.tag == "angle":
                if f is None:
                    raise self.error("<angle> needs a stand point ('from' here or on <obs>)", c, "from")
                val, unit = self.angle(c)
                o = GamaObservation("angle", f, None, val, self._stdev(c), bs=self.ident(c, "bs"),
                                    fs=self.ident(c, "fs"), angle_unit=unit, text_value=c.attrib["val"],
                                    line=c.line)
                if o.stdev is None and defaults.angle is not None:
                    o.stdev = defaults.angle
            elif c.tag in ("direction", "distance", "s-distance", "z-angle", "azimuth", "dh"):
                if f is None:
                    raise self.error(f"<{c.tag}> needs a stand point ('from' here or on <obs>)", c, "from")
                to = self.ident(c, "to")
                kind = c.tag
                unit = None
                if kind in ("direction", "z-angle", "azimuth"):
                    val, unit = self.angle(c)
                else:
                    val = self.number(c, "val")
                o = GamaObservation(kind, f, to, val, self._stdev(c), angle_unit=unit,
                                    from_dh=self.number(c, "from_dh", False, from_dh),
                                    to_dh=self.number(c, "to_dh", False, 0.0), text_value=c.attrib["val"],
                                    line=c.line)
                if kind == "direction" and frm is not None and f != frm:
                    raise self.error(f"a direction from {f!r} in a set observed from {frm!r}", c, "from")
                if o.stdev is None:
                    if kind in ("distance", "s-distance"):
                        o.stdev = defaults.distance_stdev_mm(val)
                    elif kind == "dh":
                        dist = self.number(c, "dist", False)
                        o.dist_km = dist
                        o.stdev = sigma_apr * math.sqrt(dist) if dist is not None else None
                    else:
                        o.stdev = {"direction": defaults.direction, "z-angle": defaults.zenith,
                                   "azimuth": defaults.azimuth}[kind]
            else:
                raise self.error(f"unsupported observation <{c.tag}> in <obs>{suggestion(c.tag, _OBS_TAGS)}", c)
            obs.append(self.check(o, c))
        dirs = [o for o in obs if o.kind == "direction"]
        if dirs and frm is None:
            # Gama needs one stand point per direction set; take it from the directions themselves.
            stands = {o.frm for o in dirs}
            if len(stands) != 1:
                raise self.error(f"directions of one set from several stand points {sorted(stands)}", node)
            frm = stands.pop()
        cl = GamaCluster("obs", obs, frm, orientation, line=node.line)
        cl.cov = self.covariance(node, sum(o.n_rows for o in obs))
        self._check_stdevs(cl)
        return cl

    def simple_cluster(self, node, kind, child_tag, sigma_apr, points=None) -> GamaCluster:
        obs = []
        for c in node.children:
            if c.tag == "cov-mat":
                continue
            if c.tag != child_tag:
                raise self.error(f"unsupported element <{c.tag}> in <{kind}>", c)
            if kind == "height-differences":
                dist = self.number(c, "dist", False)
                stdev = self._stdev(c)
                if stdev is None and dist is not None:
                    stdev = sigma_apr * math.sqrt(dist)
                obs.append(self.check(GamaObservation("dh", self.ident(c, "from"), self.ident(c, "to"),
                                                      self.number(c, "val"), stdev, dist_km=dist,
                                                      text_value=c.attrib.get("val", ""), line=c.line), c))
            elif kind == "vectors":
                d = np.array([self.number(c, "dx"), self.number(c, "dy"), self.number(c, "dz")])
                obs.append(self.check(GamaObservation("vector", self.ident(c, "from"), self.ident(c, "to"), d, None,
                                                      from_dh=self.number(c, "from_dh", False, 0.0),
                                                      to_dh=self.number(c, "to_dh", False, 0.0), line=c.line), c))
            else:
                vals = {ax: self.number(c, ax, False) for ax in "xyz"}
                vals = {k: v for k, v in vals.items() if v is not None}
                if not vals:
                    raise self.error("an observed coordinate point needs x, y and/or z", c)
                if ("x" in vals) != ("y" in vals):
                    raise self.error("observed coordinates need both x and y (or neither)", c)
                # as in gama-local, a point here is also declared: its fix/adj flags count and its
                # observed coordinates are its approximate ones
                self.point(c, points)
                obs.append(GamaObservation("coordinates", self.ident(c, "id"), None, vals, None, line=c.line))
        if not obs:
            raise self.error(f"<{kind}> without observations", node)
        cl = GamaCluster(kind, obs, line=node.line)
        cl.cov = self.covariance(node, sum(o.n_rows for o in obs))
        self._check_stdevs(cl)
        return cl

    def _check_stdevs(self, cl: GamaCluster):
        if cl.cov is not None:
            return
        for o in cl.observations:
            if o.kind in ("vector", "coordinates"):
                raise FileFormatError(f"<{cl.kind}> needs a <cov-mat>", path=str(self.path), line=cl.line)
            if o.stdev is None or not o.stdev > 0:
                raise FileFormatError(f"{o.kind} {o.frm}->{o.to or o.fs} has no (positive) standard deviation "
                                      f"and the file defines no default", path=str(self.path), line=o.line,
                                      field="stdev")


def read_gkf(path) -> GamaNetwork:
    """Read a gama-local XML input file (a path, or the name of a shipped network: :func:`network_path`).
    Raises :class:`FileFormatError` with file, line and field."""
    return _Reader(network_path(path)).read()


def network_directory() -> Path:
    """The networks shipped with theograph (``theograph/data/gama``; made by :mod:`theograph.simulate.gama`)."""
    import importlib.resources

    return Path(str(importlib.resources.files("theograph") / "data" / "gama"))


def shipped_networks() -> list[str]:
    """Names of the shipped networks (``theograph gama NAME``)."""
    return sorted(p.stem for p in network_directory().glob("*.gkf"))


def network_path(name_or_path) -> Path:
    """A network file: a path, else the shipped network of that name (``demo``) when no file of that name
    exists; a name that is neither gets the shipped names in its message (InputError)."""
    from theograph.errors import InputError

    p = Path(name_or_path)
    if p.exists() or p.is_symlink() or p.suffix or len(p.parts) > 1:
        return p
    shipped = network_directory() / f"{p.name}.gkf"
    if shipped.is_file():
        return shipped
    names = shipped_networks()
    raise InputError(f"no file {str(name_or_path)!r} and no shipped network of that name"
                     f"{suggestion(str(name_or_path), names)} (shipped: {', '.join(names)})")


def _dropped_axes(p: GamaPoint) -> set:
    """The coordinates ('xy', 'z') of ``p`` that count as approximate values: adjusted, neither fixed nor
    constrained (fixed and constrained coordinates are the datum)."""
    return p.adjusted - p.fixed - p.constrained


def _given(p: GamaPoint, axes: str) -> bool:
    return (p.x is not None or p.y is not None) if axes == "xy" else p.z is not None


@dataclass
class ApproximateValues:
    """What :func:`without_approximate` takes out of a network and what it keeps.  ``dropped``: (point id,
    'xy' | 'z') approximate coordinates the file gives for adjusted points; ``constrained``: (point id,
    'xy' | 'z') constrained coordinates the file gives, kept because they are a free network's datum;
    ``orientations``: the stand points of direction sets with an ``orientation`` attribute (dropped)."""

    dropped: list
    constrained: list
    orientations: list


def approximate_values(network: GamaNetwork) -> ApproximateValues:
    """The approximate values of ``network`` that :func:`without_approximate` drops and the constrained
    coordinates it keeps."""
    dropped, constrained = [], []
    for pid, p in network.points.items():
        for axes in ("xy", "z"):
            if not _given(p, axes) or axes not in p.adjusted or axes in p.fixed:
                continue
            (dropped if axes in _dropped_axes(p) else constrained).append((pid, axes))
    return ApproximateValues(dropped, constrained, [cl.frm for cl in network.clusters if cl.orientation is not None])


def without_approximate(network: GamaNetwork) -> GamaNetwork:
    """A copy of ``network`` without its approximate values: the coordinates of adjusted points (x and y
    of 'xy', z of 'z') and the sets' ``orientation`` attributes.  Fixed and constrained coordinates stay:
    they are the datum (:func:`approximate_values` says what goes and what stays)."""
    out = copy.deepcopy(network)
    for p in out.points.values():
        free = _dropped_axes(p)
        if "xy" in free:
            p.x = p.y = None
        if "z" in free:
            p.z = None
    for cl in out.clusters:
        cl.orientation = None
    return out


def stdev_to_internal(o: GamaObservation) -> float:
    """An observation's standard deviation (Gama units) in internal units (m or rad)."""
    if o.kind in ("direction", "angle", "z-angle", "azimuth"):
        return float(rad_from_arcsec(o.stdev) if o.angle_unit == "arcsec" else rad_from_cc(o.stdev))
    return float(m_from_mm(o.stdev))


def row_scales(o: GamaObservation) -> np.ndarray:
    """Factors (rows,) from Gama's units of this observation's rows (mm, cc, arc seconds) to m / rad."""
    if o.kind in ("direction", "angle", "z-angle", "azimuth"):
        return np.array([float(rad_from_arcsec(1.0) if o.angle_unit == "arcsec" else rad_from_cc(1.0))])
    return np.full(o.n_rows, 1e-3)
