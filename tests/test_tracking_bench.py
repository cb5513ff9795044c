"""bench.tracking: a smoke run of its latency part, and its coverage check over 100 simulated runs (slow; the
normal suite runs a 12-run version in tests/test_tracking_faults.py)."""

from __future__ import annotations

import pytest
from scripts import BENCH, load_script


def _bench():
    return load_script(BENCH / "tracking.py", "bench_tracking")


def test_latency_part_runs():
    lat = _bench().latency(duration_s=0.4)
    assert lat["epochs"] == 21 and lat["latency_median_ms"] > 0 and lat["intersect_ms"] > 0


@pytest.mark.slow
def test_coverage_of_the_95_percent_ellipsoids_over_100_runs():
    fig = _bench().coverage(runs=100, duration_s=2.0)
    for which in ("filtered", "smoothed"):
        assert 0.93 <= fig[f"{which}_coverage"] <= 0.97, (which, fig)


def test_its_usage_names_the_module_invocation(capsys):
    with pytest.raises(SystemExit):
        _bench().main(["--help"])
    assert capsys.readouterr().out.startswith("usage: python -m theograph.bench.tracking ")
