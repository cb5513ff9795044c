"""Document 001 study: the linearised precision angle method, PAGM and the rigorous collimator graph on the
same simulated data, against principal-point offset and field angle, and in the Table 1 scenario.

Every trial runs one simulated bench (:class:`theograph.documents.doc001.scenario.SimulatedCollimatorBench`,
rigorous physics, independent of the factor graph's model code) through the document's PAGM procedure with
``n_groups`` groups (4, as in Table 1) on the x axis, recording what a turntable driver would: the absolute
encoder reading and both image coordinates of every measurement (:class:`RecordingAxis`).  On that one data
set it evaluates

- ``pa``: the precision angle method, eqs (4)-(5), on group 1 (zero with the star at the CCD centre), with
  its eq (7)-(8) sigmas;
- ``pagm``: PAGM over all groups (consistency adjustment "minimise"), with its formal u and a-posteriori u;
- ``pooled``: eq (3) fitted to all groups at once (the linear model with all the data; reference);
- ``rig1``: the rigorous factor graph (:func:`theograph.documents.doc001.rigorous.solve_lab`, one-axis model) on group
  1's data only, i.e. the same data as ``pa``;
- ``rig``: the rigorous graph on all groups' data, i.e. the same data as ``pagm``;

and compares x0 and f (errors against the truth, um).  The theoretical error of the linearised model
(eq 2 with d_alpha ~ x0/f) is :func:`theograph.documents.doc001.baseline.truncation_bias` on the plan: exact for
``pa``; for ``pooled`` the group-1 error divided by the number of groups (later groups are zeroed within
noise of the principal point, where the truncation error vanishes); none for ``pagm`` (see
:func:`theory`); zero for the rigorous model.

Pixels: the bench's CCD-frame metres become pixels with the scenario's pixel pitch and the CCD centre at
((W - 1)/2, (H - 1)/2) of a nominal W x H = 4096 x 4096 sensor (it only fixes the pixel origin; off-sensor
images of the Table 1 field are kept, as in the document).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from theograph.documents.doc001.baseline import pooled_fit, run_pagm, truncation_bias
from theograph.documents.doc001.rigorous import CollimatorReadings, LabSettings, solve_lab
from theograph.documents.doc001.scenario import (
    CollimatorScenario,
    realistic_scenario,
    table1_scenario,
)
from theograph.documents.doc001.studies import STUDY_NAMES
from theograph.errors import InputError
from theograph.experiments.runner import (
    Levels,
    Trial,
    attempt,
    failure_counts,
    group_by_level,
    not_converged,
    plan_trials,
    run_trials,
    write_rows_csv,
)
from theograph.files.output import staged
from theograph.model.parameters import camera_parameters, station_parameters
from theograph.progress import counting
from theograph.units import deg_from_rad, from_internal, rad_from_deg, to_internal

__all__ = [
    "METHODS",
    "NOMINAL_SENSOR_PX",
    "STUDY_NAMES",
    "Record",
    "RecordingAxis",
    "StudyPayload",
    "StudyResult",
    "collimator_trial",
    "plot_study",
    "readings_from_records",
    "run_all",
    "run_study",
    "study_default_levels",
    "study_scenarios",
    "summarise",
    "theory",
    "truth_parameters",
    "write_csv",
    "write_trials_csv",
    "written_files",
]

METHODS = ("pa", "pagm", "pooled", "rig1", "rig", "rigabs")
METHOD_TITLES = {"pa": "precision angle (group 1)", "pagm": "PAGM (all groups)", "pooled": "eq 3 pooled",
                 "rig1": "rigorous (group 1)", "rig": "rigorous (all groups)",
                 "rigabs": "rigorous (all groups, absolute encoder)"}
NOMINAL_SENSOR_PX = (4096, 4096)
OFFSET_LEVELS_MM = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0)
FIELD_LEVELS_DEG = (5.0, 10.0, 20.0, 30.0, 45.0, 65.0)
FIELD_STUDY_X0_MM = 0.5


def _um(x):
    return float(from_internal(x, "um"))


# ----------------------------------------------------------------------------------------------------------
# Recording the bench like a turntable driver
# ----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Record:
    """One recorded event of a :class:`RecordingAxis`: ``kind`` 'star' (a measurement) or 'zero' (a zero
    setting: the table was turned until the star imaged at ``xy_m[index]``, the other coordinate is NaN);
    ``group`` (1-based), ``absolute_rad``: absolute encoder reading of the scanned axis, ``other_rad``: of the
    parked axis; ``xy_m`` (2,) image in the CCD frame (m)."""

    kind: str
    group: int
    absolute_rad: float
    other_rad: float
    xy_m: np.ndarray


class RecordingAxis:
    """One axis of a simulated bench in the :class:`~theograph.documents.doc001.baseline.CollimatorBench` protocol
    that records, as a real turntable driver could, every zero setting and every measurement with absolute
    encoder readings and both image coordinates (:class:`Record`).  Random draws are the same as those of
    ``bench.axis(...)``, so PAGM gives identical numbers through either."""

    def __init__(self, bench, index: int = 0):
        self.bench, self.index = bench, index
        self.group = 0
        self.records: list[Record] = []
        self._reading = 0.0

    def _encoders(self):
        return float(self.bench.zero_rad[self.index]), float(self.bench.encoder_rad[1 - self.index])

    def set_zero_to_image_position(self, x_m: float) -> None:
        self.bench.set_zero(self.index, x_m)
        self.group += 1
        zero, other = self._encoders()
        xy = np.full(2, np.nan)
        xy[self.index] = x_m
        self.records.append(Record("zero", self.group, zero, other, xy))

    def move_to(self, alpha_rad: float) -> float:
        self._reading = self.bench.move(self.index, alpha_rad)
        return self._reading

    def measure_star(self) -> float:
        xy = self.bench.measure_star_xy()
        zero, other = self._encoders()
        self.records.append(Record("star", self.group, zero + self._reading, other, xy.copy()))
        return float(xy[self.index])


LOOSE_SIGMA_PX = 1e6  # sigma of the coordinate a zero setting does not constrain
# An exact zero setting (the bench's default) as a near-constraint: 0.01 sigma_x costs < 1 % of sigma(x0)
# along one direction; much smaller makes the normal equations numerically singular at small fields.
ZERO_SIGMA_FLOOR = 0.01


def readings_from_records(records, scenario: CollimatorScenario, *, groups=None, zero_settings: bool = True,
                          sensor_px=NOMINAL_SENSOR_PX) -> CollimatorReadings:
    """The x-axis bench records as turntable readings of our model.

    The bench turns the camera by encoder a about its y axis with the star at +z: ``x = x0 + f tan a``.  In
    our convention the A reading turns the line of sight clockwise, so the star moves left: A = -a, with the
    star along world +y and the other (parked) axis as the E reading.  Pixels: u = (W-1)/2 + x / pitch.

    zero_settings: include every zero setting as an observation of u only (the star was put at M_t at the
    zero reading, with the bench's zero-setting error sigma_zero_m, or 0.01 sigma_x if that is zero; v gets
    a sigma of 1e6 px).  The document's eqs (1)-(5) use this information implicitly (x(0) = 0 at M).
    groups: only these group numbers (1-based); default all.
    """
    rec = [r for r in records if (groups is None or r.group in groups) and (zero_settings or r.kind == "star")]
    if not any(r.kind == "star" for r in rec):
        raise InputError(f"no star records for groups {groups!r}")
    pitch = scenario.pixel_pitch_m
    centre = (np.asarray(sensor_px, float) - 1.0) / 2.0
    xy = np.array([r.xy_m for r in rec])
    zero = np.array([r.kind == "zero" for r in rec])
    uv = centre + xy / pitch
    v_star = float(np.median(uv[~zero, 1]))
    uv[zero, 1] = v_star
    s_star = scenario.sigma_x_m / pitch
    s_zero = max(scenario.sigma_zero_m, ZERO_SIGMA_FLOOR * scenario.sigma_x_m) / pitch
    sigma = np.where(zero[:, None], [[s_zero, LOOSE_SIGMA_PX]], [[s_star, s_star]])
    rs = np.where(zero[:, None], 0.0, [[scenario.sigma_alpha_rad, 0.0]])
    return CollimatorReadings(
        a_rad=-np.array([r.absolute_rad for r in rec]), e_rad=np.array([r.other_rad for r in rec]),
        uv_px=uv, sigma_px=sigma, reading_sigma_rad=rs if np.any(rs > 0) else None,
        group=np.array([r.group for r in rec]), image_size_px=tuple(sensor_px), pixel_pitch_m=pitch)


def truth_parameters(scenario: CollimatorScenario, sensor_px=NOMINAL_SENSOR_PX):
    """(turntable station, camera) ParameterSets of our model that reproduce the bench exactly on the x
    axis: focal_px = f / pitch, principal point = centre + (x0, y0) / pitch, k1 = k1_per_m2 f^2,
    k2 = k2_per_m4 f^4, all turntable angles zero (the bench's encoder zero puts the star on the axis)."""
    pitch, f = scenario.pixel_pitch_m, scenario.principal_distance_m
    centre = (np.asarray(sensor_px, float) - 1.0) / 2.0
    cam = camera_parameters({"focal_px": f / pitch, "cx_px": centre[0] + scenario.x0_m / pitch,
                             "cy_px": centre[1] + scenario.y0_m / pitch, "k1": scenario.k1_per_m2 * f ** 2,
                             "k2": scenario.k2_per_m4 * f ** 4})
    return station_parameters(), cam


# ----------------------------------------------------------------------------------------------------------
# Scenarios and one trial
# ----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StudyPayload:
    """What a trial needs: the bench scenario and the number of PAGM groups."""

    scenario: CollimatorScenario
    n_groups: int = 4


#: The bench settings a study can be given (fields of :class:`CollimatorScenario`); each study's own swept
#: one cannot.
BENCH_FIELDS = ("principal_distance_m", "half_field_rad", "n_points", "sigma_x_m", "sigma_alpha_rad")
STUDY_SWEPT_FIELD = {"offset": "x0_m", "field-angle": "half_field_rad", "table1": None}


def study_scenarios(study: str, *, x0_mm: float | None = None, levels=None, bench: dict | None = None
                    ) -> tuple[tuple, list]:
    """(levels, scenarios) of a study.

    offset: principal point 0 .. 2 mm from the CCD centre, in the realistic scenario (+-20 deg, 0.5 um,
    1"); field-angle: half field 5 .. 65 deg with the principal point ``x0_mm`` (default 0.5) from the
    centre, realistic noise; table1: the Table 1 scenario (+-65 deg, 66 um, 2", 0.1 mm), one level.
    ``bench``: values of :data:`BENCH_FIELDS` that replace the scenario's (internal units: m, rad), e.g. a
    longer focal length or more positions per group; the study's swept field cannot be among them.
    """
    bench = dict(bench or {})
    unknown = sorted(set(bench) - set(BENCH_FIELDS))
    if unknown:
        raise InputError(f"unknown bench settings {unknown}; expected some of {', '.join(BENCH_FIELDS)}")
    if study in STUDY_SWEPT_FIELD and STUDY_SWEPT_FIELD[study] in bench:
        raise InputError(f"{STUDY_SWEPT_FIELD[study]} is the swept variable of the {study} study; it cannot be set")
    if "n_points" in bench and int(bench["n_points"]) < 3:
        raise InputError(f"a group needs at least 3 positions, got {bench['n_points']}")
    if study == "offset" and x0_mm is not None:
        raise InputError("x0_mm is the swept variable of the offset study; it cannot be set")
    if study == "offset":
        lv = tuple(float(x) for x in (levels if levels is not None else OFFSET_LEVELS_MM))
        base = replace(realistic_scenario(), **bench)
        scs = [replace(base, name=f"offset {x:g} mm", x0_m=float(to_internal(x, "mm"))) for x in lv]
    elif study == "field-angle":
        lv = tuple(float(x) for x in (levels if levels is not None else FIELD_LEVELS_DEG))
        x0 = float(to_internal(FIELD_STUDY_X0_MM if x0_mm is None else x0_mm, "mm"))
        base = replace(realistic_scenario(), **bench)
        scs = [replace(base, name=f"field +-{x:g} deg", half_field_rad=float(rad_from_deg(x)), x0_m=x0)
               for x in lv]
    elif study == "table1":
        if levels is not None:
            raise InputError("the table1 study has one level (Table 1's set-up); --levels does not apply to it")
        sc = replace(table1_scenario(), **bench)
        if x0_mm is not None:
            sc = replace(sc, x0_m=float(to_internal(x0_mm, "mm")))
        lv = (float(from_internal(sc.x0_m, "mm")),)
        scs = [sc]
    else:
        raise InputError(f"unknown study {study!r}; expected one of {', '.join(STUDY_NAMES)}")
    return lv, scs


def study_default_levels(study: str) -> tuple:
    """The levels a study runs by default, in its unit (:data:`STUDY_LEVEL_UNIT`)."""
    return study_scenarios(study)[0]


def _rigorous(readings: CollimatorReadings, scenario: CollimatorScenario, x0_start_m: float, f_start_m: float,
              per_group: bool):
    """Rigorous one-axis fit; returns (x0 error, f error, sigma x0, sigma f) in um (NaNs on failure), the
    converged flag and the failure ('' for none)."""
    pitch = scenario.pixel_pitch_m
    centre = (np.asarray(readings.image_size_px, float) - 1.0) / 2.0
    cam0 = camera_parameters({"focal_px": f_start_m / pitch, "cx_px": centre[0] + x0_start_m / pitch,
                              "cy_px": float(np.median(readings.uv_px[:, 1]))})
    lab, why = attempt(solve_lab, readings, LabSettings(axes="one", zeros="per_group" if per_group else "shared",
                                                        on_deficiency="raise"), camera=cam0)
    if lab is None:
        return (math.nan,) * 4 + (0.0, why)
    f_m = lab.value("focal_px") * pitch
    x0_m = (lab.value("cx_px") - centre[0]) * pitch
    return (_um(x0_m - scenario.x0_m), _um(f_m - scenario.principal_distance_m),
            _um(lab.sigma("cx_px") * pitch), _um(lab.sigma("focal_px") * pitch), float(lab.result.converged),
            "" if lab.result.converged else not_converged(lab.result.reason))


def _failed(out: dict, methods, why: str) -> dict:
    """Every method in ``methods`` failed for ``why``: NaN errors and sigmas, the keys in the order a
    successful trial has them (so that a CSV's columns do not depend on which trial failed)."""
    for m in methods:
        out.update({f"{m}_{p}_{q}_um": math.nan for q in ("err", "sigma") for p in ("x0", "f")})
        if m == "pagm":
            out.update(pagm_x0_sigma_apost_um=math.nan, pagm_f_sigma_apost_um=math.nan)
        out.update({f"{m}_ok": 0.0, f"{m}_failure": why})
    return out


def collimator_trial(trial: Trial) -> dict:
    """One Monte-Carlo trial (module level, for worker processes): errors (um) and reported sigmas (um) of
    every method in :data:`METHODS`, keys ``<method>_<x0|f>_err_um`` and ``<method>_<x0|f>_sigma_um``,
    ``<method>_ok`` (1.0 or 0.0) and ``<method>_failure`` (why it failed, '' when it did not); every trial
    has the same keys in the same order, failed or not."""
    pl: StudyPayload = trial.payload
    sc = pl.scenario
    bench = sc.make_bench(trial.seed)
    axis = RecordingAxis(bench, 0)
    settings = sc.pagm_settings(fixed_groups=pl.n_groups, require_termination=False)
    out = {"level": trial.level, "trial": trial.trial, "seed": trial.seed}
    res, why = attempt(run_pagm, axis, settings)
    if res is None:  # the document's procedure measured nothing usable: no method has data
        return _failed(out, METHODS, f"PAGM: {why}")
    g1 = res.groups[0]
    out.update(pa_x0_err_um=_um(g1.x0_m - sc.x0_m), pa_f_err_um=_um(g1.f_m - sc.principal_distance_m),
               pa_x0_sigma_um=_um(g1.sigmas.sigma_x0_m), pa_f_sigma_um=_um(g1.sigmas.sigma_f_m), pa_ok=1.0,
               pa_failure="")
    adj = res.adjustment
    out.update(pagm_x0_err_um=_um(adj.x0_m - sc.x0_m), pagm_f_err_um=_um(adj.f_m - sc.principal_distance_m),
               pagm_x0_sigma_um=_um(adj.u_x0_m), pagm_f_sigma_um=_um(adj.u_f_m),
               pagm_x0_sigma_apost_um=_um(adj.u_x0_apost_m), pagm_f_sigma_apost_um=_um(adj.u_f_apost_m),
               pagm_ok=1.0, pagm_failure="")
    pooled, why = attempt(pooled_fit, res.groups)
    if pooled is None:
        _failed(out, ("pooled",), why)
    else:
        x0p, fp = pooled
        out.update(pooled_x0_err_um=_um(x0p - sc.x0_m), pooled_f_err_um=_um(fp - sc.principal_distance_m),
                   pooled_x0_sigma_um=math.nan, pooled_f_sigma_um=math.nan, pooled_ok=1.0,
                   pooled_failure="")
    for key, groups, zeros, per_group in (("rig1", {1}, True, True), ("rig", None, True, True),
                                          ("rigabs", None, False, False)):
        rd = readings_from_records(axis.records, sc, groups=groups, zero_settings=zeros)
        ex, ef, sx, sf, ok, why = _rigorous(rd, sc, g1.x0_m, g1.f_m, per_group)
        out.update({f"{key}_x0_err_um": ex, f"{key}_f_err_um": ef, f"{key}_x0_sigma_um": sx,
                    f"{key}_f_sigma_um": sf, f"{key}_ok": ok, f"{key}_failure": why})
    return out


def theory(scenario: CollimatorScenario, n_groups: int) -> dict:
    """Theoretical (noise-free) error of each method's model in um: the truncation error of eqs (4)-(5)
    on the plan with the star zeroed at the CCD centre (pa, exact formula); divided by n_groups for the
    pooled fit (groups 2.. are zeroed within noise of the principal point, where it vanishes); NaN for
    PAGM (its eq (10) weights depend on the residuals: noise-free, the truncation residual of group 1 makes
    its P_E small and PAGM nearly drops it; with noise it does not); zero for the rigorous model."""
    dx0, df = truncation_bias(scenario.angles_rad(), scenario.x0_m, scenario.principal_distance_m, exact=True)
    out = {}
    for m in METHODS:
        k = {"pa": 1.0, "pooled": 1.0 / n_groups, "pagm": math.nan}.get(m, 0.0)
        out[f"{m}_x0_theory_um"] = _um(dx0) * k
        out[f"{m}_f_theory_um"] = _um(df) * k
    return out


# ----------------------------------------------------------------------------------------------------------
# A study
# ----------------------------------------------------------------------------------------------------------

@dataclass
class StudyResult:
    """Per-(level, method, parameter) statistics (``rows``, the CSV) and every trial's dict (``trials``)."""

    study: str
    levels: tuple
    rows: list
    trials: list

    def select(self, method: str, parameter: str, key: str) -> np.ndarray:
        """The column ``key`` of the rows of one method and parameter ('x0' or 'f'), in level order."""
        return np.array([r[key] for r in self.rows if r["method"] == method and r["parameter"] == parameter], float)


STUDY_LEVEL_UNIT = {"offset": "x0_mm", "field-angle": "half_field_deg", "table1": "x0_mm"}


def summarise(study: str, levels, scenarios, per_level, n_groups: int) -> list[dict]:
    """CSV rows, one per level, method and parameter: ``bias_um`` (mean error), ``scatter_um`` (std of the
    error), ``rms_um``, ``reported_sigma_um`` (median reported sigma: eq 7/8 for pa, formal u for pagm,
    a-priori covariance for the rigorous runs), ``reported_sigma_apost_um`` (PAGM only), ``sigma_ratio``
    (scatter / reported sigma), ``theory_um`` (the model's noise-free error), ``n_ok``, ``n_failed`` (trials
    whose method failed: no convergence or an error) and ``n_errors`` (of those, an error raised)."""
    rows = []
    for level, sc, trials in zip(levels, scenarios, per_level):
        th = theory(sc, n_groups)
        for m in METHODS:
            for par in ("x0", "f"):
                ok = [t for t in trials if t.get(f"{m}_ok", 1.0) == 1.0 and math.isfinite(t[f"{m}_{par}_err_um"])]
                e = np.array([t[f"{m}_{par}_err_um"] for t in ok], float)
                s = np.array([t[f"{m}_{par}_sigma_um"] for t in ok], float)
                s = s[np.isfinite(s)]
                sa = np.array([t.get(f"{m}_{par}_sigma_apost_um", math.nan) for t in ok], float)
                sa = sa[np.isfinite(sa)]
                scatter = float(np.std(e, ddof=1)) if e.size > 1 else math.nan
                sig = float(np.median(s)) if s.size else math.nan
                fails = failure_counts(trials, m)
                rows.append({
                    "study": study, STUDY_LEVEL_UNIT[study]: float(level), "method": m, "parameter": par,
                    "n_trials": len(trials), "n_ok": len(ok), "n_failed": fails[f"{m}_failed"],
                    "n_errors": fails[f"{m}_errors"],
                    "bias_um": float(np.mean(e)) if e.size else math.nan,
                    "bias_se_um": scatter / math.sqrt(e.size) if e.size > 1 else math.nan,
                    "scatter_um": scatter, "rms_um": float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan,
                    "reported_sigma_um": sig,
                    "reported_sigma_apost_um": float(np.median(sa)) if sa.size else math.nan,
                    "sigma_ratio": scatter / sig if sig > 0 and math.isfinite(scatter) else math.nan,
                    "theory_um": th[f"{m}_{par}_theory_um"],
                    "half_field_deg": float(deg_from_rad(sc.half_field_rad)),
                    "x0_true_mm": float(from_internal(sc.x0_m, "mm")),
                    "sigma_x_um": _um(sc.sigma_x_m), "n_points": sc.n_points, "n_groups": n_groups,
                })
    return rows


def run_study(study: str, *, trials: int = 200, n_groups: int = 4, levels=None, x0_mm: float | None = None,
              bench: dict | None = None, workers=None, client=None, seed: int = 0, progress=None) -> StudyResult:
    """Run one study (``offset``, ``field-angle``, ``table1``) with ``trials`` benches per level on
    ``workers`` processes (or a Dask ``client``); ``bench``: see :func:`study_scenarios`; deterministic
    given ``seed``.  ``progress(done, total)`` as trials finish."""
    if trials < 2:
        raise InputError(f"a Monte-Carlo study needs at least 2 trials per level, got {trials}")
    if n_groups < 2:
        raise InputError(f"PAGM needs at least 2 groups, got {n_groups}")
    lv, scs = study_scenarios(study, x0_mm=x0_mm, levels=levels, bench=bench)
    payloads = [StudyPayload(sc, n_groups) for sc in scs]
    plan = plan_trials(lv, trials, seed=seed, payload=payloads)
    results = run_trials(collimator_trial, plan, workers=workers, client=client, progress=progress)
    return StudyResult(study, lv, summarise(study, lv, scs, group_by_level(plan, results), n_groups), results)


def write_csv(result: StudyResult, path) -> Path:
    """The per-level table (:func:`summarise`), written atomically."""
    return write_rows_csv(result.rows, path)


def write_trials_csv(result: StudyResult, path) -> Path:
    """Every trial's signed errors and sigmas (um)."""
    return write_rows_csv(result.trials, path)


_COLORS = {"pa": "#d62728", "pagm": "#ff7f0e", "pooled": "#8c564b", "rig1": "#17becf", "rig": "#1f77b4",
           "rigabs": "#9467bd"}


def plot_study(result: StudyResult, path=None) -> str:
    """SVG: for x0 and f, the RMS error of each method (solid), the |bias| of pa, pagm and rig (dashed) and
    the theoretical error of the linearised model (dotted) against the swept level.  Returns the SVG text."""
    from theograph.report.plotting import Axes, Series, figure_svg

    key = STUDY_LEVEL_UNIT[result.study]
    panels = []
    for par in ("x0", "f"):
        rms, bias = [], []
        for m in METHODS:
            x = result.select(m, par, key)
            rms.append(Series(x, result.select(m, par, "rms_um"), f"{METHOD_TITLES[m]} RMS", color=_COLORS[m]))
            if m in ("pa", "pagm", "rig"):
                bias.append(Series(x, np.abs(result.select(m, par, "bias_um")), f"{METHOD_TITLES[m]} |bias|",
                                   color=_COLORS[m], dash="5,3"))
        th = [Series(result.select(m, par, key), np.abs(result.select(m, par, "theory_um")),
                     f"{METHOD_TITLES[m]} theory", color=_COLORS[m], dash="1,3", marker=False)
              for m in ("pa", "pooled")]
        unit = "mm" if key.endswith("mm") else "deg"
        panels.append(Axes(rms + bias + th, title=f"{par} error [um]", xlabel=f"{key.rsplit('_', 1)[0]} [{unit}]",
                           log_y=True))
    svg = figure_svg(panels, ncols=2, panel_width=480, panel_height=340,
                     title=f"Document 001, {result.study} study: RMS error, |bias| and linearisation theory "
                           f"({int(result.rows[0]['n_trials'])} trials per level)")
    if path is not None:
        from theograph.report.plotting import save_svg

        save_svg(svg, path)
    return svg


def run_all(out_dir, *, studies=None, trials: int = 200, n_groups: int = 4, workers=None, client=None,
            seed: int = 0, x0_mm: float | None = None, levels: Levels | None = None, bench: dict | None = None,
            write_trials: bool = True, progress=None) -> dict:
    """Run studies (default all) and write ``out_dir/collimator_<study>.csv`` (per level, method and
    parameter), ``collimator_<study>_trials.csv`` and ``collimator_<study>.svg`` (not for table1, which
    has one level).  ``levels``: of the swept studies (a count or values in the study's unit; table1 keeps
    its one level); ``bench``: see :func:`study_scenarios`.  ``progress``: a progress callable
    (:mod:`theograph.progress`); all the studies' trials are counted on one bar.  Returns {study: StudyResult}."""
    d = Path(out_dir)
    names = list(studies or STUDY_NAMES)
    plan = {}
    for st in names:
        if st not in STUDY_NAMES:
            raise InputError(f"unknown study {st!r}; expected one of {', '.join(STUDY_NAMES)}")
        unit = STUDY_LEVEL_UNIT[st].rsplit("_", 1)[1]
        plan[st] = (None if levels is None or st == "table1" else
                    levels.resolve(study_default_levels(st), unit, st))
    total = trials * sum(len(study_default_levels(st) if lv is None else lv) for st, lv in plan.items())
    out = {}
    with counting(progress, total, "collimator trials") as bar:
        for st in names:
            out[st] = run_study(st, trials=trials, n_groups=n_groups, workers=workers, client=client, seed=seed,
                                levels=plan[st], x0_mm=x0_mm if st != "offset" else None, bench=bench,
                                progress=lambda done, tot, st=st: bar.advance(detail=st))
    # every study's files together, once all have run: an error leaves the folder as it was
    with staged(d) as stage:
        for st, res in out.items():
            for path in written_files(st, res, stage, write_trials=write_trials):
                if path.name.endswith("_trials.csv"):
                    write_trials_csv(res, path)
                elif path.suffix == ".csv":
                    write_csv(res, path)
                else:
                    plot_study(res, path)
    return out


def written_files(study: str, result: StudyResult, out_dir, *, write_trials: bool = True) -> list[Path]:
    """The files :func:`run_all` writes for one study into ``out_dir``: the per-level CSV, the trials CSV
    (if ``write_trials``) and the SVG (studies with more than one level)."""
    d = Path(out_dir)
    return ([d / f"collimator_{study}.csv"] + ([d / f"collimator_{study}_trials.csv"] if write_trials else [])
            + ([d / f"collimator_{study}.svg"] if len(result.levels) > 1 else []))
