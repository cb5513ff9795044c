"""The hat blocks by point elimination equal those from the cofactor blocks (dense and Bayes tree), and the
elimination steps aside where the network's shape does not allow it (tests/test_kinds.py: observations
between two points)."""

from __future__ import annotations

import numpy as np
import pytest

from theograph import statistics as S
from theograph.leverage import hat_blocks_by_points
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.project.scenario import load_scenario, scenario_path, simulate


def _reference(result, evaluated, dense_limit):
    cof = S._Cofactors(result, evaluated, dense_limit)
    return {fi: S.hat_blocks(result, evaluated, cof, fi) for fi in range(len(evaluated))}


@pytest.mark.parametrize("dense_limit", [100000, 0], ids=["dense", "bayes-tree"])
def test_the_hat_blocks_of_the_demo_equal_the_cofactor_path(tmp_path, dense_limit):
    sim = simulate(load_scenario(scenario_path("demo")), tmp_path)
    res = solve_project(load_project(sim.project)).result
    ev = res.problem.evaluate(jacobians=True, robust=False)
    got = hat_blocks_by_points(res, ev)
    assert got is not None
    ref = _reference(res, ev, dense_limit)
    assert set(got) == set(ref)
    for fi in ref:
        np.testing.assert_allclose(got[fi], ref[fi], atol=1e-11)
    # the redundancy numbers of the whole network add up to its degrees of freedom
    total = sum(np.trace(np.eye(h.shape[1])[None] - h, axis1=1, axis2=2).sum() for h in got.values())
    assert total == pytest.approx(res.dof, abs=1e-6)
