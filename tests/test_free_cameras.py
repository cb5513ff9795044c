"""Free cameras: pose conventions, starting values from the images alone, and a graph mixing free images with
theodolite-camera images of the same points."""

import cv2
import numpy as np
import pytest

from theograph.errors import FileFormatError
from theograph.model import camera_parameters
from theograph.model.free_camera import (
    canonical_rotation_vector,
    opencv_from_pose,
    opk_from_pose,
    opk_jacobian_rotation_vector,
    pose_from_opencv,
    pose_from_opk,
    pose_matrices,
    project_free,
)
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.project.truth import read_truth, truth_errors
from theograph.simulate.close_range import close_range_scene, write_close_range
from theograph.starting.bundle import bundle_start, similarity_3d

RNG = np.random.default_rng(5)


def test_free_projection_equals_opencv_and_the_conventions_convert_both_ways():
    rvec, tvec = RNG.normal(size=3), np.array([0.2, -0.1, 4.0])
    pose = pose_from_opencv(rvec, tvec)
    back = opencv_from_pose(pose)
    np.testing.assert_allclose(back[0], rvec, atol=1e-12)
    np.testing.assert_allclose(back[1], tvec, atol=1e-12)
    cam = camera_parameters({"focal_px": 2400.0, "cx_px": 1000.0, "cy_px": 750.0, "k1": -0.1, "k2": 0.04,
                             "p1": 1e-3, "p2": -5e-4, "k3": 0.01})
    X = RNG.normal(size=(20, 3))
    uv = project_free(np.repeat(pose[None], 20, 0), np.repeat(cam.values[None], 20, 0), X).uv
    K = np.array([[2400.0, 0, 1000.0], [0, 2400.0, 750.0], [0, 0, 1]])
    ref = cv2.projectPoints(X, rvec, tvec, K, np.array([-0.1, 0.04, 1e-3, -5e-4, 0.01]))[0][:, 0]
    np.testing.assert_allclose(uv, ref, atol=1e-8)
    o, p, k, c = opk_from_pose(pose)
    np.testing.assert_allclose(pose_from_opk(o, p, k, c), pose, atol=1e-12)


def test_angles_and_the_short_vector_of_any_rotation_vector_have_derivatives_equal_to_central_differences():
    """The derivatives that carry a solved pose's covariance into omega, phi, kappa and into the rotation vector
    at most a half turn long (theograph.results), against central differences, for vectors shorter and longer
    than a half turn (additive updates can leave one there); the short vector is the same rotation, and one
    vector and the same vector a turn longer give the same angles' derivatives."""
    from theograph.rotations import exp_so3

    rng = np.random.default_rng(3)
    axis = rng.normal(size=(8, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    w = axis * np.array([0.3, 1.5, 2.8, 3.3, 4.0, 5.5, -2.0, 3.0])[:, None]
    c, D = canonical_rotation_vector(w)
    assert np.all(np.linalg.norm(c, axis=1) <= np.pi + 1e-15)
    np.testing.assert_allclose(exp_so3(c), exp_so3(w), atol=1e-14)
    np.testing.assert_array_equal(c[np.linalg.norm(w, axis=1) <= np.pi], w[np.linalg.norm(w, axis=1) <= np.pi])
    B = opk_jacobian_rotation_vector(w)

    def angles(v):
        return np.stack(opk_from_pose(np.concatenate([np.zeros(v.shape), v], axis=-1))[:3], axis=-1)

    h = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        np.testing.assert_allclose(D[:, :, k], (canonical_rotation_vector(w + d)[0]
                                                - canonical_rotation_vector(w - d)[0]) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(B[:, :, k], (angles(w + d) - angles(w - d)) / (2 * h), atol=1e-8)
    longer = w - 2 * np.pi * axis  # the same rotation, a turn apart
    # a unit covariance of w is M M^T of the longer vector (one world-frame turn: D_longer d_longer = D dw);
    # the angles' covariance is the same from both
    M = np.linalg.solve(canonical_rotation_vector(longer)[1], D)
    B_longer = opk_jacobian_rotation_vector(longer)
    np.testing.assert_allclose(B_longer @ M @ np.swapaxes(B_longer @ M, 1, 2), B @ np.swapaxes(B, 1, 2),
                               rtol=1e-9, atol=1e-12)


def test_omega_phi_kappa_zero_is_a_nadir_image_with_image_x_along_world_x():
    R, c = pose_matrices(pose_from_opk(0.0, 0.0, 0.0, [1.0, 2.0, 100.0]))
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-15)  # the OpenCV optical axis looks down
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-15)   # image x (right) along world x
    # a small positive omega turns the camera about world x: the view tilts towards -y... (right-handed)
    R2, _ = pose_matrices(pose_from_opk(0.1, 0.0, 0.0, [0.0, 0.0, 0.0]))
    np.testing.assert_allclose(R2[:, 2], [0, np.sin(0.1), -np.cos(0.1)], atol=1e-15)


def test_images_alone_orient_every_image_up_to_a_similarity():
    sc = close_range_scene(seed=2, n_points=120, n_images=12, stations=0, bars=0)
    f = sc.free
    start = bundle_start(f.image, f.point, f.uv, sc.cameras["K1"][0].values)
    assert not start.unplaced and len(start.poses) == 12 and len(start.points) == 120
    names = list(start.points)
    s, R, t = similarity_3d(np.array([start.points[n] for n in names]), np.array([sc.point(n) for n in names]))
    err = [np.linalg.norm(s * R @ start.points[n] + t - sc.point(n)) for n in names]
    # lens distortion (up to ~40 px at the corners) is ignored in the start: centimetres on a 3 m object
    assert np.median(err) < 0.02 and max(err) < 0.1
    for name, pose in start.poses.items():
        R_wc, _ = pose_matrices(pose)
        R_true, _ = pose_matrices(sc.poses[name])
        angle = np.degrees(np.arccos(np.clip((np.trace((R @ R_wc).T @ R_true) - 1) / 2, -1, 1)))
        assert angle < 1.5, (name, angle)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    sc = close_range_scene(seed=4, n_points=100, n_images=12, pointings=6)
    d = tmp_path_factory.mktemp("mixed")
    project = write_close_range(sc, d, control={n: 0.001 for n in sc.point_names[:4]})
    return sc, d, solve_project(load_project(project))


def test_free_and_theodolite_images_in_one_graph_reach_the_truth(mixed):
    sc, d, solved = mixed
    res = solved.result
    assert res.converged and 0.8 < res.sigma0 < 1.2
    kinds = {f.kind for f in solved.built.problem.families}
    assert {"free-image", "image", "scale-bar"} <= kinds
    errors = truth_errors(solved.data, read_truth(d / "truth.json"))
    labels = {e.label.split(".")[0] for e in errors}
    assert set(sc.poses) <= labels and {"S1", "S2", "K1", "C1"} <= labels
    assert max(e.ratio for e in errors) < 4.5, errors[:3]
    pose = solved.data["poses"]["I01"]
    assert len(pose["omega_phi_kappa_deg"]) == 3 and len(pose["opencv"]["rvec_rad"]) == 3


def test_a_free_image_of_an_unknown_camera_is_named_by_file_line_and_field(mixed, tmp_path):
    _, d, _ = mixed
    for f in d.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    lines = (tmp_path / "free_images.csv").read_text().splitlines()
    lines[3] = lines[3].replace(",K1,", ",K9,")
    (tmp_path / "free_images.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match="K9") as err:
        load_project(tmp_path / "project.toml")
    assert err.value.line == 4 and err.value.field == "camera"


def test_the_3d_view_reprojects_each_free_image_through_its_own_cameras_lens():
    """One free-image record of two cameras of different lens models (Brown, fisheye) and parameters: the
    scene's reprojected pixels of each camera's rows are that camera's own projection (project_free with
    its model and parameters), the second camera's too."""
    from theograph.viz.scene import scene_from

    from theograph.model.free_camera import POSE_NAMES
    from theograph.results import OBSERVATIONS_SCHEMA

    model = {"K1": "brown", "K2": "fisheye"}
    lenses = {"K1": camera_parameters({"focal_px": 2400.0, "cx_px": 1000.0, "cy_px": 750.0, "k1": -0.1,
                                       "k2": 0.04, "p1": 1e-3}, "brown"),
              "K2": camera_parameters({"focal_px": 1500.0, "cx_px": 960.0, "cy_px": 600.0, "k1": 0.05,
                                       "k2": -0.01, "k3": 0.002}, "fisheye")}
    poses = {"I1": pose_from_opk(0.05, -0.1, 0.2, [0.3, -0.2, 6.0]),
             "I2": pose_from_opk(-0.1, 0.15, 1.0, [-0.4, 0.5, 5.0])}
    of_image = {"I1": "K1", "I2": "K2"}
    points = [f"P{k}" for k in range(8)]
    rng = np.random.default_rng(8)
    xyz = np.column_stack([rng.uniform(-1.5, 1.5, (8, 2)), rng.uniform(-0.3, 0.3, 8)])
    direct = {i: project_free(np.repeat(poses[i][None], 8, 0), np.repeat(lenses[c].values[None], 8, 0), xyz,
                              model[c], jacobians=False).uv for i, c in of_image.items()}
    image = [i for i in poses for _ in points]
    camera = [of_image[i] for i in image]
    uv = np.vstack([direct[i] for i in poses]) + 0.3
    data = {"stations": {}, "points": {n: {"xyz_m": x.tolist()} for n, x in zip(points, xyz)},
            "cameras": {c: {"distortion": model[c],
                            "parameters": {n: {"value": float(v)} for n, v in zip(p.names, p.values)}}
                        for c, p in lenses.items()},
            "poses": {i: {"parameters": {k: {"value": float(v)} for k, v in zip(POSE_NAMES, p)}}
                      for i, p in poses.items()},
            "observations": {"schema": OBSERVATIONS_SCHEMA, "families": [
                {"name": "free images", "kind": "free-image", "pose": image, "camera": camera,
                 "point": points * 2, "uv_px": uv.tolist()}]}}
    fi = scene_from(data).free_images
    assert list(fi.camera) == camera
    for i in poses:
        np.testing.assert_allclose(fi.uv_reprojected_px[fi.image == i], direct[i], atol=1e-9)
        np.testing.assert_allclose(fi.uv_observed_px[fi.image == i], direct[i] + 0.3, atol=1e-12)


def test_a_point_in_only_one_free_image_is_named_with_its_image_and_what_to_do(tmp_path):
    from theograph.errors import ObservabilityError
    from theograph.project.build import build_problem

    sc = close_range_scene(seed=4, n_points=100, n_images=12, stations=0, bars=1)
    write_close_range(sc, tmp_path)
    lines = (tmp_path / "free_images.csv").read_text().splitlines()
    rows = [k for k, line in enumerate(lines) if ",T007," in line]
    assert len(rows) >= 2
    kept = lines[rows[0]].split(",")[0]
    lines = [line for k, line in enumerate(lines) if k not in rows[1:]]
    (tmp_path / "free_images.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ObservabilityError) as err:
        build_problem(load_project(tmp_path / "project.toml"))
    message = str(err.value)
    assert f"'T007' (free_images.csv line {rows[0] + 1}) is seen in only 1 image ({kept})" in message
    assert "measure it in a second image or remove its rows" in message
    assert "station" not in message and "no line of sight" not in message and "more point(s)" not in message
    # two more such points: the error names the first in full and the others, so that one run shows them all
    for point in ("T011", "T012"):
        rows = [k for k, line in enumerate(lines) if f",{point}," in line]
        lines = [line for k, line in enumerate(lines) if k not in rows[1:]]
    (tmp_path / "free_images.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ObservabilityError) as err:
        build_problem(load_project(tmp_path / "project.toml"))
    assert "'T007'" in str(err.value) and "2 more point(s) are not located either: T011, T012" in str(err.value)


def test_a_point_in_two_free_images_that_do_not_place_it_is_not_told_to_find_a_second_image(tmp_path):
    """The words for a point whose free images' rays meet at too small an angle to place it (the build's
    message, called directly: such a geometry is hard to simulate)."""
    from theograph.errors import ObservabilityError
    from theograph.project.build import _cannot_locate

    sc = close_range_scene(seed=4, n_points=100, n_images=12, stations=0, bars=1)
    project = load_project(write_close_range(sc, tmp_path))
    lines = (tmp_path / "free_images.csv").read_text().splitlines()
    images = [line.split(",")[0] for line in lines if ",T007," in line]
    with pytest.raises(ObservabilityError) as err:
        _cannot_locate(project, project.observations, "T007", "no line of sight", None)
    message = str(err.value)
    assert f"is seen in {len(images)} images ({', '.join(images[:6])}" in message
    assert "rays meet at less than 2 deg" in message and "from another direction" in message
    assert "second image" not in message and "station" not in message
