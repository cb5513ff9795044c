"""Cameras: the OpenCV driver on video files and image folders, the clock offset, the simulated camera and
head with their faults."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from theograph.errors import FileFormatError, InputError
from theograph.instruments.camera import CameraUnavailable, ClockOffset, EndOfSource, VideoCamera
from theograph.instruments.simulated_camera import SimulatedCamera
from theograph.instruments.simulated_head import SimulatedHead
from theograph.intersection import ideal_camera
from theograph.model.instrument import readings_for_pixel
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters


def _video(path, n=5, size=(64, 48)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, size, False)
    for i in range(n):
        w.write(np.full(size[::-1], 20 * i + 10, np.uint8))
    w.release()
    return path


def _folder(d, n=4):
    d.mkdir()
    for i in range(n):
        cv2.imwrite(str(d / f"f{i:03d}.png"), np.full((12, 16), 30 * i, np.uint8))
    return d


def test_video_file_with_timestamps_gives_mid_exposure(tmp_path):
    v = _video(tmp_path / "run.avi")
    ts = tmp_path / "t.csv"
    ts.write_text("frame,t_start_s,exposure_s\n" + "".join(f"{i},{100 + 0.04 * i},0.002\n" for i in range(5)))
    with VideoCamera(v, timestamps=ts) as cam:
        frames = [cam.read() for _ in range(5)]
        with pytest.raises(EndOfSource):
            cam.read()
        assert cam.clock.method == "file"
    assert [f.index for f in frames] == list(range(5))
    assert np.allclose([f.t_s for f in frames], [100 + 0.04 * i + 0.001 for i in range(5)])
    assert frames[0].image.ndim == 2 and frames[3].image.mean() == pytest.approx(70, abs=3)


def test_video_file_without_timestamps_uses_its_own_times(tmp_path):
    v = _video(tmp_path / "run.avi")
    cam = VideoCamera(v, exposure_s=0.004, t0_s=50.0)
    t = [cam.read().t_s for _ in range(3)]
    assert np.allclose(np.diff(t), 0.04) and t[0] == pytest.approx(50.002)


def test_timestamp_file_not_matching_the_video_is_refused(tmp_path):
    v = _video(tmp_path / "run.avi")
    ts = tmp_path / "t.csv"
    ts.write_text("frame,t_start_s\n" + "".join(f"{i},{i * 0.04}\n" for i in range(4)))
    with pytest.raises(FileFormatError, match="4 rows for a video of 5 frames"):
        VideoCamera(v, timestamps=ts)
    ts.write_text("frame,t_start_s\n0,1.0\n1,0.5\n")
    with pytest.raises(FileFormatError, match=r"line 3, field 't_start_s'.*does not increase"):
        VideoCamera(v, timestamps=ts)


def test_image_folder_needs_one_row_per_image(tmp_path):
    d = _folder(tmp_path / "imgs")
    ts = tmp_path / "t.csv"
    ts.write_text("# images of run 3\nframe,t_start_s\n" + "".join(f"f{i:03d}.png,{10 + i * 0.02}\n" for i in range(4)))
    cam = VideoCamera(d, timestamps=ts, exposure_s=0.002)
    frames = [cam.read() for _ in range(4)]
    assert np.allclose([f.t_s for f in frames], [10.001 + i * 0.02 for i in range(4)])
    assert frames[2].image.shape == (12, 16) and frames[2].image[0, 0] == 60
    ts.write_text("frame,t_start_s\n" + "".join(f"f{i:03d}.png,{i}\n" for i in range(3)))
    with pytest.raises(FileFormatError, match=r"1 image\(s\) of the folder have no row: \['f003.png'\]"):
        VideoCamera(d, timestamps=ts)
    ts.write_text("frame,t_start_s\nf000.png,0\nnope.png,1\n")
    with pytest.raises(FileFormatError, match=r"line 3, field 'frame': image 'nope.png' is not in"):
        VideoCamera(d, timestamps=ts)
    with pytest.raises(InputError, match="needs a timestamp file"):
        VideoCamera(d)


def test_camera_that_cannot_be_opened(tmp_path):
    with pytest.raises(CameraUnavailable, match="neither a device number"):
        VideoCamera(tmp_path / "missing.avi")
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"not a video at all")
    with pytest.raises(CameraUnavailable, match="OpenCV cannot open"):
        VideoCamera(bad)


def test_clock_offset_is_the_smallest_delay():
    rng = np.random.default_rng(3)
    off = ClockOffset(window=500)
    stamps = np.arange(500) * 0.02
    delays = 0.004 + rng.exponential(0.003, 500)
    for s, d in zip(stamps, delays):
        off.add(s, s + 1234.5 + d)
    assert off.offset_s == pytest.approx(1234.5 + delays.min())
    assert 0 < off.spread_s < 0.01


def _instrument():
    ps = theodolite_camera_parameters({"x": 0.0, "y": 0.0, "z": 1.5, "orientation": 0.3, "ecc_z": 0.1})
    st, mt = split_theodolite_camera(ps)
    return st.values, mt.values, ideal_camera(4000.0, 63.5, 47.5)


def _moving(station, mount, camera):
    target = lambda t: np.stack([300.0 + 40 * t, 500.0 + 0 * t, 80.0 + 2 * t], axis=-1)  # noqa: E731
    grid = np.linspace(-1, 3, 801)
    n = grid.size
    a, e = readings_for_pixel(np.broadcast_to(station, (n, 15)), np.broadcast_to(mount, (n, 6)),
                              np.broadcast_to(camera, (n, 9)), target(grid - 0.01), np.full((n, 2), [63.5, 47.5]))
    head = lambda t: (np.interp(t, grid, a), np.interp(t, grid, e))  # noqa: E731
    return head, target


def test_simulated_camera_renders_the_target_where_the_model_puts_it():
    station, mount, camera = _instrument()
    head, target = _moving(station, mount, camera)
    cam = SimulatedCamera(station, mount, camera, head, target, size_px=(128, 96), fps=50, duration_s=0.5,
                          jitter_s=1e-4, seed=1)
    frames = []
    while True:
        try:
            frames.append(cam.read())
        except EndOfSource:
            break
    assert len(frames) == 26
    truth = {t.index: t for t in cam.log}
    from theograph.tracking.detection import detect_spot

    err = [detect_spot(f.image)[0].uv_px - truth[f.index].uv_px for f in frames]
    assert np.max(np.abs(err)) < 0.3
    jitter = np.array([f.t_s - truth[f.index].t_s for f in frames])
    assert 3e-5 < np.std(jitter) < 3e-4
    assert all(f.arrival_s > truth[f.index].t_s for f in frames)


def test_simulated_camera_faults_are_logged():
    station, mount, camera = _instrument()
    head, target = _moving(station, mount, camera)
    cam = SimulatedCamera(station, mount, camera, head, target, size_px=(128, 96), duration_s=1.0, drop_rate=0.2,
                          offline=[(0.2, 0.4)], hidden=[(0.6, 0.7)], seed=2)
    got = []
    while np.isfinite(cam.next_arrival_s()):
        got.append(cam.read())
    status = [t.status for t in cam.log]
    assert len(cam.log) == 51 and status.count("offline") == 10
    assert 3 <= status.count("dropped") <= 15
    assert len(got) == status.count("delivered")
    hidden = [t for t in cam.log if 0.6 <= t.t_s < 0.7 and t.status == "delivered"]
    assert hidden and all(t.uv_px is None for t in hidden)


def test_simulated_head_gaps_stalls_offline():
    head = lambda t: (0.1 * t, 0.2 + 0 * t)  # noqa: E731
    h = SimulatedHead(head, rate_hz=100, duration_s=1.0, gaps=[(0.1, 0.15)], stalls=[(0.5, 0.6)],
                      offline=[(0.8, 0.9)], sigma_rad=0.0)
    out = []
    while np.isfinite(h.next_arrival_s()):
        arr = h.next_arrival_s()
        out.append((arr, h.read()))
    seqs = [r.seq for _, r in out]
    assert 10 not in seqs and 14 not in seqs and 15 in seqs
    stalled = [arr for arr, r in out if 0.5 <= r.timestamp_s < 0.6]
    assert len(stalled) == 10 and min(stalled) >= 0.6
    assert not [r for _, r in out if 0.8 <= r.timestamp_s < 0.9]
    assert sum(1 for _, _, s in h.log if s == "delivered") == len(out)
    assert out[3][1].a_rad == pytest.approx(0.003)
