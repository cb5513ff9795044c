"""Smoke run of the factor benchmark at a small size: both pipelines solve the same problem to the same
cost, and the table's ratios are the pairs' (no timing targets here: those are the benchmark's)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_factors", ROOT / "bench" / "factors.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_both_pipelines_reach_the_same_cost(capsys):
    rows = _bench().main(["--sizes", "400", "--repeat", "2"])
    (n, ours, theirs, ratio), = rows
    assert n == 400
    assert ours[4] == pytest.approx(theirs[4], rel=1e-9)  # final costs
    assert ours[3] <= theirs[3] <= 10  # iterations: ours does not take a step predicted to gain < tolerance
    assert set(ratio) == {"build", "solve", "cov", "build+solve"} and all(r > 0 for r in ratio.values())
    out = capsys.readouterr().out
    assert "400 |" in out
