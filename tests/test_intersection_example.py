"""The intersection example runs and its Monte-Carlo checks come out as stated."""

from scripts import EXAMPLES, load_script

EXAMPLE = EXAMPLES / "intersection_trajectory.py"


def test_intersection_example_monte_carlo():
    mod = load_script(EXAMPLE, "intersection_trajectory")
    out = mod.main(verbose=False, n_epochs=200, n_draws=40, n_repeat=1500)
    assert 0.85 < out["variance_ratio_measurement"] < 1.15
    assert 0.75 < out["variance_ratio_calibration"] < 1.3
    assert 0.91 < out["coverage_propagate"] < 0.985
    assert out["coverage_neglect"] < 0.85
    assert out["sigma_propagate_mm"] > out["sigma_neglect_mm"]
