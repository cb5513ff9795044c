"""``solver.prepare``'s evaluation is the solve's first only while nothing it depends on has changed: the
solve from a prepared problem is the unprepared one's bit for bit, and values changed after ``prepare`` (by
a setter or through a view) or an invalidated problem are evaluated afresh."""

import numpy as np
import pytest
from scripts import BENCH, load_script

from theograph import solver
from theograph.simulate.ring import ring_network

SETTINGS = solver.SolverSettings(covariance="parameters")


@pytest.fixture
def make():
    bench = load_script(BENCH / "factors.py", "bench_factors_for_prepare")

    def make():
        net = ring_network(400, seed=5)
        return bench.build_theograph(net, *bench.perturbed(net))
    return make


def assert_identical(res, ref):
    assert np.array_equal(res.problem.full.view(np.uint64), ref.problem.full.view(np.uint64))
    assert res.cost == ref.cost and res.cost_initial == ref.cost_initial
    assert [r.cost for r in res.iterations] == [r.cost for r in ref.iterations]
    assert res.marginals.keys() == ref.marginals.keys()
    for name, c in ref.marginals.items():
        assert np.array_equal(res.marginals[name], c), name


def counting(monkeypatch, problem):
    """The number of the problem's evaluations, as a list that grows with each."""
    calls = []
    evaluate = type(problem).evaluate
    monkeypatch.setattr(problem, "evaluate", lambda *a, **k: calls.append(1) or evaluate(problem, *a, **k))
    return calls


def test_a_prepared_solve_reuses_the_evaluation_and_is_identical(monkeypatch, make):
    ref = solver.solve(make(), SETTINGS)
    prob = make()
    solver.prepare(prob)
    unprepared = make()
    solver._with_parameter_priors(unprepared)
    n_unprepared = counting(monkeypatch, unprepared)
    solver.solve(unprepared, SETTINGS)
    n_prepared = counting(monkeypatch, prob)
    res = solver.solve(prob, SETTINGS)
    assert len(n_prepared) == len(n_unprepared) - 1
    assert_identical(res, ref)
    assert prob.prepared_evaluation() is None  # used once


@pytest.mark.parametrize("change", ["set_estimate", "write_into_full", "invalidate"])
def test_a_change_after_prepare_is_evaluated_afresh(make, change):
    def changed(prob):
        if change == "set_estimate":
            x = prob.get_estimate()
            x[0] += 1e-3
            prob.set_estimate(x)
        elif change == "write_into_full":
            prob.value("P3")[:] += 0.01  # through a view: no setter sees it
        else:
            prob.invalidate()
        return prob

    ref = solver.solve(changed(make()), SETTINGS)
    prob = make()
    solver.prepare(prob)
    changed(prob)
    if change == "invalidate":  # the same values: only the kept evaluation's absence shows it forgotten
        assert prob.prepared_evaluation() is None
    res = solver.solve(prob, SETTINGS)
    assert_identical(res, ref)
    if change != "invalidate":  # the start differs from the prepared one's: a stale evaluation would show
        assert ref.cost_initial != solver.solve(make(), SETTINGS).cost_initial


def test_a_reweighted_family_drops_the_prepared_evaluation():
    """A family whose whitening depends on the state (encoder noise propagated into pixels) is reweighted
    at the solve's start: the evaluation prepare kept, made with the whitening before, is not used, and the
    solve from a prepared problem is the unprepared one's bit for bit."""
    from theograph.factors.projection import ProjectionFactors

    from theograph.graph import Problem
    from theograph.simulate.single_station import single_station

    def build():
        sc = single_station(seed=4)
        p = Problem()
        st, mt, cam = sc.station.copy(), sc.mount.copy(), sc.camera.copy()
        p.add_station("S1", st.fix(*st.names).free("index_error"))
        p.add_mount("S1", "C1", mt.fix(*mt.names))
        p.add_camera("C1", cam.fix(*cam.names).free("focal_px", "cx_px", "cy_px"))
        for name, x in zip(sc.point_names, sc.points):
            p.add_point(name, x, fixed=True)
        p.add_family(ProjectionFactors("S1", "C1", [sc.point_names[j] for j in sc.point], sc.a, sc.e, sc.uv, 0.3,
                                       reading_sigma_rad=1e-5))
        return p

    prepared = build()
    solver.prepare(prepared)
    assert prepared._prepared is not None
    prepared.reweight()
    assert prepared.prepared_evaluation() is None
    solver.prepare(prepared)
    assert_identical(solver.solve(prepared, SETTINGS), solver.solve(build(), SETTINGS))
