"""The priors of given exterior orientations (theograph.factors.pose_prior): the rotation's residual is the
turn from the given rotation, in omega, phi, kappa, whatever rotation vector the pose holds."""

import numpy as np
import pytest
from theograph.factors.pose_prior import PoseCentrePriors, PoseRotationPriors

from theograph.errors import InputError
from theograph.graph import Problem
from theograph.model.free_camera import pose_from_opk, pose_parameters
from theograph.units import rad_from_deg

CENTRE = np.array([120.0, -40.0, 300.0])
NAMES = ("x", "y", "z", "rx", "ry", "rz")


def _problem(poses):
    p = Problem()
    for k, pose in enumerate(poses):
        p.add_pose(f"I{k}", pose_parameters(dict(zip(NAMES, pose))))
    return p


def test_a_nadir_image_has_one_residual_whichever_vector_holds_its_rotation():
    """A nadir image (omega, phi, kappa near 0: R_world_camera is a half turn about x, the photo frame's z
    up and the camera's forward) given at omega +0.2 deg and estimated at -0.2 deg: the two rotation
    vectors, each at most a half turn long, point opposite ways (~2 pi apart); the residual is the 0.4 deg
    (and the other small offsets), the same for the estimate's other vector, one longer than a half turn."""
    given = rad_from_deg(np.array([0.2, 0.1, 0.3]))
    truth = given + rad_from_deg(np.array([-0.4, 0.02, 0.05]))
    pose = pose_from_opk(*truth, CENTRE + [0.01, 0.0, -0.02])
    w = pose[3:]
    other = pose.copy()
    other[3:] = w * (1.0 - 2.0 * np.pi / np.linalg.norm(w))  # the same rotation, the vector past the half turn
    assert np.linalg.norm(other[3:]) > np.pi
    assert np.linalg.norm(pose_from_opk(*given, CENTRE)[3:] - w) > 6.0
    p = _problem([pose, other])
    rot = PoseRotationPriors(["I0", "I1"], [given, given], 1e-3)
    cen = PoseCentrePriors(["I0", "I1"], [CENTRE, CENTRE], 0.01)
    raw = rot.evaluate(p).raw
    assert np.max(np.abs(raw[0] - raw[1])) < 1e-12
    np.testing.assert_allclose(raw[0], truth - given, rtol=0.02)  # to first order in the offsets
    np.testing.assert_allclose(cen.evaluate(p).raw, [[0.01, 0.0, -0.02]] * 2, atol=1e-12)


def test_the_whitened_residual_of_poses_drawn_from_the_prior_has_unit_covariance():
    """Poses drawn from the priors' own distribution (centre and omega, phi, kappa normal with their sigmas,
    0.5 to 2 deg) give whitened residuals of unit covariance (Monte Carlo, 20 000 draws, within 5 %)."""
    rng = np.random.default_rng(5)
    given = rad_from_deg(np.array([10.0, -25.0, 140.0]))
    sigma_m, sigma_rad = np.array([0.02, 0.01, 0.05]), rad_from_deg(np.array([0.5, 1.0, 2.0]))
    n = 20000
    opk = given + rng.normal(size=(n, 3)) * sigma_rad
    centre = CENTRE + rng.normal(size=(n, 3)) * sigma_m
    p = _problem(pose_from_opk(opk[:, 0], opk[:, 1], opk[:, 2], centre))
    images = [f"I{k}" for k in range(n)]
    r = np.hstack([PoseCentrePriors(images, np.tile(CENTRE, (n, 1)), sigma_m).evaluate(p, jacobians=False).residual,
                   PoseRotationPriors(images, np.tile(given, (n, 1)), sigma_rad).evaluate(p, jacobians=False).residual])
    cov = np.cov(r.T)
    assert np.max(np.abs(np.diag(cov) - 1.0)) < 0.05
    assert np.max(np.abs(cov - np.diag(np.diag(cov)))) < 0.05


def test_the_given_pose_has_no_residual_and_a_gimbal_lock_is_refused():
    given = rad_from_deg(np.array([3.0, 40.0, -100.0]))
    p = _problem([pose_from_opk(*given, CENTRE)])
    assert np.max(np.abs(PoseRotationPriors(["I0"], [given], 1e-3).evaluate(p).raw)) < 1e-12
    assert np.max(np.abs(PoseCentrePriors(["I0"], [CENTRE], 0.01).evaluate(p).raw)) < 1e-12
    for phi in (90.0, -89.9999, 89.999):  # at and next to the lock: refused
        with pytest.raises(InputError, match=r"I0: phi = .* deg is at the gimbal lock.*give that rotation no prior"):
            PoseRotationPriors(["I0"], [rad_from_deg(np.array([0.0, phi, 0.0]))], 1e-3)
    PoseRotationPriors(["I0"], [rad_from_deg(np.array([0.0, 89.99, 0.0]))], 1e-3)  # 0.01 deg off: a prior
    with pytest.raises(InputError, match="must be finite"):
        PoseCentrePriors(["I0"], [[0.0, np.nan, 0.0]], 0.01)
    with pytest.raises(InputError, match="'I0' is a pose, not a point|is a pose"):
        from theograph.factors.priors import PointPriors

        p.add_family(PointPriors(["I0"], [CENTRE], sigma_m=0.01)).evaluate(p)
