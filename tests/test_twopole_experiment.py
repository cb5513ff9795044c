"""The section 4.1 studies (theograph/documents/doc002/experiment.py), the CLI module, and the section 4.2 example."""

import argparse
import csv
import math

import numpy as np
import pytest
from scripts import EXAMPLES, load_script

from theograph.documents.doc002.experiment import (
    KEYS,
    METHODS,
    TrialPayload,
    headline,
    plot_study,
    run_study,
    sigma_check,
    study_levels,
    study_trial,
    write_csv,
)
from theograph.experiments.runner import Trial


def test_levels_are_the_documents():
    assert study_levels("noise") == tuple(round(0.1 * i, 10) for i in range(21))
    assert study_levels("tx")[0] == -2.0 and study_levels("tx")[-1] == 2.0 and len(study_levels("tx")) == 41
    assert study_levels("near-distance") == tuple(float(9 * i) for i in range(1, 26))
    assert study_levels("noise", 3) == (0.0, 1.0, 2.0)


def test_noise_free_trial_separates_the_methods():
    out = study_trial(Trial(0, 0.0, 0, 11, TrialPayload("noise", sighting_sigma_arcsec=1e-4)))
    # with (nearly) noise-free sightings the rigorous graph recovers the truth exactly; from the images alone
    # everything it claims (h + c_y, not h and c_y)
    for k in KEYS:
        assert abs(out[f"rigs_{k}"]) < (1e-6 if k.startswith("t_") else 1e-8), k   # rad, m
    assert math.isnan(out["rig_h"]) and math.isnan(out["rig_c_y"])
    for k in ("g", "c_x", "roll", "t_z", "h_plus_c_y"):
        tol = 1e-6 if k.startswith("t_") else 1e-8
        assert abs(out[f"rig_{k}"]) < tol and abs(out[f"lm_{k}"]) < tol, k
    # the printed eqs (12)-(13) on rigid data: g and c_x off by -+atan(t_z/L1) to first order
    # (docs/method-002.md); the eq-5 variant only by second-order terms
    assert abs(out["lin_g"]) > 20 * abs(out["lin_eq5_g"])
    assert out["lin_g"] == pytest.approx(-out["lin_c_x"], rel=0.05)


@pytest.mark.parametrize("study,level", [("tx", 1.5), ("near-distance", 27.0)])
def test_other_studies_run(study, level):
    out = study_trial(Trial(0, level, 0, 3, TrialPayload(study)))
    assert all(out[f"{m}_ok"] == 1.0 and out[f"{m}_failure"] == "" for m in METHODS)
    assert abs(out["rigs_t_z"]) < 0.05 and abs(out["rigs_h"]) < 1e-4


def test_small_study_writes_csv_and_svg_and_is_deterministic(tmp_path):
    res = run_study("noise", trials=4, levels=(0.0, 1.0), workers=1, seed=5)
    again = run_study("noise", trials=4, levels=(0.0, 1.0), workers=1, seed=5)
    assert res.rows == again.rows
    path = write_csv(res, tmp_path / "noise.csv")
    rows = list(csv.DictReader(path.open()))
    assert len(rows) == 2 and float(rows[1]["level_px"]) == 1.0
    assert {"lm_g_pxang_mae", "rig_h_plus_c_y_ratio", "rigs_t_y_mm_sigma", "lin_t_z_mm_rms"} <= set(rows[0])
    svg = plot_study(res, tmp_path / "noise.svg")
    assert svg.startswith("<?xml") and "document LM" in svg
    h = headline(res)
    assert h["level"] == 1.0 and h["rigs"]["h"] < h["lm"]["h"]
    assert set(sigma_check(res)) == {"rig", "rigs"}


def test_cli_module(tmp_path, capsys):
    from theograph.cli import experiment_two_pole

    ap = argparse.ArgumentParser()
    experiment_two_pole.register(ap.add_subparsers())
    args = ap.parse_args(["two-pole", "--study", "near-distance", "--trials", "2", "--levels", "2", "--workers",
                          "1", "--out", str(tmp_path), "--json", "--no-trials-csv"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert '"near-distance"' in out
    assert (tmp_path / "two_pole_near-distance.csv").exists() and (tmp_path / "two_pole_near-distance.svg").exists()
    assert not (tmp_path / "two_pole_near-distance_trials.csv").exists()
    from theograph.errors import InputError
    bad = ap.parse_args(["two-pole", "--trials", "0", "--out", str(tmp_path)])
    with pytest.raises(InputError, match="--trials"):
        bad.func(bad)


def _example():
    return load_script(EXAMPLES / "two_pole_field.py", "two_pole_field")


def test_field_example_table():
    out = _example().main(verbose=False)
    table = {r["parameter"]: r for r in out["table"]}
    assert set(table) == {"t_y", "t_z", "g", "c_x", "h", "c_y", "h_plus_c_y", "t_x", "roll"}
    # Table 1's printed values are carried through
    assert table["g"]["doc_optimised"] == 0.3771 and table["t_z"]["doc_linear"] == 0.1450
    # the rigorous estimates are within 4 sigma of the truth wherever they give one (from the images alone
    # t_x and t_y are given for h = 0; they move with h only at second order, h t ~ 5 um)
    for col in ("rig", "rigs"):
        for k, r in table.items():
            if np.isfinite(r[col]) and np.isfinite(r[f"{col}_sigma"]):
                assert abs(r[col] - r["truth"]) < 4 * r[f"{col}_sigma"], (col, k)
    assert math.isnan(table["h"]["rig"]) and np.isfinite(table["h"]["rigs"])
    # reprojection statistics: the optimised ones near the document's 0.27 / 0.23 px
    rp = out["reprojection_mean_abs_px"]
    assert 0.15 < rp["lm"][0] < 0.4 and 0.15 < rp["lm"][1] < 0.4
    assert rp["rig"][0] < rp["linear_eq5"][0] + 0.1
    assert rp["linear"][0] > 5.0   # printed eqs (12)-(13) leave the face-right parallax (~2 f t_z / L1 / 2)
    assert "determined" in _example().format_table(out)


def test_a_failing_method_is_recorded_with_its_reason_and_the_study_goes_on(monkeypatch):
    from theograph.documents.doc002 import experiment

    real = experiment.calibrate_two_pole

    def indeterminate(data, settings):
        if data.sighting_pole:  # the 'rigs' run: GTSAM's own exception, as its Python wrapper raises it
            raise RuntimeError("Indeterminant linear system detected while working near variable 3")
        return real(data, settings)

    monkeypatch.setattr(experiment, "calibrate_two_pole", indeterminate)
    res = run_study("noise", trials=2, levels=(0.5,), workers=1)
    assert [t["rigs_failure"] for t in res.trials] == ["RuntimeError: Indeterminant linear system detected while "
                                                      "working near variable 3"] * 2
    row = res.rows[0]
    assert row["rigs_ok"] == 0 and row["rigs_failed"] == 2 and row["rigs_errors"] == 2 and math.isnan(
        row["rigs_t_z_mm_rms"])
    assert row["rig_ok"] == 2 and row["rig_failed"] == 0 and row["lm_failed"] == 0


def test_the_summary_lists_every_file_and_says_failed_trials(tmp_path, capsys, monkeypatch):
    """No raw nan in the table: '-' where every trial failed, and under it how many and why; every file
    written is listed (the sigma figure and the trials CSV too)."""
    from theograph.cli import main
    from theograph.documents.doc002 import experiment

    def indeterminate(data, settings):
        raise RuntimeError("Indeterminant linear system detected while working near variable 0")

    monkeypatch.setattr(experiment, "calibrate_two_pole", indeterminate)
    assert main(["experiment", "two-pole", "--study", "noise", "--trials", "2", "--workers", "1", "-q",
                 "--levels", "0.5,", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert " nan" not in text and "(nan" not in text
    rig = next(line.split() for line in text.splitlines() if line.split()[:1] == ["rig"])
    assert set(rig[1:]) == {"-"}
    assert "rig: 2 of 2 trials failed: RuntimeError: Indeterminant linear system" in text
    names = ("two_pole_noise.csv", "two_pole_noise_trials.csv", "two_pole_noise.svg", "two_pole_noise_sigma.svg")
    assert text.splitlines()[0] == "noise: -> " + ", ".join(str(tmp_path / n) for n in names)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)
