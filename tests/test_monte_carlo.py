"""Reported sigmas against the empirical scatter of re-solved noisy copies (small in CI, large marked slow)."""

import copy

import numpy as np
import pytest
from test_solver import calibration_problem

from theograph.simulate.single_station import single_station
from theograph.solver import SolverSettings, solve

LABELS = ("S1.x", "S1.y", "S1.z", "S1.orientation", "S1/C1.mount_pitch", "S1/C1.mount_yaw", "S1/C1.mount_roll",
          "C1.focal_px", "C1.cx_px", "C1.cy_px", "C1.k1")


def scatter_vs_sigma(trials: int, seed: int = 0):
    # A 2500 px lens: with a long lens (6000 px over 1280 px) the principal point and the mount angles are
    # separated only through distortion and perspective at the percent level, the problem is no longer
    # linear over its own error ellipsoid, and no first-order sigma describes the scatter.
    base = single_station(seed=seed, face_right=True, sigma_px=0.5, camera={"focal_px": 2500.0, "k1": -0.1})
    rng = np.random.default_rng(1234)
    est, sig = [], []
    for _ in range(trials):
        sc = copy.copy(base)
        sc.uv = base.uv_true + rng.normal(0.0, base.sigma_px, base.uv_true.shape)
        res = solve(calibration_problem(sc), SolverSettings(check_observability=False))
        est.append([res.estimate(lab) for lab in LABELS])
        sig.append([res.sigma(lab) for lab in LABELS])
    est, sig = np.array(est), np.array(sig)
    source = {"S1": base.station, "S1/C1": base.mount, "C1": base.camera}
    truth = np.array([source[lab.rpartition(".")[0]][lab.rpartition(".")[2]] for lab in LABELS])
    rms = np.sqrt(np.mean((est - truth) ** 2, axis=0))
    return rms / sig.mean(axis=0), (est.mean(axis=0) - truth) / sig.mean(axis=0)


def test_reported_sigmas_match_scatter_small():
    ratio, bias = scatter_vs_sigma(40)
    # 40 trials: the sampling error of an RMS is ~11 %, so allow 35 %
    assert np.all(np.abs(ratio - 1.0) < 0.35), dict(zip(LABELS, np.round(ratio, 3)))
    assert np.all(np.abs(bias) < 0.6)


@pytest.mark.slow
def test_reported_sigmas_match_scatter_within_15_percent():
    ratio, bias = scatter_vs_sigma(500)
    assert np.all(np.abs(ratio - 1.0) < 0.15), dict(zip(LABELS, np.round(ratio, 3)))
    assert np.all(np.abs(bias) < 0.2)
