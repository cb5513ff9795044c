"""A project's targets intersected epoch by epoch with a calibration: ``theograph intersect`` and the demo.

The project's ``role = "intersection"`` image and sighting files are grouped into *target-epochs* (one
target at one epoch), each intersected from the stations that see it by the batched forward intersection
:func:`theograph.intersection.intersect` (all target-epochs in one vectorised Gauss-Newton), with the
calibration's uncertainty neglected or propagated.  The result is one dictionary (schema
``theograph.result/2`` with an ``intersection`` section of schema ``theograph.intersection/1``, see
docs/intersection.md), readable by :func:`theograph.results.read_result`, ``theograph report`` and
``theograph view``, and a CSV table.

Epochs (``epochs="auto"``): the epoch of an observation row is the text after the last ``@`` of its image
name (images ``S1@0001`` and ``S2@0001`` are epoch ``0001`` of their stations) or of its point name
(``T1@0001`` is target ``T1`` at epoch ``0001``; sightings have no image name, so they use this form).
Rows without an ``@`` belong to the static target-epoch of their point.  ``epochs="none"`` makes every
point static (an ``@`` is then part of the name).  An epoch that reads as a number is also its time
(``epoch_s``, seconds, or frame numbers) and orders the epochs; targets with two or more numeric epochs
are written as trajectories as well.

Each target-epoch needs two different stations; a station may contribute several observations (both
faces, repeated images).  Target-epochs seen by one station only, or whose rays do not intersect, are
*unresolved*: reported with the stations and file lines that saw them, never guessed.
"""

from __future__ import annotations

import datetime as _dt
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph import kinds
from theograph.errors import FileFormatError, InputError
from theograph.model.parameters import mount_name
from theograph.units import mm_from_m

EPOCH_SEPARATOR = "@"
EPOCH_MODES = ("auto", "none")
UNCERTAINTY_MODES = ("neglect", "propagate")
SCHEMA = "theograph.intersection/1"
CHUNK = 100_000  # target-epochs per call of intersect() (progress is reported between calls)

CSV_COLUMNS = ["name", "target", "epoch", "epoch_s", "stations", "n_obs", "x_m", "y_m", "z_m", "sigma_x_m",
               "sigma_y_m", "sigma_z_m", "cov_xy_m2", "cov_xz_m2", "cov_yz_m2", "sigma_x_measurement_m",
               "sigma_y_measurement_m", "sigma_z_measurement_m", "chi2", "dof", "converged"]
CRS_COLUMNS = ["x_crs", "y_crs", "z_crs", "sigma_x_crs_m", "sigma_y_crs_m", "sigma_z_crs_m"]


def natural_key(text: str):
    """'T10' after 'T9'."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", text) if t != ""]


def split_epoch(name: str) -> tuple[str, str | None]:
    """('T1', '0001') for 'T1@0001'; (name, None) when there is no non-empty text on both sides of the
    last '@'."""
    base, sep, ep = name.rpartition(EPOCH_SEPARATOR)
    if sep and base and ep:
        return base, ep
    return name, None


def epoch_seconds(epoch: str | None) -> float | None:
    if epoch is None:
        return None
    try:
        v = float(epoch)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def target_epoch_name(target: str, epoch: str | None) -> str:
    return target if epoch is None else f"{target}{EPOCH_SEPARATOR}{epoch}"


def _base(path: str) -> str:
    return str(path).replace("\\", "/").rsplit("/", 1)[-1]


# ----------------------------------------------------------------------------------- grouping
@dataclass
class TargetEpoch:
    """One target at one epoch: ``rows`` [(file index, row index)] of the observations that see it, in
    file order; ``stations`` the distinct stations (project order); ``where`` 'file:line' per row."""

    target: str
    epoch: str | None
    rows: list[tuple[int, int]] = field(default_factory=list)
    stations: list[str] = field(default_factory=list)
    where: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return target_epoch_name(self.target, self.epoch)

    @property
    def epoch_s(self) -> float | None:
        return epoch_seconds(self.epoch)

    def sort_key(self):
        s = self.epoch_s
        return (natural_key(self.target), self.epoch is not None, s is None, s if s is not None else 0.0,
                natural_key(self.epoch or ""))


@dataclass
class Unresolved:
    """A target-epoch that could not be intersected, and why (in words)."""

    target: str
    epoch: str | None
    stations: list[str]
    where: list[str]
    reason: str

    @property
    def name(self) -> str:
        return target_epoch_name(self.target, self.epoch)

    def text(self) -> str:
        return f"{self.name}: {self.reason} ({', '.join(self.where[:4])}{', ...' if len(self.where) > 4 else ''})"

    def to_dict(self) -> dict:
        return {"name": self.name, "target": self.target, "epoch": self.epoch, "stations": self.stations,
                "observations": self.where, "reason": self.reason}


def group_target_epochs(observations, station_order, epochs: str = "auto") -> list[TargetEpoch]:
    """Target-epochs of image and sighting ``observations`` (see the module docstring), sorted by target
    and epoch.  Raises FileFormatError (file, line, field) where an image's epoch and its point's disagree."""
    if epochs not in EPOCH_MODES:
        raise InputError(f"epochs must be one of {', '.join(EPOCH_MODES)}, got {epochs!r}")
    rank = {s: i for i, s in enumerate(station_order)}
    groups: dict[tuple[str, str | None], TargetEpoch] = {}
    for fi, o in enumerate(observations):
        images = o.image
        for r, point in enumerate(o.point):
            target, epoch = (point, None) if epochs == "none" else split_epoch(point)
            if images[r] is not None and epochs == "auto":
                _, img_epoch = split_epoch(images[r])
                if img_epoch is not None:
                    if epoch is not None and epoch != img_epoch:
                        raise FileFormatError(
                            f"image {images[r]!r} is epoch {img_epoch!r} but its point {point!r} names epoch "
                            f"{epoch!r}; give the epoch in one of them (or use --epochs none)",
                            path=o.path, line=o.lines[r], field="image")
                    epoch = img_epoch
            te = groups.get((target, epoch))
            if te is None:
                te = groups[(target, epoch)] = TargetEpoch(target, epoch)
            te.rows.append((fi, r))
            te.where.append(f"{_base(o.path)} line {o.lines[r]}")
            if o.station[r] not in te.stations:
                te.stations.append(o.station[r])
    for te in groups.values():
        te.stations.sort(key=lambda s: rank.get(s, len(rank)))
    return sorted(groups.values(), key=TargetEpoch.sort_key)


# ----------------------------------------------------------------------------------- calibration
COVARIANCE_MODES = ("joint", "blocks")


@dataclass
class CalibrationSource:
    """Where the stations come from: ``data`` the calibration's result dictionary; ``stations`` name ->
    station vector (15,); ``mounts`` mount name ('S1/C1') -> mount vector (6,); ``cameras`` name -> (camera
    vector (K,), distortion); ``blocks`` the per-variable covariance blocks of a file; ``result`` the
    Result when solved here; ``path`` the result file."""

    source: str
    data: dict
    stations: dict
    cameras: dict
    mounts: dict
    blocks: dict = field(default_factory=dict)
    result: object = None
    path: Path | None = None


def calibration_source(calibration) -> CalibrationSource:
    """From a result file path, a :class:`theograph.project.run.Solved` or a SolveResult (a
    CalibrationSource is returned as it is)."""
    from theograph.results import load_calibration, read_result, result_to_dict

    if isinstance(calibration, CalibrationSource):
        return calibration
    if isinstance(calibration, (str, Path)):
        data = read_result(calibration)
        cal = load_calibration(calibration)
        return CalibrationSource(str(calibration), data, {n: p.values.copy() for n, p in cal.stations.items()},
                                 {n: (p.values.copy(), cal.distortion.get(n, "brown")) for n, p in cal.cameras.items()},
                                 {n: ps.values.copy() for n, (_, _, ps) in cal.mounts.items()},
                                 dict(cal.covariance), None, Path(calibration))
    from theograph.result import Result

    # a theograph.project.run.Solved (its result and result dictionary), recognised by what it holds: this
    # module stays below run.py, which imports the direction maps that use it
    solved = not isinstance(calibration, Result) and hasattr(calibration, "result") and hasattr(calibration, "data")
    result, data = (calibration.result, calibration.data) if solved else (calibration, None)
    if not isinstance(result, Result):
        raise InputError(f"a calibration must be a result file, a solved project or a Result, got "
                         f"{type(calibration).__name__}")
    if data is None:
        data = result_to_dict(result, observations=False)
    prob = result.problem
    st, cams, mts = {}, {}, {}
    for v in prob.variables:
        if v.kind == "station":
            st[v.name] = prob.value(v).copy()
        elif v.kind == "mount":
            mts[v.name] = prob.value(v).copy()
        elif v.kind == "camera":
            cams[v.name] = (prob.value(v).copy(), v.distortion)
    return CalibrationSource("<solved calibration>", data, st, cams, mts, {}, result, None)


def calibration_covariance(cal: CalibrationSource, names, mode: str = "joint"):
    """(:class:`theograph.intersection.CalibrationCovariance` of the estimated parameters of the
    variables ``names``, how it was obtained).

    ``mode='joint'``: with cross-covariances between stations and cameras, from the solve itself, from a
    ``joint_covariance`` section of the file ({labels, matrix}), or else by re-linearising the
    calibration's own project at the file's estimates (checked against the file's cost and covariance
    blocks); raises InputError when none of these is possible.  ``mode='blocks'``: the file's per-variable
    blocks only (cross-covariances taken as zero)."""
    from theograph.intersection import CalibrationCovariance

    if mode not in COVARIANCE_MODES:
        raise InputError(f"the calibration covariance must be 'joint' or 'blocks', got {mode!r}")
    names = list(dict.fromkeys(names))
    if cal.result is not None:
        return _joint_from_result(cal.result, names), "joint, from the calibration's solve"
    if mode == "blocks":
        return (CalibrationCovariance.from_blocks({n: b for n, b in cal.blocks.items() if n in names}),
                "per-variable blocks of the result file (cross-covariances between variables neglected)")
    jc = cal.data.get("joint_covariance")
    if isinstance(jc, dict) and isinstance(jc.get("labels"), list):
        labels = list(jc["labels"])
        M = np.array([[np.nan if x is None else x for x in row] for row in jc.get("matrix", [])], float)
        if M.shape != (len(labels), len(labels)):
            raise FileFormatError(f"expected a {len(labels)} x {len(labels)} matrix, got {M.shape}",
                                  path=cal.source, field="joint_covariance.matrix")
        keep = [i for i, lab in enumerate(labels) if lab.rpartition(".")[0] in names]
        keep = [i for i in keep if np.all(np.isfinite(M[i, keep]))]
        return (CalibrationCovariance([labels[i] for i in keep], M[np.ix_(keep, keep)]),
                "joint, from the result file's joint_covariance section")
    return _relinearised(cal, names), "joint, re-linearised from the calibration's project at its estimates"


def _joint_from_result(result, names):
    from theograph.intersection import CalibrationCovariance

    prob = result.problem
    names = [n for n in names if n in prob.by_name and prob[n].dim]
    if not names:
        return CalibrationCovariance([], np.zeros((0, 0)))
    labels, C = result.joint_covariance(names)
    return CalibrationCovariance(list(labels), np.asarray(C, float))


def _calibration_project(cal: CalibrationSource):
    proj = cal.data.get("project") or {}
    given = proj.get("file")
    if not given:
        raise InputError(f"the calibration {cal.source} names no project file (project.file), so the joint "
                         "covariance of its stations and cameras cannot be rebuilt")
    here = cal.path.resolve().parent
    candidates = [Path(given), here / given, here / Path(given).name, here / "project" / Path(given).name]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise InputError(f"the project file {given!r} named in the calibration {cal.source} was not found, so "
                         "the joint covariance of its stations and cameras cannot be rebuilt")
    return found, proj.get("role", "calibration")


def _relinearised(cal: CalibrationSource, names):
    """The joint covariance of the calibration at the file's estimates, from the calibration's project."""
    from theograph.errors import ObservabilityError, TheographError
    from theograph.intersection import CalibrationCovariance
    from theograph.project import build_problem, load_project
    from theograph.solver import marginal_covariances

    path, role = _calibration_project(cal)
    why = f"cannot rebuild the joint covariance of {cal.source} from its project {path}"
    try:
        prob = build_problem(load_project(path), role).problem
    except TheographError as exc:
        raise InputError(f"{why}: {exc}") from None
    d = cal.data
    for v in prob.variables:
        try:
            if v.kind in ("station", "mount", "camera"):
                entries = d[f"{v.kind}s"][v.name]["parameters"]
                vals = [float(entries[n]["value"]) for n in v.params.names]
            elif v.kind == "point":
                vals = d["points"][v.name]["xyz_m"]
            else:
                vals = d["vectors"][v.name]["values"]
        except (KeyError, TypeError):
            raise InputError(f"{why}: the result has no estimate of the project's variable {v.name!r} (was it "
                             "made from another project?)") from None
        prob.value(v)[:] = np.asarray(vals, float)
    ev = prob.evaluate(jacobians=True)
    cost, want = prob.cost(ev), (d.get("statistics") or {}).get("cost")
    if want is not None and abs(cost - want) > 1e-6 * max(abs(want), 1.0):
        raise InputError(f"{why}: the project's observations give cost {cost:.9g} at the file's estimates, the "
                         f"file says {want:.9g} (the observation files changed since the calibration?)")
    try:
        cov, marg = marginal_covariances(prob, ev, which="parameters")
    except ObservabilityError as exc:  # a singular system (the calibration held undetermined parameters)
        raise InputError(f"{why}: {exc}".split("\n")[0]) from None
    for n in names:
        if n in cal.blocks and n in marg:
            ref = cal.blocks[n][1]
            ok = np.isfinite(ref)
            scale = max(float(np.nanmax(np.abs(np.diag(ref)))), 1e-300)
            if not np.allclose(marg[n][ok], ref[ok], rtol=1e-4, atol=1e-6 * scale):
                raise InputError(f"{why}: the rebuilt covariance of {n!r} differs from the file's")
    keep = [n for n in names if n in prob.by_name and prob[n].dim]
    if not keep:
        return CalibrationCovariance([], np.zeros((0, 0)))
    C = cov.joint([prob[n].key for n in keep])
    labels = [lab for n in keep for lab in prob[n].estimated_labels()]
    return CalibrationCovariance(labels, C)


# ----------------------------------------------------------------------------------- result
@dataclass
class ProjectIntersection:
    """Intersected target-epochs of a project.

    ``targets`` (T) resolved target-epochs, in the order of ``points`` (T, 3) m, ``cov`` (T, 3, 3) m^2 (the
    reported covariance: measurement + calibration when propagated), ``cov_measurement`` (T, 3, 3),
    ``cov_calibration`` (T, 3, 3) or None, ``chi2``, ``dof``, ``n_obs``, ``converged`` (T,);
    ``unresolved`` what could not be intersected; ``residuals`` per observation file (result-file
    entries); ``document`` the result dictionary written as intersection.json.
    """

    project: object
    calibration: CalibrationSource
    uncertainty: str
    covariance_kind: str | None
    epochs: str
    targets: list[TargetEpoch]
    points: np.ndarray
    cov: np.ndarray
    cov_measurement: np.ndarray
    cov_calibration: np.ndarray | None
    chi2: np.ndarray
    dof: np.ndarray
    n_obs: np.ndarray
    converged: np.ndarray
    iterations: int
    seconds: float
    unresolved: list[Unresolved] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    residuals: list[dict] = field(default_factory=list)
    records: list[dict] = field(default_factory=list)
    document: dict = field(default_factory=dict)
    sensitivity: np.ndarray | None = None
    calibration_covariance: object = None

    def joint_covariance(self) -> np.ndarray:
        """Covariance (3T, 3T) m^2 of all target-epochs together: the measurement parts (independent) plus
        ``G Sigma_cal G^T``, which correlates target-epochs through their common calibration (needs
        ``sensitivity=True``; without propagation the block diagonal of the measurement parts)."""
        T = len(self.targets)
        C = np.zeros((3 * T, 3 * T))
        for i in range(T):
            C[3 * i:3 * i + 3, 3 * i:3 * i + 3] = self.cov_measurement[i]
        if self.uncertainty == "propagate":
            if self.sensitivity is None:
                raise InputError("the joint covariance of propagated target-epochs needs sensitivity=True")
            G = self.sensitivity.reshape(3 * T, -1)
            C += G @ self.calibration_covariance.matrix @ G.T
        return C

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.targets]

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diagonal(self.cov, axis1=1, axis2=2))

    @property
    def sigma_measurement(self) -> np.ndarray:
        return np.sqrt(np.diagonal(self.cov_measurement, axis1=1, axis2=2))

    @property
    def ok(self) -> bool:
        return not self.unresolved and bool(np.all(self.converged))

    @property
    def data(self) -> dict:
        return self.document


def intersect_project(project, calibration, *, uncertainty: str = "propagate", covariance: str = "joint",
                      epochs: str = "auto", sensitivity: bool = False, progress=None) -> ProjectIntersection:
    """Intersect the project's ``role = "intersection"`` image and sighting observations with
    ``calibration`` (a result file path, a :class:`theograph.project.run.Solved`, a SolveResult or a
    :class:`CalibrationSource`; solves give the joint calibration covariance directly).

    ``uncertainty``: 'neglect' or 'propagate' the calibration's covariance; ``covariance``: 'joint' or
    'blocks' (see :func:`calibration_covariance`); ``epochs``: 'auto' or 'none' (module docstring);
    ``sensitivity``: keep d point / d calibration (T, 3, n_cal) to form the correlations between
    target-epochs (propagate only).  Observations enter :func:`theograph.intersection.intersect` as slots
    (station, kind, noise, k-th occurrence in the target-epoch): files whose sigmas vary row by row make
    many slots and a slower (not a different) computation.

    Raises InputError (no intersection files, a station or camera missing from the calibration, pixel
    sigmas that differ between u and v, no calibration covariance for 'propagate') and ObservabilityError
    when not a single target-epoch can be intersected.
    """
    from theograph.errors import ObservabilityError
    from theograph.intersection import IntersectionStation, intersect

    progress = progress or (lambda msg: None)
    t0 = time.perf_counter()
    if uncertainty not in UNCERTAINTY_MODES:
        raise InputError(f"the calibration uncertainty must be 'neglect' or 'propagate', got {uncertainty!r}")
    files = project.observations_for("intersection")
    if not files:
        raise InputError(f"the project {project.name!r} ({project.path}) has no observation files with "
                         "role = \"intersection\"; mark the target files with role = \"intersection\"")
    notes = []
    used = []
    for o in files:
        pt = kinds.kind_of(o).pointings(o)
        if pt is None:
            notes.append(f"{_base(o.path)}: {o.kind} observations are not used by the batched intersection "
                         f"({len(o)} rows ignored)")
            continue
        used.append(_Sights(o, pt))
        if o.robust is not None:
            notes.append(f"{_base(o.path)}: robust = {o.robust[0]!r} is not applied (least squares per target)")
        notes += [f"{_base(o.path)}: {n}" for n in pt.notes]
        diff = np.flatnonzero(pt.sigma_px[:, 0] != pt.sigma_px[:, 1])
        if diff.size:
            r = int(diff[0])
            raise FileFormatError(
                f"sigma_u_px {pt.sigma_px[r, 0]} and sigma_v_px {pt.sigma_px[r, 1]} differ; the batched "
                "intersection needs one pixel sigma per observation (use sigma_px)",
                path=o.path, line=o.lines[int(pt.rows[r])], field="sigma_u_px")
    if not used:
        raise InputError(f"the project {project.name!r} has no lines of sight (images, sightings) with role = "
                         "\"intersection\" (distances alone cannot locate a target)")
    cal = calibration_source(calibration)

    # stations: one intersection station per (station, camera) of the images, and per station of the
    # sightings (the telescope)
    slots = {}
    for o in used:
        for r, s in enumerate(o.station):
            slots.setdefault(_slot_key(o, r), None)
    for (s, cam) in slots:
        if s not in cal.stations:
            raise InputError(f"station {s!r} (used in the intersection files) is not in the calibration "
                             f"{cal.source} (it has {', '.join(cal.stations) or 'no stations'})")
        if cam is not None:
            if cam not in cal.cameras:
                raise InputError(f"camera {cam!r} of station {s!r} is not in the calibration {cal.source} (it has "
                                 f"{', '.join(cal.cameras) or 'no cameras'})")
            if mount_name(s, cam) not in cal.mounts:
                raise InputError(f"camera {cam!r} on station {s!r} is not in the calibration {cal.source} (it has "
                                 f"the mounts {', '.join(cal.mounts) or 'none'})")
    objects = {}
    for key in slots:
        s, cam = key
        if cam is not None:
            vec, dist = cal.cameras[cam]
            objects[key] = IntersectionStation(s, cal.stations[s], vec, dist, cam, cal.mounts[mount_name(s, cam)])
        else:
            objects[key] = IntersectionStation(s, cal.stations[s], None)
    cov, cov_kind = None, None
    if uncertainty == "propagate":
        progress("calibration covariance: " + ("joint" if covariance == "joint" else "per-variable blocks"))
        names = [s for s, _ in slots] + [n for s, c in slots if c for n in (mount_name(s, c), c)]
        cov, cov_kind = calibration_covariance(cal, names, covariance)
        wanted = {lab for obj in objects.values() for lab in obj.labels()}
        if not wanted.intersection(cov.labels):
            raise InputError(f"--calibration-uncertainty propagate: the calibration {cal.source} holds no "
                             "covariance of the stations' parameters (nothing was estimated, or it was saved "
                             "without covariances); use 'neglect'")

    progress(f"grouping {sum(len(o) for o in used)} observations into target-epochs")
    groups = group_target_epochs(used, list(project.stations), epochs)
    unresolved, todo = [], []
    for te in groups:
        if len(te.stations) < 2:
            n = len(te.rows)
            unresolved.append(Unresolved(te.target, te.epoch, te.stations, te.where,
                                         f"seen only by station {te.stations[0]}"
                                         + (f" ({n} observations)" if n > 1 else "")))
        else:
            todo.append(te)

    # columns: the k-th observation of a station with one noise signature within a target-epoch
    col_index: dict[tuple, int] = {}
    columns: list[tuple] = []
    placement = []  # per target-epoch: [(column, file index, row)]
    for te in todo:
        count: dict[tuple, int] = {}
        place = []
        for fi, r in te.rows:
            o = used[fi]
            sig = _noise(o, r)
            base = _slot_key(o, r) + (sig,)
            k = count.get(base, 0)
            count[base] = k + 1
            key = base + (k,)
            c = col_index.get(key)
            if c is None:
                c = col_index[key] = len(columns)
                columns.append(key)
            place.append((c, fi, r))
        placement.append(place)
    T, S = len(todo), len(columns)
    progress(f"{len(groups)} target-epoch(s): {T} seen by two or more stations, {len(unresolved)} by one; "
             f"their lines of sight come from {S} distinct station, camera and noise combination(s), "
             f"each intersected for all target-epochs at once; calibration uncertainty {uncertainty}d")
    pts = np.full((T, 3), np.nan)
    cov_t = np.full((T, 3, 3), np.nan)
    cov_m = np.full((T, 3, 3), np.nan)
    cov_c = np.full((T, 3, 3), np.nan) if uncertainty == "propagate" else None
    want_g = sensitivity and uncertainty == "propagate"
    sens = np.full((T, 3, len(cov.labels)), np.nan) if want_g else None
    chi2 = np.full(T, np.nan)
    n_obs = np.zeros(T, int)
    conv = np.zeros(T, bool)
    iterations = 0
    if T:
        st_cols = [objects[c[:2]] for c in columns]
        sig_px = np.array([c[2][0] if c[1] is not None else 1.0 for c in columns])
        sig_read = np.array([[c[2][1], c[2][2]] for c in columns])
        for c0 in range(0, T, CHUNK):
            c1 = min(T, c0 + CHUNK)
            n = c1 - c0
            a = np.full((n, S), np.nan)
            e = np.full((n, S), np.nan)
            uv = np.full((n, S, 2), np.nan)
            mask = np.zeros((n, S), bool)
            for i, place in enumerate(placement[c0:c1]):
                for c, fi, r in place:
                    o = used[fi]
                    a[i, c], e[i, c] = o.a_rad[r], o.e_rad[r]
                    uv[i, c] = o.uv_px[r] if o.camera[r] is not None else 0.0
                    mask[i, c] = True
            res = intersect(st_cols, a, e, uv, mask=mask, sigma_px=sig_px, sigma_read_rad=sig_read,
                            calibration=uncertainty, calibration_covariance=cov, return_sensitivity=want_g)
            if want_g:
                sens[c0:c1] = res.sensitivity
            pts[c0:c1], cov_t[c0:c1], cov_m[c0:c1] = res.points, res.cov, res.cov_measurement
            if cov_c is not None:
                cov_c[c0:c1] = res.cov_calibration
            chi2[c0:c1], n_obs[c0:c1], conv[c0:c1] = res.chi2, res.n_obs, res.converged
            iterations = max(iterations, res.iterations)
            if T > CHUNK:
                progress(f"intersected {c1} of {T} target-epochs")
    good = np.all(np.isfinite(pts), axis=1) & np.all(np.isfinite(cov_t.reshape(T, 9)), axis=1)
    for i in np.flatnonzero(~good):
        te = todo[i]
        unresolved.append(Unresolved(te.target, te.epoch, te.stations, te.where,
                                     f"the rays of {', '.join(te.stations)} do not intersect (nearly parallel, "
                                     "or the target lies behind a camera)"))
    keep = np.flatnonzero(good)
    targets = [todo[i] for i in keep]
    placement = [placement[i] for i in keep]
    out = ProjectIntersection(project, cal, uncertainty, cov_kind, epochs, targets, pts[keep], cov_t[keep], cov_m[keep],
                              None if cov_c is None else cov_c[keep], chi2[keep], 2 * n_obs[keep] - 3, n_obs[keep],
                              conv[keep], iterations, 0.0, sorted(unresolved, key=lambda u: (
                                  natural_key(u.target), natural_key(u.epoch or ""))), notes)
    if not targets:
        raise ObservabilityError(
            f"no target-epoch can be intersected: {len(unresolved)} unresolved, e.g. "
            + "; ".join(u.text() for u in out.unresolved[:3]))
    nc = int(np.sum(~out.converged))
    if nc:
        notes.append(f"{nc} target-epoch(s) did not converge in the Gauss-Newton iterations: "
                     + ", ".join(t.name for t, c in zip(targets, out.converged) if not c)[:300])
    if want_g:
        out.sensitivity, out.calibration_covariance = sens[keep], cov
    elif cov is not None:
        out.calibration_covariance = cov
    progress("computing residuals")
    out.residuals, out.records = _residuals(out, used, placement, objects)
    out.seconds = time.perf_counter() - t0
    out.document = intersection_document(out)
    return out


class _Sights:
    """One intersection file's lines of sight (its kind's :class:`~theograph.kinds.base.Pointings`) with the
    file's name, path and the lines of those rows."""

    def __init__(self, obs, pt):
        self.obs, self.pt = obs, pt
        self.name, self.path = obs.name, obs.path
        self.lines = [obs.lines[int(r)] for r in pt.rows]
        self.station, self.camera, self.point, self.image = pt.station, pt.camera, pt.point, pt.image
        self.a_rad, self.e_rad, self.uv_px = pt.a_rad, pt.e_rad, pt.uv_px

    def __len__(self) -> int:
        return len(self.pt)

    def labels(self) -> list[str]:
        return list(self.pt.labels)


def _slot_key(o, r) -> tuple[str, str | None]:
    """(station, camera) of one row: an image's camera, None for the telescope."""
    return (o.station[r], o.camera[r])


def _noise(o, r) -> tuple[float, float, float]:
    """(sigma_px, sigma_a_rad, sigma_e_rad) of one row (0 where the file gives no reading noise)."""
    pt = o.pt
    return (float(pt.sigma_px[r, 0]), float(pt.sigma_read_rad[r, 0]), float(pt.sigma_read_rad[r, 1]))


def _residuals(ix: ProjectIntersection, used, placement, objects):
    """Result-file residual entries and observation records, one per file (two for a file with images and
    telescope readings), of the rows of the resolved target-epochs (predicted - observed at the intersected
    point; whitened with the observation's covariance, pixel plus encoder noise, as in the intersection)."""
    per_file: dict[int, list[tuple[int, int]]] = {}  # file -> [(row, target index)]
    for ti, place in enumerate(placement):
        for _, fi, r in place:
            per_file.setdefault(fi, []).append((r, ti))
    entries, records = [], []
    for fi in sorted(per_file):
        o = used[fi]
        rows_all = sorted(per_file[fi])
        both = len({o.camera[r] is None for r, _ in rows_all}) == 2
        for telescope in (False, True):
            rows = [(r, t) for r, t in rows_all if (o.camera[r] is None) == telescope]
            if rows:
                name = o.name if not both else f"{o.name} {'readings' if telescope else 'images'}"
                entry, rec = _file_residuals(ix, o, rows, objects, telescope, name)
                entries.append(entry)
                records.append(rec)
    return entries, records


def _file_residuals(ix, o, rows, objects, telescope: bool, name: str):
    """The residual entry and observation record of one file's image rows or its telescope rows."""
    from theograph.model import project as model_project
    from theograph.model import sight
    from theograph.model.parameters import CAMERA_INDEX
    from theograph.units import arcsec_from_rad

    idx = np.array([r for r, _ in rows], int)
    tix = np.array([t for _, t in rows], int)
    p = ix.points[tix]
    m = idx.size
    raw = np.zeros((m, 2))
    L = np.zeros((m, 2, 2))
    stations = [o.station[r] for r in idx]
    keys = [_slot_key(o, r) for r in idx]
    rs = o.pt.sigma_read_rad
    for key in dict.fromkeys(keys):
        sel = np.array([k for k, kk in enumerate(keys) if kk == key], int)
        obj = objects[key]
        S = np.broadcast_to(obj.station, (sel.size, obj.station.size))
        a, e = o.a_rad[idx[sel]], o.e_rad[idx[sel]]
        D = np.zeros((sel.size, 2, 2))
        D[:, 0, 0], D[:, 1, 1] = rs[idx[sel], 0] ** 2, rs[idx[sel], 1] ** 2
        if not telescope:
            M = np.broadcast_to(obj.mount, (sel.size, obj.mount.size))
            C = np.broadcast_to(obj.camera, (sel.size, obj.camera.size))
            pr = model_project(S, M, C, a, e, p[sel], obj.distortion, jacobians=True, check_depth=False)
            raw[sel] = pr.uv - o.uv_px[idx[sel]]
            Jr = pr.d_read
            var = np.zeros((sel.size, 2, 2))
            var[:, 0, 0] = o.pt.sigma_px[idx[sel], 0] ** 2
            var[:, 1, 1] = o.pt.sigma_px[idx[sel], 1] ** 2
            if np.any(D):
                var = var + Jr @ D @ np.swapaxes(Jr, 1, 2)
        else:
            sg = sight(S, a, e, p[sel], jacobians=True)
            raw[sel] = sg.offset
            Jr = sg.d_read
            var = Jr @ D @ np.swapaxes(Jr, 1, 2)
        L[sel] = np.linalg.cholesky(var)
    white = np.linalg.solve(L, raw[:, :, None])[:, :, 0]
    all_labels = o.labels()
    labels = [all_labels[r] for r in idx]
    entry = {"family": name, "group": "sighting" if telescope else "image", "unit": "rad" if telescope else "px",
             "labels": labels, "raw": raw.tolist(), "whitened": white.tolist(), "weights": [1.0] * m,
             "target_epoch": [ix.targets[t].name for t in tix]}
    if not telescope:
        f = np.array([objects[k].camera[CAMERA_INDEX["focal_px"]] for k in keys])
        asp = np.array([objects[k].camera[CAMERA_INDEX["aspect"]] for k in keys])
        entry["angular_arcsec"] = arcsec_from_rad(np.arctan(raw / np.column_stack([f, f * asp]))).tolist()
    else:
        entry["angular_arcsec"] = arcsec_from_rad(raw).tolist()
    rec = {"name": name, "kind": "sighting" if telescope else "image", "station": stations,
           "point": [ix.targets[t].name for t in tix], "a_rad": o.a_rad[idx].tolist(),
           "e_rad": o.e_rad[idx].tolist(), "labels": labels}
    if not telescope:
        rec["camera"] = [k[1] for k in keys]
        rec["mount"] = [mount_name(k[0], k[1]) for k in keys]
        rec["readings"] = None
        rec["uv_px"] = o.uv_px[idx].tolist()
    return entry, rec


# ----------------------------------------------------------------------------------- output
def _fin(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _mat(m) -> list:
    m = np.asarray(m, float)
    if np.all(np.isfinite(m)):
        return m.tolist()
    return [[_fin(v) for v in row] for row in m]


def _crs(ix: ProjectIntersection):
    """(xyz (T, 3), cov (T, 3, 3) metric) in the project's CRS, or None without a frame."""
    fr = ix.project.frame
    if fr is None or fr.frame is None or not len(ix.targets):
        return None
    xyz = fr.frame.crs_from_local(ix.points, fr.crs)
    cov = fr.frame.cov_crs_from_local(ix.points, ix.cov, fr.crs, cov_units="metric")
    return xyz, cov


def _fixed_entries(entries: dict) -> dict:
    """A calibration's parameter entries as held fixed in the intersection (the calibration's sigma and
    state kept as ``calibration_sigma``/``calibration_state``)."""
    out = {}
    for name, e in entries.items():
        e2 = {k: v for k, v in e.items() if k not in ("undetermined", "prior_value", "prior_sigma")}
        e2["calibration_state"] = e.get("state", "free")
        e2["calibration_sigma"] = e.get("sigma")
        e2["state"] = "fixed"
        e2["sigma"] = 0.0
        if "sigma_arcsec" in e2:
            e2["sigma_arcsec"] = 0.0
        out[name] = e2
    return out


def intersection_document(ix: ProjectIntersection) -> dict:
    """The intersection.json dictionary (see docs/intersection.md)."""
    from theograph import __version__
    from theograph.results import OBSERVATIONS_SCHEMA
    from theograph.results import SCHEMA as RESULT_SCHEMA

    cal = ix.calibration
    used_st = sorted({s for t in ix.targets for s in t.stations} | {s for u in ix.unresolved for s in u.stations},
                     key=list(ix.project.stations).index)
    used_mounts = [m for m in dict.fromkeys(m for rec in ix.records for m in (rec.get("mount") or []))
                   if m in cal.mounts]
    used_cam = [c for c in dict.fromkeys(m.partition("/")[2] for m in used_mounts) if c in cal.cameras]
    stations = {}
    for s in used_st:
        entry = dict((cal.data.get("stations") or {}).get(s) or {})
        stations[s] = {"parameters": _fixed_entries(entry.get("parameters", {})),
                       "cameras": [m.partition("/")[2] for m in used_mounts if m.partition("/")[0] == s]}
    mounts = {}
    for m in used_mounts:
        entry = (cal.data.get("mounts") or {}).get(m) or {}
        st, _, cam = m.partition("/")
        mounts[m] = {"station": st, "camera": cam, "parameters": _fixed_entries(entry.get("parameters", {}))}
    cameras = {}
    for c in used_cam:
        entry = (cal.data.get("cameras") or {}).get(c) or {}
        cameras[c] = {"distortion": entry.get("distortion", cal.cameras[c][1]),
                      "parameters": _fixed_entries(entry.get("parameters", {}))}
    control = ix.project.control
    cidx = control.index() if control is not None else {}
    crs = _crs(ix)
    points, records = {}, []
    sigma, sigma_m = ix.sigma, ix.sigma_measurement
    for i, t in enumerate(ix.targets):
        sig = sigma[i]
        points[t.name] = {"xyz_m": ix.points[i].tolist(), "fixed": False, "cov_m2": _mat(ix.cov[i]),
                          "sigma_m": [_fin(v) for v in sig], "kind": "unknown"}
        rec = {"name": t.name, "target": t.target, "epoch": t.epoch, "epoch_s": t.epoch_s, "stations": t.stations,
               "n_obs": int(ix.n_obs[i]), "observations": t.where, "xyz_m": ix.points[i].tolist(),
               "cov_m2": _mat(ix.cov[i]), "sigma_m": [_fin(v) for v in sig],
               "cov_measurement_m2": _mat(ix.cov_measurement[i]),
               "sigma_measurement_m": [_fin(v) for v in sigma_m[i]],
               "cov_calibration_m2": None if ix.cov_calibration is None else _mat(ix.cov_calibration[i]),
               "chi2": _fin(ix.chi2[i]), "dof": int(ix.dof[i]), "converged": bool(ix.converged[i])}
        if crs is not None:
            rec["xyz_crs"] = crs[0][i].tolist()
            rec["sigma_crs_m"] = [_fin(math.sqrt(max(v, 0.0))) for v in np.diag(crs[1][i])]
        if t.target in cidx:
            rec["control_xyz_m"] = control.xyz_m[cidx[t.target]].tolist()
        records.append(rec)
    trajectories = {}
    by_target: dict[str, list[int]] = {}
    for i, t in enumerate(ix.targets):
        if t.epoch_s is not None:
            by_target.setdefault(t.target, []).append(i)
    for name, idx in by_target.items():
        if len(idx) >= 2:
            idx = sorted(idx, key=lambda i: ix.targets[i].epoch_s)
            trajectories[name] = {"epochs_s": [ix.targets[i].epoch_s for i in idx],
                                  "xyz_m": ix.points[idx].tolist(), "cov_m2": [_mat(ix.cov[i]) for i in idx]}
    chi2 = float(np.sum(ix.chi2))
    n_rows = int(2 * np.sum(ix.n_obs))
    n_par = 3 * len(ix.targets)
    dof = n_rows - n_par
    vf = chi2 / dof if dof > 0 else None
    nc = int(np.sum(~ix.converged))
    reason = (f"all {len(ix.targets)} target-epochs converged" if nc == 0 else
              f"{nc} of {len(ix.targets)} target-epochs did not converge")
    info = ix.project.summary()
    info["role"] = "intersection"
    info["calibration"] = cal.source
    findings = [{"kind": "point", "message": f"{u.name} could not be intersected: {u.reason}", "labels": []}
                for u in ix.unresolved]
    image_sizes = {c: [float(ix.project.cameras[c].width_px), float(ix.project.cameras[c].height_px)]
                   for c in used_cam if c in ix.project.cameras and ix.project.cameras[c].width_px
                   and ix.project.cameras[c].height_px}
    obs = {"schema": OBSERVATIONS_SCHEMA, "families": ix.records}
    if image_sizes:
        obs["image_size_px"] = image_sizes
    return {
        "schema": RESULT_SCHEMA,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "theograph_version": __version__,
        "project": info,
        "solver": {"converged": nc == 0, "reason": reason, "seconds": ix.seconds,
                   "iterations": [{"iteration": ix.iterations, "cost": 0.5 * chi2, "lambda": None, "step": None,
                                   "accepted": True, "phase": "batched Gauss-Newton per target-epoch"}]},
        "statistics": {"n_rows": n_rows, "n_parameters": n_par, "dof": dof, "variance_factor": vf,
                       "sigma0": None if vf is None else math.sqrt(vf), "cost_initial": None, "cost": 0.5 * chi2},
        "observability": {"ok": not ix.unresolved, "condition": None, "labels": [], "eigenvalues": [],
                          "findings": findings},
        "stations": stations,
        "mounts": mounts,
        "cameras": cameras,
        "points": points,
        "vectors": {},
        "covariance": {},
        "residuals": ix.residuals,
        "observations": obs,
        "trajectories": trajectories,
        "intersection": {
            "schema": SCHEMA,
            "method": "theograph.intersection.intersect: Gauss-Newton per target-epoch, all target-epochs batched",
            "calibration": {"file": cal.source, "uncertainty": ix.uncertainty,
                            "covariance": ix.covariance_kind},
            "epochs": {"mode": ix.epochs, "separator": EPOCH_SEPARATOR},
            "covariance_scale": "a priori (multiply by the variance factor for a-posteriori values)",
            "statistics": {"target_epochs": len(ix.targets), "unresolved": len(ix.unresolved),
                           "observations": int(np.sum(ix.n_obs)), "chi2": chi2, "dof": dof, "variance_factor": vf,
                           "iterations": ix.iterations, "seconds": ix.seconds},
            "targets": records,
            "unresolved": [u.to_dict() for u in ix.unresolved],
            "notes": list(ix.notes),
        },
    }


def csv_rows(ix: ProjectIntersection) -> tuple[list[str], list[list]]:
    """(header, rows) of the per target-epoch table; with a project frame also the CRS columns."""
    crs = _crs(ix)
    header = CSV_COLUMNS + (CRS_COLUMNS if crs is not None else [])
    rows = []
    sigma, sigma_m = ix.sigma, ix.sigma_measurement
    for i, t in enumerate(ix.targets):
        c = ix.cov[i]
        row = [t.name, t.target, t.epoch or "", t.epoch_s, " ".join(t.stations), int(ix.n_obs[i]),
               *map(float, ix.points[i]), *map(_fin, sigma[i]), _fin(c[0, 1]), _fin(c[0, 2]), _fin(c[1, 2]),
               *map(_fin, sigma_m[i]), _fin(ix.chi2[i]), int(ix.dof[i]),
               "true" if ix.converged[i] else "false"]
        if crs is not None:
            row += [float(v) for v in crs[0][i]] + [_fin(math.sqrt(max(v, 0.0))) for v in np.diag(crs[1][i])]
        rows.append(row)
    return header, rows


def write_intersection_csv(ix: ProjectIntersection, path) -> Path:
    from theograph.files.writer import write_csv

    header, rows = csv_rows(ix)
    fr = ix.project.frame
    note = (f"Intersected target-epochs: local frame (m); sigmas a priori, calibration uncertainty "
            f"{ix.uncertainty}d; *_measurement without the calibration's uncertainty"
            + (f"; *_crs in {fr.crs} (sigmas metric, m)" if fr is not None and fr.frame is not None else ""))
    return write_csv(path, header, rows, note)


INDENT_LIMIT = 2000  # target-epochs up to which intersection.json is indented (json's fast encoder: none)


def write_json(ix: ProjectIntersection, path) -> Path:
    """intersection.json, via a temporary file (never half-written); indented for up to
    :data:`INDENT_LIMIT` target-epochs, compact beyond (Python's JSON encoder is ~10x faster then)."""
    import json

    from theograph.files.writer import write_text_atomic

    indent = 1 if len(ix.targets) <= INDENT_LIMIT else None
    return write_text_atomic(path, json.dumps(ix.document, indent=indent, allow_nan=False) + "\n")


def write_outputs(ix: ProjectIntersection, directory, prefix: str = "intersection") -> list[Path]:
    """``{prefix}.json``, ``{prefix}.csv`` and ``{prefix}_residuals.csv`` into ``directory``, as one: all three
    replace the folder's earlier ones, or none (:func:`theograph.files.output.staged`)."""
    from theograph.files.output import staged
    from theograph.project.tables import write_residuals_csv

    d = Path(directory)
    with staged(d) as stage:
        written = [write_json(ix, stage / f"{prefix}.json"), write_intersection_csv(ix, stage / f"{prefix}.csv"),
                   write_residuals_csv(ix.document, stage / f"{prefix}_residuals.csv")]
    return [d / f.name for f in written]


def format_intersection(ix: ProjectIntersection, max_rows: int = 60) -> str:
    """The intersected target-epochs as text (at most ``max_rows`` rows; the files hold all)."""
    st = ix.document["intersection"]["statistics"]
    cal = ix.document["intersection"]["calibration"]
    lines = [f"Intersection of {len(ix.targets)} target-epoch(s) with the calibration {cal['file']}: "
             f"calibration uncertainty {ix.uncertainty}d"
             + (f" ({cal['covariance']})" if cal.get("covariance") else ""),
             f"  {st['observations']} observations, chi2 = {st['chi2']:.3f} on {st['dof']} degrees of freedom"
             + (f", sigma0 = {math.sqrt(st['variance_factor']):.3f}" if st["variance_factor"] is not None else "")
             + f", {st['iterations']} Gauss-Newton iterations, {st['seconds']:.2f} s"]
    meas = ix.uncertainty == "propagate"
    head = (f"  {'target-epoch':<16} {'stations':<12} {'x_m':>11} {'y_m':>11} {'z_m':>11}   {'sigma x/y/z mm':>16}"
            + (f"   {'measurement only':>16}" if meas else "") + "   chi2/dof")
    lines.append(head)
    sigma, sigma_m = ix.sigma, ix.sigma_measurement
    for i, t in enumerate(ix.targets[:max_rows]):
        x = ix.points[i]
        sig = "/".join(f"{mm_from_m(v):.1f}" for v in sigma[i])
        line = f"  {t.name:<16} {','.join(t.stations):<12} {x[0]:>11.4f} {x[1]:>11.4f} {x[2]:>11.4f}   {sig:>16}"
        if meas:
            line += "   " + f"{'/'.join(f'{mm_from_m(v):.1f}' for v in sigma_m[i]):>16}"
        line += f"   {ix.chi2[i]:.2f}/{int(ix.dof[i])}" + ("" if ix.converged[i] else "  NOT converged")
        lines.append(line)
    if len(ix.targets) > max_rows:
        lines.append(f"  ... {len(ix.targets) - max_rows} more in the CSV table")
    if ix.unresolved:
        lines.append(f"Not intersected ({len(ix.unresolved)}):")
        lines += [f"  {u.text()}" for u in ix.unresolved[:max_rows]]
        if len(ix.unresolved) > max_rows:
            lines.append(f"  ... {len(ix.unresolved) - max_rows} more in intersection.json")
    for n in ix.notes:
        lines.append(f"Note: {n}")
    return "\n".join(lines)
