"""The instrument model: geometry, conventions, and every Jacobian against central differences."""

import numpy as np
import pytest
from theograph.factors.check import batched_central_differences

from theograph.errors import GeometryError, InputError
from theograph.model import (
    camera_parameters,
    camera_pose,
    mount_parameters,
    project,
    sight,
    station_parameters,
    world_from_telescope,
)
from theograph.model import distortion as distortion_models
from theograph.model.parameters import (
    CAMERA_NAMES,
    MOUNT_INDEX,
    MOUNT_NAMES,
    N_MOUNT,
    N_STATION,
    STATION_INDEX,
    STATION_NAMES,
    camera_index,
    camera_size,
)
from theograph.rotations import angles_from_direction, cos_sin, direction_from_angles, rot_x, rot_y, rot_z, rotate_right

COEFFICIENTS = {"pinhole": [], "brown": [0.05, 0.01, 1e-3, 1e-3, 0.005], "image_radial": [0.05],
                "rational": [0.05, 0.01, 1e-3, 1e-3, 0.005, 0.02, -0.005, 0.001], "fisheye": [0.02, -0.01, 3e-3, -1e-3]}


def random_instrument(rng, n, face_right=False, high=False, distortion="brown"):
    st = np.zeros((n, N_STATION))
    st[:, :3] = rng.normal(0, 5, (n, 3))
    st[:, STATION_INDEX["orientation"]] = rng.uniform(-np.pi, np.pi, n)
    for name in ("tilt_x", "tilt_y", "index_error", "trunnion_tilt", "collimation", "ecc_a_cos", "ecc_a_sin",
                 "ecc_e_cos", "ecc_e_sin"):
        st[:, STATION_INDEX[name]] = rng.normal(0, 1e-3, n)
    for name in ("scale_a", "scale_e"):
        st[:, STATION_INDEX[name]] = rng.normal(0, 1e-2, n)
    mt = np.zeros((n, N_MOUNT))
    for name in ("mount_pitch", "mount_yaw", "mount_roll"):
        mt[:, MOUNT_INDEX[name]] = rng.normal(0, 0.05, n)
    for name in ("ecc_x", "ecc_y", "ecc_z"):
        mt[:, MOUNT_INDEX[name]] = rng.normal(0, 0.2, n)
    coef = np.array(COEFFICIENTS[distortion])
    cam = np.zeros((n, camera_size(distortion)))
    cam[:, 0] = rng.uniform(800, 3000, n)
    cam[:, 1] = rng.uniform(0.98, 1.02, n)
    cam[:, 2:4] = rng.uniform(300, 700, (n, 2))
    cam[:, 4:] = rng.normal(0, 1.0, (n, coef.size)) * coef
    a = rng.uniform(-2 * np.pi, 4 * np.pi, n)  # large azimuths, several turns
    e = rng.uniform(-0.5, 1.2, n) if not high else rng.choice([-1, 1], n) * rng.uniform(1.45, 1.5707, n)
    if face_right:
        a, e = a + np.pi, np.pi - e
    # a point 20-80 m along the (approximate) line of sight, a little off-axis
    d = direction_from_angles(a + st[:, STATION_INDEX["orientation"]], e if not face_right else np.pi - e)
    if face_right:
        d = direction_from_angles(a - np.pi + st[:, STATION_INDEX["orientation"]], np.pi - e)
    p = st[:, :3] + d * rng.uniform(20, 80, (n, 1)) + rng.normal(0, 0.5, (n, 3))
    return st, mt, cam, a, e, p


@pytest.mark.parametrize("distortion", list(COEFFICIENTS))
@pytest.mark.parametrize("case", ["face_left", "face_right", "near_zenith"])
def test_projection_jacobians_match_central_differences(distortion, case):
    rng = np.random.default_rng(7)
    st, mt, cam, a, e, p = random_instrument(rng, 40, face_right=case == "face_right", high=case == "near_zenith",
                                             distortion=distortion)
    pr = project(st, mt, cam, a, e, p, distortion)
    assert np.abs(pr.d_station).max() > 0
    f = lambda S: project(S, mt, cam, a, e, p, distortion, jacobians=False).uv
    np.testing.assert_allclose(pr.d_station, batched_central_differences(f, st, 1e-6), rtol=1e-5, atol=1e-4)
    f = lambda M: project(st, M, cam, a, e, p, distortion, jacobians=False).uv
    np.testing.assert_allclose(pr.d_mount, batched_central_differences(f, mt, 1e-6), rtol=1e-5, atol=1e-4)
    f = lambda C: project(st, mt, C, a, e, p, distortion, jacobians=False).uv
    np.testing.assert_allclose(pr.d_camera, batched_central_differences(f, cam, 1e-6), rtol=1e-5, atol=1e-4)
    f = lambda P: project(st, mt, cam, a, e, P, distortion, jacobians=False).uv
    np.testing.assert_allclose(pr.d_point, batched_central_differences(f, p, 1e-6), rtol=1e-5, atol=1e-4)
    ae = np.stack([a, e], -1)
    f = lambda R: project(st, mt, cam, R[:, 0], R[:, 1], p, distortion, jacobians=False).uv
    np.testing.assert_allclose(pr.d_read, batched_central_differences(f, ae, 1e-7), rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("distortion", ["brown", "image_radial", "fisheye"])
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_selected_jacobian_columns_equal_the_full_ones_and_the_rest_are_zero(seed, distortion):
    """Families ask only for the columns the adjustment estimates; those must equal the full Jacobian."""
    rng = np.random.default_rng(seed)
    st, mt, cam, a, e, p = random_instrument(rng, 30, face_right=seed % 2 == 0, distortion=distortion)
    full = project(st, mt, cam, a, e, p, distortion)
    k = camera_size(distortion)
    scols = rng.random(N_STATION) < 0.4
    mcols = rng.random(N_MOUNT) < 0.5
    ccols = rng.random(k) < 0.5
    if seed == 3:  # a fixed camera
        ccols[:] = False
    if seed == 5:  # focal length and principal point, distortion fixed
        ix = camera_index(distortion)
        ccols = np.isin(np.arange(k), [ix[n] for n in ("focal_px", "cx_px", "cy_px")])
    part = project(st, mt, cam, a, e, p, distortion, station_columns=scols, mount_columns=mcols,
                   camera_columns=ccols, reading_jacobian=seed == 4)
    np.testing.assert_array_equal(part.uv, full.uv)
    for got, want, cols in ((part.d_station, full.d_station, scols), (part.d_mount, full.d_mount, mcols),
                            (part.d_camera, full.d_camera, ccols)):
        np.testing.assert_allclose(got[:, :, cols], want[:, :, cols], rtol=1e-13, atol=1e-9)
        assert not got[:, :, ~cols].any()
    np.testing.assert_allclose(part.d_point, full.d_point, rtol=1e-13, atol=1e-9)
    if seed == 4:
        np.testing.assert_allclose(part.d_read, full.d_read, rtol=1e-13, atol=1e-9)
    else:
        assert part.d_read is None


@pytest.mark.parametrize("case", ["face_left", "face_right", "near_zenith"])
def test_sighting_jacobians_match_central_differences(case):
    rng = np.random.default_rng(11)
    st, _, _, a, e, p = random_instrument(rng, 30, face_right=case == "face_right", high=case == "near_zenith")
    s = sight(st, a, e, p)
    f = lambda S: sight(S, a, e, p, jacobians=False).offset
    np.testing.assert_allclose(s.d_station, batched_central_differences(f, st, 1e-6), rtol=1e-5, atol=1e-8)
    f = lambda P: sight(st, a, e, P, jacobians=False).offset
    np.testing.assert_allclose(s.d_point, batched_central_differences(f, p, 1e-6), rtol=1e-5, atol=1e-8)
    ae = np.stack([a, e], -1)
    f = lambda R: sight(st, R[:, 0], R[:, 1], p, jacobians=False).offset
    np.testing.assert_allclose(s.d_read, batched_central_differences(f, ae, 1e-7), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("distortion", [d for d, m in distortion_models.MODELS.items() if m.opencv])
def test_every_opencv_model_equals_opencv(distortion):
    """The whole chain (station, readings, mount, intrinsics, distortion) equals cv2.projectPoints (or
    cv2.fisheye.projectPoints) with the camera pose the model gives, to 1e-9 px."""
    cv2 = pytest.importorskip("cv2")
    rng = np.random.default_rng(3)
    st, mt, cam, a, e, p = random_instrument(rng, 50, distortion=distortion)
    pr = project(st, mt, cam, a, e, p, distortion, jacobians=False)
    R_wc, p_wc = camera_pose(st, mt, a, e)
    for i in range(50):
        R_cw = R_wc[i].T
        rvec, _ = cv2.Rodrigues(R_cw)
        tvec = -R_cw @ p_wc[i]
        f, asp, cx, cy = cam[i, :4]
        K = np.array([[f, 0, cx], [0, f * asp, cy], [0, 0, 1.0]])
        if distortion == "fisheye":
            uv, _ = cv2.fisheye.projectPoints(p[i][None, None, :], rvec, tvec, K, cam[i, 4:])
        else:
            uv, _ = cv2.projectPoints(p[i][None, None, :], rvec, tvec, K, cam[i, 4:] if cam.shape[1] > 4 else None)
        np.testing.assert_allclose(pr.uv[i], uv.reshape(2), atol=1e-9, rtol=0)


def test_every_distortion_model_is_registered_with_its_coefficients():
    assert set(distortion_models.MODELS) == {"pinhole", "brown", "rational", "fisheye", "image_radial", "photogrammetric"}
    for name, model in distortion_models.MODELS.items():
        cam = camera_parameters({"focal_px": 1000.0}, name)
        assert cam.names[:4] == ("focal_px", "aspect", "cx_px", "cy_px")
        assert cam.names[4:] == model.coefficient_names
    with pytest.raises(InputError, match="unknown distortion model 'zeiss'"):
        camera_parameters({"focal_px": 1000.0}, "zeiss")
    with pytest.raises(InputError, match="unknown camera parameter 'k2' for the 'image_radial'"):
        camera_parameters({"k2": 0.1}, "image_radial")


def test_ideal_instrument_points_line_of_sight_along_readings():
    """Without errors the line of sight has world azimuth orientation + A and elevation E."""
    rng = np.random.default_rng(5)
    n = 20
    st = np.zeros((n, N_STATION))
    st[:, STATION_INDEX["orientation"]] = rng.uniform(0, 2 * np.pi, n)
    a = rng.uniform(0, 2 * np.pi, n)
    e = rng.uniform(-1.2, 1.2, n)
    R = world_from_telescope(st, a, e)
    az, el = angles_from_direction(R[:, :, 2])
    np.testing.assert_allclose(np.cos(az - a - st[:, STATION_INDEX["orientation"]]), 1.0, atol=1e-12)
    np.testing.assert_allclose(el, e, atol=1e-12)
    # telescope x is horizontal and to the right, y points down-ish (face left)
    np.testing.assert_allclose(R[:, 2, 0], 0.0, atol=1e-12)
    right = direction_from_angles(a + st[:, STATION_INDEX["orientation"]] + np.pi / 2, 0 * a)
    np.testing.assert_allclose(R[:, :, 0], right, atol=1e-12)
    assert np.all(R[:, 2, 1] <= 1e-12)


def test_face_right_sees_the_same_line_of_sight_upside_down():
    rng = np.random.default_rng(8)
    n = 10
    st = np.zeros((n, N_STATION))
    a = rng.uniform(0, 2 * np.pi, n)
    e = rng.uniform(-1, 1, n)
    R1 = world_from_telescope(st, a, e)
    R2 = world_from_telescope(st, a + np.pi, np.pi - e)
    np.testing.assert_allclose(R1[:, :, 2], R2[:, :, 2], atol=1e-12)
    np.testing.assert_allclose(R1[:, :, 0], -R2[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(R1[:, :, 1], -R2[:, :, 1], atol=1e-12)


def test_collimation_and_index_error_classic_two_face_signatures():
    """Face left minus face right reveals 2c/cos(E) in azimuth and 2i_v in elevation (classic surveying)."""
    c, idx = 1e-4, 2e-4
    st = station_parameters({"collimation": c, "index_error": idx}).values[None, :]
    target = np.array([[0.0, 100.0, 30.0]])  # north, elevated
    az, el = angles_from_direction(target[0])

    def solve(a0, e0):
        from scipy.optimize import fsolve

        return fsolve(lambda x: sight(st, [x[0]], [x[1]], target, jacobians=False).offset[0], [a0, e0],
                      xtol=1e-12)

    a1, e1 = solve(az, el)
    a2, e2 = solve(az + np.pi, np.pi - el)
    assert np.isclose(((a1 - (a2 - np.pi)) + np.pi) % (2 * np.pi) - np.pi, -2 * c / np.cos(el), atol=1e-9)
    # elevation readings: E1 + index = el and (pi - E2) - ... the mean of E1 and pi - E2 is el - index
    assert np.isclose((e1 + (np.pi - e2)) / 2.0, el, atol=1e-9)
    assert np.isclose((e1 - (np.pi - e2)) / 2.0, -idx, atol=1e-9)


def test_points_behind_the_camera_and_bad_shapes_are_refused():
    st = station_parameters().values[None, :]
    mt = mount_parameters().values[None, :]
    cam = camera_parameters({"focal_px": 1000.0}).values[None, :]
    with pytest.raises(GeometryError, match="behind the camera"):
        project(st, mt, cam, [0.0], [0.0], [[0.0, -10.0, 0.0]])
    with pytest.raises(InputError, match=r"shape \(N, 15\)"):
        project(st[:, :5], mt, cam, [0.0], [0.0], [[0.0, 10.0, 0.0]])
    with pytest.raises(InputError, match=r"mount parameters must have shape \(1, 6\)"):
        project(st, mt[:, :3], cam, [0.0], [0.0], [[0.0, 10.0, 0.0]])
    with pytest.raises(InputError, match=r"camera parameters must have shape \(1, 5\)"):
        project(st, mt, cam, [0.0], [0.0], [[0.0, 10.0, 0.0]], "image_radial")
    with pytest.raises(InputError, match="points must have shape"):
        project(st, mt, cam, [0.0], [0.0], [[0.0, 10.0]])


def test_parameter_names_are_the_instruments_own():
    assert {"orientation", "index_error", "collimation", "trunnion_tilt"} <= set(STATION_NAMES)
    assert {"mount_roll", "ecc_z"} <= set(MOUNT_NAMES)
    assert CAMERA_NAMES[:4] == ("focal_px", "aspect", "cx_px", "cy_px")
    with pytest.raises(InputError, match="unknown station parameter 'colimation'"):
        station_parameters({"colimation": 1.0})
    with pytest.raises(InputError, match="'mount_roll' is a mount parameter"):
        station_parameters({"mount_roll": 1.0})


def test_rotate_right_equals_the_matrix_product():
    rng = np.random.default_rng(4)
    L = rng.normal(size=(7, 3, 3))
    t = rng.uniform(-4, 4, 7)
    for axis, rot in enumerate((rot_x, rot_y, rot_z)):
        np.testing.assert_allclose(rotate_right(L, t, axis), L @ rot(t), rtol=0, atol=1e-14)


def test_cos_sin_from_the_half_angle_tangent_equals_numpys():
    rng = np.random.default_rng(5)
    t = np.concatenate([rng.uniform(-20, 20, 20000), np.pi * np.arange(-4, 5) / 2, [1e-300, -1e-12, 1e3]])
    c, s = cos_sin(t.reshape(2, -1))
    np.testing.assert_allclose(c.ravel(), np.cos(t), rtol=0, atol=4e-16)
    np.testing.assert_allclose(s.ravel(), np.sin(t), rtol=0, atol=4e-16)
    out = np.empty(3), np.empty(3)
    with np.errstate(invalid="ignore"):
        c, s = cos_sin(np.array([np.nan, np.inf, 0.0]), *out)
    assert c is out[0] and s is out[1]
    assert np.isnan(c[:2]).all() and np.isnan(s[:2]).all() and (c[2], s[2]) == (1.0, 0.0)


def test_corrected_readings_take_station_rows_that_broadcast():
    from theograph.model.instrument import corrected_readings

    rng = np.random.default_rng(6)
    rows = rng.normal(0, 1e-3, (3, len(STATION_NAMES)))
    a, e = rng.uniform(0, 6, (3, 40)), rng.uniform(-1, 1, (3, 40))
    A, E, dA, dE = corrected_readings(rows[:, None, :], a, e)
    A1, E1, dA1, dE1 = corrected_readings(np.repeat(rows, 40, axis=0), a.ravel(), e.ravel())
    np.testing.assert_array_equal(A.ravel(), A1)
    np.testing.assert_array_equal(E.ravel(), E1)
    for d, d1 in ((dA, dA1), (dE, dE1)):
        assert d.keys() == d1.keys()
        for q in d1:
            np.testing.assert_array_equal(np.broadcast_to(d[q], a.shape).ravel(), d1[q])
