"""The prior of a given exterior orientation (theograph.factors.pose_prior): its rotation residual is the turn
from the given rotation, in omega, phi, kappa, whatever rotation vector the pose holds."""

import numpy as np
import pytest
from theograph.factors.pose_prior import PosePrior

from theograph.errors import InputError
from theograph.graph import Problem
from theograph.model.free_camera import opk_from_pose, pose_from_opk, pose_parameters
from theograph.units import rad_from_deg

CENTRE = np.array([120.0, -40.0, 300.0])
NAMES = ("x", "y", "z", "rx", "ry", "rz")


def _problem(pose, opk_given, sigma):
    p = Problem()
    p.add_pose("I1", pose_parameters(dict(zip(NAMES, pose))))
    return p, p.add_family(PosePrior("I1", CENTRE, opk_given, sigma))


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
    sigma = np.array([0.01, 0.01, 0.01, 1e-3, 1e-3, 1e-3])
    raws = [_problem(x, given, sigma)[1].evaluate(_problem(x, given, sigma)[0]).raw[0] for x in (pose, other)]
    assert np.max(np.abs(raws[0] - raws[1])) < 1e-12
    np.testing.assert_allclose(raws[0][:3], [0.01, 0.0, -0.02], atol=1e-12)
    np.testing.assert_allclose(raws[0][3:], truth - given, rtol=0.02)  # to first order in the offsets


def test_the_whitened_residual_of_poses_drawn_from_the_prior_has_unit_covariance():
    """Poses drawn from the prior's own distribution (centre and omega, phi, kappa normal with its sigmas,
    0.5 to 2 deg) give whitened residuals of unit covariance (Monte Carlo, 20 000 draws, within 5 %)."""
    rng = np.random.default_rng(5)
    given = rad_from_deg(np.array([10.0, -25.0, 140.0]))
    sigma = np.array([0.02, 0.01, 0.05, *rad_from_deg(np.array([0.5, 1.0, 2.0]))])
    n = 20000
    opk = given + rng.normal(size=(n, 3)) * sigma[3:]
    centre = CENTRE + rng.normal(size=(n, 3)) * sigma[:3]
    poses = pose_from_opk(opk[:, 0], opk[:, 1], opk[:, 2], centre)
    p, fam = _problem(poses[0], given, sigma)
    var = p.by_name["I1"]
    r = np.empty((n, 6))
    for i in range(n):
        p.full[var.offset:var.offset + var.size] = poses[i]
        r[i] = fam.evaluate(p, jacobians=False).residual[0]
    cov = np.cov(r.T)
    assert np.max(np.abs(np.diag(cov) - 1.0)) < 0.05
    assert np.max(np.abs(cov - np.diag(np.diag(cov)))) < 0.05


def test_the_given_angles_round_trip_and_a_gimbal_lock_is_refused():
    given = rad_from_deg(np.array([3.0, 40.0, -100.0]))
    p, fam = _problem(pose_from_opk(*given, CENTRE), given, [0.01] * 3 + [1e-3] * 3)
    assert np.max(np.abs(fam.evaluate(p).raw)) < 1e-12
    assert np.allclose(opk_from_pose(pose_from_opk(*given, CENTRE))[:3], given)
    with pytest.raises(InputError, match=r"phi = 90 deg is a gimbal lock.*leave its sigmas empty"):
        PosePrior("I1", CENTRE, rad_from_deg(np.array([0.0, 90.0, 0.0])), [0.01] * 3 + [1e-3] * 3)
    PosePrior("I1", CENTRE, rad_from_deg(np.array([0.0, 90.0, 0.0])), [0.01] * 3 + [np.nan] * 3)  # centre only: fine
    with pytest.raises(InputError, match="at least one given"):
        PosePrior("I1", CENTRE, given, [np.nan] * 6)
