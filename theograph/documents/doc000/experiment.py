"""The five sweeps of document 000, section 5.1, for the document's method and for the rigorous model.

Each trial simulates the section-5.1 calibration (:mod:`theograph.documents.doc000.scenario`) and
calibrates it twice from the same data and the same initial values (the document's steps 1-2):

- **document**: the document's LM (:func:`theograph.documents.doc000.baseline.refine_doc000`) on
  (f, k, alpha, beta, gamma, rho, O_C), control points and readings taken as exact; reported sigmas are its
  a-posteriori covariance ``sigma0^2 (J^T J)^-1``;
- **rigorous**: theograph's model in the graph (:func:`rigorous_problem`): the station (rotation centre,
  orientation, mount) and camera (focal length, k1 of the ``image_radial`` model) free; the control points
  are point variables under :class:`~theograph.factors.priors.PointPriors` with the object-point sigma and the
  encoder readings are variables under :class:`~theograph.factors.priors.ReadingPriors` with the encoder
  sigma (errors in variables); image points weighted with the image sigma; optionally the eccentricity
  under a prior.  Reported sigmas are the a-priori covariance (the noise levels are known), propagated to
  the document's parameters (:func:`theograph.documents.doc000.conversions.doc000_covariance_from_parameters`).

Both are compared in the document's parameters (errors: f [px], k, angles [arcsec], O_C [mm]).
"""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from theograph.documents.doc000.baseline import (
    PARAM_NAMES,
    angular_reprojection_rms_arcsec,
    initial_values_doc000,
    parameter_errors_doc000,
    refine_doc000,
)
from theograph.documents.doc000.conversions import (
    doc000_points_to_world,
    doc000_to_parameters,
)
from theograph.documents.doc000.rigorous import RigorousSettings, calibrate_rigorous, rigorous_problem  # noqa: F401
from theograph.documents.doc000.scenario import (
    QuasiConcentricScenario,
    QuasiConcentricScenarioSettings,
    make_quasi_concentric_scenario,
)
from theograph.documents.doc000.sweeps import DOCUMENT_SWEEPS, SWEEPS, Sweep  # noqa: F401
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
from theograph.files.output import staged, write_text_atomic
from theograph.model.parameters import split_theodolite_camera
from theograph.progress import counting
from theograph.units import arcsec_from_rad, m_from_mm, mm_from_m

#: Error / sigma keys in PARAM_NAMES order, with units (as :func:`parameter_errors_doc000` names them).
ERROR_KEYS = ("f_px", "k", "alpha_arcsec", "beta_arcsec", "gamma_arcsec", "rho_arcsec", "o_cx_mm", "o_cy_mm",
              "o_cz_mm")
# Internal units (px, 1, rad, m) -> the units of ERROR_KEYS.
_SCALE = np.array([1.0, 1.0] + [float(arcsec_from_rad(1.0))] * 4 + [float(mm_from_m(1.0))] * 3)
MODELS = ("doc", "rig")
MODEL_TITLES = {"doc": "document LM", "rig": "rigorous"}




@dataclass(frozen=True)
class TrialPayload:
    """What a sweep trial needs: the scenario settings of its level and the models' settings."""

    scenario: QuasiConcentricScenarioSettings
    rigorous: RigorousSettings = field(default_factory=RigorousSettings)
    estimate_k: bool = True
    eccentricity_mm: float = 0.0


#: Direction of the simulated eccentricity in the telescope frame (right, down, forward), per axis.
ECCENTRICITY_DIRECTION = np.array([1.0, -1.0, 1.0])


def with_eccentricity(scenario: QuasiConcentricScenario, ecc_m) -> QuasiConcentricScenario:
    """The same scenario with the projection centre ``ecc_m`` (3,) [m] off the rotation centre, in the
    telescope frame (theograph's ecc_x, ecc_y, ecc_z): the optical centre turns with the telescope, which the
    document's model cannot represent.  The rotation centre stays at the truth's O_C; the readings are
    recomputed (theograph's model, Newton) so that every exact image point stays at its placement, and the
    scenario's noise draws are kept (the same offsets are added to the new exact readings)."""
    from dataclasses import replace as _replace

    from theograph.model import project, readings_for_pixel

    ecc = np.asarray(ecc_m, float).reshape(3)
    st, cam = doc000_to_parameters(scenario.truth, scenario.principal_point)
    for name, v in zip(("ecc_x", "ecc_y", "ecc_z"), ecc):
        st[name] = v
    pts = doc000_points_to_world(scenario.points_w_true[scenario.point_index])
    n = pts.shape[0]
    station, mount = split_theodolite_camera(st)
    S, M, C = np.tile(station.values, (n, 1)), np.tile(mount.values, (n, 1)), np.tile(cam.values, (n, 1))
    a, e = readings_for_pixel(S, M, C, pts, scenario.uv_true, "image_radial", a0=scenario.enc_true[:, 0],
                              e0=scenario.enc_true[:, 1], iterations=30, tol_px=1e-10)
    uv = project(S, M, C, a, e, pts, "image_radial", jacobians=False).uv
    if np.max(np.abs(uv - scenario.uv_true)) > 1e-6:
        raise InputError(f"could not point the eccentric instrument at its placements "
                         f"(off by {np.max(np.abs(uv - scenario.uv_true)):.3g} px)")
    enc_true = np.stack([a, e], axis=1)
    return _replace(scenario, enc_true=enc_true, enc_given=enc_true + (scenario.enc_given - scenario.enc_true))


# ----- one trial ---------------------------------------------------------------------------------------

def _nan_block(prefix, failure: str):
    out = {f"{prefix}_{k}": math.nan for k in ERROR_KEYS}
    out.update({f"{prefix}_sigma_{k}": math.nan for k in ERROR_KEYS})
    out.update({f"{prefix}_reproj_x_arcsec": math.nan, f"{prefix}_reproj_y_arcsec": math.nan,
                f"{prefix}_converged": 0.0, f"{prefix}_failure": failure})
    return out


def _block(prefix, est, truth, cov, reproj, converged: bool, reason: str):
    out = {f"{prefix}_{k}": v for k, v in parameter_errors_doc000(est, truth).items()}
    sig = (np.full(9, math.nan) if cov is None else np.sqrt(np.maximum(np.diag(cov), 0.0))) * _SCALE
    out.update({f"{prefix}_sigma_{k}": float(v) for k, v in zip(ERROR_KEYS, sig)})
    out[f"{prefix}_reproj_x_arcsec"], out[f"{prefix}_reproj_y_arcsec"] = reproj
    out[f"{prefix}_converged"] = 1.0 if converged else 0.0
    out[f"{prefix}_failure"] = "" if converged else not_converged(reason)
    return out


def sweep_trial(trial: Trial) -> dict:
    """One trial of a sweep (module-level, picklable): signed errors, reported sigmas (inf where the
    document's LM finds them unbounded), eq (33) RMS and a convergence flag for both models (keys ``doc_*``
    and ``rig_*``).  A model that fails (no initial values, an error, no convergence) says why in
    ``*_failure`` ('' for none); a model without an estimate gives NaN errors and ``*_converged = 0``."""
    payload: TrialPayload = trial.payload
    sc = make_quasi_concentric_scenario(payload.scenario, rng=trial.seed)
    if payload.eccentricity_mm:
        sc = with_eccentricity(sc, m_from_mm(payload.eccentricity_mm) * ECCENTRICITY_DIRECTION)
    obs = sc.observations()
    out = {"level": trial.level, "trial": float(trial.trial), "seed": float(trial.seed)}
    fixed = () if payload.estimate_k else ("k",)
    initial, why = attempt(initial_values_doc000, obs, sc.f_init, sc.o_c_given)
    if initial is None:
        out.update(_nan_block("doc", f"initial values: {why}"))
        out.update(_nan_block("rig", f"initial values: {why}"))
        return out
    init, _ = initial
    ref, why = attempt(refine_doc000, obs, init, fixed=fixed)
    if ref is None:
        out.update(_nan_block("doc", why))
    else:
        reproj = angular_reprojection_rms_arcsec(ref.residuals, ref.params.f)
        out.update(_block("doc", ref.params, sc.truth, ref.covariance, reproj, ref.converged, ref.reason))
    rig, why = attempt(calibrate_rigorous, sc, init, replace(payload.rigorous, estimate_k=payload.estimate_k))
    if rig is None:
        out.update(_nan_block("rig", why))
    else:
        est, cov9, res = rig
        ang = res.family("images").angular_arcsec
        reproj = tuple(float(v) for v in np.sqrt(np.mean(ang**2, axis=0)))
        out.update(_block("rig", est, sc.truth, cov9, reproj, res.converged, res.reason))
    return out


# ----- a sweep -------------------------------------------------------------------------------------------

@dataclass
class SweepResult:
    """Per-level statistics of a sweep.  ``rows``: one dict per level (the CSV rows, see :func:`summarise`);
    ``trials``: every trial's dict (``sweep_trial``)."""

    sweep: Sweep
    rows: list[dict]
    trials: list[dict]

    def column(self, key: str) -> np.ndarray:
        return np.array([r[key] for r in self.rows], float)


def summarise(sweep: Sweep, per_level: list[list[dict]]) -> list[dict]:
    """CSV rows: ``level_<unit>``, ``n_trials``, then per model m in (doc, rig): ``m_converged`` (count),
    ``m_failed`` (trials with a failure: no convergence or an error) and ``m_errors`` (of those, an error
    raised), ``m_rms_<key>`` (RMS of the error over converged trials), ``m_sigma_<key>`` (quadratic mean of
    the reported sigma: sqrt of the mean reported variance), ``m_reproj_x_arcsec``/``_y`` (RMS of eq 33)."""
    rows = []
    for level, trials in zip(sweep.levels, per_level):
        row = {f"level_{sweep.unit}": level, "n_trials": len(trials)}
        for m in MODELS:
            ok = [t for t in trials if t[f"{m}_converged"] == 1.0 and np.isfinite(t[f"{m}_f_px"])]
            row[f"{m}_converged"] = len(ok)
            row.update(failure_counts(trials, m))
            for k in ERROR_KEYS:
                e = np.array([t[f"{m}_{k}"] for t in ok])
                s = np.array([t[f"{m}_sigma_{k}"] for t in ok])
                row[f"{m}_rms_{k}"] = float(np.sqrt(np.mean(e**2))) if e.size else math.nan
                row[f"{m}_sigma_{k}"] = float(np.sqrt(np.mean(s**2))) if s.size else math.nan
            for ax in ("x", "y"):
                r = np.array([t[f"{m}_reproj_{ax}_arcsec"] for t in ok])
                row[f"{m}_reproj_{ax}_arcsec"] = float(np.sqrt(np.mean(r**2))) if r.size else math.nan
        rows.append(row)
    return rows


def run_sweep(name: str, *, trials: int = 100, levels=None, workers: int | None = None, client=None,
              seed: int = 0, base: QuasiConcentricScenarioSettings | None = None,
              rigorous: RigorousSettings | None = None, estimate_k: bool = True, progress=None) -> SweepResult:
    """Run sweep ``name`` (a key of :data:`SWEEPS`): ``trials`` per level at ``levels`` (default: the
    document's), on ``workers`` local processes or a Dask ``client`` (see
    :func:`theograph.experiments.runner.run_trials`).  ``base``: scenario settings other than the swept
    one (default: the document's, 0.3 px image noise).  Deterministic given ``seed``."""
    if name not in SWEEPS:
        raise InputError(f"unknown sweep {name!r}; expected one of {', '.join(SWEEPS)}")
    sw = SWEEPS[name]
    lv = tuple(float(x) for x in (sw.levels if levels is None else levels))
    if levels is not None:
        sw = replace(sw, levels=lv)
    base = base or QuasiConcentricScenarioSettings()
    rs = replace(rigorous or RigorousSettings(), **dict(sw.rigorous))
    if sw.field == "eccentricity_mm":
        payloads = [TrialPayload(base, rs, estimate_k, x) for x in lv]
    else:
        payloads = [TrialPayload(replace(base, **{sw.field: x}), rs, estimate_k) for x in lv]
    plan = plan_trials(lv, trials, seed=seed, payload=payloads)
    results = run_trials(sweep_trial, plan, workers=workers, client=client, progress=progress)
    return SweepResult(sw, summarise(sw, group_by_level(plan, results)), results)


def write_csv(result: SweepResult, path) -> Path:
    """One row per level (see :func:`summarise`); written to a temporary file and renamed."""
    return write_rows_csv(result.rows, path)


def read_csv(path) -> list[dict]:
    """Rows of a sweep CSV as dicts of floats."""
    with Path(path).open(newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def load_sweep(name: str, path) -> SweepResult:
    """A :class:`SweepResult` (rows only, no per-trial data) from a CSV written by :func:`write_csv`, e.g.
    to redraw its plot or recompute :func:`ratios`."""
    if name not in SWEEPS:
        raise InputError(f"unknown sweep {name!r}; expected one of {', '.join(SWEEPS)}")
    rows = read_csv(path)
    sw = SWEEPS[name]
    key = f"level_{sw.unit}"
    if not rows or key not in rows[0]:
        raise InputError(f"{path}: not a {name} sweep CSV (no column {key!r})")
    return SweepResult(replace(sw, levels=tuple(r[key] for r in rows)), rows, [])


_PANELS = (("f_px", "f error [px]"), ("k", "k error"), ("alpha_arcsec", "alpha [arcsec]"),
           ("beta_arcsec", "beta [arcsec]"), ("gamma_arcsec", "gamma [arcsec]"), ("rho_arcsec", "rho [arcsec]"),
           ("o_cx_mm", "O_cx [mm]"), ("o_cy_mm", "O_cy [mm]"), ("o_cz_mm", "O_cz [mm]"))


def plot_sweep(result: SweepResult, path=None) -> str:
    """SVG figure of a sweep: one panel per parameter with the RMS error of both models (solid) and their
    mean reported sigma (dashed), against the swept level.  Returns the SVG text; writes it to ``path``."""
    from theograph.report.plotting import Axes, Series, figure_svg

    sw = result.sweep
    x = result.column(f"level_{sw.unit}")
    panels = []
    styles = {"doc": "#d62728", "rig": "#1f77b4"}
    for key, title in _PANELS:
        series = []
        for m in MODELS:
            series.append(Series(x, result.column(f"{m}_rms_{key}"), f"{MODEL_TITLES[m]} RMS error",
                                 color=styles[m]))
            series.append(Series(x, result.column(f"{m}_sigma_{key}"), f"{MODEL_TITLES[m]} reported sigma",
                                 color=styles[m], dash="5,3"))
        panels.append(Axes(series, title=title, xlabel=f"{sw.title} [{sw.unit}]"))
    where = f"Document 000 {sw.figure}" if sw.figure.startswith("Fig") else "Beyond document 000"
    svg = figure_svg(panels, ncols=3, title=f"{where}: RMS error vs {sw.title} "
                                            f"({int(result.rows[0]['n_trials'])} trials per level)")
    if path is not None:
        write_text_atomic(path, svg)
    return svg


def ratios(result: SweepResult, *, skip_zero_level: bool = True) -> dict:
    """Summary ratios per parameter, over the levels (the zero level skipped, where both errors vanish):
    ``rms_ratio`` = doc RMS / rigorous RMS (>1: the rigorous model is better) at the last level and its
    range over the levels; ``doc_calibration``, ``rig_calibration`` = RMS error / reported sigma (1: the
    reported sigma matches the scatter) at the last level and the range."""
    rows = [r for r in result.rows if not (skip_zero_level and r[f"level_{result.sweep.unit}"] == 0.0)]
    out = {}
    for k in ERROR_KEYS:
        rr = np.array([r[f"doc_rms_{k}"] / r[f"rig_rms_{k}"] for r in rows])
        cd = np.array([r[f"doc_rms_{k}"] / r[f"doc_sigma_{k}"] for r in rows])
        cr = np.array([r[f"rig_rms_{k}"] / r[f"rig_sigma_{k}"] for r in rows])
        out[k] = {"rms_ratio_last": float(rr[-1]), "rms_ratio_min": float(np.nanmin(rr)),
                  "rms_ratio_max": float(np.nanmax(rr)),
                  "doc_calibration_last": float(cd[-1]), "doc_calibration_min": float(np.nanmin(cd)),
                  "doc_calibration_max": float(np.nanmax(cd)),
                  "rig_calibration_last": float(cr[-1]), "rig_calibration_min": float(np.nanmin(cr)),
                  "rig_calibration_max": float(np.nanmax(cr))}
    return out


def run_all(out_dir, *, sweeps=None, trials: int = 100, workers: int | None = None, client=None, seed: int = 0,
            levels: Levels | None = None, rigorous: RigorousSettings | None = None, write_trials: bool = True,
            progress=None) -> dict[str, SweepResult]:
    """Run several sweeps (default: the document's five, :data:`DOCUMENT_SWEEPS`) and write
    ``out_dir/<sweep>.csv``, ``<sweep>_trials.csv`` (every trial; not if ``write_trials`` is false) and
    ``<sweep>.svg`` (:func:`written_files`), all together once every sweep has run (an error leaves
    ``out_dir`` as it was).

    ``levels``: which levels of each sweep (a count spread over the document's range, or values in the
    sweep's unit; default the document's).  ``progress``: a progress callable
    (:mod:`theograph.progress`); all the sweeps' trials are counted on one bar."""
    names = list(sweeps or DOCUMENT_SWEEPS)
    for name in names:
        if name not in SWEEPS:
            raise InputError(f"unknown sweep {name!r}; expected one of {', '.join(SWEEPS)}")
    plan = {name: (SWEEPS[name].levels if levels is None else
                   levels.resolve(SWEEPS[name].levels, SWEEPS[name].unit, name)) for name in names}
    out = {}
    with counting(progress, trials * sum(len(lv) for lv in plan.values()), "quasi-concentric trials") as bar:
        for name in names:
            out[name] = run_sweep(name, trials=trials, levels=plan[name], workers=workers, client=client,
                                  seed=seed, rigorous=rigorous, progress=lambda d, t, n=name: bar.advance(detail=n))
    with staged(out_dir) as stage:
        for name, res in out.items():
            for path in written_files(name, stage, write_trials=write_trials):
                if path.suffix == ".svg":
                    plot_sweep(res, path)
                elif path.name.endswith("_trials.csv"):
                    write_rows_csv(res.trials, path)
                else:
                    write_csv(res, path)
    return out


def written_files(name: str, out_dir, *, write_trials: bool = True) -> list[Path]:
    """The files :func:`run_all` writes for sweep ``name`` into ``out_dir``."""
    d = Path(out_dir)
    return [d / f"{name}.csv"] + ([d / f"{name}_trials.csv"] if write_trials else []) + [d / f"{name}.svg"]


#: Sweeps whose level changes only the starting values of both models (the data are drawn alike).
START_ONLY_SWEEPS = ("centre-noise", "focal-error")


def _rows_agree(a: SweepResult, b: SweepResult, rtol: float = 1e-4) -> bool:
    """Whether two sweeps' tables agree row for row in every column but the level's, to ``rtol`` (the
    solvers stop within about 1e-5 of the minimum, so two starts give the same solution to that; NaN
    agrees with NaN)."""
    if len(a.rows) != len(b.rows):
        return False
    for ra, rb in zip(a.rows, b.rows):
        keys = [k for k in ra if not k.startswith("level_")]
        if keys != [k for k in rb if not k.startswith("level_")]:
            return False
        x = np.array([ra[k] for k in keys], float)
        y = np.array([rb[k] for k in keys], float)
        if not np.allclose(x, y, rtol=rtol, atol=0.0, equal_nan=True):
            return False
    return True


def start_independence_note(results: dict[str, SweepResult]) -> str | None:
    """A sentence for the summary when the centre-noise and focal-error tables agree row for row (which
    a reader would take for a bug), None otherwise: both sweeps perturb only the starting values, and rows
    whose trials draw the same noise then give the same solution, because it does not depend on the start."""
    a, b = (results.get(name) for name in START_ONLY_SWEEPS)
    if a is None or b is None or not _rows_agree(a, b):
        return None
    note = ("centre-noise and focal-error give the same table row for row: both sweeps perturb only the "
            "starting values (the rough optical centre, the initial focal length) and their rows draw the "
            "same noise on the data, so the same numbers mean that the solution does not depend on the start.")
    image = results.get("image-noise")
    if image is not None and _rows_agree(a, image):
        base = QuasiConcentricScenarioSettings().image_noise_px
        note += (f" image-noise gives the same table too: its levels' image noise is the {base:g} px the other "
                 f"two sweeps keep, so at these levels its rows draw the same data as theirs.")
    return note


def settings_dict(payload: TrialPayload) -> dict:
    """The payload as plain data (for result files)."""
    return asdict(payload)


__all__ = ["ERROR_KEYS", "MODELS", "SWEEPS", "Sweep", "RigorousSettings", "TrialPayload", "SweepResult",
           "rigorous_problem", "calibrate_rigorous", "sweep_trial", "summarise", "run_sweep", "write_csv",
           "read_csv", "load_sweep", "plot_sweep", "ratios", "run_all", "start_independence_note", "PARAM_NAMES",
           "written_files"]
