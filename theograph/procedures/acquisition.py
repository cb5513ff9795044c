"""Recording acquisition sessions into the project's observation files.

A session is what one station recorded: timestamped encoder readings (every reading a driver returned, gaps
reported, nothing filled in), camera exposures with the image points measured in them, and telescope
sightings.  :class:`Session` holds them; :meth:`Session.write` writes a directory

==================  ====================================================================================
``readings.csv``    every encoder reading: ``t_s, a_deg, e_deg, face, seq, window_s, cross_incline_arcsec,
                    length_incline_arcsec, source, flags`` (``flags``: what the device said about the
                    reading, space-separated, e.g. ``TMC_ACCURACY_GUARANTEE``; read back by
                    :func:`read_readings_csv`)
``exposures.csv``   one row per exposure: ``image, t_s``, the readings interpolated to ``t_s`` with their
                    1-sigma (``sigma_*``: total, ``added_sigma_*``: the interpolation's part), the rates,
                    ``face``, ``n_points``, ``status`` (``ok`` or why it was not used)
``images.csv``      project image observations (docs/project-format.md, read by
                    :func:`theograph.kinds.read_file`): ``station, image, point, a_deg,
                    e_deg, u_px, v_px, sigma_u_px, sigma_v_px, sigma_a_arcsec, sigma_e_arcsec, face`` --
                    the readings are the interpolated ones and ``sigma_a/e`` their total sigma, which the
                    projection factors propagate into the pixel covariance (``reading_sigma_rad``)
``sightings.csv``   project sighting observations: ``station, point, a_deg, e_deg, sigma_a_arcsec,
                    sigma_e_arcsec, face, note`` (``note`` = the reading's time)
``observations.toml``  the ``[[observations]]`` tables to paste into a project file
``session.json``    what was recorded and how (device, source, counts, gaps, how long the device was gone,
                    flagged readings, driver faults, settings)
==================  ====================================================================================

Functions: :func:`record_session` (record a reader, exposing a camera between readings),
:func:`take_sightings` (aim at named points and read), :func:`write_readings_csv`,
:func:`read_readings_csv`, :func:`write_project_file` (a project file for one station).
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import InputError, InstrumentError
from theograph.instruments.base import FLAG_NAME, AngleReading, wrap_azimuth, wrap_elevation
from theograph.instruments.interpolation import interpolate_readings
from theograph.instruments.recorder import Gap, Recording, record_stream
from theograph.units import arcsec_from_rad, deg_from_rad, rad_from_arcsec

__all__ = [
    "SESSION_SCHEMA", "ImagePointRecord", "ExposureRecord", "SightingRecord", "Session", "SessionFiles",
    "Throttled", "record_session", "take_sightings", "write_readings_csv", "read_readings_csv",
    "write_project_file", "build_session_problem", "READINGS_HEADER", "IMAGES_HEADER", "SIGHTINGS_HEADER",
    "EXPOSURES_HEADER",
]

SESSION_SCHEMA = "theograph.session/1"
READINGS_HEADER = ["t_s", "a_deg", "e_deg", "face", "seq", "window_s", "cross_incline_arcsec",
                   "length_incline_arcsec", "source", "flags"]
IMAGES_HEADER = ["station", "image", "point", "a_deg", "e_deg", "u_px", "v_px", "sigma_u_px", "sigma_v_px",
                 "sigma_a_arcsec", "sigma_e_arcsec", "face"]
SIGHTINGS_HEADER = ["station", "point", "a_deg", "e_deg", "sigma_a_arcsec", "sigma_e_arcsec", "face", "note"]
EXPOSURES_HEADER = ["image", "t_s", "a_deg", "e_deg", "sigma_a_arcsec", "sigma_e_arcsec", "added_sigma_a_arcsec",
                    "added_sigma_e_arcsec", "rate_a_deg_s", "rate_e_deg_s", "face", "n_points", "status"]


# ----------------------------------------------------------------------------------------------------------
# Records
# ----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ImagePointRecord:
    """One measured image point: point name, uv_px (2,) [px], sigma_px (2,) [px] (u, v standard deviations;
    the u-v correlation of the measurement is not carried into the project file)."""

    point: str
    uv_px: tuple
    sigma_px: tuple


@dataclass
class ExposureRecord:
    """One exposure: image name, t_s (in the readings' time base), points (list of ImagePointRecord),
    file (saved image, relative to the session directory, or None), notes."""

    image: str
    t_s: float
    points: list = field(default_factory=list)
    file: str | None = None
    notes: str = ""


@dataclass(frozen=True)
class SightingRecord:
    """A telescope sighting: point name, the reading, sigma_rad (a, e) [rad]."""

    point: str
    reading: AngleReading
    sigma_rad: tuple


@dataclass
class Session:
    """What one station recorded.

    station: station name in the project; readings: list of AngleReading (in order, as recorded); gaps:
    list of Gap; exposures: list of ExposureRecord; sightings: list of SightingRecord; meta: free JSON-able
    facts (device, source, driver faults, settings).
    """

    station: str = "S1"
    readings: list = field(default_factory=list)
    gaps: list = field(default_factory=list)
    exposures: list = field(default_factory=list)
    sightings: list = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    stopped_early: bool = False
    stop_reason: str = ""

    def add_recording(self, rec: Recording) -> None:
        """Append a :class:`~theograph.instruments.recorder.Recording` (its gaps are re-indexed)."""
        offset = len(self.readings)
        self.readings.extend(rec.readings)
        for g in rec.gaps:
            self.gaps.append(Gap(g.after_index + offset if g.after_index >= 0 else g.after_index, g.start_s, g.end_s,
                                 g.n_missing, g.reasons, g.outage_s))
        if rec.stopped_early:
            self.stopped_early, self.stop_reason = True, rec.stop_reason

    def flag_counts(self) -> dict[str, int]:
        """How many readings carry each flag (AngleReading.flags), by flag."""
        counts: dict[str, int] = {}
        for r in self.readings:
            for f in r.flags:
                counts[f] = counts.get(f, 0) + 1
        return dict(sorted(counts.items()))

    @property
    def outages_s(self) -> list[float]:
        """How long the device was gone [s], once per gap in which reads failed."""
        return [g.outage_s for g in self.gaps if g.outage_s is not None]

    def device_gone(self) -> dict:
        """``{'times', 'total_s', 'longest_s'}`` of :attr:`outages_s` (as written into session.json)."""
        outages = self.outages_s
        return {"times": len(outages), "total_s": float(sum(outages)), "longest_s": max(outages, default=0.0)}

    def interpolate(self, *, method: str = "linear", encoder_sigma_rad=0.0, time_sigma_s: float = 0.0):
        """Readings at the exposure times.  Returns (InterpolatedAngles for the usable exposures or None,
        list of (exposure index, status)) -- status 'ok' or why it cannot be used (outside the recorded span,
        too few readings)."""
        n_nodes = {"linear": 3, "cubic": 5}.get(method)
        if n_nodes is None:
            raise InputError(f"method must be 'linear' or 'cubic', received {method!r}")
        status = []
        if not self.exposures:
            return None, status
        t = np.array([r.timestamp_s for r in self.readings], float)
        usable = []
        for i, ex in enumerate(self.exposures):
            if len(t) < n_nodes:
                status.append((i, f"only {len(t)} readings; {method} interpolation needs {n_nodes}"))
            elif not (t[0] <= ex.t_s <= t[-1]):
                status.append((i, f"exposure at {ex.t_s:.6f} s lies outside the readings {t[0]:.6f}..{t[-1]:.6f} s"))
            else:
                status.append((i, "ok"))
                usable.append(i)
        if not usable:
            return None, status
        te = np.array([self.exposures[i].t_s for i in usable])
        res = interpolate_readings(self.readings, te, method=method, encoder_sigma_rad=encoder_sigma_rad,
                                   time_sigma_s=time_sigma_s)
        return (res, usable), status

    def write(self, out_dir, *, method: str = "linear", encoder_sigma_rad=0.0, time_sigma_s: float = 0.0,
              sigma_floor_px: float = 0.0, overwrite: bool = False) -> SessionFiles:
        """Write the session's files into ``out_dir`` (see the module docstring); returns their paths.

        method, encoder_sigma_rad (scalar or (a, e)), time_sigma_s: the interpolation to exposure times;
        sigma_floor_px: added in quadrature to every image point's sigma.  Refuses to overwrite an existing
        readings.csv unless ``overwrite``."""
        from theograph.files.output import prepare_folder
        from theograph.files.writer import write_csv, write_text_atomic

        out = Path(out_dir)
        prepare_folder(out)
        if (out / "readings.csv").exists() and not overwrite:
            raise InputError(f"{out / 'readings.csv'} exists; choose another directory or allow overwriting")
        files = SessionFiles(out)
        files.readings = write_readings_csv(out / "readings.csv", self.readings,
                                            comment=f"Encoder readings of station {self.station}")
        interp, status = self.interpolate(method=method, encoder_sigma_rad=encoder_sigma_rad,
                                          time_sigma_s=time_sigma_s)
        exp_rows, img_rows = [], []
        lookup = {}
        if interp is not None:
            res, usable = interp
            lookup = {i: k for k, i in enumerate(usable)}
        for i, ex in enumerate(self.exposures):
            st = status[i][1]
            if i in lookup:
                k = lookup[i]
                a, e = float(res.a_rad[k]), float(res.e_rad[k])
                sa, se = float(res.sigma_a_rad[k]), float(res.sigma_e_rad[k])
                face = "right" if math.cos(e) < 0 else "left"
                exp_rows.append([ex.image, float(ex.t_s), _deg(a), _deg(e), _asec(sa), _asec(se),
                                 _asec(res.added_sigma_a_rad[k]), _asec(res.added_sigma_e_rad[k]),
                                 _deg(res.rate_a_rad_s[k]), _deg(res.rate_e_rad_s[k]), face, len(ex.points), st])
                for p in ex.points:
                    su, sv = (math.hypot(float(s), sigma_floor_px) for s in p.sigma_px)
                    img_rows.append([self.station, ex.image, p.point, _deg(a), _deg(e), float(p.uv_px[0]),
                                     float(p.uv_px[1]), su, sv, _asec(sa), _asec(se), face])
            else:
                exp_rows.append([ex.image, float(ex.t_s)] + [None] * 8 + ["", len(ex.points), st])
        if self.exposures:
            files.exposures = write_csv(out / "exposures.csv", EXPOSURES_HEADER, exp_rows,
                                        f"Exposures of station {self.station}: readings interpolated "
                                        f"({method}) to the exposure times")
        if img_rows:
            files.images = write_csv(out / "images.csv", IMAGES_HEADER, img_rows,
                                     f"Image measurements of station {self.station} (readings interpolated to "
                                     "the exposure times; sigma_a/e: their total 1-sigma)")
        if self.sightings:
            rows = []
            for s in self.sightings:
                r = s.reading
                face = r.face or ("right" if math.cos(r.e_rad) < 0 else "left")
                rows.append([self.station, s.point, _deg(r.a_rad), _deg(r.e_rad), _asec(s.sigma_rad[0]),
                             _asec(s.sigma_rad[1]), face, f"t_s={r.timestamp_s:.6f}"])
            files.sightings = write_csv(out / "sightings.csv", SIGHTINGS_HEADER, rows,
                                        f"Telescope sightings of station {self.station} (elevation readings)")
        from theograph.kinds.image import KIND as IMAGE
        from theograph.kinds.sighting import KIND as SIGHTING

        lines = []
        for kind, written in ((IMAGE, files.images), (SIGHTING, files.sightings)):
            if written is not None:
                lines += ["[[observations]]", f'type = "{kind.name}"', f'file = "{written.name}"', ""]
        if lines:
            files.observations = write_text_atomic(out / "observations.toml",
                                                   "# Observation files of this session, for a project file\n"
                                                   + "\n".join(lines))
        info = {
            "schema": SESSION_SCHEMA, "station": self.station, "meta": _jsonable(self.meta),
            "counts": {"readings": len(self.readings), "gaps": len(self.gaps),
                       "missing_readings": sum((g.n_missing or 0) for g in self.gaps),
                       "flagged_readings": sum(1 for r in self.readings if r.flags),
                       "exposures": len(self.exposures),
                       "exposures_used": sum(1 for _, s in status if s == "ok"),
                       "image_points": len(img_rows), "sightings": len(self.sightings)},
            "span_s": [self.readings[0].timestamp_s, self.readings[-1].timestamp_s] if self.readings else None,
            "gaps": [{"after_index": g.after_index, "start_s": g.start_s, "end_s": g.end_s,
                      "n_missing": g.n_missing, "outage_s": g.outage_s, "reasons": list(g.reasons)}
                     for g in self.gaps],
            "device_gone": self.device_gone(),
            "flags": self.flag_counts(),
            "stopped_early": self.stopped_early, "stop_reason": self.stop_reason,
            "interpolation": {"method": method, "encoder_sigma_arcsec": _asec_pair(encoder_sigma_rad),
                              "time_sigma_s": time_sigma_s, "sigma_floor_px": sigma_floor_px},
            "files": {k: (None if v is None else v.name) for k, v in files.as_dict().items()},
        }
        files.session = write_text_atomic(out / "session.json", json.dumps(info, indent=1) + "\n")
        return files


@dataclass
class SessionFiles:
    """Paths written by :meth:`Session.write` (None for a file that had nothing to hold)."""

    directory: Path
    readings: Path | None = None
    exposures: Path | None = None
    images: Path | None = None
    sightings: Path | None = None
    observations: Path | None = None
    session: Path | None = None

    def as_dict(self) -> dict:
        return {"readings": self.readings, "exposures": self.exposures, "images": self.images,
                "sightings": self.sightings, "observations": self.observations}


def _deg(x) -> float:
    return float(deg_from_rad(float(x)))


def _asec(x) -> float:
    return float(arcsec_from_rad(float(x)))


def _asec_pair(x):
    v = np.broadcast_to(np.asarray(x, float), (2,))
    return [_asec(v[0]), _asec(v[1])]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return str(obj)


# ----------------------------------------------------------------------------------------------------------
# Readings files
# ----------------------------------------------------------------------------------------------------------

def write_readings_csv(path, readings, comment: str | None = None) -> Path:
    """Every reading as one row of :data:`READINGS_HEADER` (angles in degrees, inclinations in arcsec)."""
    from theograph.files.writer import write_csv

    rows = []
    for r in readings:
        ci, li = (None, None) if r.compensator is None else (_asec(r.compensator[0]), _asec(r.compensator[1]))
        rows.append([repr(float(r.timestamp_s)), _deg(r.a_rad), _deg(r.e_rad), r.face or "",
                     "" if r.seq is None else int(r.seq), float(r.time_window_s), ci, li, r.source,
                     " ".join(r.flags)])
    return write_csv(path, READINGS_HEADER, rows, comment)


def read_readings_csv(path) -> list[AngleReading]:
    """Readings written by :func:`write_readings_csv` (angle columns in any unit: ``a_gon``, ``e_rad``...).
    Raises FileFormatError naming the line and column of a bad cell."""
    from theograph.files.csvfile import Column, read_csv

    t = read_csv(path)
    t.match([Column("t", "number", ("t_s",), True), Column("a", "angle", ("a",), True),
             Column("e", "angle", ("e",), True), Column("face", "text", ("face",)),
             Column("seq", "number", ("seq",)), Column("window", "number", ("window_s",)),
             Column("ci", "angle", ("cross_incline",)), Column("li", "angle", ("length_incline",)),
             Column("source", "text", ("source",)), Column("flags", "text", ("flags",))])
    ts, a, e = t.values("t"), t.values("a"), t.values("e")
    n = len(t)
    faces = t.cells("face") if t.has("face") else [""] * n
    seq = t.values("seq", required=False) if t.has("seq") else np.full(n, np.nan)
    win = t.values("window", required=False, default=0.0) if t.has("window") else np.zeros(n)
    ci = t.values("ci", required=False) if t.has("ci") else np.full(n, np.nan)
    li = t.values("li", required=False) if t.has("li") else np.full(n, np.nan)
    src = t.cells("source") if t.has("source") else [""] * n
    flags = t.cells("flags") if t.has("flags") else [""] * n
    out = []
    for k in range(n):
        face = faces[k].strip().lower() or None
        if face not in (None, "left", "right"):
            raise t.error(f"face must be 'left', 'right' or empty, got {faces[k]!r}", k, "face")
        if k and ts[k] <= ts[k - 1]:
            raise t.error(f"timestamps must increase; {ts[k]!r} follows {ts[k - 1]!r}", k, "t_s")
        comp = None if not (np.isfinite(ci[k]) and np.isfinite(li[k])) else (float(ci[k]), float(li[k]))
        words = tuple(flags[k].split())
        if not all(FLAG_NAME.fullmatch(w) for w in words):
            raise t.error(f"flags must be words of letters, digits and '_' separated by spaces, got {flags[k]!r}",
                          k, "flags")
        out.append(AngleReading(float(ts[k]), wrap_azimuth(a[k]), wrap_elevation(e[k]), face, comp, src[k],
                                None if not np.isfinite(seq[k]) else int(seq[k]), float(win[k]), words))
    return out


# ----------------------------------------------------------------------------------------------------------
# Recording
# ----------------------------------------------------------------------------------------------------------

class Throttled:
    """A reader that returns at most ``rate_hz`` readings per second (it sleeps before a read that would
    come too early); for polled devices that would otherwise be read as fast as the line allows.

    Two reads are always at least a period apart on ``clock`` (s): a read that comes late (a slow line, a
    loaded machine) starts the next period from itself instead of being followed by a catching-up burst.
    ``clock`` and ``sleep`` are those of :mod:`time` (tests pass a fake pair)."""

    def __init__(self, reader, rate_hz: float, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        if not rate_hz > 0:
            raise InputError(f"rate_hz must be > 0, received {rate_hz!r}")
        self.reader = reader
        self.period = 1.0 / float(rate_hz)
        self._clock, self._sleep = clock, sleep
        self._next = None

    def read(self) -> AngleReading:
        now = self._clock()
        if self._next is not None and now < self._next:
            self._sleep(self._next - now)
            now = max(self._clock(), self._next)
        self._next = now + self.period
        return self.reader.read()

    def close(self):
        self.reader.close()

    def __getattr__(self, name):
        return getattr(self.reader, name)


class _CameraThread(threading.Thread):
    """Exposes ``camera`` every ``period_s`` of wall time (a free-running or triggered camera), independently
    of the reading loop, until stopped."""

    def __init__(self, camera, period_s: float, delay_s: float):
        super().__init__(name="theograph-camera", daemon=True)
        self.camera, self.period_s, self.delay_s = camera, float(period_s), float(delay_s)
        self.shots: list = []
        self.errors: list[str] = []
        self._stop_event = threading.Event()

    def run(self):
        t_next = time.monotonic() + self.delay_s
        while not self._stop_event.wait(max(0.0, t_next - time.monotonic())):
            try:
                self.shots.append(self.camera.capture())
            except Exception as exc:  # a failed exposure is reported, the recording goes on
                self.errors.append(f"{type(exc).__name__}: {exc}")
            t_next += self.period_s

    def stop(self):
        self._stop_event.set()
        self.join(timeout=5.0)


def record_session(reader, *, station: str = "S1", n: int | None = None, duration_s: float | None = None,
                   camera=None, exposure_every: int | None = None, exposure_period_s: float | None = None,
                   exposure_mode: str = "thread", measure: Callable | None = None, method: str = "linear",
                   encoder_sigma_rad=0.0, time_sigma_s: float = 0.0, keep_images: bool = False,
                   progress: Callable[[str], None] | None = None, progress_every_s: float = 1.0,
                   expected_period_s: float | None = None, image_prefix: str | None = None,
                   max_gap_s: float | None = 30.0) -> tuple[Session, list]:
    """Record ``reader`` for ``n`` readings or ``duration_s`` seconds, exposing ``camera`` meanwhile.

    ``duration_s`` is counted in the readings' own time base (from the first reading's timestamp), so a
    reader that lags behind its stream still records the whole span.  camera: anything with ``capture()``
    -> object with ``image`` and ``t_s`` in the readings' time base.  Exposures either after every
    ``exposure_every``-th reading (from the third on; between two polls), or every ``exposure_period_s``:
    with ``exposure_mode='thread'`` in a camera thread of its own (a free-running camera -- for streams,
    whose lines queue up while an image is taken), with ``'between'`` after the first reading that comes
    ``exposure_period_s`` after the previous exposure (between two polls, so that no poll's time window
    is stretched by the exposure -- for polled devices).  Exposures outside the recorded span are kept with
    a status and not used.  measure(shot, a_rad, e_rad) -> list
    of ImagePointRecord (or objects with ``name``, ``uv_px``, ``sigma_px``) runs after the recording with
    the readings interpolated to the exposure (``method``, ``encoder_sigma_rad``, ``time_sigma_s``),
    typically predicting where the targets are and measuring them there.  A device that goes away is
    waited for up to ``max_gap_s`` seconds of wall time (see :func:`record_stream`).  Returns (Session, shots) --
    the shots only with ``keep_images`` (else an empty list).  Progress every ``progress_every_s``.
    """
    if camera is not None and (exposure_every is None) == (exposure_period_s is None):
        raise InputError("with a camera give exactly one of exposure_every (readings) and exposure_period_s "
                         f"(seconds); received {exposure_every!r} and {exposure_period_s!r}")
    if exposure_every is not None and exposure_every < 1:
        raise InputError(f"exposure_every must be >= 1, received {exposure_every!r}")
    if exposure_period_s is not None and not exposure_period_s > 0:
        raise InputError(f"exposure_period_s must be > 0, received {exposure_period_s!r}")
    if exposure_mode not in ("thread", "between"):
        raise InputError(f"exposure_mode must be 'thread' or 'between', received {exposure_mode!r}")
    session = Session(station=station)
    sync_shots: list = []
    state = {"k": 0, "last": time.monotonic(), "t0": None, "t": 0.0, "shot_at": None}

    def reading_clock() -> float:
        # elapsed time in the readings' time base (0 until the first reading)
        return 0.0 if state["t0"] is None else state["t"] - state["t0"]

    thread = None

    def on_reading(r: AngleReading):
        state["k"] += 1
        k = state["k"]
        if state["t0"] is None:
            state["t0"] = r.timestamp_s
        state["t"] = r.timestamp_s
        if camera is not None and k >= 3:
            if exposure_every is not None:
                due = (k - 3) % exposure_every == 0
            elif exposure_mode == "between":
                now = time.monotonic()
                due = state["shot_at"] is None or now - state["shot_at"] >= exposure_period_s
            else:
                due = False
            if due:
                state["shot_at"] = time.monotonic()
                sync_shots.append(camera.capture())
        if progress and time.monotonic() - state["last"] >= progress_every_s:
            state["last"] = time.monotonic()
            n_shots = len(sync_shots) + (len(thread.shots) if thread is not None else 0)
            progress(f"{k} readings, {n_shots} exposures; a = {_deg(r.a_rad):.4f} deg, e = {_deg(r.e_rad):.4f} deg")

    def on_gap(g):
        gone = "" if g.outage_s is None else f", device gone for {g.outage_s:.3g} s"
        progress(f"gap after reading {g.after_index}: {g.n_missing if g.n_missing is not None else '?'} missing"
                 f"{gone} ({', '.join(g.reasons) or 'silence'})")

    if camera is not None and exposure_period_s is not None and exposure_mode == "thread":
        thread = _CameraThread(camera, exposure_period_s, delay_s=min(0.5 * exposure_period_s, 0.05))
        thread.start()
    try:
        rec = record_stream(reader, n, duration_s=duration_s, callback=on_reading,
                            expected_period_s=expected_period_s, on_gap=on_gap if progress else None,
                            max_gap_s=max_gap_s,
                            clock=reading_clock if duration_s is not None else time.monotonic)
    finally:
        if thread is not None:
            thread.stop()
    session.add_recording(rec)
    shots = sync_shots if thread is None else thread.shots
    if thread is not None and thread.errors:
        session.meta["camera_errors"] = list(thread.errors)
    prefix = image_prefix or f"{station}-"
    for j, shot in enumerate(shots, 1):
        session.exposures.append(ExposureRecord(f"{prefix}{j:04d}", float(shot.t_s)))
    if measure is not None and shots:
        interp, status = session.interpolate(method=method, encoder_sigma_rad=encoder_sigma_rad,
                                             time_sigma_s=time_sigma_s)
        if interp is not None:
            from theograph.progress import counting

            res, usable = interp
            # rendering (simulated cameras) and measuring the targets take longer than the recording
            with counting(progress, len(usable), "measuring the images") as bar:
                for k, i in enumerate(usable):
                    pts = measure(shots[i], float(res.a_rad[k]), float(res.e_rad[k]))
                    session.exposures[i].points = [_point_record(p) for p in pts]
                    bar.advance()
        for i, st in status:
            if st != "ok":
                session.exposures[i].notes = st
    if progress:
        progress(f"recorded {len(session.readings)} readings ({len(session.gaps)} gaps), "
                 f"{len(session.exposures)} exposures, "
                 f"{sum(len(e.points) for e in session.exposures)} image points")
    return session, (shots if keep_images else [])


def _point_record(p) -> ImagePointRecord:
    if isinstance(p, ImagePointRecord):
        return p
    name = getattr(p, "name", None) or getattr(p, "point", None)
    sig = p.sigma_px
    return ImagePointRecord(str(name), tuple(float(x) for x in np.asarray(p.uv_px, float)),
                            tuple(float(x) for x in np.asarray(sig, float)))


def take_sightings(pointer, session: Session, points, *, faces=("left",), aim: Callable,
                   sigma_rad=(float(rad_from_arcsec(1.0)),) * 2, progress: Callable[[str], None] | None = None) -> int:
    """For every point and face: ``aim(point, face)`` (an observer, ATR, or a simulated operator puts the
    crosshair on the point) then read the pointer; appended to ``session.sightings``.  Returns how many
    were taken; a failed reading is reported through ``progress`` and skipped."""
    n = 0
    for face in faces:
        for name in points:
            if progress:
                progress(f"sighting {name} in face {face}")
            aim(name, face)
            try:
                r = pointer.read()
            except InstrumentError as exc:
                if progress:
                    progress(f"sighting of {name} ({face}) failed: {exc}")
                continue
            session.sightings.append(SightingRecord(str(name), r, tuple(float(s) for s in
                                                                         np.broadcast_to(sigma_rad, (2,)))))
            n += 1
    return n


# ----------------------------------------------------------------------------------------------------------
# A project file for one station
# ----------------------------------------------------------------------------------------------------------

def write_project_file(path, *, name: str, station: str, station_params, camera_name: str, camera_params,
                       width_px: int, height_px: int, distortion: str = "brown", control_file: str | None = None,
                       observations=None, comment: str | None = None) -> Path:
    """A project file (schema theograph.project/1) for one station with one camera: values and states from
    the two ParameterSets (starting values; their free/fixed/prior states), the control-point file and the
    observation files (``(kind, file)`` pairs, relative to the project file; default the images file)."""
    from theograph.files.writer import TomlWriter, parameter_lines, write_text_atomic
    from theograph.project.model import SCHEMA

    w = TomlWriter()
    if comment:
        w.comment(comment)
    w.set("schema", SCHEMA)
    w.set("name", name)
    w.table("cameras", camera_name)
    w.set("distortion", distortion)
    w.set("width_px", int(width_px))
    w.set("height_px", int(height_px))
    parameter_lines(w, camera_params)
    w.table("stations", station)
    w.set("camera", camera_name)
    parameter_lines(w, station_params)
    if control_file:
        w.table("control")
        w.set("file", control_file)
    if observations is None:
        from theograph.kinds.image import KIND as IMAGE

        observations = ((IMAGE, "images.csv"),)
    for kind, file in observations:
        w.array_table("observations")
        w.set("type", kind.name)
        w.set("file", file)
    return write_text_atomic(path, w.text())


# ----------------------------------------------------------------------------------------------------------
# A calibration problem straight from a session
# ----------------------------------------------------------------------------------------------------------

def build_session_problem(session: Session, station, camera, points_m: dict, *, method: str = "linear",
                          encoder_sigma_rad=0.0, time_sigma_s: float = 0.0, readings: str = "variables",
                          distortion: str = "brown", sigma_floor_px: float = 0.0, station_name: str | None = None,
                          camera_name: str = "C"):
    """A :class:`theograph.graph.Problem` of the session's image points of known points ``points_m``
    (name -> (3,) [m], held fixed), with the station (a theodolite-camera set: the station and its camera's
    mount, :func:`~theograph.model.parameters.theodolite_camera_parameters`) and camera ParameterSets as
    given (values = starting values, states = what is estimated).

    readings='variables' (default): one reading variable per exposure under a
    :class:`~theograph.factors.priors.ReadingPriors` with the interpolated angles and their total sigma --
    every point of an image shares its reading error, as it does physically.  readings='propagated': each
    image point's own ``reading_sigma_rad`` (ProjectionFactors), correct for one point per image but
    treating the points of one image as if their reading errors were independent (over-confident when an
    image holds several points).  readings='encoder': propagated with ``encoder_sigma_rad`` only (the
    interpolation's added uncertainty ignored; for comparison).  Returns (problem, info) with info =
    {'exposures': used indices, 'interpolated': InterpolatedAngles, 'n_points': int}.
    """
    from theograph.factors.priors import ReadingPriors
    from theograph.factors.projection import ProjectionFactors
    from theograph.graph import Problem

    if readings not in ("variables", "propagated", "encoder"):
        raise InputError(f"readings must be 'variables', 'propagated' or 'encoder', received {readings!r}")
    interp, _ = session.interpolate(method=method, encoder_sigma_rad=encoder_sigma_rad, time_sigma_s=time_sigma_s)
    if interp is None:
        raise InputError("no exposure of the session lies within its readings; nothing to calibrate")
    res, usable = interp
    st_name = station_name or session.station
    p = Problem()
    p.add_theodolite_camera(st_name, camera_name, station.copy(), camera.copy(), distortion)
    used_points = sorted({pt.point for i in usable for pt in session.exposures[i].points if pt.point in points_m})
    for name in used_points:
        p.add_point(name, np.asarray(points_m[name], float), fixed=True)
    rows = []  # (exposure k, point, uv, sigma)
    for k, i in enumerate(usable):
        for pt in session.exposures[i].points:
            if pt.point in points_m:
                rows.append((k, pt.point, pt.uv_px, [math.hypot(float(s), sigma_floor_px) for s in pt.sigma_px]))
    if not rows:
        raise InputError("the session's exposures hold no image points of the given points")
    ks = np.array([r[0] for r in rows])
    uv = np.array([r[2] for r in rows], float)
    sig = np.array([r[3] for r in rows], float)
    a, e = res.a_rad[ks], res.e_rad[ks]
    if readings == "variables":
        names = []
        seen = sorted(set(ks.tolist()))
        for k in seen:
            nm = f"{session.exposures[usable[k]].image}.readings"
            p.add_readings(nm, float(res.a_rad[k]), float(res.e_rad[k]))
            names.append(nm)
        p.add_family(ReadingPriors(names, res.a_rad[seen], res.e_rad[seen],
                                   np.stack([res.sigma_a_rad[seen], res.sigma_e_rad[seen]], axis=-1),
                                   name="interpolated readings"))
        index = {k: j for j, k in enumerate(seen)}
        p.add_family(ProjectionFactors(st_name, camera_name, [r[1] for r in rows], a, e, uv, sig,
                                       readings=[names[index[k]] for k in ks], name="images"))
    else:
        if readings == "propagated":
            rs = np.stack([res.sigma_a_rad[ks], res.sigma_e_rad[ks]], axis=-1)
        else:
            rs = np.tile(np.broadcast_to(np.asarray(encoder_sigma_rad, float), (2,)), (len(rows), 1))
        p.add_family(ProjectionFactors(st_name, camera_name, [r[1] for r in rows], a, e, uv, sig,
                                       reading_sigma_rad=rs, name="images"))
    return p, {"exposures": usable, "interpolated": res, "n_points": len(rows)}
