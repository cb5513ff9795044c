"""The options every experiment shares (``--levels`` as a count or values with units, ``-q``, ``--json``,
one progress bar), the collimator's bench options, and what the summaries say in words."""

import csv
import json

import pytest

from theograph.cli import main


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("name", ["quasi-concentric", "collimator", "two-pole"])
def test_every_experiment_has_the_shared_options(name, capsys):
    assert main(["experiment", name, "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--out", "--trials", "--levels", "--seed", "--workers", "--scheduler", "--json", "--quiet"):
        assert option in text, (name, option)


def test_a_level_gives_the_same_numbers_whatever_the_other_levels(tmp_path, capsys):
    """--levels 0.5, and --levels 0,0.5,1mm (1 mm = 1 in the offset study's unit) run the 0.5 mm level with
    the same noise draws: the same trial rows."""
    a, b = tmp_path / "a", tmp_path / "b"
    common = ["experiment", "collimator", "--study", "offset", "--trials", "2", "--workers", "1", "-q"]
    assert main(common + ["--levels", "0.5,", "--out", str(a)]) == 0
    assert main(common + ["--levels", "0,0.5,1mm", "--out", str(b)]) == 0
    alone = _rows(a / "collimator_offset_trials.csv")
    among = _rows(b / "collimator_offset_trials.csv")
    assert [float(r["level"]) for r in among] == [0.0, 0.0, 0.5, 0.5, 1.0, 1.0]
    assert alone == among[2:4]
    capsys.readouterr()


def test_levels_given_wrong_are_refused(tmp_path, capsys):
    common = ["experiment", "quasi-concentric", "--sweep", "image-noise", "--trials", "1", "--out", str(tmp_path)]
    assert main(common + ["--levels", "1"]) == 2
    assert "a count of levels must be >= 2" in capsys.readouterr().err
    assert main(common + ["--levels", "5mm"]) == 2
    assert "image-noise levels are in px" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_one_progress_bar_for_the_collimator_experiment(tmp_path, capsys, monkeypatch):
    """65 trials (offset 6 levels, field-angle 6, table1 1, 5 trials each) on one bar: into a log its final
    line, not one per trial; -q: none.  (The bar's lines of slow work are switched off, so that the count
    does not depend on the machine's speed.)"""
    import theograph.progress

    monkeypatch.setattr(theograph.progress, "LINE_INTERVAL_S", 1e9)
    out = tmp_path / "o"
    assert main(["experiment", "collimator", "--trials", "5", "--workers", "1", "--out", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1, err
    assert all("collimator trials" in line for line in err) and "65/65" in err[-1]
    assert main(["experiment", "collimator", "--study", "table1", "--trials", "2", "--workers", "1", "-q",
                 "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""


def test_the_start_sentence_appears_exactly_when_the_tables_agree(tmp_path, capsys):
    """centre-noise and focal-error perturb only the starting values: at the same level values (0 and 5, in
    mm and px) their rows draw the same data and give the same table, and the summary says why; at the
    default spread (0, 100 mm and 0, 4000 px) the second rows draw other data and it says nothing."""
    common = ["experiment", "quasi-concentric", "--trials", "2", "--workers", "1", "-q"]
    sentence = "the solution does not depend on the start"
    for sweep, unit in (("centre-noise", "mm"), ("focal-error", "px")):
        assert main(common + ["--sweep", sweep, "--levels", "2", "--out", str(tmp_path / sweep)]) == 0
    capsys.readouterr()

    from theograph.documents.doc000.experiment import load_sweep, start_independence_note

    apart = {s: load_sweep(s, tmp_path / s / f"{s}.csv") for s in ("centre-noise", "focal-error")}
    assert start_independence_note(apart) is None
    same = tmp_path / "same"
    assert main(common + ["--sweep", "centre-noise", "--levels", "0,5", "--out", str(same)]) == 0
    text = capsys.readouterr().out
    assert sentence not in text and "centre-noise: 5 mm (largest level)" in text
    from theograph.documents.doc000.experiment import run_all
    from theograph.experiments.runner import parse_levels

    res = run_all(same, sweeps=["centre-noise", "focal-error"], trials=2, workers=1, levels=parse_levels("0,5"))
    note = start_independence_note(res)
    assert note is not None and sentence in note
    rows_c, rows_f = _rows(same / "centre-noise.csv"), _rows(same / "focal-error.csv")
    assert [r["level_mm"] for r in rows_c] == [r["level_px"] for r in rows_f]
    for rc, rf in zip(rows_c, rows_f):
        for k in rc:
            if not k.startswith("level_") and rc[k] not in ("nan", ""):
                assert float(rc[k]) == pytest.approx(float(rf[k]), rel=1e-4), k
    # ... and through the command line, with the sweeps' levels printed with their units
    assert main(["experiment", "quasi-concentric", "--sweep", "all", "--trials", "1", "--workers", "1", "-q",
                 "--levels", "0,5", "--out", str(tmp_path / "all")]) == 0
    text = capsys.readouterr().out
    assert sentence in text
    for line in ("object-noise: 5 mm", "image-noise: 5 px", "centre-noise: 5 mm", "encoder-noise: 5 arcsec",
                 "focal-error: 5 px"):
        assert line in text
    assert "image-noise gives the same table too" not in text


def test_the_image_noise_sentence_appears_when_its_table_agrees_too(tmp_path):
    """At 0.3 (the image noise the other sweeps keep) image-noise draws the data centre-noise and focal-error
    draw: the note says its table is the same too."""
    from theograph.documents.doc000.experiment import run_all, start_independence_note
    from theograph.experiments.runner import parse_levels

    res = run_all(tmp_path, sweeps=["centre-noise", "focal-error", "image-noise"], trials=1, workers=1,
                  levels=parse_levels("0.3,"))
    assert "image-noise gives the same table too" in start_independence_note(res)
    res["image-noise"] = run_all(tmp_path / "b", sweeps=["image-noise"], trials=1, workers=1,
                                 levels=parse_levels("0.5,"))["image-noise"]
    note = start_independence_note(res)
    assert note is None or "image-noise" not in note


def test_quasi_concentric_writes_and_lists_its_trials_csv_unless_told_not_to(tmp_path, capsys):
    common = ["experiment", "quasi-concentric", "--sweep", "image-noise", "--levels", "0.3,", "--trials", "1",
              "--workers", "1", "-q"]
    assert main(common + ["--out", str(tmp_path / "a")]) == 0
    text = capsys.readouterr().out
    names = ["image-noise.csv", "image-noise_trials.csv", "image-noise.svg"]
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(names)
    assert ", ".join(str(tmp_path / "a" / n) for n in names) in text
    assert main(common + ["--no-trials-csv", "--out", str(tmp_path / "b")]) == 0
    assert "_trials.csv" not in capsys.readouterr().out
    assert not (tmp_path / "b" / "image-noise_trials.csv").exists()


def test_two_pole_summary_explains_its_method_codes(tmp_path, capsys):
    assert main(["experiment", "two-pole", "--study", "noise", "--trials", "1", "--workers", "1", "-q",
                 "--levels", "0.5,", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "mean |error| at 0.5 px" in text
    legend = text.split("methods:")[1].splitlines()
    for code, words in (("lin", "linear method as printed"), ("lin_eq5", "rigid eq (5)"),
                        ("lm", "Levenberg-Marquardt"), ("rig", "images alone"), ("rigs", "telescope sighting")):
        assert any(line.split()[0] == code and words in line for line in legend if line.strip()), code


def test_collimator_bench_options(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["experiment", "collimator", "--study", "offset", "--levels", "0.5,", "--trials", "2",
                 "--workers", "1", "-q", "--json", "--focal-mm", "100", "--half-field-deg", "15",
                 "--positions", "11", "--image-noise-um", "1", "--encoder-noise-arcsec", "2",
                 "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["bench"]["principal_distance_m"] == pytest.approx(0.1)
    assert summary["studies"]["offset"]["last_level"]["level_unit"] == "mm"
    row = _rows(out / "collimator_offset.csv")[0]
    assert float(row["n_points"]) == 11 and float(row["sigma_x_um"]) == pytest.approx(1.0)
    assert float(row["half_field_deg"]) == pytest.approx(15.0)
    assert main(["experiment", "collimator", "--study", "field-angle", "--half-field-deg", "15", "--trials", "2",
                 "--out", str(tmp_path / "x")]) == 2
    assert "what the field-angle study sweeps" in capsys.readouterr().err
    assert main(["experiment", "collimator", "--positions", "2", "--trials", "2", "--out", str(tmp_path / "x")]) == 2
    assert "--positions must be >= 3" in capsys.readouterr().err


def test_a_level_that_cannot_be_read_names_the_option_once(tmp_path, capsys):
    assert main(["experiment", "collimator", "--levels", "abc", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "argument --levels: cannot read 'abc'" in err and err.count("--levels") == 1
