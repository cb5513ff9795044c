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


@pytest.mark.parametrize("dof", [1e4, 1e5, 1e6])
def test_many_degrees_of_freedom(dof):
    # the global and outlier tests of a large network: t within a few 1e-12 (see theograph.distributions);
    # scipy's chi-square quantile itself is off by 5e-12 at 1e6 and p = 1e-6, the round trip is not
    np.testing.assert_allclose(D.t_quantile(P, dof), scipy.stats.t.ppf(P, dof), rtol=5e-12)
    np.testing.assert_allclose(D.chi2_quantile(P, dof), scipy.stats.chi2.ppf(P, dof), rtol=1e-11)
    np.testing.assert_allclose(D.chi2_cdf(D.chi2_quantile(P, dof), dof), P, rtol=1e-12)


def test_t_closed_forms_near_the_median():
    # one and two degrees of freedom have closed forms; scipy's t quantile is off by up to 1e-9 near p = 1/2
    p = np.array([1e-9, 0.3, 0.4999, 0.49999999, 0.5, 0.50000001, 0.5001, 0.7, 0.999])
    cauchy = np.where(p < 0.25, -1 / np.tan(np.pi * p),  # each form where its argument is exact
                      np.where(p > 0.75, 1 / np.tan(np.pi * (1 - p)), np.tan(np.pi * (p - 0.5))))
    np.testing.assert_allclose(D.t_quantile(p, 1), cauchy, rtol=1e-14, atol=0)
    np.testing.assert_allclose(D.t_quantile(p, 2), (2 * p - 1) / np.sqrt(2 * p * (1 - p)), rtol=5e-15, atol=0)


def test_scalars_give_floats_and_arrays_arrays():
    assert type(D.chi2_quantile(0.95, np.int64(3))) is float
    assert type(D.t_quantile(np.float64(0.975), 10)) is float
    assert D.normal_quantile(np.full((2, 3), 0.5)).shape == (2, 3)
    assert D.chi2_quantile(0.0, 3) == 0.0 and D.chi2_quantile(1.0, 3) == np.inf
    assert D.t_quantile(0.0, 3) == -np.inf and D.t_quantile(1.0, 3) == np.inf
