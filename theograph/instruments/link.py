"""A serial port with deadlines, a receive buffer and reconnection.

Every driver talks through a :class:`SerialLink`.  It accepts either an already-open pyserial-like port
object or a string for :func:`serial.serial_for_url` (a device path such as ``/dev/ttyUSB0``, a pty path,
``socket://host:port``, ``loop://``...).  Reads never block past the deadline the caller gives; bytes that
arrive are kept in :attr:`SerialLink.buffer` so that a frame finder can look at them before consuming.

When the port fails (``SerialException``/``OSError``: cable pulled, USB adapter re-enumerated, pty closed)
the link marks itself broken and raises :class:`InstrumentDisconnected`; the next operation tries to reopen
it (by URL, or by ``close()``/``open()`` on a borrowed port object that supports it).
"""

from __future__ import annotations

import os
import time

import serial

from theograph.errors import InputError
from theograph.instruments.errors import InstrumentDisconnected, InstrumentTimeout, quote_bytes

try:  # pyserial's posix backend lets termios.error (not an OSError) through from tcflush on a dead pty
    import termios as _termios

    _PORT_ERRORS: tuple = (serial.SerialException, OSError, _termios.error)
except ImportError:  # pragma: no cover - not posix
    _PORT_ERRORS = (serial.SerialException, OSError)

#: longest single blocking read; short so deadlines are honoured to within a few milliseconds
POLL_S = 0.01


class SerialLink:
    """Byte transport for the drivers.

    Parameters
    ----------
    port: an open pyserial-like object (``read``, ``write``, ``timeout``, ``in_waiting``) or a URL/path.
    baudrate: used when the link opens the port itself (ignored for borrowed ports and ``socket://``).
    serial_kwargs: further keyword arguments for :func:`serial.serial_for_url` (bytesize, parity, ...).
    reconnect: try to reopen the port after it failed.
    """

    def __init__(self, port, *, baudrate: int = 9600, serial_kwargs: dict | None = None,
                 reconnect: bool = True):
        self.buffer = bytearray()
        self.reconnect = reconnect
        self.reopened = 0  # how many times the port was reopened after a failure
        self._baudrate = baudrate
        self._serial_kwargs = dict(serial_kwargs or {})
        self._broken: Exception | None = None
        if isinstance(port, (str, os.PathLike)):
            self._url: str | None = os.fspath(port)
            self._owns = True
            self._port = None
            self._open_url()
        else:
            if not (hasattr(port, "read") and hasattr(port, "write")):
                raise InputError(f"expected a pyserial port object or a URL string, got {port!r}")
            self._url = None
            self._owns = False
            self._port = port
        self.name = self._url if self._url is not None else str(getattr(port, "port", None) or port)

    # -- opening and closing -------------------------------------------------------------------------
    def _open_url(self):
        try:
            self._port = serial.serial_for_url(self._url, baudrate=self._baudrate, timeout=POLL_S,
                                               write_timeout=1.0, **self._serial_kwargs)
        except _PORT_ERRORS + (ValueError,) as err:
            self._port = None
            # pyserial's message repeats the errno and the port: keep the operating system's reason only
            inner = err.__cause__ or err.__context__
            reason = (inner.strerror if isinstance(inner, OSError) and inner.strerror else None) or str(err)
            raise InstrumentDisconnected(f"cannot open port {self._url!r}: {reason}") from err

    def _ensure_open(self):
        if self._port is not None and self._broken is None:
            return
        if self._broken is not None and not self.reconnect:
            raise InstrumentDisconnected(f"port {self.name!r} failed earlier ({self._broken}) and "
                                         "reconnect is off")
        if self._url is not None:
            if self._port is not None:
                try:
                    self._port.close()
                except Exception:  # noqa: BLE001 - the port is already broken; closing is best effort
                    pass
                self._port = None
            self._open_url()
        else:
            try:
                self._port.close()
                self._port.open()
            except _PORT_ERRORS + (AttributeError,) as err:
                raise InstrumentDisconnected(f"cannot reopen port {self.name!r}: {err}") from err
        self._broken = None
        self.buffer.clear()
        self.reopened += 1

    def _fail(self, err: Exception, doing: str):
        self._broken = err
        self.buffer.clear()
        raise InstrumentDisconnected(f"port {self.name!r} failed while {doing}: {err}") from err

    def close(self):
        """Close the port if this link opened it; a borrowed port is left open for its owner."""
        if self._owns and self._port is not None:
            try:
                self._port.close()
            finally:
                self._port = None

    @property
    def port(self):
        """The underlying pyserial object (None while a URL-opened port is closed)."""
        return self._port

    # -- writing ---------------------------------------------------------------------------------------
    def write(self, data: bytes):
        self._ensure_open()
        try:
            self._port.write(data)
            flush = getattr(self._port, "flush", None)
            if flush is not None:
                flush()
        except _PORT_ERRORS as err:
            self._fail(err, f"writing {quote_bytes(data)}")

    # -- reading ---------------------------------------------------------------------------------------
    def fill(self, deadline: float) -> int:
        """Wait (until ``deadline``, a ``time.monotonic`` value) for bytes and append them to
        :attr:`buffer`.  Returns how many arrived (0 on timeout)."""
        self._ensure_open()
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return 0
        try:
            want = POLL_S if remaining >= POLL_S else remaining
            if self._port.timeout != want:  # setting it reconfigures the port (a tcsetattr on posix)
                self._port.timeout = want
            waiting = self._port.in_waiting
            data = self._port.read(max(1, waiting))
        except _PORT_ERRORS as err:
            self._fail(err, "reading")
        self.buffer.extend(data)
        return len(data)

    def consume(self, n: int) -> bytes:
        out = bytes(self.buffer[:n])
        del self.buffer[:n]
        return out

    def read_until(self, terminator: bytes, deadline: float) -> bytes:
        """The bytes up to (excluding) the next ``terminator``; raises :class:`InstrumentTimeout` at the
        deadline, leaving any partial frame in :attr:`buffer`."""
        start = 0
        while True:
            k = self.buffer.find(terminator, start)
            if k >= 0:
                line = self.consume(k)
                del self.buffer[:len(terminator)]
                return line
            start = max(0, len(self.buffer) - len(terminator) + 1)
            if time.monotonic() >= deadline:
                raise InstrumentTimeout(
                    f"no {quote_bytes(terminator)}-terminated answer from {self.name!r} in time; "
                    f"received {quote_bytes(bytes(self.buffer))}", received=bytes(self.buffer))
            self.fill(deadline)

    def discard_input(self):
        """Forget buffered bytes and whatever the OS holds for us (stale answers)."""
        self.buffer.clear()
        if self._port is None or self._broken is not None:
            return
        try:
            reset = getattr(self._port, "reset_input_buffer", None)
            if reset is not None:
                reset()
        except _PORT_ERRORS as err:
            self._fail(err, "discarding input")

    def drain(self, quiet_s: float, max_s: float) -> bytes:
        """Read and discard until the line has been quiet for ``quiet_s`` (at most ``max_s``).  Used after a
        failed exchange so that a late answer cannot be mistaken for the answer to the retry."""
        self.buffer.clear()
        dropped = bytearray()
        t_end = time.monotonic() + max_s
        last = time.monotonic()
        while True:
            now = time.monotonic()
            if now - last >= quiet_s or now >= t_end:
                break
            if self.fill(min(t_end, last + quiet_s)):
                last = time.monotonic()
                dropped.extend(self.buffer)
                self.buffer.clear()
        return bytes(dropped)
