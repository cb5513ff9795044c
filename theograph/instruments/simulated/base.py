"""Simulated serial devices on a pseudo-terminal, with fault injection.

A :class:`SimulatedSerialDevice` owns a pty pair and a thread that plays the device on the master side.
The driver under test opens :attr:`~SimulatedSerialDevice.url`, a symlink to the slave side that stays the
same when the device is "unplugged" and comes back on a new pty (as a udev ``/dev/serial/by-id`` link does
for a USB adapter).  Every message the device sends (an answer, a streamed line) goes through the fault
plan and is logged in :attr:`~SimulatedSerialDevice.log` with what really went out, so tests can compare
what a driver returned with what the device said.

Faults (``inject(kind, count=1, **params)`` for the next ``count`` messages, or ``fault_rates={kind: p}``
for random faults from the seeded generator):

* ``'garbage'`` -- noise bytes (``length``, default 3..12, from ``garbage_alphabet``) before the message;
* ``'corrupt'`` -- one bit flipped in one byte of the message (a checksum error, or a parse error);
* ``'drop'`` -- the message is not sent (the driver times out);
* ``'partial'`` -- only a leading part of the message is sent;
* ``'delay'`` -- the message is sent ``delay_s`` (default 0.5) late, intact;
* ``'late'`` -- the message is held back and sent, intact, just before the ``after``-th (default 1) next
  message of the device: an answer that comes after the driver gave up on it and asked something else,
  placed by events rather than by time, so a test of it does not depend on the machine's speed;
* ``'split'`` -- sent in two parts ``gap_s`` (default 0.02) apart (not a fault: tests reassembly);
* ``'unplug'`` -- the device disappears for ``down_s`` (default 0.3) instead of sending, then comes back
  on a new pty behind the same :attr:`url`.  ``unplug(down_s)`` does the same at once.
"""

from __future__ import annotations

import os
import random
import select
import shutil
import tempfile
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field

from theograph.errors import InputError

FAULT_KINDS = ("garbage", "corrupt", "drop", "partial", "delay", "late", "split", "unplug")

#: how the message reached the line: 'intact' (also for 'split'), 'delayed' (intact but late), 'late'
#: (intact, after later messages), or lost or damaged: 'garbage' (intact after noise), 'corrupt', 'drop',
#: 'partial', 'unplugged', 'overflow'
INTACT = ("intact", "delayed", "late", "garbage")


@dataclass
class SentMessage:
    """One message of the device.  ``data`` is what the protocol says; ``delivered`` what happened to it;
    ``meta`` the values it carries in protocol units (device specific)."""

    t_s: float
    data: bytes
    delivered: str
    meta: dict = field(default_factory=dict)

    @property
    def intact(self) -> bool:
        """The whole message reached the line undamaged (possibly after noise, or late)."""
        return self.delivered in INTACT


class SimulatedSerialDevice:
    """Base of the simulated devices; subclasses implement :meth:`on_receive` and/or :meth:`on_tick`.

    Parameters
    ----------
    seed: seed of the generator behind random faults and noise.
    fault_rates: ``{kind: probability}`` applied to every message that has no injected fault.
    garbage_alphabet: bytes the noise is drawn from (default: all 256 byte values).
    tick_s: period of the device thread's loop.
    """

    def __init__(self, *, seed: int = 0, fault_rates: dict | None = None,
                 garbage_alphabet: bytes | None = None, tick_s: float = 0.002):
        for kind in (fault_rates or {}):
            if kind not in FAULT_KINDS:
                raise InputError(f"unknown fault kind {kind!r}; expected one of {FAULT_KINDS}")
        self.rng = random.Random(seed)
        self.fault_rates = dict(fault_rates or {})
        self.garbage_alphabet = bytes(range(256)) if garbage_alphabet is None else bytes(garbage_alphabet)
        self.tick_s = tick_s
        self.log: list[SentMessage] = []
        self.received = bytearray()  # everything the driver sent, for tests
        self.plug_count = 0
        self._lock = threading.RLock()
        self._faults: deque = deque()
        self._later: list[tuple[float, bytes]] = []  # (time, bytes) to write later
        self._held: list[list] = []  # [messages still to come before it, bytes, SentMessage] ('late')
        self._master: int | None = None
        self._slave: int | None = None
        self._replug_at: float | None = None
        self._unplug_request: float | None = None
        self._dir = tempfile.mkdtemp(prefix="theograph-sim-")
        self.url = os.path.join(self._dir, "tty")
        self.t0 = time.monotonic()
        self._plug()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()

    # -- control from the test side --------------------------------------------------------------------
    def inject(self, kind: str, count: int = 1, **params):
        """Apply fault ``kind`` to the next ``count`` messages."""
        if kind not in FAULT_KINDS:
            raise InputError(f"unknown fault kind {kind!r}; expected one of {FAULT_KINDS}")
        with self._lock:
            for _ in range(count):
                self._faults.append((kind, params))

    def unplug(self, down_s: float = 0.3):
        """Make the device vanish now and come back after ``down_s``."""
        with self._lock:
            self._unplug_request = down_s

    def replug(self):
        """Bring an unplugged device back now (tests end an outage by event, not by a wall-clock wait)."""
        with self._lock:
            self._replug_at = time.monotonic()

    @property
    def plugged(self) -> bool:
        return self._master is not None

    def messages(self, intact_only: bool = False) -> list[SentMessage]:
        with self._lock:
            return [m for m in self.log if m.intact or not intact_only]

    def close(self):
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            self._unplug_now()
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the device side --------------------------------------------------------------------------------
    def now(self) -> float:
        """Device time [s] since the device was created."""
        return time.monotonic() - self.t0

    def on_receive(self, data: bytes):  # pragma: no cover - overridden
        """Bytes from the driver (called in the device thread)."""

    def on_tick(self, t_s: float):
        """Called every ``tick_s`` in the device thread with :meth:`now`."""

    def on_replug(self):
        """Called after the device came back (e.g. to forget a half-received command)."""

    def write_raw(self, data: bytes):
        """Write without faults or logging (echo, for instance)."""
        self._write(data)

    def send_message(self, data: bytes, meta: dict | None = None, *, at_s: float | None = None) -> SentMessage:
        """Send one protocol message through the fault plan; returns its log entry."""
        with self._lock:
            if self._faults:
                kind, params = self._faults.popleft()
            else:
                kind, params = None, {}
                for k, p in self.fault_rates.items():
                    if self.rng.random() < p:
                        kind = k
                        break
        msg = SentMessage(self.now() if at_s is None else at_s, bytes(data), "intact", dict(meta or {}))
        with self._lock:
            # logged before it is written, so a test never sees an answer the log does not have yet
            self.log.append(msg)
        self._release_held()
        if not self.plugged:
            msg.delivered = "unplugged"
        elif kind is None or kind == "split":
            if kind == "split" and len(data) > 1:
                k = self.rng.randrange(1, len(data))
                self._write(data[:k], msg)
                self._later.append((time.monotonic() + params.get("gap_s", 0.02), data[k:]))
            else:
                self._write(data, msg)
        elif kind == "garbage":
            n = params.get("length") or self.rng.randint(3, 12)
            noise = bytes(self.rng.choice(self.garbage_alphabet) for _ in range(n))
            msg.delivered = "garbage"
            self._write(noise + data, msg)
        elif kind == "corrupt":
            i = self.rng.randrange(len(data))
            damaged = bytearray(data)
            damaged[i] ^= 1 << self.rng.randrange(8)
            msg.delivered = "corrupt"
            self._write(bytes(damaged), msg)
        elif kind == "drop":
            msg.delivered = "drop"
        elif kind == "partial":
            msg.delivered = "partial"
            self._write(data[:self.rng.randrange(1, max(2, len(data)))], msg)
        elif kind == "delay":
            msg.delivered = "delayed"
            self._later.append((time.monotonic() + params.get("delay_s", 0.5), data))
        elif kind == "late":
            msg.delivered = "late"
            self._held.append([max(1, int(params.get("after", 1))), bytes(data), msg])
        elif kind == "unplug":
            msg.delivered = "unplugged"
            self._unplug_now()
            self._replug_at = time.monotonic() + params.get("down_s", 0.3)
        return msg

    def _release_held(self):
        """Count one more message against every held one; write those whose turn it is."""
        due = []
        for held in self._held:
            held[0] -= 1
            if held[0] <= 0:
                due.append(held)
        for held in due:
            self._held.remove(held)
            self._write(held[1], held[2])

    # -- pty handling -------------------------------------------------------------------------------------
    def _plug(self):
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)  # a full buffer loses data (as a UART overrun), never blocks us
        link = self.url + ".new"
        os.symlink(os.ttyname(slave), link)
        os.replace(link, self.url)
        self._master, self._slave = master, slave
        self.plug_count += 1

    def _unplug_now(self):
        if self._master is None:
            return
        try:
            os.unlink(self.url)
        except FileNotFoundError:
            pass
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = None
        self._later.clear()
        for held in self._held:
            held[2].delivered = "unplugged"
        self._held.clear()

    def _write(self, data: bytes, msg: SentMessage | None = None):
        if self._master is None:
            if msg is not None:
                msg.delivered = "unplugged"
            return
        try:
            n = os.write(self._master, data)
        except (BlockingIOError, OSError):
            n = 0
        if n < len(data) and msg is not None:
            msg.delivered = "overflow"

    def _run(self):
        while not self._stop.is_set():
            with self._lock:
                down = self._unplug_request
                self._unplug_request = None
            if down is not None:
                self._unplug_now()
                self._replug_at = time.monotonic() + down
            if self._master is None:
                if self._replug_at is not None and time.monotonic() >= self._replug_at:
                    self._replug_at = None
                    self._plug()
                    self.on_replug()
                else:
                    self.on_tick(self.now())
                    time.sleep(self.tick_s)
                    continue
            try:
                ready, _, _ = select.select([self._master], [], [], self.tick_s)
            except (OSError, ValueError):
                ready = []
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except (BlockingIOError, OSError):
                    data = b""
                if data:
                    self.received.extend(data)
                    self.on_receive(data)
            if self._later:
                now = time.monotonic()
                due = [d for d in self._later if d[0] <= now]
                self._later = [d for d in self._later if d[0] > now]
                for _, data in due:
                    self._write(data)
            self.on_tick(self.now())
