"""A GNU Gama network as a theograph :class:`~theograph.graph.Problem`, adjusted, and reported in Gama's terms.

Mapping (see :mod:`theograph.gama.axes`): Gama coordinates -> world by the signed permutation of
``axes-xy``; bearings -> world azimuths, angles -> world angles by the angle sense; standard deviations mm/cc
(arc seconds for d-m-s angles) -> m/rad; observation covariance matrices likewise, row by row.

- every Gama point is a point variable whose adjusted coordinates are estimated (x and y together, z
  separately); fixed and absent coordinates are constants (2-D points sit at z = 0);
- every direction set gets a vector variable ``ori:<stand point>:<k>`` with label ``....orientation`` (its
  zero's world azimuth);
- observations without a cluster covariance (or whose cluster covariance is block-diagonal per observation)
  are merged per kind into one batched family (``directions``, ``distances``, ...); a cluster with
  correlations between observations becomes one :class:`~theograph.factors.geodetic.CorrelatedCluster`;
- datum: the fixed coordinates; if a datum defect remains and the file marks constrained coordinates
  (capital letters), :class:`theograph.datum.InnerConstraints` on them (Gama's free network).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from theograph.datum import InnerConstraints, datum_defect, with_inner_constraints
from theograph.errors import FileFormatError, InputError, ObservabilityError
from theograph.factors import geodetic as G
from theograph.gama.axes import GamaAxes
from theograph.gama.gkf import (
    ApproximateValues,
    GamaNetwork,
    GamaObservation,
    approximate_values,
    read_gkf,
    row_scales,
    stdev_to_internal,
    without_approximate,
)
from theograph.gama.text import datum_text
from theograph.geodesy.approximate import WorldObservation, locate
from theograph.graph import Problem
from theograph.solver import SolverSettings, solve
from theograph.units import cc_from_rad, gon_from_rad, mm_from_m

ANGULAR = ("direction", "angle", "z-angle", "azimuth")
FAMILY_NAMES = {"direction": "directions", "angle": "angles", "azimuth": "azimuths",
                "distance": "horizontal distances", "s-distance": "slope distances", "z-angle": "zenith angles",
                "dh": "height differences", "vector": "vectors", "coordinates": "coordinates"}


@dataclass
class ObservationRows:
    """Where one Gama observation's residual rows are: family, row indices into its flattened residuals,
    and the matrix ``to_gama`` (rows_gama, rows) turning raw world residuals into Gama units (mm, cc)."""

    obs: GamaObservation
    family: object
    rows: np.ndarray
    to_gama: np.ndarray
    components: tuple = (None,)


@dataclass
class GamaProblem:
    network: GamaNetwork
    axes: GamaAxes
    problem: Problem
    orientation_sets: list = field(default_factory=list)  # (cluster index, stand point, vector name)
    rows: list = field(default_factory=list)
    datum: InnerConstraints | None = None
    datum_text: str = ""
    starting_values: dict = field(default_factory=dict)  # id -> how its computed starting values were found
    covariance_as_gama: bool = False  # vector/coordinate covariances read as gama-local reads them
    ignored: ApproximateValues | None = None  # what ignore_approximate left out (None without it)


def _world_value(o: GamaObservation, axes: GamaAxes):
    s = axes.sense
    if o.kind in ("direction", "angle"):
        return s * o.value
    if o.kind == "azimuth":
        return float(axes.world_azimuth(o.value))
    if o.kind == "vector":
        return axes.T @ np.asarray(o.value)
    return o.value


def _to_gama(o: GamaObservation, axes: GamaAxes, comps=None) -> np.ndarray:
    """Matrix taking the raw world residual rows of ``o`` to Gama residuals in mm / cc."""
    if o.kind in ("direction", "angle", "azimuth"):
        return np.array([[axes.sense * float(cc_from_rad(1.0))]])
    if o.kind == "z-angle":
        return np.array([[float(cc_from_rad(1.0))]])
    if o.kind == "vector":
        return mm_from_m(axes.T.T)
    if o.kind == "coordinates":
        gcomps = list(o.value)
        M = np.zeros((len(gcomps), len(comps)))
        for i, ga in enumerate(gcomps):
            wi, sign = axes.world_index(ga)
            M[i, comps.index("xyz"[wi])] = sign * mm_from_m(1.0)
        return M
    return np.array([[1e3]])


def _coordinate_world(o: GamaObservation, axes: GamaAxes):
    """World components, values (k,) m and the matrix world_rows = B @ gama_rows for observed coordinates."""
    gcomps = list(o.value)
    world = sorted({"xyz"[axes.world_index(ga)[0]] for ga in gcomps})
    B = np.zeros((len(world), len(gcomps)))
    for j, ga in enumerate(gcomps):
        wi, sign = axes.world_index(ga)
        B[world.index("xyz"[wi]), j] = sign
    vals = B @ np.array([o.value[ga] for ga in gcomps])
    return tuple(world), vals, B


def _row_transform(o: GamaObservation, axes: GamaAxes) -> np.ndarray:
    """world_rows = B @ gama_rows (signs and permutation, unit-free) for one observation."""
    if o.kind in ("direction", "angle", "azimuth"):
        return np.array([[axes.sense]])
    if o.kind == "vector":
        return axes.T
    if o.kind == "coordinates":
        return _coordinate_world(o, axes)[2]
    return np.eye(1)


def _gama_reflection(o: GamaObservation, axes: GamaAxes) -> np.ndarray:
    """(rows,) signs gama-local 2.18 gives the covariance rows of ``o``: -1 for the y rows of vectors and
    observed coordinates of a right-handed ``axes-xy`` (it reflects y internally for right-handed axes but
    keeps the file's covariance matrix, see docs/network.md), +1 otherwise."""
    if not axes.right_handed or o.kind not in ("vector", "coordinates"):
        return np.ones(o.n_rows)
    return np.array([-1.0 if ga == "y" else 1.0 for ga in ("xyz" if o.kind == "vector" else o.value)])


def _covariance_transform(o: GamaObservation, axes: GamaAxes, as_gama: bool) -> np.ndarray:
    """world_cov_rows = B @ gama_cov_rows; with ``as_gama`` y reflected first as gama-local does
    (:func:`_gama_reflection`)."""
    B = _row_transform(o, axes)
    return B * _gama_reflection(o, axes)[None, :] if as_gama else B


def covariance_convention_matters(network: GamaNetwork) -> bool:
    """Whether reading the covariances as gama-local does (``covariance_as_gama``) changes any of them: a
    right-handed ``axes-xy`` with vector or coordinate covariances that correlate a y row with another."""
    axes = GamaAxes(network.axes_xy, network.angles)
    for cl in network.clusters:
        if cl.cov is None:
            continue
        d = np.concatenate([_gama_reflection(o, axes) for o in cl.observations])
        if np.any(cl.cov * d[:, None] * d[None, :] != cl.cov):
            return True
    return False


def _is_block_diagonal(C: np.ndarray, sizes: list[int]) -> bool:
    mask = np.ones_like(C, bool)
    i = 0
    for s in sizes:
        mask[i:i + s, i:i + s] = False
        i += s
    return not np.any(C[mask] != 0.0)


def build_problem(network: GamaNetwork, approximate_xyz: dict | None = None,
                  covariance_as_gama: bool = False, ignore_approximate: bool = False) -> GamaProblem:
    """The network as a Problem (not yet solved).  ``approximate_xyz``: id -> Gama (x, y, z) replacing the
    file's coordinates of adjusted points as starting values (e.g. Gama's own approximations).
    ``covariance_as_gama``: read vector/coordinate covariance matrices of right-handed axes the way
    gama-local does (y reflected, see :func:`_covariance_transform`) instead of rigorously.
    ``ignore_approximate``: compute the starting values of every adjusted coordinate from the observations
    (:func:`theograph.geodesy.approximate.locate`), as if the file gave none, and the orientations of the
    direction sets too; constrained coordinates (capitals) are kept, they define a free network's datum.
    Raises FileFormatError (file and line of the first such point) naming the points that cannot be
    located and what they are missing."""
    ignored = None
    if ignore_approximate:
        ignored = approximate_values(network)
        network = without_approximate(network)
    axes = GamaAxes(network.axes_xy, network.angles)
    T = axes.T
    used = set()
    for o in network.observations:
        used.update(p for p in (o.frm, o.to, o.bs, o.fs) if p is not None)
    # ---- world-frame observations for approximations
    wobs = []
    for ci, cl in enumerate(network.clusters):
        for o in cl.observations:
            val = _world_value(o, axes)
            if o.kind == "coordinates":
                continue
            wobs.append(WorldObservation(o.kind, o.frm, o.to, val, o.bs, o.fs, ci if o.kind == "direction" else None,
                                         o.from_dh, o.to_dh))
    xy, z = {}, {}
    need_xy, need_z = set(), set()
    for pid, p in network.points.items():
        gx, gy, gz = p.x, p.y, p.z
        if approximate_xyz and pid in approximate_xyz:
            ax_ = approximate_xyz[pid]
            gx = ax_[0] if ax_[0] is not None and "xy" in p.adjusted else gx
            gy = ax_[1] if ax_[1] is not None and "xy" in p.adjusted else gy
            gz = ax_[2] if ax_[2] is not None and "z" in p.adjusted else gz
        if gx is not None and gy is not None:
            w = T[:2, :2] @ np.array([gx, gy])
            xy[pid] = w
        if gz is not None:
            z[pid] = gz
        if "xy" in p.adjusted or "xy" in p.fixed:
            need_xy.add(pid)
        if "z" in p.adjusted or "z" in p.fixed:
            need_z.add(pid)
    observed = set()
    for cl in network.clusters:
        for o in cl.observations:
            if o.kind == "coordinates":
                comps, vals, _ = _coordinate_world(o, axes)
                if "x" in comps and o.frm not in xy:
                    xy[o.frm] = vals[:2]
                    observed.add(o.frm)
                if "z" in comps and o.frm not in z:
                    z[o.frm] = vals[-1]
                    observed.add(o.frm)
    found = locate(xy, z, wobs, want_xy=need_xy, want_z=need_z)
    if found.unresolved:
        first = min(found.unresolved, key=lambda n: network.points[n].line if n in network.points else 0)
        raise FileFormatError(found.message(), path=network.path,
                              line=network.points[first].line if first in network.points else None)
    # a point neither fixed nor adjusted is a constant: it keeps the coordinates the file gives it, if any
    declared = need_xy | need_z
    xy = {k: v for k, v in found.xy.items() if k in declared or k in xy}
    z = {k: v for k, v in found.z.items() if k in declared or k in z}
    orient0 = found.orientation
    prob = Problem()
    for pid in sorted(network.points, key=lambda k: list(network.points).index(k)):
        p = network.points[pid]
        if pid not in used and not (p.adjusted or p.fixed):
            continue
        plan = [o for o in network.observations if pid in (o.frm, o.to, o.bs, o.fs) and o.kind in
                ("direction", "angle", "distance", "azimuth", "s-distance", "z-angle", "vector")]
        if pid not in xy and plan:
            raise FileFormatError(f"point {pid!r} is observed here but has no x, y and is neither fixed nor "
                                  f"adjusted in x, y: declare it (<point id=\"{pid}\" adj=\"xy\"/>) or give its "
                                  f"coordinates", path=network.path, line=plan[0].line)
        w = np.zeros(3)
        if pid in xy:
            w[:2] = xy[pid]
        w[2] = z.get(pid, 0.0)
        prob.add_point(pid, w, mask=[("xy" in p.adjusted), ("xy" in p.adjusted), ("z" in p.adjusted)])
    gp = GamaProblem(network, axes, prob, covariance_as_gama=covariance_as_gama, ignored=ignored)
    for pid in network.points:
        parts = (["its observed coordinates"] if pid in observed else []) + (
            [found.how[pid]] if pid in found.how else []) + (
            [f"height: {found.how[pid + '.z']}"] if pid + ".z" in found.how else [])
        if parts:
            gp.starting_values[pid] = "; ".join(parts)
    # ---- orientation unknowns
    set_names = {}
    counts: dict[str, int] = {}
    for ci, cl in enumerate(network.clusters):
        if any(o.kind == "direction" for o in cl.observations):
            k = counts.get(cl.frm, 0)
            counts[cl.frm] = k + 1
            name = f"ori:{cl.frm}:{k}"
            w0 = orient0.get(ci)
            if cl.orientation is not None:
                w0 = float(axes.world_from_orientation(cl.orientation))
            if w0 is None:
                raise InputError(f"{network.path}: the direction set at {cl.frm!r} (line {cl.line}) cannot be "
                                 f"oriented: no target has approximate coordinates")
            prob.add_vector(name, [w0], labels=[f"{name}.orientation"], units=["rad"])
            set_names[ci] = name
            gp.orientation_sets.append((ci, cl.frm, name))
    # ---- families
    merged: dict = {}  # key -> list of (obs, cluster index, world value, world cov (m, m))
    clusters_full = []
    for ci, cl in enumerate(network.clusters):
        sizes = [o.n_rows for o in cl.observations]
        if cl.cov is not None:
            scale = np.concatenate([row_scales(o) for o in cl.observations])
            C = cl.cov * scale[:, None] * scale[None, :]
            B = np.zeros((sum(sizes), sum(sizes)))
            i = 0
            for o, s in zip(cl.observations, sizes):
                B[i:i + s, i:i + s] = _covariance_transform(o, axes, covariance_as_gama)
                i += s
            C = B @ C @ B.T
            if not _is_block_diagonal(cl.cov, sizes):
                clusters_full.append((ci, cl, C))
                continue
            covs = []
            i = 0
            for s in sizes:
                covs.append(C[i:i + s, i:i + s])
                i += s
        else:
            covs = [np.array([[stdev_to_internal(o) ** 2]]) for o in cl.observations]
        for o, c in zip(cl.observations, covs):
            key = o.kind if o.kind != "coordinates" else ("coordinates", _coordinate_world(o, axes)[0])
            merged.setdefault(key, []).append((o, ci, c))
    for key, items in merged.items():
        fam = _make_family(key, items, axes, set_names, FAMILY_NAMES[key if isinstance(key, str) else key[0]])
        prob.add_family(fam)
        _record_rows(gp, fam, [it[0] for it in items], axes)
    for ci, cl, C in clusters_full:
        members, order = [], []
        by_kind: dict = {}
        for j, o in enumerate(cl.observations):
            key = o.kind if o.kind != "coordinates" else ("coordinates", _coordinate_world(o, axes)[0])
            by_kind.setdefault(key, []).append(j)
        starts = np.concatenate([[0], np.cumsum([o.n_rows for o in cl.observations])])
        for key, js in by_kind.items():
            items = [(cl.observations[j], ci, None) for j in js]
            members.append(_make_family(key, items, axes, set_names,
                                        f"{FAMILY_NAMES[key if isinstance(key, str) else key[0]]} (cluster {ci})"))
            for j in js:
                order.extend(range(starts[j], starts[j + 1]))
        order = np.array(order)
        fam = G.CorrelatedCluster(members, C[np.ix_(order, order)], name=f"cluster {ci} (line {cl.line})")
        prob.add_family(fam)
        row0 = 0
        for mem, (key, js) in zip(members, by_kind.items()):
            for i, j in enumerate(js):
                o = cl.observations[j]
                comps = mem.components
                s = o.n_rows
                gp.rows.append(ObservationRows(o, fam, np.arange(row0 + i * s, row0 + (i + 1) * s),
                                               _to_gama(o, axes, comps), comps))
            row0 += len(mem) * mem.dim
    # ---- datum
    defect = datum_defect(prob)
    constrained = []
    for pid, p in network.points.items():
        if pid in prob.by_name:
            if "xy" in p.constrained:
                constrained += [f"{pid}.x", f"{pid}.y"]
            if "z" in p.constrained:
                constrained.append(f"{pid}.z")
    if defect.size:
        if not constrained:
            raise ObservabilityError(
                f"{network.path}: the network has a datum defect ({', '.join(defect.names)}; {defect.size} "
                f"condition(s)) and no constrained coordinates: fix points or mark datum points with capital "
                f"letters (adj=\"XY\", \"Z\")")
        gp.datum = prob.add_family(InnerConstraints(prob, defect, constrained))
    gp.datum_text = datum_text(network, axes, prob.by_name, gp.datum)
    return gp


def _make_family(key, items, axes: GamaAxes, set_names: dict, name: str):
    kind = key if isinstance(key, str) else key[0]
    obs = [it[0] for it in items]
    cov = None if items[0][2] is None else np.stack([it[2] for it in items])
    # A member of a correlated cluster still needs some sigma for its own whitening; it is never used.
    sig = cov if cov is not None else 1.0
    labels = [observation_label(o) for o in obs]
    frm = [o.frm for o in obs]
    to = [o.to for o in obs]
    vals = [_world_value(o, axes) for o in obs]
    if kind == "direction":
        return G.Directions(frm, to, [set_names[it[1]] for it in items], vals, sig, name=name, labels=labels)
    if kind == "angle":
        return G.Angles(frm, [o.bs for o in obs], [o.fs for o in obs], vals, sig, name=name, labels=labels)
    if kind == "azimuth":
        return G.Azimuths(frm, to, vals, sig, name=name, labels=labels)
    if kind == "distance":
        return G.HorizontalDistances(frm, to, vals, sig, name=name, labels=labels)
    if kind == "s-distance":
        return G.SlopeDistances(frm, to, vals, sig, from_dh=[o.from_dh for o in obs],
                                to_dh=[o.to_dh for o in obs], name=name, labels=labels)
    if kind == "z-angle":
        return G.ZenithAngles(frm, to, vals, sig, from_dh=[o.from_dh for o in obs], to_dh=[o.to_dh for o in obs],
                              name=name, labels=labels)
    if kind == "dh":
        return G.HeightDifferences(frm, to, vals, sig, name=name, labels=labels)
    if kind == "vector":
        c = cov if cov is not None else np.broadcast_to(np.eye(3), (len(obs), 3, 3))
        return G.Vectors(frm, to, np.stack(vals), cov_m2=c, from_dh=[o.from_dh for o in obs],
                         to_dh=[o.to_dh for o in obs], name=name, labels=labels)
    comps = key[1]
    values = np.stack([_coordinate_world(o, axes)[1] for o in obs])
    c = cov if cov is not None else np.broadcast_to(np.eye(len(comps)), (len(obs), len(comps), len(comps)))
    return G.CoordinateObservations(frm, values, components=comps, cov_m2=c, name=name, labels=labels)


def observation_label(o: GamaObservation) -> str:
    """An observation's ends: '2->3'; 'stand: back->fore' for angles; the point for observed coordinates."""
    if o.kind == "angle":
        return f"{o.frm}: {o.bs}->{o.fs}"
    if o.kind == "coordinates":
        return f"{o.frm}"
    return f"{o.frm}->{o.to}"


def _record_rows(gp: GamaProblem, fam, obs, axes):
    m = fam.dim
    comps = getattr(fam, "components", (None,))
    for i, o in enumerate(obs):
        gp.rows.append(ObservationRows(o, fam, np.arange(i * m, (i + 1) * m), _to_gama(o, axes, comps), comps))


# ----- adjustment and report -----------------------------------------------------------------------
@dataclass
class GamaAdjustment:
    """A solved Gama network, reported in Gama's axes and units (m, mm, gon, cc)."""

    gp: GamaProblem
    result: object

    @property
    def network(self) -> GamaNetwork:
        return self.gp.network

    @property
    def dof(self) -> int:
        return self.result.dof

    @property
    def variance_factor(self) -> float:
        return self.result.variance_factor

    @property
    def sigma0(self) -> float:
        """A-posteriori standard deviation of unit weight in Gama's sense (sigma-apr units)."""
        vf = self.result.variance_factor
        return self.network.sigma_apr * math.sqrt(vf) if vf == vf else 0.0

    @property
    def used_scale(self) -> float:
        """Factor from a-priori to reported covariances (Gama's 'used' sigma squared over sigma-apr^2)."""
        if self.network.sigma_act == "apriori":
            return 1.0
        vf = self.result.variance_factor
        return vf if vf == vf else 0.0

    def coordinates(self) -> dict[str, dict[str, float]]:
        """Adjusted coordinates (Gama axes, m) of the adjusted points: id -> {axis: value}."""
        out = {}
        for pid, p in self.network.points.items():
            if pid not in self.gp.problem.by_name or not p.adjusted:
                continue
            g = self.gp.axes.from_world(self.gp.problem.value(pid))
            d = {}
            if "xy" in p.adjusted:
                d["x"], d["y"] = float(g[0]), float(g[1])
            if "z" in p.adjusted:
                d["z"] = float(g[2])
            out[pid] = d
        return out

    def covariance(self, labels) -> np.ndarray:
        """Covariance (mm^2, cc^2, mm cc) of Gama unknowns ``labels``: (id, 'x'|'y'|'z') or
        (id, 'orientation', k), scaled like Gama's output (by the 'used' sigma)."""
        rows = []  # (variable name, world label, factor)
        for lab in labels:
            if lab[1] == "orientation":
                names = [n for _, frm, n in self.gp.orientation_sets if frm == lab[0]]
                nm = names[lab[2]]
                rows.append((nm, f"{nm}.orientation", self.gp.axes.sense * float(cc_from_rad(1.0))))
            else:
                wi, sign = self.gp.axes.world_index(lab[1])
                rows.append((lab[0], f"{lab[0]}.{'xyz'[wi]}", sign * float(mm_from_m(1.0))))
        names = list(dict.fromkeys(r[0] for r in rows))
        if len(names) == 1 and names[0] in self.result.marginals:  # the solve's own marginal, made already
            jl, C = self.result.covariance(names[0])
            jl = list(jl)
        else:
            jl, C = self.result.joint_covariance(names)
        idx = [jl.index(r[1]) for r in rows]
        f = np.array([r[2] for r in rows])
        return C[np.ix_(idx, idx)] * f[:, None] * f[None, :] * self.used_scale

    def sigma_mm(self, pid: str, axis: str) -> float:
        return float(np.sqrt(self.covariance([(pid, axis)])[0, 0]))

    def orientations(self) -> list[tuple[str, float]]:
        """(stand point, adjusted orientation shift in gon, Gama's bearing of the circle zero)."""
        return [(frm, float(gon_from_rad(self.gp.axes.orientation_from_world(self.gp.problem.value(n)[0]))))
                for _, frm, n in self.gp.orientation_sets]

    def residuals(self) -> list[tuple[GamaObservation, np.ndarray]]:
        """(observation, residual rows adjusted - observed in Gama units: mm for lengths, cc for angles)."""
        families = {id(r.family): r.family for r in self.gp.rows}
        raw = {k: f.evaluate(self.gp.problem, jacobians=False).raw.reshape(-1) for k, f in families.items()}
        return [(r.obs, r.to_gama @ raw[id(r.family)][r.rows]) for r in self.gp.rows]


def adjust(network, settings: SolverSettings | None = None, approximate_xyz: dict | None = None,
           covariance_as_gama: bool = False, ignore_approximate: bool = False) -> GamaAdjustment:
    """Read (if a path) and adjust a Gama network; returns a :class:`GamaAdjustment`.  The options are those
    of :func:`build_problem`.

    Default settings iterate to convergence (Gauss-Newton/LM to a relative cost change of 1e-14); GNU Gama
    stops once its linearisation test passes, so results may differ in the last digits.
    """
    if not isinstance(network, GamaNetwork):
        network = read_gkf(network)
    gp = build_problem(network, approximate_xyz, covariance_as_gama, ignore_approximate)
    settings = settings or SolverSettings(relative_tolerance=1e-14, absolute_tolerance=1e-20, max_iterations=50)
    res = solve(gp.problem, settings)
    res = with_inner_constraints(res)
    return GamaAdjustment(gp, res)
