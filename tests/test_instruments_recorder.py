"""record_stream: nothing lost silently, nothing duplicated, nothing invented -- under link faults."""

import time

import pytest

from theograph.errors import InputError
from theograph.instruments import (
    AngleReading,
    EncoderStreamReader,
    InstrumentTimeout,
    PelcoD,
    record_stream,
)
from theograph.instruments.simulated import SimulatedEncoderStream, SimulatedPelcoD
from theograph.units import deg_from_rad, rad_from_deg

RATE = 200.0


def traj(t):
    return float(rad_from_deg(350.0 + 40.0 * t)), float(rad_from_deg(80.0 + 30.0 * t))


class FakeReader:
    """Plays a script: AngleReadings are returned, exceptions raised."""

    def __init__(self, script, streaming=True):
        self.script = list(script)
        self.streaming = streaming

    def read(self):
        item = self.script.pop(0)
        if isinstance(item, Exception):
            raise item
        return item

    def close(self):
        pass


def reading(t, seq=None):
    return AngleReading(timestamp_s=t, a_rad=0.0, e_rad=0.0, seq=seq)


def check_stream_recording(rec, sim):
    """Every recorded reading is an intact line of the device, once, in order; every missing one is in a
    gap that counts it."""
    log = {m.meta["seq"]: m for m in sim.messages()}
    seqs = [r.seq for r in rec.readings]
    assert seqs == sorted(set(seqs)), "duplicated or reordered readings"
    for r in rec.readings:
        m = log[r.seq]
        assert m.intact, f"reading {r.seq} recorded from a line delivered as {m.delivered}"
        assert r.timestamp_s == pytest.approx(m.meta["t_s"], abs=1e-9)
    gaps = {g.after_index: g for g in rec.gaps if g.end_s is not None}
    for i in range(len(seqs) - 1):
        jump = seqs[i + 1] - seqs[i]
        if jump == 1:
            assert i not in gaps, f"gap reported where nothing is missing: {gaps.get(i)}"
        else:
            assert i in gaps, f"seq {seqs[i]} -> {seqs[i + 1]} lost without a gap"
            assert gaps[i].n_missing == jump - 1
            assert gaps[i].start_s == rec.readings[i].timestamp_s and gaps[i].end_s == rec.readings[i + 1].timestamp_s
    missing = sum(g.n_missing for g in gaps.values())
    assert len(seqs) + missing == seqs[-1] - seqs[0] + 1
    lost_on_link = [k for k in range(seqs[0], seqs[-1] + 1) if not log[k].intact]
    assert missing >= len(lost_on_link) > 0  # the faults did cost readings, and all were reported


def test_stream_with_seq_and_checksum_under_random_faults_and_an_unplug():
    with SimulatedEncoderStream(traj, rate_hz=RATE, checksum=True, seed=11,
                                fault_rates={"garbage": 0.03, "corrupt": 0.04, "drop": 0.03, "partial": 0.03,
                                             "split": 0.05}) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.1, require_checksum=True)
        seen = []
        gaps_seen = []
        t_unplug = time.monotonic() + 0.4

        def callback(r):
            seen.append(r)
            if time.monotonic() > t_unplug and sim.plug_count == 1:
                sim.unplug(0.15)

        rec = record_stream(rd, duration_s=1.0, callback=callback, on_gap=gaps_seen.append)
        rd.close()
    assert seen == rec.readings and gaps_seen == rec.gaps
    assert len(rec.readings) > 100 and sim.plug_count == 2
    check_stream_recording(rec, sim)
    assert any(g.n_missing >= 20 for g in rec.gaps)  # the unplug


def test_stream_without_seq_or_checksum_counts_gaps_from_the_clock():
    letters = b"abcdefghijklmnopqrstuvwxyzXYZ#$%"  # noise that cannot be read as a line of numbers
    with SimulatedEncoderStream(traj, rate_hz=RATE, with_seq=False, with_face=False, seed=12,
                                garbage_alphabet=letters,
                                fault_rates={"garbage": 0.05, "drop": 0.05}) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.1)
        rec = record_stream(rd, n=120, expected_period_s=1.0 / RATE)
        rd.close()
    by_time = {round(m.meta["t_s"], 6): m for m in sim.messages()}
    ts = [r.timestamp_s for r in rec.readings]
    assert len(ts) == 120 and ts == sorted(set(ts))
    for r in rec.readings:
        assert by_time[round(r.timestamp_s, 6)].intact
    gaps = {g.after_index: g for g in rec.gaps}
    for i in range(len(ts) - 1):
        k = round((ts[i + 1] - ts[i]) * RATE)
        if k == 1:
            assert i not in gaps
        else:
            assert gaps[i].n_missing == k - 1
    assert rec.gaps  # faults happened


def test_polled_head_under_faults_records_only_real_answers():
    def moving(t):
        return float(rad_from_deg(10.0 + 30.0 * t)), float(rad_from_deg(-20.0 + 10.0 * t))

    with SimulatedPelcoD(trajectory=moving, seed=13,
                         fault_rates={"garbage": 0.05, "corrupt": 0.05, "drop": 0.04, "partial": 0.04}) as sim:
        head = PelcoD(sim.url, timeout_s=0.05, retries=1, retry_wait_s=0.0,
                      clock=lambda: time.monotonic() - sim.t0)
        rec = record_stream(head, n=40)
        head.close()
        answers = sim.messages()
    assert len(rec.readings) == 40
    ts = [r.timestamp_s for r in rec.readings]
    assert ts == sorted(set(ts))
    for r in rec.readings:
        lo, hi = r.timestamp_s - r.time_window_s / 2, r.timestamp_s + r.time_window_s / 2
        window = [m for m in answers if lo <= m.meta["t_s"] <= hi and m.intact]
        pan = round(float(deg_from_rad(r.a_rad)) * 100) % 36000
        tilt = round(float(deg_from_rad(r.e_rad)) * 100) % 36000
        assert pan in [m.meta["value"] for m in window if m.meta["axis"] == "pan"]
        assert tilt in [m.meta["value"] for m in window if m.meta["axis"] == "tilt"]
    # every failed read is one missing reading, reported in a gap
    assert sum(g.n_missing for g in rec.gaps) == rec.errors
    assert rec.errors >= 1


def test_script_exact_gaps_duplicates_and_errors():
    script = [reading(1.0, 1), reading(1.1, 2), InstrumentTimeout("silence"), reading(1.4, 5),
              reading(1.4, 5), reading(1.3, 4), reading(1.5, 6)]
    rec = record_stream(FakeReader(script), n=4)
    assert [r.seq for r in rec.readings] == [1, 2, 5, 6]
    assert rec.dropped == 2 and rec.errors == 1
    (gap,) = rec.gaps
    assert (gap.after_index, gap.start_s, gap.end_s, gap.n_missing) == (1, 1.1, 1.4, 2)
    assert any("silence" in s for s in gap.reasons) and any("2 -> 5" in s for s in gap.reasons)


def test_polled_failures_count_and_trailing_gap():
    script = [reading(1.0), InstrumentTimeout("a"), InstrumentTimeout("b"), reading(2.0), reading(3.0)]
    rec = record_stream(FakeReader(script, streaming=False), n=3, error_wait_s=0.0)
    assert [r.timestamp_s for r in rec.readings] == [1.0, 2.0, 3.0] and rec.errors == 2
    (gap,) = rec.gaps
    assert (gap.after_index, gap.start_s, gap.end_s, gap.n_missing) == (0, 1.0, 2.0, 2)

    script = [reading(1.0), InstrumentTimeout("a"), InstrumentTimeout("c")]
    rec = record_stream(FakeReader(script, streaming=False), duration_s=5.0, max_consecutive_errors=2,
                        error_wait_s=0.0)
    assert rec.stopped_early and "2 consecutive failed reads; last: c" in rec.stop_reason
    assert [r.timestamp_s for r in rec.readings] == [1.0]
    (gap,) = rec.gaps
    assert gap.end_s is None and gap.n_missing == 2 and not rec.complete


def test_dead_stream_stops_early_and_keeps_what_it_had():
    with SimulatedEncoderStream(traj, rate_hz=RATE) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.05)
        first = record_stream(rd, n=5)
        sim.running = False
        time.sleep(0.05)  # a line being written when the stream stopped still arrives
        last = max(m.meta["seq"] for m in sim.messages())
        rec = record_stream(rd, duration_s=5.0, max_consecutive_errors=3)
        rd.close()
    assert first.complete and len(first.readings) == 5
    assert rec.stopped_early and "no line" in rec.stop_reason
    # what it kept are lines sent before the stream went silent (on a loaded machine some are still buffered)
    assert all(r.seq <= last for r in rec.readings)


def test_arguments():
    with pytest.raises(InputError, match="n .*or duration_s"):
        record_stream(FakeReader([]))
    with pytest.raises(InputError, match="n must be"):
        record_stream(FakeReader([]), n=-1)
    empty = record_stream(FakeReader([]), n=0)
    assert empty.readings == [] and empty.complete


# -- a device that goes away and comes back ---------------------------------------------------------------

@pytest.mark.parametrize("device", ["polled", "stream"])
def test_recording_survives_a_two_second_unplug_and_says_how_long(device):
    down_s = 2.0
    with (SimulatedPelcoD(seed=3) if device == "polled" else SimulatedEncoderStream(traj, rate_hz=RATE)) as sim:
        reader = (PelcoD(sim.url, timeout_s=0.05, retries=1, retry_wait_s=0.0) if device == "polled"
                  else EncoderStreamReader(sim.url, timeout_s=0.05))
        state = {"k": 0, "replug": None}

        def unplug_at_the_fifth(r):
            state["k"] += 1
            if state["k"] == 5:
                sim.unplug(down_s)

        # the unplug is triggered by a reading and the recording ends by count: nothing here depends on
        # how fast the machine is
        rec = record_stream(reader, n=15, callback=unplug_at_the_fifth, error_wait_s=0.01)
        reader.close()
        plugs = sim.plug_count
    assert plugs == 2 and not rec.stopped_early and len(rec.readings) == 15
    (outage,) = rec.outages_s
    gap = next(g for g in rec.gaps if g.outage_s is not None)
    assert gap.after_index >= 4 and gap.end_s is not None
    # the last reading before it was taken before the unplug, the first after it once the device was back
    assert outage >= down_s and rec.longest_outage_s == rec.total_outage_s == outage
    assert any("more failed read(s)" in s for s in gap.reasons) and len(gap.reasons) <= 4


def test_a_device_gone_longer_than_max_gap_ends_the_recording():
    t = [0.0]

    def gap_clock():
        t[0] += 1.0  # one second per look at the clock
        return t[0]

    script = [reading(1.0)] + [InstrumentTimeout(f"silence {k}") for k in range(100)]
    rec = record_stream(FakeReader(script, streaming=False), duration_s=1e9, max_gap_s=10.0, error_wait_s=0.0,
                        gap_clock=gap_clock)
    assert rec.stopped_early and "no reading for 10 s (max_gap_s = 10 s)" in rec.stop_reason
    (gap,) = rec.gaps
    assert gap.end_s is None and gap.outage_s == 10.0 and rec.errors == 10
    assert gap.reasons == ("read failed: silence 0", "9 more failed read(s); last: silence 9")


def test_max_gap_and_error_count_arguments():
    with pytest.raises(InputError, match="max_gap_s must be > 0"):
        record_stream(FakeReader([]), n=1, max_gap_s=0.0)
    with pytest.raises(InputError, match="max_consecutive_errors must be >= 1"):
        record_stream(FakeReader([]), n=1, max_consecutive_errors=0)
