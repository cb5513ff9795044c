"""Frames to rays: the detectors (spot, marker, ArUco with IDs, a user's hook), the line of sight's Jacobians
against central differences of the model, and the encoder angles interpolated to the exposure."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from theograph.errors import InputError
from theograph.instruments.base import AngleReading
from theograph.intersection import IntersectionStation, ideal_camera, line_of_sight
from theograph.model import project
from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
from theograph.targets import add_noise, render_disc, render_gaussian_spot
from theograph.tracking.detection import as_detections, detect_marker, detect_spot, make_detector, pick
from theograph.tracking.motion import MotionModel
from theograph.tracking.tracker import FrameRecord, Tracker, TrackSettings, TrackStation


def test_spot_detector_finds_the_spot_with_an_honest_covariance():
    rng = np.random.default_rng(0)
    errs, covs = [], []
    for _ in range(200):
        c = np.array([60.0, 40.0]) + rng.uniform(-10, 10, 2)
        img = add_noise(render_gaussian_spot((96, 128), c, 1.2, peak=120.0, background=20.0), rng, read_noise=3.0)
        d = detect_spot(img)[0]
        errs.append(d.uv_px - c)
        covs.append(d.cov_px2)
    errs = np.array(errs)
    ratio = np.mean(np.sum(errs ** 2, axis=1)) / np.mean(np.trace(covs, axis1=1, axis2=2))
    assert 0.6 < ratio < 1.6
    fit = detect_spot(img, method="fit")[0]
    assert np.allclose(fit.uv_px, c, atol=0.1)
    assert detect_spot(add_noise(np.full((96, 128), 20.0), rng, read_noise=3.0)) == []


def test_marker_detector():
    img = render_disc((96, 128), (70.3, 45.6), 6.0, ink=30.0, paper=200.0)
    d = detect_marker(img)[0]
    assert np.allclose(d.uv_px, (70.3, 45.6), atol=0.05)


def test_aruco_markers_with_their_ids():
    dic = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    img = np.full((240, 320), 255, np.uint8)
    centres = {}
    for mid, (u, v) in ((7, (60, 60)), (23, (200, 120))):
        m = cv2.aruco.generateImageMarker(dic, mid, 60)
        img[v:v + 60, u:u + 60] = m
        centres[str(mid)] = np.array([u + 29.5, v + 29.5])
    found = make_detector("aruco", dictionary="DICT_4X4_50")(img)
    assert sorted(d.target for d in found) == ["23", "7"]
    for d in found:
        assert np.allclose(d.uv_px, centres[d.target], atol=0.6)
    assert pick(found, "23").target == "23" and pick(found, "99") is None
    with pytest.raises(InputError, match="unknown ArUco dictionary"):
        make_detector("aruco", dictionary="DICT_NOPE")


def test_user_detector_hook():
    got = as_detections([("T", (1.0, 2.0), np.eye(2) * 0.01)])
    assert got[0].target == "T" and got[0].method == "user"
    with pytest.raises(InputError, match="must return Detection objects"):
        as_detections([(1.0, 2.0)])
    with pytest.raises(InputError, match="positive-definite"):
        as_detections([("T", (1.0, 2.0), np.zeros((2, 2)))])
    with pytest.raises(InputError, match="unknown detector"):
        make_detector("laser")


def _station():
    ps = theodolite_camera_parameters({"x": 10.0, "y": -5.0, "z": 1.5, "orientation": 0.4, "tilt_x": 2e-4,
                                       "collimation": 1e-4, "index_error": -2e-4, "mount_pitch": 3e-3,
                                       "mount_yaw": -2e-3, "ecc_x": 0.05, "ecc_z": 0.1})
    st, mt = split_theodolite_camera(ps)
    cam = ideal_camera(3000.0, 320.0, 240.0)
    cam[5] = -0.03  # k1
    return IntersectionStation("S1", st.values, cam, "brown", "cam1", mt.values)


def test_line_of_sight_jacobians_against_central_differences():
    st = _station()
    p_true = np.array([[400.0, 900.0, 150.0]])
    a, e = np.array([0.05 - 0.4 + np.arctan2(400 - 10, 900 + 5)]), np.array([0.16])
    uv = project(st.station[None], st.mount[None], st.camera[None], a, e, p_true, jacobians=False).uv
    p0 = p_true + [[0.3, -0.2, 0.5]]  # away from the point the ray passes through

    def resid(p, a_, e_):
        return project(st.station[None], st.mount[None], st.camera[None], a_, e_, p, jacobians=False).uv - uv

    o, d, r, Jp, Jr = line_of_sight(st, a, e, uv, p0)
    assert np.allclose(r[0], resid(p0, a, e)[0], atol=1e-9)
    h = 1e-3
    num_p = np.stack([(resid(p0 + h * np.eye(3)[k], a, e) - resid(p0 - h * np.eye(3)[k], a, e))[0] / (2 * h)
                      for k in range(3)], axis=1)
    assert np.allclose(Jp[0], num_p, rtol=1e-5, atol=1e-8)
    hr = 1e-7
    num_r = np.stack([(resid(p0, a + hr, e) - resid(p0, a - hr, e))[0] / (2 * hr),
                      (resid(p0, a, e + hr) - resid(p0, a, e - hr))[0] / (2 * hr)], axis=1)
    assert np.allclose(Jr[0], num_r, rtol=1e-4)
    # the ray passes through the true point (to the distortion inversion's accuracy)
    off = np.cross(p_true[0] - o[0], d[0])
    assert np.linalg.norm(off) < 0.05


def test_encoder_angles_interpolated_to_the_exposure_with_added_uncertainty():
    st = _station()
    tr = Tracker([TrackStation("S1", st, 5e-6)], make_detector("spot"),
                 TrackSettings(MotionModel("cv", 1.0), calibration="neglect"))
    for k in range(20):
        t = 0.01 * k
        tr.add_reading("S1", AngleReading(t, 0.1 + 0.5 * t + 2 * t * t, 0.2 - 0.1 * t, seq=k))
    rec = FrameRecord("S1", 0, 0.1033, 1e-4, 0.11, None, "detected")
    a, e, sa, se = tr._observation("S1", rec)
    t = 0.1033
    # linear interpolation misses the curvature by 2 (t - t_k)(t_k+1 - t) = 4.4e-5 rad: its sigma says so
    err = a - (0.1 + 0.5 * t + 2 * t * t)
    assert 3e-5 < abs(err) < 3 * sa
    assert e == pytest.approx(0.2 - 0.1 * t, abs=1e-9)
    assert sa > 5e-6 and sa > se  # curvature and the 1e-4 s time uncertainty add to the encoder noise
    rec_late = FrameRecord("S1", 1, 0.25, 0.0, 0.26, None, "detected")
    assert tr._observation("S1", rec_late) == "no encoder reading after the exposure"
    with pytest.raises(InputError, match="unknown station 'S9'"):
        tr.add_reading("S9", AngleReading(1.0, 0.0, 0.0))
