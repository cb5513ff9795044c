"""Smoke run of the factor benchmark at a small size: both pipelines solve the same problem to the same
cost, and the table's ratios are the medians of the pairs' (no timing targets here: those are the
benchmark's)."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scripts import BENCH, load_script


def _bench():
    return load_script(BENCH / "factors.py", "bench_factors")


def test_both_pipelines_reach_the_same_cost(capsys, tmp_path):
    rows = _bench().main(["--sizes", "300", "400", "--repeat", "2", "--no-memory", "--plot", str(tmp_path / "s.svg")])
    (n, ours, theirs, ratio, peak) = rows[1]
    assert n == 400
    assert ours[4] == pytest.approx(theirs[4], rel=1e-9)  # final costs
    assert 1 <= ours[3] <= 10 and 1 <= theirs[3] <= 10  # iterations
    assert set(ratio) == {"build", "solve", "cov", "build+solve", "total"}
    assert "400 |" in capsys.readouterr().out
    svg = ET.parse(tmp_path / "s.svg").getroot()
    assert [t.text for t in svg.iter("{http://www.w3.org/2000/svg}text") if t.text in ("build", "solve", "covariance")] \
        == ["build", "solve", "covariance"]


def test_ratios_are_the_median_of_the_pairs(monkeypatch):
    """Times (build, solve, covariance) of three pairs whose best runs come from different pairs: the
    pairs' ratios are 2, 1.5 and 1, whose median is 1.5, where best over best gives 2."""
    bench = _bench()
    warm = (9.0, 9.0, 9.0, 2, 5.0)  # the untimed first pair
    ours = iter([warm, (1.0, 2.0, 3.0, 2, 5.0), (1.0, 3.0, 3.0, 2, 5.0), (1.0, 4.0, 3.0, 2, 5.0)])
    theirs = iter([warm, (1.0, 1.0, 1.0, 3, 5.0), (1.0, 2.0, 2.0, 3, 5.0), (1.0, 4.0, 3.0, 3, 5.0)])
    order = []
    monkeypatch.setattr(bench, "_ours", lambda *a: order.append("ours") or next(ours))
    monkeypatch.setattr(bench, "_gtsam", lambda *a: order.append("gtsam") or next(theirs))
    best_ours, best_theirs, ratio = bench.run(300, repeat=3)
    assert order == ["ours", "gtsam"] + ["ours", "gtsam", "gtsam", "ours", "ours", "gtsam"]
    assert best_ours[1] / best_theirs[1] == 2.0
    assert ratio["solve"] == 1.5
    assert ratio["cov"] == 1.5  # 3/1, 3/2, 3/3
    assert ratio["build+solve"] == pytest.approx(np.median([3 / 2, 4 / 3, 5 / 5]))
    assert ratio["build"] == 1.0
    assert ratio["total"] == pytest.approx(np.median([6 / 3, 7 / 5, 8 / 8]))


def test_growth_is_the_median_of_adjacent_solves(monkeypatch):
    """Per-observation costs at 100 and 1000 observations from three adjacent pairs: ratios 1.5, 2 and
    1.2, median 1.5 (best over best would give 2)."""
    bench = _bench()
    times = {100: [2.0, 1.0, 2.0], 1000: [30.0, 20.0, 24.0]}
    order = []
    monkeypatch.setattr(bench, "ring_network", lambda n, seed: n)
    monkeypatch.setattr(bench, "perturbed", lambda net: (None, None, None))
    monkeypatch.setattr(bench, "_ours", lambda n, *a, covariance: order.append(n) or (0.0, times[n].pop(0), 0.0, 2, 1.0))
    assert bench.growth(100, 1000, repeat=3) == pytest.approx(1.5)
    assert order == [100, 1000, 1000, 100, 100, 1000]


def test_the_factor_benchmark_names_each_missed_target():
    missed_targets = _bench().missed_targets

    good = {"solve": 0.45, "build": 0.9, "build+solve": 0.6, "cov": 0.2}
    assert missed_targets([(10000, None, None, good, None)]) == []
    assert missed_targets([(1000, None, None, dict(good, solve=0.79), None)]) == []
    missed = missed_targets([(1000, None, None, dict(good, solve=1.09), None),
                             (100000, None, None, dict(good, solve=0.54, cov=0.8), None)])
    assert missed == ["1000 observations: solve 1.09x > 0.8x", "100000 observations: solve 0.54x > 0.5x",
                      "100000 observations: cov 0.80x > 0.7x"]


def test_the_factor_benchmark_refuses_a_size_without_points(capsys):
    main = _bench().main

    with pytest.raises(SystemExit) as exc:
        main(["--sizes", "0"])
    assert exc.value.code == 2 and "--sizes must be at least 100" in capsys.readouterr().err
