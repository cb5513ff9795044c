"""The embedded example, end to end: ``theograph demo --out DIR``.

1. simulate field data from the shipped scenario ``theograph/data/scenarios/demo.toml`` (three
   theodolite-cameras around a target volume, 12 surveyed control points, 8 targets) into ``DIR/project``;
2. load and validate that project like any user's project and calibrate every station (position,
   orientation, camera mount, focal length, principal point, radial distortion) in one adjustment;
3. intersect the targets, each imaged by two or three stations, from the calibrated stations with the
   batched forward intersection (:mod:`theograph.project.intersection`), the calibration's uncertainty
   propagated into the targets' covariances (and reported beside the measurement-only sigmas);
4. write the results (``calibration.json``, ``intersection.json``, CSV tables) and, when the report and
   visualisation modules are installed, the HTML reports of both (``report/calibration.html``,
   ``report/intersection.html``) and a rerun recording;
5. compare everything with the simulation's truth, and test the target errors against the measurement-only
   covariances (the calibration's uncertainty neglected) and the propagated ones (chi-square over all
   targets, their common calibration errors included).

The folder is checked before anything is computed (:func:`check_demo_folder`): a new or empty one, or an
earlier demo's output, whose entries of the names in :data:`OUTPUTS` are replaced (the rest of the folder
is kept, and the run says what it replaced); any other non-empty folder only with ``overwrite``.  The
results name each other by their final paths, so they are written in place, as one
(:func:`theograph.files.output.replacing`): a failure leaves the folder as it was.
"""

from __future__ import annotations

import importlib.util
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import OutputError
from theograph.files.output import replacing
from theograph.project import load_project
from theograph.project.run import Solved, add_statistics, format_statistics, save, solve_project
from theograph.project.scenario import load_scenario, simulate
from theograph.project.tables import write_tables
from theograph.units import angle_text, mm_from_m, quantity_text

SCENARIO = "demo"
# every top-level entry the demo writes into its folder (tests/test_cli_demo.py checks): these, and only
# these, are replaced in the folder of an earlier run
OUTPUTS = ("project", "calibration.json", "estimates.csv", "points.csv", "residuals.csv", "intersection.json",
           "intersection.csv", "intersection_residuals.csv", "targets_points.csv", "report", "demo.rrd")


@dataclass
class ParameterCheck:
    label: str
    unit: str
    estimate: float
    sigma: float
    truth: float

    @property
    def normalised_error(self) -> float:
        return (self.estimate - self.truth) / self.sigma if self.sigma > 0 else math.inf


@dataclass
class DemoResult:
    out: Path
    project: Path
    scenario: str
    seed: int
    counts: dict
    calibration: Solved
    intersection: object  # theograph.project.intersection.ProjectIntersection (.data: intersection.json)
    parameters: list[ParameterCheck]
    target_errors_m: dict[str, np.ndarray]
    target_sigmas_m: dict[str, np.ndarray]  # calibration uncertainty propagated
    target_stations: dict[str, list[str]]
    target_sigmas_measurement_m: dict[str, np.ndarray] = field(default_factory=dict)
    agreement: dict = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    seconds: dict = field(default_factory=dict)
    replaced: list[Path] = field(default_factory=list)  # files of an earlier run written over

    @property
    def max_normalised_error(self) -> float:
        return max(abs(p.normalised_error) for p in self.parameters)

    @property
    def target_rms_mm(self) -> np.ndarray:
        e = np.stack(list(self.target_errors_m.values()))
        return mm_from_m(np.sqrt(np.mean(e**2, axis=0)))

    def rms_sigma_mm(self, propagated: bool = True) -> np.ndarray:
        s = np.stack(list((self.target_sigmas_m if propagated else self.target_sigmas_measurement_m).values()))
        return mm_from_m(np.sqrt(np.mean(s**2, axis=0)))

    def to_dict(self) -> dict:
        cal, ix = self.calibration.data, self.intersection.data
        return {
            "ok": True, "out": str(self.out), "project": str(self.project), "scenario": self.scenario,
            "seed": self.seed, "counts": self.counts,
            "calibration": {"converged": cal["solver"]["converged"], "sigma0": cal["statistics"]["sigma0"],
                            "dof": cal["statistics"]["dof"], "observability_ok": cal["observability"]["ok"],
                            "max_abs_error_over_sigma": self.max_normalised_error,
                            "parameters": {p.label: {"estimate": p.estimate, "sigma": p.sigma, "truth": p.truth,
                                                     "unit": p.unit} for p in self.parameters}},
            "intersection": {"converged": ix["solver"]["converged"], "sigma0": ix["statistics"]["sigma0"],
                             "calibration_uncertainty": "propagate",
                             "rms_error_mm": self.target_rms_mm.tolist(),
                             "rms_sigma_propagated_mm": self.rms_sigma_mm(True).tolist(),
                             "rms_sigma_measurement_mm": self.rms_sigma_mm(False).tolist(),
                             "agreement": self.agreement,
                             "targets": {n: {"xyz_m": ix["points"][n]["xyz_m"],
                                             "sigma_mm": mm_from_m(self.target_sigmas_m[n]).tolist(),
                                             "sigma_measurement_mm": mm_from_m(self.target_sigmas_measurement_m[n]).tolist(),
                                             "error_mm": mm_from_m(e).tolist(), "stations": self.target_stations[n]}
                                         for n, e in self.target_errors_m.items()}},
            "files": [str(f) for f in self.files], "replaced": [str(f) for f in self.replaced],
            "skipped": self.skipped, "seconds": self.seconds,
        }


def _checks(solved: Solved, truth: dict) -> list[ParameterCheck]:
    out = []
    res = solved.result
    for v in res.problem.variables:
        if v.kind not in ("station", "mount", "camera"):
            continue
        tv = truth[f"{v.kind}s"][v.name]["parameters"]
        for lab, unit in zip(v.labels, v.units):
            if lab not in v.estimated_labels():
                continue
            name = lab.rpartition(".")[2]
            out.append(ParameterCheck(lab, unit, res.estimate(lab), res.sigma(lab), tv[name]))
    return out


def _module_available(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def _optional_outputs(out: Path, calibration_json: Path, intersection_json: Path, progress, files, skipped):
    """HTML report and rerun recording, when those modules are installed (imported lazily)."""
    if _module_available("theograph.report"):
        try:
            import theograph.report as report

            progress("writing the HTML reports (calibration and intersection)")
            for result in (calibration_json, intersection_json):
                files.append(Path(report.write_report(result, out / "report")))
        except OutputError:  # a folder that cannot take the files fails the demo, as for the others
            raise
        except Exception as exc:  # an optional extra must not fail the demo
            skipped.append(f"report: {type(exc).__name__}: {exc}")
    else:
        skipped.append("report: theograph.report is not installed")
    if _module_available("theograph.viz") and _module_available("rerun"):
        try:
            import theograph.viz as viz

            record = getattr(viz, "record_result", None)
            if record is None:
                raise AttributeError("theograph.viz has no record_result(result_path, rrd_path)")
            progress("writing the rerun recording")
            rrd = out / "demo.rrd"
            record(calibration_json, rrd, intersection=intersection_json)
            files.append(rrd)
        except OutputError:
            raise
        except Exception as exc:
            skipped.append(f"3-D recording: {type(exc).__name__}: {exc}")
    else:
        skipped.append("3-D recording: theograph.viz or rerun is not installed")


def intersect(project, calibration: Solved, progress=None, written_to: Path | None = None):
    """Targets of the project's intersection files from the calibrated stations and cameras, the
    calibration's joint covariance (from its solve) propagated; a
    :class:`theograph.project.intersection.ProjectIntersection` (with the sensitivities, for the joint
    covariance of all targets).  ``written_to``: the calibration's result file, named in the intersection's."""
    from dataclasses import replace

    from theograph.project.intersection import calibration_source, intersect_project

    source = calibration_source(calibration)
    if written_to is not None:
        source = replace(source, source=str(written_to))
    return intersect_project(project, source, uncertainty="propagate", sensitivity=True, progress=progress)


def agreement(ix, errors: dict) -> dict:
    """Which covariance the target errors agree with: ``e^T C^-1 e`` over all targets (3T numbers) for the
    measurement-only covariance (the calibration's uncertainty neglected, targets independent) and the
    propagated one (plus the calibration's, which correlates the targets), against the two-sided 95 % chi-square interval."""
    from theograph.distributions import chi2_quantile

    e = np.concatenate([errors[n] for n in ix.names])
    C_p = ix.joint_covariance()
    C_n = np.zeros_like(C_p)
    for i in range(len(ix.names)):
        C_n[3 * i:3 * i + 3, 3 * i:3 * i + 3] = ix.cov_measurement[i]
    dof = e.size
    lo, hi = float(chi2_quantile(0.025, dof)), float(chi2_quantile(0.975, dof))
    q_n, q_p = float(e @ np.linalg.solve(C_n, e)), float(e @ np.linalg.solve(C_p, e))
    inside_n, inside_p = lo <= q_n <= hi, lo <= q_p <= hi
    growth = float(np.mean(np.sqrt(np.trace(ix.cov, axis1=1, axis2=2)
                                   / np.trace(ix.cov_measurement, axis1=1, axis2=2))) - 1.0)
    if inside_n and inside_p:
        verdict = "both"
    elif inside_p:
        verdict = "propagated"
    elif inside_n:
        verdict = "measurement"
    else:
        verdict = "neither"
    return {"chi2_measurement": q_n, "chi2_propagated": q_p, "dof": dof, "interval_95": [lo, hi],
            "agrees_with": verdict, "sigma_increase": growth}


def agreement_text(a: dict) -> str:
    lo, hi = a["interval_95"]
    nums = (f"e^T C^-1 e = {a['chi2_measurement']:.1f} measurement only, {a['chi2_propagated']:.1f} propagated; 95 % "
            f"interval for {a['dof']} dof [{lo:.1f}, {hi:.1f}]")
    inc = f"{100 * a['sigma_increase']:.0f} %"
    return {"both": f"the errors agree with both sigmas ({nums}): the calibration adds only {inc} to the sigmas "
                    "here",
            "propagated": f"the errors agree with the propagated sigmas, not with the measurement-only ones ({nums})",
            "measurement": f"the errors agree with the measurement-only sigmas; the propagated ones are too large "
                           f"({nums})",
            "neither": f"the errors agree with neither sigma ({nums})"}[a["agrees_with"]]


def earlier_demo(out: Path) -> bool:
    """True when folder ``out`` holds an earlier demo's output: its simulated project and calibration."""
    from theograph.cli.cmd_simulate import simulated

    project = out / "project" / "project.toml"
    return (out / "calibration.json").is_file() and project.is_file() and simulated(project)


def check_demo_folder(out, overwrite: bool = False) -> list[str]:
    """The entries of folder ``out`` the demo will replace (names of :data:`OUTPUTS` that exist), after
    checking that it may: ``out`` is new or empty, holds an earlier demo's output (:func:`earlier_demo`), or
    ``overwrite`` is given; else :class:`OutputError` (exit code 2) saying what is there."""
    out = Path(out)
    if not out.is_dir():
        return []  # new (or not a folder: prepare_folder says so)
    present = sorted(p.name for p in out.iterdir())
    if not present:
        return []
    replaced = [n for n in OUTPUTS if n in present]
    if overwrite or earlier_demo(out):
        return replaced
    shown = ", ".join(present[:6]) + (f", ... ({len(present)} entries)" if len(present) > 6 else "")
    would = (f"; --overwrite replaces its {', '.join(replaced)} and keeps the rest" if replaced else
             "; --overwrite writes the demo's files beside them")
    raise OutputError(f"--out {out} is not empty and holds no earlier demo output (it has {shown}): choose a new "
                      f"or empty folder{would}", path=out)


def run_demo(out, seed: int | None = None, progress=None, extras: bool = True, overwrite: bool = False) -> DemoResult:
    """Run the demo into directory ``out`` (see the module docstring; ``overwrite``: write into a non-empty
    folder that holds no earlier demo output)."""
    progress = progress or (lambda msg: None)
    out = Path(out)
    replacing_names = check_demo_folder(out, overwrite)
    if replacing_names:
        progress(f"replacing the earlier demo output in {out}: {', '.join(replacing_names)} (the rest is kept)")
    with replacing(out, OUTPUTS) as replaced:
        d = _run(out, seed, progress, extras)
    d.replaced = sorted(replaced)
    return d


def _run(out: Path, seed: int | None, progress, extras: bool) -> DemoResult:
    t0 = time.perf_counter()
    seconds = {}
    sc = load_scenario(SCENARIO)
    progress(f"simulating scenario {sc.name!r}")
    sim = simulate(sc, out / "project", seed=seed, progress=progress)
    seconds["simulate"] = time.perf_counter() - t0

    t = time.perf_counter()
    project = load_project(sim.project)
    progress("calibrating every station")
    cal = solve_project(project, "calibration", progress=progress)
    add_statistics(cal, progress=progress)  # the w-tests as calibrate writes them (theograph view shows them)
    seconds["calibrate"] = time.perf_counter() - t
    cal_json = save(cal, out / "calibration.json")
    frame = project.frame.frame if project.frame else None
    crs = project.frame.crs if project.frame else None
    files = [sim.project, cal_json, *write_tables(cal.data, out, frame, crs)]

    t = time.perf_counter()
    progress("intersecting the targets (calibration uncertainty propagated)")
    ix = intersect(project, cal, progress, written_to=cal_json)
    seconds["intersect"] = time.perf_counter() - t
    from theograph.project.intersection import write_outputs

    ix_files = write_outputs(ix, out)
    ix_json = ix_files[0]
    files += [*ix_files, *write_tables(ix.data, out, frame, crs, prefix="targets_", which=("points",))]

    truth = sim.truth
    checks = _checks(cal, truth)
    errors, sigmas, measurement, seen = {}, {}, {}, {}
    for i, te in enumerate(ix.targets):
        n = te.name
        errors[n] = ix.points[i] - np.asarray(truth["points"][n]["xyz_m"])
        sigmas[n] = ix.sigma[i]
        measurement[n] = ix.sigma_measurement[i]
        seen[n] = list(te.stations)
    agree = agreement(ix, errors)
    skipped: list[str] = [f"target {u.text()}" for u in ix.unresolved]
    if extras:
        _optional_outputs(out, cal_json, ix_json, progress, files, skipped)
    seconds["total"] = time.perf_counter() - t0
    return DemoResult(out, sim.project, sc.name, truth["seed"], sim.counts, cal, ix, checks, errors, sigmas, seen,
                      measurement, agree, files, skipped, seconds)


def natural_key(name: str):
    """'T10' after 'T9'."""
    import re

    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)]


# ----------------------------------------------------------------------------------- text
def format_demo(d: DemoResult) -> str:
    c = d.counts
    cal = d.calibration.data
    lines = [
        f"theograph demo: {len(cal['stations'])} theodolite-cameras, {c['control_points']} control points, "
        f"{c['targets']} targets (scenario {d.scenario!r}, seed {d.seed})",
        "",
        f"1. Simulated field data -> {d.project.parent}",
        f"   {c['images']} images of control points (face left and right), {c['target_images']} images of targets",
        "",
        "2. Calibration of every station: " + format_statistics(cal),
        f"   {'parameter':<18} {'estimate':>14} {'sigma':>12} {'error':>11} {'error/sigma':>11}",
    ]
    for p in d.parameters:
        name = p.label.split(".", 1)[1]
        if p.unit == "rad":
            est = angle_text(p.estimate, azimuth=name == "orientation", decimals_deg=5, decimals_arcsec=1)
        elif p.unit == "m":
            est = f"{p.estimate:.4f} m"
        else:
            est = f"{p.estimate:.4g}{' px' if p.unit == 'px' else ''}"
        sig = quantity_text(p.sigma, p.unit)
        err = quantity_text(p.estimate - p.truth, p.unit, signed=True)
        lines.append(f"   {p.label:<18} {est:>14} {sig:>12} {err:>11} {p.normalised_error:>+11.2f}")
    obs = d.calibration.result.observability
    lines += [f"   largest |error|/sigma: {d.max_normalised_error:.2f} over {len(d.parameters)} parameters",
              "   observability: " + (obs.text() if obs else "n/a"), ""]
    ix = d.intersection.data
    st = ix["intersection"]["statistics"]
    lines += [f"3. Intersection of {len(d.target_errors_m)} targets from the calibrated stations (batched, "
              f"calibration uncertainty propagated): {st['observations']} observations, chi2 = {st['chi2']:.2f} "
              f"on {st['dof']} dof, sigma0 = "
              + ("n/a" if st["variance_factor"] is None else f"{math.sqrt(st['variance_factor']):.3f}")
              + f", {st['seconds']:.2f} s",
              f"   {'target':<7} {'stations':<10} {'x_m':>9} {'y_m':>9} {'z_m':>9}   {'sigma x/y/z mm':>14}"
              f" {'(measurement only)':>18}   {'error x/y/z mm':>16}"]
    for n, e in d.target_errors_m.items():
        xyz = ix["points"][n]["xyz_m"]
        sig = "/".join(f"{mm_from_m(v):.1f}" for v in d.target_sigmas_m[n])
        meas = "/".join(f"{mm_from_m(v):.1f}" for v in d.target_sigmas_measurement_m[n])
        err = "/".join(f"{mm_from_m(v):+.1f}" for v in e)
        lines.append(f"   {n:<7} {','.join(d.target_stations[n]):<10} {xyz[0]:>9.4f} {xyz[1]:>9.4f} {xyz[2]:>9.4f}"
                     f"   {sig:>14} {'(' + meas + ')':>18}   {err:>16}")
    rms, sp, sn = d.target_rms_mm, d.rms_sigma_mm(True), d.rms_sigma_mm(False)
    lines += [f"   RMS error x/y/z: {rms[0]:.1f} / {rms[1]:.1f} / {rms[2]:.1f} mm; RMS sigma propagated "
              f"{sp[0]:.1f} / {sp[1]:.1f} / {sp[2]:.1f} mm, measurement only {sn[0]:.1f} / {sn[1]:.1f} / {sn[2]:.1f} mm",
              f"   {agreement_text(d.agreement)}" if d.agreement else "", "", "4. Files:"]
    lines += [f"   {f}" for f in d.files]
    if d.replaced:
        names = [str(f.relative_to(d.out)) if f.is_relative_to(d.out) else str(f) for f in d.replaced]
        lines.append(f"   (replaced {len(names)} file(s) of the earlier run: {', '.join(names[:8])}"
                     + (", ..." if len(names) > 8 else "") + ")")
    for s in d.skipped:
        lines.append(f"   (skipped {s})")
    lines += ["", *next_steps(d), "", f"Done in {d.seconds['total']:.1f} s."]
    return "\n".join(lines)


def next_steps(d: DemoResult) -> list[str]:
    """What to do with the demo's output, as printed lines that work as written: the HTML reports as
    ``file://`` addresses for a browser, the command that opens the 3-D recording (rerun-sdk's viewer) and the
    one that calibrates the simulated project by itself (which prints its own next steps)."""
    from theograph.arguments import command

    html = [f for f in d.files if f.suffix == ".html"]
    rrd = [f for f in d.files if f.suffix == ".rrd"]
    steps = []
    if html:
        steps.append("open in a browser: " + "  ".join(Path(f).resolve().as_uri() for f in html))
    if rrd:
        steps.append(command("rerun", rrd[0]) + "    # the 3-D recording in rerun's viewer")
    steps.append(command("theograph", "calibrate", d.project) + "    # the simulated project by itself")
    return ["next: " + steps[0]] + ["      " + s for s in steps[1:]]
