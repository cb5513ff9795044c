"""Recording a stream of readings without losing, duplicating or inventing any.

:func:`record_stream` calls ``reader.read()`` repeatedly and keeps every reading it returns, in order,
exactly once.  Whatever went missing is reported as a :class:`Gap` between the two readings around it:

* a ``read()`` that raised (timeout, damaged answer, unplugged port...) -- for a polled device that is a
  reading that could not be taken;
* for a stream (a reader with ``streaming = True``), lines the reader discarded as damaged (its
  ``lost_frames`` counter) and jumps in the device's sequence number (``AngleReading.seq``), which give the
  exact number of lost readings;
* optionally, a time step longer than ``gap_factor`` times ``expected_period_s``.

A reading whose timestamp (or sequence number) does not come after the previous one is dropped and
counted (``Recording.dropped``): it cannot be a new sample.  Nothing is ever interpolated or filled in.

A device that goes away (unplugged, powered off, out of radio range) and comes back does not end the
recording: reads fail, and the recording waits for the device for up to ``max_gap_s`` seconds since its
last reading.  The gap after which it came back says how long it was gone (``Gap.outage_s``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from theograph.errors import InputError, InstrumentError
from theograph.instruments.base import AngleReading


@dataclass(frozen=True)
class Gap:
    """Readings missing between ``readings[after_index]`` and ``readings[after_index + 1]``.

    after_index: index of the last reading before the gap (-1: before the first reading).
    start_s, end_s: timestamps of the readings around the gap (None at the start / end of the recording).
    n_missing: how many readings are missing when that is known, else None.  Streams with sequence
        numbers: exact.  Streams without: estimated from the time step when ``expected_period_s`` is
        given, else None (a discarded line may have been noise rather than a reading).  Polled devices:
        the number of failed reads.
    reasons: what was seen, e.g. ``('2 lines discarded: checksum ...', 'seq jumps 17 -> 20')``.
    outage_s: when reads failed in the gap: how long the device gave no reading [s], from the return of
        the last good read before the gap to the return of the first good one after it (or to the end of the
        recording), on the recorder's ``gap_clock``; None when no read failed.
    """

    after_index: int
    start_s: float | None
    end_s: float | None
    n_missing: int | None
    reasons: tuple[str, ...]
    outage_s: float | None = None


@dataclass
class Recording:
    """The result of :func:`record_stream`.

    readings: in the order read, each once.  gaps: see :class:`Gap`, in order.
    dropped: readings refused because their timestamp/seq did not increase.
    errors: count of ``read()`` calls that raised.  stopped_early: the recording ended before ``n``
    readings / ``duration_s`` because the device was gone longer than ``max_gap_s`` (or failed
    ``max_consecutive_errors`` reads in a row); stop_reason says why.
    """

    readings: list[AngleReading] = field(default_factory=list)
    gaps: list[Gap] = field(default_factory=list)
    dropped: int = 0
    errors: int = 0
    stopped_early: bool = False
    stop_reason: str | None = None

    @property
    def complete(self) -> bool:
        """True when nothing is known to be missing."""
        return not self.gaps and not self.stopped_early

    @property
    def outages_s(self) -> list[float]:
        """How long the device was gone [s], once per gap in which reads failed, in order."""
        return [g.outage_s for g in self.gaps if g.outage_s is not None]

    @property
    def longest_outage_s(self) -> float:
        """The longest time without a reading while reads failed [s] (0 if none failed)."""
        return max(self.outages_s, default=0.0)

    @property
    def total_outage_s(self) -> float:
        """Sum of :attr:`outages_s` [s]."""
        return float(sum(self.outages_s))


def record_stream(reader, n: int | None = None, *, duration_s: float | None = None,
                  callback: Callable[[AngleReading], None] | None = None,
                  on_gap: Callable[[Gap], None] | None = None, expected_period_s: float | None = None,
                  gap_factor: float = 1.5, max_gap_s: float | None = 30.0,
                  max_consecutive_errors: int | None = None, error_wait_s: float = 0.01,
                  clock: Callable[[], float] = time.monotonic,
                  gap_clock: Callable[[], float] = time.monotonic) -> Recording:
    """Record ``n`` readings or for ``duration_s`` seconds (of ``clock``), whichever comes first.

    ``callback(reading)`` is called for each kept reading, in order, as it arrives; ``on_gap(gap)`` for
    each gap once the reading after it arrived (or at the end).  While reads fail the recording goes on
    trying (every ``error_wait_s``) until the device has given no reading for ``max_gap_s`` seconds of
    ``gap_clock`` (None: for ever, until ``duration_s``), or, if given, after ``max_consecutive_errors``
    failed reads in a row; then it stops early (returned, not raised, so nothing recorded is lost).
    ``gap_clock`` is the wall clock (``clock`` may be the readings' own time, which stands still while
    the device is gone).  ``InstrumentError`` from ``read()`` is handled; any other exception propagates.
    """
    if n is None and duration_s is None:
        raise InputError("record_stream needs n (number of readings) or duration_s, got neither")
    if n is not None and n < 0:
        raise InputError(f"n must be >= 0, got {n!r}")
    if max_gap_s is not None and not max_gap_s > 0:
        raise InputError(f"max_gap_s must be > 0 (or None: no limit), got {max_gap_s!r}")
    if max_consecutive_errors is not None and max_consecutive_errors < 1:
        raise InputError(f"max_consecutive_errors must be >= 1 (or None), got {max_consecutive_errors!r}")
    rec = Recording()
    t_end = None if duration_s is None else clock() + duration_s
    last: AngleReading | None = None
    pending: list[str] = []  # reasons seen since the last kept reading
    pending_missing = 0  # readings known missing since the last kept reading
    pending_unknown = False  # something is missing, but how many is unknown
    consecutive = 0
    last_ok_at = gap_clock()  # when the last good read returned (the start, before the first)
    failed_since: float | None = None  # last_ok_at of the stretch of failed reads now in progress
    outage: float | None = None  # the device's absence in the gap being collected
    n_failed, last_err = 0, None  # failed reads in the gap being collected, beyond the first

    def lost_frames() -> int:
        return int(getattr(reader, "lost_frames", 0) or 0)

    def forget():
        nonlocal pending, pending_missing, pending_unknown, outage, n_failed
        pending, pending_missing, pending_unknown, outage, n_failed = [], 0, False, None, 0

    def flush_gap(end: AngleReading | None):
        if not pending:
            return
        reasons = list(pending)
        if n_failed:
            reasons.append(f"{n_failed} more failed read(s); last: {last_err}")
        gap = Gap(after_index=len(rec.readings) - 1, start_s=None if last is None else last.timestamp_s,
                  end_s=None if end is None else end.timestamp_s,
                  n_missing=None if pending_unknown else pending_missing, reasons=tuple(reasons),
                  outage_s=outage)
        rec.gaps.append(gap)
        if on_gap is not None:
            on_gap(gap)
        forget()

    while (n is None or len(rec.readings) < n) and (t_end is None or clock() < t_end):
        lost_before = lost_frames()
        try:
            r = reader.read()
        except InstrumentError as err:
            now = gap_clock()
            rec.errors += 1
            consecutive += 1
            if failed_since is None:
                failed_since = last_ok_at
            outage = now - failed_since
            lost = lost_frames() - lost_before
            if lost:
                pending.append(f"{lost} frame(s) discarded by the reader")
            if consecutive == 1:
                pending.append(f"read failed: {err}")
            else:
                # one line per stretch of failures, not per failed read (a long outage has thousands)
                n_failed, last_err = n_failed + 1, err
            if getattr(reader, "streaming", False):
                pending_unknown = True  # a stream's silence hides an unknown number of samples
            else:
                pending_missing += 1  # a polled reading that could not be taken
            if max_consecutive_errors is not None and consecutive >= max_consecutive_errors:
                rec.stopped_early = True
                rec.stop_reason = f"{consecutive} consecutive failed reads; last: {err}"
                break
            if max_gap_s is not None and outage >= max_gap_s:
                rec.stopped_early = True
                rec.stop_reason = (f"no reading for {outage:.3g} s (max_gap_s = {max_gap_s:g} s), "
                                   f"{consecutive} failed reads; last: {err}")
                break
            time.sleep(error_wait_s)
            continue
        last_ok_at = gap_clock()
        if failed_since is not None:
            outage = last_ok_at - failed_since
            failed_since = None
        consecutive = 0
        lost = lost_frames() - lost_before
        if lost:
            pending.append(f"{lost} frame(s) discarded by the reader")
            pending_unknown = True
        if last is not None and (r.timestamp_s <= last.timestamp_s or
                                 (r.seq is not None and last.seq is not None and r.seq <= last.seq)):
            rec.dropped += 1
            continue
        if last is None:
            # nothing before the first reading belongs to the recording
            forget()
        elif r.seq is not None and last.seq is not None:
            # with sequence numbers the count is exact, whatever else was seen: discarded garbage or a
            # slow line cost nothing if the numbers follow on
            if r.seq == last.seq + 1:
                forget()
            else:
                pending.append(f"seq jumps {last.seq} -> {r.seq}")
                pending_missing, pending_unknown = r.seq - last.seq - 1, False
        else:
            dt = r.timestamp_s - last.timestamp_s
            if expected_period_s is not None and dt > gap_factor * expected_period_s:
                pending.append(f"time step {dt:.6g} s > {gap_factor:g} x expected period "
                               f"{expected_period_s:.6g} s")
                if getattr(reader, "streaming", False):
                    # without sequence numbers the clock is the best count there is
                    pending_missing, pending_unknown = max(1, round(dt / expected_period_s) - 1), False
        flush_gap(r)
        rec.readings.append(r)
        last = r
        if callback is not None:
            callback(r)
    flush_gap(None)
    return rec
