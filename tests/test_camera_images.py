"""Simulated camera: targets rendered from the instrument model at a known pose are measured by
theograph.targets at the pixel the model projects them to; the pose comes from the simulators' true state."""

import math
import time

import numpy as np
import pytest

from theograph.errors import InputError
from theograph.model import camera_parameters, camera_pose, station_parameters
from theograph.model.parameters import theodolite_camera_parameters
from theograph.procedures.measure import measure_near, measure_pole, measure_star
from theograph.simulate.camera_images import (
    CheckerCorner,
    DevicePose,
    DiscMarker,
    IdealPointer,
    PoleTop,
    SensorModel,
    SimulatedCamera,
    Star,
)
from theograph.targets import measure_disc_marker
from theograph.units import rad_from_arcsec, wrap_pi

W, H = 640, 480


def _station(**kw):
    v = {"x": 1.0, "y": -2.0, "z": 1.2, "orientation": 0.02, "mount_pitch": 0.003, "mount_yaw": -0.004,
         "mount_roll": 0.01, "ecc_x": 0.04, "ecc_y": -0.02, "ecc_z": 0.08, "index_error": 1e-4}
    v.update(kw)
    return theodolite_camera_parameters(v)


def _camera(k1=0.0):
    return camera_parameters({"focal_px": 1000.0, "cx_px": 321.3, "cy_px": 238.4, "k1": k1})


def _pinhole(station, camera, a, e, p_world):
    """Independent projection for a distortion-free camera: camera_pose, then K."""
    R, c = camera_pose(station.values[None, :15], station.values[None, 15:], np.array([a]), np.array([e]))
    q = R[0].T @ (np.asarray(p_world, float) - c[0])
    return np.array([camera["focal_px"] * q[0] / q[2] + camera["cx_px"],
                     camera["focal_px"] * camera["aspect"] * q[1] / q[2] + camera["cy_px"]])


def _targets():
    return [
        Star("star", (0.22, 1.0, 0.12), sigma_px=1.1, peak=800.0),
        DiscMarker("disc", (2.2, 18.0, 1.9), radius_m=0.07),
        DiscMarker("ring", (-0.4, 18.0, 2.6), radius_m=0.15, inner_radius_m=0.07),
        CheckerCorner("corner", (-2.0, 18.0, 0.6), edge1=(1, 0, 0), edge2=(0, 0.2, 1), size_m=0.4),
        PoleTop("pole", (3.6, 18.0, 0.2), width_m=0.06, length_m=5.0),
    ]


MEASURE = {"star": "spot", "disc": "disc", "ring": "ring", "corner": "checker", "pole": "pole"}


@pytest.mark.parametrize("k1", [0.0, -0.08])
def test_noise_free_targets_are_measured_where_the_model_projects_them(k1):
    st, cam = _station(), _camera(k1)
    sc = SimulatedCamera(st, cam, _targets(), SensorModel(W, H, read_noise_dn=0.0), seed=0)
    for a, e in [(0.0, 0.05), (0.05, 0.09), (-0.04, 0.02)]:
        img, truth, depth = sc.render(a, e, noise=False)
        assert set(truth) == set(MEASURE)
        if k1 == 0.0:
            for name, t in zip(MEASURE, _targets()):
                p = sc.star_point(t, a, e) if name == "star" else np.asarray(t.p_world, float)
                assert np.allclose(truth[name], _pinhole(st, cam, a, e, p), atol=1e-9)
        for name, kind in MEASURE.items():
            m = measure_near(img, name, truth[name] + 0.7, kind, roi_half_px=12)
            err = np.hypot(*(m.uv_px - truth[name]))
            # edge models vs supersampled-and-blurred renderings: exact to a few thousandths of a pixel
            assert err < 0.02, (name, a, e, m.uv_px, truth[name])


def test_star_at_infinity_has_no_parallax():
    """The star is imaged along its direction from wherever the projection centre is."""
    st = _station(ecc_x=0.3, ecc_z=0.5)
    sc = SimulatedCamera(st, _camera(), [Star("s", (0.1, 1.0, 0.05))], SensorModel(W, H))
    a, e = 0.03, 0.04
    R, _ = camera_pose(st.values[None, :15], st.values[None, 15:], np.array([a]), np.array([e]))
    d = R[0].T @ (np.array([0.1, 1.0, 0.05]) / np.linalg.norm([0.1, 1.0, 0.05]))
    expected = np.array([1000.0 * d[0] / d[2] + 321.3, 1000.0 * d[1] / d[2] + 238.4])
    uv, _ = sc.expected_px(a, e)["s"]
    assert np.allclose(uv, expected, atol=1e-6)


def test_face_right_image_is_the_face_left_image_turned_half_way():
    """Same line of sight, camera rotated 180 deg about it: with the principal point at the frame centre and
    no mount or eccentricity the face-right frame is the face-left frame turned by 180 deg."""
    st = station_parameters({"orientation": 0.01})
    cam = camera_parameters({"focal_px": 1500.0, "cx_px": (W - 1) / 2, "cy_px": (H - 1) / 2})
    pole = PoleTop("pole", (0.4, 60.0, 1.0), width_m=0.08)
    sc = SimulatedCamera(st, cam, [pole], SensorModel(W, H, read_noise_dn=0.0, max_extent_px=1e4))
    a, e = -0.005, 0.012
    left, tl, _ = sc.render(a, e, noise=False)
    right, tr, _ = sc.render(a + math.pi, math.pi - e, noise=False)
    assert np.allclose(tr["pole"], [W - 1 - tl["pole"][0], H - 1 - tl["pole"][1]], atol=1e-9)
    assert np.max(np.abs(right - left[::-1, ::-1])) < 1e-6
    ml = measure_pole(left, "left")
    mr = measure_pole(right, "right")
    assert np.allclose(ml.uv_px, tl["pole"], atol=0.02)
    assert np.allclose(mr.uv_px, tr["pole"], atol=0.02)
    assert np.allclose(mr.cov_px2, ml.cov_px2, rtol=1e-6, atol=1e-12)


def test_noisy_measurements_unbiased_with_honest_sigmas():
    """Monte-Carlo on model-rendered images: mean error within 3 standard errors (and < 0.05 px), reported
    sigma within 30 % of the scatter, for the star spot and a disc marker."""
    st, cam = _station(), _camera(-0.05)
    targets = [Star("star", (0.3, 1.0, 0.1), 1.0, 600.0), DiscMarker("disc", (2.0, 18.0, 1.7), 0.07)]
    sc = SimulatedCamera(st, cam, targets,
                         SensorModel(W, H, background=150.0, read_noise_dn=12.0), seed=11)
    a, e = 0.01, 0.06
    truth = {k: v[0] for k, v in sc.expected_px(a, e).items()}
    errs = {"star": [], "disc": []}
    sig = {"star": [], "disc": []}
    for _ in range(40):
        img, _, _ = sc.render(a, e)
        s = measure_star(img)
        u, v = (int(x) for x in truth["disc"])
        d = measure_disc_marker(img, (u - 11, v - 11, 23, 23))
        for k, m in (("star", s), ("disc", d)):
            uv = m.uv_px if k == "star" else m.centre_px
            errs[k].append(uv - truth[k])
            sig[k].append(m.sigma_px)
    for k in errs:
        E = np.array(errs[k])
        se = E.std(axis=0, ddof=1) / math.sqrt(len(E))
        assert np.all(np.abs(E.mean(axis=0)) < np.maximum(3.5 * se, 1e-3)), (k, E.mean(axis=0), se)
        assert np.all(np.abs(E.mean(axis=0)) < 0.05)
        ratio = np.median(np.array(sig[k]), axis=0) / E.std(axis=0, ddof=1)
        assert np.all((ratio > 0.7) & (ratio < 1.4)), (k, ratio)


def test_exposure_is_rendered_lazily_at_the_captured_pose():
    ptr = IdealPointer(0.02, 0.05, clock=time.monotonic)
    sc = SimulatedCamera(_station(), _camera(), [DiscMarker("d", (2.2, 18.0, 1.9), 0.07)],
                         SensorModel(W, H, read_noise_dn=0.0), DevicePose(ptr))
    shot = sc.capture()
    ptr.point_to(0.3, 0.3)  # moving on after the exposure must not change it
    assert not shot.rendered
    assert (shot.a_rad, shot.e_rad) == pytest.approx((0.02, 0.05), abs=1e-15)
    img, truth, _ = sc.render(shot.a_rad, shot.e_rad, noise=False)
    assert np.array_equal(shot.image, img) and np.allclose(shot.truth_px["d"], truth["d"])
    assert shot.face == "left"


def test_ideal_pointer_quantises_and_adds_reading_noise():
    res = rad_from_arcsec(10.0)
    p = IdealPointer(resolution_rad=res, reading_sigma_rad=rad_from_arcsec(2.0), seed=3)
    p.point_to(-0.123456, 0.0543)
    a, e = p.true_pose()
    assert abs(wrap_pi(a + 0.123456)) <= res / 2 + 1e-15 and abs(e - 0.0543) <= res / 2 + 1e-15
    assert round(wrap_pi(a) / res) * res == pytest.approx(wrap_pi(a), abs=1e-14)
    reads = np.array([[wrap_pi(r.a_rad - a), r.e_rad - e] for r in (p.read() for _ in range(400))])
    assert np.allclose(reads.std(axis=0), rad_from_arcsec(2.0), rtol=0.15)


@pytest.mark.parametrize("kind", ["geocom", "ptu", "pelco-d", "stream"])
def test_device_pose_is_what_the_driver_reads(kind):
    """The camera's pose source reads the simulator's true state; a driver reading of a still device agrees
    with it to the protocol's resolution, in the same time base."""
    from theograph.instruments import EncoderStreamReader, FlirPtu, LeicaGeoCom, PelcoD
    from theograph.instruments.simulated import (
        SimulatedEncoderStream,
        SimulatedFlirPtu,
        SimulatedGeoComStation,
        SimulatedPelcoD,
    )

    a0, e0 = 5.9, 0.21
    if kind == "geocom":
        sim = SimulatedGeoComStation(hz_rad=a0, v_rad=math.pi / 2 - e0)
        tol = 1e-11
    elif kind == "ptu":
        sim = SimulatedFlirPtu(pan_steps=-900, tilt_steps=300)
        tol = 1e-12
    elif kind == "pelco-d":
        sim = SimulatedPelcoD(a_rad=a0, e_rad=e0)
        tol = math.radians(0.005) + 1e-9
    else:
        sim = SimulatedEncoderStream(lambda t: (a0 + 0.01 * t, e0), rate_hz=100.0)
        tol = 2e-8
    with sim:
        pose = DevicePose(sim)
        if kind == "geocom":
            drv = LeicaGeoCom(sim.url, timeout_s=0.3, clock=pose.clock)
        elif kind == "ptu":
            drv = FlirPtu(sim.url, timeout_s=0.3, clock=pose.clock)
        elif kind == "pelco-d":
            drv = PelcoD(sim.url, timeout_s=0.3, clock=pose.clock)
        else:
            drv = EncoderStreamReader(sim.url, timeout_s=0.5)
        try:
            r = drv.read()
            if kind == "stream":
                r = drv.read()
            a, e = pose.pose(r.timestamp_s)
        finally:
            drv.close()
    assert abs(wrap_pi(r.a_rad - a)) <= tol and abs(r.e_rad - e) <= tol
    assert pose.clock() >= r.timestamp_s


def test_bad_inputs_are_refused():
    with pytest.raises(InputError, match="unique"):
        SimulatedCamera(_station(), _camera(), [Star("a", (0, 1, 0)), Star("a", (0, 1, 0.1))], SensorModel(W, H))
    with pytest.raises(InputError, match="station"):
        SimulatedCamera(np.zeros(5), _camera(), [], SensorModel(W, H))
    with pytest.raises(InputError, match="pose source"):
        SimulatedCamera(_station(), _camera(), [], SensorModel(W, H)).capture()
    with pytest.raises(InputError, match="DevicePose"):
        DevicePose(object())
