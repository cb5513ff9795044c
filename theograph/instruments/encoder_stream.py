"""A generic line-based encoder stream (and log files in the same format).

One reading per line, ASCII, fields separated by commas, line end LF (CR LF accepted)::

    <timestamp_s>,<a>,<e>[,<face>[,<seq>]][*<HH>]

* ``timestamp_s`` -- the device's time of the sample [s] (decimal; any epoch, but strictly increasing);
* ``a``, ``e`` -- the axis angles in ``angle_unit`` (degrees unless told otherwise), conventions as in
  :mod:`theograph.instruments.base` (they are wrapped to [0, 360) and [-90, 270) on reading);
* ``face`` -- ``L``/``left``/``I`` or ``R``/``right``/``II`` (any case); ``-`` or empty when unknown;
* ``seq`` -- an optional integer sequence number that increases by one per sample; with it, readings lost
  on the line are counted exactly;
* ``*HH`` -- an optional checksum: two hex digits, the XOR of all bytes before the ``*`` (as in NMEA 0183).
  When present it is checked; ``require_checksum=True`` rejects lines without it.

Empty lines and lines starting with ``#`` are ignored.  Example: ``12.250,359.98125,45.00210,L,1226*6B``.
"""

from __future__ import annotations

import math
import os
import time
from collections import Counter

from theograph.errors import FileFormatError, InputError
from theograph.files.reading import check_input
from theograph.instruments.base import AngleReading, wrap_azimuth, wrap_elevation
from theograph.instruments.errors import (
    InstrumentChecksumError,
    InstrumentProtocolError,
    InstrumentTimeout,
    quote_bytes,
)
from theograph.instruments.link import SerialLink
from theograph.units import ANGLE_UNITS, from_internal, to_internal

_FACES = {"l": "left", "left": "left", "i": "left", "1": "left",
          "r": "right", "right": "right", "ii": "right", "2": "right",
          "-": None, "": None}


class _LineError(ValueError):
    def __init__(self, message: str, field: str | None = None, checksum: bool = False):
        super().__init__(message)
        self.field = field
        self.checksum = checksum


def line_checksum(body: str) -> int:
    """XOR of the bytes of ``body`` (the part of a line before ``*``)."""
    x = 0
    for b in body.encode("latin-1", errors="replace"):
        x ^= b
    return x


def format_encoder_line(timestamp_s: float, a_rad: float, e_rad: float, face: str | None = None,
                        seq: int | None = None, *, checksum: bool = False, angle_unit: str = "deg",
                        decimals: int = 6) -> str:
    """One line of the format (without the line end) from angles in radians."""
    a = float(from_internal(a_rad, angle_unit))
    e = float(from_internal(e_rad, angle_unit))
    fields = [f"{timestamp_s:.6f}", f"{a:.{decimals}f}", f"{e:.{decimals}f}"]
    if face is not None or seq is not None:
        fields.append({"left": "L", "right": "R", None: "-"}[face])
    if seq is not None:
        fields.append(str(int(seq)))
    body = ",".join(fields)
    return f"{body}*{line_checksum(body):02X}" if checksum else body


def parse_encoder_line(text: str, *, angle_unit: str = "deg", require_checksum: bool = False,
                       source: str = "") -> AngleReading:
    """Parse one line (without its line end).  Raises ``ValueError`` (a private subclass carrying the
    field) for anything not in the format; callers turn that into their own exception."""
    if angle_unit not in ANGLE_UNITS:
        raise InputError(f"unknown angle unit {angle_unit!r}; expected one of {sorted(ANGLE_UNITS)}")
    body = text.strip()
    star = body.rfind("*")
    if star >= 0:
        given = body[star + 1:]
        body = body[:star]
        if len(given) != 2 or any(c not in "0123456789abcdefABCDEF" for c in given):
            raise _LineError(f"checksum {given!r} is not two hex digits", "checksum", checksum=True)
        if int(given, 16) != line_checksum(body):
            raise _LineError(f"checksum {given} does not match the line (computed "
                             f"{line_checksum(body):02X})", "checksum", checksum=True)
    elif require_checksum:
        raise _LineError("no '*HH' checksum on the line and require_checksum is set", "checksum",
                         checksum=True)
    fields = body.split(",")
    if not 3 <= len(fields) <= 5:
        raise _LineError(f"expected 3 to 5 comma-separated fields, got {len(fields)}")
    values = []
    for name, f in zip(("timestamp_s", "a", "e"), fields[:3]):
        try:
            v = float(f)
        except ValueError:
            raise _LineError(f"{name} {f!r} is not a number", name) from None
        if not math.isfinite(v):
            raise _LineError(f"{name} {f!r} is not finite", name)
        values.append(v)
    face = None
    if len(fields) >= 4:
        key = fields[3].strip().lower()
        if key not in _FACES:
            raise _LineError(f"face {fields[3]!r} is not L/R/left/right/I/II/-", "face")
        face = _FACES[key]
    seq = None
    if len(fields) == 5:
        try:
            seq = int(fields[4])
        except ValueError:
            raise _LineError(f"seq {fields[4]!r} is not an integer", "seq") from None
    a = wrap_azimuth(float(to_internal(values[1], angle_unit)))
    e = wrap_elevation(float(to_internal(values[2], angle_unit)))
    return AngleReading(timestamp_s=values[0], a_rad=a, e_rad=e, face=face, compensator=None,
                        source=source, seq=seq, time_window_s=0.0)


def read_encoder_log(path, *, angle_unit: str = "deg", require_checksum: bool = False) -> list[AngleReading]:
    """All readings of a log file in the line format; :class:`FileFormatError` (with line number and
    field) on the first bad line or on timestamps that do not increase."""
    out: list[AngleReading] = []
    path = os.fspath(path)
    check_input(path)  # a FIFO or a device would be read for ever
    with open(path, encoding="ascii", errors="replace") as fh:
        for number, line in enumerate(fh, start=1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            try:
                r = parse_encoder_line(text, angle_unit=angle_unit, require_checksum=require_checksum,
                                       source=f"file:{path}")
            except _LineError as err:
                raise FileFormatError(f"{err} in {text!r}", path=path, line=number, field=err.field) from None
            if out and r.timestamp_s <= out[-1].timestamp_s:
                raise FileFormatError(f"timestamp {r.timestamp_s!r} does not increase (previous "
                                      f"{out[-1].timestamp_s!r})", path=path, line=number, field="timestamp_s")
            out.append(r)
    return out


class EncoderStreamReader:
    """Reads a device that streams lines of the format (an :class:`AngleReader`).

    ``read()`` returns the next good line as an :class:`AngleReading` (timestamp from the device).  A line
    that is damaged, incomplete or out of order is discarded and counted in :attr:`lost_frames`: for a
    stream each discarded line is a lost reading, which :func:`~theograph.instruments.recorder.record_stream`
    reports as a gap.  After the port is (re)opened the first line is discarded too, since it may have
    begun before we listened.  Iterating over the reader yields readings until an error is raised.

    Parameters
    ----------
    port: pyserial-like port object or URL string.
    timeout_s: longest wait for the next good line before :class:`InstrumentTimeout`.
    angle_unit: unit of the angle fields (a name known to :func:`theograph.units.to_internal`).
    require_checksum: reject lines without ``*HH``.
    """

    kind = "encoder-stream"
    streaming = True

    def __init__(self, port, *, baudrate: int = 115200, timeout_s: float = 1.0, angle_unit: str = "deg",
                 require_checksum: bool = False, max_line_bytes: int = 256, reconnect: bool = True,
                 serial_kwargs: dict | None = None):
        if angle_unit not in ANGLE_UNITS:
            raise InputError(f"unknown angle unit {angle_unit!r}; expected one of {sorted(ANGLE_UNITS)}")
        self.timeout_s = float(timeout_s)
        self.angle_unit = angle_unit
        self.require_checksum = require_checksum
        self.max_line_bytes = max_line_bytes
        self.link = SerialLink(port, baudrate=baudrate, serial_kwargs=serial_kwargs, reconnect=reconnect)
        #: lines discarded because they were damaged, incomplete, or out of order
        self.lost_frames = 0
        #: the same, by reason ('checksum', 'format', 'order', 'resync', 'overlong')
        self.faults: Counter = Counter()
        self._last: AngleReading | None = None
        self._seen_open = -1  # value of link.reopened for which the first line was already discarded
        self.last_error: str | None = None

    @property
    def source(self) -> str:
        return f"{self.kind}:{self.link.name}"

    def _discard(self, reason: str, raw: bytes, detail: str):
        self.lost_frames += 1
        self.faults[reason] += 1
        self.last_error = f"{detail} in {quote_bytes(raw)}"

    def read(self) -> AngleReading:
        deadline = time.monotonic() + self.timeout_s
        last_bad: tuple[type, str, bytes] | None = None
        while True:
            try:
                raw = self.link.read_until(b"\n", deadline)
            except InstrumentTimeout as err:
                if len(self.link.buffer) > self.max_line_bytes:
                    self._discard("overlong", bytes(self.link.buffer), "line longer than max_line_bytes")
                    self.link.buffer.clear()
                if last_bad is not None:
                    cls, msg, data = last_bad
                    raise cls(f"no good line from {self.link.name!r} within {self.timeout_s:g} s; last "
                              f"bad line: {msg}", received=data) from err
                raise InstrumentTimeout(f"no line from {self.link.name!r} within {self.timeout_s:g} s; "
                                        f"partial data {quote_bytes(err.received)}", received=err.received) from err
            if self._seen_open != self.link.reopened:
                # the first line after opening may be the tail of a line sent before we listened
                self._seen_open = self.link.reopened
                self._last = None
                if raw.strip():
                    self._discard("resync", raw, "first line after (re)opening the port")
                continue
            text = raw.decode("latin-1").strip()  # one character per byte, so checksums see the bytes
            if not text or text.startswith("#"):
                continue
            try:
                r = parse_encoder_line(text, angle_unit=self.angle_unit, require_checksum=self.require_checksum,
                                       source=self.source)
            except _LineError as err:
                cls = InstrumentChecksumError if err.checksum else InstrumentProtocolError
                self._discard("checksum" if err.checksum else "format", raw, str(err))
                last_bad = (cls, f"{err}: {quote_bytes(raw)}", raw)
                continue
            prev = self._last
            if prev is not None and (r.timestamp_s <= prev.timestamp_s or
                                     (r.seq is not None and prev.seq is not None and r.seq <= prev.seq)):
                self._discard("order", raw, f"timestamp/seq ({r.timestamp_s!r}, {r.seq!r}) not after "
                                            f"({prev.timestamp_s!r}, {prev.seq!r})")
                last_bad = (InstrumentProtocolError, f"out of order: {quote_bytes(raw)}", raw)
                continue
            self._last = r
            return r

    def __iter__(self):
        while True:
            yield self.read()

    def close(self):
        self.link.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
