"""Global test, redundancy numbers, Baarda's w, Pope's tau, MDB and its effect, on data with known answers."""

import numpy as np
import scipy.stats
from theograph.factors import geodetic as G

from theograph.datum import dense_jacobian
from theograph.graph import Problem
from theograph.solver import SolverSettings, solve
from theograph.statistics import delta0, global_test, mdb_effect, observation_statistics, tau_critical

FIX = {"F1": (0, 0), "F2": (1000, 0), "F3": (500, 900)}
NEW = {f"N{i}": xy for i, xy in enumerate([(200, 300), (800, 250), (500, 500), (300, 700), (700, 650), (480, 150)])}
ALL = {**FIX, **NEW}
SIG_D, SIG_R = 2e-3, 3e-5


def network(seed=0, blunder=None, sigma_scale=(1.0, 1.0), repeat=1):
    """2-D network: distances between all pairs closer than 800 m, a direction set at every point.
    ``blunder``: (family, index, size) added to one observation; ``sigma_scale``: true noise / assumed;
    ``repeat``: every observation measured that many times."""
    rng = np.random.default_rng(seed)
    p = Problem()
    for n, (x, y) in ALL.items():
        v = p.add_point(n, [x + (rng.normal(0, 0.05) if n in NEW else 0), y + (rng.normal(0, 0.05) if n in NEW else 0), 0])
        v.mask[:] = [n in NEW, n in NEW, False]
    names = list(ALL)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]
             if np.hypot(*np.subtract(ALL[a], ALL[b])) < 800] * repeat
    d = np.array([np.hypot(*np.subtract(ALL[b], ALL[a])) for a, b in pairs])
    d_obs = d + rng.normal(0, SIG_D * sigma_scale[0], d.size)
    frm, to, sets, r_obs = [], [], [], []
    for n in names:
        p.add_vector(f"o_{n}", [0.0], labels=[f"o_{n}.orientation"], units=["rad"])
        for t in names:
            if t != n and np.hypot(*np.subtract(ALL[t], ALL[n])) < 800:
                dx, dy = np.subtract(ALL[t], ALL[n])
                for _ in range(repeat):
                    frm.append(n), to.append(t), sets.append(f"o_{n}")
                    r_obs.append(np.arctan2(dx, dy) + rng.normal(0, SIG_R * sigma_scale[1]))
    r_obs = np.array(r_obs)
    if blunder is not None:
        fam, i, size = blunder
        (d_obs if fam == "d" else r_obs)[i] += size
    p.add_family(G.HorizontalDistances([a for a, _ in pairs], [b for _, b in pairs], d_obs, SIG_D,
                                       name="distances", group="distance"))
    p.add_family(G.Directions(frm, to, sets, r_obs, SIG_R, name="directions", group="direction"))
    return p


def test_redundancy_numbers_equal_dense_hat_matrix_and_sum_to_dof():
    p = network()
    res = solve(p)
    st = observation_statistics(res, dense_limit=0)  # force the Bayes-tree path
    A = dense_jacobian(p, p.evaluate())
    H = A @ np.linalg.solve(A.T @ A, A.T)
    assert np.allclose(st.redundancy, 1 - np.diag(H), atol=1e-9)
    assert np.isclose(st.redundancy.sum(), res.dof, atol=1e-8)
    st_dense = observation_statistics(res)
    assert np.allclose(st_dense.redundancy, st.redundancy, atol=1e-9)
    assert np.allclose(st_dense.w, st.w, atol=1e-8)


def test_injected_blunder_is_found_by_w_and_tau():
    p = network(seed=1, blunder=("d", 7, 12 * SIG_D))
    res = solve(p)
    st = observation_statistics(res, alpha=0.001)
    worst = st.worst("w")
    assert st.family[worst] == "distances" and st.obs[worst] == 7
    assert abs(st.w[worst]) > st.critical_w
    assert st.worst("tau") == worst and abs(st.tau[worst]) > st.critical_tau
    assert not global_test(res).passed
    flagged = st.flagged("w")
    assert flagged[0] == worst
    # the clean network: nothing flagged at alpha = 0.001 and the global test passes
    clean = solve(network(seed=1))
    sc = observation_statistics(clean, alpha=0.001)
    assert sc.flagged("w").size == 0
    assert global_test(clean).passed


def test_w_test_is_standard_normal_under_h0():
    ws = []
    for seed in range(30):
        res = solve(network(seed=100 + seed))
        ws.append(observation_statistics(res).w)
    w = np.concatenate(ws)
    assert abs(np.mean(w)) < 0.05 and abs(np.std(w) - 1) < 0.05
    # a priori variance factor is right: the mean of s0^2 is 1
    vf = np.mean([solve(network(seed=200 + s)).variance_factor for s in range(20)])
    assert abs(vf - 1) < 0.12


def test_mdb_and_its_effect_match_a_re_solve_with_the_bias():
    p = network(seed=2)
    res = solve(p, SolverSettings(relative_tolerance=1e-14))
    st = observation_statistics(res, alpha=0.001, power=0.8)
    assert np.isclose(st.delta0, scipy.stats.norm.ppf(1 - 0.0005) + scipy.stats.norm.ppf(0.8))
    assert np.isclose(delta0(0.05, 0.8), 1.96 + 0.8416, atol=1e-3)
    row = int(np.flatnonzero(np.array(st.family) == "distances")[3])
    assert np.isclose(st.mdb[row], st.delta0 * SIG_D / np.sqrt(st.redundancy[row]))
    assert np.isclose(st.bnr[row], st.delta0 * np.sqrt((1 - st.redundancy[row]) / st.redundancy[row]))
    labels, dx = mdb_effect(res, st, row)
    x0 = p.get_estimate()
    biased = network(seed=2, blunder=("d", 3, st.mdb[row]))
    biased.set_estimate(x0)
    solve(biased, SolverSettings(relative_tolerance=1e-14))
    shift = biased.get_estimate() - x0
    assert np.allclose(dx, shift, atol=1e-4 * np.abs(shift).max())
    # the same through the sparse (Bayes tree) path
    _, dx2 = mdb_effect(res, st, row, dense_limit=0)
    assert np.allclose(dx2, dx, rtol=1e-6, atol=1e-12)


def test_tau_critical_value_and_global_test_bounds():
    # tau^2 / dof ~ Beta(1/2, (dof - 1)/2): the critical value has the right tail probability
    for dof, alpha in ((10, 0.05), (40, 0.001)):
        c = tau_critical(alpha, dof)
        assert np.isclose(1 - scipy.stats.beta.cdf(c * c / dof, 0.5, (dof - 1) / 2), alpha, rtol=1e-6)
    res = solve(network(seed=3))
    gt = global_test(res, alpha=0.05)
    assert np.isclose(gt.lower * gt.dof, scipy.stats.chi2.ppf(0.025, gt.dof))
    assert np.isclose(gt.variance_factor, res.variance_factor)
    # Gama prints sqrt of these bounds for dof 4: 0.348 and 1.669
    from types import SimpleNamespace
    fake = SimpleNamespace(dof=4, residuals=[SimpleNamespace(weights=np.ones(4), whitened=np.ones((4, 1)),
                                                             group="x")])
    lo, hi = global_test(fake).ratio_bounds
    assert round(lo, 3) == 0.348 and round(hi, 3) == 1.669


def test_correlated_rows_w_test_finds_the_biased_component():
    """GNSS-like vectors with full 3x3 covariances: a bias in one component is found in that component."""
    rng = np.random.default_rng(5)
    pts = {"A": [0, 0, 0], "B": [900, 100, 20], "C": [300, 800, -10], "D": [700, 700, 5], "E": [450, 350, 12]}
    p = Problem()
    for n, x in pts.items():
        v = p.add_point(n, np.array(x, float) + (rng.normal(0, 0.01, 3) if n != "A" else 0))
        v.mask[:] = n != "A"
    pairs = [(a, b) for i, a in enumerate(pts) for b in list(pts)[i + 1:]]
    L = np.array([[2.0, 0, 0], [0.8, 1.5, 0], [0.5, -0.4, 2.5]]) * 1e-3
    cov = L @ L.T
    d = np.array([np.subtract(pts[b], pts[a]) for a, b in pairs], float)
    d += (L @ rng.standard_normal((3, len(pairs)))).T
    d[4, 1] += 8 * np.sqrt(cov[1, 1])
    p.add_family(G.Vectors([a for a, _ in pairs], [b for _, b in pairs], d, cov_m2=np.stack([cov] * len(pairs))))
    st = observation_statistics(solve(p))
    worst = st.worst("w")
    assert st.obs[worst] == 4 and st.row_in_obs[worst] == 1
    assert np.isclose(np.sum(st.redundancy), 3 * len(pairs) - 12, atol=1e-8)


def test_robust_reweighting_is_an_alternative_to_testing():
    from theograph.reweighting import robust_adjustment

    clean = network(seed=1)
    solve(clean)
    bad = network(seed=1, blunder=("d", 7, 40 * SIG_D))
    ls = network(seed=1, blunder=("d", 7, 40 * SIG_D))
    solve(ls)
    rob = robust_adjustment(bad, "huber")
    assert rob.family[rob.downweighted[0]] == "distances" and rob.downweighted[0] == 7
    err_ls = max(np.abs(ls.value(n) - clean.value(n)).max() for n in NEW)
    err_rob = max(np.abs(bad.value(n) - clean.value(n)).max() for n in NEW)
    assert err_rob < 0.3 * err_ls
    assert all(f.robust is None for f in bad.families)  # kernels were taken off again
