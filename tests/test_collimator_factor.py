"""The collimator factor: images of directions (points at infinity) and their Jacobians.

Independent truths: central differences of the model (face left, face right, large angles, every
parameter), the image of a far point through the point model, the document-001 bench's own geometry
(x = x0 + f tan a), and the classic collimation signature of a theodolite.
"""

import numpy as np
import pytest
from theograph.factors.check import batched_central_differences
from theograph.factors.collimator import CollimatorFactors

from theograph.documents.doc001.scenario import (
    CollimatorCameraTruth,
    SimulatedCollimatorBench,
)
from theograph.errors import GeometryError, InputError
from theograph.graph import Problem
from theograph.model import (
    camera_parameters,
    mount_parameters,
    project,
    station_parameters,
    world_from_telescope,
)
from theograph.model.directions import (
    TRANSLATION_PARAMETERS,
    off_axis_angle,
    project_direction,
)
from theograph.model.parameters import CAMERA_NAMES, MOUNT_INDEX, MOUNT_NAMES, STATION_INDEX, STATION_NAMES

RNG = np.random.default_rng(7)
# Readings: face left and face right, large angles and elevations beyond 90 deg.
A = np.array([0.1, 1.3, -2.0, 0.2 + np.pi, 3.0, -1.0, 2.5])
E = np.array([0.2, -0.5, 1.2, np.pi - 0.3, np.pi - 1.2, 0.9, 1.45])


def _station():
    values = {n: RNG.normal(0, 0.03) for n in STATION_NAMES}
    values.update(x=10.0, y=-20.0, z=3.0, scale_a=1e-4, scale_e=-2e-4)
    return station_parameters(values).values


def _mount():
    values = {n: RNG.normal(0, 0.03) for n in MOUNT_NAMES}
    values.update(ecc_x=0.05, ecc_y=-0.02, ecc_z=0.1)
    return mount_parameters(values).values


def _camera():
    return camera_parameters({"focal_px": 3000.0, "cx_px": 612.0, "cy_px": 488.0, "aspect": 1.01, "k1": 0.1,
                              "k2": -0.02, "p1": 1e-3, "p2": -2e-3, "k3": 0.01}).values


def _setup():
    st, mt, cam = _station(), _mount(), _camera()
    n = A.size
    S, M, C = np.repeat(st[None], n, 0), np.repeat(mt[None], n, 0), np.repeat(cam[None], n, 0)
    # stars 5-15 deg off each line of sight
    los = world_from_telescope(S, A, E)[:, :, 2]
    d = los + RNG.normal(0, 0.12, (n, 3))
    return S, M, C, d


def test_jacobians_match_central_differences_in_both_faces():
    S, M, C, d = _setup()
    pr = project_direction(S, M, C, A, E, d)
    assert np.all(np.cos(E[3:5]) < 0) and np.all(np.cos(E[:3]) > 0)  # both faces are in the test
    uv = lambda s=S, m=M, c=C, a=A, e=E, dd=d: project_direction(s, m, c, a, e, dd, jacobians=False).uv
    js = batched_central_differences(lambda s: uv(s=s), S)
    jm = batched_central_differences(lambda m: uv(m=m), M)
    jc = batched_central_differences(lambda c: uv(c=c), C)
    jd = batched_central_differences(lambda x: uv(dd=x), d)
    jr = batched_central_differences(lambda r: uv(a=r[:, 0], e=r[:, 1]), np.stack([A, E], 1))
    scale = 3000.0
    assert np.max(np.abs(js - pr.d_station)) < 1e-6 * scale
    assert np.max(np.abs(jm - pr.d_mount)) < 1e-6 * scale
    assert np.max(np.abs(jc - pr.d_camera)) < 1e-6 * scale
    assert np.max(np.abs(jd - pr.d_point)) < 1e-6 * scale
    assert np.max(np.abs(jr - pr.d_read)) < 1e-6 * scale
    # angles matter, positions do not: the image of a point at infinity
    assert np.all(pr.d_station[:, :, [STATION_INDEX[n] for n in ("x", "y", "z")]] == 0.0)
    assert np.all(pr.d_mount[:, :, [MOUNT_INDEX[n] for n in ("ecc_x", "ecc_y", "ecc_z")]] == 0.0)
    assert set(TRANSLATION_PARAMETERS) == {"x", "y", "z", "ecc_x", "ecc_y", "ecc_z"}
    for name in ("orientation", "index_error", "collimation", "trunnion_tilt", "tilt_x"):
        assert np.all(np.linalg.norm(pr.d_station[:, :, STATION_INDEX[name]], axis=1) > 100.0)
    assert np.all(np.linalg.norm(pr.d_mount[:, :, MOUNT_INDEX["mount_yaw"]], axis=1) > 100.0)


def test_a_far_point_converges_to_the_direction_image():
    S, M, C, d = _setup()
    uv = project_direction(S, M, C, A, E, d).uv
    errs = []
    for dist in (1e3, 1e4, 1e5):
        far = project(S, M, C, A, E, S[:, :3] + dist * d / np.linalg.norm(d, axis=1, keepdims=True),
                      jacobians=False).uv
        errs.append(np.max(np.abs(far - uv)))
    # parallax of the eccentric projection centre falls as 1/distance
    assert errs[0] > 1e-2 and errs[2] < 3e-3
    assert errs[0] / errs[2] == pytest.approx(100.0, rel=0.05)
    # the image depends on the direction only, not its length
    np.testing.assert_allclose(project_direction(S, M, C, A, E, 7.5 * d, jacobians=False).uv, uv, atol=1e-9)


def test_reproduces_the_document_001_bench_geometry():
    """The bench turns the camera about its y axis: x = x0 + f tan(a) (CCD metres).  Our model with A = -a,
    star along +y, principal point and focal length converted with the pixel pitch gives the same images."""
    pitch, f, x0, y0 = 10e-6, 0.05, 0.3e-3, -0.2e-3
    bench = SimulatedCollimatorBench(CollimatorCameraTruth(f, x0, y0, k1_per_m2=40.0, k2_per_m4=-2e4,
                                                           pixel_pitch_m=pitch))
    a = np.linspace(-1.1, 1.1, 23)
    xy = np.array([bench.image_xy(x, 0.0) for x in a])
    cam = camera_parameters({"focal_px": f / pitch, "cx_px": 1000 + x0 / pitch, "cy_px": 800 + y0 / pitch,
                             "k1": 40.0 * f ** 2, "k2": -2e4 * f ** 4})
    n = a.size
    uv = project_direction(np.repeat(station_parameters().values[None], n, 0),
                           np.repeat(mount_parameters().values[None], n, 0), np.repeat(cam.values[None], n, 0),
                           -a, np.zeros(n), [0.0, 1.0, 0.0]).uv
    np.testing.assert_allclose((uv - [1000.0, 800.0]) * pitch, xy, atol=1e-12)


def test_collimation_signature_and_off_axis_angle():
    """A star sighted in both faces: A_FL - (A_FR - pi) = -2c / cos E for a collimation error c."""
    c, e_deg = 2e-4, 30.0
    st = station_parameters({"collimation": c}).values[None]
    mt = mount_parameters().values[None]
    cam = camera_parameters({"focal_px": 5000.0, "cx_px": 0.0, "cy_px": 0.0}).values[None]
    e = np.radians(e_deg)
    d = np.array([0.0, np.cos(e), np.sin(e)])

    def centre_a(a0, e0):  # Newton on the A reading that puts the star on the principal point's column
        a = a0
        for _ in range(20):
            pr = project_direction(st, mt, cam, [a], [e0], d)
            a -= pr.uv[0, 0] / pr.d_read[0, 0, 0]
        return a

    a_fl = centre_a(0.0, e)
    a_fr = centre_a(np.pi, np.pi - e)
    assert a_fl - (a_fr - np.pi) == pytest.approx(-2 * c / np.cos(e), rel=1e-3)
    ang = off_axis_angle(station_parameters().values[None], [0.0], [0.0], [[np.sin(0.1), np.cos(0.1), 0.0]])
    assert ang[0] == pytest.approx(0.1, abs=1e-12)


def _problem(sigma_reading=None):
    S, M, C, d = _setup()
    p = Problem()
    st = station_parameters(dict(zip(STATION_NAMES, S[0]))).fix(*STATION_NAMES).free(
        "orientation", "index_error", "tilt_x", "trunnion_tilt")
    mt = mount_parameters(dict(zip(MOUNT_NAMES, M[0]))).fix(*MOUNT_NAMES).free("mount_yaw", "mount_roll")
    cam = camera_parameters(dict(zip(CAMERA_NAMES, C[0]))).fix(*CAMERA_NAMES).free("focal_px", "cx_px", "cy_px", "k1")
    p.add_station("T", st)
    p.add_mount("T", "C", mt)
    p.add_camera("C", cam)
    uv = project_direction(S, M, C, A, E, d, jacobians=False).uv + RNG.normal(0, 0.2, (A.size, 2))
    fam = p.add_family(CollimatorFactors("T", "C", A, E, uv, 0.2, direction_world=d,
                                         reading_sigma_rad=sigma_reading))
    return p, fam


def test_reading_noise_inflates_the_pixel_covariance_by_the_exact_jacobian():
    p, fam = _problem(3e-5)
    lin = fam.evaluate(p)
    pr = fam.predict(p)
    # whitened residual squared norm = raw^T (S + J_r D J_r^T)^-1 raw
    cov = 0.04 * np.eye(2) + 9e-10 * pr.d_read @ np.swapaxes(pr.d_read, 1, 2)
    expected = np.einsum("ni,nij,nj->n", lin.raw, np.linalg.inv(cov), lin.raw)
    np.testing.assert_allclose(np.sum(lin.residual ** 2, axis=1), expected, rtol=1e-9)


def test_bad_input_is_refused_with_the_value_received():
    st = station_parameters().values[None]
    mt = mount_parameters().values[None]
    cam = camera_parameters({"focal_px": 1000.0}).values[None]
    with pytest.raises(GeometryError, match="behind the camera"):
        project_direction(st, mt, cam, [0.0], [0.0], [0.0, -1.0, 0.0])
    with pytest.raises(InputError, match="zero length"):
        project_direction(st, mt, cam, [0.0], [0.0], [0.0, 0.0, 0.0])
    with pytest.raises(InputError, match=r"shape \(1, 3\)"):
        project_direction(st, mt, cam, [0.0], [0.0], np.ones((2, 3)))
    with pytest.raises(InputError, match="uv_px must have shape"):
        CollimatorFactors("T", "C", [0.0], [0.0], [1.0, 2.0])
    with pytest.raises(InputError, match="direction_world"):
        CollimatorFactors("T", "C", [0.0], [0.0], [[1.0, 2.0]], direction_world=[1.0, 0.0])
    with pytest.raises(InputError, match="reading sigmas"):
        CollimatorFactors("T", "C", [0.0], [0.0], [[1.0, 2.0]], reading_sigma_rad=-1.0)


def test_observation_record_for_result_files():
    p, fam = _problem()
    rec = fam.observation_record(p)
    assert rec["kind"] == "collimator" and rec["station"] == ["T"] * A.size and rec["camera"] == ["C"] * A.size
    np.testing.assert_allclose(rec["uv_px"], fam.uv)
    np.testing.assert_allclose(rec["direction_world"], fam.direction)
