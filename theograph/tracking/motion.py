"""A target's motion over epochs as a GTSAM graph: an incremental estimate (ISAM2) and a batch smoother.

State of epoch k: one vector variable ``X(k)`` = [p (3) m, v (3) m/s] (model 'cv': constant velocity,
white-noise acceleration) or [p, v, a (3) m/s^2] (model 'ca': constant acceleration, white-noise jerk),
world frame.  Between epochs ``i`` and ``j = i + 1``, ``dt`` apart: ``x_j = F(dt) x_i + w``, ``w ~ N(0, Q(dt))``
with per-axis ``F`` and ``Q`` of the continuous white-noise model of spectral density ``q`` (m^2/s^3 for
'cv', m^2/s^5 for 'ca'; Bar-Shalom, Li and Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, 2001, sections 6.2-6.3).

Measurements of epoch k are linear in ``X(k)``: an intersected point ``z = p + e``, ``e ~ N(0, C)`` (3x3), or a
single station's image point linearised at the predicted position (:func:`pixel_measurement`), which says
that the point lies on that station's line of sight.

Every factor is GTSAM's own ``LinearContainerFactor`` around a whitened ``JacobianFactor`` (all models here
are linear in the state, so the factor is exact wherever it is evaluated), so no Python code runs inside
``ISAM2.update`` or the batch optimizer.  The first epoch carries a prior: its measurement on the position
and ``prior_sigma_v`` / ``prior_sigma_a`` on velocity and acceleration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError

MODELS = ("cv", "ca")


@dataclass(frozen=True)
class MotionModel:
    """``kind`` 'cv' or 'ca' and its white-noise spectral density ``q`` (module docstring)."""

    kind: str = "cv"
    q: float = 10.0

    def __post_init__(self):
        if self.kind not in MODELS:
            raise InputError(f"motion model must be one of {MODELS}, got {self.kind!r}")
        if not (math.isfinite(self.q) and self.q > 0):
            raise InputError(f"the motion model's spectral density q must be > 0, got {self.q!r}")

    @property
    def order(self) -> int:
        """Number of 3-vectors in the state: 2 (p, v) or 3 (p, v, a)."""
        return 2 if self.kind == "cv" else 3

    @property
    def dim(self) -> int:
        return 3 * self.order

    def transition(self, dt: float) -> np.ndarray:
        """F (dim, dim): x_j = F x_i."""
        if self.kind == "cv":
            f = np.array([[1.0, dt], [0.0, 1.0]])
        else:
            f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        return np.kron(f, np.eye(3))

    def process_covariance(self, dt: float) -> np.ndarray:
        """Q (dim, dim) of the white noise integrated over ``dt``."""
        if self.kind == "cv":
            q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        else:
            q = np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                          [dt**3 / 6, dt**2 / 2, dt]])
        return self.q * np.kron(q, np.eye(3))


def _whiten(cov: np.ndarray) -> np.ndarray:
    """W with W^T W = cov^-1."""
    L = np.linalg.cholesky(0.5 * (cov + cov.T))
    return np.linalg.inv(L)


@dataclass(frozen=True)
class Measurement:
    """A linear measurement ``H x = z + e``, ``e ~ N(0, cov)`` of one epoch's state: ``H`` (m, dim), ``z``
    (m,), ``cov`` (m, m) (units of ``z``)."""

    H: np.ndarray
    z: np.ndarray
    cov: np.ndarray


def point_measurement(model: MotionModel, p_world: np.ndarray, cov_m2: np.ndarray) -> Measurement:
    """An intersected point (3,) m with covariance (3, 3) m^2."""
    H = np.zeros((3, model.dim))
    H[:, :3] = np.eye(3)
    return Measurement(H, np.asarray(p_world, float), np.asarray(cov_m2, float))


def pixel_measurement(model: MotionModel, J_point: np.ndarray, residual: np.ndarray, p0_world: np.ndarray,
                      cov: np.ndarray) -> Measurement:
    """One station's image point (or sighting) linearised at a point ``p0_world`` (3,) m near the target:
    ``r(p) ~ r(p0) + J (p - p0)`` with ``residual`` r(p0) (2,) and ``J_point`` (2, 3) from
    :func:`theograph.intersection.line_of_sight`, ``cov`` (2, 2) of the image point (px^2; readings
    included).  It says the point lies on the line of sight; the error of the linearisation is of second
    order in the distance of ``p0`` from that line over the range."""
    H = np.zeros((2, model.dim))
    H[:, :3] = J_point
    return Measurement(H, J_point @ np.asarray(p0_world, float) - residual, np.asarray(cov, float))


class TrajectoryGraph:
    """The motion graph of one target, built epoch by epoch (:meth:`add_epoch`), estimated incrementally by
    ISAM2 (:attr:`filtered`) and, on demand, by a batch smoother (:meth:`smooth`)."""

    def __init__(self, model: MotionModel, *, prior_sigma_v: float = 300.0, prior_sigma_a: float = 100.0):
        import gtsam

        self.model = model
        self.prior_sigma_v, self.prior_sigma_a = prior_sigma_v, prior_sigma_a
        params = gtsam.ISAM2Params()
        # every factor is linear: nothing ever needs relinearising
        params.relinearizeSkip = 1 << 30
        self.isam = gtsam.ISAM2(params)
        self.graph = gtsam.NonlinearFactorGraph()
        self.times: list[float] = []
        self.keys: list[int] = []
        self._zero = np.zeros(model.dim)

    def key(self, k: int) -> int:
        import gtsam

        return gtsam.symbol("x", k)

    def _factor(self, keys, blocks, b):
        import gtsam

        m = b.size
        unit = gtsam.noiseModel.Unit.Create(m)
        if len(keys) == 1:
            jf = gtsam.JacobianFactor(keys[0], blocks[0], b, unit)
        else:
            jf = gtsam.JacobianFactor(keys[0], blocks[0], keys[1], blocks[1], b, unit)
        lin = gtsam.Values()
        for k in keys:  # linear about zero: the factor's error is exactly ||A x - b||^2
            lin.insert(k, self._zero)
        return gtsam.LinearContainerFactor(jf, lin)

    def predict(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The filtered state (dim,) and covariance (dim, dim) of the last epoch propagated to ``t_s``
        (None before the first epoch)."""
        if not self.keys:
            return None
        x, P = self.filtered_state(len(self.keys) - 1)
        dt = t_s - self.times[-1]
        F = self.model.transition(dt)
        return F @ x, F @ P @ F.T + self.model.process_covariance(dt)

    def filtered_state(self, i: int):
        k = self.keys[i]
        return self.isam.calculateEstimateVector(k), self.isam.marginalCovariance(k)

    def add_epoch(self, t_s: float, measurements: list[Measurement]) -> tuple[np.ndarray, np.ndarray]:
        """Add epoch at ``t_s`` with its measurements (may be empty: a prediction); returns the filtered
        state (dim,) and covariance (dim, dim) of this epoch."""
        import gtsam

        i = len(self.keys)
        if i == 0 and not any(m.H.shape[0] >= 3 for m in measurements):
            raise InputError("a track starts at an epoch with a point (two or more stations)")
        if self.times and not t_s > self.times[-1]:
            raise InputError(f"epoch time {t_s!r} s does not come after the previous {self.times[-1]!r} s")
        key = self.key(i)
        new = gtsam.NonlinearFactorGraph()
        if i == 0:
            sig = [self.prior_sigma_v] * 3 + ([self.prior_sigma_a] * 3 if self.model.order == 3 else [])
            Wp = np.diag(1.0 / np.array(sig))
            H = np.zeros((len(sig), self.model.dim))
            H[:, 3:] = np.eye(len(sig))
            new.add(self._factor([key], [Wp @ H], np.zeros(len(sig))))
            x0 = np.zeros(self.model.dim)
            pt = next(m for m in measurements if m.H.shape[0] >= 3)
            x0[:3] = pt.z
        else:
            dt = t_s - self.times[-1]
            F = self.model.transition(dt)
            W = _whiten(self.model.process_covariance(dt))
            prev = self.keys[-1]
            new.add(self._factor([prev, key], [-W @ F, W], np.zeros(self.model.dim)))
            x0 = F @ self.isam.calculateEstimateVector(prev)
        for m in measurements:
            W = _whiten(m.cov)
            new.add(self._factor([key], [W @ m.H], W @ m.z))
        values = gtsam.Values()
        values.insert(key, x0)
        self.isam.update(new, values)
        self.graph.push_back(new)
        self.keys.append(key)
        self.times.append(float(t_s))
        return self.filtered_state(i)

    def smooth(self):
        """Batch smoother over every epoch: states (N, dim) and covariances (N, dim, dim) from GTSAM's
        Gauss-Newton and ``Marginals`` on the whole graph."""
        import gtsam

        if not self.keys:
            return np.zeros((0, self.model.dim)), np.zeros((0, self.model.dim, self.model.dim))
        initial = self.isam.calculateEstimate()
        params = gtsam.GaussNewtonParams()
        params.setMaxIterations(3)
        values = gtsam.GaussNewtonOptimizer(self.graph, initial, params).optimize()
        marg = gtsam.Marginals(self.graph, values)
        X = np.array([values.atVector(k) for k in self.keys])
        C = np.array([marg.marginalCovariance(k) for k in self.keys])
        return X, C
