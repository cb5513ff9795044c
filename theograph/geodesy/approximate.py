"""Approximate coordinates of points from geodetic observations (starting values of an adjustment), the
way GNU Gama and JAG3D compute them.

Used for GNU Gama networks that list points without coordinates and for project points that no line of
sight locates.  Works in the world frame (x east, y north, z up, m) with observations already in internal
units (rad, m).  Repeated until nothing more can be located:

- direction sets are oriented on located targets, or by an azimuth to one of their targets;
- heights from levelled height differences, zenith angles with a slope or horizontal distance, vectors;
- plan positions from every pair of loci through located points: rays (an oriented direction or an
  azimuth from a located point, or a direction of the point's own oriented set back from a located
  target; an angle at a located point with a located other side), circles (horizontal distances, also
  from slope distances with a zenith angle or with known heights) and inscribed-angle arcs (an angle, or
  two directions of the point's own unoriented set, between two located points): polar points, forward
  intersections, arc sections (trilateration), free stations and resections.  The candidates are refined
  on all of the point's loci and the best kept where the others fit clearly worse; where two positions
  fit equally (two distances only, a ray crossing a circle twice) the point waits;
- 3-D points from slope distances alone to three or more located points (sphere intersection);
- vectors carry positions along GNSS baselines;
- when no point can be located directly: every position a waiting point could take is tried in turn, and
  an inserted traverse or a chain of points hanging between located ones is computed in a local frame
  seeded on one of its distances and fitted onto its located points by a similarity transformation.

Of the complete solutions the one whose observations fit best is taken; where two different ones fit
equally well (a network mirrored about the line through its only two fixed points), the points in which
they differ are reported as unresolved instead of guessing.  :func:`locate` returns an
:class:`Approximation` that says how each point was found and, for each point it could not locate, what
it is missing.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError
from theograph.geodesy import loci

_MAX_DEPTH = 6  # nested guesses (branches or local frames) along one path
_MAX_LEAVES = 64  # complete attempts compared
_MAX_ARC_TARGETS = 6  # targets of one unoriented set turned into inscribed-angle arcs
_MAX_LOCI = 12  # loci of each kind used for one point
_PAIRED = 4  # loci of each kind whose pairwise crossings are the candidate positions
MIRROR = ("two positions, mirror images of each other, fit all observations equally well (the observations "
          "do not decide between them)")


@dataclass
class WorldObservation:
    """An observation in the world frame: angles in rad (world sense), distances m, vectors (3,) m."""

    kind: str
    frm: str | None
    to: str | None
    value: object
    bs: str | None = None
    fs: str | None = None
    set_id: object = None  # direction set (any hashable id)
    from_dh: float = 0.0
    to_dh: float = 0.0


@dataclass
class Approximation:
    """What :func:`locate` found: ``xy`` (id -> (2,) m) and ``z`` (id -> m) including the given points,
    ``orientation`` (set id -> rad, world azimuth of each oriented set's zero), ``how`` (id -> words, how
    each computed point was found), ``unresolved`` (id -> words, what each wanted point it could not
    locate is missing)."""

    xy: dict
    z: dict
    orientation: dict
    how: dict = field(default_factory=dict)
    unresolved: dict = field(default_factory=dict)

    def message(self, limit: int = 8) -> str:
        """One sentence naming the unresolved points and why (at most ``limit`` reasons in full)."""
        by_reason: dict = {}
        for p, why in self.unresolved.items():
            by_reason.setdefault(why, []).append(p)
        items = [f"{', '.join(ps)}: {why}" for why, ps in by_reason.items()]
        text = "; ".join(items[:limit]) + (f"; and {len(items) - limit} more" if len(items) > limit else "")
        mirror = any(why == MIRROR for why in by_reason)
        return (f"cannot compute approximate coordinates of {len(self.unresolved)} point(s) ({text}); give "
                + ("rough approximate coordinates of one of them" if mirror and len(by_reason) == 1
                   else "them approximate coordinates"))


def _wrap(a: float) -> float:
    """``a`` (rad) wrapped to [-pi, pi), for Python floats (numpy's wrap_pi costs more per scalar)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


@dataclass
class _Locus:
    kind: str  # 'ray', 'circle', 'arc'
    a: np.ndarray  # ray origin, circle centre, arc's first point
    value: float  # ray azimuth, circle radius, arc angle
    b: np.ndarray | None = None  # arc's second point
    text: str = ""

    def residual(self, p) -> float:
        """Misfit of ``p`` in metres (angles times the distance they are seen over)."""
        ax, ay = self.a
        px, py = p
        da = math.hypot(px - ax, py - ay)
        if self.kind == "ray":
            return da * _wrap(math.atan2(px - ax, py - ay) - self.value) if da > 0 else 0.0
        if self.kind == "circle":
            return da - self.value
        bx, by = self.b
        db = math.hypot(px - bx, py - by)
        if min(da, db) == 0:
            return math.hypot(bx - ax, by - ay)
        return min(da, db) * _wrap(math.atan2(bx - px, by - py) - math.atan2(ax - px, ay - py) - self.value)

    def circles(self):
        if self.kind == "circle":
            return [(self.a, self.value)]
        if self.kind == "arc":
            return loci.arc_circles(self.a, self.b, self.value)
        return []

    def admits(self, p) -> bool:
        return self.kind != "arc" or loci.sees(p, self.a, self.b, self.value, tol=1e-6)


def _meet(u: _Locus, v: _Locus) -> list[np.ndarray]:
    if u.kind == "ray" and v.kind == "ray":
        return loci.ray_ray(u.a, u.value, v.a, v.value)
    if v.kind == "ray":
        u, v = v, u
    if u.kind == "ray":
        pts = [q for c, r in v.circles() for q in loci.ray_circle(u.a, u.value, c, r)]
    else:
        pts = [q for c1, r1 in u.circles() for c2, r2 in v.circles() for q in loci.circle_circle(c1, r1, c2, r2)]
    return [q for q in pts if u.admits(q) and v.admits(q)]


def _method(loci_used: list[_Locus]) -> str:
    kinds = {u.kind for u in loci_used}
    if kinds == {"ray"}:
        name = "forward intersection"
    elif kinds == {"circle"}:
        name = "arc section"
    elif kinds == {"arc"}:
        name = "resection"
    elif len(loci_used) == 2 and kinds == {"ray", "circle"} and np.allclose(loci_used[0].a, loci_used[1].a):
        name = "polar point"
    elif "arc" in kinds:
        name = "free station"
    else:
        name = "intersection"
    shown = ", ".join(u.text for u in loci_used[:4]) + (", ..." if len(loci_used) > 4 else "")
    return f"{name} ({shown})"


@dataclass
class _State:
    xy: dict
    z: dict
    ori: dict
    how: dict
    waiting: dict = field(default_factory=dict)  # id -> candidate positions that fit equally

    def copy(self) -> _State:
        return _State(dict(self.xy), dict(self.z), dict(self.ori), dict(self.how))


def _circular_mean(a) -> float:
    return math.atan2(float(np.mean(np.sin(a))), float(np.mean(np.cos(a))))


class _Engine:
    """The observations indexed by point; ``local``: a frame of its own, so nothing tied to north or to the
    world axes (azimuths, vectors) is used."""

    def __init__(self, observations, want_xy, want_z, local: bool = False):
        self.local = local
        self.want_xy, self.want_z = set(want_xy), set(want_z)
        self.sets = defaultdict(list)  # set id -> [(to, value)]
        self.station = {}
        self.sets_at = defaultdict(list)  # point -> ids of the sets observed from it
        self.seen_by = defaultdict(list)  # point -> ids of the sets that observe it
        self.by_point = defaultdict(list)  # point -> observations naming it
        self.dist = defaultdict(list)  # frozenset pair -> horizontal distances
        self.slope = defaultdict(list)  # frozenset pair -> slope distance observations
        self.zenith = defaultdict(list)  # frozenset pair -> zenith angle observations
        self.neighbours = defaultdict(set)  # point -> points it has a length to
        self.obs = []
        for o in observations:
            if local and o.kind in ("azimuth", "vector"):
                continue
            self.obs.append(o)
            for p in {o.frm, o.to, o.bs, o.fs} - {None}:
                self.by_point[p].append(o)
            key = frozenset((o.frm, o.to))
            if o.kind == "direction":
                self.sets[o.set_id].append((o.to, float(o.value)))
                if self.station.setdefault(o.set_id, o.frm) != o.frm:
                    raise InputError(f"direction set {o.set_id!r} holds directions from {self.station[o.set_id]!r} "
                                     f"and from {o.frm!r}")
                if o.set_id not in self.sets_at[o.frm]:
                    self.sets_at[o.frm].append(o.set_id)
                if o.set_id not in self.seen_by[o.to]:
                    self.seen_by[o.to].append(o.set_id)
            elif o.kind == "distance":
                self.dist[key].append(float(o.value))
            elif o.kind == "s-distance":
                self.slope[key].append(o)
            elif o.kind == "z-angle":
                self.zenith[key].append(o)
            if o.kind in ("distance", "s-distance"):
                self.neighbours[o.frm].add(o.to)
                self.neighbours[o.to].add(o.frm)
        lengths = [v for vs in self.dist.values() for v in vs] + [o.value for os in self.slope.values() for o in os]
        self.scale = float(np.median(lengths)) if lengths else 1.0

    # ----- reduced measurements ------------------------------------------------------------------
    def horizontal(self, a, b, st: _State) -> float | None:
        """Horizontal distance a-b: measured, or reduced from a slope distance with a zenith angle of the
        same line or with the heights of both ends."""
        key = frozenset((a, b))
        if self.dist.get(key):
            return float(np.mean(self.dist[key]))
        hs = []
        for s in self.slope.get(key, []):
            zen = self.zenith.get(key, [])  # measured either way: sin z is the same
            if zen:
                hs.append(s.value * abs(math.sin(zen[0].value)))
            elif s.frm in st.z and s.to in st.z:
                dz = st.z[s.to] + s.to_dh - st.z[s.frm] - s.from_dh
                if s.value > abs(dz):
                    hs.append(math.sqrt(s.value ** 2 - dz ** 2))
        return float(np.mean(hs)) if hs else None

    def slope_between(self, o) -> float | None:
        for s in self.slope.get(frozenset((o.frm, o.to)), []):
            if (s.frm, s.to) == (o.frm, o.to) or (s.to, s.frm) == (o.frm, o.to):
                return float(s.value)
        return None

    # ----- orientation ---------------------------------------------------------------------------
    def orient(self, st: _State) -> bool:
        changed = False
        for sid, rows in self.sets.items():
            if sid in st.ori:
                continue
            stn = self.station[sid]
            vals = []
            if stn in st.xy:
                vals = [loci.azimuth(st.xy[stn], st.xy[t]) - v for t, v in rows if t in st.xy and t != stn]
            if not vals:
                # an azimuth along one of the set's lines orients it even where neither end is located
                for t, v in rows:
                    for o in self.by_point[t]:
                        if o.kind == "azimuth" and (o.frm, o.to) == (stn, t):
                            vals.append(o.value - v)
                        elif o.kind == "azimuth" and (o.frm, o.to) == (t, stn):
                            vals.append(o.value + math.pi - v)
            if vals:
                st.ori[sid] = _circular_mean(vals)
                changed = True
        return changed

    # ----- heights -------------------------------------------------------------------------------
    def height(self, p, st: _State):
        """(height m, words) of ``p`` from its height observations to points with heights; or (None,
        (two heights)) where only a slope distance between known plan positions gives it, leaving the sign
        of the height difference open; (None, None) where nothing gives it."""
        single, double = [], []
        for o in self.by_point[p]:
            other = o.to if o.frm == p else o.frm
            if other == p or other not in st.z:
                continue
            sign = 1.0 if o.to == p else -1.0  # p at the target end
            if o.kind == "dh":
                dz = float(o.value)
            elif o.kind == "vector":
                dz = float(np.asarray(o.value)[2]) - o.to_dh + o.from_dh
            elif o.kind == "z-angle":
                s = self.slope_between(o)
                if s is not None:
                    dz = s * math.cos(o.value)
                elif p in st.xy and other in st.xy and abs(math.tan(o.value)) > 1e-12:
                    dz = float(np.hypot(*(st.xy[p] - st.xy[other]))) / math.tan(o.value)
                else:
                    continue
                dz += o.from_dh - o.to_dh
            elif o.kind == "s-distance" and p in st.xy and other in st.xy:
                if any((z.frm, z.to) in ((o.frm, o.to), (o.to, o.frm)) for z in self.zenith.get(frozenset((p, other)), [])):
                    continue
                h = float(np.hypot(*(st.xy[p] - st.xy[other])))
                if o.value <= h:
                    continue
                dz = math.sqrt(o.value ** 2 - h ** 2)
                base = st.z[other] + sign * (o.from_dh - o.to_dh)
                double.append((base + dz, base - dz))
                continue
            else:
                continue
            single.append((st.z[other] + sign * dz, f"{o.kind} {'from' if sign > 0 else 'to'} {other}"))
        if single:
            return float(np.median([v for v, _ in single])), ", ".join(w for _, w in single[:3])
        return None, (double[0] if double else None)

    # ----- plan positions ------------------------------------------------------------------------
    def plan_loci(self, p, st: _State) -> list[_Locus]:
        out = {"ray": [], "circle": [], "arc": []}
        xy = st.xy
        for sid in self.seen_by[p]:
            stn = self.station[sid]
            if sid in st.ori and stn in xy and stn != p:
                for t, v in self.sets[sid]:
                    if t == p:
                        out["ray"].append(_Locus("ray", xy[stn], st.ori[sid] + v, text=f"direction from {stn}"))
        for sid in self.sets_at[p]:
            rows = [(t, v) for t, v in self.sets[sid] if t in xy and t != p]
            if sid in st.ori:
                out["ray"] += [_Locus("ray", xy[t], st.ori[sid] + v + math.pi, text=f"direction to {t}")
                               for t, v in rows]
            else:
                rows = rows[:_MAX_ARC_TARGETS]
                for (ta, va), (tb, vb) in itertools.combinations(rows, 2):
                    out["arc"].append(_Locus("arc", xy[ta], vb - va, xy[tb], text=f"directions to {ta}, {tb}"))
        for o in self.by_point[p]:
            if o.kind == "azimuth":
                if o.to == p and o.frm in xy:
                    out["ray"].append(_Locus("ray", xy[o.frm], o.value, text=f"azimuth from {o.frm}"))
                elif o.frm == p and o.to in xy:
                    out["ray"].append(_Locus("ray", xy[o.to], o.value + math.pi, text=f"azimuth to {o.to}"))
            elif o.kind == "angle":
                if o.frm != p and o.frm in xy:
                    if o.fs == p and o.bs in xy:
                        out["ray"].append(_Locus("ray", xy[o.frm], loci.azimuth(xy[o.frm], xy[o.bs]) + o.value,
                                                 text=f"angle at {o.frm}"))
                    elif o.bs == p and o.fs in xy:
                        out["ray"].append(_Locus("ray", xy[o.frm], loci.azimuth(xy[o.frm], xy[o.fs]) - o.value,
                                                 text=f"angle at {o.frm}"))
                elif o.frm == p and o.bs in xy and o.fs in xy:
                    out["arc"].append(_Locus("arc", xy[o.bs], o.value, xy[o.fs], text=f"angle {o.bs}-{p}-{o.fs}"))
        for q in sorted(self.neighbours[p]):
            if q in xy and q != p:
                h = self.horizontal(p, q, st)
                if h is not None and h > 0:
                    out["circle"].append(_Locus("circle", xy[q], h, text=f"distance to {q}"))
        return [u for kind in ("ray", "circle", "arc") for u in out[kind][:_MAX_LOCI]]

    def plan(self, p, st: _State):
        """('located', (2,), words) | ('waiting', [two (2,) positions], words) | None for point ``p``."""
        ls = self.plan_loci(p, st)
        if len(ls) < 2:
            return None
        by_kind = [[u for u in ls if u.kind == k][:_PAIRED] for k in ("ray", "circle", "arc")]
        paired = [u for group in by_kind for u in group]
        cands = [q for u, v in itertools.combinations(paired, 2) for q in _meet(u, v)]
        if not cands:
            return None
        scale = max(float(np.median([np.hypot(*(u.a - cands[0])) for u in ls])), 1e-3)
        # the crossings of many pairs scatter by the noise around few places: refine one of each place
        scored = sorted(((q, _rms([u.residual(q) for u in ls])) for q in cands), key=lambda t: t[1])
        places = []
        for q, _ in scored:
            if all(np.hypot(*(q - r)) > 1e-2 * scale for r in places):
                places.append(q)
        refined = []
        for q in places[:4]:
            q = _refine(q, ls, scale)
            refined.append((q, _rms([u.residual(q) for u in ls])))
        refined.sort(key=lambda t: t[1])
        distinct = []
        for q, m in refined:
            if all(np.hypot(*(q - r)) > 1e-4 * scale for r, _ in distinct):
                distinct.append((q, m))
        (q1, m1), rest = distinct[0], distinct[1:]
        if rest and rest[0][1] <= 3.0 * m1 + 1e-7 * scale:
            return "waiting", [q1, rest[0][0]], _method(ls)
        return "located", q1, _method(ls)

    def space(self, p, st: _State):
        """Like :meth:`plan` for a point located by slope distances alone (no height, no plan position)."""
        rows = [(o, o.to if o.frm == p else o.frm) for o in self.by_point[p] if o.kind == "s-distance"]
        rows = [(o, q) for o, q in rows if q in st.xy and q in st.z and q != p]
        if len({q for _, q in rows}) < 3:
            return None
        centres, radii = [], []
        for o, q in rows:
            dq, dp = (o.from_dh, o.to_dh) if o.frm == q else (o.to_dh, o.from_dh)
            centres.append([*st.xy[q], st.z[q] + dq - dp])
            radii.append(o.value)
        sols = loci.spheres(centres, radii)
        if not sols:
            return None
        words = f"sphere intersection (slope distances to {', '.join(q for _, q in rows[:4])})"
        return ("located", sols[0], words) if len(sols) == 1 else ("waiting", sols, words)

    # ----- one pass ------------------------------------------------------------------------------
    def greedy(self, st: _State) -> None:
        while True:
            changed = self.orient(st)
            st.waiting = {}
            for o in self.obs:
                if o.kind != "vector":
                    continue
                for a, b, sgn in ((o.frm, o.to, 1.0), (o.to, o.frm, -1.0)):
                    d = sgn * (np.asarray(o.value, float) - np.array([0.0, 0.0, o.to_dh - o.from_dh]))
                    if a in st.xy and b not in st.xy:
                        st.xy[b] = np.asarray(st.xy[a], float) + d[:2]
                        st.how[b] = f"vector from {a}"
                        changed = True
                    if a in st.z and b not in st.z:
                        st.z[b] = st.z[a] + d[2]
                        changed = True
            for p in sorted(self.by_point):
                if p not in st.z:
                    value, words = self.height(p, st)
                    if value is not None:
                        st.z[p] = value
                        st.how.setdefault(f"{p}.z", words)
                        changed = True
                    elif words is not None and p in st.xy:
                        st.waiting[p] = ([np.array([*st.xy[p], h]) for h in words], "slope distance")
                if p in st.xy:
                    continue
                res = self.plan(p, st)
                if res is None and p not in st.z:
                    res = self.space(p, st)
                    if res is not None and res[0] == "located":
                        st.z[p] = float(res[1][2])
                if res is None:
                    continue
                if res[0] == "waiting":
                    st.waiting[p] = (res[1], res[2])
                    continue
                st.xy[p] = np.asarray(res[1][:2], float)
                st.how[p] = res[2]
                changed = True
            if not changed:
                return

    def done(self, st: _State) -> bool:
        return self.want_xy <= set(st.xy) and self.want_z <= set(st.z)

    def missing(self, st: _State) -> int:
        return len(self.want_xy - set(st.xy)) + len(self.want_z - set(st.z))

    # ----- search over guesses -------------------------------------------------------------------
    def search(self, st: _State, depth: int, leaves: list, insertion: bool = True) -> None:
        self.greedy(st)
        if self.done(st) or depth >= _MAX_DEPTH or len(leaves) >= _MAX_LEAVES:
            leaves.append(st)
            return
        # guess only where it is needed: a wanted plan position, or a wanted height of a placed point
        waiting = [n for n in st.waiting if (n in self.want_xy and n not in st.xy) or n in self.want_z]
        if waiting:
            p = max(waiting, key=lambda n: (len(self.by_point[n]), n))
            cands, words = st.waiting[p]
            key = f"{p}.z" if p in st.xy else p
            for q in cands:
                s2 = st.copy()
                s2.xy[p] = np.asarray(q[:2], float)
                if len(q) == 3:
                    s2.z[p] = float(q[2])
                s2.how[key] = f"{words}: of its two positions the one the other observations fit"
                self.search(s2, depth + 1, leaves, insertion)
            return
        if insertion:
            found = self.insert(st, depth)
            for s2 in found:
                self.search(s2, depth + 1, leaves, insertion)
            if found:
                return
        leaves.append(st)

    def insert(self, st: _State, depth: int) -> list[_State]:
        """Points hanging between located ones (inserted traverses, chains): computed in a local frame seeded
        on one of their distances, then fitted onto the located points they share with the world."""
        seeds = []
        for key in list(self.dist) + list(self.slope):
            a, b = sorted(key) if len(key) == 2 else (None, None)
            if a is None or (a in st.xy and b in st.xy):
                continue
            h = self.horizontal(a, b, st)
            if h:
                seeds.append(((a in st.xy) + (b in st.xy), a, b, h))
        seeds.sort(key=lambda t: (-t[0], t[1], t[2]))
        local_engine = _Engine(self.obs, set(), set(), local=True)
        for _, a, b, h in seeds[:4]:
            seeded = _State({a: np.zeros(2), b: np.array([0.0, h])}, dict(st.z), {}, {})
            local_leaves: list = []
            local_engine.want_xy = set(self.want_xy) | set(st.xy)
            local_engine.search(seeded, depth + 1, local_leaves, insertion=False)
            out = []
            for lf in _tied(local_leaves, local_engine):
                common = [q for q in lf.xy if q in st.xy]
                new = [q for q in lf.xy if q not in st.xy]
                if len(common) < 2 or not new:
                    continue
                to_world, rms = loci.similarity([lf.xy[q] for q in common], [st.xy[q] for q in common])
                s2 = st.copy()
                for q in new:
                    s2.xy[q] = to_world(lf.xy[q])
                    s2.how[q] = (f"local frame on {a}-{b} ({lf.how.get(q, 'seed')}), fitted on "
                                 f"{', '.join(common[:4])}{', ...' if len(common) > 4 else ''} (rms {rms:.3g} m)")
                for q, v in lf.z.items():
                    s2.z.setdefault(q, v)
                out.append(s2)
            if out:
                return out
        return []

    # ----- how well a solution fits --------------------------------------------------------------
    def misfit(self, st: _State) -> float:
        """RMS (m; angles times their sight length) of the observations among located points."""
        xy, z = st.xy, st.z
        r = []
        for sid, rows in self.sets.items():
            stn = self.station[sid]
            if stn not in xy:
                continue
            known = [(t, v) for t, v in rows if t in xy and t != stn]
            if not known:
                continue
            ori = st.ori.get(sid)
            if ori is None:
                ori = _circular_mean([loci.azimuth(xy[stn], xy[t]) - v for t, v in known])
            r += [float(np.hypot(*(xy[t] - xy[stn]))) * _wrap(loci.azimuth(xy[stn], xy[t]) - ori - v)
                  for t, v in known]
        for o in self.obs:
            pts = [n for n in (o.frm, o.to, o.bs, o.fs) if n is not None]
            if o.kind == "dh":
                if o.frm in z and o.to in z:
                    r.append(z[o.to] - z[o.frm] - o.value)
                continue
            if o.kind == "direction" or not all(n in xy for n in pts):
                continue
            if o.kind == "azimuth":
                r.append(float(np.hypot(*(xy[o.to] - xy[o.frm]))) * _wrap(loci.azimuth(xy[o.frm], xy[o.to]) - o.value))
            elif o.kind == "angle":
                sight = min(float(np.hypot(*(xy[o.bs] - xy[o.frm]))), float(np.hypot(*(xy[o.fs] - xy[o.frm]))))
                r.append(sight * _wrap(loci.azimuth(xy[o.frm], xy[o.fs]) - loci.azimuth(xy[o.frm], xy[o.bs]) - o.value))
            elif o.kind == "distance":
                r.append(float(np.hypot(*(xy[o.to] - xy[o.frm]))) - o.value)
            elif o.kind in ("s-distance", "z-angle", "vector") and all(n in z for n in pts):
                d = np.array([*(xy[o.to] - xy[o.frm]), z[o.to] + o.to_dh - z[o.frm] - o.from_dh])
                if o.kind == "s-distance":
                    r.append(float(np.linalg.norm(d)) - o.value)
                elif o.kind == "z-angle":
                    r.append(float(np.linalg.norm(d)) * _wrap(math.atan2(np.hypot(d[0], d[1]), d[2]) - o.value))
                else:
                    r.append(float(np.linalg.norm(d - np.asarray(o.value, float))))
        return _rms(r)

    # ----- why a point stays unlocated -----------------------------------------------------------
    def why(self, p, st: _State) -> str:
        if not self.by_point[p]:
            return "not observed"
        parts = []
        if p not in st.xy and p in self.want_xy:
            usable = [u.text for u in self.plan_loci(p, st)]
            blocked = []
            for sid in self.seen_by[p]:
                stn = self.station[sid]
                if stn not in st.xy:
                    blocked.append(f"direction from {stn} (not located)")
                elif sid not in st.ori:
                    blocked.append(f"direction from {stn} (its set has no located target to orient it)")
            for q in sorted(self.neighbours[p]):
                if q not in st.xy:
                    blocked.append(f"distance to {q} (not located)")
                elif self.horizontal(p, q, st) is None:
                    blocked.append(f"slope distance to {q} (no zenith angle and no heights to reduce it)")
            for sid in self.sets_at[p]:
                lost = [t for t, _ in self.sets[sid] if t not in st.xy]
                if lost:
                    blocked.append(f"directions to {', '.join(lost[:3])} (not located)")
            for o in self.by_point[p]:
                others = [n for n in (o.frm, o.to, o.bs, o.fs) if n not in (None, p)]
                if o.kind in ("angle", "azimuth") and any(n not in st.xy for n in others):
                    blocked.append(f"{o.kind} {'at ' + o.frm if o.kind == 'angle' else 'with'} "
                                   f"{', '.join(n for n in others if n not in st.xy)} not located")
            head = f"{len(usable)} usable plan observation(s) from located points"
            head += f" ({', '.join(usable[:4])})" if usable else ""
            if p in st.waiting:
                need = "they fit two positions equally well"
            elif len(usable) >= 2:
                need = "they do not meet"
            else:
                need = "a polar point, an intersection or a resection needs two"
            parts.append(f"{head}; {need}" + (f"; not usable: {', '.join(dict.fromkeys(blocked))}" if blocked else ""))
        if p not in st.z and p in self.want_z:
            parts.append("no height difference, zenith angle or vector to a point with a height")
        return "; ".join(parts)


def _rms(r) -> float:
    return float(np.sqrt(np.mean(np.square(r)))) if len(r) else 0.0


def _refine(p, ls: list[_Locus], scale: float, iterations: int = 10) -> np.ndarray:
    """Gauss-Newton on the point's loci from ``p`` (2,)."""
    p = np.asarray(p, float)
    h = 1e-7 * scale
    cost = _rms([u.residual(p) for u in ls])
    for _ in range(iterations):
        r = np.array([u.residual(p) for u in ls])
        J = np.stack([(np.array([u.residual(p + dp) for u in ls]) - r) / h for dp in (np.array([h, 0.0]),
                                                                                   np.array([0.0, h]))], axis=1)
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        for _ in range(8):
            q = p + step
            c = _rms([u.residual(q) for u in ls])
            if c <= cost:
                break
            step = step / 2
        else:
            break
        p, done = q, float(np.hypot(*step)) < 1e-9 * scale or cost - c <= 1e-12 * scale
        cost = c
        if done:
            break
    return p


def _tied(leaves: list[_State], engine: _Engine) -> list[_State]:
    """The leaves that locate the most wanted points and fit within noise of the best of them."""
    if not leaves:
        return []
    fewest = min(engine.missing(s) for s in leaves)
    best = [s for s in leaves if engine.missing(s) == fewest]
    fits = [engine.misfit(s) for s in best]
    m1 = min(fits)
    return [s for s, m in sorted(zip(best, fits), key=lambda t: t[1]) if m <= 3.0 * m1 + 1e-7 * engine.scale]


def _points_in_which_they_differ(a: _State, b: _State, scale: float) -> list[str]:
    out = []
    for p in sorted(set(a.xy) | set(b.xy)):
        if p not in a.xy or p not in b.xy or np.hypot(*(a.xy[p] - b.xy[p])) > 1e-4 * scale:
            out.append(p)
    for p in sorted(set(a.z) | set(b.z)):
        if p not in out and (p not in a.z or p not in b.z or abs(a.z[p] - b.z[p]) > 1e-4 * scale):
            out.append(p)
    return out


def locate(xy: dict, z: dict, observations: list[WorldObservation], orientation: dict | None = None,
           want_xy=None, want_z=None) -> Approximation:
    """Approximate plan positions ``xy`` (id -> (2,) m) and heights ``z`` (id -> m) of the points the
    ``observations`` name, from those given.  ``want_xy`` / ``want_z``: the points that must be located
    (default: every point in a plan observation / in a height difference, zenith angle or vector); those it
    cannot locate are listed in :attr:`Approximation.unresolved` with what they are missing.  ``xy`` and
    ``z`` are not changed."""
    obs = list(observations)
    if want_xy is None:
        want_xy = {n for o in obs if o.kind in ("direction", "angle", "azimuth", "distance", "vector", "s-distance")
                   for n in (o.frm, o.to, o.bs, o.fs) if n is not None}
    if want_z is None:
        want_z = {n for o in obs if o.kind in ("dh", "z-angle", "vector") for n in (o.frm, o.to)}
    engine = _Engine(obs, want_xy, want_z)
    start = _State({k: np.asarray(v, float) for k, v in xy.items()}, dict(z), dict(orientation or {}), {})
    leaves: list = []
    engine.search(start, 0, leaves)
    tied = _tied(leaves, engine)
    best = tied[0]
    unresolved = {}
    for other in tied[1:]:
        for p in _points_in_which_they_differ(best, other, engine.scale):
            unresolved[p] = MIRROR
    for p in sorted((engine.want_xy - set(best.xy)) | (engine.want_z - set(best.z))):
        unresolved.setdefault(p, engine.why(p, best))
    out_xy = {k: v for k, v in best.xy.items() if k not in unresolved or k in xy}
    out_z = {k: v for k, v in best.z.items() if k not in unresolved or k in z}
    how = {k: v for k, v in best.how.items() if k.removesuffix(".z") not in unresolved}
    return Approximation(out_xy, out_z, best.ori, how, unresolved)


def approximate(xy: dict, z: dict, observations: list[WorldObservation], orientation: dict | None = None):
    """Fill ``xy`` and ``z`` in place where the observations allow (see :func:`locate`); returns the
    orientation of every direction set that could be oriented (set id -> rad world azimuth of its zero)."""
    found = locate(xy, z, observations, orientation)
    xy.update(found.xy)
    z.update(found.z)
    return found.orientation
