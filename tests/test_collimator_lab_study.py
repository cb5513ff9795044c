"""The document-001 study: the rigorous graph against the document's methods on the same bench data.

Independent truths: the bench's own physics (collimator_bench), the exact truncation error of eqs (4)-(5)
(methods.collimator.truncation_bias), the document's error propagation eqs (7)-(8).
"""

import json
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from theograph.cli import main as cli_main
from theograph.documents.doc001.baseline import run_pagm
from theograph.documents.doc001.experiment import (
    METHODS,
    RecordingAxis,
    StudyPayload,
    collimator_trial,
    plot_study,
    readings_from_records,
    run_study,
    theory,
    truth_parameters,
    write_csv,
)
from theograph.documents.doc001.scenario import realistic_scenario, table1_scenario
from theograph.experiments.runner import Trial
from theograph.model.directions import project_direction


def test_recording_the_bench_changes_nothing_and_records_what_a_driver_sees():
    sc = realistic_scenario()
    settings = sc.pagm_settings(fixed_groups=3, require_termination=False)
    plain = run_pagm(sc.make_bench(11).axis("x"), settings)
    axis = RecordingAxis(sc.make_bench(11), 0)
    recorded = run_pagm(axis, settings)
    assert recorded.x0_m == plain.x0_m and recorded.f_m == plain.f_m
    kinds = [r.kind for r in axis.records]
    assert kinds.count("zero") == 3 and kinds.count("star") == 3 * sc.n_points
    # the truth in our model reproduces every noise-free record of a noise-free bench exactly
    quiet = replace(sc, sigma_x_m=0.0, sigma_alpha_rad=0.0, x0_m=0.7e-3)
    axis = RecordingAxis(quiet.make_bench(0), 0)
    run_pagm(axis, quiet.pagm_settings(fixed_groups=2, require_termination=False, sigma_x_m=1e-7))
    rd = readings_from_records(axis.records, quiet, zero_settings=False)
    st, cam = truth_parameters(quiet)
    n = len(rd)
    uv = project_direction(np.repeat(st.values[None], n, 0), np.zeros((n, 6)), np.repeat(cam.values[None], n, 0),
                           rd.a_rad, rd.e_rad, [0.0, 1.0, 0.0]).uv
    np.testing.assert_allclose(uv, rd.uv_px, atol=1e-7)


def test_noise_free_bench_rigorous_is_exact_linearised_has_the_theoretical_error():
    sc = replace(table1_scenario(), x0_m=2e-3, y0_m=1e-3, sigma_x_m=1e-10, sigma_alpha_rad=0.0)
    out = collimator_trial(Trial(0, 0.0, 0, 5, StudyPayload(sc, 3)))
    th = theory(sc, 3)
    assert abs(th["pa_f_theory_um"]) > 100.0  # a large truncation error ...
    assert out["pa_f_err_um"] == pytest.approx(th["pa_f_theory_um"], rel=1e-4)  # ... predicted exactly
    assert out["pa_x0_err_um"] == pytest.approx(th["pa_x0_theory_um"], rel=1e-4)
    assert out["pooled_f_err_um"] == pytest.approx(th["pooled_f_theory_um"], rel=1e-3)
    for m in ("rig1", "rig", "rigabs"):  # ... that the rigorous model does not have
        assert abs(out[f"{m}_x0_err_um"]) < 1e-3 and abs(out[f"{m}_f_err_um"]) < 1e-3, m


def test_rigorous_sigmas_equal_the_documents_error_propagation_in_the_linear_regime():
    """On group 1 the rigorous graph uses the same information as eqs (4)-(5) (the zero setting included),
    so its covariance must equal eqs (7)-(8); on 4 groups it is that divided by 2 (the pooled bound)."""
    for sc in (table1_scenario(), realistic_scenario()):
        out = collimator_trial(Trial(0, 0.0, 0, 3, StudyPayload(sc, 4)))
        assert out["rig1_x0_sigma_um"] == pytest.approx(out["pa_x0_sigma_um"], rel=0.01)
        assert out["rig1_f_sigma_um"] == pytest.approx(out["pa_f_sigma_um"], rel=0.01)
        assert out["rig_x0_sigma_um"] == pytest.approx(out["pa_x0_sigma_um"] / 2, rel=0.02)
        assert out["rig_f_sigma_um"] == pytest.approx(out["pa_f_sigma_um"] / 2, rel=0.02)
        # without the zero settings the principal point is less well determined
        assert out["rigabs_x0_sigma_um"] > 1.3 * out["rig_x0_sigma_um"]


def test_study_rows_csv_and_plot(tmp_path):
    res = run_study("offset", trials=3, levels=(0.0, 1.0), workers=1, seed=2)
    assert len(res.rows) == 2 * len(METHODS) * 2 and len(res.trials) == 6
    big = {r["method"]: r for r in res.rows if r["x0_mm"] == 1.0 and r["parameter"] == "f"}
    # at 1 mm the linearised f is off by its theoretical error (21.7 um) whatever the noise (0.5 um)
    assert big["pa"]["theory_um"] == pytest.approx(21.7, rel=0.02)
    assert big["pa"]["bias_um"] == pytest.approx(big["pa"]["theory_um"], abs=2.0)
    assert abs(big["rig"]["bias_um"]) < 1.0 and big["rig"]["n_ok"] == 3
    assert all(r["n_failed"] == 0 == r["n_errors"] for r in res.rows)
    assert all(t[f"{m}_failure"] == "" for t in res.trials for m in METHODS)
    path = write_csv(res, tmp_path / "c.csv")
    header = path.read_text().splitlines()[0].split(",")
    for col in ("x0_mm", "method", "parameter", "bias_um", "scatter_um", "rms_um", "reported_sigma_um", "theory_um"):
        assert col in header
    ET.fromstring(plot_study(res).encode())


def test_command_line(tmp_path, capsys):
    out = tmp_path / "o"
    code = cli_main(["experiment", "collimator", "--study", "table1", "--trials", "2", "--workers", "1",
                     "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["studies"]["table1"]["levels"] == [pytest.approx(0.1)]
    assert (out / "collimator_table1.csv").exists() and (out / "collimator_table1_trials.csv").exists()
    assert cli_main(["experiment", "collimator", "--study", "table1", "--trials", "1", "--out", str(out)]) == 2


def test_a_failing_rigorous_fit_is_recorded_with_its_reason(monkeypatch):
    from theograph.documents.doc001 import experiment

    def indeterminate(readings, settings, camera):
        if settings.zeros == "shared":  # the 'rigabs' fit: GTSAM's own exception, as its wrapper raises it
            raise RuntimeError("Indeterminant linear system detected while working near variable 0")
        return real(readings, settings, camera=camera)

    real = experiment.solve_lab
    monkeypatch.setattr(experiment, "solve_lab", indeterminate)
    res = run_study("offset", trials=2, levels=(0.5,), workers=1, seed=2)
    assert {t["rigabs_failure"] for t in res.trials} == {"RuntimeError: Indeterminant linear system detected "
                                                         "while working near variable 0"}
    rows = {(r["method"], r["parameter"]): r for r in res.rows}
    assert rows["rigabs", "f"]["n_failed"] == 2 == rows["rigabs", "f"]["n_errors"] and rows["rigabs", "f"]["n_ok"] == 0
    assert rows["rig", "f"]["n_failed"] == 0 and rows["rig", "f"]["n_ok"] == 2


def test_trials_whose_procedure_fails_are_written_counted_and_said(tmp_path, capsys, monkeypatch):
    """A trial whose PAGM procedure fails (as at a half field too small for the bench) has failure fields the
    others lack: the trials CSV still has every trial and column, and the summary prints '-' where no trial
    gave a number and how many trials failed, and why."""
    import csv

    from theograph.documents.doc001 import experiment
    from theograph.errors import GeometryError

    calls = []

    def first_fails(axis, settings):
        calls.append(1)
        if len(calls) == 1:
            raise GeometryError("could not place the star at image position -10.8 m on axis 0")
        return real(axis, settings)

    def indeterminate(readings, settings, camera):
        if settings.zeros == "shared":
            raise RuntimeError("Indeterminant linear system detected while working near variable 0")
        return real_lab(readings, settings, camera=camera)

    real, real_lab = experiment.run_pagm, experiment.solve_lab
    monkeypatch.setattr(experiment, "run_pagm", first_fails)
    monkeypatch.setattr(experiment, "solve_lab", indeterminate)
    out = tmp_path / "o"
    assert cli_main(["experiment", "collimator", "--study", "offset", "--levels", "0.5,", "--trials", "2",
                     "--workers", "1", "-q", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert " nan" not in text and "(nan" not in text
    assert "1 of 2 trials failed: PAGM: GeometryError: could not place the star" in text
    assert "2 of 2 trials failed: PAGM: GeometryError: could not place the star at image position -10.8 m on " \
           "axis 0; also 1 other reason" in text  # the absolute-encoder fit's second trial: GTSAM's error
    absolute = next(line for line in text.splitlines() if line.strip().startswith("rigorous (all groups, absolute"))
    assert absolute.split()[-10:] == ["x0", "-", "(", "-,", "-)", "f", "-", "(", "-,", "-)"]
    with open(out / "collimator_offset_trials.csv", newline="") as fh:
        trials = list(csv.DictReader(fh))
    assert [t["pa_ok"] for t in trials] == ["0", "1"] and trials[0]["pa_failure"].startswith("PAGM: GeometryError")


def test_nothing_is_written_when_a_study_fails_to_write(tmp_path, monkeypatch):
    from theograph.documents.doc001 import experiment
    from theograph.experiments.runner import parse_levels

    def broken(result, path=None):
        raise RuntimeError("the figure could not be drawn")

    monkeypatch.setattr(experiment, "plot_study", broken)
    out = tmp_path / "o"
    with pytest.raises(RuntimeError, match="figure"):
        experiment.run_all(out, studies=["offset"], trials=2, levels=parse_levels("0,0.5"), workers=1)
    assert list(out.iterdir()) == []


def test_failures_at_the_levels_before_the_last_are_counted():
    from types import SimpleNamespace

    from theograph.cli.experiment_collimator import failed_before_last_level

    rows = [{"x0_mm": lv, "parameter": par, "method": m, "n_failed": n}
            for lv, fails in ((0.1, {"pa": 2, "rig": 3}), (0.3, {}), (0.5, {"rig": 1}))
            for m in METHODS for par in ("x0", "f") for n in [fails.get(m, 0)]]
    res = SimpleNamespace(study="offset", levels=(0.1, 0.3, 0.5), rows=rows)
    assert failed_before_last_level(res) == {0.1: {"pa": 2, "rig": 3}}
