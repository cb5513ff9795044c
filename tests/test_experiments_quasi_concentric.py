"""Document 000 section 5.1 sweeps: the rigorous model against the document's LM (reduced, CI-sized)."""

import argparse
import json
from dataclasses import replace

import numpy as np
import pytest

from theograph.documents.doc000 import experiment as qx
from theograph.documents.doc000.baseline import calibrate_doc000, initial_values_doc000, refine_doc000
from theograph.documents.doc000.scenario import QuasiConcentricScenarioSettings, make_quasi_concentric_scenario
from theograph.errors import InputError
from theograph.experiments.runner import Trial


def test_sweep_definitions_are_the_documents():
    assert qx.DOCUMENT_SWEEPS == ("object-noise", "image-noise", "centre-noise", "encoder-noise", "focal-error")
    lv = {n: qx.SWEEPS[n].levels for n in qx.DOCUMENT_SWEEPS}
    assert lv["object-noise"] == tuple(float(i) for i in range(21))
    assert len(lv["image-noise"]) == 21 and lv["image-noise"][1] == 0.05 and lv["image-noise"][-1] == 1.0
    assert lv["centre-noise"][-1] == 100.0 and len(lv["centre-noise"]) == 21
    assert lv["encoder-noise"][-1] == 20.0 and len(lv["encoder-noise"]) == 21
    assert lv["focal-error"] == tuple(200.0 * i for i in range(21))
    for n in qx.DOCUMENT_SWEEPS:
        assert qx.SWEEPS[n].field in QuasiConcentricScenarioSettings.__dataclass_fields__


def test_rigorous_model_recovers_the_truth_on_exact_data():
    sc = make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(image_noise_px=0.0, k=0.4,
                                                                        o_c_m=(0.05, 0.3, -0.02)), rng=2)
    init, _ = initial_values_doc000(sc.observations(), 0.9 * sc.truth.f, sc.truth.o_c + 0.05)
    est, cov9, res = qx.calibrate_rigorous(sc, init)
    assert res.converged
    err = est.as_vector() - sc.truth.as_vector()
    assert np.all(np.abs(err) < np.array([1e-5, 1e-6] + [1e-10] * 4 + [1e-8] * 3))
    assert np.all(np.linalg.eigvalsh(cov9) > 0)


def test_rigorous_equals_document_when_only_the_images_are_noisy():
    # Same model, same data: the estimates agree to a small fraction of sigma (the document's residual takes
    # the distortion at the measured point, which moves f and k by a few hundredths of sigma), and the
    # a-priori covariance is the document's a-posteriori one rescaled by (0.3 px / sigma0)^2.
    sc = make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(k=0.3), rng=1)
    obs = sc.observations()
    init, _ = initial_values_doc000(obs, sc.f_init, sc.o_c_given)
    ref = refine_doc000(obs, init)
    est, cov9, _ = qx.calibrate_rigorous(sc, init)
    s = np.sqrt(np.diag(cov9))
    d = np.abs(est.as_vector() - ref.params.as_vector()) / s
    assert np.all(d[:2] < 0.1) and np.all(d[2:] < 0.01)
    expected = ref.covariance * (0.3 / ref.sigma0_px) ** 2
    assert np.allclose(np.sqrt(np.diag(cov9)), np.sqrt(np.diag(expected)), rtol=0.02)


def test_errors_in_variables_beat_the_document_under_object_noise(tmp_path):
    res = qx.run_sweep("object-noise", trials=12, levels=(0.0, 20.0), workers=1, seed=5)
    assert [r["level_mm"] for r in res.rows] == [0.0, 20.0]
    last = res.rows[-1]
    assert last["doc_converged"] == 12 and last["rig_converged"] == 12
    ratio = {k: last[f"doc_rms_{k}"] / last[f"rig_rms_{k}"] for k in qx.ERROR_KEYS}
    # The document holds the noisy control points fixed and pays for their shape with f, k and the angles.
    assert ratio["f_px"] > 2.5 and ratio["k"] > 2.0
    assert ratio["alpha_arcsec"] > 1.4 and ratio["beta_arcsec"] > 1.4 and ratio["o_cy_mm"] > 1.4
    # The rigorous model's sigmas describe its scatter; the document's do not (here: rho overstated,
    # alpha understated).
    for k in ("alpha_arcsec", "beta_arcsec", "rho_arcsec", "f_px"):
        assert 0.5 < last[f"rig_rms_{k}"] / last[f"rig_sigma_{k}"] < 1.6
    assert last["doc_rms_rho_arcsec"] / last["doc_sigma_rho_arcsec"] < 0.4
    assert last["doc_rms_alpha_arcsec"] / last["doc_sigma_alpha_arcsec"] > 1.5
    # At level 0 both models see the same data (0.3 px image noise only) and give the same errors.
    first = res.rows[0]
    assert first["doc_rms_alpha_arcsec"] == pytest.approx(first["rig_rms_alpha_arcsec"], rel=0.01)
    # Files: CSV with one row per level, an SVG per sweep.
    path = qx.write_csv(res, tmp_path / "object-noise.csv")
    back = qx.read_csv(path)
    assert len(back) == 2 and back[1]["rig_rms_f_px"] == pytest.approx(last["rig_rms_f_px"], rel=1e-5)
    assert list(back[0])[:3] == ["level_mm", "n_trials", "doc_converged"]
    svg = qx.plot_sweep(res, tmp_path / "object-noise.svg")
    assert svg.count('class="axes"') == 9 and "rigorous RMS error" in svg
    again = qx.load_sweep("object-noise", path)
    assert again.sweep.levels == (0.0, 20.0) and qx.plot_sweep(again).count('class="series"') == 36
    with pytest.raises(InputError, match="not a image-noise sweep"):
        qx.load_sweep("image-noise", path)
    r = qx.ratios(res)
    assert r["f_px"]["rms_ratio_last"] == pytest.approx(ratio["f_px"])


def test_encoder_readings_as_observations_match_their_scatter():
    res = qx.run_sweep("encoder-noise", trials=10, levels=(20.0,), workers=1, seed=2)
    row = res.rows[0]
    for k in ("alpha_arcsec", "rho_arcsec", "o_cy_mm"):
        assert 0.6 < row[f"rig_rms_{k}"] / row[f"rig_sigma_{k}"] < 1.5
        # The encoder noise is nearly isotropic in the image: the document's equal weights lose little.
        assert 0.8 < row[f"doc_rms_{k}"] / row[f"rig_rms_{k}"] < 1.25


def test_eccentricity_is_model_error_for_the_document_only():
    s = QuasiConcentricScenarioSettings(image_noise_px=0.0)
    sc = qx.with_eccentricity(make_quasi_concentric_scenario(s, rng=4), [0.08, -0.08, 0.08])
    assert not np.allclose(sc.enc_true, make_quasi_concentric_scenario(s, rng=4).enc_true)
    cal = calibrate_doc000(sc.observations(), sc.o_c_given, sc.f_init)
    assert cal.reproj_rms_x_arcsec > 0.5  # the document's fixed optical centre cannot fit it
    init = cal.initial
    est, _, res = qx.calibrate_rigorous(sc, init, qx.RigorousSettings(eccentricity_sigma_m=0.1))
    assert res.converged
    ecc = [res.estimate(f"S/C.ecc_{a}") for a in "xyz"]
    assert np.allclose(ecc, [0.08, -0.08, 0.08], atol=1e-4)
    err = est.as_vector() - sc.truth.as_vector()
    assert np.all(np.abs(err[2:6]) < 1e-8) and np.all(np.abs(err[6:]) < 1e-5)


def test_failed_trials_are_reported_not_raised():
    # All exact image points at the principal point: eq (21) cannot determine the roll, no initial values.
    s = QuasiConcentricScenarioSettings(placements_px=((0.0, 0.0),), image_noise_px=0.0)
    out = qx.sweep_trial(Trial(0, 0.0, 0, 1, qx.TrialPayload(s)))
    assert out["doc_converged"] == 0.0 and out["rig_converged"] == 0.0 and np.isnan(out["doc_f_px"])
    assert out["doc_failure"] == out["rig_failure"] and out["doc_failure"].startswith("initial values: Observab")
    # With noise the initial values exist but the document's LM does not converge (f and k are not
    # separable from one radius): the trial is kept, flagged with its reason, and left out of the statistics.
    noisy = qx.sweep_trial(Trial(0, 0.3, 0, 1, qx.TrialPayload(replace(s, image_noise_px=0.3))))
    assert noisy["doc_converged"] == 0.0 and np.isfinite(noisy["doc_f_px"])
    assert noisy["doc_failure"].startswith("not converged: ")
    rows = qx.summarise(qx.SWEEPS["image-noise"], [[out, noisy]])
    assert rows[0]["n_trials"] == 2 and rows[0]["doc_converged"] == 0 and np.isnan(rows[0]["doc_rms_f_px"])
    assert rows[0]["doc_failed"] == 2 and rows[0]["doc_errors"] == 1 and rows[0]["rig_failed"] == 2


ONE_RADIUS = ((0.0, 0.0), (-384.0, -384.0), (384.0, -384.0), (-384.0, 384.0), (384.0, 384.0))


def test_one_radius_design_the_document_lm_says_it_did_not_converge_and_why():
    # Issue 15: f and k inseparable from one radius; with 0.3 px noise the LM crawls towards k ~ 200 (f ~ 13800
    # px after 100 iterations) and used to return that with a finite sigma and nothing said.
    sc = make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(placements_px=ONE_RADIUS), rng=4)
    init, _ = initial_values_doc000(sc.observations(), sc.f_init, sc.o_c_given)
    ref = refine_doc000(sc.observations(), init)
    assert not ref.converged and ref.iterations == 100 and abs(ref.params.f - 20000.0) > 3000.0
    assert ref.reason == "100 iterations reached before a tolerance was met"
    assert len(ref.warnings) == 1 and "did not converge" in ref.warnings[0]
    assert "the last step moved mainly f, k:" in ref.warnings[0]
    # Noise-free the normal matrix is singular along (f, k): their sigmas are unbounded, the rest are not.
    exact = make_quasi_concentric_scenario(QuasiConcentricScenarioSettings(placements_px=ONE_RADIUS,
                                                                           image_noise_px=0.0), rng=4)
    init, _ = initial_values_doc000(exact.observations(), exact.f_init, exact.o_c_given)
    ref = refine_doc000(exact.observations(), init)
    sig = np.sqrt(np.diag(ref.covariance))
    assert ref.converged and ref.unbounded == ("f", "k") and np.all(np.isinf(sig[:2])) and np.all(np.isfinite(sig[2:]))
    assert ref.warnings == (ref.warnings[0],) and ref.warnings[0].startswith("The data cannot separate f, k")
    # the trial's row carries both: sigma inf where unbounded, the reason where the LM did not converge
    row = qx.sweep_trial(Trial(0, 0.0, 0, 1, qx.TrialPayload(replace(exact.settings))))
    assert np.isinf(row["doc_sigma_f_px"]) and np.isinf(row["doc_sigma_k"]) and np.isfinite(row["doc_sigma_o_cx_mm"])
    assert row["rig_failure"].startswith("ObservabilityError: The data cannot determine every parameter")


def test_an_error_in_one_model_is_recorded_and_the_sweep_goes_on(monkeypatch):
    calls = []

    def indeterminate(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:  # GTSAM's own exception, as its Python wrapper raises it
            raise RuntimeError("Indeterminant linear system detected while working near variable 7 (Symbol: 7).")
        return real(*args, **kwargs)

    real = qx.calibrate_rigorous
    monkeypatch.setattr(qx, "calibrate_rigorous", indeterminate)
    res = qx.run_sweep("image-noise", trials=3, levels=(0.3,), workers=1)
    assert [t["rig_failure"] for t in res.trials] == [
        "", "RuntimeError: Indeterminant linear system detected while working near variable 7 (Symbol: 7).", ""]
    assert res.rows[0]["rig_failed"] == 1 and res.rows[0]["rig_errors"] == 1 and res.rows[0]["rig_converged"] == 2
    assert res.rows[0]["doc_failed"] == 0 and res.rows[0]["doc_converged"] == 3
    monkeypatch.setattr(qx, "calibrate_rigorous", lambda *a, **k: {}["a mistake in the code"])
    with pytest.raises(KeyError):  # mistakes in the code are not failures of a model
        qx.sweep_trial(Trial(0, 0.3, 0, 1, qx.TrialPayload(QuasiConcentricScenarioSettings())))
    with pytest.raises(InputError, match="unknown sweep"):
        qx.run_sweep("nonsense")
    with pytest.raises(InputError, match="unknown sweep"):
        qx.run_all("never-written", sweeps=["nonsense"])


def test_cli_registers_and_runs(tmp_path, capsys):
    from theograph.cli import experiment_quasi_concentric as cli

    parser = argparse.ArgumentParser(prog="theograph experiment")
    sub = parser.add_subparsers(dest="experiment", required=True)
    cli.register(sub)
    args = parser.parse_args(["quasi-concentric", "--sweep", "centre-noise", "--trials", "2", "--workers", "1",
                              "--levels", "2", "--out", str(tmp_path), "--json"])
    assert args.func(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["sweeps"]["centre-noise"]["levels"] == [0.0, 100.0]
    rows = qx.read_csv(tmp_path / "centre-noise.csv")
    assert [r["level_mm"] for r in rows] == [0.0, 100.0] and rows[0]["n_trials"] == 2
    assert (tmp_path / "centre-noise.svg").read_text().startswith("<?xml")
    # The choices are the brief's (plus the eccentricity sweep).
    for bad in (["--sweep", "tilt"], []):
        with pytest.raises(SystemExit):
            parser.parse_args(["quasi-concentric", "--out", str(tmp_path)] + bad if bad else ["quasi-concentric"])
    args = parser.parse_args(["quasi-concentric", "--trials", "0", "--out", str(tmp_path)])
    with pytest.raises(InputError, match="--trials"):
        args.func(args)


def test_cli_through_the_theograph_command(tmp_path, capsys):
    from theograph.cli import main

    code = main(["experiment", "quasi-concentric", "--sweep", "focal-error", "--trials", "1", "--workers", "1",
                 "--levels", "2", "--out", str(tmp_path / "o"), "--json", "-q"])
    assert code == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["ok"] and list(out["sweeps"]) == ["focal-error"] and captured.err == ""
    assert (tmp_path / "o" / "focal-error.csv").exists()
    assert main(["experiment", "quasi-concentric", "--trials", "-3", "--out", str(tmp_path)]) == 2
    assert "theograph: error: --trials must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_reported_sigmas_match_the_scatter_over_100_trials():
    for name, level in (("object-noise", 20.0), ("encoder-noise", 20.0), ("image-noise", 1.0)):
        row = qx.run_sweep(name, trials=100, levels=(level,), workers=2, seed=9).rows[0]
        for k in qx.ERROR_KEYS[2:]:
            assert 0.75 < row[f"rig_rms_{k}"] / row[f"rig_sigma_{k}"] < 1.3, (name, k)
