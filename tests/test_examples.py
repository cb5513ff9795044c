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
