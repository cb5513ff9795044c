"""Result files: a solve written as JSON (schema ``theograph.result/2``; ``/1`` files are read too) and read back as a calibration.

A result file holds everything a reader or a later job needs: estimates with sigmas and units, states,
covariance blocks, statistics, the observability report, the iteration log and per-observation residuals.
:func:`load_calibration` turns one back into station and camera :class:`ParameterSet` objects (with their
covariances) so a later intersection can use it as its calibration.

Values are stored in internal units (rad, m, px, 1) under ``value``/``sigma`` with ``unit``; angles also
carry ``value_deg`` and ``sigma_arcsec`` for people.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph import __version__
from theograph.errors import FileFormatError
from theograph.files.reading import read_input_json
from theograph.model.parameters import (
    MOUNT_NAMES,
    MOUNT_PARAMETERS,
    STATION_PARAMETERS,
    Fixed,
    Free,
    ParameterSet,
    Prior,
    camera_specs,
    mount_name,
)
from theograph.units import arcsec_from_rad, deg_from_rad

SCHEMA = "theograph.result/2"
SCHEMAS_READ = ("theograph.result/1", SCHEMA)  # /1 kept each station's camera mount in the station
OBSERVATIONS_SCHEMA = "theograph.observations/1"


def pose_sigmas(entry: dict) -> tuple[bool, list, list]:
    """(held, sigmas (3,) m of the centre, sigmas (3,) rad of omega, phi, kappa) of a result's pose entry
    (``poses`` section); None where a sigma is missing."""
    par = entry["parameters"]
    angles = entry.get("omega_phi_kappa") or {}
    return (all(p.get("state") == "fixed" for p in par.values()), [par[k].get("sigma") for k in ("x", "y", "z")],
            [(angles.get(k) or {}).get("sigma") for k in ("omega", "phi", "kappa")])


# a free image's |phi| (deg) beyond which its omega and kappa are noted as nearly one rotation (gimbal lock)
GIMBAL_PHI_DEG = 80.0


def gimbal_note(poses: dict) -> str | None:
    """The note on a result's free images (its ``poses`` section) whose |phi| exceeds :data:`GIMBAL_PHI_DEG`,
    where only omega + kappa (phi near +90 deg) or omega - kappa (near -90 deg) is determined; None without."""
    lock = [(name, e["omega_phi_kappa_deg"][1]) for name, e in poses.items()
            if abs(e["omega_phi_kappa_deg"][1]) > GIMBAL_PHI_DEG]
    if not lock:
        return None
    which = ", ".join(f"{n} ({'omega + kappa' if phi > 0 else 'omega - kappa'})" for n, phi in lock)
    return (f"|phi| > {GIMBAL_PHI_DEG:g} deg: omega and kappa are ill-defined there (at phi = +-90 deg they are "
            f"one rotation), only their sum or difference is determined: {which}")


def observations_section(problem, image_size_px: dict | None = None) -> dict:
    """The measurements of ``problem`` (schema ``theograph.observations/1``): one record per factor family
    that is a measurement (images, sightings, distances, control), from the family itself.
    ``image_size_px``: camera name -> (width, height)."""
    fams = [rec for rec in (f.observation_record(problem) for f in problem.families) if rec is not None]
    out = {"schema": OBSERVATIONS_SCHEMA, "families": fams}
    if image_size_px:
        out["image_size_px"] = {k: [float(v[0]), float(v[1])] for k, v in image_size_px.items()}
    return out


def _finite_or_none(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _state_dict(state):
    if isinstance(state, Fixed):
        return {"state": "fixed"}
    if isinstance(state, Prior):
        return {"state": "prior", "prior_value": state.value, "prior_sigma": state.sigma}
    return {"state": "free"}


def _param_entries(result, var) -> dict:
    out = {}
    for i, (name, unit) in enumerate(zip(var.params.names, var.units)):
        label = var.labels[i]
        value = float(result.problem.value(var)[i])
        sigma = result.sigma(label) if result.marginals or not var.mask[i] else float("nan")
        e = {"value": value, "sigma": _finite_or_none(sigma), "unit": unit,
             **_state_dict(var.params.states[name])}
        if unit == "rad":
            e["value_deg"] = float(deg_from_rad(value))
            e["sigma_arcsec"] = _finite_or_none(arcsec_from_rad(sigma))
        if label in result.undetermined:
            e["undetermined"] = True
        out[name] = e
    return out


JOINT_LIMIT = 2000  # instrument parameters above which the joint covariance is not written


def _joint_instrument_covariance(result) -> dict | None:
    """The joint covariance of every estimated station and camera parameter ({labels, matrix}), so a
    later intersection can propagate the calibration with its correlations (orientation against principal
    point, say), not block by block; None when it is not available or too large."""
    names = [v.name for v in result.problem.variables if v.kind in ("station", "mount", "camera") and v.dim]
    n = sum(result.problem[nm].dim for nm in names)
    if not names or n > JOINT_LIMIT or result.covariances is None or result.undetermined:
        return None
    labels, c = result.joint_covariance(names)
    return {"labels": list(labels), "matrix": [[_finite_or_none(x) for x in row] for row in c]}


def _cameras_of_poses(problem) -> dict[str, str]:
    """Free image (pose variable) -> the camera that took it, from the families that name both."""
    out = {}
    for f in problem.families:
        roles = dict(getattr(f, "roles", ()))
        if roles.get("pose") == "pose" and roles.get("camera") == "camera" and len(f):
            out.update(zip(f.role_names(problem, "pose"), f.role_names(problem, "camera")))
    return out


def _pose_entry(result, v) -> tuple[dict, np.ndarray | None]:
    """A free image's pose: its parameters (projection centre, rotation vector of R_world_camera, at most a
    half turn long), the same rotation as photogrammetry's omega, phi, kappa with their sigmas, and as OpenCV's
    rvec, tvec; and the marginal covariance of the estimated parameters (None without one).

    The solver updates the rotation vector additively, so it may end longer than a half turn: the result holds
    the vector of the same rotation that is not (and its covariance through the derivatives of one vector
    w.r.t. the other), so that neither the vector nor its sigmas depend on where the solve started."""
    from theograph.model.free_camera import (
        canonical_rotation_vector,
        opencv_from_pose,
        opk_from_pose,
        opk_jacobian_rotation_vector,
    )

    pose = result.problem.value(v).copy()
    params = _param_entries(result, v)
    cov = None
    if v.name in result.marginals:
        cov = np.zeros((6, 6))
        idx = np.flatnonzero(v.mask)
        cov[np.ix_(idx, idx)] = result.marginals[v.name]
    sigma_opk = [None] * 3
    if cov is not None:
        B = opk_jacobian_rotation_vector(pose[3:])
        sigma_opk = [_finite_or_none(s) for s in np.sqrt(np.diag(B @ cov[3:, 3:] @ B.T))]
    canonical, D = canonical_rotation_vector(pose[3:])
    if not np.array_equal(canonical, pose[3:]):
        pose[3:] = canonical
        if cov is not None:
            cov[3:, :] = D @ cov[3:, :]
            cov[:, 3:] = cov[:, 3:] @ D.T
        for k, name in enumerate(("rx", "ry", "rz")):
            e = params[name]
            e["value"], e["value_deg"] = float(canonical[k]), float(deg_from_rad(canonical[k]))
            if cov is not None and v.mask[3 + k]:
                e["sigma"] = _finite_or_none(math.sqrt(cov[3 + k, 3 + k]))
                e["sigma_arcsec"] = _finite_or_none(arcsec_from_rad(math.sqrt(cov[3 + k, 3 + k])))
    omega, phi, kappa, _ = opk_from_pose(pose)
    rvec, tvec = opencv_from_pose(pose)
    angles = {}
    for name, a, s in zip(("omega", "phi", "kappa"), (omega, phi, kappa), sigma_opk):
        angles[name] = {"value": float(a), "sigma": s, "unit": "rad", "value_deg": float(deg_from_rad(a)),
                        "sigma_arcsec": None if s is None else float(arcsec_from_rad(s))}
    entry = {"parameters": params, "omega_phi_kappa": angles,
             "omega_phi_kappa_deg": [float(deg_from_rad(a)) for a in (omega, phi, kappa)],
             "opencv": {"rvec_rad": rvec.tolist(), "tvec_m": tvec.tolist()}}
    return entry, None if cov is None else cov[np.ix_(np.flatnonzero(v.mask), np.flatnonzero(v.mask))]


def result_to_dict(result, project: dict | None = None, extra: dict | None = None,
                   observations: bool = True) -> dict:
    """The JSON-ready dictionary of a :class:`~theograph.solver.SolveResult` (with the observations
    section unless ``observations`` is False or ``extra`` brings its own)."""
    prob = result.problem
    stations, mounts, cameras, points, vectors, covariance, poses = {}, {}, {}, {}, {}, {}, {}
    camera_of_pose = _cameras_of_poses(prob)
    for v in prob.variables:
        if v.kind == "station":
            stations[v.name] = {"parameters": _param_entries(result, v)}
        elif v.kind == "mount":
            st, _, cam = v.name.partition("/")
            mounts[v.name] = {"station": st, "camera": cam, "parameters": _param_entries(result, v)}
        elif v.kind == "camera":
            cameras[v.name] = {"distortion": v.distortion, "parameters": _param_entries(result, v)}
        elif v.kind == "pose":
            poses[v.name], pose_cov = _pose_entry(result, v)
            if v.name in camera_of_pose:
                poses[v.name] = {"camera": camera_of_pose[v.name], **poses[v.name]}
        elif v.kind == "point":
            entry = {"xyz_m": prob.value(v).tolist(), "fixed": bool(v.dim == 0)}
            if v.dim < 3:
                entry["estimated"] = [bool(m) for m in v.mask]
            if v.name in result.marginals:
                # always 3x3: coordinates that were not estimated have zero rows and columns
                c = np.zeros((3, 3))
                idx = np.flatnonzero(v.mask)
                c[np.ix_(idx, idx)] = result.marginals[v.name]
                entry["cov_m2"] = c.tolist()
                entry["sigma_m"] = [_finite_or_none(s) for s in np.sqrt(np.diag(c))]
            points[v.name] = entry
        else:
            vectors[v.name] = {"kind": v.kind, "labels": list(v.labels), "units": list(v.units),
                               "values": prob.value(v).tolist()}
        if v.name in result.marginals and v.kind != "point":
            c = pose_cov if v.kind == "pose" else result.marginals[v.name]
            covariance[v.name] = {"labels": list(v.estimated_labels()),
                                  "matrix": [[_finite_or_none(x) for x in row] for row in c]}
    joint = _joint_instrument_covariance(result)
    residuals = []
    for r in result.residuals:
        entry = {"family": r.name, "kind": r.kind, "group": r.group, "unit": r.unit, "labels": list(r.labels),
                 "raw": r.raw.tolist(), "whitened": r.whitened.tolist(), "weights": r.weights.tolist()}
        if r.angular_arcsec is not None:
            entry["angular_arcsec"] = r.angular_arcsec.tolist()
        if r.components:
            entry["components"] = list(r.components)
        if r.row_units is not None:
            entry["row_units"] = list(r.row_units)
        residuals.append(entry)
    vf = result.variance_factor
    stats = {"n_rows": result.n_rows, "n_parameters": result.n_parameters, "dof": result.dof,
             "variance_factor": _finite_or_none(vf), "sigma0": _finite_or_none(math.sqrt(vf)) if vf == vf else None,
             "cost_initial": result.cost_initial, "cost": result.cost}
    out = {
        "schema": SCHEMA,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "theograph_version": __version__,
        "project": project or {},
        "solver": {"converged": result.converged, "reason": result.reason, "seconds": result.seconds,
                   "iterations": [{"iteration": i.iteration, "cost": i.cost, "lambda": i.lambda_,
                                   "step": i.step_norm, "accepted": i.accepted, "phase": i.phase}
                                  for i in result.iterations]},
        "statistics": stats,
        "observability": result.observability.to_dict() if result.observability else None,
        "stations": stations,
        "mounts": mounts,
        "cameras": cameras,
        "points": points,
        **({"poses": poses} if poses else {}),
        "vectors": vectors,
        "covariance": covariance,
        "residuals": residuals,
        **({"joint_covariance": joint} if joint else {}),
        **({"robust": [g.to_dict() for g in result.robust]} if result.robust else {}),
    }
    if observations:
        out["observations"] = observations_section(prob)
    if extra:
        out.update(extra)
    return out


def write_json_atomic(path, data: dict) -> Path:
    """Write ``data`` as JSON to ``path`` through :func:`~theograph.files.output.write_atomic` (never
    half-written; an OS error becomes an OutputError naming the path)."""
    from theograph.files.output import write_atomic

    return write_atomic(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


def save_result(result, path, project: dict | None = None, extra: dict | None = None,
                observations: bool = True) -> Path:
    return write_json_atomic(path, result_to_dict(result, project, extra, observations))


def read_result(path) -> dict:
    """Read and check a result file; raises :class:`FileFormatError` naming the file and field."""
    path = Path(path)
    try:
        data = read_input_json(path)
    except FileFormatError as exc:
        if exc.line is None:  # not found, not a regular file, not UTF-8: the reader's message says it
            raise
        hint = (" (this looks like a project file: 'theograph calibrate' or 'theograph intersect' makes the "
                "result file from it)" if path.suffix.lower() == ".toml" else "")
        raise FileFormatError(f"expected a result file (JSON, schema {SCHEMA!r}, written by theograph "
                              f"calibrate, intersect or demo), got a file that is {str(exc).split(': ', 1)[1]}"
                              f"{hint}", path=str(path), line=exc.line) from None
    if not isinstance(data, dict) or data.get("schema") not in SCHEMAS_READ:
        got = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise FileFormatError(f"expected a result file (schema {SCHEMA!r}), got schema {got!r}", path=str(path),
                              field="schema")
    for key in ("stations", "cameras", "points"):
        if not isinstance(data.get(key), dict):
            raise FileFormatError("missing or malformed section", path=str(path), field=key)
    if data["schema"] != SCHEMA:
        data = _mounts_from_stations(data)
    if not isinstance(data.get("mounts", {}), dict):
        raise FileFormatError("malformed section", path=str(path), field="mounts")
    return data


def _mounts_from_stations(data: dict) -> dict:
    """A ``theograph.result/1`` dictionary with each station's camera mount moved into ``mounts``."""
    data = dict(data)
    stations, mounts = {}, {}
    for name, entry in data["stations"].items():
        entry = dict(entry)
        params = dict(entry.get("parameters", {}))
        mount = {k: params.pop(k) for k in MOUNT_NAMES if k in params}
        entry["parameters"] = params
        cam = entry.get("camera")
        if cam:
            mounts[mount_name(name, cam)] = {"station": name, "camera": cam, "parameters": mount}
        stations[name] = entry
    rename = {}
    for mname, m in mounts.items():
        for k in m["parameters"]:
            rename[f"{m['station']}.{k}"] = f"{mname}.{k}"
    cov = {}
    for name, block in data.get("covariance", {}).items():
        labels, matrix = list(block["labels"]), block["matrix"]
        groups: dict[str, list[int]] = {}
        for i, lab in enumerate(labels):
            groups.setdefault(rename.get(lab, lab).rpartition(".")[0], []).append(i)
        for var, idx in groups.items():
            cov[var] = {"labels": [rename.get(labels[i], labels[i]) for i in idx],
                        "matrix": [[matrix[i][j] for j in idx] for i in idx]}
    data["covariance"] = cov
    if "joint_covariance" in data:
        jc = dict(data["joint_covariance"])
        jc["labels"] = [rename.get(lab, lab) for lab in jc["labels"]]
        data["joint_covariance"] = jc
    data["stations"], data["mounts"], data["schema"] = stations, mounts, SCHEMA
    return data



_ROTATION_VECTOR = ("rx", "ry", "rz")
_PARAMETER_WORDS = {("x", "y", "z", *_ROTATION_VECTOR): "centre and rotation", _ROTATION_VECTOR: "rotation"}


def parameters_text(parameters) -> str:
    """A starting-value note's parameters in words: a free image's pose (``x, y, z, rx, ry, rz``) is its
    'centre and rotation' (a rotation vector's components are no angles a photogrammetrist reads); others by
    name."""
    parameters = tuple(parameters)
    return _PARAMETER_WORDS.get(parameters, ", ".join(parameters))


def inflated_words(rows, poses) -> list[tuple[str, float]]:
    """``rows`` (label, variance inflation, ...) largest first, as words: the rotation-vector components of a
    free image's pose (a name in ``poses``; ``NAME.rx``, ``.ry``, ``.rz``) become one entry 'NAME rotation
    (omega/phi/kappa)' with the largest inflation of the three, at the place of that largest, since a pose is
    reported in omega, phi, kappa and a rotation vector's components are no angles of those."""
    poses = set(poses)
    out, seen = [], set()
    for row in rows:
        label, v = row[0], float(row[1])
        name, _, param = label.rpartition(".")
        if name in poses and param in _ROTATION_VECTOR:
            if name not in seen:
                seen.add(name)
                out.append((f"{name} rotation (omega/phi/kappa)", v))
        else:
            out.append((label, v))
    return out


def determined_sentence(labels, condition: float | None) -> str:
    """'All N estimated parameters are determined by the data (scaled condition number c).' for the
    estimated ``labels`` of an observability analysis.  Unknowns of one image or one observation set (an
    image's encoder readings, a direction set's orientation) are named '<observations>:<what>' and not
    listed in the parameter tables, so the sentence counts them apart."""
    local = sum(":" in str(lab) for lab in labels)
    n = len(labels)
    what = ("parameters are determined by the data" if not local else
            f"unknowns are determined by the data: {n - local} station, mount and camera parameters and "
            f"{local} unknowns of single images or observation sets (such as an image's encoder readings)")
    cond = (f" (scaled condition number {condition:.3g})"
            if isinstance(condition, (int, float)) and math.isfinite(condition) else "")
    return f"All {n} estimated {what}{cond}."

@dataclass
class Calibration:
    """Stations, camera mounts and cameras read back from a result file.

    ``stations``/``cameras``: name -> ParameterSet (values, states); ``mounts``: mount name -> (station,
    camera, ParameterSet); ``covariance``: variable name -> (labels, matrix) in internal units.
    """

    stations: dict[str, ParameterSet] = field(default_factory=dict)
    cameras: dict[str, ParameterSet] = field(default_factory=dict)
    distortion: dict[str, str] = field(default_factory=dict)
    covariance: dict[str, tuple[list[str], np.ndarray]] = field(default_factory=dict)
    mounts: dict[str, tuple[str, str, ParameterSet]] = field(default_factory=dict)
    source: str = ""
    joint_covariance: tuple[list[str], np.ndarray] | None = None  # every estimated instrument parameter
    variance_factor: float | None = None

    def station_cameras(self, station: str) -> list[str]:
        return [c for s, c, _ in self.mounts.values() if s == station]


def _params_from(entries: dict, specs, path: str, where: str) -> ParameterSet:
    names = [s.name for s in specs]
    values = np.zeros(len(specs))
    states = {}
    for i, n in enumerate(names):
        e = entries.get(n)
        if e is None:
            if n == "aspect":
                values[i] = 1.0
            continue
        try:
            values[i] = float(e["value"])
        except (KeyError, TypeError, ValueError):
            raise FileFormatError("needs a numeric 'value'", path=path, field=f"{where}.{n}") from None
        st = e.get("state", "free")
        states[n] = (Fixed() if st == "fixed" else Prior(float(e["prior_value"]), float(e["prior_sigma"]))
                     if st == "prior" else Free())
    unknown = set(entries) - set(names)
    if unknown:
        raise FileFormatError(f"unknown parameters {sorted(unknown)}", path=path, field=where)
    return ParameterSet(specs, values, states)


def load_calibration(path) -> Calibration:
    """Stations, mounts and cameras of a result file, for use as the calibration of a later job."""
    data = read_result(path)
    solver = data.get("solver") or {}
    if solver.get("converged") is False:
        raise FileFormatError(f"this calibration did not converge ({solver.get('reason', 'no reason given')}): it "
                              "holds the solver's last iterate, not a calibration to use; calibrate again (see its "
                              "warnings) and use the calibration.json that writes", path=str(path),
                              field="solver.converged")
    cal = Calibration(source=str(path))
    for name, st in data["stations"].items():
        cal.stations[name] = _params_from(st.get("parameters", {}), STATION_PARAMETERS, str(path), f"stations.{name}")
    for name, mt in data.get("mounts", {}).items():
        st, cam = mt.get("station"), mt.get("camera")
        if not isinstance(st, str) or not isinstance(cam, str):
            raise FileFormatError("a mount needs its 'station' and 'camera'", path=str(path), field=f"mounts.{name}")
        cal.mounts[name] = (st, cam, _params_from(mt.get("parameters", {}), MOUNT_PARAMETERS, str(path),
                                                  f"mounts.{name}"))
    for name, cam in data["cameras"].items():
        dist = cam.get("distortion", "brown")
        try:
            specs = camera_specs(dist)
        except Exception:
            raise FileFormatError(f"unknown distortion model {dist!r}", path=str(path),
                                  field=f"cameras.{name}.distortion") from None
        cal.cameras[name] = _params_from(cam.get("parameters", {}), specs, str(path), f"cameras.{name}")
        cal.distortion[name] = dist
    for name, c in data.get("covariance", {}).items():
        m = np.array([[np.nan if x is None else x for x in row] for row in c["matrix"]], float)
        cal.covariance[name] = (list(c["labels"]), m)
    if data.get("joint_covariance"):
        jc = data["joint_covariance"]
        cal.joint_covariance = (list(jc["labels"]), np.array([[np.nan if x is None else x for x in row]
                                                               for row in jc["matrix"]], float))
    cal.variance_factor = (data.get("statistics") or {}).get("variance_factor")
    return cal


# ----- test values and correlations ------------------------------------------------------------------------
STATISTICS_ROW_LIMIT = 250_000  # residual rows up to which calibrate adds test values by default


def _clean(a: np.ndarray) -> list:
    return [[None if not math.isfinite(x) else float(x) for x in row] for row in np.asarray(a, float)]


MIN_REDUNDANCY = 0.03


def w_test_flags(w, redundancy, critical_w: float) -> np.ndarray:
    """Which residual rows Baarda's w-test flags: ``|w|`` above ``critical_w`` on a row the others check
    (redundancy at least :data:`MIN_REDUNDANCY`); ``w`` and ``redundancy`` of one shape (None or NaN where a
    row has none: never flagged), a bool array of that shape.  The one rule: calibrate's count
    (``tests.flagged`` of :func:`add_test_values`) and ``theograph view``'s red observations use it."""
    w = np.array(w, dtype=float)  # None -> NaN
    r = np.array(redundancy, dtype=float)
    with np.errstate(invalid="ignore"):
        return (np.nan_to_num(r) >= MIN_REDUNDANCY) & (np.abs(w) > critical_w)


def flagged_count(data: dict) -> int | None:
    """The residual rows of the result dictionary ``data`` that :func:`w_test_flags` flags, counted over its
    residual entries' ``w_test`` and ``redundancy`` with its ``tests.critical_w``; None when it has no test
    values (a result written without them)."""
    tests = data.get("tests")
    if not tests:
        return None
    n = 0
    for entry in data.get("residuals") or []:
        if entry.get("w_test") is not None and entry.get("redundancy") is not None:
            n += int(w_test_flags(entry["w_test"], entry["redundancy"], tests["critical_w"]).sum())
    return n


def add_test_values(data: dict, result, alpha: float = 0.001, power: float = 0.80) -> dict:
    """Add ``redundancy``, ``w_test`` (Baarda, a-priori sigma), ``tau_test`` (Pope, sigma0), ``mdb`` (the minimal
    detectable bias, the row's unit) and ``bnr`` (external reliability: the bias-to-noise ratio of the MDB's
    effect on the parameters) (M, m) to the residual entries of ``data`` (the dictionary of
    :func:`result_to_dict` for ``result``) from :func:`theograph.statistics.observation_statistics`, and a
    ``tests`` section (the test's alpha, critical w, the number of flagged rows); returns ``data``.  Leaves the
    values out when they cannot be computed (no degrees of freedom)."""
    from theograph.errors import TheographError
    from theograph.statistics import observation_statistics

    entries = data.get("residuals", [])
    if result.dof <= 0:
        return data
    try:
        st = observation_statistics(result, alpha=alpha, power=power)
    except (TheographError, np.linalg.LinAlgError):
        return data
    rows: dict[str, list[int]] = {}
    for i, name in enumerate(st.family):
        rows.setdefault(name, []).append(i)
    for entry in entries:
        idx = rows.get(entry.get("family"))
        if not idx:
            continue
        idx = np.array(idx)
        M = len(entry["labels"])
        m = len(entry["raw"][0]) if M and isinstance(entry["raw"][0], list) else 1
        obs, comp = st.obs[idx], st.row_in_obs[idx]
        if obs.max(initial=-1) >= M or comp.max(initial=-1) >= m:
            continue  # two families of one name: the rows cannot be told apart
        for key, values in (("redundancy", st.redundancy), ("w_test", st.w), ("tau_test", st.tau), ("mdb", st.mdb),
                            ("bnr", st.bnr)):
            a = np.full((M, m), np.nan)
            a[obs, comp] = values[idx]
            entry[key] = _clean(a)
    # a row the others hardly check (redundancy below MIN_REDUNDANCY: a control point far more precise than
    # what observes it) is not tested: its w is dominated by what the rest of the network does to it
    controlled = np.nan_to_num(st.redundancy) >= MIN_REDUNDANCY
    w = np.where(controlled, np.nan_to_num(np.abs(st.w), nan=-1.0), -1.0)
    flagged = np.flatnonzero(w_test_flags(st.w, st.redundancy, st.critical_w))
    worst = [i for i in np.argsort(-w)[:10] if w[i] >= 0]
    share = float(np.sum(w[flagged] ** 2) / np.sum(w[w > 0] ** 2)) if flagged.size else 0.0
    data["tests"] = {"alpha": alpha, "power": power, "critical_w": float(st.critical_w), "flagged": int(flagged.size),
                     "uncontrolled": int(np.sum(~controlled)), "min_redundancy": MIN_REDUNDANCY,
                     "tested": int(np.sum(controlled)),
                     "untested": [st.labels[i] for i in np.flatnonzero(~controlled)[:20]],
                     "flagged_share": share,
                     "largest_w": [{"label": st.labels[i], "family": st.family[i], "w": float(st.w[i]),
                                    "redundancy": float(st.redundancy[i])} for i in worst]}
    return data


def strong_correlations(data: dict, threshold: float = 0.95) -> list[dict]:
    """Pairs of estimated station, mount and camera parameters with |correlation| >= ``threshold``, strongest
    first, from the result dictionary's ``joint_covariance`` (empty where it has none: above
    :data:`JOINT_LIMIT` parameters, or with undetermined parameters)."""
    jc = data.get("joint_covariance")
    if not jc:
        return []
    labels = jc["labels"]
    C = np.array([[np.nan if x is None else x for x in row] for row in jc["matrix"]], float)
    d = np.sqrt(np.diag(C))
    with np.errstate(invalid="ignore", divide="ignore"):
        R = C / np.outer(d, d)
    i, j = np.triu_indices(len(labels), 1)
    keep = np.flatnonzero(np.isfinite(R[i, j]) & (np.abs(R[i, j]) >= threshold))
    out = [{"a": labels[i[k]], "b": labels[j[k]], "correlation": float(R[i[k], j[k]])} for k in keep]
    return sorted(out, key=lambda x: -abs(x["correlation"]))
