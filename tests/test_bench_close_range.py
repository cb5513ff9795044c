"""Smoke run of the close-range benchmark at a small size: theograph's free-image factor and GTSAM's
GenericProjectionFactorCal3DS2 solve the same bundle to the same cost, and the full adjustment gives every
statistic (no timing targets here: those are the benchmark's)."""

import pytest
from scripts import BENCH, load_script


def test_both_pipelines_reach_the_same_cost_and_the_full_adjustment_its_statistics(capsys):
    bench = load_script(BENCH / "close_range.py", "bench_close_range")
    ours, theirs, ratio, full = bench.main(["--images", "12", "--points", "40", "--repeat", "1", "--dense-images", "6"])
    assert ours[2] == pytest.approx(theirs[2], rel=1e-9)  # final costs
    assert 1 <= ours[3] <= 10 and 1 <= theirs[3] <= 10 and ratio > 0
    assert full["observations"] == 480 and full["unknowns"] == 12 * 6 + 40 * 3 + 7
    assert 0.8 < full["sigma0"] < 1.2 and 0 < full["min_redundancy"] < 1
    assert "480 image observations" in capsys.readouterr().out
