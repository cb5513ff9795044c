"""The datum of a bundle (``[datum]``): inner constraints over all or chosen object points, scale as stated, or
control; the result says which, and its covariance is that datum's."""

import numpy as np
import pytest

from theograph.datum import s_transform, similarity_basis
from theograph.errors import FileFormatError
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.simulate.close_range import close_range_scene, write_close_range

SCENE = dict(seed=6, n_points=100, n_images=12, stations=0)


def _solve(tmp_path, name, **kw):
    sc = close_range_scene(**SCENE)
    return sc, solve_project(load_project(write_close_range(sc, tmp_path / name, **kw)))


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    return _solve(tmp_path_factory.mktemp("free"), "all", datum={"type": "free"})


def test_a_free_bundle_says_its_datum_and_removes_exactly_the_defect(free):
    sc, solved = free
    d = solved.data["datum"]
    # free images and scale bars: position and rotation are free, the bars give the scale
    assert d["type"] == "free" and "tx, ty, tz, rx, ry, rz (6 condition(s))" in d["text"]
    assert 0.85 < solved.result.sigma0 < 1.15
    # minimum norm: the corrections of the datum points have no translation or rotation component
    prob = solved.result.problem
    ic = next(f for f in prob.families if f.group == "datum")
    np.testing.assert_allclose(ic.C.T @ (prob.get_estimate() - ic.x0), 0.0, atol=1e-7)


def test_the_covariance_is_the_chosen_datums(free, tmp_path):
    sc, solved = free
    subset = sc.point_names[:10]
    _, other = _solve(tmp_path, "subset", datum={"type": "free", "points": subset})
    assert "on 10 datum item(s)" in other.data["datum"]["text"]
    # datum-invariant: the fit and the distance between two points with its sigma
    assert other.result.sigma0 == pytest.approx(solved.result.sigma0, rel=1e-6)
    a, b = (np.array(solved.data["points"][n]["xyz_m"]) for n in ("T050", "T090"))
    a2, b2 = (np.array(other.data["points"][n]["xyz_m"]) for n in ("T050", "T090"))
    assert np.linalg.norm(a - b) == pytest.approx(np.linalg.norm(a2 - b2), abs=1e-7)
    # the points' covariances differ by the datum: smallest trace over the datum points in their own datum
    tr = lambda s, names: sum(np.trace(np.array(s.data["points"][n]["cov_m2"])) for n in names)  # noqa: E731
    assert tr(other, subset) < tr(solved, subset)
    assert tr(solved, sc.point_names) < tr(other, sc.point_names)
    # and the subset datum's covariance, S-transformed onto all points, is the all-points covariance
    p = other.result.problem
    names = [v.name for v in p.variables if v.kind == "point"]
    labels, Q = other.result.joint_covariance(names)
    G, _ = similarity_basis(p)
    st = p.structure
    rows = st.components([p[n].key for n in names])
    G = G[rows][:, :6]
    _, Q_all = s_transform(np.zeros(len(rows)), Q, G, np.ones(len(rows), bool))
    labels2, Q_ref = solved.result.joint_covariance(names)
    assert labels == labels2
    # (the two solutions differ by a small similarity, so their Jacobians do by a small rotation: 1 %)
    np.testing.assert_allclose(Q_all, Q_ref, rtol=1e-2, atol=2e-3 * float(np.max(np.diag(Q_ref))))


def test_scale_stated_against_the_data_and_unknown_datum_points_are_file_errors(tmp_path):
    sc = close_range_scene(**SCENE)
    path = write_close_range(sc, tmp_path / "scale", datum={"type": "free", "scale": "free"})
    with pytest.raises(FileFormatError, match="determine the scale") as err:
        solve_project(load_project(path))
    assert err.value.field == "datum.scale" or "scale" in str(err.value.field)
    path = write_close_range(sc, tmp_path / "pts", datum={"type": "free", "points": ["T001", "T9999"]})
    with pytest.raises(FileFormatError, match="T9999"):
        load_project(path)
