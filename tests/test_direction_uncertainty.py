"""Direction-uncertainty maps: the direction at a pixel inverts the projection, its Jacobian matches central
differences, and the propagated ellipses match the scatter of re-solved noisy calibrations."""

import copy

import numpy as np
import pytest
from test_solver import calibration_problem

from theograph import direction_uncertainty as du
from theograph.errors import InputError
from theograph.intersection import CalibrationCovariance, IntersectionStation
from theograph.model.directions import project_direction
from theograph.project.direction_maps import direction_maps
from theograph.project.intersection import calibration_covariance, calibration_source
from theograph.simulate.single_station import single_station
from theograph.solver import SolverSettings, solve
from theograph.units import rad_from_arcsec


def _scenario():
    # the lens and noise of tests/test_monte_carlo.py, where the solve is linear over its error ellipsoid
    return single_station(seed=0, face_right=True, sigma_px=0.5, camera={"focal_px": 2500.0, "k1": -0.1})


def _station(sc, **changes):
    st = IntersectionStation("S1", sc.station.values, sc.camera.values, "brown", "C1", sc.mount.values)
    for name, (part, k, value) in changes.items():
        getattr(st, part)[k] = value
    return st


def _samples():
    """Readings (N,), (N,) rad and pixels (N, 2): an image grid at (0, 0) and pointings in both faces."""
    u, v = du.image_grid((1280, 1024), (5, 4))
    uu, vv = np.meshgrid(u, v)
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    A, E = (x.ravel() for x in np.meshgrid(np.radians([0.0, 90.0, 200.0]), np.radians([-30.0, 0.0, 45.0])))
    uvp = np.repeat([[640.0, 512.0], [0.0, 0.0]], A.size, 0)
    a = np.concatenate([np.zeros(len(uv)), np.tile(A, 2), np.tile(A, 2) + np.pi])
    e = np.concatenate([np.zeros(len(uv)), np.tile(E, 2), np.pi - np.tile(E, 2)])
    return a, e, np.concatenate([uv, uvp, uvp])


def test_pixel_direction_inverts_the_projection_in_both_faces():
    sc = _scenario()
    st = _station(sc)
    a, e, uv = _samples()
    d = du.pixel_directions(st, a, e, uv)
    n = len(uv)
    pr = project_direction(np.tile(st.station, (n, 1)), np.tile(st.mount, (n, 1)), np.tile(st.camera, (n, 1)), a,
                           e, d, "brown")
    assert np.max(np.abs(pr.uv - uv)) < 1e-8
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)


def test_direction_jacobian_matches_central_differences_away_from_the_solution():
    sc = _scenario()
    # away from any solution and with every station, mount and camera term non-zero
    st = _station(sc)
    st.station = st.station + np.linspace(1e-4, 3e-4, st.station.size) * (np.arange(st.station.size) > 2)
    st.mount = st.mount + np.array([2e-3, -1e-3, 3e-3, 0.05, -0.02, 0.1])
    st.camera = st.camera + np.r_[0.0, 0.0, 3.0, -2.0, 0.01, -0.003, 1e-4, -2e-4, 0.002][:st.camera.size]
    a, e, uv = _samples()
    jac = du.direction_jacobian(st, a, e, uv)
    vec = np.concatenate([st.station, st.mount, st.camera])
    num = np.zeros_like(jac.G)
    for k in range(vec.size):
        h = 1e-7 * max(1.0, abs(vec[k]))
        out = []
        for sign in (1.0, -1.0):
            v2 = vec.copy()
            v2[k] += sign * h
            s2 = copy.copy(st)
            s2.station, s2.mount, s2.camera = v2[:15], v2[15:21], v2[21:]
            out.append(du.pixel_directions(s2, a, e, uv))
        num[:, :, k] = np.einsum("nij,ni->nj", jac.basis, (out[0] - out[1]) / (2 * h))
    scale = np.max(np.abs(jac.G), axis=(0, 1)) + 1e-12
    assert np.all(np.max(np.abs(num - jac.G), axis=(0, 1)) < 1e-5 * scale)
    # a direction cannot depend on where the camera is
    for name in ("S1.x", "S1.y", "S1.z", "S1/C1.ecc_x", "S1/C1.ecc_y", "S1/C1.ecc_z"):
        assert np.all(jac.G[:, :, jac.labels.index(name)] == 0.0)


def test_ellipse_axes_and_orientation():
    c = np.array([[[4.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 9.0]], [[2.0, 1.0], [1.0, 2.0]]])
    major, minor, theta = du.ellipses(c)
    assert np.allclose(major, [2.0, 3.0, np.sqrt(3.0)]) and np.allclose(minor, [1.0, 1.0, 1.0])
    assert np.allclose(np.degrees(theta), [0.0, 90.0, 45.0])


def test_only_the_orientation_uncertainty_gives_a_uniform_horizontal_ellipse():
    sc = _scenario()
    st = _station(sc)
    s = rad_from_arcsec(3.0)
    cov = CalibrationCovariance(["S1.orientation"], np.array([[s * s]]))
    a, e, uv = _samples()
    major, minor, theta = du.ellipses(du.direction_covariance(du.direction_jacobian(st, a, e, uv), cov))
    # a turn of the whole station about the vertical moves a direction at elevation el by cos(el) horizontally
    el = np.arcsin(du.pixel_directions(st, a, e, uv)[:, 2])
    assert np.allclose(major, s * np.cos(el), rtol=1e-9) and np.all(minor < 1e-6 * s)
    assert np.allclose(np.abs(theta), 0.0, atol=1e-6)


def _monte_carlo(trials: int):
    """(ratio (N, 2) of the scatter to the propagated sigma along the minor and the major axis)."""
    base = _scenario()
    truth = _station(base)
    a, e, uv = _samples()
    d_true = du.pixel_directions(truth, a, e, uv)
    B = du.tangent_basis(d_true)
    rng = np.random.default_rng(1234)
    errs, covs = [], []
    for _ in range(trials):
        sc = copy.copy(base)
        sc.uv = base.uv_true + rng.normal(0.0, base.sigma_px, base.uv_true.shape)
        cal = calibration_source(solve(calibration_problem(sc), SolverSettings(check_observability=False)))
        st = du.camera_stations(cal)[0]
        cov, _ = calibration_covariance(cal, ["S1", "S1/C1", "C1"])
        jac = du.direction_jacobian(st, a, e, uv)
        covs.append(du.direction_covariance(jac, cov))
        errs.append(np.einsum("nij,ni->nj", B, jac.d_world - d_true))
    w, V = np.linalg.eigh(np.mean(covs, axis=0))
    along = np.einsum("tni,nij->tnj", np.array(errs), V)
    return np.sqrt(np.mean(along ** 2, axis=0) / w)


def test_propagated_direction_sigma_matches_scatter_small():
    ratio = _monte_carlo(40)
    # 40 trials: the sampling error of an RMS is ~11 %, so allow 35 % (the slow test holds 10 %)
    assert np.all(np.abs(ratio - 1.0) < 0.35), np.round(ratio, 3)


@pytest.mark.slow
def test_propagated_direction_sigma_matches_scatter_within_10_percent():
    ratio = _monte_carlo(500)
    assert np.all(np.abs(ratio - 1.0) < 0.10), np.round(ratio, 3)


def test_maps_section_layout():
    sc = _scenario()
    res = solve(calibration_problem(sc), SolverSettings(check_observability=False))
    settings = du.MapSettings(image_grid=(4, 3), azimuth_deg=(0.0, 90.0), elevation_deg=(0.0, 30.0, 60.0))
    sec = direction_maps(res, {"C1": (1280, 1024)}, settings)
    assert sec["schema"] == du.SCHEMA and sec["covariance"].startswith("joint")
    cam = sec["cameras"]["S1/C1"]
    for face in du.FACES:
        assert np.array(cam["image"][face]["major_arcsec"]).shape == (3, 4)
        assert np.array(cam["pointings"][face]["minor_arcsec"]).shape == (5, 3, 2)
        assert np.all(np.array(cam["image"][face]["major_arcsec"]) >= np.array(cam["image"][face]["minor_arcsec"]))
    assert [p["name"] for p in cam["pointings"]["pixels"]][0] == "principal point"
    assert not sec["notes"]
    assert direction_maps(res, None, settings)["notes"]  # the image size assumed, and said so


def test_map_settings_are_checked():
    with pytest.raises(InputError, match="at least 2 x 2"):
        du.MapSettings(image_grid=(1, 5))
    with pytest.raises(InputError, match="face must be"):
        du.face_readings(0.0, 0.0, "up")
