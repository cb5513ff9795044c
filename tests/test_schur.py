"""The points eliminated in numpy (theograph.schur) give the solution and covariances of GTSAM's
elimination of the same system, and the solver falls back to GTSAM where that elimination cannot be made."""

import numpy as np
import pytest
from scripts import EXAMPLES, load_script
from theograph.factors.priors import PointPriors
from theograph.factors.projection import ProjectionFactors

from theograph import graph, schur, solver
from theograph.robust import kernel
from theograph.simulate.ring import ring_network


@pytest.fixture
def bench_problem():
    from scripts import BENCH

    bench = load_script(BENCH / "factors.py", "bench_factors_for_schur")

    def make(n=600, robust=None, blunders=0, seed=3):
        net = ring_network(n, seed=seed)
        if blunders:
            net.uv[:blunders] += 30.0
        prob = bench.build_theograph(net, *bench.perturbed(net))
        if robust is not None:
            for f in prob.families:
                if isinstance(f, ProjectionFactors):
                    f.robust = kernel(robust)
        return prob
    return make


def assert_same(res, ref):
    np.testing.assert_allclose(res.problem.full, ref.problem.full, rtol=1e-9, atol=1e-12)
    assert res.cost == pytest.approx(ref.cost, rel=1e-9)
    assert res.marginals.keys() == ref.marginals.keys()
    for name, c in ref.marginals.items():
        scale = np.max(np.abs(np.diag(c)), initial=0.0)
        np.testing.assert_allclose(res.marginals[name], c, rtol=0, atol=1e-9 * scale, err_msg=name)


def solved_both_ways(monkeypatch, problem, settings=None):
    copy = problem.copy()
    res = solver.solve(problem, settings)
    assert problem.structure._point_blocks and all(v is not None for v in problem.structure._point_blocks.values())
    with monkeypatch.context() as m:
        m.setattr(graph._Structure, "point_blocks", lambda self, evaluated: None)
        ref = solver.solve(copy, settings)
    return res, ref


@pytest.mark.parametrize("robust, blunders", [(None, 0), ("huber", 6), ("cauchy", 6)])
def test_the_ring_network_is_solved_as_by_gtsam(monkeypatch, bench_problem, robust, blunders):
    res, ref = solved_both_ways(monkeypatch, bench_problem(robust=robust, blunders=blunders))
    assert_same(res, ref)
    keys = [res.problem[n].key for n in ("S0", "P0", "P1", "S3", "cam")] if res.problem["cam"].dim else \
        [res.problem[n].key for n in ("S0", "P0", "P1", "S3")]
    np.testing.assert_allclose(res.covariances.joint(keys), ref.covariances.joint(keys), rtol=0,
                               atol=1e-9 * np.max(np.abs(ref.covariances.joint(keys))))


def test_parameters_held_undetermined_and_free_camera(monkeypatch, bench_problem):
    """A free camera (shared by every observation) and a station without its datum: reported, held and
    solved the same way on both paths."""
    prob = bench_problem(n=800)
    prob["cam"].mask[[0, 4]] = True  # focal length and k1
    prob.families = [f for f in prob.families if not isinstance(f, PointPriors)] + \
        [PointPriors([v.name for v in prob.variables if v.kind == "point"][:40],
                     np.array([prob.value(v) for v in prob.variables if v.kind == "point"][:40]), sigma_m=0.05)]
    prob.invalidate()
    settings = solver.SolverSettings(on_deficiency="report")
    res, ref = solved_both_ways(monkeypatch, prob, settings)
    assert_same(res, ref)


def test_an_ill_conditioned_reduced_system_falls_back_to_gtsam(monkeypatch, bench_problem):
    """Where S is conditioned worse than RCOND_MIN the step and covariances come from GTSAM."""
    monkeypatch.setattr(schur, "RCOND_MIN", 2.0)  # nothing passes
    res, ref = solved_both_ways(monkeypatch, bench_problem())
    assert res.covariances.blocks is None and res.covariances.tree is not None
    assert_same(res, ref)


@pytest.mark.parametrize("example", ["quasi_concentric_network", "two_pole_field"])
def test_examples_are_solved_as_by_gtsam(monkeypatch, example):
    """Every solve an example makes, repeated on a copy with GTSAM's elimination: the same."""
    real = solver._solve  # what solver.solve calls, however a module imported solve
    pairs = []

    def both(problem, settings=None):
        copy = problem.copy()
        res = real(problem, settings)
        used = any(v is not None for v in problem.structure._point_blocks.values())
        with monkeypatch.context() as m:
            m.setattr(graph._Structure, "point_blocks", lambda self, evaluated: None)
            pairs.append((res, real(copy, settings), used))
        return res

    monkeypatch.setattr(solver, "_solve", both)
    load_script(EXAMPLES / f"{example}.py", f"{example}_schur").main(verbose=False)
    assert pairs and any(used for _, _, used in pairs)
    for res, ref, _ in pairs:
        assert_same(res, ref)


def test_positions_of_row_codes_equal_a_search_of_each():
    from theograph.schur import _positions

    rng = np.random.default_rng(3)
    for trial in range(200):
        M, d = int(rng.integers(1, 30)), int(rng.integers(1, 8))
        if trial % 2:  # runs of consecutive codes, as a variable's columns give
            q = np.cumsum(rng.integers(0, 3, (M, d)), axis=1) + rng.integers(0, 50, (M, 1))
        else:
            q = np.sort(rng.integers(0, 40, (M, d)), axis=1)
        at = rng.random((M, d)) < 0.8
        codes = np.unique(np.concatenate([q[at], rng.integers(0, 80, 5)]))  # gaps break some runs
        assert np.array_equal(_positions(codes, q, at)[at], np.searchsorted(codes, q[at])), trial
