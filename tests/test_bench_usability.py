"""The benchmarks run from any folder once installed (``python -m theograph.bench.<name>``), and one that
misses a target says so in its exit status."""

from __future__ import annotations

import subprocess
import sys

import pytest
import theograph.bench.intersection as bench_intersection
import theograph.bench.startup as bench_startup
import theograph.bench.targets as bench_targets


@pytest.mark.parametrize("name", ["factors", "intersection", "startup", "targets"])
def test_a_benchmark_runs_outside_the_repository(name, tmp_path):
    done = subprocess.run([sys.executable, "-m", f"theograph.bench.{name}", "--help"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "usage:" in done.stdout


def _spot_row(bias, crb_ratio=1.0, fail=0):
    return {"sigma": 1.0, "snr": 20, "n": 200, "centroid": {"bias": bias},
            "gaussian": {"bias": 0.01, "crb_ratio": crb_ratio, "fail": fail}}


@pytest.mark.parametrize("rows, code", [
    ([_spot_row(0.01)], 0),
    ([_spot_row(0.094)], 1),  # centroid bias above 0.05 px
    ([_spot_row(0.01, crb_ratio=1.3)], 1),
    ([_spot_row(0.2, fail=50)], 0),  # too few spots detected: not checked, not missed
])
def test_the_targets_benchmark_exits_1_when_a_target_is_missed(monkeypatch, capsys, rows, code):
    monkeypatch.setattr(bench_targets, "run", lambda trials, seed, sigmas: rows)
    monkeypatch.setattr(bench_targets, "format_table", lambda rows, trials: "")
    assert bench_targets.main(["--quick", "--other-trials", "0"]) == code
    out = capsys.readouterr().out
    assert ("targets missed:" in out) == (code == 1)


def _intersection_result(neglect_1e3, propagate_1e4):
    g = 1000.0  # GTSAM's epochs per second
    return {"gtsam_rate": g, "rows": [
        {"epochs": 1000, "rate": neglect_1e3 * g, "speedup": neglect_1e3, "propagate_rate": None,
         "propagate_speedup": None},
        {"epochs": 10_000, "rate": 100 * g, "speedup": 100.0, "propagate_rate": propagate_1e4 * g,
         "propagate_speedup": propagate_1e4}]}


@pytest.mark.parametrize("neglect, propagate, code", [(31, 11, 0), (29, 11, 1), (31, 9, 1)])
def test_the_intersection_benchmark_exits_1_when_a_target_is_missed(monkeypatch, neglect, propagate, code):
    monkeypatch.setattr(bench_intersection, "run", lambda *a, **k: _intersection_result(neglect, propagate))
    assert bench_intersection.main([]) == code


def test_an_intersection_target_without_its_run_is_not_checked():
    out = _intersection_result(31, 11)
    out["rows"] = out["rows"][:1]
    missed, unchecked = bench_intersection.check_targets(out)
    assert missed == [] and len(unchecked) == 1 and "10000 epochs" in unchecked[0]


def test_the_startup_benchmarks_network_has_50_points(tmp_path):
    from theograph.gama import read_gkf

    path = tmp_path / "network.gkf"
    path.write_text(bench_startup.network_text())
    net = read_gkf(path)
    assert len(net.points) == 50 and net.kinds() == {"direction", "distance"}


@pytest.mark.parametrize("gama, code", [(14.0, 0), (16.0, 1)])
def test_the_startup_benchmark_exits_1_when_a_target_is_missed(monkeypatch, gama, code):
    out = {"--help": (2.0, 0.1, 0.05), "kinds": (4.0, 0.2, 0.05), "gama 50 points": (gama, 0.7, 0.05)}
    monkeypatch.setattr(bench_startup, "run", lambda pairs, against=None: out)
    assert bench_startup.main([]) == code
