"""The emitted GTSAM graphs: refilled-in-place factors, point chunks and the reused point elimination
must give exactly the steps of freshly built graphs."""

import numpy as np
import pytest
from theograph.factors.priors import ParameterPriors, PointPriors
from theograph.factors.projection import ProjectionFactors

import theograph.graph as graph_module
from theograph.graph import Problem
from theograph.model import camera_parameters, mount_parameters, station_parameters
from theograph.simulate.ring import ring_network


def ring_problem(n_obs=600, seed=3, station_prior=False):
    net = ring_network(n_obs, seed=seed)
    rng = np.random.default_rng(seed)
    prob = Problem()
    for s in range(len(net.stations)):
        ps = station_parameters(dict(zip(station_parameters().names, net.stations[s])))
        ps.fix(*ps.names).free("x", "y", "z", "orientation", "tilt_x", "tilt_y")
        if station_prior:  # a factor that touches no point: it passes the point elimination unchanged
            ps.prior("tilt_x", 0.0, 1e-4)
        prob.add_station(f"S{s}", ps)
        mt = mount_parameters(dict(zip(mount_parameters().names, net.mounts[s])))
        prob.add_mount(f"S{s}", "cam", mt.fix(*mt.names))
    cam = camera_parameters(dict(zip(camera_parameters().names, net.camera)))
    cam.fix(*cam.names).free("focal_px")
    prob.add_camera("cam", cam)
    names = [f"P{j}" for j in range(len(net.points))]
    prob.add_points(names, net.points + rng.normal(0, 0.02, net.points.shape))
    prob.add_family(PointPriors(names, net.points, sigma_m=0.05))
    prob.add_family(ProjectionFactors([f"S{s}" for s in net.station], "cam", [names[j] for j in net.point],
                                      net.a, net.e, net.uv, net.sigma_px))
    prob.add_family(ParameterPriors())
    return prob


@pytest.fixture
def gtsam_path(monkeypatch):
    """GTSAM eliminates the points (theograph.schur's numpy elimination is tested in test_schur.py)."""
    monkeypatch.setattr(graph_module._Structure, "point_blocks", lambda self, evaluated: None)


def fresh_step(system, lam):
    return system.unscale(system.graph(lam).optimize(system.structure.ordering).vector())


@pytest.mark.parametrize("chunk", [1, 3, 1000])
def test_refilled_factors_give_the_steps_of_fresh_graphs(chunk, monkeypatch):
    monkeypatch.setattr(graph_module, "CHUNK_NEIGHBOURS", chunk)
    prob = ring_problem()
    s1 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    d1 = s1.solve(1e-3)
    np.testing.assert_allclose(d1, fresh_step(s1, 1e-3), rtol=0, atol=1e-10 * np.abs(d1).max())
    prob.set_estimate(prob.get_estimate() + d1)
    s2 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    assert s2.layout is s1.layout  # same factors, refilled with the new numbers
    d2 = s2.solve(0.0)
    np.testing.assert_allclose(d2, fresh_step(s2, 0.0), rtol=0, atol=1e-10 * np.abs(d2).max())
    assert np.abs(d2 - d1).max() > 1e-6  # a different linearisation: the refill was not a no-op
    # s1 again after s2 filled the shared factors: its own numbers come back
    np.testing.assert_allclose(s1.solve(1e-3), d1, rtol=0, atol=1e-10 * np.abs(d1).max())


@pytest.mark.parametrize("dense", [False, True])
def test_first_step_from_the_point_elimination_equals_a_full_solve(dense, gtsam_path):
    """From the kept point elimination: GTSAM eliminates the rest, or (dense) the kept reduced normal
    equations, in an order of the caller's (the observability analysis's), are solved by Cholesky."""
    import gtsam

    prob = ring_problem(seed=5, station_prior=True)
    s1 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    if dense:
        rest = [v.key for v in prob.variables if v.kind != "point" and prob.structure.dims[v.key] > 0]
        order = gtsam.Ordering()
        for k in reversed(rest):
            order.push_back(k)
        s1.reduced_normal_equations(order)
        assert s1._reduced_solution() is not None
    else:
        s1.eliminate_points()
    # another system of the same layout refills the factors before s1's step is finished
    prob.set_estimate(prob.get_estimate() + 1e-3)
    s2 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    s2.solve(0.0)
    d = s1.solve(0.0)
    ref = fresh_step(s1, 0.0)
    np.testing.assert_allclose(d, ref, rtol=0, atol=1e-10 * np.abs(ref).max())


def test_badly_conditioned_reduced_equations_are_left_to_gtsam(gtsam_path):
    """Where the kept normal equations are singular or conditioned worse than 1e8, the dense Cholesky is
    not used: GTSAM eliminates the remaining graph, and the step is still the full solve's."""
    import gtsam

    prob = ring_problem(seed=6)
    s1 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    order = gtsam.Ordering()
    for k in np.flatnonzero(~prob.structure.is_point & (prob.structure.dims > 0)):
        order.push_back(int(k))
    H, _ = s1.reduced_normal_equations(order)
    ref = fresh_step(s1, 0.0)
    keys, _, eta = s1._reduced
    for bad in (np.zeros_like(H), H + 1e12 * np.outer(H[0], H[0]) / H[0, 0]):
        s1._reduced = (keys, bad, eta)
        assert s1._reduced_solution() is None
        d = s1.solve(0.0)
        np.testing.assert_allclose(d, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    with pytest.raises(ValueError, match="every estimated variable that is not a point"):
        partial = gtsam.Ordering()
        partial.push_back(int(keys[0]))
        s1.reduced_normal_equations(partial)


@pytest.mark.parametrize("lam", [0.0, 1e-2])
def test_predicted_decrease_is_the_linear_models(lam):
    """The solver stops linearising when this prediction is below the tolerance: check it against the
    cost of the quadratic model evaluated densely, and against the true decrease near the solution."""
    prob = ring_problem(seed=7)
    ev = prob.evaluate(jacobians=True, robust=False)
    s = prob.linear_system(ev)
    d = s.solve(lam)
    A, b = prob.linear_graph(ev).jacobian()  # unscaled, key order = estimate order
    model = 0.5 * (b @ b - np.sum((A @ d - b) ** 2))
    assert s.predicted_decrease(d, lam) == pytest.approx(model, rel=1e-9)
    if lam == 0.0:
        cost0 = prob.cost(ev, robust=False)
        prob.set_estimate(prob.get_estimate() + d)
        assert s.predicted_decrease(d) == pytest.approx(cost0 - prob.cost(None, robust=False), rel=1e-3)


def test_refill_through_separate_a_and_b_views(monkeypatch):
    """Where GTSAM would not keep [A | b] in one block, the A and b views are refilled separately."""
    monkeypatch.setattr(graph_module, "_augmented_view", lambda f: (f.getA(), f.getb()))
    prob = ring_problem(seed=11)
    s1 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    d1 = s1.solve(1e-3)
    prob.set_estimate(prob.get_estimate() + d1)
    s2 = prob.linear_system(prob.evaluate(jacobians=True, robust=False))
    d2 = s2.solve(0.0)
    np.testing.assert_allclose(d2, fresh_step(s2, 0.0), rtol=0, atol=1e-10 * np.abs(d2).max())
    np.testing.assert_allclose(s1.solve(1e-3), fresh_step(s1, 1e-3), rtol=0, atol=1e-10 * np.abs(d1).max())
