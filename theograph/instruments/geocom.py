"""Leica total stations over GeoCOM (ASCII RPC), using the ``geocompy`` package for the RPC layer.

GeoCOM requests are ``%R1Q,<rpc>,<trid>[,<crc>]:<args>\\r\\n`` and answers ``%R1P,<com_rc>,<trid>[,<crc>]:
<rc>,<values>\\r\\n``.  geocompy builds the requests, numbers the transactions, parses the answers and checks
the optional CRC-16 (``checksum=True``, instruments that support it).  theograph adds the transport
underneath (:class:`GeoComLinkConnection`): deadlines, resynchronisation on the ``%R1P`` frame start,
rejection of late answers by transaction id, and reconnection; and the layer above: retries and the
mapping of return codes to theograph's exceptions.

RPCs used: 2003 ``TMC_GetAngle1`` (Hz, V, accuracy, inclinations, face; the default for readings) or 2107
``TMC_GetAngle5`` (Hz, V only), 2026 ``TMC_GetFace``, 2007 ``TMC_GetInclineSwitch`` (compensator on/off)
and 9027 ``AUT_MakePositioning``.  Angles travel in radians; V is the zenith distance, mapped to the
elevation axis angle ``e = pi/2 - V``.
"""

from __future__ import annotations

import math
import re
import time

from theograph.errors import InputError, InstrumentError
from theograph.instruments._polled import PolledDriver
from theograph.instruments.base import AngleReading, wrap_azimuth, wrap_elevation
from theograph.instruments.errors import (
    DriverError,
    InstrumentChecksumError,
    InstrumentDisconnected,
    InstrumentProtocolError,
    InstrumentRefused,
    InstrumentTimeout,
    quote_bytes,
)
from theograph.instruments.link import SerialLink
from theograph.units import TWO_PI

try:
    from geocompy.communication import Connection as _GeocompyConnection
    from geocompy.geo import GeoCom
    from geocompy.geo.gcdata import ATR, Face, Inclination, Position
except ImportError as _err:  # pragma: no cover - exercised only without the dependency
    _GEOCOMPY_IMPORT_ERROR: ImportError | None = _err
    _GeocompyConnection = object
else:
    _GEOCOMPY_IMPORT_ERROR = None

_TRID = re.compile(r"^%R1Q,\d+,(\d+)")
_ANSWER_TRID = re.compile(r"^%R1P,\d+,(\d+)")
_FRAME_START = "%R1P,"

#: RPC return codes of TMC_GetAngle that still deliver the angles, by number, with their names in Leica's
#: GeoCOM reference manual (geocompy names some of them differently); a reading that came with one of them
#: carries the name in ``AngleReading.flags``
ANGLE_WARNINGS = {
    1283: "TMC_NO_FULL_CORRECTION",  # measurement without full correction
    1284: "TMC_ACCURACY_GUARANTEE",  # accuracy can not be guaranteed
    1285: "TMC_ANGLE_OK",  # only the angle measurement is valid
    1288: "TMC_ANGLE_NOT_FULL_CORR",  # only the angles are valid, not fully corrected
    1289: "TMC_ANGLE_NO_ACC_GUARANTY",  # only the angles are valid, accuracy can not be guaranteed
}
#: slack on the range [0, 2 pi) of Hz and V answers (the instrument's own rounding)
_RANGE_SLACK_RAD = 1e-9
#: RPC return codes worth repeating
_TRANSIENT = ("TMC_BUSY", "COM_SRVR_RX_CHECKSUM_ERROR", "COM_CANT_DECODE_REQ", "AUT_DEV_ERROR",
              "AUT_ACCURACY")
_INCLINATION = {"measure": "MEASURE", "auto": "AUTO", "model": "MODEL"}


class _AllDigits(float):
    """A float that geocompy writes with all the decimals it rounds it to.  geocompy rounds a float argument
    to the instrument's precision (COM_GetDoublePrecision, 15 decimals by default) and then formats it with
    ``{:f}``, which keeps 6 decimals: 1e-6 rad, 0.2 arcsec, coarser than the instruments' resolution."""

    ndigits = 15

    def __round__(self, ndigits=None):
        if ndigits is None:
            return round(float(self))
        out = _AllDigits(round(float(self), ndigits))
        out.ndigits = ndigits
        return out

    def __format__(self, spec):
        return format(float(self), f".{self.ndigits}f" if spec == "f" else spec)


class GeoComLinkConnection(_GeocompyConnection):
    """A geocompy ``Connection`` on a :class:`SerialLink`.

    ``exchange`` sends one request and returns the answer line that carries the request's transaction
    id: garbage before ``%R1P`` is cut away, lines without it and answers to earlier (timed-out) requests
    are skipped.  Failures are raised as the builtin exceptions geocompy expects (TimeoutError,
    ConnectionError, ValueError); the theograph exception behind them is kept in :attr:`last_error`.
    """

    def __init__(self, link: SerialLink, timeout_s: float, faults):
        self.link = link
        self.timeout_s = timeout_s
        self.faults = faults
        self.last_error: DriverError | None = None

    def is_open(self) -> bool:
        return self.link.port is not None

    def send_binary(self, data: bytes) -> None:
        try:
            self.link.write(data if data.endswith(b"\r\n") else data + b"\r\n")
        except InstrumentDisconnected as err:
            self.last_error = err
            raise ConnectionError(str(err)) from err

    def send(self, message: str) -> None:
        self.send_binary(message.encode("ascii"))

    def _receive(self, trid: str | None) -> str:
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                raw = self.link.read_until(b"\r\n", deadline)
            except InstrumentTimeout as err:
                self.last_error = err
                raise TimeoutError(str(err)) from err
            except InstrumentDisconnected as err:
                self.last_error = err
                raise ConnectionError(str(err)) from err
            text = raw.decode("latin-1")
            k = text.rfind(_FRAME_START)
            if k < 0:
                if text:
                    self.faults["garbage_bytes"] += len(raw) + 2
                continue
            if k:
                self.faults["garbage_bytes"] += k
            text = text[k:]
            if not text.isascii():
                # damaged in transit (GeoCOM is pure ASCII); fail now rather than wait for the timeout
                self.last_error = InstrumentProtocolError(
                    f"GeoCOM answer with non-ASCII bytes: {quote_bytes(raw)}", received=raw)
                raise ValueError(str(self.last_error))
            m = _ANSWER_TRID.match(text)
            if trid is not None and m is not None and m.group(1) != trid:
                self.faults["stale"] += 1
                continue
            return text

    def receive_binary(self) -> bytes:
        return self._receive(None).encode("ascii")

    def receive(self) -> str:
        return self._receive(None)

    def exchange(self, cmd: str) -> str:
        self.last_error = None
        try:
            self.link.discard_input()
        except InstrumentDisconnected as err:
            self.last_error = err
            raise ConnectionError(str(err)) from err
        self.send(cmd)
        m = _TRID.match(cmd)
        return self._receive(m.group(1) if m else None)

    def exchange_binary(self, data: bytes) -> bytes:
        return self.exchange(data.decode("ascii")).encode("ascii")

    def close(self) -> None:
        self.link.close()

    def reset(self) -> None:
        self.link.discard_input()


class LeicaGeoCom(PolledDriver):
    """Driver of a Leica total station over GeoCOM (an :class:`AngleReader` and a :class:`Pointer`).

    Parameters
    ----------
    port: pyserial-like port object or URL string.
    checksum: use GeoCOM's CRC-16 on requests and answers (instruments from TPS1200 on).  Without it a
        damaged digit inside a number cannot be detected: GeoCOM ASCII has no other integrity check.
    angle_rpc: 2003 (TMC_GetAngle1: angles, inclinations and face; default) or 2107 (TMC_GetAngle5).
    inclination: 'auto', 'measure' or 'model' (TMC_INCLINE_PRG of the angle measurement).
    positioning_timeout_s: how long ``point_to`` waits for AUT_MakePositioning to answer.
    connect_attempts: tries of COM_NullProc when connecting.
    Other parameters: see :class:`theograph.instruments._polled.PolledDriver`.

    Connecting runs geocompy's handshake (COM_NullProc, COM_GetDoublePrecision, instrument name, serial
    number and versions) and takes about a second.
    """

    kind = "geocom"

    def __init__(self, port, *, baudrate: int = 19200, timeout_s: float = 1.0, retries: int = 2,
                 retry_wait_s: float = 0.05, checksum: bool = False, angle_rpc: int = 2003,
                 inclination: str = "auto", positioning_timeout_s: float = 60.0, connect_attempts: int = 2,
                 clock=time.time, reconnect: bool = True, serial_kwargs: dict | None = None):
        if _GEOCOMPY_IMPORT_ERROR is not None:
            raise InstrumentError("the Leica GeoCOM driver needs the 'geocompy' package "
                                  f"(pip install geocompy): {_GEOCOMPY_IMPORT_ERROR}")
        if angle_rpc not in (2003, 2107):
            raise InputError(f"angle_rpc must be 2003 (TMC_GetAngle1) or 2107 (TMC_GetAngle5), got {angle_rpc!r}")
        if inclination not in _INCLINATION:
            raise InputError(f"inclination must be one of {sorted(_INCLINATION)}, got {inclination!r}")
        super().__init__(port, baudrate=baudrate, timeout_s=timeout_s, retries=retries,
                         retry_wait_s=retry_wait_s, clock=clock, reconnect=reconnect,
                         serial_kwargs=serial_kwargs)
        self.angle_rpc = angle_rpc
        self.inclination = Inclination[_INCLINATION[inclination]]
        self.positioning_timeout_s = positioning_timeout_s
        self.connection = GeoComLinkConnection(self.link, self.timeout_s, self.faults)
        try:
            self.geocom = GeoCom(self.connection, attempts=connect_attempts, checksum=checksum)
        except ConnectionRefusedError as err:
            self.link.close()
            why = self.connection.last_error
            raise InstrumentTimeout(f"no GeoCOM instrument answers on {self.link.name!r}"
                                    + (f": {why}" if why else "")) from err
        try:
            self.compensator_on = self.get_compensator_status()
        except Exception:
            self.link.close()
            raise

    # -- RPC with retries and error mapping ------------------------------------------------------------
    def _rpc(self, what: str, call, *, accept=("OK",), warnings=(), check=None, timeout_s: float | None = None):
        """Run ``call`` with retries; the answer is returned when its return code is named in ``accept`` or
        its number is in ``warnings`` (and ``check(response)``, if given, raises no DriverError; what it
        raises is retried like any exchange that failed), else mapped to an exception."""
        def once():
            self.connection.timeout_s = self.timeout_s if timeout_s is None else timeout_s
            try:
                response = call()
            except (ValueError, TypeError, IndexError, UnicodeError) as err:
                # geocompy's parser met something it did not expect in an answer
                raise InstrumentProtocolError(f"GeoCOM {what}: cannot parse the answer ({err})") from err
            finally:
                self.connection.timeout_s = self.timeout_s
            code = response.error.name
            received = response.response.encode("ascii", errors="replace") if response.response else None
            if code in accept or int(response.error) in warnings:
                return response if check is None else check(response)
            cause = self.connection.last_error
            if code == "COM_FAILED" and isinstance(cause, DriverError):
                raise type(cause)(str(cause), received=cause.received)
            text = f"GeoCOM {what} ({response.rpcname}): {code}; answer {response.response!r}"
            if code == "COM_TIMEDOUT":
                raise InstrumentTimeout(str(cause) if cause else text, received=received)
            if code == "COM_CANT_SEND":
                raise InstrumentDisconnected(str(cause) if cause else text, received=received)
            if code == "COM_CLNT_RX_CHECKSUM_ERROR":
                raise InstrumentChecksumError(text, received=received)
            if code.startswith("COM_") or code in _TRANSIENT:
                raise InstrumentProtocolError(text, received=received)
            raise InstrumentRefused(text, received=received)

        return self._retrying(f"GeoCOM {what}", once)

    def get_compensator_status(self) -> bool:
        """TMC_GetInclineSwitch: is the dual-axis compensator on?"""
        response = self._rpc("compensator status", self.geocom.tmc.get_compensator_status)
        if not isinstance(response.params, bool):
            raise InstrumentProtocolError(f"GeoCOM TMC_GetInclineSwitch gave no value: {response.response!r}")
        return response.params

    def get_face(self) -> str:
        """TMC_GetFace: 'left' (face I) or 'right' (face II)."""
        response = self._rpc("face", self.geocom.tmc.get_face)
        if response.params is None:
            raise InstrumentProtocolError(f"GeoCOM TMC_GetFace gave no value: {response.response!r}")
        return "left" if response.params == Face.F1 else "right"

    def read(self) -> AngleReading:
        """One angle measurement (RPC ``angle_rpc``), stamped at the middle of the exchange."""
        if self.angle_rpc == 2003:
            call = lambda: self.geocom.tmc.get_angle_inclination(self.inclination)  # noqa: E731
            n_values = 9
        else:
            call = lambda: self.geocom.tmc.get_angle(self.inclination)  # noqa: E731
            n_values = 2

        def checked(response):
            values = response.params
            if not isinstance(values, tuple) or len(values) != n_values:
                raise InstrumentProtocolError(f"GeoCOM angle answer without {n_values} values: "
                                              f"{response.response!r}")
            hz, v = float(values[0]), float(values[1])
            if not (math.isfinite(hz) and math.isfinite(v)):
                raise InstrumentProtocolError(f"GeoCOM angle answer with non-finite angles: {response.response!r}")
            if not all(-_RANGE_SLACK_RAD <= x < TWO_PI + _RANGE_SLACK_RAD for x in (hz, v)):
                # not an angle the instrument can read: a damaged digit (no CRC) or a broken instrument
                self.faults["out_of_range"] += 1
                raise InstrumentProtocolError(f"GeoCOM angle answer outside [0, 2 pi) rad: Hz {hz!r}, V {v!r} "
                                              f"in {response.response!r}")
            return response, values, hz, v

        ((response, values, hz, v), t, window) = self._timed(
            lambda: self._rpc("angle measurement", call, warnings=tuple(ANGLE_WARNINGS), check=checked))
        warning = ANGLE_WARNINGS.get(int(response.error))
        if warning is not None:
            self.faults[warning] += 1
        e = wrap_elevation(0.5 * math.pi - v)
        if n_values == 9:
            face = "left" if values[8] == Face.F1 else "right"
            compensator = (float(values[4]), float(values[5])) if self.compensator_on else None
        else:
            face = "left" if e < 0.5 * math.pi else "right"
            compensator = None
        return AngleReading(timestamp_s=t, a_rad=wrap_azimuth(hz), e_rad=e, face=face,
                            compensator=compensator, source=self.source, time_window_s=window,
                            flags=() if warning is None else (warning,))

    def point_to(self, a_rad: float, e_rad: float, *, wait: bool = True, precise: bool = False) -> None:
        """AUT_MakePositioning to Hz = a, V = pi/2 - e (face right for e above pi/2).  The instrument
        answers only when it has arrived, so this always waits (``wait`` is accepted for the protocol)."""
        if not (math.isfinite(a_rad) and math.isfinite(e_rad)):
            raise InputError(f"point_to needs finite angles, got a_rad={a_rad!r}, e_rad={e_rad!r}")
        hz = _AllDigits(wrap_azimuth(a_rad))
        v = _AllDigits((0.5 * math.pi - wrap_elevation(e_rad)) % TWO_PI)
        posmode = Position.PRECISE if precise else Position.NORMAL
        # RPC 9027 AUT_MakePositioning(Hz, V, POSMODE, ATRMODE, 0) as geocompy's aut.turn_to builds it, whose
        # float() would drop the digits _AllDigits keeps
        self._rpc("positioning", lambda: self.geocom.request(9027, [hz, v, posmode, ATR.POSITION, 0]),
                  timeout_s=self.positioning_timeout_s)
