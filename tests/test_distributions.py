"""The tests' distribution functions equal scipy.stats' (which calls the same special functions)."""

import numpy as np
import pytest
import scipy.stats

from theograph import distributions as D

P = np.array([1e-6, 0.005, 0.025, 0.1, 0.5, 0.8, 0.975, 0.999])


def test_normal_quantile():
    np.testing.assert_allclose(D.normal_quantile(P), scipy.stats.norm.ppf(P), rtol=1e-14)


@pytest.mark.parametrize("dof", [1, 2, 3, 7, 50, 1000])
def test_chi_square(dof):
    np.testing.assert_allclose(D.chi2_quantile(P, dof), scipy.stats.chi2.ppf(P, dof), rtol=1e-13)
    x = scipy.stats.chi2.ppf(P, dof)
    np.testing.assert_allclose(D.chi2_cdf(x, dof), P, rtol=1e-10)


@pytest.mark.parametrize("dof", [1, 4, 30, 500])
def test_t_and_f(dof):
    np.testing.assert_allclose(D.t_quantile(P, dof), scipy.stats.t.ppf(P, dof), rtol=1e-13)
    for k in (1, 2, 3):
        np.testing.assert_allclose(D.f_quantile(P, k, dof), scipy.stats.f.ppf(P, k, dof), rtol=1e-13)


def test_known_values():
    assert D.normal_quantile(0.975) == pytest.approx(1.959963984540054, rel=1e-15)
    assert D.chi2_quantile(0.95, 2) == pytest.approx(-2 * np.log(0.05), rel=1e-14)
