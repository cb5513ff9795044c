"""A simulated Leica total station speaking GeoCOM ASCII (the RPCs the driver uses and the handshake)."""

from __future__ import annotations

import math
import re

from theograph.instruments.simulated.base import SimulatedSerialDevice
from theograph.instruments.simulated.motion import SlewAxes
from theograph.units import rad_from_deg

_REQUEST = re.compile(r"^%R1Q,(\d+)(?:,(\d+))?(?:,(\d+))?:(.*)$")

RC_OK = 0
RC_IVPARAM = 2
RC_NOT_IMPL = 5
RC_COM_CANT_DECODE_REQ = 3080
RC_COM_SRVR_RX_CHECKSUM_ERROR = 3101


def crc16_arc(text: str) -> int:
    """CRC-16/ARC (poly 0x8005 reflected, init 0), the checksum GeoCOM uses; written independently of the
    driver's library so the simulator checks it."""
    crc = 0
    for byte in text.encode("ascii"):
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


class SimulatedGeoComStation(SimulatedSerialDevice):
    """A motorised total station: true pose ``axes`` in (Hz, V) [rad], compensator readings
    ``incline_rad = (cross, length)``, CRC answered when the request carries one.

    Angle answers are logged with ``meta = {'rpc': 2003|2107, 'hz': float, 'v': float, 'face': 0|1,
    'values': [...]}`` where hz and v are the numbers as transmitted.  ``received_targets`` holds the
    (Hz, V) of every AUT_MakePositioning as parsed from the request.

    For tests: :meth:`answer_angles` makes the next angle answers carry another return code (a warning
    such as 1289, or an error) and/or given Hz, V instead of the true ones.
    """

    def __init__(self, *, hz_rad: float = 0.0, v_rad: float = 0.5 * math.pi, incline_rad=(1.0e-5, -2.0e-5),
                 compensator: bool = True, rate_rad_s: float = float(rad_from_deg(500.0)), trajectory=None,
                 motorised: bool = True, **kwargs):
        self.axes = SlewAxes(hz_rad, v_rad, rate_rad_s=rate_rad_s, trajectory=trajectory)
        self.incline_rad = tuple(incline_rad)
        self.compensator = compensator
        self.motorised = motorised
        self._rx = bytearray()
        self._pending_answers: list[tuple[float, str, bool]] = []  # (device time, trid, crc)
        self._angle_answers: list[dict] = []
        self.received_targets: list[tuple[float, float]] = []
        super().__init__(**kwargs)

    def answer_angles(self, rc: int = RC_OK, hz_rad: float | None = None, v_rad: float | None = None,
                      count: int = 1):
        """The next ``count`` angle answers (RPC 2003/2107) carry return code ``rc`` and, where given,
        ``hz_rad``/``v_rad`` instead of the true pose."""
        with self._lock:
            self._angle_answers.extend([{"rc": rc, "hz": hz_rad, "v": v_rad}] * count)

    def on_replug(self):
        self._rx.clear()

    def on_receive(self, data: bytes):
        self._rx.extend(data)
        while True:
            k = self._rx.find(b"\n")
            if k < 0:
                return
            line = self._rx[:k].decode("ascii", errors="replace").strip("\r\n ")
            del self._rx[:k + 1]
            if line:
                self._request(line)

    def _pose(self, t: float) -> tuple[float, float]:
        hz, v = self.axes.pose(t)
        return hz % (2 * math.pi), v % (2 * math.pi)

    def _answer(self, trid: str, crc: bool, rc: int, values: list[str], meta: dict | None = None,
                at_s: float | None = None, com_rc: int = 0):
        body = ",".join([str(rc)] + values)
        head = f"%R1P,{com_rc},{trid}"
        text = f"{head}:{body}"
        if crc:
            text = f"{head},{crc16_arc(text)}:{body}"
        self.send_message(text.encode("ascii") + b"\r\n", meta, at_s=at_s)

    def _request(self, line: str):
        m = _REQUEST.match(line)
        if m is None:
            self._answer("0", False, RC_OK, [], com_rc=RC_COM_CANT_DECODE_REQ)
            return
        rpc, trid, crc_field, args = int(m.group(1)), m.group(2) or "0", m.group(3), m.group(4)
        crc = crc_field is not None
        if crc:
            plain = f"%R1Q,{rpc},{trid}:{args}"
            if int(crc_field) != crc16_arc(plain):
                self._answer(trid, crc, RC_OK, [], com_rc=RC_COM_SRVR_RX_CHECKSUM_ERROR)
                return
        params = args.split(",") if args else []
        t = self.now()
        hz, v = self._pose(t)
        face = 0 if v < math.pi else 1
        rc = RC_OK
        if rpc in (2003, 2107):
            with self._lock:
                forced = self._angle_answers.pop(0) if self._angle_answers else None
            if forced is not None:
                rc = forced["rc"]
                hz = hz if forced["hz"] is None else forced["hz"]
                v = v if forced["v"] is None else forced["v"]
        fixed = {0: [], 108: ["15"], 5004: ['"TS-SIM"'], 5003: ["424242"], 110: ["1", "60", "0"],
                 5034: ["9", "0", "0"]}
        if rpc in fixed:
            self._answer(trid, crc, RC_OK, fixed[rpc])
        elif rpc == 2003:
            values = [f"{hz:.12f}", f"{v:.12f}", "0.000004848", str(int(t * 1000)),
                      f"{self.incline_rad[0]:.12f}", f"{self.incline_rad[1]:.12f}", "0.000001",
                      str(int(t * 1000)), str(face)]
            self._answer(trid, crc, rc, values, {"rpc": 2003, "hz": float(values[0]), "rc": rc,
                                                 "v": float(values[1]), "face": face, "t_s": t})
        elif rpc == 2107:
            values = [f"{hz:.12f}", f"{v:.12f}"]
            self._answer(trid, crc, rc, values, {"rpc": 2107, "hz": float(values[0]), "rc": rc,
                                                 "v": float(values[1]), "face": face, "t_s": t})
        elif rpc == 2026:
            self._answer(trid, crc, RC_OK, [str(face)])
        elif rpc == 2007:
            self._answer(trid, crc, RC_OK, [str(int(self.compensator))])
        elif rpc == 2006:
            self.compensator = bool(int(params[0])) if params else self.compensator
            self._answer(trid, crc, RC_OK, [])
        elif rpc == 9027:
            if not self.motorised:
                self._answer(trid, crc, 8707, [])  # AUT_MOTOR_ERROR
                return
            try:
                target_hz, target_v = float(params[0]), float(params[1])
            except (IndexError, ValueError):
                self._answer(trid, crc, RC_IVPARAM, [])
                return
            self.received_targets.append((target_hz, target_v))
            self.axes.set_target(target_hz, target_v, t)
            # the instrument answers once it has arrived
            self._pending_answers.append((self.axes.arrival_s(), trid, crc))
        else:
            self._answer(trid, crc, RC_NOT_IMPL, [])

    def on_tick(self, t_s: float):
        due = [p for p in self._pending_answers if p[0] <= t_s]
        if due:
            self._pending_answers = [p for p in self._pending_answers if p[0] > t_s]
            for _, trid, crc in due:
                self._answer(trid, crc, RC_OK, [])
