"""Live stations: encoder drivers and cameras read by one thread each, feeding a :class:`Tracker`.

:func:`run_live` opens every station's driver and camera (one that cannot be opened ends the run before it
starts, naming it), then reads each driver with :func:`theograph.instruments.record_stream` and each camera
with :meth:`VideoCamera.read` in threads of their own.  The threads only read and queue; the calling thread
hands every reading and frame to the tracker in the order they were queued and polls it, so the tracker
is used from one thread.  The run ends after ``duration_s`` seconds, on Ctrl-C, or when every camera has
ended; then the threads stop and what they queued is handed over as well: no reading received is lost
(the tracker keeps them all, :attr:`Tracker.readings`).

One clock: the drivers stamp their readings with the host's ``time.time`` and the cameras stamp frames on
the same clock (:class:`~theograph.instruments.camera.VideoCamera`).  A video *file* plays as a camera
triggered at the file's frame rate from the start of the run plus ``lead_s`` (so that the encoders have
readings before the first exposure): frame k's exposure is centred on ``t0 + k / fps``, and it is handed
over once its exposure has ended on the host clock.  All files of a track thus expose together, whatever the
machine's speed.

A driver that stalls or is unplugged gives no readings for a while: the epochs around that time lack the
encoder reading after (or around) their exposure and are marked degraded by the tracker; the driver is
waited for as :func:`record_stream` does, up to ``max_gap_s`` seconds, after which its thread ends (the
station's later epochs are degraded) and the reason is reported in :attr:`LiveStats.ended`.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from theograph.errors import TheographError


@dataclass
class LiveStats:
    """What a live run saw: ``readings`` and ``frames`` per station, the encoder ``gaps`` per station
    (:class:`~theograph.instruments.recorder.Gap`), ``ended`` why a source stopped before the run did
    ((station, reason) pairs), ``interrupted`` (Ctrl-C) and the run's length ``elapsed_s`` [s]."""

    readings: dict = field(default_factory=dict)
    frames: dict = field(default_factory=dict)
    gaps: dict = field(default_factory=dict)
    ended: list = field(default_factory=list)
    interrupted: bool = False
    elapsed_s: float = 0.0


class _Stopped(Exception):
    """Raised inside a reader thread to end :func:`record_stream` when the run stops."""


class _Stoppable:
    """The driver, with reads refused once ``stop`` is set (``record_stream`` lets the exception through)."""

    def __init__(self, driver, stop: threading.Event):
        self._driver, self._stop = driver, stop

    def read(self):
        if self._stop.is_set():
            raise _Stopped
        return self._driver.read()

    def __getattr__(self, name):
        return getattr(self._driver, name)


def _encoder_thread(name, driver, events, stop, max_gap_s):
    from theograph.instruments import record_stream

    try:
        rec = record_stream(_Stoppable(driver, stop), duration_s=math.inf, max_gap_s=max_gap_s,
                            callback=lambda r: events.put(("reading", name, r)),
                            on_gap=lambda g: events.put(("gap", name, g)))
        if rec.stopped_early:
            events.put(("ended", name, f"encoder: {rec.stop_reason}"))
    except _Stopped:
        pass
    except Exception as exc:  # noqa: BLE001 - handed to the main thread, raised there
        events.put(("error", name, exc))


def _camera_thread(name, camera, events, stop, clock):
    from theograph.instruments.camera import CameraUnavailable, EndOfSource

    try:
        while not stop.is_set():
            try:
                f = camera.read()
            except EndOfSource:
                events.put(("ended", name, "camera: end of the video"))
                return
            except CameraUnavailable as exc:
                events.put(("ended", name, f"camera: {exc}"))
                return
            if camera.kind == "file":
                due = f.t_s + 0.5 * f.exposure_s  # a file plays as a triggered camera: its exposure ends
                while not stop.is_set() and clock() < due:
                    stop.wait(min(0.05, max(0.0, due - clock())))
                if stop.is_set():
                    return
                f = dataclasses.replace(f, arrival_s=max(due, clock()))
            events.put(("frame", name, f))
    except Exception as exc:  # noqa: BLE001 - handed to the main thread, raised there
        events.put(("error", name, exc))


def run_live(config, tracker, open_driver: Callable, *, duration_s: float | None = None, max_gap_s: float = 30.0,
             lead_s: float = 0.3, clock: Callable[[], float] = time.time, on_frame=None,
             progress=None) -> LiveStats:
    """Track the live stations of ``config`` (:class:`~theograph.tracking.config.TrackConfig`, every source
    live) with ``tracker`` until ``duration_s`` seconds have passed (None: until Ctrl-C or every camera
    ended).  ``open_driver(device, port, baudrate=..., clock=...)`` opens a driver
    (:func:`theograph.cli.cmd_acquire.open_driver`).  ``on_frame(station, frame, record)`` sees each frame.
    Raises the driver's or camera's error (``InstrumentDisconnected``, ``CameraUnavailable``) when one
    cannot be opened, before anything is read."""
    from theograph.instruments.camera import VideoCamera
    from theograph.progress import counting

    drivers, cameras, threads = {}, {}, []
    events: queue.Queue = queue.Queue()
    stop = threading.Event()
    stats = LiveStats()
    names = [s.name for s in config.sources]
    for n in names:
        stats.readings[n], stats.frames[n], stats.gaps[n] = 0, 0, []
    try:
        for s in config.sources:
            drivers[s.name] = open_driver(s.device, s.port, baudrate=s.baudrate, clock=clock)
        t_start = clock()
        t0 = t_start + lead_s
        for s in config.sources:
            cameras[s.name] = VideoCamera(s.video, exposure_s=s.exposure_s, t0_s=t0, clock=clock)
        for n in names:
            threads.append(threading.Thread(target=_encoder_thread, name=f"encoder {n}", daemon=True,
                                            args=(n, drivers[n], events, stop, max_gap_s)))
        for n in names:
            threads.append(threading.Thread(target=_camera_thread, name=f"camera {n}", daemon=True,
                                            args=(n, cameras[n], events, stop, clock)))
        for th in threads:
            th.start()
        failure = None
        cameras_left = set(names)
        total = 0 if duration_s is None else max(1, int(duration_s * config.settings.frame_rate_hz))

        def handle(kind, name, item, bar):
            nonlocal failure
            if kind == "reading":
                tracker.add_reading(name, item)
                stats.readings[name] += 1
            elif kind == "frame":
                rec = tracker.add_frame(name, item)
                stats.frames[name] += 1
                if on_frame is not None:
                    on_frame(name, item, rec)
                if name == names[0]:
                    bar.advance()
            elif kind == "gap":
                stats.gaps[name].append(item)
            elif kind == "ended":
                stats.ended.append((name, item))
                if item.startswith("camera"):
                    cameras_left.discard(name)
            elif failure is None:
                failure = item

        with counting(progress, total, "frames tracked live") as bar:
            try:
                while failure is None and cameras_left and (duration_s is None or clock() - t_start < duration_s):
                    try:
                        handle(*events.get(timeout=0.02), bar)
                    except queue.Empty:
                        pass
                    tracker.poll(clock())
            except KeyboardInterrupt:
                stats.interrupted = True
            stop.set()
            for th in threads:
                th.join(timeout=5.0)
            while True:
                try:
                    handle(*events.get_nowait(), bar)
                except queue.Empty:
                    break
            tracker.poll(clock())
        stats.elapsed_s = clock() - t_start
        if failure is not None:
            if isinstance(failure, TheographError):
                raise failure
            raise RuntimeError(f"a reader thread failed: {type(failure).__name__}: {failure}") from failure
    finally:
        stop.set()
        for c in cameras.values():
            c.close()
        for d in drivers.values():
            d.close()
    return stats
