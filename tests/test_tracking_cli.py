"""``theograph track``: --simulate end to end (figures, files, rerun recording), and a configuration of
recorded stations (encoder logs, image folders with timestamp files) calibrated by ``theograph calibrate``,
with its errors (a calibration for another station, timestamps that do not match the frames)."""

from __future__ import annotations

import csv
import json

import cv2
import numpy as np
import pytest

from theograph.cli import main
from theograph.instruments import format_encoder_line
from theograph.instruments.simulated_camera import SimulatedCamera
from theograph.instruments.simulated_head import SimulatedHead
from theograph.intersection import stations_from_calibration
from theograph.model.instrument import readings_for_pixel
from theograph.results import load_calibration


def _json(capsys, *argv):
    capsys.readouterr()
    code = main(list(argv) + ["--json", "-q"])
    out = capsys.readouterr()
    return code, (json.loads(out.out) if out.out.strip() else None), out.err


def test_simulate_prints_the_figures_and_writes_the_files(tmp_path, capsys):
    out = tmp_path / "t"
    code, doc, err = _json(capsys, "track", "--simulate", "--duration", "0.6", "--out", str(out),
                           "--rrd", str(out / "track.rrd"), "--frames-every", "3")
    assert code == 0, err
    assert doc["epochs"] == 31 and doc["filtered_rms_error_m"] < 0.05
    for k in ("latency_median_ms", "latency_p99_ms", "epochs_per_s", "smoothed_coverage_95"):
        assert k in doc
    assert (out / "track.rrd").stat().st_size > 10_000
    assert not list(out.glob(".*partial"))
    from theograph.viz import read_recording

    entities = read_recording(out / "track.rrd").entities()
    for e in ("/world/stations", "/world/rays", "/world/track/position", "/world/track/ellipsoid",
              "/world/smoothed/path", "/camera/S2/image", "/camera/S2/detection", "/track/sigma_max_mm"):
        assert e in entities
    rows = list(csv.DictReader(line for line in open(out / "trajectory.csv") if not line.startswith("#")))
    assert len(rows) >= 30 and float(rows[5]["smoothed_cov_xx_m2"]) > 0
    code, doc, err = _json(capsys, "track", "--simulate", "--faults", "--duration", "1.0", "--out", str(out))
    assert code == 0, err
    assert doc["frame_period_ms"] == pytest.approx(20.0)
    reasons = doc["degraded_reasons"]
    assert reasons and sum(reasons.values()) >= doc["degraded_epochs"] > 0
    assert all(why.split(":")[0] in ("S1", "S2", "S3") for why in reasons)


def test_the_summary_says_what_latency_measures_and_why_epochs_were_degraded():
    from theograph.cli.cmd_track import _format

    fig = {"epochs": 50, "kinds": {"point": 40, "ray": 5, "prediction": 4, "skipped": 1}, "degraded_epochs": 12,
           "degraded_reasons": {"S3: no frame": 10, "S2: no target": 3}, "latency_median_ms": 5.0,
           "latency_p99_ms": 30.0, "epochs_per_s": 400.0, "frame_period_ms": 20.0}
    text = "\n".join(_format(fig))
    assert "degraded: 12" in text and "10 S3: no frame; 3 S2: no target" in text
    assert "median 5.00 ms (0.2 frame periods of 20.00 ms), p99 30.00 ms (1.5)" in text
    assert "CPU time it took on this machine" in text and "could not keep up" not in text
    fig.update(latency_median_ms=242.6, degraded_reasons={}, degraded_epochs=0)
    text = "\n".join(_format(fig))
    assert "12.1 frame periods" in text and "could not keep up with 50 frames/s" in text
    assert "degraded by" not in text


def test_degraded_reasons_are_counted_once_per_epoch_without_their_details():
    from types import SimpleNamespace

    from theograph.tracking.output import degraded_reasons

    epochs = [SimpleNamespace(degraded=("S1: no frame", "S2: interpolation refused: needs 3 readings (one beyond)")),
              SimpleNamespace(degraded=("S1: no frame", "S1: no frame")), SimpleNamespace(degraded=())]
    assert degraded_reasons(SimpleNamespace(filtered=epochs)) == {
        "S1: no frame": 2, "S2: interpolation refused: needs 3 readings": 1}


def test_bad_command_lines(tmp_path, capsys):
    code, _, err = _json(capsys, "track", "--out", str(tmp_path / "x"))
    assert code == 2 and "either a track configuration file or --simulate" in err
    code, _, err = _json(capsys, "track", "--simulate", "--duration", "-1", "--out", str(tmp_path / "x"))
    assert code == 2 and "--duration" in err


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A calibration from the demo, and three stations' recordings of a target crossing its volume."""
    d = tmp_path_factory.mktemp("trackcfg")
    assert main(["simulate", "demo", "--out", str(d / "sim"), "-q"]) == 0
    assert main(["calibrate", str(d / "sim" / "project.toml"), "--out", str(d / "cal"), "-q"]) == 0
    cal_path = d / "cal" / "calibration.json"
    cal = load_calibration(cal_path)
    sts, _ = stations_from_calibration(cal)
    target = lambda t: np.stack([-4.0 + 3.0 * t, 1.0 + 0 * t, 4.0 + 1.0 * t], axis=-1)  # noqa: E731
    grid = np.linspace(-0.5, 1.5, 401)
    lines = ['[track]\nmotion = "cv"\nq = 5.0\nframe_rate_hz = 25.0\n',
             '[target]\ndetector = "spot"\ngain_e_per_dn = 1.0\nread_noise_dn = 2.0\n']
    for st in sts:
        n = grid.size
        a, e = readings_for_pixel(np.broadcast_to(st.station, (n, 15)), np.broadcast_to(st.mount, (n, 6)),
                                  np.broadcast_to(st.camera, (n, st.camera.size)), target(grid),
                                  np.broadcast_to(st.camera[2:4], (n, 2)), st.distortion)
        head = lambda t, a=a, e=e: (np.interp(t, grid, a), np.interp(t, grid, e))  # noqa: E731
        h = SimulatedHead(head, rate_hz=100, duration_s=0.6, seed=1, sigma_rad=2e-6)
        with open(d / f"{st.name}.log", "w") as fh:
            while np.isfinite(h.next_arrival_s()):
                r = h.read()
                fh.write(format_encoder_line(r.timestamp_s, r.a_rad, r.e_rad, None, r.seq) + "\n")
        cam = SimulatedCamera(st.station, st.mount, st.camera, head, target, distortion=st.distortion,
                              size_px=(1280, 1024), fps=25, duration_s=0.5, seed=2)
        (d / st.name).mkdir()
        rows = ["frame,t_start_s,exposure_s"]
        while np.isfinite(cam.next_arrival_s()):
            f = cam.read()
            cv2.imwrite(str(d / st.name / f"{f.index:04d}.png"), f.image)
            rows.append(f"{f.index:04d}.png,{f.t_s - f.exposure_s / 2!r},{f.exposure_s!r}")
        (d / f"{st.name}_times.csv").write_text("\n".join(rows) + "\n")
        lines.append(f'[stations.{st.name}]\ncalibration = "cal/calibration.json"\nencoder_log = "{st.name}.log"\n'
                     f'video = "{st.name}"\ntimestamps = "{st.name}_times.csv"\nencoder_sigma_arcsec = 0.5\n')
    (d / "track.toml").write_text("\n".join(lines))
    return d, target


def test_recorded_stations_are_tracked(recorded, capsys):
    d, target = recorded
    code, doc, err = _json(capsys, "track", str(d / "track.toml"), "--out", str(d / "out"))
    assert code == 0, err
    assert doc["epochs"] == 13 and doc["kinds"]["point"] >= 12
    rows = list(csv.DictReader(line for line in open(d / "out" / "trajectory.csv") if not line.startswith("#")))
    t = np.array([float(r["t_s"]) for r in rows])
    p = np.array([[float(r[f"smoothed_{c}_m"]) for c in "xyz"] for r in rows])
    assert np.max(np.abs(p - target(t))) < 0.01
    readings = list(csv.DictReader(open(d / "out" / "readings.csv")))
    assert len(readings) == 3 * 61


def test_a_calibration_for_another_station_is_refused(recorded, capsys, tmp_path):
    d, _ = recorded
    text = (d / "track.toml").read_text().replace("[stations.S3]", "[stations.S9]")
    bad = d / "bad.toml"
    bad.write_text(text)
    code, _, err = _json(capsys, "track", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and "bad.toml, line" in err and "no station 'S9'" in err
    assert not (tmp_path / "o").exists()


def test_timestamps_that_do_not_match_the_frames_are_refused(recorded, capsys, tmp_path):
    d, _ = recorded
    times = (d / "S1_times.csv").read_text().splitlines()
    (d / "short_times.csv").write_text("\n".join(times[:-2]) + "\n")
    bad = d / "bad_times.toml"
    bad.write_text((d / "track.toml").read_text().replace('timestamps = "S1_times.csv"',
                                                           'timestamps = "short_times.csv"'))
    code, _, err = _json(capsys, "track", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and "short_times.csv" in err and "have no row" in err


def test_a_frame_stamped_just_after_the_last_epoch_adds_no_state(tmp_path, capsys):
    """With --faults over 2 s a station comes back online at the flight's end and stamps its frame 17 us after
    the last epoch: that epoch is skipped with its reason instead of making the motion model singular."""
    assert main(["track", "--simulate", "--faults", "--duration", "2", "--out", str(tmp_path / "t"), "-q",
                 "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out[out.index("{"):])
    assert data["ok"] is not False and "degraded_reasons" in data


def _live_config(d, sts, target_m, fps, n_frames, ports, videos=None, max_encoder_gap_s=5.0):
    """Two live stations: each a simulated GeoCOM on a pseudo-terminal aimed at the static target, and a
    video file (lossless FFV1) of the target as its camera sees it."""
    import math

    lines = [f'[track]\nmotion = "cv"\nq = 0.01\nframe_rate_hz = {fps}\n'
             # generous: a loaded machine answers slowly; the target and the heads stand still
             f'max_wait_s = 2.0\nmax_encoder_gap_s = {max_encoder_gap_s}\n',
             '[target]\ndetector = "spot"\ngain_e_per_dn = 1.0\nread_noise_dn = 2.0\n']
    heads = {}
    for st, port in zip(sts, ports):
        a, e = readings_for_pixel(st.station[None], st.mount[None], st.camera[None], target_m[None],
                                  st.camera[None, 2:4], st.distortion)
        heads[st.name] = (float(a[0]) % (2 * math.pi), float(e[0]))
        video = (videos or {}).get(st.name)
        if video is None:
            video = d / f"{st.name}.avi"
            cam = SimulatedCamera(st.station, st.mount, st.camera,
                                  lambda t, a=a[0], e=e[0]: (np.full(np.shape(t), a), np.full(np.shape(t), e)),
                                  lambda t: np.broadcast_to(target_m, np.shape(t) + (3,)), distortion=st.distortion,
                                  size_px=(1280, 1024), fps=fps, duration_s=n_frames / fps - 1e-6, seed=3)
            w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), fps, (1280, 1024), False)
            while np.isfinite(cam.next_arrival_s()):
                w.write(cam.read().image)
            w.release()
        lines.append(f'[stations.{st.name}]\ncalibration = "{d / "cal" / "calibration.json"}"\ndevice = "geocom"\n'
                     f'port = "{port}"\nvideo = "{video}"\nencoder_sigma_arcsec = 1.0\n')
    return "\n".join(lines), heads


def _run_live(recorded, tmp_path, capsys, n_frames, fps=10.0, before=None, **kw):
    """Two simulated GeoCOM stations aimed at a static target, their videos, and ``theograph track`` on
    them (``before(sims)`` runs first); returns (exit code, JSON summary, stderr, the target (3,) m)."""
    from theograph.instruments.simulated import SimulatedGeoComStation

    d, target = recorded
    sts, _ = stations_from_calibration(load_calibration(d / "cal" / "calibration.json"))
    p = target(0.25)
    text, heads = _live_config(d, sts[:2], p, fps, n_frames, ["PORT0", "PORT1"], **kw)
    sims = [SimulatedGeoComStation(hz_rad=heads[st.name][0], v_rad=0.5 * np.pi - heads[st.name][1],
                                   incline_rad=(0.0, 0.0), seed=5 + j) for j, st in enumerate(sts[:2])]
    try:
        if before is not None:
            before(sims)
        cfg = tmp_path / "live.toml"
        cfg.write_text(text.replace("PORT0", sims[0].url).replace("PORT1", sims[1].url))
        code, doc, err = _json(capsys, "track", str(cfg), "--out", str(tmp_path / "out"), "--duration", "60")
    finally:
        for s in sims:
            s.close()
    return code, doc, err, p


def test_live_stations_are_tracked_from_drivers_and_cameras(recorded, capsys, tmp_path):
    """Simulated GeoCOM stations on pseudo-terminals and video files played as triggered cameras: the CLI
    intersects the static target in the epochs, keeps every reading the drivers gave."""
    n_frames = 8
    code, doc, err, p = _run_live(recorded, tmp_path, capsys, n_frames)
    assert code == 0, err
    assert doc["epochs"] >= n_frames - 1 and doc["kinds"]["point"] >= n_frames // 2, doc
    rows = list(csv.DictReader(line for line in open(tmp_path / "out" / "trajectory.csv") if not line.startswith("#")))
    pts = [r for r in rows if r["kind"] == "point"]
    assert pts and all(r["stations"] == "S1 S2" for r in pts)
    smoothed = np.array([[float(r[f"smoothed_{c}_m"]) for c in "xyz"] for r in pts])
    assert np.max(np.linalg.norm(smoothed - p, axis=1)) < 0.01
    readings = list(csv.DictReader(open(tmp_path / "out" / "readings.csv")))
    assert len(readings) >= 2 * n_frames  # polled as fast as the devices answer, every one kept


def test_a_live_driver_unplugged_for_a_while_degrades_its_epochs(recorded, capsys, tmp_path, monkeypatch):
    """S2's simulated device is unplugged for 0.6 s half a second after its first reading: the epochs
    exposed meanwhile are degraded by S2's encoder, the others intersected, and the run goes on."""
    from theograph.cli import cmd_acquire

    opened = cmd_acquire.open_driver
    unplugged = []

    class UnplugsAfterHalfASecond:
        def __init__(self, inner, sim):
            self.inner, self.sim, self.t_first = inner, sim, None

        def read(self):
            r = self.inner.read()
            self.t_first = r.timestamp_s if self.t_first is None else self.t_first
            if r.timestamp_s > self.t_first + 0.5 and not unplugged:
                self.sim.unplug(0.6)
                unplugged.append(r.timestamp_s)
            return r

        def __getattr__(self, name):
            return getattr(self.inner, name)

    def before(sims):
        monkeypatch.setattr(cmd_acquire, "open_driver", lambda kind, url, **kw: (
            UnplugsAfterHalfASecond(opened(kind, url, **kw), sims[1]) if url == sims[1].url
            else opened(kind, url, **kw)))

    code, doc, err, _ = _run_live(recorded, tmp_path, capsys, 20, before=before, max_encoder_gap_s=0.3)
    assert code == 0, err
    assert unplugged
    by_s2 = [why for why in doc["degraded_reasons"] if why.startswith("S2: ") and "encoder" in why]
    assert by_s2 and doc["kinds"]["point"] >= 2, doc
    rows = list(csv.DictReader(line for line in open(tmp_path / "out" / "trajectory.csv") if not line.startswith("#")))
    assert any("S2" in r["degraded"] and r["stations"] == "S1" for r in rows)


def test_a_live_port_or_camera_that_cannot_be_opened_exits_2(recorded, capsys, tmp_path):
    from theograph.instruments.simulated import SimulatedGeoComStation

    d, target = recorded
    sts, _ = stations_from_calibration(load_calibration(d / "cal" / "calibration.json"))
    sts = sts[:2]
    videos = {st.name: tmp_path / "none.avi" for st in sts}
    (tmp_path / "none.avi").write_bytes(b"")
    text, _ = _live_config(d, sts, target(0.25), 10.0, 2, [str(tmp_path / "no-such-tty")] * 2, videos)
    cfg = tmp_path / "bad_port.toml"
    cfg.write_text(text)
    code, _, err = _json(capsys, "track", str(cfg), "--out", str(tmp_path / "o"))
    assert code == 2 and err.startswith("theograph: error:") and "no-such-tty" in err and err.count("\n") == 1
    sim = SimulatedGeoComStation(seed=1)
    try:
        cfg.write_text(text.replace(str(tmp_path / "no-such-tty"), sim.url))
        code, _, err = _json(capsys, "track", str(cfg), "--out", str(tmp_path / "o"))
    finally:
        sim.close()
    assert code == 2 and "none.avi" in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()
