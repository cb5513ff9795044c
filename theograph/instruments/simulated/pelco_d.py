"""A simulated Pelco-D pan-tilt head."""

from __future__ import annotations

import math

from theograph.instruments.pelco_d import (
    ANSWER_PAN,
    ANSWER_TILT,
    FRAME_LEN,
    QUERY_PAN,
    QUERY_TILT,
    SET_PAN,
    SET_TILT,
    SYNC,
)
from theograph.instruments.simulated.base import SimulatedSerialDevice
from theograph.instruments.simulated.motion import SlewAxes
from theograph.units import deg_from_rad, rad_from_deg, wrap_two_pi


def _frame(address: int, cmd2: int, value: int) -> bytes:
    # written out here rather than imported so that the simulator checks the driver's framing
    body = [address, 0x00, cmd2, (value >> 8) & 0xFF, value & 0xFF]
    return bytes([0xFF] + body + [sum(body) % 256])


class SimulatedPelcoD(SimulatedSerialDevice):
    """A Pelco-D head at ``address`` that answers pan/tilt queries and moves to absolute set points.

    The true pose is ``axes`` (radians, theograph conventions); ``tilt_sign=-1`` makes the head count tilt
    the other way, as some makers do.  Answers are logged with ``meta = {'axis': 'pan'|'tilt', 'value':
    hundredths}``.
    """

    def __init__(self, *, address: int = 1, a_rad: float = 0.0, e_rad: float = 0.0, tilt_sign: int = 1,
                 rate_rad_s: float = float(rad_from_deg(500.0)), trajectory=None, **kwargs):
        self.address = address
        self.tilt_sign = tilt_sign
        self.axes = SlewAxes(a_rad, e_rad, rate_rad_s=rate_rad_s, trajectory=trajectory)
        self._rx = bytearray()
        super().__init__(**kwargs)

    def on_replug(self):
        self._rx.clear()

    @staticmethod
    def _hundredths(angle_rad: float) -> int:
        return int(round(float(deg_from_rad(wrap_two_pi(angle_rad))) * 100.0)) % 36000

    def on_receive(self, data: bytes):
        self._rx.extend(data)
        while True:
            k = self._rx.find(SYNC)
            if k < 0:
                self._rx.clear()
                return
            del self._rx[:k]
            if len(self._rx) < FRAME_LEN:
                return
            f = bytes(self._rx[:FRAME_LEN])
            if sum(f[1:6]) % 256 != f[6]:
                del self._rx[:1]
                continue
            del self._rx[:FRAME_LEN]
            if f[1] != self.address:
                continue
            self._command(f[3], (f[4] << 8) | f[5])

    def _command(self, cmd2: int, value: int):
        t = self.now()
        a, e = self.axes.pose(t)
        if cmd2 == QUERY_PAN:
            v = self._hundredths(a)
            self.send_message(_frame(self.address, ANSWER_PAN, v), {"axis": "pan", "value": v, "t_s": t})
        elif cmd2 == QUERY_TILT:
            v = self._hundredths(self.tilt_sign * e)
            self.send_message(_frame(self.address, ANSWER_TILT, v), {"axis": "tilt", "value": v, "t_s": t})
        elif cmd2 == SET_PAN:
            self.axes.set_target(float(rad_from_deg(value / 100.0)), self.axes.target(t)[1], t)
        elif cmd2 == SET_TILT:
            tilt = float(rad_from_deg(value / 100.0))
            tilt = tilt - 2 * math.pi if tilt > math.pi else tilt
            self.axes.set_target(self.axes.target(t)[0], self.tilt_sign * tilt, t)
