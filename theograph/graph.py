"""The adjustment problem: named variables, factor families, and their GTSAM linear factor graph.

Variables are stations, cameras, points, per-image encoder readings and free vectors, each with a full
parameter vector of which some components are estimated (free or under a prior) and the rest fixed.
Variable ``i`` has GTSAM key ``i``; only estimated components enter GTSAM.

Per Levenberg-Marquardt iteration, every factor family is evaluated once for all its observations (numpy).
Where every observation touches at most one point, :class:`LinearSystem` accumulates the points' 3x3 blocks
and eliminates them in numpy (:mod:`theograph.schur`).  Otherwise, or where that elimination cannot be made,
the whitened rows are grouped by the variable eliminated first (a point, cut into factors over a few
neighbours) into ``gtsam.JacobianFactor`` objects of a ``gtsam.GaussianFactorGraph``, which GTSAM orders and
eliminates; the factor objects are made once and refilled in place at every linearisation.  No Python code
runs inside GTSAM's loops, so the cost per observation stays flat as problems grow (docs/solver.md).
"""

from __future__ import annotations

import contextlib
import gc
import re
from dataclasses import dataclass

import gtsam
import numpy as np

from theograph import bordered, dense
from theograph.blas import single_threaded
from theograph.errors import GeometryError, IndeterminateError, InputError
from theograph.factors.base import FactorFamily
from theograph.model.parameters import (
    MOUNT_PARAMETERS,
    STATION_PARAMETERS,
    ParameterSet,
    camera_specs,
    distortion_of,
    mount_name,
    split_theodolite_camera,
)
from theograph.schur import RCOND_MIN, BlockCovariance, NotEliminable, point_blocks
from theograph.schur import cholesky as schur_cholesky

# the order in which GTSAM eliminates the variables of each kind: points first, shared parameters last
KIND_ORDER = {"point": 0, "readings": 1, "vector": 2, "pose": 3, "station": 3, "mount": 4, "camera": 5}


@contextlib.contextmanager
def _collector_paused():
    """Python's cyclic garbage collector paused: while many small objects are made (the points' variables,
    a copy of every variable), the allocations would trigger collections that traverse every object of a
    large problem (two thirds of a 1e5-point snapshot's time); they make no reference cycles."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


@dataclass
class Variable:
    """One variable of the adjustment.

    ``values`` is a view of the full parameter vector (P,) in internal units; ``mask`` (P,) marks the
    estimated components; ``labels`` are 'NAME.param' strings; ``params`` keeps the states of a station or
    camera.
    """

    index: int
    name: str
    kind: str
    labels: tuple[str, ...]
    units: tuple[str, ...]
    mask: np.ndarray
    params: ParameterSet | None = None
    distortion: str | None = None
    offset: int = 0  # into Problem.full

    @property
    def size(self) -> int:
        return len(self.labels)

    @property
    def dim(self) -> int:
        return int(np.count_nonzero(self.mask))

    @property
    def key(self) -> int:
        return self.index

    def estimated_labels(self) -> tuple[str, ...]:
        return tuple(lab for lab, m in zip(self.labels, self.mask) if m)


class Problem:
    """A factor graph over named theodolite-camera variables.

    A problem is built (``add_*``), then solved in place: the solver writes its estimates into
    :attr:`full`.  :meth:`snapshot` makes the frozen copy a :class:`~theograph.result.Result` keeps, so
    that changing or re-solving a problem never changes an earlier result.
    """

    def __init__(self):
        self.frozen = False
        self.variables: list[Variable] = []
        self.by_name: dict[str, Variable] = {}
        self.families: list[FactorFamily] = []
        self._chunks: list[np.ndarray] = []
        self._full: np.ndarray | None = None
        self._structure = None
        self._offsets = None  # Variable.offset of every variable, for gather
        self._size = 0  # length of Problem.full
        self._gtsam_factors = gtsam.NonlinearFactorGraph()
        self._prepared = None  # the evaluation prepare made, for the solve's first (see keep_prepared)

    # ----- building ------------------------------------------------------------------------------
    def _check_mutable(self, what: str) -> None:
        if self.frozen:
            raise InputError(f"cannot {what}: this problem is the snapshot a result keeps of its solution; "
                             f"change the problem that was solved (or a copy of it) instead")

    def invalidate(self) -> None:
        """Forget everything derived from the variables' masks and the families (their structure,
        orderings and GTSAM factors); call it after changing a variable's ``mask`` in place."""
        self._check_mutable("invalidate it")
        self._structure = None
        self._offsets = None
        self._prepared = None

    def snapshot(self) -> Problem:
        """A frozen copy at the current values: its own values, variables, masks and parameter states, and
        shallow copies of the families (measurements are shared; nothing of a family's later changes,
        such as a new robust kernel, reaches the copy).  Mutating it raises :class:`InputError`."""
        snap = Problem.__new__(Problem)
        snap.__dict__.update(self.__dict__)
        full = self.full.copy()
        full.flags.writeable = False
        snap._full = full
        snap.variables = []
        # the masks copied at once, each variable's a view of the copy (read-only, as the copy is)
        masks = np.concatenate([v.mask for v in self.variables]) if self.variables else np.zeros(0, bool)
        masks.flags.writeable = False
        new, start = object.__new__, 0
        with _collector_paused():
            for v in self.variables:
                c = new(Variable)  # copy.copy of a dataclass costs ~5x this
                d = v.__dict__.copy()
                end = start + v.mask.size
                d["mask"] = masks[start:end]
                start = end
                if v.params is not None:
                    d["params"] = v.params.copy()
                c.__dict__ = d
                snap.variables.append(c)
            snap.by_name = {v.name: v for v in snap.variables}
        snap._chunks = [full]  # what Problem.full concatenates, should variables follow (in a copy)
        snap.families = [f.detached() for f in self.families]
        snap._structure = None
        snap._offsets = None
        snap._evaluations = {}
        snap._prepared = None
        snap.frozen = True
        return snap

    def copy(self, families=None) -> Problem:
        """A mutable copy at the current values (own values, variables and masks) with ``families`` (default:
        shallow copies of this problem's)."""
        c = self.snapshot()
        c.frozen = False
        c._evaluations = None
        full = c._full.copy()
        c._full = full
        c._chunks = [full]
        for v in c.variables:
            v.mask = v.mask.copy()
        if families is not None:
            c.families = list(families)
        return c

    @property
    def has_gtsam_factors(self) -> bool:
        return bool(self._gtsam_factors.size())

    @property
    def gtsam_rows(self) -> int:
        """Residual rows of GTSAM's own factors in the problem."""
        return int(sum(self._gtsam_factors.at(i).dim() for i in range(self._gtsam_factors.size())))

    def linearized_gtsam_factors(self) -> gtsam.GaussianFactorGraph | None:
        """GTSAM's own factors linearised at the current values (None without any)."""
        return self._gtsam_factors.linearize(self.gtsam_values()) if self.has_gtsam_factors else None

    def _add(self, name: str, kind: str, values, labels, units, mask, params=None, distortion=None) -> Variable:
        return self._add_many([name], kind, values, [labels], units, mask, params, distortion)[0]

    def _add_many(self, names: list[str], kind: str, values, labels, units, mask, params=None, distortion=None,
                  what: str | None = None) -> list[Variable]:
        """Variables ``names`` (n) of one ``kind`` at once, their values the rows of ``values`` (n, k) in
        internal units, ``labels`` (n lists of k), ``units`` (k), ``mask`` (k,) (each variable gets a copy);
        ``what`` names the addition in the error of a frozen problem (default: the first variable)."""
        if self.frozen:
            self._check_mutable(what or f"add the variable {names[0]!r}")
        values = np.array(values, dtype=float).reshape(len(names), -1)
        if not self.by_name.keys().isdisjoint(names) or (len(names) > 1 and len(set(names)) != len(names)):
            seen = set(self.by_name)
            for n in names:
                if n in seen:
                    raise InputError(f"a variable named {n!r} exists already")
                seen.add(n)
        if not np.isfinite(values).all():
            bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0]
            raise InputError(f"{kind} {names[bad]!r} has non-finite values: {values[bad].tolist()}")
        k, base, offset, units, mask = values.shape[1], len(self.variables), self._size, tuple(units), np.asarray(mask, bool)
        with _collector_paused() if len(names) > 1000 else contextlib.nullcontext():
            new = [Variable(base + i, names[i], kind, tuple(labels[i]), units, mask.copy(), params, distortion,
                            offset + k * i) for i in range(len(names))]
        self.variables.extend(new)
        self.by_name.update(zip(names, new))
        self._chunks.append(values.reshape(-1))
        self._size += values.size
        self._full = None
        self._structure = None
        return new

    def add_station(self, name: str, params: ParameterSet) -> Variable:
        if params.specs != STATION_PARAMETERS:
            raise InputError(f"station {name!r} needs station parameters, got {[s.name for s in params.specs]}")
        return self._add(name, "station", params.values, [f"{name}.{n}" for n in params.names],
                         [s.unit for s in params.specs], params.estimated_mask, params=params)

    def add_camera(self, name: str, params: ParameterSet, distortion: str | None = None) -> Variable:
        """A camera's intrinsics and distortion coefficients; ``distortion`` names the model whose
        parameters ``params`` holds (:func:`~theograph.model.parameters.camera_specs`; default: the one the
        parameters belong to)."""
        distortion = distortion_of(params.specs) if distortion is None else distortion
        specs = camera_specs(distortion)
        if tuple(params.specs) != specs:
            raise InputError(f"camera {name!r}: the {distortion!r} distortion model has the parameters "
                             f"{[s.name for s in specs]}, got {[s.name for s in params.specs]}")
        return self._add(name, "camera", params.values, [f"{name}.{n}" for n in params.names],
                         [s.unit for s in params.specs], params.estimated_mask, params=params,
                         distortion=distortion)

    def add_mount(self, station: str, camera: str, params: ParameterSet, name: str | None = None) -> Variable:
        """How ``camera`` sits on ``station``'s telescope (:data:`MOUNT_PARAMETERS`); named
        :func:`mount_name` ``(station, camera)`` unless ``name`` is given.  A station may carry several
        cameras, each on its own mount."""
        if params.specs != MOUNT_PARAMETERS:
            raise InputError(f"mount of {camera!r} on {station!r} needs mount parameters, got "
                             f"{[s.name for s in params.specs]}")
        name = mount_name(station, camera) if name is None else name
        return self._add(name, "mount", params.values, [f"{name}.{n}" for n in params.names],
                         [s.unit for s in params.specs], params.estimated_mask, params=params)

    def add_theodolite_camera(self, station: str, camera: str, params: ParameterSet,
                              camera_params: ParameterSet | None = None,
                              distortion: str | None = None) -> tuple[Variable, Variable, Variable | None]:
        """A station with one camera: ``params`` a theodolite-camera set (station and mount, 21 parameters,
        :func:`~theograph.model.parameters.theodolite_camera_parameters`) becomes the station ``station``
        and the mount ``station/camera``; ``camera_params`` (if given) the camera ``camera``.  Returns the
        three variables."""
        st, mt = split_theodolite_camera(params)
        vs = self.add_station(station, st)
        vm = self.add_mount(station, camera, mt)
        vc = None if camera_params is None else self.add_camera(camera, camera_params, distortion)
        return vs, vm, vc

    def add_pose(self, name: str, params: ParameterSet) -> Variable:
        """A free image's pose (:data:`~theograph.model.free_camera.POSE_PARAMETERS`: projection centre and
        rotation vector of ``R_world_camera``)."""
        from theograph.model.free_camera import POSE_PARAMETERS

        if params.specs != POSE_PARAMETERS:
            raise InputError(f"pose {name!r} needs pose parameters, got {[s.name for s in params.specs]}")
        return self._add(name, "pose", params.values, [f"{name}.{n}" for n in params.names],
                         [s.unit for s in params.specs], params.estimated_mask, params=params)

    def add_point(self, name: str, p_world, fixed: bool = False, mask=None) -> Variable:
        """A 3-D point in the world frame (m); ``fixed`` makes it a surveyed constant; ``mask`` (3,) bool
        estimates only some coordinates (e.g. a plan-only point in a 2-D network)."""
        p = np.asarray(p_world, float)
        if p.shape != (3,):
            raise InputError(f"point {name!r} needs 3 coordinates, got shape {p.shape}")
        if mask is None:
            mask = np.full(3, not fixed)
        elif fixed or np.shape(mask) != (3,):
            raise InputError(f"point {name!r}: give either fixed=True or a mask of 3 booleans, got {mask!r}")
        return self._add(name, "point", p, [f"{name}.x", f"{name}.y", f"{name}.z"], ["m"] * 3, mask)

    def add_points(self, names, p_world, fixed: bool = False) -> list[Variable]:
        """Points ``names`` (n) at ``p_world`` (n, 3) m, world frame, made at once (the points are most of a
        large problem's variables); ``fixed`` as for :meth:`add_point`."""
        p = np.asarray(p_world, float)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != len(names):
            raise InputError(f"expected ({len(names)}, 3) point coordinates, got {p.shape}")
        names = list(names)
        return self._add_many(names, "point", p, [(f"{n}.x", f"{n}.y", f"{n}.z") for n in names], ("m", "m", "m"),
                              np.full(3, not fixed), what=f"add the points {names[:3]!r}...")

    def add_readings(self, name: str, a_rad: float, e_rad: float) -> Variable:
        """Encoder readings of one image as a variable (errors in variables); pair with a prior family."""
        return self._add(name, "readings", [a_rad, e_rad], [f"{name}.A", f"{name}.E"], ["rad", "rad"],
                         np.ones(2, bool))

    def add_vector(self, name: str, values, labels=None, units=None, mask=None) -> Variable:
        values = np.asarray(values, float).reshape(-1)
        labels = labels or [f"{name}[{i}]" for i in range(values.size)]
        return self._add(name, "vector", values, labels, units or [""] * values.size,
                         np.ones(values.size, bool) if mask is None else mask)

    def add_family(self, family: FactorFamily) -> FactorFamily:
        self._check_mutable(f"add the family {getattr(family, 'name', family)!r}")
        self.families.append(family)
        self._structure = None
        return family

    def set_families(self, families) -> None:
        """Replace the problem's factor families (e.g. by re-weighted ones)."""
        self._check_mutable("replace its families")
        self.families = list(families)
        self.invalidate()

    def add_gtsam_factor(self, factor) -> None:
        """Add one of GTSAM's own nonlinear factors on this problem's point or vector variables.

        Point variables appear to GTSAM as ``Point3``, vector variables as ``Vector`` of their estimated
        components, under their key (``problem[name].key``).  They are linearised by GTSAM from Python on a
        Python-held ``Values`` (no callback into Python, no copies).
        """
        self._check_mutable("add a GTSAM factor")
        for k in factor.keys():
            if k >= len(self.variables):
                raise InputError(f"GTSAM factor refers to key {k}, which is no variable of this problem")
            v = self.variables[k]
            if v.kind not in ("point", "vector") or v.dim != v.size:
                raise InputError(f"GTSAM factors may only use fully estimated point or vector variables; "
                                 f"{v.name!r} is a {v.kind}")
        self._gtsam_factors.add(factor)
        self._structure = None

    def __getitem__(self, name: str) -> Variable:
        try:
            return self.by_name[name]
        except KeyError:
            raise InputError(f"no variable named {name!r}") from None

    # ----- values ------------------------------------------------------------------------------
    @property
    def full(self) -> np.ndarray:
        """All full parameter vectors concatenated (internal units)."""
        if self._full is None:
            self._full = np.concatenate(self._chunks) if self._chunks else np.zeros(0)
            self._chunks = []
            for v in self.variables:
                self._chunks.append(self._full[v.offset:v.offset + v.size])
        return self._full

    def value(self, name_or_var) -> np.ndarray:
        v = self[name_or_var] if isinstance(name_or_var, str) else name_or_var
        return self.full[v.offset:v.offset + v.size]

    def gather(self, variable_indices: np.ndarray, size: int) -> np.ndarray:
        """Full vectors (M, size) of the variables ``variable_indices`` (M,), all of length ``size``."""
        if self._offsets is None or self._offsets.size != len(self.variables):
            self._offsets = np.fromiter((v.offset for v in self.variables), int, len(self.variables))
        return self.full[self._offsets[variable_indices][:, None] + np.arange(size)]

    def estimated_positions(self) -> np.ndarray:
        """Positions in :attr:`full` of every estimated component, in key order."""
        return self.structure.est_positions

    def get_estimate(self) -> np.ndarray:
        return self.full[self.structure.est_positions].copy()

    def set_estimate(self, x: np.ndarray) -> None:
        self._check_mutable("set its estimate")
        self.full[self.structure.est_positions] = x

    # ----- structure -------------------------------------------------------------------------------
    @property
    def structure(self) -> _Structure:
        if self._structure is None:
            self.full  # noqa: B018  (materialise)
            self._structure = _Structure(self)
        return self._structure

    # ----- linearisation ---------------------------------------------------------------------------
    def evaluate(self, jacobians: bool = True, robust: bool = True):
        """Evaluate every family: list of (family, Linearized, weights (M,)).  A frozen snapshot cannot change,
        so its evaluations are kept (the result's covariance correction and statistics ask for the same one);
        do not modify the arrays returned."""
        cache = getattr(self, "_evaluations", None) if self.frozen else None
        if cache is not None and (jacobians, robust) in cache:
            return list(cache[(jacobians, robust)])
        out = [self._evaluate_family(fam, jacobians, robust) for fam in self.families]
        if cache is not None:
            cache[(jacobians, robust)] = out
        return list(out)

    def keep_evaluation(self, evaluated, jacobians: bool, robust: bool) -> None:
        """Where this problem is the snapshot of the problem that made ``evaluated`` at the values the
        snapshot holds (and with the same masks and families): keep it as this snapshot's own evaluation
        (its families replaced by the snapshot's), so that it is not evaluated once more."""
        if self.frozen and len(evaluated) == len(self.families):
            self._evaluations[(jacobians, robust)] = [(f, lin, w) for f, (_, lin, w) in zip(self.families, evaluated)]

    def keep_prepared(self, evaluated) -> None:
        """Keep ``evaluated`` (this problem's least-squares evaluation with Jacobians at its current values)
        for :meth:`prepared_evaluation`, with what it depends on: the values, the structure and the families."""
        self._prepared = (self.full.copy(), self.structure, tuple(self.families), evaluated)

    def prepared_evaluation(self):
        """The evaluation :meth:`keep_prepared` kept, once (it is forgotten either way), if the values, the
        structure and the families are still those it was made at; else None.  The values are compared, not
        counted: :attr:`full` and :meth:`value` are views anyone may write into.  A change inside a family
        (its sigmas, say) needs :meth:`invalidate`, as a change of its structure does."""
        kept, self._prepared = self._prepared, None
        if kept is None:
            return None
        full, structure, families, evaluated = kept
        now = self.full
        same = (structure is self._structure and len(families) == len(self.families)
                and all(a is b for a, b in zip(families, self.families)) and full.shape == now.shape
                and np.array_equal(full.view(np.uint64), now.view(np.uint64)))  # bit for bit (-0.0 is not 0.0)
        return evaluated if same else None

    def _evaluate_family(self, fam, jacobians: bool, robust: bool):
        try:
            lin = fam.evaluate(self, jacobians)
        except GeometryError as exc:
            rows, labels = exc.rows, fam.labels()
            if exc.what is None or rows is None or not len(rows) or int(rows[0]) >= len(labels):
                raise
            # name the observation (its file and line) instead of an index into the family
            if "pose" in dict(getattr(fam, "roles", ())):
                raise GeometryError(f"{fam.name}: {exc.what}, {_worst_image(fam, self, rows, labels)}") from None
            raise GeometryError(f"{fam.name}: {exc.what}, first {labels[int(rows[0])]}: the current values of the "
                                "station, mount or camera (or the image's pose) face away from it (give better starting values, or "
                                "leave the values out for calibrate to compute them)") from None
        w = np.ones(lin.residual.shape[0])
        if robust and fam.robust is not None:
            w = fam.robust.weight(np.linalg.norm(lin.residual, axis=1))
        return fam, lin, w

    def reweight(self, evaluated=None, robust: bool = True):
        """Recompute, and hold, the whitening of every reweighted family at the current values (see
        :class:`~theograph.factors.base.FactorFamily`).  With ``evaluated`` (an evaluation at these values)
        returns it with those families evaluated again under their new whitening."""
        fams = [f for f in self.families if f.reweighted]
        for f in fams:
            f.reweight(self)
        if fams:
            self._prepared = None  # an evaluation kept by prepare has the whitening before this one
        if evaluated is None or not fams:
            return evaluated
        return [self._evaluate_family(fam, bool(lin.slots), robust) if fam.reweighted else (fam, lin, w)
                for fam, lin, w in evaluated]

    def cost(self, evaluated=None, robust: bool = True) -> float:
        """Half the sum of (robustified) squared whitened residuals, plus GTSAM factors' error."""
        evaluated = evaluated if evaluated is not None else self.evaluate(jacobians=False, robust=robust)
        total = 0.0
        for fam, lin, _ in evaluated:
            sq = np.sum(lin.residual**2, axis=1)
            if robust and fam.robust is not None:
                total += float(np.sum(fam.robust.rho(np.sqrt(sq))))
            else:
                total += 0.5 * float(np.sum(sq))
        if self._gtsam_factors.size():
            total += self._gtsam_factors.error(self.gtsam_values())
        return total

    def gtsam_values(self) -> gtsam.Values:
        vals = gtsam.Values()
        keys = set()
        for i in range(self._gtsam_factors.size()):
            keys.update(self._gtsam_factors.at(i).keys())
        for k in keys:
            v = self.variables[k]
            x = self.value(v).copy()
            if v.kind == "point":
                vals.insert(k, gtsam.Point3(x))
            else:
                vals.insert(k, x)
        return vals

    def linear_system(self, evaluated) -> LinearSystem:
        """The evaluated families as one linear system, ready to be emitted to GTSAM (with damping)."""
        return LinearSystem(self, evaluated)

    def variable_description(self, key: int) -> str:
        """Words for the variable with GTSAM key ``key``: its name, kind and estimated components."""
        if not 0 <= key < len(self.variables):
            return f"key {key}"
        v = self.variables[key]
        est = ", ".join(v.estimated_labels()) or "no estimated component"
        return f"{v.kind} {v.name!r} ({est})"

    def linear_graph(self, evaluated, scaled: bool = False) -> gtsam.GaussianFactorGraph:
        """The undamped GTSAM linear factor graph of the evaluated families (and GTSAM factors), in the
        problem's own units unless ``scaled`` (see :class:`LinearSystem`)."""
        return LinearSystem(self, evaluated, scaled=scaled).graph(0.0)


_NEAR_VARIABLE = re.compile(r"near\s+variable\s+(\d+)")


def _worst_image(family, problem: Problem, rows, labels: list[str]) -> str:
    """Where the observations ``rows`` of a family of free images (its role ``pose``) have their points behind
    the camera, the image with the most of them first (one wrong pose puts many of its points there, and a few
    of its neighbours' that started outward from it): the words after the count of the error."""
    rows = np.asarray(rows, int)
    image = np.asarray(family.role_names(problem, "pose"))
    names, counts = np.unique(image[rows], return_counts=True)
    order = np.argsort(-counts, kind="stable")
    worst = str(names[order[0]])
    first = int(rows[image[rows] == worst][0])
    others = ", ".join(f"{names[k]} ({counts[k]})" for k in order[1:6]) + (", ..." if len(order) > 6 else "")
    return (f"most in image {worst} ({counts[order[0]]} of its {int(np.count_nonzero(image == worst))}), first "
            f"{labels[first]}{f'; also in {others}' if others else ''}: the current pose of image {worst} faces away "
            "from its points (check its row of [poses] if it has one, or leave it out for calibrate to start it "
            "from the images)")


@contextlib.contextmanager
def gtsam_errors(problem: Problem, doing: str):
    """Turn GTSAM's indeterminate-system error, raised while ``doing`` something with ``problem``'s linear
    system, into an :class:`IndeterminateError` that names the variable GTSAM was eliminating.

    This is the one place where GTSAM's error is recognised (by its message: the Python wrapper raises a
    plain ``RuntimeError``)."""
    try:
        yield
    except RuntimeError as exc:
        text = str(exc)
        if "ndetermin" not in text:
            raise
        m = _NEAR_VARIABLE.search(text)
        key = int(m.group(1)) if m else None
        name = problem.variables[key].name if key is not None and key < len(problem.variables) else None
        where = f" near {problem.variable_description(key)}" if key is not None else ""
        raise IndeterminateError(
            f"the linear system is indeterminate{where} while {doing}: the observations do not determine "
            f"it, or determine it too poorly to solve; fix it, give it a prior, or add observations "
            f"(the observability report says which combinations are weak)", name) from None


def _ordering(keys) -> gtsam.Ordering:
    o = gtsam.Ordering()
    for k in keys:
        o.push_back(int(k))
    return o


class _Structure:
    """Everything about a problem that does not change between iterations: keys, ordering, groups."""

    def __init__(self, problem: Problem):
        self.problem = problem
        vs = problem.variables
        # the variables' vectors lie back to back in Problem.full, in variable order
        masks = np.concatenate([v.mask for v in vs]) if vs else np.zeros(0, bool)
        sizes = np.array([v.size for v in vs], int)
        self.dims = np.bincount(np.repeat(np.arange(len(vs)), sizes)[masks], minlength=len(vs)).astype(int)
        self.est_offset = np.concatenate([[0], np.cumsum(self.dims)])[:-1]
        self.n_estimated = int(self.dims.sum())
        self.est_positions = np.flatnonzero(masks)
        rank = np.array([KIND_ORDER[v.kind] for v in vs], int)
        self.is_point = rank == KIND_ORDER["point"]  # (n_variables,) bool
        active = np.flatnonzero(self.dims > 0)
        self.ordering_keys = active[np.lexsort((active, rank[active]))].tolist()
        is_point = rank[self.ordering_keys] == KIND_ORDER["point"] if vs else np.zeros(0, bool)
        self.point_ordering = _ordering(k for k, p in zip(self.ordering_keys, is_point) if p)
        self.rest_ordering = _ordering(k for k, p in zip(self.ordering_keys, is_point) if not p)
        self.ordering = _ordering(self.ordering_keys)
        self._layouts: dict = {}
        self._point_blocks: dict = {}
        self._unit = {}
        self._labels: dict = {}

    def components(self, keys) -> np.ndarray:
        """Positions (n,) in the estimate vector of every estimated component of the variables ``keys``,
        in that order."""
        keys = np.asarray(keys, int)
        d = self.dims[keys]
        return np.repeat(self.est_offset[keys] - (np.cumsum(d) - d), d) + np.arange(int(d.sum()))

    def estimated_labels(self, keys) -> tuple[list[str], list[str]]:
        """Labels and units (n each) of the estimated components of the variables ``keys``, in that order
        (made once per key tuple)."""
        k = tuple(int(i) for i in keys)
        hit = self._labels.get(k)
        if hit is None:
            vs = self.problem.variables
            hit = self._labels[k] = ([lab for i in k for lab in vs[i].estimated_labels()],
                                     [u for i in k for u, m in zip(vs[i].units, vs[i].mask) if m])
        return list(hit[0]), list(hit[1])

    def unit_model(self, rows: int):
        m = self._unit.get(rows)
        if m is None:
            m = self._unit[rows] = gtsam.noiseModel.Unit.Create(rows)
        return m

    def point_blocks(self, evaluated):
        """The :class:`~theograph.schur.PointBlocks` of ``evaluated`` (None where the points cannot be
        eliminated in numpy), made once per evaluation shape."""
        sig = self._signature(evaluated)
        if sig not in self._point_blocks:
            self._point_blocks[sig] = point_blocks(self, evaluated)
        return self._point_blocks[sig]

    @staticmethod
    def _signature(evaluated) -> tuple:
        return tuple((id(f), lin.residual.shape, tuple(None if J is None else J.shape[2] for _, J in lin.slots))
                     for f, lin, _ in evaluated)

    def layout(self, evaluated) -> _Layout:
        sig = self._signature(evaluated)
        lay = self._layouts.get(sig)
        if lay is None:
            lay = self._layouts[sig] = _Layout(self, evaluated)
        return lay


CHUNK_NEIGHBOURS = 2  # at most this many distinct other-variable sets per emitted factor (see _Layout)


class _Layout:
    """Where every whitened Jacobian entry goes in the emitted GTSAM factors (fixed across iterations).

    Rows of all families are grouped by their *anchor*: the variable eliminated first among those they
    touch (a point before readings before stations and cameras), and within an anchor into chunks over at
    most ``CHUNK_NEIGHBOURS`` distinct sets of other variables (:meth:`_chunks`).  Each group becomes one
    GTSAM factor over the union of its rows' variables; the anchor's Marquardt damping rows are appended to
    its first group.  All groups live back to back in one flat array, each column-major as GTSAM stores
    it, filled per iteration by vectorised scatters.
    """

    def __init__(self, st: _Structure, evaluated):
        vs = st.problem.variables
        n = len(vs)
        rank = np.array([KIND_ORDER[v.kind] for v in vs], int)
        dims = st.dims
        fam_K, fam_m = [], []
        anchors, fams, rows = [], [], []
        for f, (_, lin, _) in enumerate(evaluated):
            M, m = lin.residual.shape
            if lin.slots:
                K = np.stack([np.asarray(vi, int) for vi, _ in lin.slots], axis=1)
                K = np.where((K >= 0) & (dims[np.maximum(K, 0)] > 0), K, -1)
            else:
                K = np.full((M, 0), -1)
            fam_K.append(K)
            fam_m.append(m)
            if K.shape[1]:
                score = np.where(K >= 0, rank[np.maximum(K, 0)] * (n + 1) + K, np.iinfo(np.int64).max)
                j = np.argmin(score, axis=1)
                anc = K[np.arange(M), j]
            else:
                anc = np.full(M, -1)
            anchors.append(anc)
            fams.append(np.full(M, f))
            rows.append(np.arange(M))
        A = np.concatenate(anchors) if anchors else np.zeros(0, int)
        F = np.concatenate(fams) if fams else np.zeros(0, int)
        R = np.concatenate(rows) if rows else np.zeros(0, int)
        chunk = self._chunks(fam_K, anchors, A, n)
        keep = np.flatnonzero(A >= 0)
        code = A * (chunk.max(initial=0) + 1) + chunk
        order = keep[np.lexsort((R[keep], F[keep], code[keep]))]
        A_s, F_s, R_s = A[order], F[order], R[order]
        _, g_start = np.unique(code[order], return_index=True)
        group_anchor = A_s[g_start]
        first_chunk = chunk[order][g_start] == 0  # the anchor's damping rows go there
        G = group_anchor.size
        g_of = np.repeat(np.arange(G), np.diff(np.concatenate([g_start, [A_s.size]])))
        m_of = np.array(fam_m, int)[F_s] if F_s.size else np.zeros(0, int)
        # (group, key) pairs of every active slot entry
        ent_group = [np.full(len(a), -1) for a in anchors]
        ent_rowoff = [np.zeros(len(a), int) for a in anchors]
        cum = np.cumsum(m_of) - m_of
        g_row0 = cum[g_start] if G else np.zeros(0, int)
        for f in range(len(anchors)):
            sel = F_s == f
            ent_group[f][R_s[sel]] = g_of[sel]
            ent_rowoff[f][R_s[sel]] = cum[sel] - g_row0[g_of[sel]]
        pg, pk = [np.arange(G)], [group_anchor]
        for f, K in enumerate(fam_K):
            for s in range(K.shape[1]):
                ok = (K[:, s] >= 0) & (ent_group[f] >= 0)
                pg.append(ent_group[f][ok])
                pk.append(K[ok, s])
        pg = np.concatenate(pg)
        pk = np.concatenate(pk)
        code = np.unique(pg.astype(np.int64) * (n + 1) + pk)
        ug, uk = code // (n + 1), code % (n + 1)
        not_anchor = (uk != group_anchor[ug]).astype(int)
        o = np.lexsort((uk, rank[uk], not_anchor, ug))
        ug, uk = ug[o], uk[o]
        d = dims[uk]
        csum = np.cumsum(d) - d
        first = np.searchsorted(ug, np.arange(G))
        coloff_sorted = csum - csum[first[ug]]
        code_sorted_by_code = ug.astype(np.int64) * (n + 1) + uk
        lookup_order = np.argsort(code_sorted_by_code)
        lookup_codes = code_sorted_by_code[lookup_order]
        lookup_col = coloff_sorted[lookup_order]

        def col_of(g, k):
            return lookup_col[np.searchsorted(lookup_codes, g.astype(np.int64) * (n + 1) + k)]

        ncols = np.bincount(ug, weights=d, minlength=G).astype(int) + 1
        data_rows = np.bincount(g_of, weights=m_of, minlength=G).astype(int)
        damp_rows = dims[group_anchor] * first_chunk if G else np.zeros(0, int)
        nrows = data_rows + damp_rows
        sizes = nrows * ncols
        base = np.concatenate([[0], np.cumsum(sizes)])
        self.total = int(base[-1])
        # per family and slot: flat positions of J entries; per family: positions of b
        self.slot_index = []
        self.b_index = []
        for f, K in enumerate(fam_K):
            M, m = K.shape[0], fam_m[f]
            g = ent_group[f]
            okrow = g >= 0
            gg = np.where(okrow, g, 0)
            # Each group's block is stored column-major (as GTSAM stores it): (row r, column c) of group g
            # is at base[g] + c * nrows[g] + r.
            rowpos = base[gg] + ent_rowoff[f]  # the entry's first row in column 0
            ii = np.arange(m)
            self.b_index.append((np.flatnonzero(okrow),
                                 rowpos[okrow, None] + ii[None, :] + ((ncols - 1) * nrows)[gg][okrow, None]))
            per_slot = []
            for s in range(K.shape[1]):
                ks = K[:, s]
                act = (ks >= 0) & okrow
                if not np.any(act):
                    per_slot.append(None)
                    continue
                dmax = int(dims[ks[act]].max())
                gather = np.zeros((M, dmax), int)
                valid = np.zeros((M, dmax), bool)
                est = np.zeros((M, dmax), int)
                kact = ks[act]
                masks = {}  # variables of one slot may have different masks
                for k in np.unique(kact):
                    key = vs[k].mask.tobytes()
                    masks.setdefault(key, []).append(k)
                for _, ks_same in masks.items():
                    cols = np.flatnonzero(vs[ks_same[0]].mask)
                    rsel = act & np.isin(ks, ks_same)
                    gather[rsel, :cols.size] = cols
                    valid[rsel, :cols.size] = True
                    est[rsel, :cols.size] = st.est_offset[ks[rsel]][:, None] + np.arange(cols.size)
                coff = np.zeros(M, int)
                coff[act] = col_of(g[act], ks[act])
                pos = (rowpos[:, None, None] + ii[None, :, None]
                       + (coff[:, None, None] + np.arange(dmax)[None, None, :]) * nrows[gg][:, None, None])
                vmask = np.broadcast_to(valid[:, None, :], (M, m, dmax))
                # the common case: every observation uses the slot, with the same estimated columns
                uniform = gather[0].copy() if len(masks) == 1 and valid.all() else None
                per_slot.append((gather, valid, est, pos[vmask], vmask, uniform))
            self.slot_index.append(per_slot)
        # damping rows of each anchor: its dims[a] last rows, on its own columns (which come first)
        da = damp_rows
        gi = np.repeat(np.arange(G), da)
        t = np.arange(gi.size) - np.repeat(np.cumsum(da) - da, da)
        self.damp_pos = (base[:-1][gi] + (nrows[gi] - da[gi] + t) + t * nrows[gi]).astype(int)
        self.damp_est = (st.est_offset[group_anchor][gi] + t).astype(int)
        anchored = np.zeros(n, bool)
        anchored[group_anchor] = True
        self.unanchored = [int(k) for k in np.flatnonzero((dims > 0) & ~anchored)]
        self.emitted = None  # GTSAM factors refilled in place (LinearSystem.emitted) and who filled them
        self.variable_index = None  # GTSAM's variable index of the refilled graph
        self.emitted_by = None
        self.damped = False  # whether the unanchored variables' damping factors hold non-zero values
        # per group: (start, rows, cols, keys, block widths with the right-hand side's 1)
        keys, widths = uk.tolist(), d.tolist()
        ends = np.append(first[1:], ug.size).tolist() if G else []
        self.groups = [(b, r, c, keys[f:e], widths[f:e] + [1])
                       for b, r, c, f, e in zip(base[:-1].tolist(), nrows.tolist(), ncols.tolist(),
                                                first.tolist(), ends)]

    @staticmethod
    def _chunks(fam_K, anchors, A, n) -> np.ndarray:
        """Per row (concatenated over families): which factor of its anchor it goes to.

        A point seen from ten stations as one factor over eleven variables makes GTSAM's elimination
        multiply the zero blocks between stations too; cut into factors over the point and at most
        ``CHUNK_NEIGHBOURS`` distinct sets of other variables, it costs less to eliminate (measured in
        bench/factors.py) and, refilled in place, nothing extra to emit.
        """
        if not A.size:
            return np.zeros(0, int)
        S = max((K.shape[1] for K in fam_K), default=0)
        other = np.full((A.size, max(S, 1)), -1)
        r0 = 0
        for K, anc in zip(fam_K, anchors):
            M = K.shape[0]
            if K.shape[1]:
                other[r0:r0 + M, :K.shape[1]] = np.where(K == anc[:, None], -1, K)
            r0 += M
        other.sort(axis=1)
        sig = np.zeros(A.size, np.int64)
        for col in other.T:  # relabel column by column: dense ids, no overflow for any number of slots
            _, sig = np.unique(sig * (n + 1) + (col + 1), return_inverse=True)
            sig = sig.reshape(-1).astype(np.int64)
        n_sig = int(sig.max()) + 1
        upair, inv = np.unique(A.astype(np.int64) * n_sig + sig, return_inverse=True)
        anchor = upair // n_sig
        rank = np.arange(upair.size) - np.searchsorted(anchor, anchor)  # rank of the set within its anchor
        return (rank // CHUNK_NEIGHBOURS)[inv.reshape(-1)]


def _augmented_view(factor):
    """A flat writeable view (rows * cols,) of a GTSAM factor's whole ``[A | b]``, column-major, when GTSAM
    keeps it in one block (its VerticalBlockMatrix: b is the column after A); else the ``(getA(), getb())``
    views."""
    A, b = factor.getA(), factor.getb()
    item = A.itemsize
    start = A.__array_interface__["data"][0]
    if (A.flags.f_contiguous and b.flags.c_contiguous and b.strides == (item,)
            and b.__array_interface__["data"][0] == start + A.size * item):
        return np.asarray(_Memory(start, A.size + b.size, A.dtype.str, factor))
    return A, b


class _Memory:
    """GTSAM-owned doubles as a numpy array; holds the factor, so the memory outlives the array."""

    __slots__ = ("__array_interface__", "owner")

    def __init__(self, address: int, size: int, typestr: str, owner):
        self.__array_interface__ = {"data": (address, False), "shape": (size,), "typestr": typestr, "version": 3}
        self.owner = owner


def _accumulate_gtsam(linear: gtsam.GaussianFactorGraph, st: _Structure, diag: np.ndarray,
                      grad: np.ndarray) -> None:
    """Add GTSAM's own linearised factors to the diagonal of ``J^T J`` and to the gradient ``J^T r``
    (both (n_estimated,), key order): what damping, scaling and the predicted decrease need of them."""
    keys = set()
    for i in range(linear.size()):
        f = linear.at(i)
        keys.update(f.keys())
        diag[st.components(list(f.keys()))] += np.diag(f.information())
    g = linear.gradientAtZero()  # -A^T b = J^T r: GTSAM's b is minus the whitened residual
    for k in keys:
        grad[st.components([k])] += g.at(k)


class LinearSystem:
    """One linearisation of a problem: the filled factor layout and the diagonal of J^T J.

    The columns are scaled to unit norm (Jacobi scaling, ``scale`` (n_estimated,)): GTSAM then works on
    ``J S`` with ``S = diag(scale)``, whose pivots are all of one size even where the parameters' units are
    not (pixels of focal length beside radians of mount angle), so its Cholesky elimination does not take a
    well-determined but badly scaled problem for an indeterminate one.  Solutions and covariances from
    the emitted graph are in scaled units: ``delta = scale * delta_scaled``, ``cov = S cov_scaled S``.
    """

    def __init__(self, problem: Problem, evaluated, scaled: bool = True):
        self.problem = problem
        self.structure = problem.structure
        self._evaluated = evaluated
        self._layout = None
        self._Ab = None
        self._gtsam_lin = None
        self._points_eliminated = None
        self._reduced = None
        self._elimination = None  # the undamped elimination of the points in numpy, once made
        # Where every observation touches at most one point, the points are eliminated in numpy
        # (theograph.schur) and GTSAM's factors are made only if a fallback needs them.
        # A family of a few rows over every variable (a free network's inner constraints) is a border
        # beside the point blocks (theograph.bordered).
        data, self.border = bordered.split(problem, evaluated) if scaled else (evaluated, None)
        self.blocks = self.structure.point_blocks(data) if scaled else None
        if self.blocks is not None:
            self._assemble_blocks(data)
        else:
            self.border = None
            self._fill(evaluated, scaled)

    def _assemble_blocks(self, evaluated) -> None:
        pb, st = self.blocks, self.structure
        Hpp, gp, Hpr, Hrr, gr = pb.assemble(evaluated)
        diag = np.zeros(st.n_estimated)
        grad = np.zeros(st.n_estimated)
        diag[pb.point_est] = np.einsum("pii->pi", Hpp)
        diag[pb.rest_est] = np.diag(Hrr)
        grad[pb.point_est] = gp
        grad[pb.rest_est] = gr
        if self.border is not None:
            diag += np.sum(self.border.V**2, axis=1)
            grad += self.border.V @ self.border.r
            gp, gr = grad[pb.point_est], grad[pb.rest_est]
        self.diag, self.gradient = diag, grad
        self.scale = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 1.0)
        self.scaled_diag = diag * self.scale**2
        sp, sr = self.scale[pb.point_est], self.scale[pb.rest_est]
        self._H = (Hpp * sp[:, :, None] * sp[:, None, :], Hpr * sp[:, :, None] * np.append(sr, 0.0)[pb.cols][:, None, :],
                   Hrr * sr[:, None] * sr[None, :])
        self._b = (-gp * sp, -gr * sr)  # GTSAM's right-hand side: minus the scaled gradient
        if self.border is not None:
            Vs = self.border.V * self.scale[:, None]
            self._V = (Vs[pb.point_est], Vs[pb.rest_est])
            Vp = self.border.V[pb.point_est]
            Hpp = Hpp + np.einsum("pak,pbk->pab", Vp, Vp)  # the points' information includes the border's
        self._Hpp = Hpp

    def point_information(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the points are eliminated in numpy: the points' keys (P,) and their unscaled 3x3
        information blocks (P, 3, 3), as :func:`theograph.observability.point_information` gives them."""
        return np.flatnonzero(self.blocks.pnum >= 0), self._Hpp

    @property
    def layout(self) -> _Layout:
        if self._layout is None:
            self._fill(self._evaluated, True, self.scale)
        return self._layout

    @property
    def Ab(self) -> np.ndarray:
        if self._Ab is None:
            self._fill(self._evaluated, True, self.scale)
        return self._Ab

    def _fill(self, evaluated, scaled: bool, scale: np.ndarray | None = None) -> None:
        """Fill the GTSAM factor layout; without ``scale`` also the diagonal, the gradient and the scale."""
        problem = self.problem
        st = self.structure
        lay = self._layout = st.layout(evaluated)
        Ab = np.zeros(lay.total)
        diag = np.zeros(st.n_estimated)
        grad = np.zeros(st.n_estimated)  # J^T r of the whitened (weighted) rows
        filled = []
        for f, (fam, lin, w) in enumerate(evaluated):
            weighted = not np.all(w == 1.0)
            sw = np.sqrt(w)
            rows, bpos = lay.b_index[f]
            rw = lin.residual * sw[:, None] if weighted else lin.residual
            if rows.size:
                Ab[bpos] = -(rw if rows.size == rw.shape[0] else rw[rows])
            for (_, J), sl in zip(lin.slots, lay.slot_index[f]):
                if sl is None or J is None:
                    continue
                gather, valid, est, pos, vmask, uniform = sl
                if uniform is not None:
                    Js = J[:, :, uniform]
                else:
                    Js = np.take_along_axis(J, gather[:, None, :], axis=2)
                if weighted:
                    Js = Js * sw[:, None, None]
                filled.append((Js, est, pos, None if uniform is not None else vmask))
                sq = np.einsum("nmk,nmk->nk", Js, Js)
                jr = np.einsum("nmk,nm->nk", Js, rw)
                if uniform is not None:
                    diag += np.bincount(est.ravel(), weights=sq.ravel(), minlength=st.n_estimated)
                    grad += np.bincount(est.ravel(), weights=jr.ravel(), minlength=st.n_estimated)
                else:
                    diag += np.bincount(est[valid], weights=sq[valid], minlength=st.n_estimated)
                    grad += np.bincount(est[valid], weights=jr[valid], minlength=st.n_estimated)
        if scale is None and problem.has_gtsam_factors:
            self._gtsam_lin = problem.linearized_gtsam_factors()
            _accumulate_gtsam(self._gtsam_lin, st, diag, grad)
            scaled = False  # GTSAM's own factors are linearised unscaled
        if scale is None:
            self.diag = diag
            self.gradient = grad
            if scaled:
                self.scale = np.where(diag > 0, 1.0 / np.sqrt(np.where(diag > 0, diag, 1.0)), 1.0)
            else:
                self.scale = np.ones(st.n_estimated)
            self.scaled_diag = diag * self.scale**2
        for Js, est, pos, vmask in filled:
            v = Js * self.scale[est][:, None, :] if scaled else Js
            Ab[pos] = v.ravel() if vmask is None else v[vmask]
        self._Ab = Ab

    def eliminate_points(self) -> gtsam.GaussianFactorGraph:
        """Eliminate every point variable from the undamped graph (GTSAM): the remaining graph on the other
        variables (scaled columns).  The elimination is kept, so that :meth:`solve` finishes the undamped
        step from it by back-substitution instead of eliminating the points a second time."""
        self._points_eliminated = self._eliminate_points(0.0)
        self._reduced = None
        return self._points_eliminated[1]

    def _eliminate_points(self, lam: float):
        """GTSAM's sequential elimination of the points from the emitted graph: (Bayes net, remaining graph).
        The refilled graph keeps its structure, so its variable index is made once (GTSAM would make it at
        every elimination: ~10 % of one at 1e3 observations)."""
        gfg = self.emitted(lam)
        index = None if self._gtsam_lin is not None else self.layout.variable_index
        with gtsam_errors(self.problem, "eliminating the points"):
            return gfg.eliminatePartialSequential(self.structure.point_ordering, variableIndex=index)

    def reduced_normal_equations(self, ordering: gtsam.Ordering) -> tuple[np.ndarray, np.ndarray]:
        """The points eliminated (:meth:`eliminate_points`), the dense normal equations ``(H (n, n),
        eta (n,))`` (scaled columns) of the remaining variables, all of them in the order ``ordering``.

        Kept (the arrays returned are the ones kept: do not modify them): the observability analysis
        factors ``H`` anyway, and :meth:`solve`'s undamped step then solves them by one dense Cholesky
        (a few times cheaper at 120 parameters) instead of eliminating the remaining graph once more."""
        keys = [ordering.at(i) for i in range(ordering.size())]
        st = self.structure
        rest = set(np.flatnonzero(~st.is_point & (st.dims > 0)).tolist())
        if set(keys) != rest or len(keys) != len(rest):
            raise ValueError(f"the ordering must hold every estimated variable that is not a point once; "
                             f"got keys {sorted(keys)}, expected {sorted(rest)}")
        if self.blocks is not None:
            try:
                _, _, _, S, rhs, _ = self._block_elimination(0.0)
            except NotEliminable:
                pass
            else:
                pos = np.concatenate([self.blocks.rest_off[k] + np.arange(st.dims[k]) for k in keys])
                if np.array_equal(pos, np.arange(pos.size)):  # the blocks' own order
                    return S, rhs
                return S[np.ix_(pos, pos)], rhs[pos]
        H, eta = self.eliminate_points().hessian(ordering)
        self._reduced = (keys, H, eta)
        return H, eta

    def _block_elimination(self, lam: float):
        """The points eliminated in numpy (:meth:`theograph.schur.PointBlocks.eliminate`) from the system
        damped by ``lam * diag(J^T J)``, with the border's unknowns (:mod:`theograph.bordered`) eliminated
        too: ``(L^-1, T, y, S, rhs, Bordered or None)``; the undamped one is kept."""
        if lam == 0.0 and self._elimination is not None:
            return self._elimination
        pb = self.blocks
        Hpp, Hpr, Hrr = self._H
        if lam > 0:
            d = self.scaled_diag
            damp = lam * np.maximum(d, 1e-12 * max(float(np.max(d, initial=0.0)), 1e-300))
            Hpp = Hpp + damp[pb.point_est][:, :, None] * np.eye(3)
            Hrr = Hrr + np.diag(damp[pb.rest_est])
        out = pb.eliminate(Hpp, Hpr, Hrr, *self._b)
        out = bordered.eliminate(pb, out, *self._V) if self.border is not None else (*out, None)
        if lam == 0.0:
            self._elimination = out
        return out

    def _solve_blocks(self, lam: float) -> np.ndarray:
        import scipy.linalg  # the point-block path's; a network solved by GTSAM never needs it

        pb = self.blocks
        Linv, T, y, S, rhs, bd = self._block_elimination(lam)
        # LAPACK's solve directly: scipy's cho_solve checks its arguments for ~40 us a call
        x_r = scipy.linalg.lapack.dpotrs(schur_cholesky(S), rhs, lower=0)[0] if pb.n_r else np.zeros(0)
        x = np.empty(self.structure.n_estimated)
        x[pb.point_est] = pb.back_substitute(Linv, T, y if bd is None else bd.y(y, x_r), x_r)
        x[pb.rest_est] = x_r
        return self.unscale(x)

    def block_covariance(self) -> BlockCovariance:
        """The covariances (scaled columns) from the undamped elimination of the points in numpy; raises
        :class:`~theograph.schur.NotEliminable` where it cannot be made (the caller asks GTSAM)."""
        import scipy.linalg

        elimination = self._block_elimination(0.0)
        if elimination[5] is not None:
            return bordered.covariance(self.blocks, elimination, self.structure.dims)
        Linv, T, _, S, _, _ = elimination
        n_r = self.blocks.n_r
        C_rr = scipy.linalg.cho_solve((schur_cholesky(S), False), np.eye(n_r)) if n_r else np.zeros((0, 0))
        return BlockCovariance(self.blocks, Linv, T, C_rr, self.structure.dims)

    def _reduced_solution(self) -> gtsam.VectorValues | None:
        """The solution of the kept reduced normal equations, or None where GTSAM's elimination should
        decide: not positive definite, or conditioned worse than 1e8 (a Cholesky factor of the normal
        equations keeps fewer digits there than GTSAM's QR of the remaining Jacobian factors)."""
        keys, H, eta = self._reduced
        with single_threaded():
            L_inv = dense.cholesky_inverse(H)
            if L_inv is None or dense.rcond(H, L_inv) < RCOND_MIN:
                return None
            x = L_inv.T @ (L_inv @ eta)
        dims = self.structure.dims[keys]
        out = gtsam.VectorValues()
        for k, o, d in zip(keys, np.cumsum(dims) - dims, dims):
            out.insert(k, x[o:o + d])
        return out

    def solve(self, lam: float = 0.0) -> np.ndarray:
        """The step (n_estimated,) in the problem's own units and key order: Gauss-Newton for ``lam == 0``,
        else damped by ``lam * diag(J^T J)``.  Raises :class:`IndeterminateError` where GTSAM finds the
        system indeterminate."""
        with gtsam_errors(self.problem, "solving for a step"):
            return self._solve(lam)

    def _solve(self, lam: float) -> np.ndarray:
        st = self.structure
        if self.blocks is not None:
            try:
                return self._solve_blocks(lam)
            except NotEliminable:
                pass  # GTSAM's elimination decides (QR of the factors; it names what is indeterminate)
        if not st.point_ordering.size():
            return self.unscale(self.emitted(lam).optimize(st.ordering).vector())
        rest = None
        if lam == 0.0 and self._points_eliminated is not None:
            bayes_net, remaining = self._points_eliminated  # the conditionals own their numbers
            if self._reduced is not None:
                rest = self._reduced_solution()
            if rest is None and self.layout.emitted_by is not self:
                self.emitted(0.0)  # the remaining graph may share factors that do not touch a point
        else:
            # Points first by sequential elimination, then the rest: ~10 % faster than one multifrontal
            # pass over the same ordering (bench/factors.py problems, 1e3 and 1e4 observations).
            bayes_net, remaining = self._eliminate_points(lam)
        if rest is None:
            rest = remaining.optimize(st.rest_ordering)
        return self.unscale(bayes_net.optimize(rest).vector())

    def predicted_decrease(self, delta: np.ndarray, lam: float = 0.0) -> float | None:
        """The cost decrease the linear model predicts for the step ``delta`` that :meth:`solve` returned
        for ``lam``: ``g.d - d.H.d / 2`` with ``(H + lam diag H) d = g``, ``g = -J^T r``."""
        return 0.5 * float(-self.gradient @ delta + lam * np.sum(self.diag * delta**2))

    def unscale(self, delta_scaled: np.ndarray) -> np.ndarray:
        """A solution of the emitted graph (key order) in the problem's own units."""
        return delta_scaled * self.scale

    def unscale_covariance(self, key: int, cov_scaled: np.ndarray) -> np.ndarray:
        st = self.structure
        o = st.est_offset[key]
        s = self.scale[o:o + st.dims[key]]
        return cov_scaled * s[:, None] * s[None, :]

    def _damping(self, lam: float) -> list[tuple[int, np.ndarray]]:
        """Write the anchors' Marquardt rows ``sqrt(lam * diag)`` into the layout; return the other
        damped variables' (key, diagonal (d,)), all zero for ``lam == 0``."""
        st, lay = self.structure, self.layout
        d = self.scaled_diag
        floor = 1e-12 * max(float(np.max(d, initial=0.0)), 1e-300)
        self.Ab[lay.damp_pos] = np.sqrt(lam * np.maximum(d[lay.damp_est], floor)) if lam > 0 else 0.0
        out = []
        for k in lay.unanchored:
            o, dk = st.est_offset[k], st.dims[k]
            out.append((k, np.sqrt(lam * np.maximum(d[o:o + dk], floor)) if lam > 0 else np.zeros(dk)))
        return out

    def _factors(self, damping) -> list:
        """New GTSAM factors of the layout's groups (and of the damped unanchored variables)."""
        st, lay = self.structure, self.layout
        Ab, unit = self.Ab, st.unit_model
        out = []
        for start, nr, nc, keys, widths in lay.groups:
            blk = Ab[start:start + nr * nc].reshape(nc, nr).T
            nk = len(keys)
            if nk == 1:
                out.append(gtsam.JacobianFactor(keys[0], blk[:, :-1], blk[:, -1], unit(nr)))
            elif nk == 2:
                d0 = widths[0]
                out.append(gtsam.JacobianFactor(keys[0], blk[:, :d0], keys[1], blk[:, d0:-1], blk[:, -1], unit(nr)))
            elif nk == 3:
                d0, d1 = widths[0], widths[0] + widths[1]
                out.append(gtsam.JacobianFactor(keys[0], blk[:, :d0], keys[1], blk[:, d0:d1], keys[2], blk[:, d1:-1],
                                                blk[:, -1], unit(nr)))
            else:
                # Any number of keys: a GaussianConditional is a JacobianFactor with an explicit block layout.
                out.append(gtsam.GaussianConditional(keys, 1, gtsam.VerticalBlockMatrix(widths, blk)))
        for k, a in damping:
            out.append(gtsam.JacobianFactor(k, np.diag(a), np.zeros(a.size), unit(a.size)))
        return out

    def graph(self, lam: float = 0.0) -> gtsam.GaussianFactorGraph:
        """A new GTSAM linear factor graph (scaled columns) with Marquardt damping ``lam * diag(J^T J)``."""
        gfg = gtsam.GaussianFactorGraph()
        for f in self._factors([(k, a) for k, a in self._damping(lam) if lam > 0]):
            gfg.push_back(f)
        if self._gtsam_lin is not None:
            gfg.push_back(self._gtsam_lin)
        return gfg

    def emitted(self, lam: float = 0.0) -> gtsam.GaussianFactorGraph:
        """The graph of :meth:`graph` for immediate use (solve or eliminate it now, keep no reference).

        Its factors are made once per layout and refilled in place through GTSAM's writeable ``getA()`` and
        ``getb()`` views, which saves making a thousand small GTSAM objects per iteration; the next system of
        the same layout that is emitted overwrites them.
        """
        if self._gtsam_lin is not None:
            return self.graph(lam)  # GTSAM's own factors are new objects at every linearisation
        lay = self.layout
        damping = self._damping(lam)
        if lay.emitted is None:
            factors = self._factors(damping)
            gfg = gtsam.GaussianFactorGraph()
            for f in factors:
                gfg.push_back(f)
            # The refill copies from a staging copy of Ab whose slices are made once, here.
            stage = np.empty(lay.total)
            flat, split = [], []
            for (start, nr, nc, _, _), f in zip(lay.groups, factors):
                view = _augmented_view(f)
                if isinstance(view, tuple):
                    blk = stage[start:start + nr * nc].reshape(nc, nr).T
                    split.append((view[0], blk[:, :-1], view[1], blk[:, -1]))
                else:
                    flat.append((view, stage[start:start + nr * nc]))
            lay.emitted = (gfg, factors, stage, flat, split, [f.getA() for f in factors[len(lay.groups):]])
            lay.variable_index = gtsam.VariableIndex(gfg)
        else:
            gfg, _, stage, flat, split, damping_views = lay.emitted
            stage[:] = self.Ab
            for view, source in flat:
                view[...] = source
            for A, A_source, b, b_source in split:
                A[...] = A_source
                b[...] = b_source
            if lam > 0 or lay.damped:
                for (_, a), A in zip(damping, damping_views):
                    np.fill_diagonal(A, a)
        lay.damped = lam > 0
        lay.emitted_by = self
        return gfg
