"""A track's configuration file (TOML) and the replay of recorded stations through the tracker.

::

    [track]
    motion = "ca"                  # 'cv' (white-noise acceleration) or 'ca' (white-noise jerk)
    q = 50.0                       # spectral density: m^2/s^3 ('cv') or m^2/s^5 ('ca')
    frame_rate_hz = 50.0
    calibration_uncertainty = "propagate"   # or 'neglect'
    interpolation = "linear"       # or 'cubic'
    max_encoder_gap_s = 0.05

    [target]
    detector = "spot"              # 'spot', 'disc', 'ring' or 'aruco'
    id = "7"                       # the ArUco marker to follow ('spot' otherwise)
    dictionary = "DICT_4X4_50"     # ArUco only
    method = "fit"                 # a spot: 'fit' or 'centroid'
    gain_e_per_dn = 1.0            # a spot: the sensor's gain and read noise weight the fit's pixels
    read_noise_dn = 2.0

    [stations.S1]
    calibration = "cal/calibration.json"   # a result file of `theograph calibrate` holding S1
    camera = "C1"                  # the calibrated camera (when the station carries several)
    encoder_log = "S1.log"         # readings in the line format of theograph.instruments.encoder_stream
    encoder_sigma_arcsec = 1.0
    video = "S1.avi"               # a video file or a folder of images
    timestamps = "S1_times.csv"    # exposure start times (theograph.instruments.camera)

A live station names its driver and its camera instead of recordings (:mod:`theograph.tracking.live`)::

    [stations.S2]
    calibration = "cal/calibration.json"
    device = "geocom"              # as `theograph acquire --device`: 'geocom', 'pelco-d', 'ptu' or 'stream'
    port = "/dev/ttyUSB0"          # a serial port or a pyserial URL
    baudrate = 115200              # optional: the driver's default otherwise
    video = 0                      # what OpenCV's VideoCapture opens: a device number, a stream URL, a file
    exposure_s = 0.002

A track's stations are all recorded or all live.  Paths are relative to the configuration file.  A calibration that does not hold the station, or holds it
without a calibrated camera, is refused.  Stations calibrated in different files are independent (their
calibration covariances are joined block-diagonally).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from theograph.errors import InputError
from theograph.files import entries
from theograph.files.toml import TomlDocument
from theograph.intersection import CalibrationCovariance, stations_from_calibration
from theograph.tracking.detection import DETECTORS, make_detector
from theograph.tracking.motion import MODELS, MotionModel
from theograph.tracking.tracker import CALIBRATION_MODES, TrackSettings, TrackStation
from theograph.units import rad_from_arcsec

_TRACK_KEYS = ("motion", "q", "frame_rate_hz", "calibration_uncertainty", "interpolation", "max_encoder_gap_s",
               "max_wait_s")
_TARGET_KEYS = ("detector", "id", "dictionary", "method", "gain_e_per_dn", "read_noise_dn")
_STATION_KEYS = ("calibration", "camera", "encoder_log", "encoder_sigma_arcsec", "video", "timestamps",
                 "exposure_s", "device", "port", "baudrate")
_LIVE_DEVICES = ("geocom", "pelco-d", "ptu", "stream")  # theograph.cli.cmd_acquire.DEVICES


@dataclass
class StationSource:
    """Where a station's data come from: recorded, ``encoder_log`` and ``video`` (file or folder) with
    ``timestamps``; live, the driver ``device`` on ``port`` (``encoder_log`` None) and ``video`` whatever
    OpenCV's VideoCapture opens (device number, stream URL, video file)."""

    name: str
    encoder_log: Path | None
    video: Path | int | str
    timestamps: Path | None
    exposure_s: float
    device: str | None = None
    port: str | None = None
    baudrate: int | None = None

    @property
    def live(self) -> bool:
        return self.device is not None


@dataclass
class TrackConfig:
    settings: TrackSettings
    stations: list[TrackStation]
    calibration: CalibrationCovariance
    detector: object
    sources: list[StationSource]
    path: Path


def _positive(doc, table, key, path, default):
    v = table.get(key, default)
    x = entries.number(doc, v, path + (key,), "")
    if not x > 0:
        raise doc.error(f"expected a positive number, got {v!r}", path + (key,))
    return x


def _path(doc, table, key, path, base, required=True):
    name = entries.string(doc, table, key, path)
    if name is None:
        if required:
            raise doc.error(f"missing key {key!r}", path)
        return None
    p = Path(name)
    p = p if p.is_absolute() else base / p
    if not p.exists():
        raise doc.error(f"{str(p)!r} does not exist", path + (key,))
    return p


def _join(covs: list[CalibrationCovariance]) -> CalibrationCovariance:
    labels = [lab for c in covs for lab in c.labels]
    M = np.zeros((len(labels), len(labels)))
    i = 0
    for c in covs:
        n = len(c.labels)
        M[i:i + n, i:i + n] = c.matrix
        i += n
    return CalibrationCovariance(labels, M)


def load_track_config(path) -> TrackConfig:
    """Read and check a configuration file (module docstring); errors name the file, line and key."""
    from theograph.results import load_calibration

    path = Path(path)
    doc = TomlDocument(path)
    base = path.parent
    data = doc.data
    entries.check_keys(doc, data, ("track", "target", "stations"), ())
    tr = entries.table(doc, data, "track", ()) or {}
    entries.check_keys(doc, tr, _TRACK_KEYS, ("track",))
    p = ("track",)
    model = MotionModel(entries.string(doc, tr, "motion", p, "ca", MODELS), _positive(doc, tr, "q", p, 50.0))
    settings = TrackSettings(
        model, frame_rate_hz=_positive(doc, tr, "frame_rate_hz", p, 50.0),
        calibration=entries.string(doc, tr, "calibration_uncertainty", p, "propagate", CALIBRATION_MODES),
        interpolation=entries.string(doc, tr, "interpolation", p, "linear", ("linear", "cubic")),
        max_encoder_gap_s=_positive(doc, tr, "max_encoder_gap_s", p, 0.05),
        max_wait_s=_positive(doc, tr, "max_wait_s", p, 0.1),
        target="spot")
    tg = entries.table(doc, data, "target", ()) or {}
    entries.check_keys(doc, tg, _TARGET_KEYS, ("target",))
    kind = entries.string(doc, tg, "detector", ("target",), "spot", DETECTORS)
    options = {}
    if kind == "aruco":
        if "id" not in tg:
            raise doc.error("an ArUco target needs the 'id' of its marker", ("target",))
        options["dictionary"] = entries.string(doc, tg, "dictionary", ("target",), "DICT_4X4_50")
        target = str(tg["id"])
    else:
        target = "spot"
        if kind == "spot":
            options["method"] = entries.string(doc, tg, "method", ("target",), "fit", ("centroid", "fit"))
            if "gain_e_per_dn" in tg:
                options["gain_e_per_dn"] = _positive(doc, tg, "gain_e_per_dn", ("target",), None)
                options["read_noise_dn"] = entries.number(doc, tg.get("read_noise_dn", 0.0),
                                                          ("target", "read_noise_dn"), "")
    try:
        detector = make_detector(kind, **options)
    except InputError as exc:
        raise doc.error(str(exc), ("target",)) from None
    settings = TrackSettings(**{**settings.__dict__, "target": target})
    sts = entries.table(doc, data, "stations", (), required=True)
    if not sts:
        raise doc.error("no stations", ("stations",))
    stations, sources, covs, seen = [], [], [], {}
    for name, t in sts.items():
        sp = ("stations", name)
        if not isinstance(t, dict):
            raise doc.error(f"expected a table, got {t!r}", sp)
        entries.check_keys(doc, t, _STATION_KEYS, sp)
        cal_path = _path(doc, t, "calibration", sp, base)
        cal = seen.get(cal_path)
        if cal is None:
            cal = seen[cal_path] = load_calibration(cal_path)
            covs.append(CalibrationCovariance.from_blocks(cal.covariance))
        cam = entries.string(doc, t, "camera", sp)
        try:
            (inst,), _ = stations_from_calibration(cal, [name], {name: cam} if cam else None)
            sigma = float(rad_from_arcsec(_positive(doc, t, "encoder_sigma_arcsec", sp, 1.0)))
            stations.append(TrackStation(name, inst, sigma))
        except InputError as exc:
            raise doc.error(str(exc), sp + ("calibration",)) from None
        exposure_s = entries.number(doc, t.get("exposure_s", 0.0), sp + ("exposure_s",), "")
        if "device" in t:
            sources.append(_live_source(doc, t, name, sp, base, exposure_s))
        else:
            for key in ("port", "baudrate"):
                if key in t:
                    raise doc.error(f"{key!r} is for a live station (with 'device')", sp + (key,))
            sources.append(StationSource(name, _path(doc, t, "encoder_log", sp, base),
                                         _path(doc, t, "video", sp, base),
                                         _path(doc, t, "timestamps", sp, base, required=False), exposure_s))
        if sources[-1].live != sources[0].live:
            raise doc.error("a track's stations are all recorded (encoder_log) or all live (device)", sp)
    return TrackConfig(settings, stations, _join(covs), detector, sources, path)


def _live_source(doc, t, name, sp, base, exposure_s) -> StationSource:
    device = entries.string(doc, t, "device", sp, None, _LIVE_DEVICES)
    for key in ("encoder_log", "timestamps"):
        if key in t:
            raise doc.error(f"{key!r} is for a recorded station, not a live one (with 'device')", sp + (key,))
    port = entries.string(doc, t, "port", sp)
    if port is None:
        raise doc.error("a live station needs the 'port' of its driver", sp)
    baudrate = t.get("baudrate")
    if baudrate is not None and not (isinstance(baudrate, int) and not isinstance(baudrate, bool) and baudrate > 0):
        raise doc.error(f"expected a positive integer, got {baudrate!r}", sp + ("baudrate",))
    video = t.get("video")
    if isinstance(video, bool) or not isinstance(video, (int, str)):
        raise doc.error(f"a live station needs its 'video': a device number, a stream URL or a video file, got "
                        f"{video!r}", sp + ("video",))
    if isinstance(video, str) and "://" not in video and not video.isdigit():
        p = Path(video)
        video = p if p.is_absolute() else base / p  # a file; VideoCamera refuses what it cannot open
    return StationSource(name, None, video, None, exposure_s, device, port, baudrate)


def replay(config: TrackConfig, tracker, on_frame=None, progress=None) -> int:
    """Feed the recorded readings and frames of every station to ``tracker`` in time order (a frame at its
    exposure mid-time plus half its exposure, a reading at its time), polling as it goes; returns the
    number of frames.  ``on_frame(station, frame, record)`` sees each frame."""
    import dataclasses
    import heapq

    from theograph.instruments import read_encoder_log
    from theograph.instruments.camera import EndOfSource, VideoCamera
    from theograph.progress import counting

    cams, heap = {}, []
    for s in config.sources:
        for r in read_encoder_log(s.encoder_log):
            heap.append((r.timestamp_s, 0, s.name, r))
        cams[s.name] = VideoCamera(s.video, timestamps=s.timestamps, exposure_s=s.exposure_s)
    n_readings = len(heap)
    heapq.heapify(heap)
    n_frames = 0
    order = 0

    def push_frame(name):
        nonlocal order
        try:
            f = cams[name].read()
        except EndOfSource:
            return
        order += 1
        t_arrival = f.t_s + 0.5 * f.exposure_s  # recorded: it "arrives" when its exposure ends
        heapq.heappush(heap, (t_arrival, 1, name, (order, dataclasses.replace(f, arrival_s=t_arrival))))

    for name in cams:
        push_frame(name)
    try:
        with counting(progress, n_readings, "readings replayed") as bar:
            while heap:
                t, kind, name, item = heapq.heappop(heap)
                if kind == 0:
                    tracker.add_reading(name, item)
                    bar.advance()
                else:
                    rec = tracker.add_frame(name, item[1])
                    if on_frame is not None:
                        on_frame(name, item[1], rec)
                    n_frames += 1
                    push_frame(name)
                tracker.poll(t)
    finally:
        for c in cams.values():
            c.close()
    return n_frames
