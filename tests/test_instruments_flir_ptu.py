"""FLIR/DP PTU driver against the simulated unit: resolutions, echo and feedback modes, limits, faults."""

import time

import pytest
from waiting import until

from theograph.errors import InputError
from theograph.instruments import (
    FlirPtu,
    InstrumentDisconnected,
    InstrumentProtocolError,
    InstrumentRefused,
    InstrumentTimeout,
)
from theograph.instruments.simulated import SimulatedFlirPtu
from theograph.units import arcsec_from_rad, rad_from_deg

PAN_RES, TILT_RES = 92.5714, 46.2857


@pytest.fixture(params=[(True, False), (False, True)], ids=["echo-terse", "noecho-verbose"])
def sim(request):
    echo, verbose = request.param
    with SimulatedFlirPtu(pan_steps=1000, tilt_steps=-300, echo=echo, verbose=verbose, seed=2) as s:
        yield s


@pytest.fixture
def ptu(sim):
    d = FlirPtu(sim.url, timeout_s=0.15, retries=3, retry_wait_s=0.01, clock=lambda: time.monotonic() - sim.t0)
    yield d
    d.close()


def test_resolution_and_steps_to_angles(sim, ptu):
    assert ptu.pan_resolution_arcsec == PAN_RES and ptu.tilt_resolution_arcsec == TILT_RES
    r = ptu.read()
    assert float(arcsec_from_rad(r.a_rad)) == pytest.approx(1000 * PAN_RES, rel=1e-12)
    assert float(arcsec_from_rad(r.e_rad)) == pytest.approx(-300 * TILT_RES, rel=1e-12)
    pos = [m for m in sim.messages() if m.meta.get("axis")]
    assert [(m.meta["axis"], m.meta["value"]) for m in pos] == [("pan", 1000), ("tilt", -300)]
    for m in pos:
        assert r.timestamp_s - r.time_window_s / 2 <= m.meta["t_s"] <= r.timestamp_s + r.time_window_s / 2


def test_negative_pan_wraps_to_azimuth(sim, ptu):
    ptu.point_to(float(rad_from_deg(-30.0)), float(rad_from_deg(5.0)))
    r = ptu.read()
    steps = round(-30 * 3600 / PAN_RES)
    assert float(arcsec_from_rad(r.a_rad)) == pytest.approx(1296000 + steps * PAN_RES, rel=1e-12)
    assert sim.axes.pose(sim.now()) == (float(steps), float(round(5 * 3600 / TILT_RES)))


def test_target_beyond_limits_is_refused_with_the_units_message(sim, ptu):
    with pytest.raises(InstrumentRefused, match="Maximum allowable Pan position is 3090"):
        ptu.point_to(float(rad_from_deg(170.0)), 0.0)
    assert ptu.faults["retry"] == 0  # a refusal is not repeated


@pytest.mark.parametrize("fault", ["garbage", "drop", "partial", "split", "delay"])
def test_faults_are_recovered(sim, ptu, fault):
    sim.inject(fault, delay_s=0.25)
    r = ptu.read()
    assert float(arcsec_from_rad(r.a_rad)) == pytest.approx(1000 * PAN_RES, rel=1e-12)
    assert float(arcsec_from_rad(r.e_rad)) == pytest.approx(-300 * TILT_RES, rel=1e-12)


def test_late_answer_is_not_taken_for_the_next_query(sim, ptu):
    # the pan answer comes 0.2 s late, after the driver gave up on it: it is drained before the retry,
    # never taken for the tilt position
    sim.inject("delay", delay_s=0.2)
    pan = ptu.query_steps("PP")
    tilt = ptu.query_steps("TP")
    assert (pan, tilt) == (1000, -300)


def test_verbose_answer_for_the_other_axis_is_skipped():
    with SimulatedFlirPtu(pan_steps=1000, tilt_steps=-300, echo=True, verbose=False) as sim:
        ptu = FlirPtu(sim.url, timeout_s=0.3, retries=3, retry_wait_s=0.01, verbose_feedback=True)
        assert sim.verbose
        # the first PP answer comes so late (0.45 s) that it arrives during the TP query that follows the
        # PP retry (sent at ~0.36 s, answered at once); the TP answer itself is 0.2 s late
        sim.inject("delay", delay_s=0.45)
        sim.inject("split", gap_s=0.001)
        sim.inject("delay", delay_s=0.2)
        assert ptu.query_steps("PP") == 1000
        stale = ptu.faults["stale"]
        assert ptu.query_steps("TP") == -300
        assert ptu.faults["stale"] == stale + 1
        ptu.close()


def test_async_limit_notices_are_skipped(sim, ptu):
    sim.write_raw(b"!P\r\n")
    assert ptu.query_steps("TP") == -300


def test_persistent_silence_times_out(sim, ptu):
    sim.inject("drop", count=4)
    with pytest.raises(InstrumentTimeout, match="failed 4 times"):
        ptu.query_steps("PP")


def test_unplug_and_back(sim, ptu):
    # the outage ends by event (replug), not after a wall-clock time a loaded machine could overrun
    sim.unplug(60.0)
    until(lambda: not sim.plugged)
    with pytest.raises(InstrumentDisconnected):
        ptu.read()
    sim.replug()
    until(lambda: sim.plugged)
    assert ptu.query_steps("PP") == 1000


def test_sign_flips():
    with SimulatedFlirPtu(pan_steps=100, tilt_steps=50) as sim:
        d = FlirPtu(sim.url, pan_sign=-1, tilt_sign=-1, timeout_s=0.15)
        r = d.read()
        assert float(arcsec_from_rad(r.a_rad)) == pytest.approx(1296000 - 100 * PAN_RES, rel=1e-12)
        assert float(arcsec_from_rad(r.e_rad)) == pytest.approx(-50 * TILT_RES, rel=1e-12)
        assert d.steps_for(r.a_rad, r.e_rad) == (100, 50)
        d.close()


def test_command_validation():
    with SimulatedFlirPtu() as sim:
        d = FlirPtu(sim.url, timeout_s=0.15)
        with pytest.raises(InputError, match="one word"):
            d.command("PP 100")
        with pytest.raises(InstrumentRefused, match="Illegal"):
            d.command("XYZZY")
        d.close()


# -- answers matched to their questions whatever mode the unit starts in ------------------------------------

@pytest.mark.parametrize("echo", [True, False], ids=["echo", "noecho"])
@pytest.mark.parametrize("verbose", [True, False], ids=["verbose", "terse"])
def test_late_pan_answer_is_never_taken_for_the_tilt(echo, verbose):
    with SimulatedFlirPtu(pan_steps=1000, tilt_steps=-300, echo=echo, verbose=verbose) as sim:
        ptu = FlirPtu(sim.url, timeout_s=0.15, retries=3, retry_wait_s=0.01)
        assert ptu.verbose and sim.verbose
        # the first PP answer is held back until just before the TP answer: the driver gave up on it, asked
        # PP again (answered at once) and then TP, and the late pan answer arrives in front of the tilt's
        sim.inject("late", after=2)
        r = ptu.read()
        assert [m.delivered for m in sim.messages() if m.meta.get("axis")] == ["late", "intact", "intact"]
        assert float(arcsec_from_rad(r.a_rad)) == pytest.approx(1000 * PAN_RES, rel=1e-12)
        assert float(arcsec_from_rad(r.e_rad)) == pytest.approx(-300 * TILT_RES, rel=1e-12)
        assert ptu.faults["stale"] >= 1
        ptu.close()
        assert sim.verbose == verbose  # the unit is left in the mode it was found in


def test_the_simulator_reproduces_the_fault_with_terse_answers():
    # forcing terse answers (for a unit without verbose mode) gives the confusion the protocol allows (a pan
    # count within the tilt limits: one outside them would be refused by the range check)
    with SimulatedFlirPtu(pan_steps=500, tilt_steps=-300, echo=False, verbose=False) as sim:
        ptu = FlirPtu(sim.url, timeout_s=0.15, retries=3, retry_wait_s=0.01, verbose_feedback=False)
        sim.inject("late", after=2)
        assert ptu.query_steps("PP") == 500
        assert ptu.query_steps("TP") == 500  # the pan count taken for the tilt
        ptu.close()


def test_a_unit_that_lost_verbose_mode_is_switched_back(sim, ptu):
    sim.verbose = False  # a power cycle behind the driver's back
    assert ptu.query_steps("TP") == -300
    assert sim.verbose


# -- limit notices anywhere in the stream -----------------------------------------------------------------

@pytest.mark.parametrize("notice", ["!P", "!T", "!T!P", "!P\r\n"])
def test_limit_notice_just_before_an_answer_keeps_the_answer(sim, ptu, notice):
    sim.notice(notice)
    r = ptu.read()
    assert float(arcsec_from_rad(r.a_rad)) == pytest.approx(1000 * PAN_RES, rel=1e-12)
    axes = {"P": "pan", "T": "tilt"}
    seen = [axes[c] for c in notice.replace("!", "").strip()]
    assert [ax for _, ax in ptu.limit_notices] == seen
    assert ptu.faults["limit_notice"] == len(seen) and ptu.faults["retry"] == 0
    assert set(r.flags) == {f"{ax}_limit" for ax in seen}
    assert ptu.read().flags == ()


# -- answers that cannot be the unit's position -------------------------------------------------------------

def test_limits_are_queried(sim, ptu):
    assert ptu.pan_limits_steps == (-3090, 3090) and ptu.tilt_limits_steps == (-907, 604)


def test_position_outside_the_limits_is_refused_and_read_again(sim, ptu):
    sim.force_position("tilt", 999999)
    r = ptu.read()
    assert float(arcsec_from_rad(r.e_rad)) == pytest.approx(-300 * TILT_RES, rel=1e-12)
    assert ptu.faults["out_of_range"] == 1 and ptu.faults["retry"] == 1
    sim.force_position("pan", 999999, count=4)
    with pytest.raises(InstrumentProtocolError, match="pan position 999999 steps .* outside the unit's range "
                                                      "-3090..3090"):
        ptu.read()
