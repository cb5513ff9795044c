"""Document 002's two-face pole procedure end to end: a simulated Leica total station (GeoCOM over a pty)
pointed by the driver at the poles of eq (6) / eq (10), a simulated camera rendering the pole tops from the
station's true pose and the rigid instrument model, the pole tops measured in the images, and the
measurement set run through the document's linear method and the rigorous calibration."""

import math

import numpy as np
import pytest

from theograph.documents.doc002.baseline import Doc002Camera, Doc002Params, two_pole_linear
from theograph.documents.doc002.conversions import (
    doc002_camera_to_parameters,
    doc002_from_parameters,
    doc002_points_to_world,
    doc002_to_parameters,
)
from theograph.documents.doc002.procedure import TwoFaceSettings, pole_pointings, run_two_face
from theograph.documents.doc002.rigorous import calibrate_two_pole
from theograph.documents.doc002.scenario import FieldSettings, table1_params
from theograph.errors import InputError
from theograph.instruments import LeicaGeoCom
from theograph.instruments.simulated import SimulatedGeoComStation
from theograph.model import project
from theograph.simulate.camera_images import DevicePose, PoleTop, SensorModel, SimulatedCamera, SimulatedOperator
from theograph.units import rad_from_arcsec, rad_from_deg, wrap_pi

FIELD = FieldSettings()
CAM_DOC = Doc002Camera(9750.0, 9750.0, 640.0, 400.0, 1280, 800)
CAMERA = doc002_camera_to_parameters(CAM_DOC)
STATION_W = np.array(FIELD.station_m)
STATION_M = doc002_points_to_world(STATION_W)
POLES = {"near": doc002_points_to_world(np.array(FIELD.near_pole_m)),
         "far": doc002_points_to_world(np.array(FIELD.far_pole_m))}
TRUTH_DOC = table1_params()                     # Table 1's optimised values, rigid instrument
TRUTH = doc002_to_parameters(TRUTH_DOC, station_w=STATION_W)
SIGHT_SIGMA = float(rad_from_arcsec(1.0))
CROSS = [(0.0, 0.0)] + [(float(rad_from_deg(da)), float(rad_from_deg(de)))
                        for da, de in ((1.5, 0.0), (-1.5, 0.0), (0.0, 0.9), (0.0, -0.9))]


@pytest.fixture(scope="module")
def session():
    targets = [PoleTop("near", tuple(POLES["near"]), width_m=0.05), PoleTop("far", tuple(POLES["far"]), width_m=0.1)]
    with SimulatedGeoComStation(rate_rad_s=60.0, seed=1) as sim:
        pose = DevicePose(sim)
        tps = LeicaGeoCom(sim.url, timeout_s=0.5, clock=pose.clock)
        try:
            cam = SimulatedCamera(TRUTH, CAMERA, targets, SensorModel(1280, 800, background=180.0, read_noise_dn=8.0),
                                  pose, seed=2)
            operator = SimulatedOperator(TRUTH, tps, (SIGHT_SIGMA, SIGHT_SIGMA), seed=3)
            s = run_two_face(tps, cam, STATION_M, POLES, CAMERA,
                             settings=TwoFaceSettings(offsets_rad=CROSS, sighting_sigma_rad=(SIGHT_SIGMA,) * 2),
                             aim=lambda name, p, face: operator.aim(p, face))
        finally:
            tps.close()
    return s


def test_plan_is_eq6_and_eq10():
    plan = pole_pointings(STATION_M, POLES, CROSS)
    assert [p.face for p in plan] == ["left"] * 10 + ["right"] * 10   # one transit
    for p in plan:
        d = POLES[p.pole] - STATION_M
        az = math.atan2(d[0], d[1])
        el = math.asin(d[2] / np.linalg.norm(d))
        if p.face == "left":
            assert wrap_pi(p.a_rad - az - p.offset_rad[0]) == pytest.approx(0, abs=1e-12)
            assert p.e_rad == pytest.approx(el + p.offset_rad[1], abs=1e-12)
        else:
            assert wrap_pi(p.a_rad - az - p.offset_rad[0] - math.pi) == pytest.approx(0, abs=1e-12)
            assert p.e_rad == pytest.approx(math.pi - el - p.offset_rad[1], abs=1e-12)
    assert sum(p.nominal for p in plan) == 4
    with pytest.raises(InputError, match="unknown poles"):
        pole_pointings(STATION_M, POLES, face_right_poles=("middle",))


def test_every_pointing_measured_at_the_projected_pole_top(session):
    assert len(session.observations) == 20 and not session.skipped and len(session.sightings) == 4
    o = session.observations
    a = np.array([x.a_rad for x in o])
    e = np.array([x.e_rad for x in o])
    P = np.array([POLES[x.pole] for x in o])
    n = len(o)
    uv = project(np.tile(TRUTH.values[:15], (n, 1)), np.tile(TRUTH.values[15:], (n, 1)), np.tile(CAMERA.values, (n, 1)), a, e, P, jacobians=False).uv
    meas = np.array([x.uv_px for x in o])
    sig = np.array([np.sqrt(np.diag(x.cov_px2)) for x in o])
    z = (meas - uv) / sig
    assert np.all(np.abs(z) < 5.0), z
    assert np.sqrt(np.mean(z**2)) < 2.0, z
    assert np.median(sig) < 0.05
    # the readings are where the driver pointed (GeoCOM rounds targets to 1e-6 rad)
    for x in o:
        assert abs(wrap_pi(x.a_rad - x.pointing.a_rad)) < 2e-6 and abs(x.e_rad - x.pointing.e_rad) < 2e-6
    assert {x.face for x in o} == {"left", "right"}


def _ideal_doc002_measurements(session):
    """The same pointings with the pixels the model projects (no image, no measurement)."""
    from dataclasses import replace

    o = session.observations
    n = len(o)
    uv = project(np.tile(TRUTH.values[:15], (n, 1)), np.tile(TRUTH.values[15:], (n, 1)), np.tile(CAMERA.values, (n, 1)), np.array([x.a_rad for x in o]),
                 np.array([x.e_rad for x in o]), np.array([POLES[x.pole] for x in o]), jacobians=False).uv
    ideal = replace(session, observations=[replace(x, uv_px=u) for x, u in zip(o, uv)])
    return ideal.doc002_measurements()


def test_document_linear_method_recovers_the_truth(session):
    """The rigid-model reading of eqs (8)-(13) ('eq5' variant): images + measurement add only the
    measurement noise to what exact projections give, and the method's own (second-order) error is small."""
    truth, _ = doc002_from_parameters(TRUTH)
    est = two_pole_linear(session.doc002_measurements(), variant="eq5").params
    ideal = two_pole_linear(_ideal_doc002_measurements(session), variant="eq5").params
    s_px = float(np.median([np.sqrt(np.diag(x.cov_px2)) for x in session.observations]))
    lever = 92.96 * 271.55 / (271.55 - 92.96)             # L1 L2 / (L2 - L1) [m]
    s_t = math.sqrt(2) * s_px / CAM_DOC.f_x * lever       # eqs (8), (9)
    s_ang = s_px / CAM_DOC.f_x + s_t / 92.96               # eqs (12), (13)
    for k, tol in (("t_y", s_t), ("t_z", s_t), ("g", s_ang), ("c_x", s_ang)):
        assert abs(getattr(est, k) - getattr(ideal, k)) < 5 * tol, (k, getattr(est, k) - getattr(ideal, k), tol)
    assert abs((est.h + est.c_y) - (ideal.h + ideal.c_y)) < 5 * s_ang
    # the linear method itself, noise-free: second-order errors only
    assert abs(ideal.g - truth.g) < 2e-6 and abs(ideal.c_x - truth.c_x) < 4e-6
    assert abs((ideal.h + ideal.c_y) - (truth.h + truth.c_y)) < 4e-6
    assert abs(ideal.t_y - truth.t_y) < 2e-3 and abs(ideal.t_z - truth.t_z) < 2e-3


def test_printed_formulas_show_the_documented_parallax_bias(session):
    """On a rigid instrument the printed eq (12) gives g - atan(t_z/L) and c_x + atan(t_z/L)
    (docs/method-002.md; t_z as eq (8) estimated it); the signs come out so only with the document's mirrored
    raster -- a check of the pixel conversion."""
    truth, _ = doc002_from_parameters(TRUTH)
    L1 = float(np.linalg.norm(POLES["near"] - STATION_M))
    for meas, tol in ((_ideal_doc002_measurements(session), 3e-6), (session.doc002_measurements(), 2e-5)):
        est = two_pole_linear(meas, variant="document").params
        assert est.g == pytest.approx(truth.g - math.atan(truth.t_z / L1), abs=tol)
        assert est.c_x == pytest.approx(truth.c_x + math.atan(truth.t_z / L1), abs=tol)
        assert abs(est.g - truth.g) > 50 * tol / 3   # the bias (1.6e-3 rad) is real
    unmirrored = two_pole_linear(session.doc002_measurements(raster="unmirrored"), variant="eq5").params
    assert unmirrored.g == pytest.approx(-truth.g, abs=5e-6)   # the mirror image of the site


def test_doc002_pixels_are_mirrored_about_u0(session):
    m = session.doc002_measurements()
    for im, o in zip(m.images, session.observations):
        assert im.u == pytest.approx(2 * CAM_DOC.u0 - o.uv_px[0], abs=1e-12) and im.v == pytest.approx(o.uv_px[1])
        assert im.face == o.face
    assert m.near_pole[1] == pytest.approx(FIELD.near_pole_m[1])   # back in W: Y up


def test_rigorous_calibration_recovers_the_truth(session):
    """theograph.documents.doc002.rigorous on the measurement set (images with their measured covariances + sightings):
    every document parameter within 4 sigma of the truth, residuals at the noise level."""
    truth, _ = doc002_from_parameters(TRUTH)
    res = calibrate_two_pole(session.measurement_set())
    assert res.converged
    assert 0.5 < res.solve.sigma0 < 1.8
    for k in ("g", "h", "c_x", "c_y", "roll", "t_y", "t_z"):
        assert res.doc002_status[k] == "determined"
        err = getattr(res.doc002, k) - getattr(truth, k)
        assert abs(err) < 4 * res.doc002_sigma[k], (k, err, res.doc002_sigma[k])
    # images alone: h held, the images determine h + c_y
    res2 = calibrate_two_pole(session.measurement_set(with_sightings=False))
    assert res2.held == ("index_error",)
    err = res2.h_plus_c_y - (truth.h + truth.c_y)
    assert abs(err) < 4 * res2.doc002_sigma["h_plus_c_y"]


def test_session_conversions_refuse_what_the_document_cannot_take(session):
    from dataclasses import replace

    with pytest.raises(InputError, match="exactly two poles"):
        replace(session, poles_m={**session.poles_m, "third": np.zeros(3)}).doc002_measurements()
    cam = CAMERA.copy()
    cam["k1"] = 0.01
    with pytest.raises(InputError, match="distortion"):
        replace(session, camera=cam).doc002_measurements()
    assert isinstance(TRUTH_DOC, Doc002Params)
