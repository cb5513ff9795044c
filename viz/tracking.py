"""A live track in rerun: stations, the rays of the current epoch, the trajectory and its confidence
ellipsoids on the ``time`` timeline (seconds of the encoder clock), and each camera's frames with the
detection, as the epochs close.  Live to a viewer (``spawn``), to an ``.rrd`` file, or both.

The file is written under a hidden partial name next to ``rrd_path`` and renamed when the recorder is
closed without an error, so a failed run leaves no half-written recording.
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
from theograph.viz import colors as C
from theograph.viz.geometry import confidence_ellipsoids
from theograph.viz.layers import part
from theograph.viz.recording import APPLICATION_ID

from theograph.errors import TheographError
from theograph.files.output import check_target
from theograph.intersection import line_of_sight
from theograph.units import mm_from_m


class TrackRecorder:
    """Logs a :class:`~theograph.tracking.tracker.Tracker`'s epochs (:meth:`epoch`, usable as its
    ``on_epoch``) and frames (:meth:`frame`, every ``frame_every``-th per station).  ``stations``:
    {name: IntersectionStation}; ``confidence`` of the ellipsoids."""

    def __init__(self, stations: dict, *, rrd_path=None, spawn: bool = False, frame_every: int = 5,
                 confidence: float = 0.95, path_every: int = 25):
        self.stations = stations
        self.confidence = confidence
        self.frame_every = max(1, int(frame_every))
        self.path_every = max(1, int(path_every))
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()))
        self.rrd_path = None if rrd_path is None else Path(rrd_path)
        self._partial = None
        sinks = []
        if self.rrd_path is not None:
            check_target(self.rrd_path, "--rrd", create=True)
            self._partial = self.rrd_path.with_name(f".{self.rrd_path.name}.partial")
            sinks.append(rr.FileSink(str(self._partial)))
        if spawn:
            try:
                rr.spawn(connect=False)
            except Exception as exc:  # rerun raises its own kinds when the viewer cannot start
                raise TheographError(f"cannot start the rerun viewer for --spawn: {exc}") from None
            sinks.append(rr.GrpcSink())
        if sinks:
            self.rec.set_sinks(*sinks)
        self._path: list[np.ndarray] = []
        self._frames: dict[str, int] = {}
        self._log_stations()

    def _time(self, t_s: float):
        self.rec.set_time("time", duration=float(t_s))

    def _log_stations(self):
        names = list(self.stations)
        xyz = np.array([self.stations[n].station[:3] for n in names])
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("world/stations", rr.Points3D(xyz, labels=names, colors=C.STATION, radii=2.0), static=True)

    def frame(self, station: str, frame, record) -> None:
        """Log ``frame`` (a :class:`~theograph.instruments.camera.Frame`) with its detection ``record``."""
        k = self._frames.get(station, 0)
        self._frames[station] = k + 1
        if k % self.frame_every:
            return
        self._time(frame.t_s)
        base = f"camera/{part(station)}"
        self.rec.log(f"{base}/image", rr.Image(np.asarray(frame.image)))
        if record.detection is not None:
            self.rec.log(f"{base}/detection", rr.Points2D([record.detection.uv_px], radii=3.0,
                                                          colors=[[255, 60, 60]], labels=[record.detection.target]))
        else:
            self.rec.log(f"{base}/detection", rr.Clear(recursive=False))

    def epoch(self, est) -> None:
        """Log one closed epoch (its rays, position, ellipsoid, sigma and degraded flag)."""
        if est.state is None:
            return
        self._time(est.t_s)
        p = est.state[:3]
        strips = []
        for name, a, e, uv in est.observations:
            o, d, _, _, _ = line_of_sight(self.stations[name], [a], [e], np.asarray(uv)[None], p[None])
            reach = float(np.dot(p - o[0], d[0])) * 1.05
            strips.append(np.stack([o[0], o[0] + reach * d[0]]))
        self.rec.log("world/rays", rr.LineStrips3D(strips, radii=0.3, colors=C.RAY) if strips else rr.Clear(recursive=False))
        color = [230, 160, 40] if est.degraded else [60, 200, 90]
        self.rec.log("world/track/position", rr.Points3D([p], radii=1.5, colors=[color]))
        cov = est.position_cov
        half, quat, smax = confidence_ellipsoids(cov[None], self.confidence)
        self.rec.log("world/track/ellipsoid", rr.Ellipsoids3D(centers=[p], half_sizes=half, quaternions=quat,
                                                              colors=[color]))
        self.rec.log("track/sigma_max_mm", rr.Scalars(float(mm_from_m(smax[0]))))
        self.rec.log("track/stations_used", rr.Scalars(float(len(est.stations))))
        self._path.append(p.copy())
        if len(self._path) % self.path_every == 1:
            self.rec.log("world/track/path", rr.LineStrips3D([np.array(self._path)], radii=0.4))

    def smoothed(self, result) -> None:
        """The smoothed trajectory: a static path and its ellipsoids on the timeline."""
        t, p, _, cov, _ = result.arrays("smoothed")
        if not len(t):
            return
        self.rec.log("world/smoothed/path", rr.LineStrips3D([p], radii=0.4, colors=[[120, 90, 230]]), static=True)
        half, quat, _ = confidence_ellipsoids(cov, self.confidence)
        self.rec.send_columns("world/smoothed/ellipsoid", indexes=[rr.TimeColumn("time", duration=t)],
                              columns=rr.Ellipsoids3D.columns(centers=p, half_sizes=half, quaternions=quat))

    def close(self, ok: bool = True) -> Path | None:
        """Flush and finish; the .rrd appears under its name only when ``ok``."""
        self.rec.flush()
        self.rec.disconnect()
        if self._partial is None:
            return None
        if ok and self._partial.exists():
            os.replace(self._partial, self.rrd_path)
            return self.rrd_path
        self._partial.unlink(missing_ok=True)
        return None
