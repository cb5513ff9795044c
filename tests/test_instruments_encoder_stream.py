"""The line format (parse/format/log files) and the stream reader against the simulated encoder."""

import math
import time

import pytest

from theograph.errors import FileFormatError, InputError
from theograph.instruments import (
    EncoderStreamReader,
    InstrumentChecksumError,
    InstrumentTimeout,
    format_encoder_line,
    line_checksum,
    parse_encoder_line,
    read_encoder_log,
)
from theograph.instruments.simulated import SimulatedEncoderStream
from theograph.units import deg_from_rad, rad_from_deg, rad_from_gon


def deg(x):
    return float(deg_from_rad(x))


def traj(t):
    return float(rad_from_deg(350.0 + 40.0 * t)), float(rad_from_deg(80.0 + 30.0 * t))


def test_parse_full_line_with_checksum():
    body = "12.250000,359.981250,95.002100,R,1226"
    line = f"{body}*{line_checksum(body):02X}"
    r = parse_encoder_line(line, source="x")
    assert (r.timestamp_s, r.face, r.seq, r.source) == (12.25, "right", 1226, "x")
    assert deg(r.a_rad) == pytest.approx(359.98125, abs=1e-12)
    assert deg(r.e_rad) == pytest.approx(95.0021, abs=1e-12)


def test_documented_example_line():
    r = parse_encoder_line("12.250,359.98125,45.00210,L,1226*6B", require_checksum=True)
    assert (r.timestamp_s, r.face, r.seq) == (12.25, "left", 1226)


def test_nmea_style_checksum_value():
    # XOR of the bytes, checked by hand: '1' ^ ',' ^ '2' ^ ',' ^ '3' = 0x31^0x2C^0x32^0x2C^0x33 = 0x30
    assert line_checksum("1,2,3") == 0x30
    expected = f"*{line_checksum('1.000000,0.000000,0.000000'):02X}"
    assert format_encoder_line(1.0, 0.0, 0.0, checksum=True).endswith(expected)


def test_minimal_line_wraps_angles_and_knows_no_face():
    r = parse_encoder_line("5,-10,-100")
    assert deg(r.a_rad) == pytest.approx(350.0) and deg(r.e_rad) == pytest.approx(260.0)
    assert r.face is None and r.seq is None


def test_other_angle_unit():
    r = parse_encoder_line("1,100,50", angle_unit="gon")
    assert r.a_rad == pytest.approx(float(rad_from_gon(100))) and r.e_rad == pytest.approx(float(rad_from_gon(50)))


@pytest.mark.parametrize("line, match", [
    ("1,2", "3 to 5"),
    ("1,2,x", "e 'x' is not a number"),
    ("1,2,3,Q", "face"),
    ("1,2,3,L,7.5", "seq"),
    ("1,2,3*00", "does not match"),
    ("1,2,3*G1", "two hex digits"),
    ("1,nan,3", "not finite"),
])
def test_bad_lines_are_rejected(line, match):
    with pytest.raises(ValueError, match=match):
        parse_encoder_line(line)


def test_require_checksum():
    with pytest.raises(ValueError, match="require_checksum"):
        parse_encoder_line("1,2,3", require_checksum=True)


def test_round_trip_format_parse():
    line = format_encoder_line(1000.125, *traj(0.3), face="right", seq=42, checksum=True)
    r = parse_encoder_line(line, require_checksum=True)
    assert (r.timestamp_s, r.seq, r.face) == (1000.125, 42, "right")
    assert r.a_rad == pytest.approx(traj(0.3)[0] - 2 * math.pi, abs=1e-8)
    assert r.e_rad == pytest.approx(traj(0.3)[1], abs=1e-8)


def test_log_file(tmp_path):
    p = tmp_path / "enc.txt"
    p.write_text("# a comment\n\n1.0,10,20\n2.0,11,21,L\n")
    rs = read_encoder_log(p)
    assert [r.timestamp_s for r in rs] == [1.0, 2.0] and rs[1].face == "left"
    p.write_text("1.0,10,20\n2.0,11\n")
    with pytest.raises(FileFormatError, match=r"enc.txt, line 2.*3 to 5"):
        read_encoder_log(p)
    p.write_text("2.0,10,20\n1.0,11,21\n")
    with pytest.raises(FileFormatError, match=r"line 2, field 'timestamp_s'.*does not increase"):
        read_encoder_log(p)


def test_reader_returns_what_the_device_sent():
    with SimulatedEncoderStream(traj, rate_hz=200) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.3)
        rs = [rd.read() for _ in range(20)]
        log = {m.meta["seq"]: m for m in sim.messages()}
        for r in rs:
            parsed = parse_encoder_line(log[r.seq].meta["line"])
            assert (r.timestamp_s, r.a_rad, r.e_rad, r.face) == (parsed.timestamp_s, parsed.a_rad, parsed.e_rad,
                                                                 parsed.face)
        seqs = [r.seq for r in rs]
        assert seqs == list(range(seqs[0], seqs[0] + 20))
        rd.close()


def test_reader_discards_damaged_lines_and_resynchronises():
    with SimulatedEncoderStream(traj, rate_hz=400, checksum=True, seed=9) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.3, require_checksum=True)
        rd.read()
        for kind in ("garbage", "corrupt", "partial", "corrupt"):
            sim.inject(kind)
        rs = [rd.read() for _ in range(30)]
        log = {m.meta["seq"]: m for m in sim.messages()}
        assert all(log[r.seq].intact for r in rs)
        assert rd.faults["checksum"] + rd.faults["format"] >= 3
        assert rd.lost_frames >= 4  # the first line after opening, and the damaged ones
        rd.close()


def test_reader_times_out_on_a_silent_stream_and_quotes_bad_lines():
    with SimulatedEncoderStream(traj, rate_hz=100, checksum=True) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.15, require_checksum=True)
        rd.read()
        sim.running = False
        # lines sent before the stream stopped may still be buffered on a loaded machine: read them first
        with pytest.raises(InstrumentTimeout, match="no line"):
            for _ in range(1000):
                rd.read()
        sim.fault_rates = {"corrupt": 1.0}
        sim.running = True
        with pytest.raises((InstrumentChecksumError, InstrumentTimeout)):
            rd.read()
        rd.close()


def test_reader_survives_unplug():
    with SimulatedEncoderStream(traj, rate_hz=200) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.1)
        before = rd.read()
        sim.unplug(0.15)
        got = None
        t_end = time.monotonic() + 10.0
        # lines buffered before the unplug may still be read first on a loaded machine: read until a line
        # comes after the reader has reopened the link
        while not (got is not None and rd.link.reopened >= 1) and time.monotonic() < t_end:
            try:
                got = rd.read()
            except Exception:  # disconnected / timeout while the device is away
                time.sleep(0.02)
        # later than before the unplug (how many lines were lost depends on the machine's load)
        assert rd.link.reopened >= 1
        assert got is not None and got.seq > before.seq
        rd.close()


def test_reader_argument_checks():
    with pytest.raises(InputError, match="angle unit"):
        EncoderStreamReader("loop://", angle_unit="furlong")
