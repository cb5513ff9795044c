"""Every GNU Gama example network adjusted by theograph and compared with Gama's own results.

The data live outside the repository (../shared/peer-data/gnu-gama relative to the repo root, see its
README); the tests skip with a message where it is absent.  Tolerances: coordinates, their standard
deviations and length residuals 0.01 mm, angular residuals and orientation shifts 0.01 cc, a-posteriori
sigma 1e-3 relative; redundancy numbers to the precision of Gama's printed f (3 decimals in %),
standardised residuals to their 3 printed decimals.  The same tolerances hold when every approximate
coordinate of the adjusted points is removed and theograph computes the starting values.
"""

from pathlib import Path

import numpy as np
import pytest

GAMA = Path(__file__).resolve().parents[2] / "shared" / "peer-data" / "gnu-gama"
FILES = sorted(str(p.relative_to(GAMA)) for p in GAMA.rglob("*.gkf")) if GAMA.is_dir() else []

needs_data = pytest.mark.skipif(not FILES, reason=f"GNU Gama peer data not found at {GAMA}")


def _adjust(name, **kw):
    from theograph.gama.build import adjust
    from theograph.gama.results import read_gama_result

    path = GAMA / name
    return adjust(path, covariance_as_gama=True, **kw), read_gama_result(path.with_suffix(".xml"))


@needs_data
@pytest.mark.parametrize("name", FILES)
def test_matches_gama(name):
    from theograph.gama.compare import compare

    adj, ref = _adjust(name)
    _assert_matches(compare(adj, ref, name))


def _assert_matches(c):
    assert not c.differences, c.differences
    assert c.dof[0] == c.dof[1]
    assert c.coordinates_mm <= 0.01, c.row()
    assert c.sigma_mm <= 0.01, c.row()
    assert c.residual_mm <= 0.01 and c.residual_cc <= 0.01, c.row()
    assert c.orientation_cc <= 0.01, c.row()  # Gama prints orientations to 1e-6 gon = 0.01 cc
    assert c.sigma0_rel <= 1e-3, c.row()
    assert c.covariance_rel <= 2e-3, c.row()  # in Gama's sign convention; s0^2 scales it
    assert c.ok()


# Networks that distances alone tie to two fixed points (or to four coplanar ones): without approximate
# coordinates they are determined only up to a mirror image; one rough coordinate (metres off) decides.
MIRRORED = {"krumm/2D/Benning82_Distance_fix.gkf": ("3", (5.0, -3.0, None)),
            "krumm/2D/Ghilani14_5_Distance_fix.gkf": ("Campus", (5.0, -3.0, None)),
            "krumm/3D/Wolf_3D_Distance_fix.gkf": ("P", (None, None, -30.0))}


@needs_data
@pytest.mark.parametrize("name", FILES)
def test_matches_gama_from_computed_starting_values(name):
    """Every approximate coordinate of the adjusted points removed (constrained ones stay: they are a free
    network's datum): the starting values computed from the observations lead to Gama's results."""
    from theograph.errors import FileFormatError
    from theograph.gama.build import adjust
    from theograph.gama.compare import compare
    from theograph.gama.gkf import read_gkf
    from theograph.gama.results import read_gama_result

    path = GAMA / name
    net = read_gkf(path)
    ref = read_gama_result(path.with_suffix(".xml"))
    hint = None
    if name in MIRRORED:
        with pytest.raises(FileFormatError, match="mirror images") as e:
            adjust(net, covariance_as_gama=True, ignore_approximate=True)
        pid, offset = MIRRORED[name]
        assert f"({pid}" in str(e.value) or f" {pid}:" in str(e.value) or f", {pid}" in str(e.value)
        p = net.points[pid]
        hint = {pid: tuple(None if d is None else v + d for v, d in zip((p.x, p.y, p.z), offset))}
    adj = adjust(net, covariance_as_gama=True, ignore_approximate=True, approximate_xyz=hint)
    stripped = [q for q, pt in net.points.items() if pt.adjusted - pt.fixed - pt.constrained]
    computed = set(adj.gp.starting_values) | set(hint or ())
    assert set(stripped) <= computed | {q for q in stripped if q not in adj.gp.problem.by_name}
    _assert_matches(compare(adj, ref, name))


def _row_map(adj):
    """(observation rows of ours, Gama component per row) for matching with Gama's observation list."""
    out = []
    for orow in adj.gp.rows:
        o = orow.obs
        comps = list(o.value) if o.kind == "coordinates" else ["x", "y", "z"] if o.kind == "vector" else [None]
        for gi, comp in enumerate(comps):
            # world row feeding this Gama component (to_gama is a signed, scaled permutation)
            wrow = int(np.flatnonzero(orow.to_gama[gi])[0])
            out.append((orow, comp, int(orow.rows[wrow])))
    return out


@needs_data
@pytest.mark.parametrize("name", FILES)
def test_statistics_match_gama(name):
    from theograph.gama.compare import gama_redundancy
    from theograph.statistics import observation_statistics

    adj, ref = _adjust(name)
    if adj.dof == 0:
        pytest.skip("no redundancy")
    st = observation_statistics(adj.result)
    start = {}
    for i, fam in enumerate(st.family):
        start.setdefault(fam, i)
    pool = list(ref.observations)
    scale = np.sqrt(adj.used_scale)
    for orow, comp, row in _row_map(adj):
        o = orow.obs
        g = next(g for g in pool if g.kind == o.kind and g.component == comp and (
            (g.frm, g.bs, g.fs) == (o.frm, o.bs, o.fs) if o.kind == "angle"
            else g.frm == o.frm if o.kind == "coordinates" else (g.frm, g.to) == (o.frm, o.to)))
        pool.remove(g)
        i = start[orow.family.name] + row
        assert abs(st.redundancy[i] - gama_redundancy(g)) < 6e-5, (o, st.redundancy[i], g.f)
        unit = 1e3 if st.unit[i] == "m" else 2e6 / np.pi
        assert abs(st.sigma_adjusted[i] * unit * scale - g.stdev) < 1e-3 * max(1.0, g.stdev), o
        if g.std_residual is not None and st.s0 > 0:
            # Gama's std-residual: |v| / sqrt(q_vv) with the sigma it 'used'
            mine = abs(st.normalized[i]) / (st.s0 if adj.network.sigma_act == "aposteriori" else 1.0)
            assert abs(mine - g.std_residual) < 1.5e-3, (o, mine, g.std_residual)
    assert abs(np.sum(st.redundancy) - adj.dof) < 1e-6 * max(1, adj.dof) + 1e-9


@needs_data
def test_gnss_covariance_convention_is_what_differs():
    """gama-local keeps a vector covariance of right-handed axes ('en') as written while it reflects y
    internally; read rigorously the Ghilani baselines differ from Gama by a few hundredths of a mm."""
    from theograph.gama.build import adjust
    from theograph.gama.compare import compare
    from theograph.gama.results import read_gama_result

    path = GAMA / "krumm/3D/Ghilani_GNSS_Baselines.gkf"
    ref = read_gama_result(path.with_suffix(".xml"))
    rigorous = compare(adjust(path), ref)
    as_gama = compare(adjust(path, covariance_as_gama=True), ref)
    assert as_gama.coordinates_mm < 1e-5
    assert 0.01 < rigorous.coordinates_mm < 0.2


@needs_data
def test_free_network_datum_is_minimum_norm_on_constrained_points():
    """LotherStrehle 3 and 4: same observations, datum on all four / on three points; the corrections of
    the constrained points are orthogonal to every datum transformation (translation, rotation, scale)."""
    from theograph.datum import datum_defect, similarity_basis

    for name, datum in (("krumm/2D/LotherStrehle_Direction3.gkf", ["10", "20", "30", "40"]),
                        ("krumm/2D/LotherStrehle_Direction4.gkf", ["10", "20", "30"])):
        adj, ref = _adjust(name)
        prob = adj.gp.problem
        assert adj.gp.datum is not None and adj.gp.datum.k == 4
        assert "inner constraints" in adj.gp.datum_text
        x = prob.get_estimate()
        dx = x - adj.gp.datum.x0
        prob.set_estimate(adj.gp.datum.x0)  # the datum refers to the approximate coordinates
        G, names = similarity_basis(prob)
        prob.set_estimate(x)
        keep = [names.index(n) for n in ("tx", "ty", "rz", "scale")]
        mask = np.zeros(dx.size, bool)
        st = prob.structure
        for pid in datum:
            v = prob[pid]
            mask[st.est_offset[v.index]:st.est_offset[v.index] + 2] = True
        assert np.max(np.abs(G[mask][:, keep].T @ dx[mask])) < 1e-9
        assert datum_defect(prob).size == 4  # the data alone still have the defect
