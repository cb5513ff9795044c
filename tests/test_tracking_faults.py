"""The whole tracking chain on simulated devices, with faults: dropped frames, an encoder gap, the target lost
in one station, a station offline and back, a stalled encoder driver.  The track goes on, marks the degraded
epochs with their reasons, and loses no reading or frame that was received."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from theograph.tracking.motion import MotionModel
from theograph.tracking.output import figures
from theograph.tracking.simulation import range_scenario, run
from theograph.tracking.tracker import Tracker, TrackSettings, TrackStation

FAULTS = {"S1": {"drop_rate": 0.1, "gaps": [(0.6, 0.68)]},
          "S2": {"hidden": [(1.0, 1.4)], "stalls": [(2.2, 2.4)]},
          "S3": {"offline": [(1.2, 1.8)]}}


def _track(seed, duration, faults=None, model=("ca", 50.0)):
    sc = range_scenario(seed=seed, duration_s=duration)
    tr = Tracker([TrackStation(s.name, s, sc.encoder_sigma_rad) for s in sc.stations], sc.detector(),
                 TrackSettings(MotionModel(*model), frame_rate_hz=sc.fps), sc.calibration)
    devices = sc.devices(faults or {})
    stats = run(tr, devices)
    return sc, devices, tr, tr.finish(), stats


@pytest.fixture(scope="module")
def faulty():
    return _track(3, 2.8, FAULTS)


def _reasons(result, t0, t1, which="filtered"):
    eps = [e for e in (result.filtered if which == "filtered" else result.smoothed) if t0 <= e.t_s < t1]
    return eps, [r for e in eps for r in e.degraded]


def test_the_track_goes_on_through_every_fault(faulty):
    sc, _, _, res, _ = faulty
    tracked = [e for e in res.filtered if e.state is not None]
    assert len(tracked) >= len(res.filtered) - 2  # only the first epoch(s), before the track starts
    t, p, _, C, _ = res.arrays("filtered")
    err = p - sc.target(t)
    m = np.einsum("ni,nij,nj->n", err, np.linalg.inv(C), err)
    assert np.max(np.sqrt(np.sum(err ** 2, axis=1))) < 0.3
    assert np.mean(m <= scipy.stats.chi2.ppf(0.95, 3)) > 0.7


def test_degraded_epochs_say_why(faulty):
    _, _, _, res, _ = faulty
    assert any("S1: no frame" in r for e in res.filtered for r in e.degraded)  # dropped frames
    _, r = _reasons(res, 0.6, 0.66)
    assert any(x.startswith("S1: encoder gap") for x in r)
    eps, r = _reasons(res, 1.02, 1.38)
    assert sum("S2: no target" in x for x in r) == len(eps)
    eps, r = _reasons(res, 1.22, 1.78)
    assert sum("S3: no frame" in x for x in r) == len(eps)
    # S2 lost and S3 offline together: one station left, its ray constrains the track
    eps, _ = _reasons(res, 1.22, 1.38)
    assert eps and all(e.kind in ("ray", "prediction") for e in eps) and any(e.kind == "ray" for e in eps)
    # S3 back: whole epochs again
    eps, r = _reasons(res, 1.9, 2.1)
    assert any(e.stations == ("S1", "S2", "S3") for e in eps)
    # the stalled driver: no live interpolation then, but its late readings serve the smoother
    eps, r = _reasons(res, 2.22, 2.3)
    assert any("S2: no encoder reading after the exposure" in x for x in r)
    eps_s, _ = _reasons(res, 2.22, 2.3, "smoothed")
    assert any("S2" in e.stations for e in eps_s)
    # before the first fault only S1's dropped frames degrade epochs
    assert all(e.degraded == ("S1: no frame",) for e in _reasons(res, 0.1, 0.55)[0] if e.degraded)


def test_no_received_reading_or_frame_is_lost(faulty):
    _, devices, tr, res, _ = faulty
    for name, head, cam in devices:
        delivered = [seq for seq, _, status in head.log if status == "delivered"]
        assert sorted(r.seq for r in res.readings[name]) == delivered
        frames = [f.index for f in res.frames if f.station == name]
        assert frames == [t.index for t in cam.log if t.status == "delivered"]
    assert all(f.epoch >= 0 for f in res.frames)  # every frame went into an epoch


def test_smoothed_is_better_than_filtered_and_both_cover():
    sc, _, _, res, stats = _track(5, 2.0)
    fig = figures(res, sc.target)
    assert fig["smoothed_rms_error_m"] <= fig["filtered_rms_error_m"] * 1.05
    assert fig["degraded_epochs"] <= 1
    assert stats.epochs - 1 <= len(stats.latency_s) <= stats.epochs and np.all(stats.latency_s > 0)


def test_coverage_of_the_95_percent_ellipsoids_small():
    """The small version of bench.tracking's 100-run check: 12 short runs, loose bounds."""
    k95 = scipy.stats.chi2.ppf(0.95, 3)
    inside = {"filtered": [], "smoothed": []}
    for seed in range(12):
        sc, _, _, res, _ = _track(100 + seed, 0.5)
        for which in inside:
            t, p, _, C, _ = res.arrays(which)
            err = p - sc.target(t)
            inside[which] += list(np.einsum("ni,nij,nj->n", err, np.linalg.inv(C), err) <= k95)
    for which, v in inside.items():
        assert 0.75 < np.mean(v) <= 1.0, which
