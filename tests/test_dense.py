"""theograph.dense against scipy's LAPACK (potrf, trtri, pocon), and the dense covariances of a small
network GTSAM solves against GTSAM's Bayes tree."""

import sys

import numpy as np
import pytest
import scipy.linalg

from theograph import dense


def _spd(n, seed, cond=1e6):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * np.geomspace(1.0, 1.0 / cond, n)) @ Q.T


@pytest.fixture(params=["scipy loaded", "numpy only"])
def path(request, monkeypatch):
    """dense uses LAPACK through scipy only where scipy.linalg is loaded already: both ways."""
    if request.param == "numpy only":
        monkeypatch.delitem(sys.modules, "scipy.linalg")
    return request.param


@pytest.mark.parametrize("n", [1, 2, 64, 65, 130, 301])
def test_inverse_and_condition_estimate_are_lapacks(n, path):
    H = _spd(n, n)
    L_inv = dense.cholesky_inverse(H)
    c, info = scipy.linalg.lapack.dpotrf(H, lower=0, clean=1)
    u_inv, _ = scipy.linalg.lapack.dtrtri(c, lower=0)
    assert info == 0 and np.array_equal(L_inv, np.tril(L_inv))
    np.testing.assert_allclose(L_inv.T, np.triu(u_inv), rtol=0, atol=1e-9 * np.max(np.abs(u_inv)))
    np.testing.assert_allclose(L_inv.T @ L_inv @ H, np.eye(n), atol=1e-8)
    rcond, _ = scipy.linalg.lapack.dpocon(c, float(np.max(np.sum(np.abs(H), axis=0))))
    assert dense.rcond(H, L_inv) == pytest.approx(rcond, rel=1e-9)
    exact = 1.0 / (np.linalg.norm(H, 1) * np.linalg.norm(np.linalg.inv(H), 1))
    assert exact * (1 - 1e-9) <= dense.rcond(H, L_inv) <= 3 * exact  # a lower bound on ||H^-1||_1


def test_not_positive_definite_is_none(path):
    H = _spd(5, 1)
    H[2, 2] = -1.0
    assert dense.cholesky_inverse(H) is None


def test_a_small_networks_covariances_are_gtsams(tmp_path, monkeypatch):
    from theograph.bench.startup import network_text

    from theograph.covariances import Covariances
    from theograph.gama.build import adjust

    path = tmp_path / "network.gkf"
    path.write_text(network_text())
    res = adjust(path).result
    monkeypatch.setattr(Covariances, "SMALL", 0)  # GTSAM's Bayes tree
    ref = adjust(path).result
    assert res.covariances.dense is not None and ref.covariances.tree is not None
    assert res.marginals.keys() == ref.marginals.keys()
    for name, c in ref.marginals.items():
        np.testing.assert_allclose(res.marginals[name], c, rtol=1e-9, atol=1e-12 * np.max(np.abs(c)))
    keys = [res.problem[n].key for n in ("P10", "P11", "P30")]
    np.testing.assert_allclose(res.covariances.joint(keys), ref.covariances.joint(keys), rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(ref.covariances.joint(keys))))
