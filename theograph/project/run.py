"""Solving a project and recording the result: what ``theograph calibrate`` and ``theograph demo`` do.

:func:`solve_project` builds the problem of one role and solves it with the project's solver settings;
:func:`result_dict` makes the result-file dictionary (schema ``theograph.result/2``, via
:func:`theograph.results.result_to_dict`) with the project summary and each station's camera, so that
:func:`theograph.results.load_calibration` gets the station-camera pairs back.  :func:`format_estimates`
prints estimates with sigmas and units for people; :func:`summary` is the ``--json`` summary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from theograph.datum import describe_datum, with_inner_constraints
from theograph.errors import ConvergenceError, GeometryError
from theograph.project.build import Built, build_problem
from theograph.project.model import Project
from theograph.project.plausibility import SIGMA0_REASON
from theograph.results import gimbal_note, parameters_text, pose_sigmas, result_to_dict, write_json_atomic
from theograph.statistics import global_bounds, global_test_text, test_value_text
from theograph.units import angle_text, mm_from_m, significant_text


@dataclass
class Solved:
    project: Project
    built: Built
    result: object  # theograph.solver.SolveResult
    data: dict  # the result-file dictionary


def solve_project(project: Project, role: str = "calibration", calibration=None, progress=None,
                  on_deficiency: str | None = None, covariance: str = "all") -> Solved:
    """Build and solve the ``role`` observations of ``project``.  Raises ObservabilityError (with a
    report) when the data cannot determine the estimated parameters, unless ``on_deficiency='report'``."""
    from theograph.solver import SolverSettings, numerically, solve

    with numerically():
        built = build_problem(project, role, calibration)
    sp = project.solver
    settings = SolverSettings(method=sp.method, max_iterations=sp.max_iterations,
                              relative_tolerance=sp.relative_tolerance,
                              on_deficiency=on_deficiency or sp.on_deficiency, covariance=covariance,
                              progress=progress)
    if progress:
        n_obs = sum(len(o) for o in project.observations_for(role))
        progress(f"{role}: {n_obs} observations, {len(built.stations)} station(s), "
                 f"{len(built.control_points)} control and {len(built.tie_points)} unknown point(s), "
                 f"{built.problem.structure.n_estimated} unknowns")
        if built.unused_stations:
            progress(f"not in this solve (no {role} observations): {', '.join(built.unused_stations)}")
    if progress and built.starts is not None:
        for note in built.starts.notes + built.start_notes:
            progress("starting values: " + note.text())
    try:
        result = solve(built.problem, settings)
    except (GeometryError, ConvergenceError) as exc:
        # a start in the wrong basin often ends with points behind the camera: other hypotheses may not
        if built.starts is None or not built.starts.alternatives:
            _raise_with_starts(exc, built)
        result = exc
    restarts = []
    if role != "intersection":
        built, result, restarts = _restart_if_implausible(project, role, built, result, settings, progress)
    result = with_inner_constraints(result)
    solved = Solved(project, built, result, result_dict(project, built, result))
    if built.starts is not None:
        solved.data["starting_values"] = {"notes": [n.to_dict() for n in built.starts.notes + built.start_notes],
                                          "hypothesis": built.starts.hypothesis, "restarts": restarts,
                                          "warnings": _start_warnings(built, restarts)}
    if role == "calibration":
        _add_direction_maps(solved, progress)
    if built.warnings:
        solved.data["warnings"] = list(built.warnings)
    if built.start_warnings:
        solved.data["start_warnings"] = list(built.start_warnings)
    if built.notes:
        solved.data["notes"] = list(built.notes)
        if progress:
            for n in built.notes:
                progress("note: " + n)
    return solved


def _add_direction_maps(solved: Solved, progress) -> None:
    """The result's ``direction_uncertainty`` section (:mod:`theograph.direction_uncertainty`) for a
    converged calibration whose cameras' parameters all have covariances; otherwise a note says why not."""
    from theograph.errors import TheographError
    from theograph.project.direction_maps import direction_maps

    result = solved.result
    if not result.converged or result.covariances is None or not solved.built.station_cameras:
        return
    if result.undetermined:
        solved.data.setdefault("notes", []).append(
            "no direction-uncertainty maps: some parameters are undetermined (held at their starting values)")
        return
    cams = solved.project.cameras
    sizes = {n: (c.width_px, c.height_px) for n, c in cams.items() if c.width_px and c.height_px}
    try:
        solved.data["direction_uncertainty"] = direction_maps(solved, sizes)
    except TheographError as exc:
        solved.data.setdefault("notes", []).append(f"no direction-uncertainty maps: {exc}")
        return
    if progress:
        progress(f"direction-uncertainty maps of {len(solved.data['direction_uncertainty']['cameras'])} camera(s)")


def _raise_with_starts(exc: Exception, built: Built):
    """Re-raise ``exc``, naming the starting values that could not be computed (they started at zero) and what
    the build found suspicious (given poses that do not fit their images)."""
    missing = [n.text() for n in (built.starts.notes if built.starts is not None else []) if n.computed is False]
    missing += list(built.warnings) + list(built.start_warnings)
    if not missing:
        raise exc
    raise type(exc)(f"{exc}; {'; '.join(missing)}") from None


def _start_warnings(built: Built, restarts: list) -> list[str]:
    """What the user must know about where the solution started: a solution every start left implausible,
    or the project file's own starting values replaced by computed ones."""
    out = []
    kept = next((r for r in restarts if r.get("kept")), None)
    if restarts and kept is None and restarts[0].get("implausible"):
        kept = restarts[0]
    # sigma0 alone is the global test's doubt (see doubts): the warning names the other signs
    signs = [r for r in (kept or {}).get("implausible", []) if not r.startswith(SIGMA0_REASON)]
    if signs:
        out.append("the solution looks implausible (" + "; ".join(signs) + ")"
                   + (" from every starting hypothesis" if len(restarts) > 1 else "")
                   + ": check the largest w-tests for gross blunders (a misidentified point, a mistyped pixel) "
                   "or try robust = \"huber\"; a model that cannot represent the instrument ends the same way")
    if kept is not None and kept.get("hypothesis", 0) > 0 and built.starts.gave:
        out.append(f"the project file's starting values {'failed' if 'error' in restarts[0] else 'ended implausibly'}"
                   f"; the solution started from computed values instead (hypothesis {kept['hypothesis']})")
    return out


def _check(project: Project, built: Built, result) -> list[str]:
    from theograph.project.plausibility import implausible

    cams = {c: (project.cameras[c].width_px, project.cameras[c].height_px) for c in built.cameras}
    starts = {c: float(built.starts.project.cameras[c].params["focal_px"]) for c in built.cameras}
    return implausible(built.problem, result, cams, starts)


def _restart_if_implausible(project, role, built, result, settings, progress):
    """When the solution looks like a wrong minimum (:mod:`theograph.project.plausibility`), or ``result`` is
    the error the solve ended with, solve again from each alternative starting hypothesis and keep the best:
    a plausible solution before an implausible one, then the lower cost.  Re-raises the first error when
    every hypothesis fails.  Returns (built, result, restarts: what was tried, for the result file)."""
    from theograph.errors import TheographError
    from theograph.project.starting import Starts
    from theograph.solver import solve

    failed = isinstance(result, Exception)
    if failed and (built.starts is None or not built.starts.alternatives):
        raise result
    reasons = [str(result)] if failed else _check(project, built, result)
    if not reasons or built.starts is None or not built.starts.alternatives:
        return built, result, [{"hypothesis": 0, "cost": result.cost, "implausible": reasons}] if reasons else []
    if progress:
        what = "the solve failed" if failed else "the solution looks implausible"
        progress(f"{what} ({'; '.join(reasons)}): restarting from {len(built.starts.alternatives)} other starting "
                 "hypotheses")
    tried = [] if failed else [(True, result.cost, 0, built, result)]
    log = [{"hypothesis": 0, "error": reasons[0]} if failed else {"hypothesis": 0, "cost": result.cost,
                                                                  "implausible": reasons}]
    for k, alt in enumerate(built.starts.alternatives, start=1):
        try:
            b = build_problem(alt, role, starts=Starts(alt, built.starts.notes, [], k))
            r = solve(b.problem, settings)
        except TheographError as exc:
            log.append({"hypothesis": k, "error": str(exc)})
            continue
        why = _check(project, b, r)
        log.append({"hypothesis": k, "cost": r.cost, "implausible": why})
        tried.append((bool(why), r.cost, k, b, r))
    if not tried:
        raise result
    tried.sort(key=lambda t: (t[0], t[1]))
    _, cost, k, b, r = tried[0]
    for e in log:
        e["kept"] = e["hypothesis"] == k
    # another plausible minimum whose cost is within 1 % (but not the same minimum, 1e-6): the data hardly
    # prefer one; the user should know
    close = [t for t in tried[1:] if not t[0] and 1e-6 < (t[1] - cost) / max(cost, 1e-300) < 0.01]
    if close:
        log.append({"close_minima": [t[2] for t in close],
                    "note": f"hypothesis {close[0][2]} ends in another minimum whose cost is within "
                            f"{100 * (close[0][1] - cost) / cost:.2g} % of the kept one"})
    if progress:
        def short(text):
            return text if len(text) <= 90 else text[:87] + "..."

        progress(f"kept starting hypothesis {k} (cost {cost:.6g}); " + "; ".join(
            f"hypothesis {e['hypothesis']}: " + (f"cost {e['cost']:.6g}" if "cost" in e else short(e["error"]))
            for e in log if "hypothesis" in e and e["hypothesis"] != k))
        if close:
            progress(log[-1]["note"])
    return b, r, log


def result_dict(project: Project, built: Built, result) -> dict:
    info = project.summary()
    info["role"] = built.role
    data = result_to_dict(result, info)
    if data.get("observability"):
        # The condition number is infinite when no instrument parameter is estimated (an intersection).
        data["observability"] = _finite_only(data["observability"])
    for name, entry in data["stations"].items():
        entry["cameras"] = built.station_cameras.get(name, [])
    for name, entry in data["points"].items():
        entry["kind"] = "control" if name in built.control_points else "unknown"
    if built.role != "intersection":
        # which datum the covariances are in (a free network's: the exact inner-constraint covariances)
        data["datum"] = {"type": project.datum.kind,
                         "text": getattr(result, "datum", None) or describe_datum(result.problem)}
    return data


def _finite_only(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_only(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite_only(v) for v in obj]
    return obj


def add_statistics(solved: Solved, mode: str = "auto", progress=None) -> None:
    """Test values (redundancy numbers, w-tests, MDB) and strong correlations into the result dictionary:
    ``mode`` 'never', 'always' or 'auto' (up to STATISTICS_ROW_LIMIT residual rows), as calibrate's
    --statistics."""
    from theograph.results import STATISTICS_ROW_LIMIT, add_test_values, strong_correlations

    progress = progress or (lambda msg: None)
    result, data = solved.result, solved.data
    data["correlations"] = strong_correlations(data)
    if mode == "never":
        return
    if mode == "auto" and result.n_rows > STATISTICS_ROW_LIMIT:
        progress(f"observation tests skipped: {result.n_rows} residual rows (more than {STATISTICS_ROW_LIMIT}; "
                 "--statistics always computes them)")
        return
    progress("observation tests: redundancy numbers, w-tests, MDB")
    add_test_values(data, result)


def save(solved: Solved, path) -> Path:
    return write_json_atomic(path, solved.data)


# ----------------------------------------------------------------------------------- for people


def _fmt_param(name: str, p: dict) -> tuple[str, str]:
    v, s, unit = p["value"], p.get("sigma"), p["unit"]
    if p.get("undetermined"):
        s = None
    if unit == "rad":
        # an orientation is an azimuth; a head mounted tilted or a camera turned on its mount reads in degrees
        val = angle_text(v, azimuth=name == "orientation")
        sig = "undetermined" if s is None else angle_text(s, decimals_arcsec=2)
    elif unit == "m":
        val = f"{v:.4f} m"
        sig = "undetermined" if s is None else f"{mm_from_m(s):.2f} mm"
    elif unit == "px":
        val = f"{v:.3f} px"
        sig = "undetermined" if s is None else f"{s:.3f} px"
    else:
        val = f"{v:.6g}"
        sig = "undetermined" if s is None else f"{s:.3g}"
    return val, sig


def format_estimates(data: dict, show_fixed: bool = False) -> str:
    """Estimated station and camera parameters with sigmas and units, as text."""
    lines = ["Sigmas of the estimates from the observations' stated sigmas (multiply by sigma0 for a-posteriori)"]
    for section, title in (("stations", "Station"), ("mounts", "Mount"), ("cameras", "Camera")):
        for var, entry in data.get(section, {}).items():
            cam = (f" (camera {entry['camera']} on station {entry['station']})" if section == "mounts"
                   else f" (camera{'s' if len(entry['cameras']) > 1 else ''} {', '.join(entry['cameras'])})"
                   if entry.get("cameras") else "")
            shown = [(name, p) for name, p in entry["parameters"].items()
                     if show_fixed or p.get("state") != "fixed"]
            if not shown:
                lines.append(f"{title} {var}{cam}: every parameter fixed")
                continue
            lines.append(f"{title} {var}{cam}")
            lines.append(f"  {'parameter':<15} {'estimate':>20} {'sigma':>14}  state")
            for name, p in shown:
                val, sig = _fmt_param(name, p)
                lines.append(f"  {name:<15} {val:>20} {sig:>14}  {p.get('state', '')}")
    poses = data.get("poses") or {}
    if poses:
        lines.append(f"Free images ({len(poses)}): projection centre and omega, phi, kappa")
        lines.append(f"  {'image':<10} {'x_m':>10} {'y_m':>10} {'z_m':>10}  {'sigma x/y/z mm':>16}  "
                     f"{'omega_deg':>10} {'phi_deg':>10} {'kappa_deg':>10}  {'sigma omega/phi/kappa':>21}")
        for name, entry in poses.items():
            par = entry["parameters"]
            held, sig_m, sig_rad = pose_sigmas(entry)
            pos = "held" if held else "/".join("-" if s is None else significant_text(mm_from_m(s), 2) for s in sig_m)
            rot = "held" if held else "/".join("-" if s is None else angle_text(s, significant=3) for s in sig_rad)
            opk = " ".join(f"{a:10.5f}" for a in entry["omega_phi_kappa_deg"])
            lines.append(f"  {name:<10} {par['x']['value']:10.4f} {par['y']['value']:10.4f} {par['z']['value']:10.4f}"
                         f"  {pos:>16}  {opk}  {rot:>21}")
        note = gimbal_note(poses)
        if note:
            lines.append(f"  {note}")
    from theograph.project.tables import vector_estimates

    vectors = vector_estimates(data)
    if vectors:
        lines.append("Orientations of the direction sets (and other vector unknowns)")
        lines.append(f"  {'unknown':<30} {'estimate':>20} {'sigma':>14}")
        for var, name, unit, value, sigma in vectors:
            val, sig = _fmt_param(name, {"value": value, "sigma": sigma, "unit": unit})
            lines.append(f"  {var + '.' + name:<30} {val:>20} {sig:>14}")
    return "\n".join(lines)


def format_statistics(data: dict) -> str:
    st, so = data["statistics"], data["solver"]
    s0 = st.get("sigma0")
    text = (f"{'converged' if so['converged'] else 'NOT converged'} ({so['reason']}) after "
            f"{len(so['iterations'])} iterations in {so['seconds']:.2f} s; "
            f"{st['n_rows']} residual rows, {st['n_parameters']} unknowns, {st['dof']} degrees of freedom, "
            f"sigma0 = {'n/a' if s0 is None else f'{s0:.3f}'}")
    test = global_test_text(st)
    if (data.get("datum") or {}).get("type") == "free":
        text += "\ndatum: " + data["datum"]["text"]
    return text if test is None else text + "\n" + test


def format_starting(data: dict) -> str:
    """What calibrate computed as starting values, in one line, and WARNING lines ('' when nothing)."""
    sv = data.get("starting_values") or {}
    notes = [n for n in sv.get("notes", []) if n.get("computed", True)]
    given = [n for n in sv.get("notes", []) if n.get("given")]
    lines = []
    if given:
        lines.append("Starting values given: " + "; ".join(f"{n['variable']} ({n['how']})" for n in given))
    if notes:
        lines.append("Starting values computed: " + "; ".join(f"{n['variable']} ({parameters_text(n['parameters'])})"
                                                            for n in notes) + " (the result file's starting_values says how)")
    lines += [f"WARNING: {w}" for w in sv.get("warnings", [])]
    return "\n".join(lines)


def format_robust(data: dict) -> str:
    """Per robust observation group: the kernel, the scale it used (estimated or a priori), how many
    observations it down-weighted, and a WARNING line where that was more than a tenth ('' without robust
    kernels)."""
    groups = data.get("robust") or []
    if not groups:
        return ""
    lines = ["Robust estimation:"] + [f"  {g['text']}" for g in groups]
    lines += [f"WARNING: {g['warning']}" for g in groups if g["warning"]]
    return "\n".join(lines)


def doubts(data: dict, alpha: float = 0.05) -> list[str]:
    """Why a converged solution is not to be trusted as it stands, in words: the global test rejected
    (sigma0 far from 1), the starting-value warnings (a solution that looks implausible) and what the build
    found suspicious (a misnamed point); beside any of them, as a likely cause, the warnings about the start
    (:func:`warnings_about_start`); [] when none.  ``calibrate`` prints them last and, with ``--strict``,
    exits with 3."""
    st = data.get("statistics") or {}
    out = []
    text = global_test_text(st, alpha)
    if text is not None and text.startswith("global test REJECTED"):
        lo, hi = global_bounds(st["dof"], alpha)
        why = misfit_diagnosis(data, alpha)
        why = why.strip() if why else ""
        out.append(f"sigma0 = {st['sigma0']:.3g} is far from 1 (the global test rejects the variance factor "
                   f"{st['variance_factor']:.4g}, outside [{lo:.3f}, {hi:.3f}])"
                   + (f": {why[0].lower() + why[1:]}" if why else ""))
    out += list((data.get("starting_values") or {}).get("warnings", [])) + list(data.get("warnings", []))
    return out + warnings_about_start(data) if out else []


def warnings_about_start(data: dict) -> list[str]:
    """What the build found suspicious about the start (a given pose whose rays miss the points the images
    place): a note about the starting values, no doubt about a solution that converged plausibly from them."""
    return list(data.get("start_warnings", []))


def format_tests(data: dict, show: int = 5) -> str:
    """Baarda's w-tests in words: how many rows are flagged, the largest ones ('' without them)."""
    t = data.get("tests")
    if not t:
        return ""
    lines = [f"w-tests (alpha {t['alpha']:g}, critical {t['critical_w']:.2f}): {t['flagged']} residual row(s) "
             f"flagged" + (", largest:" if t["largest_w"] else "")]
    for e in t["largest_w"][:show]:
        mark = "  <- check" if abs(e["w"]) > t["critical_w"] else ""
        w = test_value_text(e["w"], t["critical_w"], signed=True)
        lines.append(f"  {e['label']:<44} w = {w:>7}  redundancy {e['redundancy']:.2f}{mark}")
    if t.get("uncontrolled"):
        named = ", ".join(t.get("untested", [])[:4]) + (", ..." if t["uncontrolled"] > 4 else "")
        lines.append(f"  ({t['uncontrolled']} row(s) with redundancy below {t['min_redundancy']:g} are not tested: "
                     f"the other observations hardly check them: {named})")
    diagnosis = misfit_diagnosis(data)
    if diagnosis:
        lines.append(diagnosis)
    return "\n".join(lines)


def misfit_diagnosis(data: dict, alpha: float = 0.05) -> str | None:
    """When the global test says the residuals are too large: blunders (a few rows carry most of the misfit)
    or a model error (the misfit is spread over many rows), in words; None when the test passes."""
    st, t = data.get("statistics") or {}, data.get("tests")
    text = global_test_text(st, alpha)
    if not t or not text or "larger than the sigmas" not in text:
        return None
    few = max(3, int(0.05 * max(1, t.get("tested", 0))))
    if t["flagged"] and t["flagged"] <= few and t.get("flagged_share", 0.0) >= 0.5:
        return (f"  The {t['flagged']} flagged row(s) carry {100 * t['flagged_share']:.0f} % of the misfit: "
                "probably blunders; check them first.")
    top = t.get("largest_w", [])
    if t["flagged"] and len(top) > 1 and abs(top[0]["w"]) >= 2.0 * abs(top[1]["w"]):
        # one gross error raises its neighbours' w too (it is spread by the adjustment): it stands out
        return (f"  The largest w ({top[0]['w']:+.1f}, {top[0]['label']}) stands far above the next "
                f"({top[1]['w']:+.1f}): probably a blunder there, which raises the others' w too; check it first.")
    spread = (f"{t['flagged']} flagged, carrying {100 * t.get('flagged_share', 0.0):.0f} % of it"
              if t["flagged"] <= few else f"{t['flagged']} of {t.get('tested', '?')} tested rows flagged")
    s0 = (data.get("statistics") or {}).get("sigma0")
    if t.get("tested") and t["flagged"] > 0.3 * t["tested"] and s0:
        # nearly every row beyond its sigma: the sigmas, before any model term
        return (f"  The misfit is spread over nearly every row ({spread}): the a-priori sigmas look about "
                f"{s0:.2g} times too small for these data (or a model error, e.g. a parameter held fixed that the "
                "data need).")
    return (f"  The misfit is spread over many rows ({spread}): a model error rather than blunders, e.g. a "
            "parameter held fixed that the data need (encoder scale or eccentricity, axis errors, lens "
            "distortion), or sigmas too small.")


def format_correlations(data: dict, show: int = 10) -> str:
    """The strongly correlated parameter pairs ('' when there are none)."""
    c = data.get("correlations") or []
    if not c:
        return ""
    lines = ["Strongly correlated parameters (|correlation| >= 0.95; the data hardly tell them apart):"]
    for e in c[:show]:
        lines.append(f"  {e['a']:<28} {e['b']:<28} {e['correlation']:+.4f}")
    if len(c) > show:
        lines.append(f"  ... and {len(c) - show} more pairs (in the result file's 'correlations')")
    return "\n".join(lines)


def format_points(data: dict, names=None, truth: dict | None = None) -> str:
    """Point coordinates with sigmas (mm) and, with ``truth`` {name: xyz}, the errors (mm)."""
    lines = [f"  {'point':<8} {'x_m':>11} {'y_m':>11} {'z_m':>11}   {'sigma x/y/z mm':>23}"
             + ("   error x/y/z mm" if truth else "")]
    for n in names if names is not None else data["points"]:
        p = data["points"][n]
        xyz = p["xyz_m"]
        sig = p.get("sigma_m") or [None] * 3
        sigs = "/".join("-" if s is None else significant_text(mm_from_m(s), 2) for s in sig)
        line = f"  {n:<8} {xyz[0]:>11.4f} {xyz[1]:>11.4f} {xyz[2]:>11.4f}   {sigs:>23}"
        if truth and n in truth:
            err = "/".join(significant_text(mm_from_m(a - b), 2, signed=True) for a, b in zip(xyz, truth[n]))
            line += f"   {err}"
        lines.append(line)
    return "\n".join(lines)


def summary(data: dict, result_path=None) -> dict:
    """The ``--json`` summary: statistics, observability, every estimated parameter with its sigma."""
    est = {}
    for section in ("stations", "mounts", "cameras"):
        for var, entry in data.get(section, {}).items():
            for name, p in entry["parameters"].items():
                if p.get("state") != "fixed":
                    est[f"{var}.{name}"] = {"value": p["value"], "sigma": p.get("sigma"), "unit": p["unit"],
                                            "state": p.get("state")}
    obs = data.get("observability") or {}
    st = data["statistics"]
    return {"ok": bool(data["solver"]["converged"]), "converged": data["solver"]["converged"],
            "reason": data["solver"]["reason"], "iterations": len(data["solver"]["iterations"]),
            "sigma0": st.get("sigma0"), "dof": st["dof"], "n_rows": st["n_rows"], "n_parameters": st["n_parameters"],
            "observability": {"ok": obs.get("ok"), "findings": [f["message"] for f in obs.get("findings", [])]},
            "robust": data.get("robust", []),
            "warnings": [g["warning"] for g in data.get("robust", []) if g["warning"]]
                        + list((data.get("starting_values") or {}).get("warnings", [])) + warnings_about_start(data),
            "result": None if result_path is None else str(result_path), "estimates": est,
            "points": {n: {"xyz_m": p["xyz_m"], "sigma_m": p.get("sigma_m")} for n, p in data["points"].items()
                       if not p.get("fixed")}}

