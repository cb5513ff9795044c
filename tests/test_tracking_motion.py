"""The motion graph: covariances of the incremental (ISAM2) and batch estimates against Monte-Carlo scatter on
trajectories drawn from the model itself; ISAM2's last state equals the batch smoother's; a single ray
constrains only across itself."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from theograph.errors import InputError
from theograph.tracking.motion import Measurement, MotionModel, TrajectoryGraph, pixel_measurement, point_measurement

K95 = scipy.stats.chi2.ppf(0.95, 3)


def _draw(model, n, dt, rng):
    x = np.zeros(model.dim)
    x[:3] = [100.0, 200.0, 50.0]
    x[3:6] = [30.0, -10.0, 2.0]
    out = [x]
    for _ in range(n - 1):
        x = model.transition(dt) @ x + rng.multivariate_normal(np.zeros(model.dim), model.process_covariance(dt))
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("kind,q", [("cv", 4.0), ("ca", 20.0)])
def test_filtered_and_smoothed_covariances_match_the_scatter(kind, q):
    model = MotionModel(kind, q)
    rng = np.random.default_rng(1)
    C = np.diag([0.02, 0.01, 0.05]) ** 2
    dt, n = 0.02, 60
    inside_f, inside_s, d2_f, d2_s = [], [], [], []
    for _ in range(25):
        truth = _draw(model, n, dt, rng)
        g = TrajectoryGraph(model, prior_sigma_v=100.0, prior_sigma_a=100.0)
        filt = []
        for k in range(n):
            if k % 5 == 4:  # no measurement: a prediction
                meas = []
            else:
                meas = [point_measurement(model, truth[k, :3] + rng.multivariate_normal(np.zeros(3), C), C)]
            filt.append(g.add_epoch(k * dt, meas))
        X, P = g.smooth()
        assert np.allclose(X[-1], filt[-1][0], atol=1e-9) and np.allclose(P[-1], filt[-1][1], rtol=1e-6, atol=1e-12)
        for k in range(10, n):
            ef = filt[k][0][:3] - truth[k, :3]
            es = X[k, :3] - truth[k, :3]
            m_f = ef @ np.linalg.solve(filt[k][1][:3, :3], ef)
            m_s = es @ np.linalg.solve(P[k][:3, :3], es)
            inside_f.append(m_f <= K95)
            inside_s.append(m_s <= K95)
            d2_f.append(m_f)
            d2_s.append(m_s)
    # 1250 correlated samples: loose bounds around 95 % and around E[chi2_3] = 3
    assert 0.90 < np.mean(inside_f) < 0.99 and 0.90 < np.mean(inside_s) < 0.99
    assert 2.3 < np.mean(d2_f) < 3.8 and 2.3 < np.mean(d2_s) < 3.8


def test_a_single_ray_constrains_across_it_only():
    model = MotionModel("cv", 1.0)
    g = TrajectoryGraph(model)
    C = np.eye(3) * 1e-4
    g.add_epoch(0.0, [point_measurement(model, [0.0, 1000.0, 100.0], C)])
    g.add_epoch(0.02, [point_measurement(model, [1.0, 1000.0, 100.0], C)])
    before = g.predict(0.04)[1][:3, :3]
    # a camera looking along +y from 1 km: 10 px per metre across the ray, nothing along it
    J = np.array([[10.0, 0.0, 0.0], [0.0, 0.0, 10.0]])
    x, P = g.add_epoch(0.04, [pixel_measurement(model, J, np.zeros(2), [2.0, 1000.0, 100.0], np.eye(2) * 1e-2)])
    assert P[0, 0] < before[0, 0] and P[2, 2] < before[2, 2]
    assert P[1, 1] == pytest.approx(before[1, 1], rel=1e-6)  # along the ray: nothing learnt


def test_a_track_starts_with_a_point_and_epochs_go_forward():
    model = MotionModel("ca", 1.0)
    g = TrajectoryGraph(model)
    with pytest.raises(InputError, match="starts at an epoch with a point"):
        g.add_epoch(0.0, [Measurement(np.zeros((2, 9)), np.zeros(2), np.eye(2))])
    g.add_epoch(0.0, [point_measurement(model, [0.0, 0.0, 0.0], np.eye(3))])
    with pytest.raises(InputError, match="does not come after"):
        g.add_epoch(0.0, [])
    with pytest.raises(InputError, match="must be one of"):
        MotionModel("jerk", 1.0)
    with pytest.raises(InputError, match="q must be > 0"):
        MotionModel("cv", 0.0)
