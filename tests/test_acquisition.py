"""Acquisition sessions: readings, exposures and sightings into the project's observation files; encoder
angles interpolated to exposure times with their added uncertainty, end to end into a calibration."""

import json
import math
import time

import numpy as np
import pytest

from theograph import kinds
from theograph.errors import FileFormatError, InputError
from theograph.instruments import AngleReading, interpolate_readings
from theograph.kinds import read_file
from theograph.procedures.acquisition import (
    ExposureRecord,
    ImagePointRecord,
    Session,
    SightingRecord,
    Throttled,
    build_session_problem,
    read_readings_csv,
    record_session,
    write_project_file,
    write_readings_csv,
)
from theograph.simulate.camera_images import DevicePose, IdealPointer, marker_wall_scene
from theograph.units import rad_from_arcsec, wrap_pi


def _readings(n=40, rate=50.0, t0=100.0):
    t = t0 + np.arange(n) / rate
    a = 6.2 + 0.4 * (t - t0)            # through north
    e = 0.3 * np.sin(2 * (t - t0))
    return [AngleReading(float(ti), float(ai % (2 * math.pi)), float(ei), None, None, "test", k, 0.001)
            for k, (ti, ai, ei) in enumerate(zip(t, a, e))]


def test_readings_csv_round_trip(tmp_path):
    rs = _readings(5)
    rs[1] = AngleReading(rs[1].timestamp_s, rs[1].a_rad, 2.9, "right", (1e-5, -2e-5), "geocom:/dev/x", None, 0.01,
                         ("TMC_ACCURACY_GUARANTEE",))
    rs[2] = AngleReading(rs[2].timestamp_s, rs[2].a_rad, 0.1, flags=("pan_limit", "tilt_limit"))
    path = write_readings_csv(tmp_path / "r.csv", rs, comment="test")
    back = read_readings_csv(path)
    assert len(back) == len(rs)
    for r, b in zip(rs, back):
        assert b.timestamp_s == r.timestamp_s and b.seq == r.seq and b.face == r.face and b.source == r.source
        assert b.a_rad == pytest.approx(r.a_rad, abs=1e-14) and b.e_rad == pytest.approx(r.e_rad, abs=1e-14)
        assert b.time_window_s == r.time_window_s and b.flags == r.flags
        assert (b.compensator is None) == (r.compensator is None)
    assert back[1].compensator == pytest.approx((1e-5, -2e-5), abs=1e-18)


def test_readings_csv_errors_name_line_and_column(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("t_s,a_deg,e_deg\n1.0,10,5\n0.5,11,5\n")
    with pytest.raises(FileFormatError, match="increase") as err:
        read_readings_csv(p)
    assert err.value.line == 3
    p.write_text("t_s,a_deg,e_deg,flags\n1.0,10,5,\n2.0,10,5,TMC_ANGLE_OK bad-flag\n")
    with pytest.raises(FileFormatError, match="flags must be words") as err:
        read_readings_csv(p)
    assert err.value.line == 3
    p.write_text("t_s,a_deg,elev_deg\n1.0,10,5\n")
    with pytest.raises(FileFormatError, match="elev_deg"):
        read_readings_csv(p)


def _session():
    s = Session(station="S7")
    s.readings = _readings()
    t = np.array([r.timestamp_s for r in s.readings])
    # inside the span (between readings), and one after it
    for k, te in enumerate([t[5] + 0.007, t[20] + 0.013, t[33] + 0.002, t[-1] + 0.5]):
        s.exposures.append(ExposureRecord(f"S7-{k + 1:04d}", float(te),
                                          [ImagePointRecord("P1", (100.5 + k, 200.25), (0.05, 0.07)),
                                           ImagePointRecord("P2", (300.0, 50.0 + k), (0.1, 0.1))]))
    s.sightings.append(SightingRecord("P1", AngleReading(101.0, 1.0, math.pi - 0.2, "right"), (4.8e-6, 9.6e-6)))
    s.sightings.append(SightingRecord("P2", AngleReading(101.5, 3.0, 0.1, None), (4.8e-6, 4.8e-6)))
    return s


def test_session_files_are_project_observation_files(tmp_path):
    s = _session()
    enc = (rad_from_arcsec(1.0), rad_from_arcsec(2.0))
    files = s.write(tmp_path, encoder_sigma_rad=enc, sigma_floor_px=0.02)
    # images.csv is read by the project loader's reader, units and all
    obs = read_file("image", files.images)
    assert len(obs) == 6 and set(obs.station) == {"S7"} and obs.image[0] == "S7-0001"
    ref = interpolate_readings(s.readings, [e.t_s for e in s.exposures[:3]], encoder_sigma_rad=enc)
    assert np.allclose(obs.a_rad[::2], ref.a_rad, atol=1e-12) and np.allclose(obs.e_rad[::2], ref.e_rad, atol=1e-12)
    assert np.allclose(obs.reading_sigma_rad[::2, 0], ref.sigma_a_rad, rtol=1e-9)
    assert np.allclose(obs.reading_sigma_rad[::2, 1], ref.sigma_e_rad, rtol=1e-9)
    assert np.all(obs.reading_sigma_rad[:, 0] >= rad_from_arcsec(1.0) * 0.7)
    assert np.allclose(obs.sigma_px[0], np.hypot([0.05, 0.07], 0.02))
    assert np.allclose(obs.uv_px[2], [101.5, 200.25])
    # the exposure outside the span is listed with its reason and gives no image rows
    rows = [ln.split(",") for ln in files.exposures.read_text().splitlines() if not ln.startswith("#")]
    header, body = rows[0], rows[1:]
    status = [r[header.index("status")] for r in body]
    assert status[:3] == ["ok"] * 3 and "outside" in status[3]
    added = float(body[1][header.index("added_sigma_a_arcsec")])
    total = float(body[1][header.index("sigma_a_arcsec")])
    assert 0 <= added <= total
    # sightings.csv likewise; face right from the reading
    sg = read_file("sighting", files.sightings)
    assert sg.point == ["P1", "P2"] and sg.face == ["right", "left"]
    assert sg.e_rad[0] == pytest.approx(math.pi - 0.2) and sg.sigma_e_rad[0] == pytest.approx(9.6e-6)
    info = json.loads(files.session.read_text())
    assert info["counts"] == {"readings": 40, "gaps": 0, "missing_readings": 0, "exposures": 4,
                              "exposures_used": 3, "image_points": 6, "sightings": 2, "flagged_readings": 0}
    assert 'file = "images.csv"' in files.observations.read_text()
    with pytest.raises(InputError, match="exists"):
        s.write(tmp_path)


def test_project_file_for_a_session_loads(tmp_path):
    from theograph.files.writer import write_csv
    from theograph.model import camera_parameters, station_parameters
    from theograph.project import load_project

    s = _session()
    s.write(tmp_path, encoder_sigma_rad=rad_from_arcsec(1.0))
    write_csv(tmp_path / "control.csv", ["point", "x_m", "y_m", "z_m"],
              [["P1", 1.0, 20.0, 2.0], ["P2", -3.0, 18.0, 0.5]])
    st = station_parameters({"orientation": 0.1}).fix("x", "y", "z")
    cam = camera_parameters({"focal_px": 1000.0, "cx_px": 320.0, "cy_px": 240.0})
    write_project_file(tmp_path / "project.toml", name="t", station="S7", station_params=st, camera_name="C",
                       camera_params=cam, width_px=640, height_px=480, control_file="control.csv",
                       observations=((kinds.get("image"), "images.csv"), (kinds.get("sighting"), "sightings.csv")))
    pr = load_project(tmp_path / "project.toml")
    assert [o.name for o in pr.observations] and sum(len(o) for o in pr.observations) == 8


class _FakeClock:
    """A clock that only moves when the code under test sleeps (or a test says so): no wall time."""

    def __init__(self, overshoot_s: float = 0.0):
        self.t = 100.0
        self.overshoot_s = overshoot_s  # a loaded machine wakes a sleeper late

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        assert dt > 0
        self.t += dt + self.overshoot_s


def test_throttled_reader_keeps_its_rate():
    clock = _FakeClock()
    ptr = IdealPointer(clock=clock)
    r = Throttled(ptr, 50.0, clock=clock, sleep=clock.sleep)
    ts = [r.read().timestamp_s for _ in range(11)]
    assert np.diff(ts) == pytest.approx(np.full(10, 0.02))   # reads come exactly a period apart
    with pytest.raises(InputError):
        Throttled(ptr, 0.0)


def test_throttled_reader_after_a_late_wake_up_does_not_burst():
    """Sleeps that end late (a loaded machine) start the next period from the late read: no two reads are
    ever closer than a period, and the reader does not try to catch up."""
    clock = _FakeClock(overshoot_s=0.013)
    ptr = IdealPointer(clock=clock)
    r = Throttled(ptr, 50.0, clock=clock, sleep=clock.sleep)
    ts = [r.read().timestamp_s for _ in range(6)]
    clock.t += 0.07                     # the caller was busy for 3.5 periods
    ts += [r.read().timestamp_s for _ in range(3)]
    assert np.diff(ts[:6]) == pytest.approx(np.full(5, 0.033))
    assert ts[6] - ts[5] == pytest.approx(0.07)
    assert np.diff(ts[6:]) == pytest.approx(np.full(2, 0.033))


def test_polled_session_exposes_between_polls():
    """Synchronous exposures land between two readings; the camera sees the true pose there."""
    sc = marker_wall_scene(3)
    t0 = time.monotonic()
    ptr = IdealPointer(0.01, 0.05, clock=lambda: time.monotonic() - t0, reading_sigma_rad=rad_from_arcsec(1.0))
    cam = sc.camera_for(DevicePose(ptr), seed=1)

    class Moving:
        def __init__(self):
            self.k = 0

        def read(self):
            self.k += 1
            ptr.point_to(0.01 + 0.001 * self.k, 0.05)
            return ptr.read()

        def close(self):
            pass

    s, shots = record_session(Moving(), n=30, camera=cam, exposure_every=5, keep_images=True)
    assert len(s.readings) == 30 and len(s.exposures) == len(shots) == 6
    t = np.array([r.timestamp_s for r in s.readings])
    for ex in s.exposures:
        k = np.searchsorted(t, ex.t_s)
        assert 0 < k < len(t) and t[k - 1] < ex.t_s < t[k]
    assert not any(sh.rendered for sh in shots)   # nothing was drawn while recording
    with pytest.raises(InputError, match="exactly one"):
        record_session(Moving(), n=3, camera=cam)


def test_stream_session_interpolated_uncertainty_end_to_end():
    """A head sweeping in front of a marker wall, read through the encoder-stream driver at 25 Hz; a
    free-running camera exposes between the readings; markers measured where the starting values predict
    them; readings interpolated to the exposures.  (1) The interpolated angles' errors against the true
    pose at the exposure match their sigmas.  (2) With the interpolation's uncertainty in the factors
    (one reading variable per image, all its points sharing it) the calibration is consistent: sigma0
    about 1, truth within 4 sigma.  (3) With only the encoder's own sigma it is not."""
    from theograph.instruments import EncoderStreamReader
    from theograph.instruments.simulated import SimulatedEncoderStream
    from theograph.procedures.measure import try_measure_near
    from theograph.solver import SolverSettings, solve

    sc = marker_wall_scene(7, pan_period_s=3.0)
    w, h = sc.sensor.width_px, sc.sensor.height_px

    def measure(shot, a, e):
        pred = sc.predict_px(a, e)
        names = sorted((k for k, uv in pred.items() if 15 <= uv[0] <= w - 16 and 15 <= uv[1] <= h - 16),
                       key=lambda k: np.hypot(pred[k][0] - w / 2, pred[k][1] - h / 2))[:5]
        found = [try_measure_near(shot.image, n, pred[n], "disc", roi_half_px=10)[0] for n in names]
        return [p for p in found if p is not None]

    enc = rad_from_arcsec(1.0)
    with SimulatedEncoderStream(sc.trajectory, rate_hz=25.0, seed=1) as sim:
        rd = EncoderStreamReader(sim.url, timeout_s=0.5)
        try:
            s, shots = record_session(rd, duration_s=1.6, camera=sc.camera_for(DevicePose(sim), seed=2),
                                      exposure_period_s=0.07, measure=measure, encoder_sigma_rad=enc,
                                      keep_images=True)
        finally:
            rd.close()
    assert len(s.readings) >= 38 and not s.gaps
    (res, used), _ = s.interpolate(encoder_sigma_rad=enc)
    assert len(used) >= 10
    za = np.array([wrap_pi(res.a_rad[k] - shots[i].a_rad) for k, i in enumerate(used)]) / res.sigma_a_rad
    ze = np.array([res.e_rad[k] - shots[i].e_rad for k, i in enumerate(used)]) / res.sigma_e_rad
    assert 0.4 < np.sqrt(np.mean(np.r_[za, ze] ** 2)) < 1.8
    assert np.median(res.added_sigma_a_rad) > 3 * enc     # the interpolation dominates at this speed

    def calibrate(mode):
        p, info = build_session_problem(s, sc.start_station, sc.start_camera, sc.control_m, encoder_sigma_rad=enc,
                                        readings=mode)
        r = solve(p, SolverSettings())
        z = [(r.estimate(f"{v}.{n}") - sc.station[n]) / r.sigma(f"{v}.{n}") for v, n in
             (("S1", "orientation"), ("S1/C", "mount_pitch"), ("S1/C", "mount_roll"))]
        z.append((r.estimate("C.focal_px") - sc.camera["focal_px"]) / r.sigma("C.focal_px"))
        return r, np.array(z), info

    r, z, info = calibrate("variables")
    assert info["n_points"] >= 40
    assert r.converged and 0.6 < r.sigma0 < 1.5, r.sigma0
    assert np.all(np.abs(z) < 4.0), z
    r_enc, z_enc, _ = calibrate("encoder")
    # measured: sigma0 about 7.6 and the orientation about 100 of its sigmas off
    assert r_enc.sigma0 > 3.0 and np.max(np.abs(z_enc)) > 10.0, (r_enc.sigma0, z_enc)
