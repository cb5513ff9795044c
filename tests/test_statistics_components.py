"""Variance components recover a wrong a-priori sigma; confidence ellipses have their coverage."""

import numpy as np
import pytest
import scipy.stats
from test_statistics_tests import SIG_D, network  # noqa: E402  (same directory)

from theograph.errors import InputError
from theograph.reweighting import variance_components
from theograph.solver import solve
from theograph.statistics import confidence_ellipse, point_confidence


def test_wrong_a_priori_sigma_is_recovered():
    # distances are really 2.5x noisier than assumed, directions 0.7x
    comps = []
    for seed in range(2):
        p = network(seed=10 + seed, sigma_scale=(2.5, 0.7), repeat=6)
        vc = variance_components(p)
        assert vc.converged and vc.iterations < 30
        comps.append([vc.sigma_factor("distance"), vc.sigma_factor("direction")])
        assert np.isclose(vc.redundancy["distance"] + vc.redundancy["direction"], vc.result.dof, atol=1e-6)
        # re-weighted result has a variance factor of 1
        assert np.isclose(vc.result.variance_factor, 1.0, atol=1e-3)
        # the problem got its original families back
        assert [f.name for f in p.families if f.group != "priors"] == ["distances", "directions"]
        assert type(p.families[0]).__name__ == "HorizontalDistances"
    mean = np.mean(comps, axis=0)
    # each group has a redundancy of ~100 per network: sigma factors to about 5 %
    assert abs(mean[0] / 2.5 - 1) < 0.12 and abs(mean[1] / 0.7 - 1) < 0.12, comps
    assert "distance" in vc.text()


def test_components_of_correct_sigmas_stay_near_one():
    vc = variance_components(network(seed=3, repeat=4))
    assert abs(vc.sigma_factor("distance") - 1) < 0.15 and abs(vc.sigma_factor("direction") - 1) < 0.15
    with pytest.raises(InputError, match="unknown groups"):
        variance_components(network(seed=3), groups=["pixels"])


def test_confidence_ellipse_axes_and_coverage():
    cov = np.array([[4.0, 1.2], [1.2, 1.0]]) * 1e-6
    e = confidence_ellipse(cov, 0.95)
    ev = np.sort(np.linalg.eigvalsh(cov))[::-1]
    k = scipy.stats.chi2.ppf(0.95, 2)
    assert np.allclose(e.semi_axes, np.sqrt(k * ev))
    assert np.isclose(np.hypot(*e.axes[:, 0]), 1) and abs(e.axes[:, 0] @ e.axes[:, 1]) < 1e-12
    rng = np.random.default_rng(0)
    samples = rng.multivariate_normal([0, 0], cov, 20000)
    frac = np.mean(e.contains(samples, cov))
    assert abs(frac - 0.95) < 0.006
    # major axis azimuth (clockwise from +y) of a covariance elongated towards +x is 90 degrees
    assert np.isclose(confidence_ellipse(np.diag([4.0, 1.0]), 0.5).azimuth, np.pi / 2)
    # ellipsoid, estimated variance: k F(k, dof) quantile
    c3 = np.diag([1.0, 2.0, 3.0])
    e3 = confidence_ellipse(c3, 0.99, dof=12, variance_factor=1.5)
    assert np.allclose(np.sort(e3.semi_axes), np.sqrt(3 * scipy.stats.f.ppf(0.99, 3, 12) * 1.5 * np.arange(1, 4)))
    with pytest.raises(InputError):
        confidence_ellipse(np.eye(4))


def test_point_confidence_from_a_result():
    res = solve(network(seed=4))
    e = point_confidence(res, "N2", "xy", 0.95)
    labels, c = res.covariance("N2")
    assert np.allclose(e.center, res.problem.value("N2")[:2])
    assert np.isclose(np.prod(e.semi_axes), scipy.stats.chi2.ppf(0.95, 2) * np.sqrt(np.linalg.det(c)))
    ea = point_confidence(res, "N2", "xy", 0.95, aposteriori=True)
    assert ea.scale > e.scale  # F quantile with finite dof is wider than chi-square
    assert SIG_D > 0
