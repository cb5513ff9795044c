"""Pelco-D driver against the simulated head: framing, conversions, pointing, faults, reconnection."""

import time

import pytest
import serial
from waiting import until

from theograph.errors import InputError
from theograph.instruments import InstrumentChecksumError, InstrumentDisconnected, InstrumentTimeout, PelcoD
from theograph.instruments.pelco_d import pelco_checksum, pelco_frame
from theograph.instruments.simulated import SimulatedPelcoD
from theograph.units import deg_from_rad, rad_from_deg


def deg(x):
    return float(deg_from_rad(x))


def rad(x):
    return float(rad_from_deg(x))


@pytest.fixture
def sim():
    with SimulatedPelcoD(address=3, a_rad=rad(123.45), e_rad=rad(-12.34), seed=1) as s:
        yield s


@pytest.fixture
def head(sim):
    d = PelcoD(sim.url, address=3, timeout_s=0.15, retries=3, retry_wait_s=0.01,
               clock=lambda: time.monotonic() - sim.t0)
    yield d
    d.close()


def test_frame_layout_and_checksum():
    # query pan at address 1: FF 01 00 51 00 00 52 (the checksum is the byte sum of bytes 2..6 mod 256)
    assert pelco_frame(1, 0x00, 0x51) == bytes([0xFF, 0x01, 0x00, 0x51, 0x00, 0x00, 0x52])
    assert pelco_checksum(bytes([0xFF, 0x00, 0x4B, 0x8C, 0x9F])) == (0xFF + 0x4B + 0x8C + 0x9F) % 256


def test_read_converts_hundredths_and_stamps_inside_the_exchange(sim, head):
    r = head.read()
    assert deg(r.a_rad) == pytest.approx(123.45, abs=1e-9)
    assert deg(r.e_rad) == pytest.approx(-12.34, abs=1e-9)
    assert r.face is None and r.compensator is None and r.source.startswith("pelco-d:")
    answers = sim.messages()
    assert [m.meta["axis"] for m in answers] == ["pan", "tilt"]
    assert answers[0].meta["value"] == 12345 and answers[1].meta["value"] == 36000 - 1234
    # the device clock is the driver clock here: both answers were produced inside the reading's window
    for m in answers:
        assert r.timestamp_s - r.time_window_s / 2 <= m.meta["t_s"] <= r.timestamp_s + r.time_window_s / 2


def test_point_to_moves_head_across_zero(sim, head):
    head.point_to(rad(359.5), rad(20.0))
    r = head.read()
    assert deg(r.a_rad) == pytest.approx(359.5, abs=0.011)
    assert deg(r.e_rad) == pytest.approx(20.0, abs=0.011)
    # the head took the short way (through 0 deg), as the simulator's true pose shows
    assert sim.axes.target(sim.now())[0] == pytest.approx(rad(359.5), abs=1e-9)


def test_tilt_sign_for_heads_that_count_the_other_way():
    with SimulatedPelcoD(tilt_sign=-1, e_rad=rad(15.0)) as sim:
        d = PelcoD(sim.url, tilt_sign=-1, timeout_s=0.15)
        assert deg(d.read().e_rad) == pytest.approx(15.0, abs=1e-9)
        assert sim.messages()[-1].meta["value"] == 36000 - 1500
        d.point_to(rad(10.0), rad(-30.0))
        assert deg(d.read().e_rad) == pytest.approx(-30.0, abs=0.011)
        d.close()


@pytest.mark.parametrize("fault", ["garbage", "corrupt", "drop", "partial", "split", "delay"])
def test_each_fault_is_recovered_by_a_retry(sim, head, fault):
    sim.inject(fault, delay_s=0.3)
    r = head.read()
    assert deg(r.a_rad) == pytest.approx(123.45, abs=1e-9)
    assert deg(r.e_rad) == pytest.approx(-12.34, abs=1e-9)
    if fault in ("corrupt", "drop", "partial", "delay"):
        assert head.faults["retry"] >= 1


def test_no_corrupted_value_gets_through(sim):
    d = PelcoD(sim.url, address=3, baudrate=38400, timeout_s=0.04, retries=10, retry_wait_s=0.0)
    sim.fault_rates = {"corrupt": 0.5}
    for _ in range(12):
        r = d.read()
        assert (round(deg(r.a_rad) * 100), round(deg(r.e_rad) * 100)) == (12345, -1234)
    assert sum(m.delivered == "corrupt" for m in sim.messages()) >= 6
    d.close()


def test_garbage_full_of_sync_bytes_is_skipped(sim, head):
    sim.garbage_alphabet = bytes([0xFF, 0x03, 0x00, 0x59])  # noise that looks like frame starts
    for _ in range(5):
        sim.inject("garbage", length=9)
    for _ in range(3):
        assert deg(head.read().a_rad) == pytest.approx(123.45, abs=1e-9)


def test_persistent_corruption_raises_checksum_error_quoting_the_frame(sim, head):
    sim.inject("corrupt", count=4)  # more than 1 + retries attempts
    with pytest.raises(InstrumentChecksumError, match=r"failed 4 times.*checksum") as info:
        head.query_pan_hundredths()
    assert info.value.received is not None and len(info.value.received) == 7


def test_silence_raises_timeout_after_retries(sim, head):
    sim.inject("drop", count=4)
    t0 = time.monotonic()
    with pytest.raises(InstrumentTimeout, match="answer 0x59"):
        head.query_pan_hundredths()
    assert time.monotonic() - t0 < 2.0


def test_unplugged_head_is_reconnected(sim, head):
    head.read()
    sim.unplug(60.0)  # ended by replug(), not by a wall-clock wait
    until(lambda: not sim.plugged)
    with pytest.raises(InstrumentDisconnected):
        head.read()
    sim.replug()
    until(lambda: sim.plugged)
    r = head.read()
    assert deg(r.a_rad) == pytest.approx(123.45, abs=1e-9)
    assert head.link.reopened >= 1 and sim.plug_count == 2


def test_retries_can_ride_out_a_short_unplug(sim):
    d = PelcoD(sim.url, address=3, timeout_s=0.1, retries=20, retry_wait_s=0.03)
    sim.unplug(0.15)
    time.sleep(0.02)
    assert deg(d.read().a_rad) == pytest.approx(123.45, abs=1e-9)
    d.close()


def test_borrowed_port_object_is_used_and_reopened(sim):
    port = serial.serial_for_url(sim.url, timeout=0.01)
    d = PelcoD(port, address=3, timeout_s=0.1, retries=20, retry_wait_s=0.03)
    assert deg(d.read().a_rad) == pytest.approx(123.45, abs=1e-9)
    sim.unplug(0.1)
    time.sleep(0.02)
    assert deg(d.read().a_rad) == pytest.approx(123.45, abs=1e-9)  # close()/open() on the same path
    d.close()
    assert port.is_open  # the caller's port stays open
    port.close()


def test_bad_arguments():
    with pytest.raises(InputError, match="address"):
        PelcoD("loop://", address=0)
    with pytest.raises(InputError, match="tilt_sign"):
        PelcoD("loop://", tilt_sign=2)
