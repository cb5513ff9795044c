"""Leica GeoCOM driver (geocompy underneath) against the simulated total station."""

import math
import time

import pytest
from waiting import until

from theograph.instruments import (
    InstrumentDisconnected,
    InstrumentProtocolError,
    InstrumentRefused,
    InstrumentTimeout,
    LeicaGeoCom,
)
from theograph.instruments.geocom import ANGLE_WARNINGS
from theograph.instruments.simulated import SimulatedGeoComStation, SlewAxes, crc16_arc
from theograph.units import rad_from_arcsec

HZ0, V0 = 1.234567890123, 1.45


@pytest.fixture(scope="module")
def station():
    with SimulatedGeoComStation(hz_rad=HZ0, v_rad=V0, seed=4) as s:
        yield s


@pytest.fixture(scope="module")
def tps(station):
    d = LeicaGeoCom(station.url, timeout_s=0.15, retries=3, retry_wait_s=0.01,
                    clock=lambda: time.monotonic() - station.t0)
    yield d
    d.close()


@pytest.fixture(autouse=True)
def _reset(request):
    if "station" in request.fixturenames:
        station = request.getfixturevalue("station")
        station._faults.clear()
        station._angle_answers.clear()
        station.fault_rates = {}
        station.axes = SlewAxes(HZ0, V0)
    yield


def test_crc16_is_crc16_arc():
    from geocompy.communication import crc16_bitwise
    assert crc16_arc("123456789") == 0xBB3D  # the catalogued check value of CRC-16/ARC
    request = "%R1Q,2003,7:1"
    assert crc16_arc(request) == crc16_bitwise(request)


def test_read_maps_hz_v_face_and_compensator(station, tps):
    n_before = len(station.messages())
    r = tps.read()
    answer = [m for m in station.messages()[n_before:] if m.meta.get("rpc") == 2003][-1]
    assert r.a_rad == answer.meta["hz"] == pytest.approx(HZ0, abs=1e-12)
    assert r.e_rad == pytest.approx(0.5 * math.pi - answer.meta["v"], abs=1e-15)
    assert r.face == "left"
    assert r.compensator == pytest.approx((1.0e-5, -2.0e-5))
    assert r.timestamp_s - r.time_window_s / 2 <= answer.meta["t_s"] <= r.timestamp_s + r.time_window_s / 2
    assert tps.get_face() == "left" and tps.compensator_on


def test_point_to_face_right_and_across_zero(station, tps):
    tps.point_to(-0.1, math.radians(100.0))  # azimuth just left of 0, elevation past the zenith
    hz, v = station.axes.target(station.now())
    assert hz == pytest.approx(2 * math.pi - 0.1, abs=1e-12)
    assert v == pytest.approx(2 * math.pi - math.radians(10.0), abs=1e-12)  # V = 350 deg
    r = tps.read()
    assert r.face == "right" and tps.get_face() == "right"
    assert r.a_rad == pytest.approx(2 * math.pi - 0.1, abs=1e-6)
    assert r.e_rad == pytest.approx(math.radians(100.0), abs=1e-6)


@pytest.mark.parametrize("fault", ["garbage", "drop", "partial", "split", "delay"])
def test_faults_are_recovered(station, tps, fault):
    station.inject(fault, delay_s=0.2)
    r = tps.read()
    assert r.a_rad == pytest.approx(HZ0, abs=1e-12)
    assert r.e_rad == pytest.approx(0.5 * math.pi - V0, abs=1e-12)


def test_late_answer_is_rejected_by_transaction_id(station, tps):
    tps.timeout_s = 0.3
    try:
        # the first answer comes 0.45 s late: after the timeout (0.3 s), the drain (~0.05 s) and the
        # retry (answered at once), during the next reading, whose own answer is 0.2 s late
        station.inject("delay", delay_s=0.45)
        station.inject("split", gap_s=0.001)
        station.inject("delay", delay_s=0.2)
        timeouts = tps.faults["timeout"]
        tps.read()
        stale = tps.faults["stale"]
        r = tps.read()
        assert tps.faults["timeout"] == timeouts + 1 and tps.faults["stale"] == stale + 1
        assert r.a_rad == pytest.approx(HZ0, abs=1e-12)
    finally:
        tps.timeout_s = 0.15


def test_persistent_silence_raises_timeout(station, tps):
    station.inject("drop", count=4)
    with pytest.raises(InstrumentTimeout, match="failed 4 times"):
        tps.read()


def test_unplug_and_back(station, tps):
    station.unplug(60.0)  # ended by replug(), not by a wall-clock wait
    until(lambda: not station.plugged)
    with pytest.raises(InstrumentDisconnected):
        tps.read()
    station.replug()
    until(lambda: station.plugged)
    assert tps.read().a_rad == pytest.approx(HZ0, abs=1e-12)


def test_checksums_catch_every_corrupted_answer():
    with SimulatedGeoComStation(hz_rad=HZ0, v_rad=V0, seed=5) as station:
        tps = LeicaGeoCom(station.url, timeout_s=0.1, retries=8, retry_wait_s=0.0, checksum=True,
                          angle_rpc=2107)
        station.fault_rates = {"corrupt": 0.4}
        for _ in range(15):
            r = tps.read()
            assert r.a_rad == pytest.approx(HZ0, abs=1e-12)
            assert r.e_rad == pytest.approx(0.5 * math.pi - V0, abs=1e-12)
            assert r.compensator is None and r.face == "left"
        assert sum(m.delivered == "corrupt" for m in station.messages()) >= 3
        assert tps.faults["checksum"] + tps.faults["protocol"] + tps.faults["timeout"] >= 3
        tps.close()


def test_refusal_is_not_retried_and_quotes_the_code():
    with SimulatedGeoComStation(motorised=False) as station:
        tps = LeicaGeoCom(station.url, timeout_s=0.15)
        with pytest.raises(InstrumentRefused, match="AUT_MOTOR_ERROR"):
            tps.point_to(0.0, 0.0)
        assert tps.faults["retry"] == 0
        tps.close()


def test_no_instrument_on_the_line():
    with SimulatedGeoComStation(fault_rates={"drop": 1.0}) as station:
        with pytest.raises(InstrumentTimeout, match="no GeoCOM instrument answers"):
            LeicaGeoCom(station.url, timeout_s=0.05, connect_attempts=1)


def test_point_to_sends_the_target_to_better_than_the_instruments_resolution(station, tps):
    resolution_rad = float(rad_from_arcsec(0.1))  # the finest display resolution of Leica total stations
    for a, e in [(1.2345678901234, 0.3210987654321), (6.2831853, -0.0000004), (0.0000012, 1.5707961)]:
        n = len(station.received_targets)
        tps.point_to(a, e)
        (hz, v), = station.received_targets[n:]
        assert abs(hz - a % (2 * math.pi)) < 1e-3 * resolution_rad
        assert abs(v - (0.5 * math.pi - e) % (2 * math.pi)) < 1e-3 * resolution_rad


@pytest.mark.parametrize("rc", sorted(ANGLE_WARNINGS))
def test_angle_warnings_keep_the_reading_and_flag_it(station, tps, rc):
    station.answer_angles(rc)
    faults, retries = tps.faults[ANGLE_WARNINGS[rc]], tps.faults["retry"]
    r = tps.read()
    assert r.a_rad == pytest.approx(HZ0, abs=1e-12) and r.flags == (ANGLE_WARNINGS[rc],)
    assert tps.faults[ANGLE_WARNINGS[rc]] == faults + 1 and tps.faults["retry"] == retries
    assert tps.read().flags == ()


def test_angle_error_code_is_refused(station, tps):
    station.answer_angles(1290)  # TMC_ANGLE_ERROR: no angle measurement
    with pytest.raises(InstrumentRefused, match="TMC_ANGLE_ERROR"):
        tps.read()


def test_angle_outside_its_range_is_read_again(station, tps):
    retries = tps.faults["retry"]
    station.answer_angles(hz_rad=7.5)
    r = tps.read()
    assert r.a_rad == pytest.approx(HZ0, abs=1e-12)
    assert tps.faults["out_of_range"] == 1 and tps.faults["retry"] == retries + 1
    station.answer_angles(v_rad=-0.5, count=4)
    with pytest.raises(InstrumentProtocolError, match=r"outside \[0, 2 pi\) rad: Hz .*, V -0.5"):
        tps.read()
