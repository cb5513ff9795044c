"""Every script in examples/ runs (its main() with defaults) and reaches its stated result."""

import numpy as np
from scripts import EXAMPLES, load_script


def load(name):
    return load_script(EXAMPLES / f"{name}.py", name)


def test_single_station_calibration_recovers_the_truth():
    out = load("single_station_calibration").main(verbose=False)
    assert out["result"].converged
    assert out["max_normalised_error"] < 4.0
    assert np.isfinite(out["result"].sigma0)


def test_starting_values_reach_the_global_minimum_of_random_instruments():
    out = load("starting_values_success").main(trials=2, seed=5, verbose=False)
    for kind in ("pan-tilt", "theodolite"):
        assert out[kind]["success"] == 2, out[kind]["rows"]


def test_a_head_upside_down_or_on_its_side_is_calibrated():
    """tilt_y = 180 deg (hanging) and tilt_x = 90 deg (on a wall) from a project without starting values:
    the station's rotation within a few hundred arcseconds (1 px is 340" here) and its position within a
    few mm, as upright; a solve left at level would be off by 90-180 deg."""
    out = load("mounted_head").main(verbose=False)
    assert set(out) == {"upright", "upside down", "on its side"}
    for name, r in out.items():
        assert r["converged"], name
        assert 0.7 < r["sigma0"] < 1.3, (name, r["sigma0"])
        assert r["rotation_error_arcsec"] < 600.0, (name, r["rotation_error_arcsec"])
        assert r["position_error_mm"] < 10.0, (name, r["position_error_mm"])


def test_coded_target_images_in_a_project_file_calibrate_to_the_truth():
    """Five rendered ChArUco images named in a coded-image entry: detected, oriented and solved, every pose,
    corner and the focal length within 4 sigma of the truth."""
    out = load("coded_targets").main(verbose=False)
    assert out["converged"] and out["rows"] == 120
    assert 0.2 < out["sigma0"] < 1.2
    assert out["max_normalised_error"] < 4.0
    assert out["point_error_mm"] < 0.2
