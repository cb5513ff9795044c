"""A simulated tracking range: three theodolite-cameras following an aircraft, with faults on demand.

:func:`range_scenario` makes the stations (calibrated values, their calibration covariance, and the *true*
instruments: the calibrated values plus one draw of calibration error from that covariance, as a real
calibration is off by its own error), the target's flight path and each station's head motion (the head
aims at where the target was ``servo_lag_s`` ago, plus a slow servo wobble, so the target wanders across the
frame).  :meth:`Scenario.devices` gives each station a :class:`~theograph.instruments.simulated_head.SimulatedHead`
and a :class:`~theograph.instruments.simulated_camera.SimulatedCamera` with the faults asked for;
:func:`run` feeds a :class:`~theograph.tracking.tracker.Tracker` with them in arrival order.

Flight path (world ENU, m): an aircraft at 80 m/s, 600 m to 2 km from the stations, flying straight, then
a level 2 g turn for 6 s while climbing at 6 m/s, then straight again; heading, speed and climb change
smoothly (no step in acceleration).

Latency without a real-time clock: events are handled in arrival order by one simulated processor.  Each
handling takes the CPU time it really took here (``time.thread_time``: on a machine shared with other work
the wall time would count their time too); it starts when the event arrives or when the processor is free,
whichever is later.  An epoch's latency is the time from the arrival of the last frame it uses to
the end of the handling that produced its updated position, so it includes the wait for the encoder
reading after the exposure and any queueing behind earlier work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from theograph.instruments.simulated_camera import SimulatedCamera
from theograph.instruments.simulated_head import SimulatedHead
from theograph.intersection import CalibrationCovariance, IntersectionStation
from theograph.model import camera_parameters
from theograph.model.instrument import readings_for_pixel
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
from theograph.units import rad_from_deg

#: assumed calibration precision (1-sigma) of every station, internal units
CALIBRATION_SIGMAS = {"x": 2e-3, "y": 2e-3, "z": 2e-3, "orientation": 1e-5, "tilt_x": 5e-6, "tilt_y": 5e-6,
                      "index_error": 5e-6, "mount_pitch": 5e-6, "mount_yaw": 5e-6, "focal_px": 0.5}
STATION_XYZ = ((-900.0, -300.0, 2.0), (800.0, -500.0, 1.5), (100.0, 900.0, 3.0))


def flight_path(duration_s: float, dt_s: float = 1e-3, speed_m_s: float = 80.0):
    """The aircraft's true position ``f(t_s (n,)) -> (n, 3)`` m and velocity ``g(t_s) -> (n, 3)`` m/s."""
    t = np.arange(0.0, duration_s + 1.0 + dt_s, dt_s) - 0.5
    g = 9.80665
    omega = math.sqrt(3.0) * g / speed_m_s  # a level 2 g turn: lateral acceleration sqrt(2^2 - 1) g

    def smooth(x):  # 0 -> 1 with continuous slope
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3 - 2 * x)

    t_turn = 0.3 * duration_s
    rate = omega * (smooth((t - t_turn) / 1.0) - smooth((t - t_turn - 6.0) / 1.0))
    heading = np.cumsum(rate) * dt_s + rad_from_deg(20.0)
    climb = 6.0 * (smooth((t - t_turn) / 1.0) - smooth((t - t_turn - 6.0) / 1.0))
    vel = np.stack([speed_m_s * np.sin(heading), speed_m_s * np.cos(heading), climb], axis=1)
    pos = np.cumsum(vel, axis=0) * dt_s + np.array([-700.0, 300.0, 450.0])

    def position(ts):
        ts = np.asarray(ts, float)
        return np.stack([np.interp(ts, t, pos[:, i]) for i in range(3)], axis=-1)

    def velocity(ts):
        ts = np.asarray(ts, float)
        return np.stack([np.interp(ts, t, vel[:, i]) for i in range(3)], axis=-1)

    return position, velocity


@dataclass
class Scenario:
    """Calibrated ``stations`` (what the tracker is given), ``true_stations`` (what the devices simulate),
    ``calibration`` their covariance; ``target`` / ``velocity`` the truth; ``heads`` each station's true raw
    readings ``head(t (n,)) -> (a (n,), e (n,))``; timing and noise of the devices."""

    stations: list[IntersectionStation]
    true_stations: list[IntersectionStation]
    calibration: CalibrationCovariance
    target: object
    velocity: object
    heads: list
    duration_s: float
    fps: float = 50.0
    encoder_rate_hz: float = 200.0
    encoder_sigma_rad: float = 5e-6
    jitter_s: float = 2e-5
    exposure_s: float = 1e-3
    size_px: tuple = (256, 192)
    seed: int = 0
    faults: dict = field(default_factory=dict)

    def detector(self):
        """The spot detector that knows these cameras' noise (photon noise at 1 e-/DN, 2 DN read noise)."""
        from theograph.tracking.detection import make_detector

        return make_detector("spot", method="fit", gain_e_per_dn=1.0, read_noise_dn=2.0)

    def devices(self, faults: dict | None = None):
        """[(name, head, camera)] per station.  ``faults``: station name -> {'drop_rate', 'gaps', 'stalls',
        'offline', 'hidden'} (intervals in seconds of simulated time)."""
        faults = self.faults if faults is None else faults
        out = []
        for j, (st, head) in enumerate(zip(self.true_stations, self.heads)):
            f = faults.get(st.name, {})
            h = SimulatedHead(head, rate_hz=self.encoder_rate_hz, sigma_rad=self.encoder_sigma_rad,
                              duration_s=self.duration_s + 0.1, gaps=f.get("gaps", ()), stalls=f.get("stalls", ()),
                              offline=f.get("offline", ()), seed=self.seed * 100 + 2 * j, name=st.name)
            c = SimulatedCamera(st.station, st.mount, st.camera, head, self.target, distortion=st.distortion,
                                size_px=self.size_px, fps=self.fps, exposure_s=self.exposure_s,
                                duration_s=self.duration_s, drop_rate=f.get("drop_rate", 0.0), jitter_s=self.jitter_s,
                                offline=f.get("offline", ()), hidden=f.get("hidden", ()),
                                seed=self.seed * 100 + 2 * j + 1, name=st.name)
            out.append((st.name, h, c))
        return out


def _calibration_labels(st: IntersectionStation):
    labels, var = [], []
    for n, sd in CALIBRATION_SIGMAS.items():
        owner = (st.name if n in ("x", "y", "z", "orientation", "tilt_x", "tilt_y", "index_error") else
                 st.mount_name if n.startswith("mount_") else st.camera_name)
        labels.append(f"{owner}.{n}")
        var.append(sd * sd)
    return labels, var


def _perturbed(st: IntersectionStation, delta: dict) -> IntersectionStation:
    v = np.concatenate([st.station, st.mount, st.camera])
    labels = st.labels()
    for lab, d in delta.items():
        if lab in labels:
            v[labels.index(lab)] += d
    return IntersectionStation(st.name, v[:15], v[21:], st.distortion, st.camera_name, v[15:21])


def range_scenario(seed: int = 0, duration_s: float = 10.0, *, fps: float = 50.0, servo_lag_s: float = 0.01,
                   wobble_rad: float = 3e-4, focal_px: float = 8000.0, size_px=(256, 192),
                   calibration_error: bool = True) -> Scenario:
    """The three-station range of the module docstring (seeded)."""
    rng = np.random.default_rng(seed)
    w, h = size_px
    cam = camera_parameters({"focal_px": focal_px, "cx_px": (w - 1) / 2, "cy_px": (h - 1) / 2,
                             "k1": 0.02}).values
    stations = []
    for i, (x, y, z) in enumerate(STATION_XYZ):
        ps = theodolite_camera_parameters({
            "x": x, "y": y, "z": z, "orientation": rng.uniform(-math.pi, math.pi),
            "tilt_x": rng.normal(0, 1e-4), "tilt_y": rng.normal(0, 1e-4), "collimation": rng.normal(0, 5e-5),
            "index_error": rng.normal(0, 5e-5), "trunnion_tilt": rng.normal(0, 3e-5),
            "mount_pitch": rng.normal(0, 2e-3), "mount_yaw": rng.normal(0, 2e-3),
            "ecc_x": 0.05, "ecc_y": -0.03, "ecc_z": 0.12})
        st, mt = split_theodolite_camera(ps)
        stations.append(IntersectionStation(f"S{i + 1}", st.values, cam.copy(), "brown", f"cam{i + 1}", mt.values))
    labels, var = [], []
    for st in stations:
        lab, v = _calibration_labels(st)
        labels += lab
        var += v
    cal = CalibrationCovariance(labels, np.diag(var))
    if calibration_error:
        draw = np.sqrt(np.array(var)) * rng.standard_normal(len(var))
        truth = [_perturbed(st, dict(zip(labels, draw))) for st in stations]
    else:
        truth = stations
    position, velocity = flight_path(duration_s)
    grid = np.arange(-0.2, duration_s + 0.4, 2e-3)
    heads = []
    for st in truth:
        n = grid.size
        centre = np.broadcast_to([st.camera[2], st.camera[3]], (n, 2))
        a, e = readings_for_pixel(np.broadcast_to(st.station, (n, 15)), np.broadcast_to(st.mount, (n, 6)),
                                  np.broadcast_to(st.camera, (n, st.camera.size)), position(grid - servo_lag_s),
                                  centre, st.distortion)
        phase = rng.uniform(0, 2 * math.pi, 2)
        a = np.unwrap(a) + wobble_rad * np.sin(2 * math.pi * 0.7 * grid + phase[0])
        e = e + wobble_rad * np.sin(2 * math.pi * 0.45 * grid + phase[1])
        heads.append(_spline_head(grid, a, e))
    return Scenario(stations, truth, cal, position, velocity, heads, duration_s, fps=fps, size_px=tuple(size_px),
                    seed=seed)


def _spline_head(grid, a, e):
    from scipy.interpolate import CubicSpline

    sa, se = CubicSpline(grid, a), CubicSpline(grid, e)

    def head(t):
        t = np.asarray(t, float)
        return sa(t), se(t)

    return head


@dataclass
class RunStats:
    """What :func:`run` measured: ``latency_s`` (per closed epoch, simulated processor, module docstring),
    ``compute_s`` total handling time, ``epochs`` closed, ``events`` handled."""

    latency_s: np.ndarray
    compute_s: float
    epochs: int
    events: int

    @property
    def epochs_per_s(self) -> float:
        return self.epochs / self.compute_s if self.compute_s > 0 else math.inf


def run(tracker, devices, clock=time.thread_time, on_frame=None, progress=None) -> RunStats:
    """Feed ``tracker`` every reading and frame of ``devices`` ([(station, head, camera)]) in arrival order,
    polling after each; returns the latency statistics (module docstring).  ``on_frame(station, frame,
    record)`` sees every frame after the tracker (outside the timed part)."""
    from theograph.progress import counting

    sources = []
    for name, head, cam in devices:
        sources.append((name, head, False))
        sources.append((name, cam, True))
    cam0 = devices[0][2]
    busy_until = -math.inf
    latencies, compute, events, epochs = [], 0.0, 0, 0
    with counting(progress, int(round(cam0.duration_s * cam0.fps)) + 1, "epochs") as bar:
        while True:
            arrivals = [s[1].next_arrival_s() for s in sources]
            i = int(np.argmin(arrivals))
            t_arr = arrivals[i]
            if not math.isfinite(t_arr):
                break
            name, dev, is_camera = sources[i]
            item = dev.read()
            c0 = clock()
            rec = tracker.add_frame(name, item) if is_camera else tracker.add_reading(name, item)
            closed = tracker.poll(t_arr)
            dt = clock() - c0
            if is_camera and on_frame is not None:
                on_frame(name, item, rec)
            compute += dt
            events += 1
            start = max(t_arr, busy_until)
            busy_until = start + dt
            for est in closed:
                epochs += 1
                bar.advance()
                if est.frames:
                    latencies.append(busy_until - max(r.arrival_s for r in est.frames))
        c0 = clock()
        closed = tracker.poll(math.inf)
        compute += clock() - c0
        epochs += len(closed)
        bar.advance(len(closed))
    return RunStats(np.array(latencies), compute, epochs, events)
