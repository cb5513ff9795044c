"""Document 000's residual as a factor family: its LM run in the graph equals the baseline's own LM."""

import numpy as np
import pytest

from theograph.documents.doc000.baseline import PARAM_NAMES, calibrate_doc000, initial_values_doc000
from theograph.documents.doc000.family import (
    Doc000Residuals,
    add_doc000_parameters,
    doc000_params_from_result,
    doc000_problem,
)
from theograph.documents.doc000.scenario import QuasiConcentricScenarioSettings, make_quasi_concentric_scenario
from theograph.errors import InputError
from theograph.graph import Problem
from theograph.solver import SolverSettings, solve


@pytest.mark.parametrize("seed,fixed", [(3, ()), (4, ("k",))])
def test_graph_lm_equals_document_lm(seed, fixed):
    s = QuasiConcentricScenarioSettings(focal_init_sigma_px=2000.0, centre_noise_mm=50.0, object_noise_mm=5.0)
    sc = make_quasi_concentric_scenario(s, rng=seed)
    obs = sc.observations()
    cal = calibrate_doc000(obs, sc.o_c_given, sc.f_init, fixed=fixed)
    init, _ = initial_values_doc000(obs, sc.f_init, sc.o_c_given)
    problem = doc000_problem(obs, init, fixed=fixed, sigma_px=0.3)
    res = solve(problem, SolverSettings())
    assert res.converged
    est = doc000_params_from_result(res)
    # Both stop on their own tolerances: the same minimum to a thousandth of a standard deviation.
    sigma = np.sqrt(np.diag(cal.refinement.covariance))
    free_mask = sigma > 0
    assert np.all(np.abs(est.as_vector() - cal.params.as_vector())[free_mask] < 1e-3 * sigma[free_mask])
    assert np.all(est.as_vector()[~free_mask] == cal.params.as_vector()[~free_mask])
    # The a-posteriori covariance (scaled by the variance factor) is the baseline's sigma0^2 (J^T J)^-1.
    labels, c = res.covariance("doc000", scaled=True)
    free = [i for i, n in enumerate(PARAM_NAMES) if n not in fixed]
    assert labels == tuple(f"doc000.{PARAM_NAMES[i]}" for i in free)
    ref = cal.refinement.covariance[np.ix_(free, free)]
    assert np.allclose(c, ref, rtol=1e-4, atol=0)
    # Eq (33) per family.
    ang = res.family("doc000 images").angular_arcsec
    assert np.sqrt(np.mean(ang[:, 0] ** 2)) == pytest.approx(cal.reproj_rms_x_arcsec, rel=1e-6)


def test_bad_inputs():
    sc = make_quasi_concentric_scenario(rng=1)
    with pytest.raises(InputError, match="unknown document 000 parameters"):
        add_doc000_parameters(Problem(), "p", sc.truth, fixed=("focal",))
    with pytest.raises(InputError, match="Doc000Observations"):
        Doc000Residuals("p", {"uv": 1})
    problem = Problem()
    problem.add_vector("v", np.zeros(3))
    fam = Doc000Residuals("v", sc.observations())
    with pytest.raises(InputError, match="must have 9 components"):
        fam.evaluate(problem)
