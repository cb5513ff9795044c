"""The three studies of document 002, section 4.1 (figures 5-7), for the document's methods and the rigorous
graph, plus the Monte-Carlo check of the rigorous model's reported sigmas.

Each trial simulates one section-4.1 data set (:func:`theograph.documents.doc002.scenario.simulate_section41`:
K = 10000 px, 2000 x 2000 px, g, h, c_x, c_y ~ U(-2, 2) deg, t_y, t_z ~ U(-0.5, 0.5) m, poles at 90 / 270 m,
36 images: 3 x 3 pointings per pole and face) in the rigid reading of eq (5) -- the physics the rigorous
model describes, see docs/method-002.md -- and calibrates it five ways from the same images:

- ``lin``: the document's linear method as printed (eqs 6-13, :func:`two_pole_linear`, variant 'document');
- ``lin_eq5``: the first-order consequences of the rigid eq (5) (variant 'eq5': h = 0, h + c_y in c_y);
- ``lm``: the document's LM on eq (14) from ``lin`` (t_x free, h held at its linear value: in the rigid
  model only h + c_y is determined, ``default_lm_fixed``);
- ``rig``: the rigorous graph from the images alone (:func:`theograph.documents.doc002.rigorous.calibrate_two_pole`): the
  index error is held at zero (images determine only h + c_y), so h and c_y are not compared and t_x, t_y
  are given for that h;
- ``rigs``: the rigorous graph with telescope sightings added (each pole sighted once per face, readings
  with ``sighting_sigma_arcsec``): everything determined.

Errors are signed, estimate - truth, in the document's parameters; the CSV gives per level the mean
absolute error (the document's statistic) and the RMS, in mm for t and in pixel angles (1/f rad, the
document's unit: 1 px = 0.0057 deg) for the angles, and for the rigorous runs the mean reported sigma and
its ratio to the RMS error.  Numbers and their reading: docs/experiment-002.md.
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from theograph.documents.doc002.baseline import (
    PARAM_NAMES,
    Doc002Params,
    refine_doc002,
    two_pole_linear,
)
from theograph.documents.doc002.conversions import doc002_to_parameters
from theograph.documents.doc002.rigorous import (
    TwoPoleSettings,
    calibrate_two_pole,
    measurements_from_doc002,
)
from theograph.documents.doc002.scenario import (
    STUDIES,
    SimulationSettings,
    default_lm_fixed,
    simulate_section41,
)
from theograph.documents.doc002.studies import FIGURES, STUDY_NAMES, STUDY_TITLES, STUDY_UNITS  # noqa: F401
from theograph.errors import InputError
from theograph.experiments.runner import (
    Levels,
    Trial,
    attempt,
    failure_counts,
    failure_note,
    group_by_level,
    not_converged,
    plan_trials,
    run_trials,
    spread_levels,
    write_rows_csv,
)
from theograph.files.output import staged, write_text_atomic
from theograph.model import readings_for_sighting
from theograph.progress import counting
from theograph.units import rad_from_arcsec

#: Compared quantities: the document's eight parameters and h + c_y (the one the images determine).
KEYS = PARAM_NAMES + ("h_plus_c_y",)
METHODS = ("lin", "lin_eq5", "lm", "rig", "rigs")
METHOD_TITLES = {"lin": "linear (printed eqs 12-13)", "lin_eq5": "linear (rigid eq 5)", "lm": "document LM",
                 "rig": "rigorous, images", "rigs": "rigorous, images + sightings"}
#: The method codes in words, as the summary's legend prints them.
METHOD_LEGEND = {
    "lin": "the document's linear method as printed (eqs 6-13)",
    "lin_eq5": "the linear method with the first-order consequences of the rigid eq (5) (h + c_y in c_y)",
    "lm": "the document's Levenberg-Marquardt on eq (14), started from lin (h held: images give only h + c_y)",
    "rig": "theograph's rigorous graph from the images alone (index error held at zero; c_y not compared)",
    "rigs": "theograph's rigorous graph from the images and one telescope sighting of each pole per face",
}
RIGOROUS = ("rig", "rigs")


def _unit(key: str) -> str:
    return "mm" if key.startswith("t_") else "pxang"


def _scale(key: str, f_px: float) -> float:
    """Internal units (m, rad) -> CSV units (mm, pixel angles 1/f rad)."""
    return 1e3 if key.startswith("t_") else f_px


@dataclass(frozen=True)
class TrialPayload:
    """What a trial needs: the study (a key of :data:`STUDY_NAMES`), the simulated reading of eq (5)
    (``model``), the sighting noise [arcsec], and a floor for the rigorous image sigma at zero noise [px]."""

    study: str
    model: str = "rigid"
    sighting_sigma_arcsec: float = 2.0
    sigma_floor_px: float = 0.05


def _errors(est: Doc002Params, truth: Doc002Params) -> dict:
    d = est.as_vector() - truth.as_vector()
    out = dict(zip(PARAM_NAMES, (float(x) for x in d)))
    out["h_plus_c_y"] = float(d[1] + d[3])
    return out


def _block(prefix, errors, sigmas=None, failure: str = "") -> dict:
    """A method's part of a trial's row: ``<prefix>_ok``, ``<prefix>_failure`` (why it failed, '' when it
    did not), its errors and sigmas (NaN for a failed method)."""
    ok = not failure
    out = {f"{prefix}_ok": 1.0 if ok else 0.0, f"{prefix}_failure": failure}
    for k in KEYS:
        out[f"{prefix}_{k}"] = errors.get(k, math.nan) if ok else math.nan
        out[f"{prefix}_sigma_{k}"] = (sigmas.get(k, math.nan) if (ok and sigmas) else math.nan)
    return out


def simulate_sightings(rng, truth: Doc002Params, ms, sigma_rad: float, station_w=(0.0, 0.0, 0.0)):
    """Telescope sightings of every pole in both faces: (pole, a, e) rows with exact readings of the truth
    plus Gaussian reading noise ``sigma_rad``."""
    st = doc002_to_parameters(truth, station_w=station_w)
    rows = [(p, f) for p in ms.poles_m for f in ("left", "right")]
    a, e = readings_for_sighting(st, np.array([ms.poles_m[p] for p, _ in rows]), [f for _, f in rows])
    a = a + rng.normal(size=a.shape) * sigma_rad
    e = e + rng.normal(size=e.shape) * sigma_rad
    return [(p, float(ai), float(ei)) for (p, _), ai, ei in zip(rows, a, e)]


def study_trial(trial: Trial) -> dict:
    """One trial (module-level, picklable): signed errors [rad, m] and reported sigmas of every method
    (keys ``<method>_<key>``, ``<method>_sigma_<key>``, ``<method>_ok``, ``<method>_failure``: why it
    failed, '' when it did not)."""
    pl: TrialPayload = trial.payload
    spec = STUDIES[STUDY_NAMES[pl.study]]
    kw = {**spec.fixed, spec.parameter: trial.level}
    s = replace(SimulationSettings(), sigma_px=kw["sigma_px"], t_x_m=kw["t_x_m"], near_dist_m=kw["near_dist_m"],
                model=pl.model)
    rng = np.random.default_rng(trial.seed)
    sc = simulate_section41(rng, s)
    truth = sc.truth
    out = {"level": trial.level, "trial": float(trial.trial), "seed": float(trial.seed),
           "in_image": float(np.mean(sc.in_image)), "f_px": s.f_px}
    lin = None
    for name, variant in (("lin", "document"), ("lin_eq5", "eq5")):
        est, why = attempt(two_pole_linear, sc.measurements, variant=variant)
        out.update(_block(name, {}, failure=why) if est is None else _block(name, _errors(est.params, truth)))
        if name == "lin":
            lin = est
    if lin is None:
        out.update(_block("lm", {}, failure="no linear estimate to start from"))
    else:
        fixed = default_lm_fixed(pl.model)
        ref, why = attempt(refine_doc002, sc.measurements.to_observations(), lin.params, model=pl.model,
                           t_x="free", fixed=fixed)
        if ref is None:
            out.update(_block("lm", {}, failure=why))
        else:
            C = ref.covariance
            sig = {k: float(np.sqrt(C[i, i])) if k not in fixed else math.nan for i, k in enumerate(PARAM_NAMES)}
            out.update(_block("lm", _errors(ref.params, truth), sig,
                              "" if ref.converged else not_converged(ref.reason)))
    sigma = max(float(kw["sigma_px"]), pl.sigma_floor_px)
    ms = measurements_from_doc002(sc.measurements, sigma_px=sigma)
    sights = simulate_sightings(rng, truth, ms, float(rad_from_arcsec(pl.sighting_sigma_arcsec)))
    for name, data in (("rig", ms), ("rigs", measurements_from_doc002(
            sc.measurements, sigma_px=sigma, sightings=sights,
            sighting_sigma_rad=float(rad_from_arcsec(pl.sighting_sigma_arcsec))))):
        res, why = attempt(calibrate_two_pole, data, TwoPoleSettings())
        if res is None:
            out.update(_block(name, {}, failure=why))
            continue
        err = _errors(res.doc002, truth)
        for k, st in res.doc002_status.items():
            if st in ("held", "undetermined") or (name == "rig" and k == "c_y"):
                err[k] = math.nan
        out.update(_block(name, err, res.doc002_sigma, "" if res.converged else not_converged(res.solve.reason)))
    return out


# ----- a study -------------------------------------------------------------------------------------------------

@dataclass
class StudyResult:
    """Per-level statistics of one study (``rows``, the CSV) and every trial's dict (``trials``)."""

    study: str
    levels: tuple
    rows: list
    trials: list

    def column(self, key: str) -> np.ndarray:
        return np.array([r[key] for r in self.rows], float)


def summarise(study: str, levels, per_level, f_px: float = 10000.0) -> list[dict]:
    """CSV rows: ``level_<unit>``, ``n_trials``; per method m and key k (unit u = mm or pxang):
    ``m_k_u_mae`` (mean |error|, the document's statistic), ``m_k_u_rms``; for m in RIGOROUS also
    ``m_k_u_sigma`` (mean reported sigma) and ``m_k_ratio`` (mean reported sigma / RMS error); ``m_ok``
    (trials that converged), ``m_failed`` and ``m_errors`` (trials that failed, and of those the ones that
    raised an error rather than not converging)."""
    rows = []
    for level, trials in zip(levels, per_level):
        row = {f"level_{STUDY_UNITS[study]}": level, "n_trials": len(trials)}
        for m in METHODS:
            ok = [t for t in trials if t[f"{m}_ok"] == 1.0]
            row[f"{m}_ok"] = len(ok)
            row.update(failure_counts(trials, m))
            for k in KEYS:
                u, sc = _unit(k), _scale(k, f_px)
                e = np.array([t[f"{m}_{k}"] for t in ok], float) * sc
                e = e[np.isfinite(e)]
                row[f"{m}_{k}_{u}_mae"] = float(np.mean(np.abs(e))) if e.size else math.nan
                row[f"{m}_{k}_{u}_rms"] = float(np.sqrt(np.mean(e**2))) if e.size else math.nan
                if m in RIGOROUS:
                    s = np.array([t[f"{m}_sigma_{k}"] for t in ok], float) * sc
                    s = s[np.isfinite(s)]
                    row[f"{m}_{k}_{u}_sigma"] = float(np.mean(s)) if s.size else math.nan
                    rms = row[f"{m}_{k}_{u}_rms"]
                    row[f"{m}_{k}_ratio"] = (row[f"{m}_{k}_{u}_sigma"] / rms if e.size and rms > 0
                                             else math.nan)
        rows.append(row)
    return rows


def study_levels(study: str, n_levels: int | None = None) -> tuple:
    """The document's levels of a study (noise 0-2 px step 0.1; t_x -2..2 m step 0.1; L1 9-225 m step 9), or
    ``n_levels`` of them evenly spread, both ends included."""
    if study not in STUDY_NAMES:
        raise InputError(f"unknown study {study!r}; expected one of {', '.join(STUDY_NAMES)}")
    lv = tuple(float(x) for x in STUDIES[STUDY_NAMES[study]].values)
    return lv if n_levels is None else spread_levels(lv, n_levels)


def run_study(study: str, *, trials: int = 200, levels=None, n_levels: int | None = None, workers=None,
              client=None, seed: int = 0, payload: TrialPayload | None = None, progress=None) -> StudyResult:
    """Run one study (``noise``, ``tx``, ``near-distance``): ``trials`` per level (the document: 200),
    at ``levels`` (default :func:`study_levels`), on ``workers`` processes or a Dask ``client``.
    Deterministic given ``seed`` (whatever the number of workers)."""
    lv = tuple(float(x) for x in levels) if levels is not None else study_levels(study, n_levels)
    pl = replace(payload, study=study) if payload is not None else TrialPayload(study)
    plan = plan_trials(lv, trials, seed=seed, payload=pl)
    results = run_trials(study_trial, plan, workers=workers, client=client, progress=progress)
    return StudyResult(study, lv, summarise(study, lv, group_by_level(plan, results)), results)


def write_csv(result: StudyResult, path) -> Path:
    """The per-level table (:func:`summarise`), written atomically."""
    return write_rows_csv(result.rows, path)


def write_trials_csv(result: StudyResult, path) -> Path:
    """Every trial's signed errors and sigmas in internal units (rad, m)."""
    return write_rows_csv(result.trials, path)


def read_csv(path) -> list[dict]:
    with Path(path).open(newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


_PANELS = ("t_y", "t_z", "t_x", "g", "h", "c_x", "c_y", "h_plus_c_y")
_COLORS = {"lin": "#d62728", "lin_eq5": "#ff7f0e", "lm": "#2ca02c", "rig": "#1f77b4", "rigs": "#9467bd"}


def _floor(y, floor=1e-3):
    y = np.array(y, float)
    y[y < floor] = np.nan
    return y


def plot_study(result: StudyResult, path=None) -> str:
    """SVG, the figure 5-7 equivalent: one panel per parameter, the mean |error| of every method against the
    swept level (log scale: the methods differ by orders of magnitude).  Returns the SVG text."""
    from theograph.report.plotting import Axes, Series, figure_svg

    st = result.study
    x = result.column(f"level_{STUDY_UNITS[st]}")
    panels = []
    for k in _PANELS:
        u = _unit(k)
        # errors below 1e-3 mm / px angle are round-off (exact methods on noise-free data): left out, so
        # that they do not stretch the log axis over ten decades
        series = [Series(x, _floor(result.column(f"{m}_{k}_{u}_mae")), METHOD_TITLES[m], color=_COLORS[m])
                  for m in METHODS]
        panels.append(Axes(series, title=f"{k.replace('_plus_', ' + ')} [{'mm' if u == 'mm' else 'px angle'}]",
                           xlabel=f"{STUDY_TITLES[st]} [{STUDY_UNITS[st]}]", log_y=True))
    svg = figure_svg(panels, ncols=4, title=f"Document 002 {FIGURES[st]}: mean |error| vs {STUDY_TITLES[st]} "
                                            f"({int(result.rows[0]['n_trials'])} trials per level)")
    if path is not None:
        write_text_atomic(path, svg)
    return svg


def plot_sigma_check(result: StudyResult, path=None) -> str:
    """SVG: mean reported sigma / RMS error of the rigorous runs per parameter against the level (1 = the
    reported sigmas are right)."""
    from theograph.report.plotting import Axes, Series, figure_svg

    st = result.study
    x = result.column(f"level_{STUDY_UNITS[st]}")
    keys = ("g", "c_x", "roll", "t_z", "h_plus_c_y", "h", "c_y", "t_y")
    panels = []
    for k in keys:
        series = [Series(x, result.column(f"{m}_{k}_ratio"), METHOD_TITLES[m], color=_COLORS[m]) for m in RIGOROUS]
        series.append(Series(x, np.ones_like(x), "ideal", color="#7f7f7f", dash="4,3", marker=False))
        panels.append(Axes(series, title=k.replace("_plus_", " + "), xlabel=f"{STUDY_TITLES[st]} [{STUDY_UNITS[st]}]",
                           ylim=(0.0, 2.0)))
    svg = figure_svg(panels, ncols=4, title=f"Document 002 {FIGURES[st]}: rigorous reported sigma / RMS error")
    if path is not None:
        write_text_atomic(path, svg)
    return svg


def sigma_check(result: StudyResult, *, skip_zero: bool = True) -> dict:
    """Per rigorous method and key: (min, median, max) over the levels of mean reported sigma / RMS error."""
    out = {}
    for m in RIGOROUS:
        out[m] = {}
        for k in KEYS:
            r = result.column(f"{m}_{k}_ratio")
            if skip_zero and result.study == "noise":
                r = r[result.column("level_px") > 0]
            r = r[np.isfinite(r)]
            out[m][k] = (float(r.min()), float(np.median(r)), float(r.max())) if r.size else None
    return out


def headline(result: StudyResult, level: float | None = None) -> dict:
    """Mean |error| of every method and key at ``level`` (default the last level): method -> key -> value
    (mm / pixel angles)."""
    x = result.column(f"level_{STUDY_UNITS[result.study]}")
    i = len(x) - 1 if level is None else int(np.argmin(np.abs(x - level)))
    row = result.rows[i]
    return {"level": float(x[i]), **{m: {k: row[f"{m}_{k}_{_unit(k)}_mae"] for k in KEYS} for m in METHODS}}


def failures(result: StudyResult, level: float | None = None) -> dict:
    """{method: what failed at ``level`` (default the last level), as
    :func:`theograph.experiments.runner.failure_note` says it ('' for nothing)}."""
    x = result.column(f"level_{STUDY_UNITS[result.study]}")
    i = len(x) - 1 if level is None else int(np.argmin(np.abs(x - level)))
    trials = [t for t in result.trials if t["level"] == x[i]]
    return {m: failure_note(trials, m) for m in METHODS}


def written_files(study: str, out_dir, *, write_trials: bool = True) -> list[Path]:
    """The files :func:`run_all` writes for one study into ``out_dir``."""
    d = Path(out_dir)
    return ([d / f"two_pole_{study}.csv"] + ([d / f"two_pole_{study}_trials.csv"] if write_trials else [])
            + [d / f"two_pole_{study}.svg", d / f"two_pole_{study}_sigma.svg"])


def run_all(out_dir, *, studies=None, trials: int = 200, workers=None, client=None, seed: int = 0,
            levels: Levels | None = None, payload: TrialPayload | None = None, write_trials: bool = True,
            progress=None) -> dict:
    """Run studies (default all three) and write ``out_dir/two_pole_<study>.csv`` (per level),
    ``two_pole_<study>_trials.csv`` (every trial), ``two_pole_<study>.svg`` (figure) and
    ``two_pole_<study>_sigma.svg`` (Monte-Carlo check), all together once every study has run (an error
    leaves ``out_dir`` as it was; :func:`written_files`).  ``levels``: a count spread over each study's range
    or values in the study's unit (default the document's).  ``progress``: a progress callable
    (:mod:`theograph.progress`); all the studies' trials are counted on one bar.  Returns study -> StudyResult."""
    names = list(studies or STUDY_NAMES)
    plan = {st: (study_levels(st) if levels is None else levels.resolve(study_levels(st), STUDY_UNITS[st], st))
            for st in names}
    out = {}
    with counting(progress, trials * sum(len(lv) for lv in plan.values()), "two-pole trials") as bar:
        for st in names:
            out[st] = run_study(st, trials=trials, levels=plan[st], workers=workers, client=client, seed=seed,
                                payload=payload, progress=lambda d, t, s=st: bar.advance(detail=s))
    with staged(out_dir) as stage:
        for st, res in out.items():
            table, *rest = written_files(st, stage, write_trials=write_trials)
            write_csv(res, table)
            if write_trials:
                write_trials_csv(res, rest.pop(0))
            plot_study(res, rest[0])
            plot_sigma_check(res, rest[1])
    return out


def settings_dict(payload: TrialPayload) -> dict:
    return asdict(payload)


__all__ = [
    "KEYS",
    "METHODS",
    "METHOD_LEGEND",
    "METHOD_TITLES",
    "STUDY_NAMES",
    "StudyResult",
    "TrialPayload",
    "failures",
    "headline",
    "plot_sigma_check",
    "plot_study",
    "read_csv",
    "run_all",
    "run_study",
    "sigma_check",
    "simulate_sightings",
    "study_levels",
    "study_trial",
    "summarise",
    "write_csv",
    "write_trials_csv",
    "written_files",
]
