"""A simulated encoder head on a simulated clock: readings of a moving two-axis head, with faults.

Reading k is sampled at ``t0_s + k / rate_hz`` from ``head(t_s (n,)) -> (a_rad (n,), e_rad (n,))`` (the true
raw readings) plus Gaussian ``sigma_rad`` noise, and delivered (``next_arrival_s``) ``delivery_s`` later.
Faults, as intervals of sample time: ``gaps`` (readings lost on the line: the sequence number jumps),
``stalls`` (the driver stalls: readings sampled then are delivered together when the stall ends, none
lost) and ``offline`` (the device is gone: nothing is sampled).  :attr:`SimulatedHead.log` holds every
reading with what happened to it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from theograph.errors import InputError
from theograph.instruments.base import AngleReading, wrap_azimuth, wrap_elevation
from theograph.instruments.camera import EndOfSource


def within(intervals, t: float):
    """The interval (a, b) of ``intervals`` with a <= t < b, or None."""
    for a, b in intervals:
        if a <= t < b:
            return (a, b)
    return None


class SimulatedSource:
    """Samples k = 0, 1, ... at ``t0_s + k / rate`` until ``duration_s``, handed out in arrival order:
    subclasses set ``_rate`` and ``offline`` and implement ``_make(k, t_s) -> (arrival_s, item)`` (None when
    the sample is lost) and ``_lost(k, t_s, status)``."""

    _k = 0
    _next = None

    def _sample(self):
        """(k, t_s) of the next sample while the device is online (``_lost(k, t_s, 'offline')`` is told of the
        others), or None after the duration."""
        while True:
            k = self._k
            t_rel = k / self._rate
            if self.duration_s is not None and t_rel > self.duration_s + 1e-12:
                return None
            self._k += 1
            t = self.t0_s + t_rel
            if not within(self.offline, t):
                return k, t
            self._lost(k, t, "offline")

    def _advance(self):
        """(arrival_s, item) of the next sample that is delivered, or None at the end."""
        while (sample := self._sample()) is not None:
            out = self._make(*sample)
            if out is not None:
                return out
        return None

    def next_arrival_s(self) -> float:
        """Arrival time of the next item (inf when there is none)."""
        if self._next is None:
            self._next = self._advance()
        return math.inf if self._next is None else self._next[0]

    def read(self):
        if self._next is None:
            self._next = self._advance()
        if self._next is None:
            raise EndOfSource(f"{self.source}: the simulated run ended after {self._k} samples")
        item, self._next = self._next[1], None
        return item

    def close(self) -> None:
        self._next = None


class SimulatedHead(SimulatedSource):
    """Readings of a head following ``head`` at ``rate_hz`` (module docstring); an
    :class:`~theograph.instruments.base.AngleReader` with ``streaming = True`` and sequence numbers."""

    streaming = True

    def __init__(self, head: Callable, *, rate_hz: float = 200.0, sigma_rad: float = 5e-6, t0_s: float = 0.0,
                 duration_s: float = 10.0, delivery_s: float = 1e-3, gaps=(), stalls=(), offline=(),
                 seed: int = 0, name: str = "sim"):
        if not rate_hz > 0:
            raise InputError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.head = head
        self.rate_hz, self.sigma_rad, self.t0_s, self.duration_s = float(rate_hz), float(sigma_rad), t0_s, duration_s
        self.delivery_s = float(delivery_s)
        self.gaps, self.stalls, self.offline = list(gaps), list(stalls), list(offline)
        self.rng = np.random.default_rng(seed)
        self.name = name
        self.log: list[tuple[int, float, str]] = []  # (seq, sample time, 'delivered' | 'lost' | 'offline')
        self.lost_frames = 0
        self._rate = self.rate_hz

    @property
    def source(self) -> str:
        return f"simulated-head:{self.name}"

    def _lost(self, k: int, t_s: float, status: str) -> None:
        self.log.append((k, t_s, status))

    def _make(self, k: int, t: float):
        a, e = self.head(np.array([t]))
        noise = self.rng.normal(0.0, self.sigma_rad, 2) if self.sigma_rad > 0 else np.zeros(2)
        if within(self.gaps, t):
            self._lost(k, t, "lost")
            return None
        stall = within(self.stalls, t)
        arrival = (stall[1] if stall else t) + self.delivery_s
        self.log.append((k, t, "delivered"))
        r = AngleReading(timestamp_s=float(t), a_rad=wrap_azimuth(float(a[0] + noise[0])),
                         e_rad=wrap_elevation(float(e[0] + noise[1])), source=self.source, seq=k)
        return arrival, r
