"""A recording of the single-station calibration example, read back with rerun's own reader.

Checked against numbers that do not come from the visualisation: the solver's estimates, covariances,
residuals and iteration log, the documented frame conventions, and OpenCV's projection of the points
through the recorded camera poses and intrinsics.
"""

import re

import cv2
import numpy as np
import pytest
from scripts import EXAMPLES, load_script
from theograph.viz import observations_section, read_recording, record
from theograph.viz.geometry import confidence_scale

from theograph.model import camera_pose
from theograph.results import save_result
from theograph.rotations import direction_from_angles

EXAMPLE = EXAMPLES / "single_station_calibration.py"
F32 = dict(rtol=2e-6, atol=2e-5)  # rerun stores positions as float32


@pytest.fixture(scope="module")
def solved():
    mod = load_script(EXAMPLE, "single_station_calibration")
    scenario = mod.single_station(seed=3, face_right=True)  # what main(seed=3) simulates
    return mod.main(seed=3, verbose=False)["result"], scenario


@pytest.fixture(scope="module")
def rec(solved, tmp_path_factory):
    result, scenario = solved
    path = record(result, tmp_path_factory.mktemp("viz") / "single.rrd",
                  image_size_px=(scenario.width, scenario.height))
    return read_recording(path)


def _station_vector(result):
    return result.problem.value("S1").copy()


def test_world_holds_one_station_at_its_estimate(solved, rec):
    result, _ = solved
    assert [e for e in rec.entities("/world/stations/") if e.count("/") == 3] == ["/world/stations/S1"]
    p = rec.values("/world/stations/S1", "Points3D:positions")
    assert np.allclose(p, [[result.estimate("S1.x"), result.estimate("S1.y"), result.estimate("S1.z")]], **F32)
    # station axes: y towards the circle zero, at world azimuth `orientation` (docs/conventions.md); z up
    v = rec.values("/world/stations/S1/axes", "Arrows3D:vectors")
    L = np.linalg.norm(v, axis=1)
    assert np.allclose(L, L[0], rtol=1e-6)
    axes = v / L[:, None]
    assert np.allclose(axes[1], direction_from_angles(result.estimate("S1.orientation"), 0.0), atol=1e-6)
    assert np.allclose(axes[2], [0, 0, 1], atol=1e-6)
    assert np.allclose(np.cross(axes[0], axes[1]), axes[2], atol=1e-6)  # right-handed
    assert rec.values("/world", "ViewCoordinates:xyz").size == 3


def test_station_ellipsoid_has_the_expected_half_sizes(solved, rec):
    result, _ = solved
    labels, cov = result.covariance("S1")
    i = [labels.index(f"S1.{c}") for c in "xyz"]
    c3 = cov[np.ix_(i, i)]
    expected = np.sqrt(7.8147) * np.sqrt(np.linalg.eigvalsh(c3))  # 95 %, chi-square 3 dof
    half = rec.values("/world/stations/S1/ellipsoid", "Ellipsoids3D:half_sizes")[0]
    assert np.allclose(np.sort(half), expected, rtol=1e-4)
    assert np.allclose(rec.values("/world/stations/S1/ellipsoid", "Ellipsoids3D:centers"),
                       rec.values("/world/stations/S1", "Points3D:positions"))


def _images(rec):
    return sorted(e for e in rec.entities("/world/images/S1/") if e.count("/") == 4)


def test_one_frustum_per_image_at_its_encoder_pose(solved, rec):
    result, scenario = solved
    images = _images(rec)
    assert len(images) == len(scenario.a) == 90  # every observation is its own image here
    cam = result.problem.value("C1")
    f, cx, cy = cam[0], cam[2], cam[3]
    st = _station_vector(result)
    mt = result.problem.value("S1/C1")
    R_all, p_all = camera_pose(np.repeat(st[None], len(scenario.a), 0), np.repeat(mt[None], len(scenario.a), 0),
                               scenario.a, scenario.e)
    for k, ent in enumerate(images):
        K = rec.matrix3(ent, "Pinhole:image_from_camera")
        assert np.allclose(K, [[f, 0, cx], [0, f, cy], [0, 0, 1]], rtol=1e-6)
        assert np.allclose(rec.values(ent, "Pinhole:resolution"), [[1280, 1024]])
        # images are numbered in observation order here: image k holds observation k
        assert np.allclose(rec.matrix3(ent, "Transform3D:mat3x3"), R_all[k], atol=1e-6)
        assert np.allclose(rec.values(ent, "Transform3D:translation")[0], p_all[k], **F32)


def test_reprojections_match_the_solver_and_opencv(solved, rec):
    """Observed points are the measured pixels; reprojected ones the solver's (observed + residual) and
    OpenCV's projection of the control point through the recorded pose, intrinsics and k1."""
    result, scenario = solved
    raw = result.family("images").raw
    cam = result.problem.value("C1")
    dist = np.array([cam[4], cam[5], cam[6], cam[7], cam[8]])  # k1 k2 p1 p2 k3
    for k, ent in enumerate(_images(rec)):
        obs = rec.values(f"{ent}/observed", "Points2D:positions")[0]
        rep = rec.values(f"{ent}/reprojected", "Points2D:positions")[0]
        assert np.allclose(obs, scenario.uv[k], rtol=1e-6)
        assert np.allclose(rep, scenario.uv[k] + raw[k], atol=2e-3)
        R = rec.matrix3(ent, "Transform3D:mat3x3").astype(float)
        t = rec.values(ent, "Transform3D:translation")[0].astype(float)
        # recorded in float32: recompute from the exact pose to compare at 1e-3 px
        R64, t64 = camera_pose(_station_vector(result)[None], result.problem.value("S1/C1")[None], scenario.a[k:k + 1],
                               scenario.e[k:k + 1])
        assert np.allclose(R, R64[0], atol=1e-6) and np.allclose(t, t64[0], atol=1e-4)
        X = scenario.points[scenario.point[k]]
        rvec, _ = cv2.Rodrigues(R64[0].T)
        uv_cv, _ = cv2.projectPoints(X[None], rvec, -R64[0].T @ t64[0], rec.matrix3(ent, "Pinhole:image_from_camera")
                                     .astype(float), dist)
        assert np.allclose(rep, uv_cv[0, 0], atol=2e-3)


def test_residual_arrows_are_magnified_by_the_stated_factor(solved, rec):
    result, scenario = solved
    text = rec.rows("/summary", "TextDocument:text")[-1][0]
    scale = float(re.search(r"magnified x ([0-9.e+]+)", text).group(1))
    raw = result.family("images").raw
    rms = np.sqrt(np.mean(np.sum(raw**2, axis=1)))
    assert scale in (1, 2, 5, 10, 20, 50, 100, 200, 500) and 0.012 < scale * rms / 1280 <= 0.03
    v = rec.values("/sensor/C1/residuals", "Arrows2D:vectors")
    o = rec.values("/sensor/C1/residuals", "Arrows2D:origins")
    assert np.allclose(o, scenario.uv, rtol=1e-6)
    assert np.allclose(v, scale * raw, atol=2e-3 * scale)
    assert all(f"x {scale:g}" in lab for lab in rec.values("/sensor/C1/residuals", "Arrows2D:labels"))


def test_faces_are_coloured(solved, rec):
    _, scenario = solved
    from theograph.viz import colors as C

    right = scenario.face == "right"
    obs_rgb = rec.rgb("/sensor/C1/observed", "Points2D:colors")
    assert np.all(obs_rgb[right] == C.FACE_RIGHT) and np.all(obs_rgb[~right] == C.FACE_LEFT)
    frusta = np.array([rec.rgb(e, "Pinhole:color")[0] for e in _images(rec)])
    assert np.sum(np.all(frusta == C.FACE_RIGHT, axis=1)) == right.sum() == 45


def test_convergence_series(solved, rec):
    result, _ = solved
    cost = rec.series("/convergence/adjustment/cost")
    expected = [result.cost_initial] + [it.cost for it in result.iterations]
    assert np.allclose(cost, expected, rtol=1e-12)
    # a rejected trial step shares its iteration number with the accepted one that follows
    assert rec.times("/convergence/adjustment/cost", "iteration") == [0] + [it.iteration for it in result.iterations]
    assert result.iterations[-1].iteration == len({it.iteration for it in result.iterations})
    vf = rec.series("/convergence/adjustment/variance_factor")
    assert vf[-1] == pytest.approx(result.variance_factor, rel=1e-9)  # least squares: 2 cost / dof
    assert np.all(np.diff(cost) <= 0)  # LM only accepts decreasing steps


def test_from_a_result_file_with_and_without_observations(solved, rec, tmp_path):
    result, scenario = solved
    with_obs = save_result(result, tmp_path / "with.json",
                           extra={"observations": observations_section(result.problem,
                                                                       {"C1": (scenario.width, scenario.height)})})
    again = read_recording(record(with_obs, tmp_path / "with.rrd"))
    assert _images(again) == _images(rec)
    for ent in ("/sensor/C1/observed", "/sensor/C1/reprojected", "/world/stations/S1/ellipsoid"):
        col = [c for c in rec.components(ent) if c.endswith(("positions", "half_sizes"))][0]
        assert np.allclose(again.values(ent, col), rec.values(ent, col))
    bare = read_recording(record(save_result(result, tmp_path / "bare.json", observations=False), tmp_path / "bare.rrd",
                                 confidence=0.99))
    assert bare.entities("/world/images") == [] and bare.entities("/sensor") == []
    assert "no observations" in bare.rows("/summary", "TextDocument:text")[-1][0]
    # same station, bigger ellipsoid: the 99 % one is sqrt(chi2(0.99)/chi2(0.95)) times the 95 % one
    ratio = (bare.values("/world/stations/S1/ellipsoid", "Ellipsoids3D:half_sizes")
             / rec.values("/world/stations/S1/ellipsoid", "Ellipsoids3D:half_sizes"))
    assert np.allclose(ratio, confidence_scale(0.99) / confidence_scale(0.95), rtol=1e-5)
