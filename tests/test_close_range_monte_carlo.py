"""A free-network bundle's reported sigmas against the scatter of re-solved noisy copies (small in CI, the shipped
example marked slow): free-image poses, cameras, stations and points, in the inner-constraint datum."""

import numpy as np
import pytest
from scripts import ROOT

from theograph.model.free_camera import opk_from_pose, opk_jacobian_rotation_vector
from theograph.project import build_problem, load_project
from theograph.simulate.close_range import close_range_scene, write_close_range
from theograph.solver import SolverSettings, solve
from theograph.units import wrap_pi

EXAMPLE = ROOT / "theograph" / "data" / "close_range" / "project.toml"


def _measurements(fam):
    """The family's measurement array and its per-row sigmas (same shape)."""
    if hasattr(fam, "uv"):
        return fam.uv, 1.0 / np.stack([fam.W[:, 0, 0], fam.W[:, 1, 1]], axis=-1)
    return fam.value, 1.0 / fam.W[:, 0, 0]


def scatter_over_sigma(project_path, trials: int, seed: int = 0) -> dict[str, float]:
    """Per group of parameters (point, pose centre, pose rotation, camera, station, mount), the RMS over its
    estimated components of (scatter about the simulated truth / reported sigma), from ``trials`` solves of
    observations predicted by the solution plus Gaussian noise of their sigmas."""
    built = build_problem(load_project(project_path))
    p = built.problem
    res = solve(p, SolverSettings())
    from theograph.datum import with_inner_constraints

    res = with_inner_constraints(res)
    x_true = p.get_estimate()
    labels, Q = res.joint_covariance([v.name for v in p.variables if v.dim])
    sigma = np.sqrt(np.diag(Q))
    # the measurements (pixels, scale bars); priors the solver makes for parameter states have none here
    fams = [f for f in p.families if f.group != "datum" and len(f) and (hasattr(f, "uv") or hasattr(f, "value"))]
    observed = {id(f): _measurements(f)[0].copy() for f in fams}
    predicted = {}
    for f, lin, _ in p.evaluate(jacobians=False):
        if id(f) in observed:
            predicted[id(f)] = observed[id(f)] + lin.raw.reshape(observed[id(f)].shape)
    rng = np.random.default_rng(seed)
    errors = []
    poses = [v.name for v in p.variables if v.kind == "pose" and v.dim]
    opk_true = {n: _angles(p.value(n)) for n in poses}
    opk_errors = []
    try:
        for _ in range(trials):
            for f in fams:
                meas, sig = _measurements(f)
                meas[...] = predicted[id(f)] + rng.normal(size=meas.shape) * sig
            p.set_estimate(x_true)
            solve(p, SolverSettings(covariance="none", check_observability=False))
            errors.append(p.get_estimate() - x_true)
            opk_errors.append([wrap_pi(_angles(p.value(n)) - opk_true[n]) for n in poses])
    finally:
        for f in fams:
            _measurements(f)[0][...] = observed[id(f)]
    ratio2 = np.mean(np.array(errors) ** 2, axis=0) / sigma**2
    kinds = {v.name: v.kind for v in p.variables}

    def group(label):
        var, _, par = label.rpartition(".")
        kind = kinds[var]
        if kind == "pose":
            return "pose centre" if par in "xyz" else "pose rotation"
        return kind

    groups = np.array([group(lab) for lab in labels])
    out = {g: float(np.sqrt(np.mean(ratio2[groups == g]))) for g in dict.fromkeys(groups)}
    # omega, phi, kappa: their sigmas as the result file gives them, from the rotation vector's covariance
    # (images near phi = +-90 deg, where omega and kappa are nearly one rotation, left out)
    index = {lab: i for i, lab in enumerate(labels)}
    ratios = []
    for k, n in enumerate(poses):
        rot = [index[f"{n}.{c}"] for c in ("rx", "ry", "rz")]
        B = opk_jacobian_rotation_vector(p.value(n)[3:])
        s_opk = np.sqrt(np.diag(B @ Q[np.ix_(rot, rot)] @ B.T))
        if abs(opk_true[n][1]) < 1.3:
            ratios.append(np.mean(np.array(opk_errors)[:, k] ** 2, axis=0) / s_opk**2)
    out["pose omega, phi, kappa"] = float(np.sqrt(np.mean(ratios)))
    return out


def _angles(pose) -> np.ndarray:
    return np.array(opk_from_pose(pose)[:3])


def test_free_network_sigmas_match_the_scatter_small(tmp_path):
    sc = close_range_scene(seed=8, n_points=100, n_images=12, stations=2, pointings=6)
    ratios = scatter_over_sigma(write_close_range(sc, tmp_path, datum={"type": "free"}), trials=40)
    assert set(ratios) == {"point", "pose centre", "pose rotation", "camera", "station", "mount",
                           "pose omega, phi, kappa"}
    # 40 trials, RMS over each group's components: ~15 % sampling error where a group has few components
    assert all(abs(r - 1.0) < 0.25 for r in ratios.values()), ratios


@pytest.mark.slow
def test_the_examples_sigmas_match_the_scatter_within_15_percent():
    ratios = scatter_over_sigma(EXAMPLE, trials=200)
    assert all(abs(r - 1.0) < 0.15 for r in ratios.values()), ratios
