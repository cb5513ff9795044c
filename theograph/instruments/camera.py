"""Cameras: frames with their exposure mid-time on the clock of the encoder readings.

A camera is anything with ``read() -> Frame`` and ``close()`` (:class:`Camera`); ``read()`` raises
:class:`EndOfSource` when a file or folder has no more frames and an :class:`~theograph.errors.InstrumentError`
when a live source gives none.  :class:`VideoCamera` reads OpenCV ``VideoCapture`` sources: a device number
(USB / V4L2), an RTSP or HTTP stream URL, a video file, or a folder of image files with a timestamp file.
The simulated camera behind the same interface is :mod:`theograph.instruments.simulated_camera`.

Times.  ``Frame.t_s`` is the *middle of the exposure* on the clock of the encoder readings
(:class:`~theograph.instruments.base.AngleReading.timestamp_s`; for the polled drivers that is the host
clock given to them as ``clock``, ``time.time`` by default):

* folders and video files with a timestamp file: the file gives each frame's exposure start ``t_start_s``
  on that clock (and optionally its ``exposure_s``); ``t_s = t_start_s + exposure_s / 2``;
* live sources: the capture back-end's own time stamp (``CAP_PROP_POS_MSEC``: the V4L2 buffer time, a
  stream's presentation time) is on the camera's clock.  Its offset to the host clock is estimated from the
  frames' arrival times, ``offset = min_k (arrival_k - stamp_k)`` over the last ``offset_window`` frames
  (a frame can only arrive after it was stamped, so the smallest difference is the offset plus the
  shortest delivery delay), and reported with its spread (median - min of the differences) in
  :attr:`VideoCamera.clock`.  The stamp marks the ``stamp_at`` point of the exposure ('end' for V4L2's
  end-of-frame stamps, 'start' or 'mid').  A source without stamps (0 every frame) gets
  ``arrival - latency_s - exposure_s / 2`` and says so (``clock.method == 'arrival'``).

Timestamp file (CSV, UTF-8, a header line, ``#`` comments): columns ``frame`` (image file name for a folder,
frame number 0, 1, ... for a video file), ``t_start_s`` and optionally ``exposure_s``.  Every image of the
folder (``*.png``, ``*.jpg``, ``*.jpeg``, ``*.tif``, ``*.tiff``, ``*.bmp``, ``*.pgm``) must have exactly one
row and every row an image; a video must have as many rows as frames.  Anything else is a
:class:`~theograph.errors.FileFormatError` naming the file, line and field.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from theograph.errors import FileFormatError, InputError, InstrumentError
from theograph.files.reading import read_input_text
from theograph.units import s_from_ms

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm")
STAMP_POINTS = ("start", "mid", "end")


class EndOfSource(InstrumentError):
    """A file, folder or simulated source has nothing more to deliver (not a fault)."""


class CameraUnavailable(InstrumentError):
    """A camera that cannot be opened, or that stopped delivering frames."""


@dataclass(frozen=True)
class Frame:
    """One frame.

    image: (H, W) or (H, W, 3) uint8/uint16/float array, as delivered (OpenCV's BGR order for colour).
    index: the frame's number in its source (0, 1, ...; a dropped frame leaves a hole in the numbers when the
        source counts them).  t_s: middle of the exposure on the encoder clock [s].  exposure_s: exposure
        time [s].  arrival_s: host time at which the frame was received [s] (``clock`` of the camera).
    time_sigma_s: 1-sigma uncertainty of ``t_s`` [s] (the clock offset's spread, or the declared jitter).
    source: which camera, e.g. ``'video:run3.avi'``.
    """

    image: np.ndarray
    index: int
    t_s: float
    exposure_s: float
    arrival_s: float
    time_sigma_s: float = 0.0
    source: str = ""


@runtime_checkable
class Camera(Protocol):
    """Anything that delivers :class:`Frame` objects."""

    def read(self) -> Frame: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ClockReport:
    """How a camera's frame times were put on the encoder clock.

    method: 'file' (a timestamp file), 'stamps' (the back-end's stamps plus an estimated offset) or
    'arrival' (arrival time minus ``latency_s``).  offset_s: host clock - camera clock [s] (None unless
    'stamps').  spread_s: median - min of (arrival - stamp) over the window [s] (the delivery delay's
    variation; None unless 'stamps').  frames: frames the estimate rests on.
    """

    method: str
    offset_s: float | None
    spread_s: float | None
    frames: int


class ClockOffset:
    """Running estimate of ``host - camera`` clock offset from (stamp, arrival) pairs (module docstring)."""

    def __init__(self, window: int = 200):
        if window < 1:
            raise InputError(f"offset_window must be >= 1 frame, got {window!r}")
        self._diffs: deque[float] = deque(maxlen=int(window))
        self.frames = 0

    def add(self, stamp_s: float, arrival_s: float) -> float:
        """Record one frame; returns the current offset estimate [s]."""
        self._diffs.append(arrival_s - stamp_s)
        self.frames += 1
        return self.offset_s

    @property
    def offset_s(self) -> float:
        return min(self._diffs) if self._diffs else math.nan

    @property
    def spread_s(self) -> float:
        return float(np.median(self._diffs)) - self.offset_s if self._diffs else math.nan


def _timestamp_rows(path: Path, what: str):
    """Rows (line, frame, t_start_s, exposure_s or None) of a timestamp file."""
    import csv
    import io

    text = read_input_text(path)
    lines = [(i, line) for i, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise FileFormatError("no header line (expected 'frame,t_start_s[,exposure_s]')", path=str(path))
    header_line, header = lines[0]
    cols = [c.strip() for c in next(csv.reader(io.StringIO(header)))]
    for need in ("frame", "t_start_s"):
        if need not in cols:
            raise FileFormatError(f"the header {cols} has no column {need!r} (expected "
                                  f"'frame,t_start_s[,exposure_s]')", path=str(path), line=header_line)
    unknown = set(cols) - {"frame", "t_start_s", "exposure_s"}
    if unknown:
        raise FileFormatError(f"unknown column(s) {sorted(unknown)}; expected frame, t_start_s, exposure_s",
                              path=str(path), line=header_line)
    out, seen = [], {}
    for number, line in lines[1:]:
        vals = [c.strip() for c in next(csv.reader(io.StringIO(line)))]
        if len(vals) != len(cols):
            raise FileFormatError(f"{len(vals)} fields, the header has {len(cols)}", path=str(path), line=number)
        row = dict(zip(cols, vals))
        numbers = {}
        for key in ("t_start_s", "exposure_s"):
            if key not in row:
                continue
            try:
                numbers[key] = float(row[key])
            except ValueError:
                raise FileFormatError(f"{row[key]!r} is not a number", path=str(path), line=number,
                                      field=key) from None
            if not math.isfinite(numbers[key]) or (key == "exposure_s" and numbers[key] < 0):
                raise FileFormatError(f"{row[key]!r} is not a {'non-negative ' if key == 'exposure_s' else ''}"
                                      "finite number", path=str(path), line=number, field=key)
        frame = row["frame"]
        if frame in seen:
            raise FileFormatError(f"{what} {frame!r} is listed twice (first on line {seen[frame]})",
                                  path=str(path), line=number, field="frame")
        seen[frame] = number
        if out and numbers["t_start_s"] <= out[-1][2]:
            raise FileFormatError(f"t_start_s {numbers['t_start_s']!r} does not increase (previous "
                                  f"{out[-1][2]!r})", path=str(path), line=number, field="t_start_s")
        out.append((number, frame, numbers["t_start_s"], numbers.get("exposure_s")))
    return out


class VideoCamera:
    """Frames from an OpenCV ``VideoCapture`` source (module docstring).

    source: a device number (int or a string of digits), an ``rtsp://``/``http(s)://`` URL, a video file or a
        folder of images.  timestamps: the timestamp file (required for a folder, optional for a video file;
        without it a file's frames are timed by ``CAP_PROP_POS_MSEC`` from ``t0_s``).  exposure_s: exposure
        time when the file does not give it.  stamp_at: which point of the exposure a live stamp marks.
        latency_s: delivery delay assumed for sources without stamps.  clock: the host clock (the one the
        encoder drivers use).  grey: deliver single-channel frames.
    Raises :class:`CameraUnavailable` (exit code 2 on the command line) when the source cannot be opened,
    :class:`~theograph.errors.FileFormatError` when the timestamp file does not match the frames.
    """

    def __init__(self, source, *, timestamps=None, exposure_s: float = 0.0, stamp_at: str = "end",
                 latency_s: float = 0.0, t0_s: float = 0.0, clock: Callable[[], float] = time.time,
                 offset_window: int = 200, grey: bool = True, api_preference: int | None = None):
        import cv2

        if stamp_at not in STAMP_POINTS:
            raise InputError(f"stamp_at must be one of {STAMP_POINTS}, got {stamp_at!r}")
        if not (math.isfinite(exposure_s) and exposure_s >= 0):
            raise InputError(f"exposure_s must be a non-negative number, got {exposure_s!r}")
        self.exposure_s = float(exposure_s)
        self.stamp_at = stamp_at
        self.latency_s = float(latency_s)
        self.t0_s = float(t0_s)
        self.clock_fn = clock
        self.grey = grey
        self._offset = ClockOffset(offset_window)
        self._cap = None
        self._files: list[Path] | None = None
        self._rows = None
        self._k = 0
        self.kind = "live"
        text = str(source)
        path = Path(text)
        if isinstance(source, int) or text.isdigit():
            self.name = f"device:{text}"
            target = int(text)
        elif "://" in text:
            self.name = f"stream:{text}"
            target = text
        elif path.is_dir():
            self.kind = "folder"
            self.name = f"folder:{path}"
            self._open_folder(path, timestamps)
            return
        elif path.exists():
            self.kind = "file"
            self.name = f"video:{path}"
            target = str(path)
        else:
            raise CameraUnavailable(f"camera source {text!r} is neither a device number, a stream URL, an "
                                    "existing video file nor a folder")
        cap = cv2.VideoCapture(target) if api_preference is None else cv2.VideoCapture(target, api_preference)
        if not cap.isOpened():
            cap.release()
            raise CameraUnavailable(f"OpenCV cannot open the camera source {text!r} (no such device, "
                                    "unreachable stream or unreadable video)")
        self._cap = cap
        if timestamps is not None:
            if self.kind != "file":
                raise InputError(f"a timestamp file is for a video file or a folder, not {self.name!r}")
            self._rows = _timestamp_rows(Path(timestamps), "frame")
            for number, frame, _, _ in self._rows:
                if frame != str(len([r for r in self._rows if r[0] < number])):
                    raise FileFormatError(f"frame {frame!r}: a video's rows must number its frames 0, 1, 2, ...",
                                          path=str(timestamps), line=number, field="frame")
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            if count > 0 and count != len(self._rows):
                cap.release()
                raise FileFormatError(f"{len(self._rows)} rows for a video of {count} frames ({path})",
                                      path=str(timestamps))
            self._timestamp_path = Path(timestamps)

    def _open_folder(self, folder: Path, timestamps):
        if timestamps is None:
            raise InputError(f"the image folder {str(folder)!r} needs a timestamp file (--timestamps; columns "
                             "frame,t_start_s[,exposure_s])")
        ts = Path(timestamps)
        images = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file())
        if not images:
            raise CameraUnavailable(f"the folder {str(folder)!r} holds no image files ({', '.join(IMAGE_SUFFIXES)})")
        rows = _timestamp_rows(ts, "image")
        by_name = {p.name: p for p in images}
        for number, frame, _, _ in rows:
            if frame not in by_name:
                raise FileFormatError(f"image {frame!r} is not in {str(folder)!r}", path=str(ts), line=number,
                                      field="frame")
        listed = {r[1] for r in rows}
        missing = [p.name for p in images if p.name not in listed]
        if missing:
            raise FileFormatError(f"{len(missing)} image(s) of the folder have no row: {missing[:3]}"
                                  + (" ..." if len(missing) > 3 else ""), path=str(ts))
        self._rows = rows
        self._files = [by_name[r[1]] for r in rows]
        self._timestamp_path = ts

    @property
    def clock(self) -> ClockReport:
        if self._rows is not None:
            return ClockReport("file", None, None, self._k)
        if self._offset.frames and math.isfinite(self._offset.offset_s):
            return ClockReport("stamps", self._offset.offset_s, self._offset.spread_s, self._offset.frames)
        return ClockReport("arrival", None, None, self._k)

    def _mid(self, exposure_s: float) -> float:
        return {"start": 0.5, "mid": 0.0, "end": -0.5}[self.stamp_at] * exposure_s

    def read(self) -> Frame:
        import cv2

        k = self._k
        if self._files is not None:
            if k >= len(self._files):
                raise EndOfSource(f"{self.name}: all {len(self._files)} images read")
            p = self._files[k]
            image = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE if self.grey else cv2.IMREAD_UNCHANGED)
            if image is None:
                raise FileFormatError("OpenCV cannot read this image", path=str(p))
            arrival = self.clock_fn()
        else:
            ok, image = self._cap.read()
            arrival = self.clock_fn()
            if not ok or image is None:
                if self.kind == "file":
                    if self._rows is not None and k < len(self._rows):
                        raise FileFormatError(f"the video ended after {k} frames but the file has "
                                              f"{len(self._rows)} rows", path=str(self._timestamp_path),
                                              line=self._rows[k][0])
                    raise EndOfSource(f"{self.name}: all {k} frames read")
                raise CameraUnavailable(f"{self.name}: no frame (device gone or stream interrupted)")
            if self.grey and image.ndim == 3:
                image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        self._k += 1
        sigma = 0.0
        if self._rows is not None:
            if k >= len(self._rows):
                raise FileFormatError(f"the video has more frames than the file's {len(self._rows)} rows",
                                      path=str(self._timestamp_path))
            _, _, t_start, exp = self._rows[k]
            exp = self.exposure_s if exp is None else exp
            t = t_start + 0.5 * exp
        else:
            exp = self.exposure_s
            stamp = float(s_from_ms(self._cap.get(cv2.CAP_PROP_POS_MSEC)))
            if self.kind == "file":
                t = self.t0_s + stamp + 0.5 * exp
            elif stamp > 0:
                off = self._offset.add(stamp, arrival)
                t = stamp + off + self._mid(exp)
                sigma = self._offset.spread_s
            else:
                t = arrival - self.latency_s - 0.5 * exp
        return Frame(image, k, float(t), float(exp), float(arrival), float(sigma), self.name)

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
