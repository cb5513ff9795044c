"""Document 000 <-> theograph conversions: theograph's model reproduces the document's forward model."""

import numpy as np
import pytest

from theograph.documents.doc000 import conversions as cv
from theograph.documents.doc000.baseline import (
    Doc000Params,
    project_doc000,
    rotation_c_wp,
)
from theograph.errors import InputError
from theograph.model import camera_pose, project
from theograph.rotations import angles_from_direction, is_rotation
from theograph.units import wrap_pi


def random_case(rng, n=25, k_range=0.5):
    """Random document parameters, readings over wide ranges (face left), and points in front of the camera."""
    p = Doc000Params(rng.uniform(3000, 30000), rng.uniform(-k_range, k_range), *rng.uniform(-0.4, 0.4, 4),
                     rng.normal(0, 3, 3))
    pp = rng.uniform(300, 700, 2)
    A = rng.uniform(-np.pi, np.pi, n)
    E = rng.uniform(-1.2, 1.2, n)
    R = rotation_c_wp(p.alpha, p.beta, p.gamma, p.rho, A, E)
    xc = np.c_[rng.uniform(-0.03, 0.03, (n, 2)), np.ones(n)] * rng.uniform(5, 2000, n)[:, None]
    pts = np.einsum("nji,nj->ni", R, xc) + p.o_c
    return p, pp, A, E, pts


@pytest.mark.parametrize("seed", range(6))
def test_theograph_projection_equals_document_eq15_eq24(seed):
    rng = np.random.default_rng(seed)
    p, pp, A, E, pts = random_case(rng)
    uv_doc = project_doc000(p, pts, A, E, pp)
    st, cam = cv.doc000_to_parameters(p, pp)
    a, e = cv.doc000_readings_to_model(A, E)
    n = len(A)
    uv = project(np.tile(st.values[:15], (n, 1)), np.tile(st.values[15:], (n, 1)), np.tile(cam.values, (n, 1)), a, e, cv.doc000_points_to_world(pts),
                 distortion="image_radial").uv
    assert np.max(np.abs(uv - uv_doc)) < 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_parameter_round_trip(seed):
    p, pp, *_ = random_case(np.random.default_rng(100 + seed))
    st, cam = cv.doc000_to_parameters(p, pp)
    back, pp2 = cv.doc000_from_parameters(st, cam)
    assert np.allclose(back.as_vector(), p.as_vector(), atol=1e-12, rtol=1e-13)
    assert np.allclose(pp2, pp)
    # States: the document's nine are free, nothing else.
    assert set(st.estimated_names()) == {"x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll"}
    assert set(cam.estimated_names()) == {"focal_px", "k1"}


def test_frames_and_readings_have_the_documents_meaning():
    # W: X north, Y up, Z east; a proper rotation.
    assert is_rotation(cv.R_ENU_DOC000)
    assert np.allclose(cv.doc000_points_to_world([1, 0, 0]), [0, 1, 0])
    assert np.allclose(cv.doc000_points_to_world([0, 1, 0]), [0, 0, 1])
    assert np.allclose(cv.doc000_points_to_world([0, 0, 1]), [1, 0, 0])
    pts = np.random.default_rng(0).normal(size=(5, 3))
    assert np.allclose(cv.doc000_points_from_world(cv.doc000_points_to_world(pts)), pts)
    cov = np.diag([1.0, 4.0, 9.0])
    assert np.allclose(np.diag(cv.doc000_covariance_to_world(cov)), [9.0, 1.0, 4.0])
    assert np.allclose(cv.doc000_covariance_from_world(cv.doc000_covariance_to_world(cov)), cov)
    # Readings: the same numbers.  With zero mount angles the optical axis of the document's camera at
    # readings (A, E) and orientation alpha has ENU azimuth alpha + A (clockwise from north) and elevation E:
    # A is clockwise in both models (the document's R_a is "clockwise positive").
    p = Doc000Params(1000.0, 0.0, 0.2, 0.0, 0.0, 0.0, np.zeros(3))
    st, cam = cv.doc000_to_parameters(p, (500, 500))
    A, E = np.array([0.3, -0.5]), np.array([0.1, 0.4])
    a, e = cv.doc000_readings_to_model(A, E)
    assert np.array_equal(a, A) and np.array_equal(e, E)
    assert np.array_equal(cv.doc000_readings_from_model(a, e)[0], A)
    R_wc, _ = camera_pose(np.tile(st.values[:15], (2, 1)), np.tile(st.values[15:], (2, 1)), a, e)
    az, el = angles_from_direction(R_wc[:, :, 2])
    assert np.allclose(wrap_pi(az - 0.2 - A), 0.0) and np.allclose(el, E)
    # The document's optical axis is X_c = 0 = Y_c: its W' direction R^T e_z, mapped to ENU, is the same.
    axis_w = np.einsum("nji,j->ni", rotation_c_wp(0.2, 0, 0, 0, A, E), [0.0, 0.0, 1.0])
    assert np.allclose(cv.doc000_points_to_world(axis_w), R_wc[:, :, 2])


def test_mount_rotation_matches_the_brief_formula_and_inverts():
    rng = np.random.default_rng(3)
    for _ in range(10):
        b, g, r = rng.uniform(-0.5, 0.5, 3)
        R_tc = cv.doc000_telescope_from_camera(b, g, r)
        assert is_rotation(R_tc)
        assert np.allclose(cv.doc000_mount_from_telescope_camera(R_tc), (b, g, r))
    assert np.allclose(cv.doc000_telescope_from_camera(0, 0, 0), np.eye(3))


def test_index_error_and_collimation_fold_into_the_mount_exactly():
    rng = np.random.default_rng(4)
    p, pp, A, E, pts = random_case(rng, n=10, k_range=0.0)
    st, cam = cv.doc000_to_parameters(p, pp)
    st["index_error"], st["collimation"] = 2e-3, -3e-3
    n = len(A)
    uv = project(np.tile(st.values[:15], (n, 1)), np.tile(st.values[15:], (n, 1)), np.tile(cam.values, (n, 1)), A, E,
                 cv.doc000_points_to_world(pts), distortion="image_radial").uv
    folded, _ = cv.doc000_from_parameters(st, cam)
    assert np.max(np.abs(project_doc000(folded, pts, A, E, pp) - uv)) < 1e-9


def test_parameters_the_document_cannot_represent():
    st, cam = cv.doc000_to_parameters(Doc000Params(1000.0, 0.1, 0, 0, 0, 0), (10, 10))
    st["ecc_z"], st["tilt_x"] = 0.05, 1e-4
    with pytest.raises(InputError, match="ecc_z.*no counterpart|tilt_x"):
        cv.doc000_from_parameters(st, cam)
    p, _ = cv.doc000_from_parameters(st, cam, approximate=True)
    assert p.f == 1000.0 and np.allclose(p.o_c, 0.0)
    with pytest.raises(InputError, match="2 components"):
        cv.doc000_to_parameters(p, (1, 2, 3))
    with pytest.raises(InputError, match="21 station"):
        cv.doc000_from_parameters(np.zeros(5), cam)
    with pytest.raises(InputError, match="unknown parameter label"):
        cv.doc000_jacobian(st, cam, ["nonsense"])


def test_covariance_propagation_to_document_parameters():
    p = Doc000Params(20000.0, 0.2, 0.05, 0.05, 0.05, 0.05, np.array([1.0, 2.0, 3.0]))
    st, cam = cv.doc000_to_parameters(p, (512, 512))
    labels = ["x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll", "camera.focal_px",
              "camera.k1"]
    J = cv.doc000_jacobian(st, cam, labels)
    # O_C = R^T (x, y, z); alpha = orientation; f = focal; k = k1: exact, linear parts.
    assert np.allclose(J[6:9, 0:3], cv.R_ENU_DOC000.T, atol=1e-7)
    assert np.allclose(J[2, :], np.eye(9)[3], atol=1e-7)
    assert np.allclose(J[0, :], np.eye(9)[7], atol=1e-7) and np.allclose(J[1, :], np.eye(9)[8], atol=1e-7)
    # The mount block is invertible (the two parametrisations are locally one-to-one) and matches a
    # finite difference with a larger step.
    assert abs(np.linalg.det(J[3:6, 4:7])) > 0.5
    h = 1e-5
    s2 = st.copy()
    s2["mount_yaw"] = s2["mount_yaw"] + h
    d = (cv.doc000_from_parameters(s2, cam)[0].as_vector() - p.as_vector()) / h
    assert np.allclose(d, J[:, 5], atol=1e-4)
    cov = np.diag(np.arange(1.0, 10.0)) * 1e-6
    c9 = cv.doc000_covariance_from_parameters(st, cam, labels, cov)
    assert np.allclose(c9, J @ cov @ J.T) and np.allclose(c9, c9.T)
    with pytest.raises(InputError, match="covariance must be"):
        cv.doc000_covariance_from_parameters(st, cam, labels, np.eye(3))

