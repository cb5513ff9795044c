"""``theograph diff``: two simulated calibrations of one instrument agree by the chi-square test; a camera mount
turned by 30" is detected and shows in the direction map; bad input gives one line and exit code 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_solver import calibration_problem

from theograph.calibration_diff import chi_square, diff_calibrations
from theograph.cli import main
from theograph.model.instrument import project as model_project
from theograph.results import result_to_dict, write_json_atomic
from theograph.simulate.single_station import single_station
from theograph.solver import SolverSettings, solve
from theograph.units import rad_from_arcsec

PROJECT = {"name": "diff test", "cameras": {"C1": {"distortion": "brown", "width_px": 1280, "height_px": 1024}}}
YAW_ARCSEC = 30.0


def _calibrate(path, seed: int, yaw_arcsec: float = 0.0):
    """A calibration of the single-station instrument from images with noise draw ``seed``, the camera
    turned on its mount by ``yaw_arcsec`` from the common truth."""
    sc = single_station(seed=0, face_right=True, sigma_px=0.1, camera={"focal_px": 2500.0, "k1": -0.1}, n_points=16)
    if yaw_arcsec:
        sc.mount["mount_yaw"] = sc.mount["mount_yaw"] + rad_from_arcsec(yaw_arcsec)
        n = len(sc.a)
        sc.uv_true = model_project(np.tile(sc.station.values, (n, 1)), np.tile(sc.mount.values, (n, 1)),
                                   np.tile(sc.camera.values, (n, 1)), sc.a, sc.e, sc.points[sc.point], "brown").uv
    sc.uv = sc.uv_true + np.random.default_rng(seed).normal(0.0, sc.sigma_px, sc.uv_true.shape)
    res = solve(calibration_problem(sc), SolverSettings(check_observability=False))
    return write_json_atomic(path, result_to_dict(res, PROJECT, observations=False))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("diff")
    return (_calibrate(d / "a.json", 1), _calibrate(d / "b.json", 2), _calibrate(d / "turned.json", 3, YAW_ARCSEC))


def _yaw_signature(d) -> float:
    """Half the face-left minus face-right median horizontal direction difference over the pointings (arcsec):
    a camera turned on its mount moves directions one way in face left, the other in face right."""
    m = d.maps["S1/C1"]["pointings"]
    return 0.5 * (np.median(m["left"]["horizontal_arcsec"]) - np.median(m["right"]["horizontal_arcsec"]))


def test_same_instrument_is_consistent_and_a_turned_mount_is_detected(files):
    a, b, turned = files
    same = diff_calibrations(a, b)
    assert same.dof == 11 and same.p_value > 0.05 and same.consistent
    assert abs(_yaw_signature(same)) < 8.0
    changed = diff_calibrations(a, turned)
    assert changed.p_value < 1e-6 and changed.consistent is False
    assert abs(_yaw_signature(changed) - YAW_ARCSEC) < 8.0
    # the map says the change is more than the calibrations' uncertainty explains
    ratio = lambda d: np.median(d.maps["S1/C1"]["pointings"]["left"]["ratio"])  # noqa: E731
    assert ratio(changed) > ratio(same) + 0.5


def test_chi_square_uses_the_rank_of_a_singular_covariance():
    C = np.array([[1.0, 1.0], [1.0, 1.0]])  # only the sum is known
    chi2, dof, singular = chi_square(np.array([1.0, 1.0]), C)
    assert dof == 1 and singular and chi2 == pytest.approx(1.0)


def test_cli_text_json_and_html(files, tmp_path, capsys):
    a, b, turned = files
    page = tmp_path / "diff.html"
    assert main(["diff", str(a), str(turned), "--html", str(page), "-q"]) == 0
    out = capsys.readouterr().out
    assert "NOT consistent" in out and "S1/C1.mount_yaw" in out and "arcsec" in out and "px" in out
    html = page.read_text()
    assert "<title>Calibration difference: a.json vs turned.json</title>" in html and "sigma-grid" in html
    assert main(["diff", str(a), str(b), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and doc["chi2_test"]["dof"] == 11 and doc["chi2_test"]["consistent_at_5_percent"]
    yaw = next(p for p in doc["parameters"] if p["label"] == "S1/C1.mount_yaw")
    assert yaw["unit"] == "arcsec" and yaw["sigma_difference"] > 0
    grid = doc["maps"]["S1/C1"]["image"]["left"]["difference_arcsec"]
    assert np.array(grid).shape == (7, 9)


def test_cli_bad_input_is_exit_2(files, tmp_path, capsys):
    a, _, _ = files
    cases = {"missing": tmp_path / "nothing.json"}
    (tmp_path / "project.toml").write_text("[project]\n")
    cases["not a result"] = tmp_path / "project.toml"
    other = json.loads(a.read_text())
    other["stations"] = {"T9": other["stations"].pop("S1")}
    other["mounts"], other["cameras"], other["covariance"] = {}, {}, {}
    other.pop("joint_covariance", None)
    (tmp_path / "other.json").write_text(json.dumps(other))
    cases["other instrument"] = tmp_path / "other.json"
    for what, path in cases.items():
        assert main(["diff", str(a), str(path), "--html", str(tmp_path / f"{what}.html"), "-q"]) == 2, what
        err = capsys.readouterr().err
        assert err.startswith("theograph: error:") and "Traceback" not in err and err.count("\n") == 1, err
        assert str(path.name) in err or "in common" in err, err
        assert not (tmp_path / f"{what}.html").exists()


def test_a_missing_covariance_is_noted_and_no_test_is_made(files, tmp_path, capsys):
    a, b, _ = files
    data = json.loads(b.read_text())
    data.pop("joint_covariance")
    data["covariance"] = {}
    for entry in data["cameras"]["C1"]["parameters"].values():
        entry["sigma"] = None
    (tmp_path / "bare.json").write_text(json.dumps(data))
    d = diff_calibrations(a, tmp_path / "bare.json")
    assert d.chi2 is None and d.p_value is None
    text = " ".join(d.notes)
    assert "no joint covariance" in text and "no chi-square test" in text and "C1.focal_px" in text
    assert main(["diff", str(a), str(tmp_path / "bare.json"), "--html", str(tmp_path / "bare.html"), "-q"]) == 0
    assert "No chi-square test" in (tmp_path / "bare.html").read_text()
    out = capsys.readouterr().out
    assert "Note: " in out and "n/a" in out
