"""FLIR / Directed Perception pan-tilt units (PTU-D46, D48, D100, D300, E-series) in ASCII mode.

Commands are ASCII terminated by a delimiter (a space here).  A command answers ``*`` (done), a query
``* <result>``, a failure ``! <message>``; lines end with CR (CR LF accepted).  The unit may echo the
command before its answer (echo mode ``EE``, the factory default) and may answer verbose (``* Current pan
position is 1000``) or terse (``* 1000``).  Text other than the echo of the current command in front of
``*`` is taken for garbage.

The protocol has no transaction ids, and a terse answer does not say what it answers: a late answer to
``PP`` would pass for the answer to the ``TP`` that follows.  So the driver makes every query answer name
its axis: it finds out at connect whether the unit answers verbose (from the answer to ``PR``), switches it
to verbose (``FV``) if not, asks again whenever a terse answer shows that the unit lost the setting (a
power cycle), and puts the unit back in terse mode at :meth:`FlirPtu.close`.  An answer that names the
other axis, or none, is skipped as a late answer to another query.  Asynchronous limit notices ``!P`` /
``!T`` are recognised anywhere in the stream (with or without a line end of their own), cut out of the
line they arrived in, counted and recorded; the answer around them is kept.

Positions are in steps; ``PR``/``TR`` give the resolution in arc seconds per step and ``PN``/``PX``/
``TN``/``TX`` the position limits, queried once when the driver is created.  A position answer outside the
limits cannot be the unit's position (a damaged digit: PTU ASCII has no checksum) and is refused as a
protocol error, which is retried.  A reading is ``PP`` then ``TP``: two exchanges, stamped at their middle.
"""

from __future__ import annotations

import math
import re
import time

from theograph.errors import InputError
from theograph.instruments._polled import PolledDriver
from theograph.instruments.base import AngleReading, wrap_azimuth, wrap_elevation
from theograph.instruments.errors import (
    DriverError,
    InstrumentProtocolError,
    InstrumentRefused,
    InstrumentTimeout,
    quote_bytes,
)
from theograph.units import arcsec_from_rad, rad_from_arcsec, wrap_pi

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_AXIS_WORD = re.compile(r"\b(pan|tilt)\b", re.IGNORECASE)
_LETTER = re.compile(r"[A-Za-z]")
#: an asynchronous limit notice: '!P' or '!T' (an error message is '! <text>', with a space)
_NOTICE = re.compile(rb"!([PT])(?![a-z])")
_QUERY_AXIS = {"P": "pan", "T": "tilt"}
#: queries whose answer names an axis in verbose mode
_AXIS_QUERIES = ("PP", "TP", "PR", "TR", "PN", "PX", "TN", "TX")
#: a position this many steps beyond a limit is still believed (the unit may overshoot by a step)
_LIMIT_SLACK_STEPS = 2


class FlirPtu(PolledDriver):
    """Driver of a FLIR/DP pan-tilt unit (an :class:`AngleReader` and a :class:`Pointer`).

    Parameters
    ----------
    port: pyserial-like port object or URL string.
    pan_sign, tilt_sign: +1 or -1 to flip an axis into the theograph conventions (pan clockwise from
        above, tilt up positive).
    position_tolerance_steps: ``point_to(wait=True)`` returns once both axes are this close (in steps).
    verbose_feedback: None (default): answers are made verbose for as long as the driver is connected and
        the unit's own setting is restored at :meth:`close`; True: verbose, left so at close; False: terse
        (``FT``) -- then a late answer for one axis can be taken for the other, as the protocol cannot tell
        them apart; use it only for a unit that has no verbose mode.
    Other parameters: see :class:`theograph.instruments._polled.PolledDriver`.

    Attributes: ``pan_resolution_arcsec``, ``tilt_resolution_arcsec`` (arc seconds per step);
    ``pan_limits_steps``, ``tilt_limits_steps`` ((min, max), or None when the unit does not answer
    ``PN``/``PX``/``TN``/``TX``; then a position beyond half a turn either way is refused); ``verbose``
    (the answers name their axis); ``limit_notices``: every ``!P``/``!T`` seen, as (clock time [s],
    'pan'|'tilt'), also counted in ``faults['limit_notice']`` and flagged (``'pan_limit'``/``'tilt_limit'``)
    on the reading during which it came.
    """

    kind = "flir-ptu"

    def __init__(self, port, *, baudrate: int = 9600, timeout_s: float = 0.3, retries: int = 2,
                 retry_wait_s: float = 0.02, pan_sign: int = 1, tilt_sign: int = 1,
                 position_tolerance_steps: int = 1, move_timeout_s: float = 30.0,
                 poll_interval_s: float = 0.02, verbose_feedback: bool | None = None, clock=time.time,
                 reconnect: bool = True, serial_kwargs: dict | None = None):
        if pan_sign not in (1, -1) or tilt_sign not in (1, -1):
            raise InputError(f"pan_sign and tilt_sign must be +1 or -1, got {pan_sign!r}, {tilt_sign!r}")
        super().__init__(port, baudrate=baudrate, timeout_s=timeout_s, retries=retries,
                         retry_wait_s=retry_wait_s, clock=clock, reconnect=reconnect,
                         serial_kwargs=serial_kwargs)
        self.pan_sign = pan_sign
        self.tilt_sign = tilt_sign
        self.tolerance_steps = int(position_tolerance_steps)
        self.move_timeout_s = move_timeout_s
        self.poll_interval_s = poll_interval_s
        self.limit_notices: list[tuple[float, str]] = []
        self._notices_seen: set[str] = set()
        self.verbose = False  # until the unit's mode is known, answers are taken as they come
        self._want_verbose = verbose_feedback is None or verbose_feedback
        self._restore: str | None = None  # the command that puts the unit back as it was found
        self._mode_lost = False
        self._reopened = self.link.reopened
        self.pan_limits_steps: tuple[int, int] | None = None
        self.tilt_limits_steps: tuple[int, int] | None = None
        try:
            # the first answer tells the unit's feedback mode; its value is asked again below, once the
            # answers name their axis (a first exchange cannot meet a late answer: the line was quiet)
            found_verbose = bool(_LETTER.search(self._retrying("PTU 'PR'", lambda: self._exchange_once("PR"))))
            if self._want_verbose:
                if not found_verbose:
                    self.command("FV")
                    if verbose_feedback is None:
                        self._restore = "FT"
                self.verbose = True
            elif found_verbose:
                self.command("FT")
            #: arc seconds per step of the pan and tilt axes, as the unit reports them
            self.pan_resolution_arcsec = self.query_number("PR")
            self.tilt_resolution_arcsec = self.query_number("TR")
            self.pan_limits_steps = self._limits("PN", "PX")
            self.tilt_limits_steps = self._limits("TN", "TX")
        except Exception:
            self.link.close()
            raise
        for name, res in (("PR", self.pan_resolution_arcsec), ("TR", self.tilt_resolution_arcsec)):
            if not (math.isfinite(res) and res > 0):
                self.link.close()
                raise InstrumentProtocolError(f"PTU resolution {name} is {res!r} arcsec/step; expected > 0")

    def _limits(self, low: str, high: str) -> tuple[int, int] | None:
        try:
            lo, hi = self.query_number(low), self.query_number(high)
        except InstrumentRefused:  # a unit without the limit queries
            return None
        return (int(lo), int(hi)) if lo <= hi else (int(hi), int(lo))

    # -- exchanges -------------------------------------------------------------------------------------
    def _take_notices(self, raw: bytes) -> bytes:
        """Cut limit notices out of ``raw``; record and count them."""
        found = _NOTICE.findall(raw)
        if not found:
            return raw
        now = self.clock()
        for which in found:
            axis = "pan" if which == b"P" else "tilt"
            self.faults["limit_notice"] += 1
            self.limit_notices.append((now, axis))
            self._notices_seen.add(axis)
        return _NOTICE.sub(b"", raw)

    def _exchange_once(self, command: str, axis: str | None = None) -> str:
        """Send ``command``; return the text after ``*`` of its answer.  With ``axis`` ('pan'/'tilt') and
        verbose answers, an answer that does not name that axis is skipped as a late answer to another
        query."""
        self.link.discard_input()
        self.link.write(command.encode("ascii") + b" ")
        deadline = self._deadline()
        while True:
            raw = self._take_notices(self.link.read_until(b"\r", deadline))
            text = raw.decode("ascii", errors="replace").strip("\n ")
            if not text:
                continue
            k = min((i for i in (text.find("*"), text.find("!")) if i >= 0), default=-1)
            if k < 0:
                self.faults["garbage_bytes"] += len(raw) + 1
                continue
            echo = text[:k].strip()
            if echo and echo.upper() != command.upper():
                # garbage ahead of the answer, or the tail of some other command's line
                self.faults["stale"] += 1
                continue
            body = text[k + 1:].strip()
            if text[k] == "!":
                raise InstrumentRefused(f"PTU refused {command!r}: {body!r}", received=raw)
            if axis is not None and self.verbose:
                named = {w.lower() for w in _AXIS_WORD.findall(body)}
                if named != {axis}:
                    if not named and _NUMBER.search(body):
                        # a terse value: either late from before the switch, or the unit was reset
                        self._mode_lost = True
                    self.faults["stale"] += 1
                    continue
            return body

    def _keep_mode(self):
        """Verbose again after the port was reopened or a terse answer showed the unit lost the setting."""
        if not self.verbose:
            return
        if self._mode_lost or self.link.reopened != self._reopened:
            self._mode_lost = False
            self._reopened = self.link.reopened
            self._exchange_once("FV")

    def command(self, command: str) -> str:
        """Send one command or query (without delimiter), with retries; returns the answer's text."""
        if not command or any(c.isspace() for c in command):
            raise InputError(f"a PTU command is one word without spaces, got {command!r}")

        def once():
            self._keep_mode()
            return self._exchange_once(command)

        return self._retrying(f"PTU {command!r}", once)

    def query_number(self, query: str) -> float:
        """A query whose answer carries exactly one number (``PP``, ``TP``, ``PR``, ``TR``...)."""
        axis = _QUERY_AXIS.get(query[:1].upper()) if query.upper() in _AXIS_QUERIES else None

        def once():
            self._keep_mode()
            body = self._exchange_once(query, axis=axis)
            numbers = _NUMBER.findall(body)
            if len(numbers) != 1:
                raise InstrumentProtocolError(f"PTU answer to {query!r} should hold one number: "
                                              f"{quote_bytes(body.encode())}", received=body.encode())
            return float(numbers[0])

        return self._retrying(f"PTU {query!r}", once)

    def query_steps(self, query: str) -> int:
        """A position query (``PP``/``TP``); an answer outside the unit's limits is a protocol error (retried)."""
        axis = _QUERY_AXIS.get(query[:1].upper())

        def once():
            self._keep_mode()
            body = self._exchange_once(query, axis=axis)
            numbers = _NUMBER.findall(body)
            if len(numbers) != 1 or float(numbers[0]) != int(float(numbers[0])):
                raise InstrumentProtocolError(f"PTU position answer to {query!r} is not one whole number: "
                                              f"{quote_bytes(body.encode())}", received=body.encode())
            steps = int(float(numbers[0]))
            lo, hi = self._position_range(axis)
            if not lo - _LIMIT_SLACK_STEPS <= steps <= hi + _LIMIT_SLACK_STEPS:
                self.faults["out_of_range"] += 1
                raise InstrumentProtocolError(f"PTU {axis} position {steps} steps (answer to {query!r}) lies "
                                              f"outside the unit's range {lo}..{hi}", received=body.encode())
            return steps

        return self._retrying(f"PTU {query!r}", once)

    def _position_range(self, axis: str | None) -> tuple[int, int]:
        limits = self.pan_limits_steps if axis == "pan" else self.tilt_limits_steps
        if limits is not None:
            return limits
        res = self.pan_resolution_arcsec if axis == "pan" else self.tilt_resolution_arcsec
        half_turn = math.ceil(float(arcsec_from_rad(math.pi)) / res)
        return -half_turn, half_turn

    # -- AngleReader / Pointer -----------------------------------------------------------------------
    def _angles(self, pan_steps: int, tilt_steps: int) -> tuple[float, float]:
        a = wrap_azimuth(self.pan_sign * float(rad_from_arcsec(pan_steps * self.pan_resolution_arcsec)))
        e = wrap_elevation(self.tilt_sign * float(rad_from_arcsec(tilt_steps * self.tilt_resolution_arcsec)))
        return a, e

    def read(self) -> AngleReading:
        """Pan then tilt, stamped at the middle; flagged 'pan_limit'/'tilt_limit' when a limit notice came."""
        self._notices_seen = set()
        t0 = self.clock()
        pan = self.query_steps("PP")
        tilt = self.query_steps("TP")
        t1 = self.clock()
        a, e = self._angles(pan, tilt)
        flags = tuple(f"{ax}_limit" for ax in ("pan", "tilt") if ax in self._notices_seen)
        return AngleReading(timestamp_s=0.5 * (t0 + t1), a_rad=a, e_rad=e, face=None, compensator=None,
                            source=self.source, time_window_s=t1 - t0, flags=flags)
    def steps_for(self, a_rad: float, e_rad: float) -> tuple[int, int]:
        """Nearest (pan, tilt) step positions for axis angles, taking the signed branch (-pi, pi]."""
        pan = round(float(arcsec_from_rad(wrap_pi(self.pan_sign * a_rad))) / self.pan_resolution_arcsec)
        tilt = round(float(arcsec_from_rad(wrap_pi(self.tilt_sign * e_rad))) / self.tilt_resolution_arcsec)
        return int(pan), int(tilt)

    def point_to(self, a_rad: float, e_rad: float, *, wait: bool = True) -> None:
        """``PP<n>``/``TP<n>`` to the nearest steps; with ``wait`` polls until within tolerance.  A target
        beyond the unit's limits is refused by the unit (:class:`InstrumentRefused` quoting its message)."""
        if not (math.isfinite(a_rad) and math.isfinite(e_rad)):
            raise InputError(f"point_to needs finite angles, got a_rad={a_rad!r}, e_rad={e_rad!r}")
        pan, tilt = self.steps_for(a_rad, e_rad)
        self.command(f"PP{pan}")
        self.command(f"TP{tilt}")
        if not wait:
            return
        t_end = time.monotonic() + self.move_timeout_s
        while True:
            p, t = self.query_steps("PP"), self.query_steps("TP")
            if abs(p - pan) <= self.tolerance_steps and abs(t - tilt) <= self.tolerance_steps:
                return
            if time.monotonic() >= t_end:
                raise InstrumentTimeout(f"PTU did not reach pan {pan}, tilt {tilt} steps within "
                                        f"{self.move_timeout_s:g} s (at {p}, {t})")
            time.sleep(self.poll_interval_s)

    def close(self):
        """Put the unit's feedback mode back as it was found (best effort), then close the port."""
        if self._restore is not None and self.link.port is not None:
            try:
                self._exchange_once(self._restore)
            except DriverError:
                pass  # a unit that is gone keeps whatever mode it wakes up in
            self._restore = None
        super().close()
