"""Document 002 forward model (eq 5 in this project's interpretation), eq (6), Jacobian, printed eq (5)."""

import math

import numpy as np
import pytest
from theograph.factors.check import central_differences

from theograph.documents.doc002.baseline import (
    MODELS,
    Doc002Camera,
    Doc002Observations,
    Doc002Params,
    PoleImage,
    face_right_pointing,
    nominal_pointing,
    pole_direction,
    project_doc002,
    project_doc002_as_printed,
    residuals_doc002,
    rigid_invariants,
)
from theograph.documents.doc002.scenario import FieldSettings, SimulationSettings, field_section42, simulate_section41
from theograph.errors import GeometryError, InputError
from theograph.rotations import rot_y, rot_z

D2R = math.pi / 180.0
CAM = Doc002Camera(10000.0, 10000.0, 1000.0, 1000.0, 2000, 2000)
PARAMS = Doc002Params(g=0.3 * D2R, h=0.2 * D2R, c_x=-0.25 * D2R, c_y=0.15 * D2R, roll=0.0, t_x=0.0,
                      t_y=0.05, t_z=-0.08)


def _pole(az_deg, el_deg, dist):
    az, el = az_deg * D2R, el_deg * D2R
    return dist * np.array([math.cos(el) * math.cos(az), math.sin(el), math.cos(el) * math.sin(az)])


def test_eq6_field_geometry():
    # Hand arithmetic on the section 4.2 coordinates: near pole d = (27.53, 1.296, 88.78) m,
    # far pole d = (267.60, 2.616, 46.08) m.
    st = (-220.32, 190.044, 4745.37)
    near = pole_direction(st, (-192.79, 191.34, 4834.15))
    far = pole_direction(st, (47.28, 192.66, 4791.45))
    assert near.distance == pytest.approx(math.sqrt(27.53**2 + 1.296**2 + 88.78**2), abs=1e-9)
    assert near.distance == pytest.approx(92.9595, abs=1e-4)
    assert far.distance == pytest.approx(271.5510, abs=1e-4)
    assert math.degrees(near.azimuth) == pytest.approx(72.7717, abs=1e-4)   # clockwise from north (X) to east (Z)
    assert math.degrees(far.azimuth) == pytest.approx(9.7704, abs=1e-4)
    assert math.degrees(near.elevation) == pytest.approx(0.79882, abs=1e-5)
    assert math.degrees(far.elevation) == pytest.approx(0.55197, abs=1e-5)


def test_eq6_uses_atan2_in_all_quadrants():
    d = pole_direction((0, 0, 0), (-10.0, 0.0, -10.0))      # south-west: printed atan(dz/dx) would give 45 deg
    assert math.degrees(d.azimuth) == pytest.approx(225.0)
    assert face_right_pointing(d.azimuth, 0.1) == pytest.approx((math.radians(45.0), math.pi - 0.1))


@pytest.mark.parametrize("model", MODELS)
def test_face_left_is_eq7_and_eq9_to_first_order(model):
    L = 90.0
    X = _pole(40.0, 0.0, L)
    a, e = nominal_pointing(pole_direction((0, 0, 0), X), "left")
    uv = project_doc002(PARAMS, [a], [e], [X], camera=CAM, model=model)[0]
    f = CAM.f_x
    # eq (7) and its vertical twin (the form eqs 9 and 13 imply); the remainder is second order (~1e-3 px here)
    assert uv[0] == pytest.approx(1000.0 + f * (PARAMS.g + PARAMS.c_x + math.atan(PARAMS.t_z / L)), abs=0.02)
    assert uv[1] == pytest.approx(1000.0 + f * (PARAMS.h + PARAMS.c_y + math.atan(PARAMS.t_y / L)), abs=0.02)


def test_face_right_rigid_versus_face_signed():
    L = 90.0
    X = _pole(40.0, 0.0, L)
    a, e = nominal_pointing(pole_direction((0, 0, 0), X), "right")
    f = CAM.f_x
    p = PARAMS
    rigid = project_doc002(p, [a], [e], [X], camera=CAM, model="rigid")[0]
    signed = project_doc002(p, [a], [e], [X], camera=CAM, model="face_signed")[0]
    # rigid eq (5): the orientation error flips in the image, the body-fixed c_x, t_z, h, c_y, t_y do not
    assert rigid[0] == pytest.approx(1000.0 + f * (-p.g + p.c_x + p.t_z / L), abs=0.05)
    assert rigid[1] == pytest.approx(1000.0 + f * (p.h + p.c_y + p.t_y / L), abs=0.05)
    # face_signed: exactly the printed eq (11) and the face-right counterpart that eq (13) inverts
    assert signed[0] == pytest.approx(1000.0 + f * (-p.g + p.c_x - p.t_z / L), abs=0.05)
    assert signed[1] == pytest.approx(1000.0 + f * (-p.h + p.c_y - p.t_y / L), abs=0.05)
    # and the two differ by the printed-versus-rigid parallax 2 t_z / L (17.8 px) horizontally
    assert rigid[0] - signed[0] == pytest.approx(2 * f * p.t_z / L, rel=1e-3)


def test_rigid_model_determines_only_h_plus_c_y():
    sc = simulate_section41(np.random.default_rng(5), SimulationSettings(t_x_m=0.3, roll_deg=0.1))
    obs = sc.measurements.to_observations()
    p = sc.truth.as_vector()
    d = 0.01
    q = p.copy()
    q[1] += d
    q[3] -= d
    q[5:8] = rot_z(-d) @ p[5:8]
    uv_p = project_doc002(p, obs.a, obs.e, obs.points_w, camera=obs.camera)
    uv_q = project_doc002(q, obs.a, obs.e, obs.points_w, camera=obs.camera)
    assert np.max(np.abs(uv_p - uv_q)) < 1e-8
    inv_p, inv_q = rigid_invariants(p), rigid_invariants(q)
    assert inv_p["h_plus_c_y"] == pytest.approx(inv_q["h_plus_c_y"], abs=1e-15)
    np.testing.assert_allclose(inv_p["t_pitched"], inv_q["t_pitched"], atol=1e-14)
    # while the face-signed model does separate them
    uv_q_fs = project_doc002(q, obs.a, obs.e, obs.points_w, camera=obs.camera, model="face_signed")
    uv_p_fs = project_doc002(p, obs.a, obs.e, obs.points_w, camera=obs.camera, model="face_signed")
    assert np.max(np.abs(uv_p_fs - uv_q_fs)) > 100.0


@pytest.mark.parametrize("model", MODELS)
def test_jacobian_matches_central_differences(model):
    rng = np.random.default_rng(11)
    n = 16
    station = np.array([1.0, 2.0, 3.0])
    a = rng.uniform(0, 2 * np.pi, n)
    e = np.where(np.arange(n) % 2 == 0, rng.uniform(-0.2, 0.3, n), np.pi - rng.uniform(-0.2, 0.3, n))
    pts = []
    for ai, ei in zip(a, e):
        az, el = (ai, ei) if np.cos(ei) > 0 else (ai - np.pi, np.pi - ei)
        pts.append(_pole(np.degrees(az + rng.normal(0, .03)), np.degrees(el + rng.normal(0, .03)),
                         rng.uniform(10, 300)) + station)
    obs = Doc002Observations(a, e, np.array(pts), rng.normal(1000, 50, (n, 2)), CAM, station=station)
    p = np.array([0.01, -0.02, 0.03, 0.015, 0.02, 0.3, 0.1, -0.2])
    r, J = residuals_doc002(p, obs, model=model)
    Jn = central_differences(lambda q: residuals_doc002(q, obs, model=model)[0], p, [1e-7] * 5 + [1e-6] * 3)
    assert np.max(np.abs(J - Jn) / (np.abs(Jn) + 1.0)) < 1e-5
    assert np.max(np.abs(Jn)) > 1e3     # not a trivially zero Jacobian
    uv = project_doc002(p, a, e, obs.points_w, camera=CAM, station=station, model=model)
    np.testing.assert_allclose(r, uv - obs.uv)


def test_as_printed_differs_from_interpretation():
    s = FieldSettings(sigma_px=(0.0, 0.0))
    sc = field_section42(np.random.default_rng(0), s)
    obs = sc.measurements.to_observations()
    ours = project_doc002(s.truth, obs.a, obs.e, obs.points_w, camera=obs.camera, station=obs.station)
    assert np.all(s.camera().in_image(ours))
    printed = project_doc002_as_printed(s.truth, obs.a, obs.e, obs.points_w, camera=obs.camera,
                                        station=obs.station)
    # the printed equations put every pole far outside the 1280 x 800 sensor
    far_off = ~np.all(np.isfinite(printed), axis=1) | (np.max(np.abs(printed - ours), axis=1) > 1000.0)
    assert np.all(far_off)
    # reason 1: the printed R_A turns counter-clockwise, so a = theta_AP of eq (6) aims at -theta_AP
    d = pole_direction(s.station_m, s.near_pole_m)
    v = np.array([math.cos(d.azimuth), 0.0, math.sin(d.azimuth)])
    printed_ra = np.array([[math.cos(d.azimuth), 0, -math.sin(d.azimuth)], [0, 1, 0],
                           [math.sin(d.azimuth), 0, math.cos(d.azimuth)]])
    np.testing.assert_allclose(printed_ra, rot_y(-d.azimuth), atol=1e-15)
    assert np.linalg.norm(printed_ra @ v - [1, 0, 0]) > 1.0
    np.testing.assert_allclose(rot_y(d.azimuth) @ v, [1, 0, 0], atol=1e-12)
    # reason 2: with R_A fixed, K on eq (4)'s frame divides by z_C (the horizontal axis, ~0 on the sight axis)
    p0 = Doc002Params()
    a, e = nominal_pointing(d, "left")
    pole = np.asarray(s.near_pole_m)
    ours0 = project_doc002(p0, [a], [e], [pole], camera=s.camera(), station=s.station_m)
    np.testing.assert_allclose(ours0, [[640.0, 400.0]], atol=1e-8)
    printed0 = project_doc002_as_printed(p0, [-a], [e], [pole], camera=s.camera(), station=s.station_m)
    assert not np.all(np.isfinite(printed0)) or np.max(np.abs(printed0)) > 1e6


def test_input_validation():
    with pytest.raises(InputError):
        PoleImage("near", 0.0, math.radians(170.0), "left", 0.0, 0.0)      # e in (90, 270): face right
    with pytest.raises(InputError):
        project_doc002(PARAMS, [0.0], [0.0], [[10.0, 0, 0]], camera=CAM, model="printed")
    with pytest.raises(GeometryError):
        project_doc002(PARAMS, [0.0], [0.0], [[-10.0, 0, 0]], camera=CAM)   # behind the camera
    with pytest.raises(InputError):
        Doc002Params.from_vector([0.0] * 7)
