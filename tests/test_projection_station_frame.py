"""The projection family's shortcut for adjustments that estimate only station frames (calibrated
instruments): the camera's pose in the station frame is made once, and must give the full model's numbers."""

import numpy as np
from test_model_instrument import random_instrument
from theograph.factors.projection import ProjectionFactors

from theograph.graph import Problem
from theograph.model import camera_parameters, project, station_parameters
from theograph.model.instrument import STATION_FRAME, project_from_station_frame, station_camera_pose
from theograph.model.parameters import N_STATION, STATION_INDEX
from theograph.simulate.ring import ring_network


def test_station_frame_projection_equals_the_full_model():
    rng = np.random.default_rng(21)
    frame = np.zeros(N_STATION, bool)
    frame[[STATION_INDEX[p] for p in STATION_FRAME]] = True
    for face_right in (False, True):
        st, cam, a, e, p = random_instrument(rng, 40, face_right=face_right)
        full = project(st, cam, a, e, p, station_columns=frame, reading_jacobian=False)
        R_sc, p_sc = station_camera_pose(st, a, e)
        fast = project_from_station_frame(st, cam, R_sc, p_sc, p, station_columns=frame)
        np.testing.assert_allclose(fast.uv, full.uv, rtol=0, atol=1e-9)
        for got, want in ((fast.d_station, full.d_station), (fast.d_point, full.d_point),
                          (fast.d_camera, full.d_camera)):
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())


def _problem(net, collimation=0.0):
    prob = Problem()
    for s in range(len(net.stations)):
        ps = station_parameters(dict(zip(station_parameters().names, net.stations[s])))
        ps["collimation"] = collimation
        ps["mount_yaw"] = 0.01
        ps.fix(*ps.names).free(*STATION_FRAME)
        prob.add_station(f"S{s}", ps)
    cam = camera_parameters(dict(zip(camera_parameters().names, net.camera)))
    cam.fix(*cam.names).free("focal_px", "cx_px")
    prob.add_camera("cam", cam)
    names = [f"P{j}" for j in range(len(net.points))]
    prob.add_points(names, net.points)
    fam = prob.add_family(ProjectionFactors([f"S{s}" for s in net.station], "cam", [names[j] for j in net.point],
                                            net.a, net.e, net.uv, net.sigma_px))
    return prob, fam


def test_family_shortcut_follows_changes_of_the_fixed_parameters():
    net = ring_network(400, seed=2)
    prob, fam = _problem(net)
    lin = fam.evaluate(prob)
    assert fam._station_camera_cache is not None  # the shortcut was taken
    for collimation in (0.0, 2e-3):
        for v in prob.variables:
            if v.kind == "station":
                v.params["collimation"] = collimation
                prob.value(v)[STATION_INDEX["collimation"]] = collimation
        lin = fam.evaluate(prob)
        st, cam, pt, _ = fam.indices(prob)
        ref = project(prob.gather(st, N_STATION), prob.gather(cam, 9), net.a, net.e, prob.gather(pt, 3))
        np.testing.assert_allclose(lin.raw, ref.uv - net.uv, rtol=0, atol=1e-9)
        frame = [STATION_INDEX[p] for p in STATION_FRAME]
        W = 1.0 / net.sigma_px
        np.testing.assert_allclose(lin.slots[0][1][:, :, frame], ref.d_station[:, :, frame] * W, rtol=1e-9,
                                   atol=1e-9 * np.abs(ref.d_station).max())
