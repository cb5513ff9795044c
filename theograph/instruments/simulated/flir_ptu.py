"""A simulated FLIR / Directed Perception pan-tilt unit (ASCII command set)."""

from __future__ import annotations

import re
from collections import deque

from theograph.instruments.simulated.base import SimulatedSerialDevice
from theograph.instruments.simulated.motion import SlewAxes

_SET = re.compile(r"^(PP|TP)(-?\d+)$")


class SimulatedFlirPtu(SimulatedSerialDevice):
    """A PTU with resolutions ``pan_resolution_arcsec``/``tilt_resolution_arcsec`` per step and step
    limits; echo (``EE``/``ED``) and verbose/terse feedback (``FV``/``FT``) as the real unit.

    The true pose ``axes`` is kept in steps (pan, tilt).  Position answers are logged with
    ``meta = {'axis': 'pan'|'tilt', 'value': steps}``.  ``PN``/``PX``/``TN``/``TX`` answer the limits.

    For tests: :meth:`notice` puts an asynchronous limit notice (``!P``/``!T``, no line end, as the
    manuals show it) in front of the next answer; :meth:`force_position` makes the next position answers
    of an axis carry a given number instead of the true one (a damaged or nonsensical answer).
    """

    def __init__(self, *, pan_resolution_arcsec: float = 92.5714, tilt_resolution_arcsec: float = 46.2857,
                 pan_limits=(-3090, 3090), tilt_limits=(-907, 604), pan_steps: int = 0, tilt_steps: int = 0,
                 echo: bool = True, verbose: bool = False, rate_steps_s: float = 20000.0,
                 trajectory=None, **kwargs):
        self.pan_resolution_arcsec = pan_resolution_arcsec
        self.tilt_resolution_arcsec = tilt_resolution_arcsec
        self.pan_limits = pan_limits
        self.tilt_limits = tilt_limits
        self.echo = echo
        self.verbose = verbose
        self.axes = SlewAxes(float(pan_steps), float(tilt_steps), rate_rad_s=rate_steps_s,
                             trajectory=trajectory, shortest_a=False)
        self._rx = bytearray()
        self._notices = bytearray()
        self._forced = {"pan": deque(), "tilt": deque()}
        super().__init__(**kwargs)

    def notice(self, text: str = "!P"):
        """Send ``text`` (a limit notice) right before the next answer, without a line end."""
        with self._lock:
            self._notices.extend(text.encode("ascii"))

    def force_position(self, axis: str, steps: int, count: int = 1):
        """The next ``count`` position answers of ``axis`` ('pan'/'tilt') say ``steps``."""
        with self._lock:
            self._forced[axis].extend([int(steps)] * count)

    def on_replug(self):
        self._rx.clear()

    def on_receive(self, data: bytes):
        if self.echo:
            self.write_raw(data)
        self._rx.extend(data)
        while True:
            ends = [i for i in (self._rx.find(b" "), self._rx.find(b"\r"), self._rx.find(b"\n")) if i >= 0]
            if not ends:
                return
            k = min(ends)
            word = self._rx[:k].decode("ascii", errors="replace").strip().upper()
            del self._rx[:k + 1]
            if word:
                self._command(word)

    def _reply(self, text: str, meta: dict | None = None):
        with self._lock:
            notices = bytes(self._notices)
            self._notices.clear()
        if notices:
            self.write_raw(notices)
        self.send_message(text.encode("ascii") + b"\r\n", meta)

    def _command(self, word: str):
        t = self.now()
        pan, tilt = self.axes.pose(t)
        if word in ("PP", "TP"):
            axis = "pan" if word == "PP" else "tilt"
            value = int(round(pan if word == "PP" else tilt))
            with self._lock:
                if self._forced[axis]:
                    value = self._forced[axis].popleft()
            text = f"* Current {axis.capitalize()} position is {value}" if self.verbose else f"* {value}"
            self._reply(text, {"axis": axis, "value": value, "t_s": t})
        elif word in ("PR", "TR"):
            res = self.pan_resolution_arcsec if word == "PR" else self.tilt_resolution_arcsec
            axis = "Pan" if word == "PR" else "Tilt"
            self._reply(f"* {res:g} seconds arc per {axis} position" if self.verbose else f"* {res:g}")
        elif word in ("PN", "PX", "TN", "TX"):
            lo, hi = self.pan_limits if word[0] == "P" else self.tilt_limits
            which, axis = ("Minimum" if word[1] == "N" else "Maximum"), ("Pan" if word[0] == "P" else "Tilt")
            value = lo if word[1] == "N" else hi
            self._reply(f"* {which} {axis} position is {value}" if self.verbose else f"* {value}")
        elif (m := _SET.match(word)) is not None:
            value = int(m.group(2))
            lo, hi = self.pan_limits if m.group(1) == "PP" else self.tilt_limits
            name = "Pan" if m.group(1) == "PP" else "Tilt"
            if value > hi:
                self._reply(f"! Maximum allowable {name} position is {hi}")
            elif value < lo:
                self._reply(f"! Minimum allowable {name} position is {lo}")
            else:
                ta, te = self.axes.target(t)
                if m.group(1) == "PP":
                    self.axes.set_target(float(value), te, t)
                else:
                    self.axes.set_target(ta, float(value), t)
                self._reply("*")
        elif word in ("EE", "ED"):
            self.echo = word == "EE"
            self._reply("*")
        elif word in ("FV", "FT"):
            self.verbose = word == "FV"
            self._reply("*")
        else:
            self._reply("! Illegal Command")
