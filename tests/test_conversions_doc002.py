"""Document 002 <-> theograph conversions: theograph's model reproduces the document's eq (5) (rigid reading)
exactly, in both raster readings, with the collimation in the mount or in the telescope."""

import math

import numpy as np
import pytest

from theograph.documents.doc002.baseline import (
    Doc002Camera,
    Doc002Params,
    project_doc002,
    rigid_invariants,
)
from theograph.documents.doc002.conversions import (
    M_TELESCOPE_T1,
    R_ENU_DOC002,
    doc002_angles_from_telescope_camera,
    doc002_camera_to_parameters,
    doc002_covariance_from_parameters,
    doc002_from_parameters,
    doc002_jacobian,
    doc002_pixels_to_opencv,
    doc002_points_from_world,
    doc002_points_to_world,
    doc002_telescope_from_camera,
    doc002_to_parameters,
)
from theograph.errors import InputError
from theograph.model import project, sight, world_from_telescope
from theograph.rotations import direction_from_angles, is_rotation, rot_y, rot_z

CAM = Doc002Camera(10000.0, 9990.0, 1003.0, 996.0, 2000, 2000)
MIRROR = np.diag([1.0, 1.0, -1.0])   # east -> west in W


def _random_case(rng, n=24):
    p = Doc002Params(*rng.uniform(-0.035, 0.035, 4), rng.uniform(-0.02, 0.02), *rng.uniform(-0.5, 0.5, 3))
    station_w = rng.normal(size=3) * 50.0
    az = rng.uniform(0.0, 2.0 * np.pi, n)
    el = rng.uniform(-0.1, 0.4, n)
    dist = rng.uniform(9.0, 300.0, n)
    X = station_w + dist[:, None] * np.stack([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)], -1)
    a = az + rng.normal(size=n) * 0.01
    e = el + rng.normal(size=n) * 0.01
    right = rng.random(n) < 0.5
    a = np.where(right, a + np.pi, a)
    e = np.where(right, np.pi - e, e)
    return p, station_w, a, e, X


def _ours(station, a, e, X):
    n = len(a)
    cam = doc002_camera_to_parameters(CAM)
    return project(np.tile(station.values[:15], (n, 1)), np.tile(station.values[15:], (n, 1)), np.tile(cam.values, (n, 1)), a, e,
                   doc002_points_to_world(X), jacobians=False).uv


@pytest.mark.parametrize("collimation", ["mount", "telescope"])
@pytest.mark.parametrize("seed", range(4))
def test_model_project_reproduces_project_doc002_rigid_with_the_mirror(seed, collimation):
    rng = np.random.default_rng(seed)
    p, station_w, a, e, X = _random_case(rng)
    st = doc002_to_parameters(p, station_w=station_w, collimation=collimation)
    uv_doc = project_doc002(p, a, e, X, camera=CAM, station=station_w, model="rigid")
    uv_cv = _ours(st, a, e, X)
    np.testing.assert_allclose(doc002_pixels_to_opencv(uv_cv, CAM), uv_doc, atol=1e-8)
    # the mirror is real: without it u is off by hundreds of pixels
    assert np.max(np.abs(uv_cv[:, 0] - uv_doc[:, 0])) > 50.0


def test_unmirrored_reading_is_the_mirror_image_site():
    # raster='unmirrored': OpenCV pixels of the real site = the document's eq (5) on the site mirrored
    # east -> west with the azimuth readings negated (derivation in theograph/methods/conversions.py).
    rng = np.random.default_rng(7)
    p, station_w, a, e, X = _random_case(rng)
    st = doc002_to_parameters(p, station_w=station_w, raster="unmirrored")
    uv_cv = _ours(st, a, e, X)
    uv_doc = project_doc002(p, -a, e, X @ MIRROR, camera=CAM, station=MIRROR @ station_w, model="rigid")
    np.testing.assert_allclose(uv_cv, uv_doc, atol=1e-8)
    # and g, c_x, roll, t_z change sign relative to the mirrored reading
    m = doc002_to_parameters(p, station_w=station_w)
    assert st["orientation"] == pytest.approx(-m["orientation"])
    assert st["ecc_x"] == pytest.approx(-m["ecc_x"])
    assert st["index_error"] == pytest.approx(m["index_error"])


@pytest.mark.parametrize("raster", ["mirrored", "unmirrored"])
@pytest.mark.parametrize("collimation", ["mount", "telescope"])
def test_round_trip(raster, collimation):
    rng = np.random.default_rng(11)
    for _ in range(20):
        p, station_w, *_ = _random_case(rng, 1)
        st = doc002_to_parameters(p, station_w=station_w, raster=raster, collimation=collimation)
        back, sw = doc002_from_parameters(st, raster=raster)
        np.testing.assert_allclose(back.as_vector(), p.as_vector(), atol=1e-14)
        np.testing.assert_allclose(sw, station_w, atol=1e-12)


def test_named_parameters_to_first_order():
    # orientation = g, index_error = h, mount ~ (c_y, c_x, roll), eccentricity = (t_z, -t_y, t_x): exact for
    # the first two and the eccentricity, first order for the mount.
    p = Doc002Params(g=0.01, h=-0.004, c_x=2e-3, c_y=-1e-3, roll=5e-4, t_x=0.3, t_y=0.02, t_z=0.14)
    st = doc002_to_parameters(p)
    assert (st["orientation"], st["index_error"]) == (0.01, -0.004)
    assert (st["ecc_x"], st["ecc_y"], st["ecc_z"]) == pytest.approx((0.14, -0.02, 0.3), abs=1e-15)
    np.testing.assert_allclose([st["mount_pitch"], st["mount_yaw"], st["mount_roll"]], [-1e-3, 2e-3, 5e-4],
                               atol=3e-6)
    assert set(st.estimated_names()) == {"orientation", "index_error", "mount_pitch", "mount_yaw",
                                         "mount_roll", "ecc_x", "ecc_y", "ecc_z"}


def test_frames_are_proper_rotations_and_the_sight_axis_is_the_line_of_sight():
    assert is_rotation(R_ENU_DOC002) and is_rotation(M_TELESCOPE_T1)
    X = np.array([[3.0, 4.0, 5.0]])
    np.testing.assert_allclose(doc002_points_from_world(doc002_points_to_world(X)), X)
    np.testing.assert_allclose(doc002_points_to_world(X), [[5.0, 3.0, 4.0]])   # (east, north, up)
    # The document's sight axis at readings (a, e) points at azimuth a + g, elevation e + h: theograph's
    # telescope (no collimation) sees a target there on its crosshair, in both faces.
    p = Doc002Params(g=0.02, h=-0.01, c_x=0.03, c_y=0.02, roll=0.01, t_x=0.2, t_y=0.3, t_z=-0.4)
    st = doc002_to_parameters(p, station_w=(1.0, 2.0, 3.0))
    for a, e in ((0.7, 0.05), (0.7 + math.pi, math.pi - 0.05)):
        az, el = (a + p.g, e + p.h) if e < math.pi / 2 else (a + p.g - math.pi, math.pi - (e + p.h))
        target = doc002_points_to_world(np.array([1.0, 2.0, 3.0])) + 100.0 * direction_from_angles(az, el)
        s = sight(st.values[None, :15], np.array([a]), np.array([e]), target[None], jacobians=False)
        np.testing.assert_allclose(s.offset, 0.0, atol=1e-12)
    # the telescope-collimation reading moves c_x into the line of sight: R_wt(c) = R_wt(0) rot_y(c)
    tel = doc002_to_parameters(p, collimation="telescope")
    assert tel["collimation"] == pytest.approx(p.c_x)
    zero = tel.copy()
    zero["collimation"] = 0.0
    R1 = world_from_telescope(tel.values[None, :15], [0.3], [0.2])[0]
    R0 = world_from_telescope(zero.values[None, :15], [0.3], [0.2])[0]
    np.testing.assert_allclose(R1, R0 @ rot_y(p.c_x), atol=1e-15)


def test_mount_rotation_and_its_inverse():
    R = doc002_telescope_from_camera(0.02, -0.01, 0.3)
    assert is_rotation(R)
    assert doc002_angles_from_telescope_camera(R) == pytest.approx((0.02, -0.01, 0.3), abs=1e-15)
    # optical axis in the telescope frame: c_x > 0 to the right (+x), c_y > 0 up (-y)
    axis = doc002_telescope_from_camera(0.02, 0.01, 0.0)[:, 2]
    np.testing.assert_allclose(axis, [math.sin(0.02), -math.sin(0.01) * math.cos(0.02),
                                      math.cos(0.01) * math.cos(0.02)], atol=1e-15)


def test_h_plus_c_y_null_direction_is_index_error_and_mount_pitch():
    # (h + d, c_y - d, rot_z(-d) t) gives the same document images; theograph sees the same shift as a
    # change of index_error by +d and a pitch of the mount by -d (plus the eccentricity turned about x).
    rng = np.random.default_rng(3)
    p, station_w, a, e, X = _random_case(rng)
    d = 0.01
    t = np.array([p.t_x, p.t_y, p.t_z])
    q = Doc002Params(p.g, p.h + d, p.c_x, p.c_y - d, p.roll, *(rot_z(-d) @ t))
    s1, s2 = doc002_to_parameters(p, station_w=station_w), doc002_to_parameters(q, station_w=station_w)
    np.testing.assert_allclose(_ours(s1, a, e, X), _ours(s2, a, e, X), atol=1e-8)
    assert s2["index_error"] - s1["index_error"] == pytest.approx(d)
    assert s2["mount_pitch"] - s1["mount_pitch"] == pytest.approx(-d, rel=0.05)
    inv1, inv2 = rigid_invariants(p), rigid_invariants(q)
    assert inv1["h_plus_c_y"] == pytest.approx(inv2["h_plus_c_y"])


def test_jacobian_and_covariance():
    p = Doc002Params(g=0.01, h=0.002, c_x=0.004, c_y=0.001, roll=0.0, t_x=0.0, t_y=0.014, t_z=0.144)
    st = doc002_to_parameters(p)
    labels = ["orientation", "index_error", "mount_pitch", "mount_yaw", "mount_roll", "ecc_x", "ecc_y", "ecc_z"]
    J = doc002_jacobian(st, labels)
    # near-identity structure: g <- orientation, h <- index_error, c_y <- mount_pitch, c_x <- mount_yaw,
    # t_z <- ecc_x, t_y <- -ecc_y, t_x <- ecc_z
    expect = {(0, 0): 1, (1, 1): 1, (3, 2): 1, (2, 3): 1, (4, 4): 1, (7, 5): 1, (6, 6): -1, (5, 7): 1}
    for (i, j), v in expect.items():
        assert J[i, j] == pytest.approx(v, abs=0.01)
    cov = np.diag(np.arange(1.0, 9.0)) * 1e-8
    C = doc002_covariance_from_parameters(st, labels, cov)
    np.testing.assert_allclose(C, J @ cov @ J.T)
    assert np.allclose(C, C.T)


def test_errors_quote_the_input():
    p = Doc002Params()
    with pytest.raises(InputError, match="raster"):
        doc002_to_parameters(p, raster="flipped")
    st = doc002_to_parameters(p)
    st["tilt_x"] = 1e-4
    with pytest.raises(InputError, match="tilt_x"):
        doc002_from_parameters(st)
    assert doc002_from_parameters(st, approximate=True)[0].g == 0.0
    with pytest.raises(InputError, match=r"\(N, 2\)"):
        doc002_pixels_to_opencv([1.0, 2.0], CAM)
