"""Geodetic observation families: what total-station, levelling and GNSS networks observe (GNU Gama's set).

Every family is batched over its M observations.  Endpoints are point variables or station variables (a
station's position is its ``x, y, z``), so a theodolite-camera station can be a network point; heights are
along world z (up), azimuths clockwise from world +y (north), in the world frame of docs/conventions.md.

- :class:`Directions`: horizontal direction ``d`` in a set with an orientation unknown ``omega`` (a vector
  variable of length 1 per set, or a station's ``orientation``): ``azimuth(from -> to) = omega + d``.
- :class:`Angles`: horizontal angle ``azimuth(at -> fs) - azimuth(at -> bs)``.
- :class:`Azimuths`: horizontal azimuth ``from -> to``.
- :class:`HorizontalDistances`, :class:`SlopeDistances`: distances between the points (slope distances with
  instrument and target heights ``from_dh``, ``to_dh`` above the points, m).
- :class:`ZenithAngles`: angle from the zenith to ``to`` (with the same heights).
- :class:`HeightDifferences`: ``z_to - z_from``.
- :class:`CoordinateObservations`: observed coordinates (some or all of x, y, z) of points.
- :class:`Vectors`: coordinate differences ``p_to - p_from`` (GNSS baselines) with 3x3 covariances.
- :class:`CorrelatedCluster`: observations of several families that share one full covariance matrix
  (GNU Gama's ``<obs>``/``<vectors>``/``<coordinates>`` clusters with a ``cov-mat``).

Residuals are ``predicted - observed`` (angles wrapped to (-pi, pi]), in rad or m; each family has one unit.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import FactorFamily, Linearized, require_finite, whitening_from_sigma

from theograph.errors import GeometryError, InputError
from theograph.model.parameters import N_STATION, STATION_INDEX
from theograph.rotations import apply
from theograph.units import wrap_pi

_ORIENTATION = STATION_INDEX["orientation"]
_XYZ_STATION = [STATION_INDEX["x"], STATION_INDEX["y"], STATION_INDEX["z"]]
_POSITION_KINDS = ("point", "station")


# ----- name resolution and slots ------------------------------------------------------------------
def resolve_any(problem, names, kinds, n: int, what: str) -> np.ndarray:
    """Variable indices (n,) of ``names`` (one or n names), each of one of ``kinds``."""
    if isinstance(names, str):
        names = [names] * n
    names = list(names)
    if len(names) != n:
        raise InputError(f"{what}: expected {n} names, got {len(names)}")
    out = np.empty(n, int)
    cache: dict[str, int] = {}
    for i, nm in enumerate(names):
        idx = cache.get(nm)
        if idx is None:
            var = problem.by_name.get(nm)
            if var is None:
                raise InputError(f"{what}: observation {i} refers to unknown variable {nm!r}")
            if var.kind not in kinds:
                raise InputError(f"{what}: {nm!r} is a {var.kind}; expected one of {kinds}")
            idx = cache[nm] = var.index
        out[i] = idx
    return out


def _offsets(problem, idx: np.ndarray) -> np.ndarray:
    table = np.fromiter((v.offset for v in problem.variables), int, len(problem.variables))
    return table[idx]


def positions(problem, idx: np.ndarray) -> np.ndarray:
    """World positions (M, 3) m of point or station variables ``idx`` (M,) (a station's x, y, z)."""
    full = problem.full
    return full[_offsets(problem, idx)[:, None] + np.arange(3)]


def _sizes(problem, idx):
    table = np.fromiter((v.size for v in problem.variables), int, len(problem.variables))
    return table[idx]


def position_slots(problem, idx: np.ndarray, d_pos: np.ndarray) -> list:
    """Slots for derivatives ``d_pos`` (M, m, 3) w.r.t. the positions of variables ``idx`` (M,).

    Points and stations have different parameter vectors, so each kind present gets its own slot.
    """
    sizes = _sizes(problem, idx)
    out = []
    for size in np.unique(sizes):
        sel = sizes == size
        J = np.zeros(d_pos.shape[:2] + (int(size),))
        J[sel, :, :3] = d_pos[sel]
        out.append((np.where(sel, idx, -1), J))
    return out


def orientation_slots(problem, idx: np.ndarray, d_omega: np.ndarray) -> list:
    """Slots for derivatives ``d_omega`` (M, m) w.r.t. orientation unknowns ``idx`` (M,): a vector
    variable's first component or a station's ``orientation``."""
    sizes = _sizes(problem, idx)
    out = []
    for size in np.unique(sizes):
        sel = sizes == size
        J = np.zeros(d_omega.shape[:2] + (int(size),))
        col = _ORIENTATION if size == N_STATION else 0
        J[sel, :, col] = d_omega[sel]
        out.append((np.where(sel, idx, -1), J))
    return out


def merge_slots(slots: list) -> list:
    """Sum the Jacobians of slots that name the same variable in the same row.

    The graph writes every slot's block into the factor (it does not add blocks), so a variable must
    appear at most once per observation, e.g. when a station is both the stand point and the orientation.
    """
    slots = [(np.asarray(i).copy(), J) for i, J in slots]
    for a in range(len(slots)):
        ia, Ja = slots[a]
        for b in range(a + 1, len(slots)):
            ib, Jb = slots[b]
            if Ja.shape[2] != Jb.shape[2]:
                continue
            same = (ia == ib) & (ia >= 0)
            if np.any(same):
                Ja = Ja.copy() if Ja is slots[a][1] else Ja
                Ja[same] += Jb[same]
                ib[same] = -1
        slots[a] = (ia, Ja)
    return [(i, J) for i, J in slots if np.any(i >= 0)]


def _heights(value, m: int, what: str) -> np.ndarray:
    h = np.broadcast_to(np.asarray(0.0 if value is None else value, float), (m,)).copy()
    return require_finite(what, h)


def _horizontal(d, what):
    h2 = d[:, 0] ** 2 + d[:, 1] ** 2
    if np.any(h2 == 0.0):
        bad = int(np.flatnonzero(h2 == 0.0)[0])
        raise GeometryError(f"{what}: the two points of observation {bad} are vertically above each other; "
                            f"its horizontal direction is undefined")
    return h2


def azimuth_and_gradient(d: np.ndarray, what: str):
    """Azimuths (M,) rad clockwise from +y of horizontal vectors ``d`` (M, 3) and d azimuth / d d (M, 3)."""
    h2 = _horizontal(d, what)
    az = np.arctan2(d[:, 0], d[:, 1])
    g = np.zeros_like(d)
    g[:, 0] = d[:, 1] / h2
    g[:, 1] = -d[:, 0] / h2
    return az, g


# ----- base class ---------------------------------------------------------------------------------
class GeodeticFamily(FactorFamily):
    """Common machinery: members implement :meth:`model` returning raw residuals and raw Jacobians.

    ``sigma`` is a scalar, (M,), (M, m) standard deviations or (M, m, m) covariances in the family's unit.
    """

    angular = False
    components: tuple[str, ...] = ("",)

    def _setup(self, m: int, sigma, name, group, robust, labels, dim: int = 1):
        self._m = m
        self.name, self.group, self.robust = name, group, robust
        self._labels = list(labels) if labels is not None else None
        if self._labels is not None and len(self._labels) != m:
            raise InputError(f"{name}: {m} observations but {len(self._labels)} labels")
        self.sigma_input = sigma
        self.W = whitening_from_sigma(sigma, m, dim) if sigma is not None else None
        self._idx = None

    def __len__(self):
        return self._m

    def labels(self):
        return list(self._labels) if self._labels is not None else super().labels()

    def row_labels(self) -> list[str]:
        """One label per residual row (M * m), in row-major order."""
        if self.dim == 1:
            return self.labels()
        return [f"{lab}.{c}" for lab in self.labels() for c in self.components]

    def covariance(self) -> np.ndarray:
        """A-priori covariances (M, m, m) of the observations, in the family's unit squared."""
        Winv = np.linalg.inv(self.W)
        return Winv @ np.swapaxes(Winv, 1, 2)

    def whitening(self, problem) -> np.ndarray:
        return self.W

    def model(self, problem, jacobians: bool = True):
        """``(raw (M, m), slots [(variables (M,), d raw / d full vector (M, m, P))])``."""
        raise NotImplementedError

    kind = "geodetic"
    _roles = ("from", "to")

    def observation_record(self, problem) -> dict:
        """JSON-ready record: kind, per-observation variable names per role, measured values, sigmas."""
        rec = {"name": self.name, "kind": self.kind, "unit": self.unit, "labels": self.labels()}
        for role, names in zip(self._roles, self._names):
            rec[role] = [problem.variables[i].name for i in resolve_any(
                problem, names, _POSITION_KINDS + ("vector",), len(self), self.name)]
        rec["value"] = np.asarray(self.value).tolist()
        rec["covariance"] = self.covariance().tolist()
        for extra in ("from_dh", "to_dh"):
            if hasattr(self, extra):
                rec[extra] = np.asarray(getattr(self, extra)).tolist()
        if self.components != ("",):
            rec["components"] = list(self.components)
        return rec

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        raw, slots = self.model(problem, jacobians)
        r = apply(self.W, raw)
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(i, self.W @ J) for i, J in slots])


def _values(name, value, what):
    v = require_finite(f"{name}: {what}", np.atleast_1d(np.asarray(value, float)))
    if v.ndim != 1 or v.size == 0:
        raise InputError(f"{name}: {what} must be a non-empty 1-D array, got shape {v.shape}")
    return v


class _TwoPoint(GeodeticFamily):
    """Observations between ``frm`` and ``to`` (point or station names)."""

    def __init__(self, frm, to, value, sigma, *, name, group, robust=None, labels=None, from_dh=None,
                 to_dh=None):
        self.value = _values(name, value, "value")
        m = self.value.size
        self.from_dh = _heights(from_dh, m, f"{name}: from_dh")
        self.to_dh = _heights(to_dh, m, f"{name}: to_dh")
        self._names = (frm, to)
        self._setup(m, sigma, name, group, robust, labels)

    @property
    def dim(self):
        return 1

    def _resolve(self, problem):
        if self._idx is None or self._idx[0] is not problem:
            frm, to = self._names
            a = resolve_any(problem, frm, _POSITION_KINDS, len(self), self.name)
            b = resolve_any(problem, to, _POSITION_KINDS, len(self), self.name)
            if np.any(a == b):
                bad = int(np.flatnonzero(a == b)[0])
                raise InputError(f"{self.name}: observation {bad} goes from a point to itself "
                                 f"({problem.variables[a[bad]].name!r})")
            self._idx = (problem, a, b)
        return self._idx[1], self._idx[2]

    def _difference(self, problem):
        a, b = self._resolve(problem)
        d = positions(problem, b) - positions(problem, a)
        d[:, 2] += self.to_dh - self.from_dh
        return a, b, d

    def _slots(self, problem, a, b, g):
        """Slots for d raw / d (p_to - p_from) = ``g`` (M, 3)."""
        g = g[:, None, :]
        return merge_slots(position_slots(problem, a, -g) + position_slots(problem, b, g))


def _positive(family) -> None:
    if np.any(family.value <= 0):
        bad = int(np.argmin(family.value))
        raise InputError(f"{family.name}: distances must be positive, got {float(family.value[bad])!r} at "
                         f"observation {bad}")


class HorizontalDistances(_TwoPoint):
    """Horizontal distances ``dist_m`` (M,) between ``frm`` and ``to``; ``sigma_m`` scalar or (M,)."""

    kind = "horizontal-distance"
    unit = "m"

    def __init__(self, frm, to, dist_m, sigma_m, *, name="horizontal distances", group="distance",
                 robust=None, labels=None):
        super().__init__(frm, to, dist_m, sigma_m, name=name, group=group, robust=robust, labels=labels)
        _positive(self)

    def model(self, problem, jacobians=True):
        a, b, d = self._difference(problem)
        h = np.sqrt(_horizontal(d, self.name))
        raw = (h - self.value)[:, None]
        if not jacobians:
            return raw, None
        g = np.zeros_like(d)
        g[:, :2] = d[:, :2] / h[:, None]
        return raw, self._slots(problem, a, b, g)


class SlopeDistances(_TwoPoint):
    """Slope distances ``dist_m`` (M,) from ``frm`` (instrument ``from_dh`` m above it) to ``to`` (target
    ``to_dh`` above it); ``sigma_m`` scalar or (M,).  From a theodolite-camera station, pass the station as
    ``frm``: its position is the rotation centre, on which the distance meter is taken to be centred."""

    kind = "slope-distance"
    unit = "m"

    def __init__(self, frm, to, dist_m, sigma_m, *, from_dh=None, to_dh=None, name="slope distances",
                 group="distance", robust=None, labels=None):
        super().__init__(frm, to, dist_m, sigma_m, name=name, group=group, robust=robust, labels=labels,
                         from_dh=from_dh, to_dh=to_dh)
        _positive(self)

    def model(self, problem, jacobians=True):
        a, b, d = self._difference(problem)
        s = np.linalg.norm(d, axis=1)
        if np.any(s == 0.0):
            raise GeometryError(f"{self.name}: zero slope distance at observation {int(np.argmin(s))}")
        raw = (s - self.value)[:, None]
        if not jacobians:
            return raw, None
        return raw, self._slots(problem, a, b, d / s[:, None])


class ZenithAngles(_TwoPoint):
    """Zenith angles ``zenith_rad`` (M,) from ``frm`` to ``to`` (0 = up, pi/2 = horizontal), with
    instrument and target heights; ``sigma_rad`` scalar or (M,)."""

    kind = "zenith-angle"
    unit = "rad"
    angular = True

    def __init__(self, frm, to, zenith_rad, sigma_rad, *, from_dh=None, to_dh=None, name="zenith angles",
                 group="zenith", robust=None, labels=None):
        super().__init__(frm, to, zenith_rad, sigma_rad, name=name, group=group, robust=robust,
                         labels=labels, from_dh=from_dh, to_dh=to_dh)

    def model(self, problem, jacobians=True):
        a, b, d = self._difference(problem)
        h2 = d[:, 0] ** 2 + d[:, 1] ** 2
        h = np.sqrt(h2)
        s2 = h2 + d[:, 2] ** 2
        if np.any(s2 == 0.0):
            raise GeometryError(f"{self.name}: coincident points at observation {int(np.argmin(s2))}")
        z = np.arctan2(h, d[:, 2])
        raw = wrap_pi(z - self.value)[:, None]
        if not jacobians:
            return raw, None
        if np.any(h == 0.0):
            raise GeometryError(f"{self.name}: target exactly at the zenith at observation "
                                f"{int(np.argmin(h))}; the zenith angle is not differentiable there")
        g = np.empty_like(d)
        g[:, 0] = d[:, 0] * d[:, 2] / (h * s2)
        g[:, 1] = d[:, 1] * d[:, 2] / (h * s2)
        g[:, 2] = -h / s2
        return raw, self._slots(problem, a, b, g)


class HeightDifferences(_TwoPoint):
    """Height differences ``dh_m`` (M,) = z_to - z_from (levelling); ``sigma_m`` scalar or (M,)."""

    kind = "height-difference"
    unit = "m"

    def __init__(self, frm, to, dh_m, sigma_m, *, name="height differences", group="levelling", robust=None,
                 labels=None):
        super().__init__(frm, to, dh_m, sigma_m, name=name, group=group, robust=robust, labels=labels)

    def model(self, problem, jacobians=True):
        a, b, d = self._difference(problem)
        raw = (d[:, 2] - self.value)[:, None]
        if not jacobians:
            return raw, None
        g = np.zeros_like(d)
        g[:, 2] = 1.0
        return raw, self._slots(problem, a, b, g)


class Azimuths(_TwoPoint):
    """Azimuths ``azimuth_rad`` (M,) from ``frm`` to ``to`` (clockwise from north); ``sigma_rad``."""

    kind = "azimuth"
    unit = "rad"
    angular = True

    def __init__(self, frm, to, azimuth_rad, sigma_rad, *, name="azimuths", group="azimuth", robust=None,
                 labels=None):
        super().__init__(frm, to, azimuth_rad, sigma_rad, name=name, group=group, robust=robust, labels=labels)

    def model(self, problem, jacobians=True):
        a, b, d = self._difference(problem)
        az, g = azimuth_and_gradient(d, self.name)
        raw = wrap_pi(az - self.value)[:, None]
        if not jacobians:
            return raw, None
        return raw, self._slots(problem, a, b, g)


class Directions(GeodeticFamily):
    """Horizontal directions ``direction_rad`` (M,) from ``frm`` to ``to`` read on a circle whose zero
    has the azimuth ``orientation`` (M names of 1-vectors, or of stations whose ``orientation`` is used).

    Model: ``azimuth(frm -> to) = orientation + direction``; ``sigma_rad`` scalar or (M,).
    """

    kind = "direction"
    _roles = ("from", "to", "orientation")
    unit = "rad"
    angular = True

    def __init__(self, frm, to, orientation, direction_rad, sigma_rad, *, name="directions",
                 group="direction", robust=None, labels=None):
        self.value = _values(name, direction_rad, "direction_rad")
        self._names = (frm, to, orientation)
        self._setup(self.value.size, sigma_rad, name, group, robust, labels)

    @property
    def dim(self):
        return 1

    def _resolve(self, problem):
        if self._idx is None or self._idx[0] is not problem:
            frm, to, ori = self._names
            n = len(self)
            a = resolve_any(problem, frm, _POSITION_KINDS, n, self.name)
            b = resolve_any(problem, to, _POSITION_KINDS, n, self.name)
            o = resolve_any(problem, ori, ("vector", "station"), n, self.name)
            if np.any(a == b):
                raise InputError(f"{self.name}: a direction from a point to itself "
                                 f"({problem.variables[a[np.argmax(a == b)]].name!r})")
            self._idx = (problem, a, b, o)
        return self._idx[1:]

    def model(self, problem, jacobians=True):
        a, b, o = self._resolve(problem)
        d = positions(problem, b) - positions(problem, a)
        az, g = azimuth_and_gradient(d, self.name)
        omega = problem.full[_offsets(problem, o) + np.where(_sizes(problem, o) == N_STATION, _ORIENTATION, 0)]
        raw = wrap_pi(az - omega - self.value)[:, None]
        if not jacobians:
            return raw, None
        g = g[:, None, :]
        slots = (position_slots(problem, a, -g) + position_slots(problem, b, g)
                 + orientation_slots(problem, o, -np.ones((len(self), 1))))
        return raw, merge_slots(slots)


class Angles(GeodeticFamily):
    """Horizontal angles ``angle_rad`` (M,) at ``at`` from the back sight ``bs`` clockwise to the fore
    sight ``fs``: ``azimuth(at -> fs) - azimuth(at -> bs)``; ``sigma_rad`` scalar or (M,)."""

    kind = "angle"
    _roles = ("at", "bs", "fs")
    unit = "rad"
    angular = True

    def __init__(self, at, bs, fs, angle_rad, sigma_rad, *, name="angles", group="angle", robust=None,
                 labels=None):
        self.value = _values(name, angle_rad, "angle_rad")
        self._names = (at, bs, fs)
        self._setup(self.value.size, sigma_rad, name, group, robust, labels)

    @property
    def dim(self):
        return 1

    def _resolve(self, problem):
        if self._idx is None or self._idx[0] is not problem:
            n = len(self)
            at, bs, fs = (resolve_any(problem, x, _POSITION_KINDS, n, self.name) for x in self._names)
            if np.any((at == bs) | (at == fs) | (bs == fs)):
                bad = int(np.flatnonzero((at == bs) | (at == fs) | (bs == fs))[0])
                raise InputError(f"{self.name}: angle {bad} needs three different points")
            self._idx = (problem, at, bs, fs)
        return self._idx[1:]

    def model(self, problem, jacobians=True):
        at, bs, fs = self._resolve(problem)
        p0 = positions(problem, at)
        az_f, g_f = azimuth_and_gradient(positions(problem, fs) - p0, self.name)
        az_b, g_b = azimuth_and_gradient(positions(problem, bs) - p0, self.name)
        raw = wrap_pi(az_f - az_b - self.value)[:, None]
        if not jacobians:
            return raw, None
        g_f, g_b = g_f[:, None, :], g_b[:, None, :]
        slots = (position_slots(problem, at, g_b - g_f) + position_slots(problem, fs, g_f)
                 + position_slots(problem, bs, -g_b))
        return raw, merge_slots(slots)


_AXES = {"x": 0, "y": 1, "z": 2}


class CoordinateObservations(GeodeticFamily):
    """Observed world coordinates ``values_m`` (M, k) of ``points`` (M names) for the ``components``
    (k of 'x', 'y', 'z'); ``cov_m2`` (M, k, k) covariances or ``sigma_m`` (scalar, (M,), (M, k))."""

    kind = "coordinates"
    _roles = ("point",)
    unit = "m"

    def __init__(self, points, values_m, *, components=("x", "y", "z"), cov_m2=None, sigma_m=None,
                 name="coordinates", group="coordinates", robust=None, labels=None):
        self.components = tuple(components)
        if not self.components or any(c not in _AXES for c in self.components) or len(set(self.components)) != len(self.components):
            raise InputError(f"{name}: components must be distinct names among 'x', 'y', 'z', got {components!r}")
        v = require_finite(f"{name}: values_m", np.asarray(values_m, float))
        k = len(self.components)
        if v.ndim == 1 and k == 1:
            v = v[:, None]
        if v.ndim != 2 or v.shape[1] != k:
            raise InputError(f"{name}: values_m must have shape (M, {k}), got {v.shape}")
        self.value = v
        if (cov_m2 is None) == (sigma_m is None):
            raise InputError(f"{name}: give exactly one of cov_m2 and sigma_m")
        self._cols = [_AXES[c] for c in self.components]
        self._names = points
        if labels is None:
            labels = [points] * v.shape[0] if isinstance(points, str) else list(points)
        self._setup(v.shape[0], cov_m2 if cov_m2 is not None else sigma_m, name, group, robust, labels, k)

    @property
    def dim(self):
        return len(self.components)

    def model(self, problem, jacobians=True):
        if self._idx is None or self._idx[0] is not problem:
            self._idx = (problem, resolve_any(problem, self._names, _POSITION_KINDS, len(self), self.name))
        idx = self._idx[1]
        raw = positions(problem, idx)[:, self._cols] - self.value
        if not jacobians:
            return raw, None
        d = np.zeros((len(self), self.dim, 3))
        d[:, np.arange(self.dim), self._cols] = 1.0
        return raw, position_slots(problem, idx, d)


class Vectors(_TwoPoint):
    """Coordinate differences ``d_m`` (M, 3) = p_to - p_from in the world frame (GNSS baselines), with
    ``cov_m2`` (M, 3, 3) covariances or ``sigma_m``; optional antenna heights ``from_dh``/``to_dh``."""

    kind = "vector"
    unit = "m"
    components = ("x", "y", "z")

    def __init__(self, frm, to, d_m, *, cov_m2=None, sigma_m=None, from_dh=None, to_dh=None, name="vectors",
                 group="gnss", robust=None, labels=None):
        d = require_finite(f"{name}: d_m", np.asarray(d_m, float))
        if d.ndim != 2 or d.shape[1] != 3:
            raise InputError(f"{name}: d_m must have shape (M, 3), got {d.shape}")
        if (cov_m2 is None) == (sigma_m is None):
            raise InputError(f"{name}: give exactly one of cov_m2 and sigma_m")
        m = d.shape[0]
        self.value = d
        self.from_dh = _heights(from_dh, m, f"{name}: from_dh")
        self.to_dh = _heights(to_dh, m, f"{name}: to_dh")
        self._names = (frm, to)
        self._setup(m, cov_m2 if cov_m2 is not None else sigma_m, name, group, robust, labels, 3)

    @property
    def dim(self):
        return 3

    def model(self, problem, jacobians=True):
        a, b, d = self._difference(problem)
        raw = d - self.value
        if not jacobians:
            return raw, None
        eye = np.broadcast_to(np.eye(3), (len(self), 3, 3))
        return raw, merge_slots(position_slots(problem, a, -eye) + position_slots(problem, b, eye))


class CorrelatedCluster(FactorFamily):
    """Observations of several geodetic families with one joint covariance ``cov`` (n, n).

    ``members`` are :class:`GeodeticFamily` objects (not added to the problem themselves); their residual
    rows, taken member by member in row-major order, are the n rows of this one n-dimensional observation.
    ``cov`` is in the members' units (m and rad may mix).  Residuals are reported per row.
    """

    def __init__(self, members: list, cov, *, name="cluster", group=None, robust=None):
        self.members = list(members)
        if not self.members:
            raise InputError(f"{name}: a cluster needs at least one member family")
        self.n = int(sum(len(f) * f.dim for f in self.members))
        cov = require_finite(f"{name}: cov", np.asarray(cov, float))
        if cov.shape != (self.n, self.n):
            raise InputError(f"{name}: covariance must be ({self.n}, {self.n}) for the members' rows, "
                             f"got {cov.shape}")
        self.cov = 0.5 * (cov + cov.T)
        self.W = whitening_from_sigma(self.cov[None], 1, self.n)
        units = {f.unit for f in self.members}
        self.unit = units.pop() if len(units) == 1 else "mixed"
        groups = {f.group for f in self.members}
        self.name = name
        self.group = group or (groups.pop() if len(groups) == 1 else "cluster")
        self.robust = robust
        self.angular_rows = np.concatenate([np.full(len(f) * f.dim, bool(getattr(f, "angular", False)))
                                            for f in self.members])

    def __len__(self):
        return 1

    @property
    def dim(self):
        return self.n

    def labels(self):
        return [self.name]

    def row_labels(self) -> list[str]:
        out = []
        for f in self.members:
            out += f.row_labels()
        return out

    def row_units(self) -> list[str]:
        return [u for f in self.members for u in [f.unit] * (len(f) * f.dim)]

    def covariance(self) -> np.ndarray:
        return self.cov[None].copy()

    def whitening(self, problem) -> np.ndarray:
        return self.W

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": "correlated-cluster", "labels": self.row_labels(),
                "members": [f.observation_record(problem) for f in self.members], "covariance": self.cov.tolist()}

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        raws, blocks = [], {}
        row = 0
        for f in self.members:
            raw, slots = f.model(problem, jacobians)
            M, m = raw.shape
            raws.append(raw.reshape(-1))
            if jacobians:
                for idx, J in slots:
                    for i in np.flatnonzero(idx >= 0):
                        k = int(idx[i])
                        B = blocks.get(k)
                        if B is None:
                            B = blocks[k] = np.zeros((self.n, J.shape[2]))
                        B[row + i * m: row + (i + 1) * m] += J[i]
            row += M * m
        raw = np.concatenate(raws)[None, :]
        r = apply(self.W, raw)
        if not jacobians:
            return Linearized(r, raw)
        slots = [(np.array([k]), (self.W[0] @ B)[None]) for k, B in blocks.items()]
        return Linearized(r, raw, slots)
