"""Live tracking: frames and encoder readings of several stations to a filtered and a smoothed trajectory.

The :class:`Tracker` is fed as things arrive: :meth:`Tracker.add_reading` (every encoder reading of a
station, kept in :attr:`Tracker.readings`, none ever dropped) and :meth:`Tracker.add_frame` (a camera frame:
the target is detected at once, the frame recorded in :attr:`Tracker.frames` whatever happens to it).
:meth:`Tracker.poll` closes the epochs that are ready and returns their estimates.

Epochs.  Frames of different stations whose exposure mid-times lie within ``epoch_tolerance_s`` of the
first one form an epoch (the stations' cameras run at the same rate; a common trigger or time code keeps
them together).  An epoch is closed, oldest first, once every station has delivered its frame and an
encoder reading later than that frame's exposure, or ``max_wait_s`` after its first frame arrived.  Then,
per station with a detection, the encoder angles are interpolated to the exposure time
(:func:`theograph.instruments.interpolate_readings`, with its added uncertainty and the frame's time
uncertainty); readings whose bracket around the exposure is wider than ``max_encoder_gap_s`` are refused.

* two or more stations: the point and its 3x3 covariance by :func:`theograph.intersection.intersect`
  (per-station pixel and reading sigmas of this epoch) enter the motion graph
  (:class:`~theograph.tracking.motion.TrajectoryGraph`) as a point measurement;
* one station: its image point, linearised at the predicted position
  (:func:`~theograph.tracking.motion.pixel_measurement`), constrains the track across that station's ray;
* none: the epoch is a prediction of the motion model.

Every epoch that lacks a station, a detection or an encoder interpolation is *degraded* and says why.

Calibration uncertainty.  Its errors are common to all epochs, so the motion model must not average them
away: the graph gets the measurement covariance only, and each reported position covariance adds
``G Sigma_cal G^T`` with ``G`` the intersection's sensitivity of the point to the calibration at that epoch
(or the nearest intersected epoch, for epochs without an intersection): to first order the filtered and
smoothed points carry the calibration error of the intersections around them, and ``G`` changes slowly
along a trajectory.  Velocities are reported without it.

:meth:`Tracker.finish` closes what is left and runs the batch smoother over the *recorded* data again
(every reading, also those that arrived too late for the live estimate, e.g. after a stall).
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError, TheographError
from theograph.instruments import interpolate_readings
from theograph.intersection import CalibrationCovariance, IntersectionStation, intersect, line_of_sight
from theograph.tracking.detection import Detection, as_detections, isotropic_sigma_px, pick
from theograph.tracking.motion import MotionModel, TrajectoryGraph, pixel_measurement, point_measurement
from theograph.units import ms_from_s

CALIBRATION_MODES = ("propagate", "neglect")
MIN_EPOCH_GAP_S = 1e-3  # epochs closer than this to the previous one add no state (see _close)


@dataclass
class TrackStation:
    """A station of the track: ``instrument`` its calibrated model, ``encoder_sigma_rad`` its encoder noise
    (a number or (sigma_a, sigma_e))."""

    name: str
    instrument: IntersectionStation
    encoder_sigma_rad: float | tuple = 5e-6

    def __post_init__(self):
        if not self.instrument.is_camera:
            raise InputError(f"station {self.name!r}: a tracking station needs a calibrated camera")


@dataclass(frozen=True)
class TrackSettings:
    """``model`` the motion model; ``frame_rate_hz`` the cameras' rate; ``epoch_tolerance_s`` (default 0.4 /
    rate) and ``max_wait_s`` (module docstring); ``interpolation`` 'linear' or 'cubic';
    ``max_encoder_gap_s``; ``calibration`` 'propagate' or 'neglect'; ``calibration_every``: the point's
    sensitivity to the calibration is computed at every so many intersected epochs (it changes slowly; the
    epochs between use the last one); ``target`` the detection to follow."""

    model: MotionModel = field(default_factory=MotionModel)
    frame_rate_hz: float = 50.0
    epoch_tolerance_s: float | None = None
    max_wait_s: float = 0.1
    interpolation: str = "linear"
    max_encoder_gap_s: float = 0.05
    calibration: str = "propagate"
    calibration_every: int = 25
    target: str = "spot"

    def __post_init__(self):
        if not self.frame_rate_hz > 0:
            raise InputError(f"frame_rate_hz must be > 0, got {self.frame_rate_hz!r}")
        if not (isinstance(self.calibration_every, int) and self.calibration_every >= 1):
            raise InputError(f"calibration_every must be an integer >= 1, got {self.calibration_every!r}")
        if self.calibration not in CALIBRATION_MODES:
            raise InputError(f"calibration must be one of {CALIBRATION_MODES}, got {self.calibration!r}")
        if self.interpolation not in ("linear", "cubic"):
            raise InputError(f"interpolation must be 'linear' or 'cubic', got {self.interpolation!r}")
        for n in ("max_wait_s", "max_encoder_gap_s"):
            if not getattr(self, n) > 0:
                raise InputError(f"{n} must be > 0, got {getattr(self, n)!r}")

    @property
    def tolerance_s(self) -> float:
        return 0.4 / self.frame_rate_hz if self.epoch_tolerance_s is None else self.epoch_tolerance_s


@dataclass
class FrameRecord:
    """One frame as received: station, index, exposure mid-time ``t_s``, ``time_sigma_s``, ``arrival_s``;
    ``detection`` (or None) and ``status`` ('detected', 'no target', 'detector failed: ...'); ``epoch`` the
    epoch it went into (-1 until closed)."""

    station: str
    index: int
    t_s: float
    time_sigma_s: float
    arrival_s: float
    detection: Detection | None
    status: str
    epoch: int = -1


@dataclass
class EpochEstimate:
    """One epoch: ``t_s`` (mean exposure time of its frames), ``stations`` whose observations were used,
    ``degraded`` reasons (empty when every station contributed), ``kind`` 'point', 'ray', 'prediction' or
    'skipped' (before the track starts); ``point``/``point_cov`` the intersection (or None); ``state`` (dim,)
    and ``cov`` (dim, dim) from the graph (filtered live), ``cov_calibration`` (3, 3) added to the position
    (or None); ``latency_s`` wall time of closing this epoch; ``frames`` its FrameRecords; ``observations``
    (station, a_rad, e_rad, uv_px) of the stations used."""

    index: int
    t_s: float
    stations: tuple[str, ...]
    degraded: tuple[str, ...]
    kind: str
    point: np.ndarray | None = None
    point_cov: np.ndarray | None = None
    state: np.ndarray | None = None
    cov: np.ndarray | None = None
    cov_calibration: np.ndarray | None = None
    sensitivity: np.ndarray | None = None
    latency_s: float = math.nan
    frames: list = field(default_factory=list)
    observations: list = field(default_factory=list)  # (station, a_rad, e_rad, uv_px (2,)) used

    @property
    def position_cov(self) -> np.ndarray | None:
        """Position covariance (3, 3) m^2 with the calibration part."""
        if self.cov is None:
            return None
        c = self.cov[:3, :3]
        return c + self.cov_calibration if self.cov_calibration is not None else c


@dataclass
class _OpenEpoch:
    t_anchor: float
    first_arrival: float
    frames: dict = field(default_factory=dict)  # station -> FrameRecord
    index: int = -1


class Tracker:
    """The live pipeline (module docstring).  ``calibration_covariance`` is needed with
    ``settings.calibration == 'propagate'``; ``detector(image) -> list`` finds the targets;
    ``on_epoch(estimate)`` is called for every closed epoch; ``clock`` measures latency (wall time)."""

    def __init__(self, stations: list[TrackStation], detector: Callable, settings: TrackSettings | None = None,
                 calibration_covariance: CalibrationCovariance | None = None,
                 on_epoch: Callable[[EpochEstimate], None] | None = None,
                 clock: Callable[[], float] = time.perf_counter):
        self.settings = settings or TrackSettings()
        if not stations:
            raise InputError("a track needs at least one station")
        names = [s.name for s in stations]
        if len(set(names)) != len(names):
            raise InputError(f"station names must be unique, got {names}")
        if self.settings.calibration == "propagate" and calibration_covariance is None:
            raise InputError("calibration='propagate' needs the calibration's covariance (a result file)")
        self.stations = {s.name: s for s in stations}
        self.detector = detector
        self.calibration_covariance = calibration_covariance
        self.on_epoch = on_epoch
        self.clock = clock
        self.readings: dict[str, list] = {n: [] for n in names}
        self._times: dict[str, list[float]] = {n: [] for n in names}
        self._sorted: dict[str, list] = {n: [] for n in names}
        self.out_of_order: dict[str, int] = {n: 0 for n in names}
        self.frames: list[FrameRecord] = []
        self.epochs: list[EpochEstimate] = []
        self.graph = TrajectoryGraph(self.settings.model)
        self._open: list[_OpenEpoch] = []
        self._last_G: np.ndarray | None = None
        self._last_cov_calibration: np.ndarray | None = None  # G Sigma G^T of _last_G
        self._last_arrival: dict[str, float] = {}
        self._intersections = [0]  # intersected epochs so far (every calibration_every-th gets G)

    # ------------------------------------------------------------------ input
    def add_reading(self, station: str, reading) -> None:
        """Record one encoder reading of ``station``.  Every reading is kept in :attr:`readings` as received;
        one whose time repeats an earlier reading's is not used for interpolation (counted in
        :attr:`out_of_order` when it comes late or repeats)."""
        times = self._times[self._station(station)]
        self.readings[station].append(reading)
        t = float(reading.timestamp_s)
        i = bisect.bisect_right(times, t)
        if i < len(times):
            self.out_of_order[station] += 1
        if i and times[i - 1] == t:
            return
        times.insert(i, t)
        self._sorted[station].insert(i, reading)

    def _station(self, name: str) -> str:
        if name not in self.stations:
            raise InputError(f"unknown station {name!r}; the track has {sorted(self.stations)}")
        return name

    def add_frame(self, station: str, frame) -> FrameRecord:
        """Detect the target in ``frame`` and queue it for its epoch; returns its record."""
        self._station(station)
        try:
            found = as_detections(self.detector(frame.image))
            det = pick(found, self.settings.target)
            status = "detected" if det is not None else "no target"
        except TheographError as exc:
            det, status = None, f"detector failed: {exc}"
        rec = FrameRecord(station, int(frame.index), float(frame.t_s), float(frame.time_sigma_s),
                          float(frame.arrival_s), det, status)
        self.frames.append(rec)
        self._last_arrival[station] = max(rec.arrival_s, self._last_arrival.get(station, -math.inf))
        tol = self.settings.tolerance_s
        for ep in self._open:
            if abs(rec.t_s - ep.t_anchor) <= tol and station not in ep.frames:
                ep.frames[station] = rec
                break
        else:
            self._open.append(_OpenEpoch(rec.t_s, rec.arrival_s, {station: rec}))
            self._open.sort(key=lambda e: e.t_anchor)
        return rec

    # ------------------------------------------------------------------ epochs
    def _covered(self, station: str, t_s: float) -> bool:
        times = self._times[station]
        return bool(times) and times[-1] > t_s

    def _ready(self, ep: _OpenEpoch, now_s: float) -> bool:
        wait = self.settings.max_wait_s
        if now_s >= ep.first_arrival + wait:
            return True
        # a station silent for longer than max_wait_s (offline) is not waited for
        if any(s not in ep.frames and now_s - self._last_arrival.get(s, -math.inf) < wait for s in self.stations):
            return False
        return all(r.detection is None or self._covered(s, r.t_s) for s, r in ep.frames.items())

    def poll(self, now_s: float) -> list[EpochEstimate]:
        """Close the epochs that are ready at host time ``now_s`` (oldest first); returns their estimates."""
        out = []
        while self._open and self._ready(self._open[0], now_s):
            ep = self._open.pop(0)
            t0 = self.clock()
            est = self._close(ep, self.graph, True, self._intersections)
            est.latency_s = self.clock() - t0
            self.epochs.append(est)
            out.append(est)
            if self.on_epoch is not None:
                self.on_epoch(est)
        return out

    def _observation(self, station: str, rec: FrameRecord):
        """(a, e, sigma_a, sigma_e) at the frame's exposure, or a reason why there is none."""
        times = self._times[station]
        readings = self._sorted[station]
        i = bisect.bisect_right(times, rec.t_s)
        if i == 0 or i >= len(times):
            return "no encoder reading after the exposure" if i else "no encoder reading before the exposure"
        gap = times[i] - times[i - 1]
        if gap > self.settings.max_encoder_gap_s:
            return f"encoder gap of {gap:.3g} s around the exposure"
        need = 2 if self.settings.interpolation == "linear" else 3
        lo, hi = max(0, i - need), min(len(times), i + need)
        try:
            ia = interpolate_readings(readings[lo:hi], rec.t_s, method=self.settings.interpolation,
                                      encoder_sigma_rad=self.stations[station].encoder_sigma_rad,
                                      time_sigma_s=rec.time_sigma_s)
        except InputError as exc:
            return f"interpolation refused: {exc}"
        return float(ia.a_rad[0]), float(ia.e_rad[0]), float(ia.sigma_a_rad[0]), float(ia.sigma_e_rad[0])

    def _close(self, ep: _OpenEpoch, graph: TrajectoryGraph, live: bool, counter: list) -> EpochEstimate:
        index = len(self.epochs) if live else ep.index
        recs = list(ep.frames.values())
        t = float(np.mean([r.t_s for r in recs]))
        degraded, obs = [], []
        for name in self.stations:
            rec = ep.frames.get(name)
            if rec is None:
                degraded.append(f"{name}: no frame")
                continue
            if live:
                rec.epoch = index
            if rec.detection is None:
                degraded.append(f"{name}: {rec.status}")
                continue
            o = self._observation(name, rec)
            if isinstance(o, str):
                degraded.append(f"{name}: {o}")
                continue
            obs.append((name, rec, o))
        est = EpochEstimate(index, t, tuple(n for n, _, _ in obs), tuple(degraded), "prediction", frames=recs,
                            observations=[(n, o[0], o[1], r.detection.uv_px) for n, r, o in obs])
        model = graph.model
        meas = []
        if len(obs) >= 2:
            est.kind = "point"
            ix = self._intersect(obs, counter)
            if ix is None:
                est.kind = "ray"
                est.degraded += ("the rays do not intersect",)
            else:
                est.point, est.point_cov, est.sensitivity = ix
                meas.append(point_measurement(model, est.point, est.point_cov))
        if est.kind == "ray" or len(obs) == 1:
            est.kind = "ray"
            pred = graph.predict(t)
            if pred is None:
                est.kind = "skipped"
            else:
                for name, rec, (a, e, sa, se) in obs:
                    st = self.stations[name].instrument
                    _, _, r, Jp, Jr = line_of_sight(st, [a], [e], rec.detection.uv_px[None], pred[0][None, :3])
                    C = rec.detection.cov_px2 + Jr[0] @ np.diag([sa * sa, se * se]) @ Jr[0].T
                    meas.append(pixel_measurement(model, Jp[0], r[0], pred[0][:3], C))
        if not obs and not graph.keys:
            est.kind = "skipped"
        gap = t - graph.times[-1] if graph.times else math.inf
        if est.kind != "skipped" and gap < MIN_EPOCH_GAP_S:
            # frames of one exposure split into two epochs (a station back online stamps its frame a few
            # microseconds off): a state that close to the last one makes the motion model singular
            est.kind = "skipped"
            est.degraded += (f"{float(ms_from_s(gap)):.3f} ms after the previous epoch (less than "
                             f"{float(ms_from_s(MIN_EPOCH_GAP_S)):g} ms): not a new state",)
        if est.kind != "skipped":
            if not graph.keys and est.kind != "point":
                est.kind = "skipped"
            else:
                est.state, est.cov = graph.add_epoch(t, meas)
        if est.sensitivity is not None:
            self._last_G = est.sensitivity
            self._last_cov_calibration = None  # made from it when first wanted
        if est.kind != "skipped" and live and self._last_G is not None and self.calibration_covariance is not None:
            if self._last_cov_calibration is None:  # one G Sigma G^T per sensitivity, not per epoch
                G = self._last_G
                self._last_cov_calibration = G @ self.calibration_covariance.matrix @ G.T
            est.cov_calibration = self._last_cov_calibration
        return est

    def _intersect(self, obs, counter: list):
        names = [n for n, _, _ in obs]
        sts = [self.stations[n].instrument for n in names]
        a = np.array([[o[0] for _, _, o in obs]])
        e = np.array([[o[1] for _, _, o in obs]])
        uv = np.array([[r.detection.uv_px for _, r, _ in obs]])
        sig_px = np.array([isotropic_sigma_px(r.detection.cov_px2) for _, r, _ in obs])
        sig_read = np.array([[o[2], o[3]] for _, _, o in obs])
        n_points = counter[0]
        counter[0] += 1
        prop = self.settings.calibration == "propagate" and n_points % self.settings.calibration_every == 0
        ix = intersect(sts, a, e, uv, sigma_px=sig_px, sigma_read_rad=sig_read,
                       calibration="propagate" if prop else "neglect",
                       calibration_covariance=self.calibration_covariance if prop else None,
                       return_sensitivity=prop)
        if not (ix.converged[0] and np.all(np.isfinite(ix.points[0]))):
            return None
        G = ix.sensitivity[0] if prop else None
        return ix.points[0].copy(), ix.cov_measurement[0].copy(), G

    # ------------------------------------------------------------------ the end
    def finish(self) -> TrackResult:
        """Close every open epoch, then smooth the whole recorded track in one batch (module docstring)."""
        self.poll(math.inf)
        graph = TrajectoryGraph(self.settings.model)
        redo, counter = [], [0]
        for est in self.epochs:
            ep = _OpenEpoch(est.t_s, math.nan, {r.station: r for r in est.frames}, est.index)
            redo.append(self._close(ep, graph, False, counter))
        X, C = graph.smooth()
        used = [r for r in redo if r.state is not None]
        for r, x, c in zip(used, X, C):
            r.state, r.cov = x, c
        with_G = [i for i, r in enumerate(redo) if r.sensitivity is not None]
        if self.calibration_covariance is not None and with_G:
            # each smoothed epoch takes the nearest sensitivity in time (the earlier one of a tie)
            t_all = np.array([redo[k].t_s for k in with_G])
            order = np.argsort(t_all, kind="stable")
            t_G = t_all[order]
            t = np.array([r.t_s for r in redo])
            after = np.clip(np.searchsorted(t_G, t, side="left"), 1, len(t_G) - 1) if len(t_G) > 1 else None
            nearest = order[np.zeros(len(t), int) if after is None else
                            np.where(np.abs(t_G[after - 1] - t) <= np.abs(t_G[after] - t), after - 1, after)]
            cov = {}
            for r, j in zip(redo, nearest):
                if r.state is not None:
                    if j not in cov:
                        G = redo[with_G[j]].sensitivity
                        cov[j] = G @ self.calibration_covariance.matrix @ G.T
                    r.cov_calibration = cov[j]
        return TrackResult(self.epochs, redo, self.frames, self.readings, self.settings, self.out_of_order)


@dataclass
class TrackResult:
    """A finished track: ``filtered`` (live, per epoch) and ``smoothed`` (batch over the recorded data) epoch
    estimates in the same order; ``frames`` every frame received; ``readings`` every reading per station."""

    filtered: list[EpochEstimate]
    smoothed: list[EpochEstimate]
    frames: list[FrameRecord]
    readings: dict
    settings: TrackSettings
    out_of_order: dict

    @property
    def degraded(self) -> int:
        return sum(1 for e in self.filtered if e.degraded)

    def arrays(self, which: str = "filtered"):
        """(t (N,), position (N, 3), velocity (N, 3), position covariance (N, 3, 3) with calibration,
        velocity covariance (N, 3, 3)) of the epochs with a state."""
        eps = [e for e in (self.filtered if which == "filtered" else self.smoothed) if e.state is not None]
        if not eps:
            z = np.zeros((0, 3))
            return np.zeros(0), z, z, np.zeros((0, 3, 3)), np.zeros((0, 3, 3))
        return (np.array([e.t_s for e in eps]), np.array([e.state[:3] for e in eps]),
                np.array([e.state[3:6] for e in eps]), np.array([e.position_cov for e in eps]),
                np.array([e.cov[3:6, 3:6] for e in eps]))
