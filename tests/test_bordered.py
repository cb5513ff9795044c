"""A free network's inner constraints (and scale bars) as a border beside the numpy point elimination
(:mod:`theograph.bordered`) give the dense path's solution, covariances and statistics."""

import contextlib

import numpy as np
import pytest
from scripts import BENCH, load_script

from theograph import bordered
from theograph.datum import InnerConstraints, datum_defect, with_inner_constraints
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.simulate.close_range import close_range_scene, write_close_range
from theograph.solver import SolverSettings, solve
from theograph.statistics import observation_statistics

RTOL = 1e-8


def _paths(dense: bool, run):
    """``run()`` through the border (``dense=False``) or, with no family allowed to be a border, through the
    dense path; returns its result (with inner-constraint covariances) and statistics."""
    with bordered.dense_path() if dense else contextlib.nullcontext():
        res = run()
        system = res.problem.linear_system(res.problem.evaluate(jacobians=True, robust=False))
        assert (system.border is None) == dense
        return res, observation_statistics(res)


def _compare(a, b):
    (ra, sa), (rb, sb) = a, b
    np.testing.assert_allclose(ra.problem.get_estimate(), rb.problem.get_estimate(), rtol=RTOL, atol=1e-12)
    assert ra.datum == rb.datum and ra.datum
    assert ra.sigma0 == pytest.approx(rb.sigma0, rel=RTOL)
    for name, c in rb.marginals.items():
        scale = np.sqrt(np.outer(np.diag(c), np.diag(c)))
        np.testing.assert_allclose(ra.marginals[name] / scale, c / scale, rtol=0, atol=RTOL, err_msg=name)
    # a joint covariance across a point, an instrument variable and another point
    p = ra.problem
    names = [v.name for v in p.variables if v.kind == "point"][:2] + [v.name for v in p.variables
                                                                     if v.kind != "point" and v.dim][:1]
    la, Qa = ra.joint_covariance(names)
    lb, Qb = rb.joint_covariance(names)
    assert la == lb
    scale = np.sqrt(np.outer(np.diag(Qb), np.diag(Qb)))
    np.testing.assert_allclose(Qa / scale, Qb / scale, rtol=0, atol=RTOL)
    assert sa.labels == sb.labels
    np.testing.assert_allclose(sa.redundancy, sb.redundancy, rtol=0, atol=RTOL)
    np.testing.assert_allclose(sa.w, sb.w, rtol=RTOL, atol=RTOL)
    np.testing.assert_allclose(sa.mdb, sb.mdb, rtol=RTOL)


def test_a_random_self_calibrating_free_bundle():
    bench = load_script(BENCH / "close_range.py", "bench_close_range")
    field = bench.test_field(8, 30, seed=3)

    def run():
        poses0, pts0, _ = bench.perturbed(field[1], field[2])
        prob = bench.build_theograph(field, poses0, pts0, calibrate=True)
        ev = prob.evaluate(jacobians=True, robust=False)
        prob.add_family(InnerConstraints(prob, datum_defect(prob, ev), [f"P{j}" for j in range(0, 30, 2)], ev))
        return with_inner_constraints(solve(prob, SolverSettings(relative_tolerance=1e-10)))

    _compare(_paths(False, run), _paths(True, run))


@pytest.mark.parametrize("datum", [{"type": "free"}, {"type": "free", "scale": "observed", "points": "subset"},
                                   {"type": "free", "scale": "free", "bars": 0}],
                         ids=["all-points", "subset-scale-observed", "no-bars-scale-free"])
def test_close_range_networks(tmp_path, datum):
    datum = dict(datum)
    bars = datum.pop("bars", 2)
    sc = close_range_scene(seed=6, n_points=100, n_images=12, stations=0, bars=bars)
    if datum.get("points") == "subset":
        datum["points"] = sc.point_names[:12]
    path = write_close_range(sc, tmp_path / "p", datum=datum)

    def run():
        res = solve_project(load_project(path)).result
        assert res.converged and 0.7 < res.sigma0 < 1.3
        return res

    _compare(_paths(False, run), _paths(True, run))


def test_the_shipped_example():
    from importlib.resources import files

    path = files("theograph") / "data" / "close_range" / "project.toml"

    def run():
        return solve_project(load_project(path)).result

    _compare(_paths(False, run), _paths(True, run))
