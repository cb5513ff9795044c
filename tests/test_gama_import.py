"""The gama-local import on synthetic networks (no peer data needed): azimuths in all eight axes-xy and both
angle senses, points declared inside <coordinates>, d-m-s with 60 seconds, correlated angle clusters,
computed starting values, and the comparer's matching by identity."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from gkf_synthetic import gama_azimuth_value, gkf_text

from theograph.cli import main
from theograph.errors import FileFormatError
from theograph.gama import adjust, compare, read_gkf
from theograph.gama.gkf import AXES
from theograph.gama.results import GamaResult, GamaResultObservation
from theograph.units import gon_from_rad, rad_from_cc

# world coordinates (x east, y north, z up, m); only A is fixed: the azimuth A->B is all that orients it
WORLD = {"A": (1000.0, 2000.0, 0.0), "B": (1800.0, 2150.0, 0.0), "C": (1300.0, 2700.0, 0.0),
         "P": (1420.0, 2260.0, 0.0)}
FLAGS = {"A": 'fix="xy"', "B": 'adj="xy"', "C": 'adj="xy"', "P": 'adj="xy"'}
OBS = [("azimuth", "A", "B"), ("set", "A", ["B", "C", "P"]), ("set", "B", ["A", "P", "C"]),
       ("set", "P", ["A", "B", "C"])] + [("dist", a, b) for a, b in (("A", "B"), ("A", "C"), ("B", "C"),
                                                                      ("A", "P"), ("B", "P"), ("C", "P"))]
ROUGH = {"B": (1805.0, 2140.0, 0.0), "C": (1290.0, 2711.0, 0.0), "P": (1424.0, 2251.0, 0.0)}


def _write(tmp_path, text, name="net.gkf"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _world(adj, pid):
    return adj.gp.problem.value(pid)[:2]


def test_the_azimuth_convention_is_gamas_own():
    """Gama's source, evaluated independently: north is azimuth 0 for every axes-xy; east is 100 gon
    with left-handed angles and 300 gon with right-handed ones."""
    for axes in AXES:
        assert math.isclose(gama_azimuth_value(axes, "left-handed", (0, 0), (0, 1)) % (2 * math.pi), 0.0,
                            abs_tol=1e-12) or math.isclose(gama_azimuth_value(axes, "left-handed", (0, 0), (0, 1)),
                                                           2 * math.pi, abs_tol=1e-12)
        assert math.isclose(float(gon_from_rad(gama_azimuth_value(axes, "left-handed", (0, 0), (1, 0)))), 100.0)
        assert math.isclose(float(gon_from_rad(gama_azimuth_value(axes, "right-handed", (0, 0), (1, 0)))), 300.0)


@pytest.mark.parametrize("angles", ["left-handed", "right-handed"])
@pytest.mark.parametrize("axes", AXES)
def test_azimuths_from_north_in_every_axes_convention(tmp_path, axes, angles):
    """The same network written in each axes-xy and angle sense, its orientation fixed by one azimuth
    only: every version adjusts to the same world points, the true ones within the noise."""
    ref = adjust(_write(tmp_path, gkf_text(WORLD, FLAGS, OBS, approximate=ROUGH), "ref.gkf"))
    text = gkf_text(WORLD, FLAGS, OBS, axes=axes, angles=angles, approximate=ROUGH)
    adj = adjust(_write(tmp_path, text))
    computed = adjust(_write(tmp_path, text), ignore_approximate=True)
    for pid in ("B", "C", "P"):
        assert np.allclose(_world(adj, pid), _world(ref, pid), atol=1e-7), (pid, _world(adj, pid))
        assert np.allclose(_world(computed, pid), _world(ref, pid), atol=1e-7)
        assert np.hypot(*(_world(adj, pid) - WORLD[pid][:2])) < 0.01  # mm noise on km sides
    assert math.isclose(adj.sigma0, ref.sigma0, rel_tol=1e-9)
    assert set(computed.gp.starting_values) == {"B", "C", "P"}


def test_points_declared_only_inside_coordinates_are_adjusted(tmp_path):
    """As in gama-local, <point> inside <coordinates> declares the point (its fix/adj) and gives its
    approximate coordinates: a levelling line held by two observed heights with a covariance."""
    text = """<?xml version="1.0" ?>
<gama-local><network axes-xy="en"><parameters sigma-apr="1" />
<points-observations>
<point id="6" adj="z" />
<height-differences>
<dh from="2" to="6" val="2.0" stdev="3" />
<dh from="6" to="3" val="-5.0" stdev="3" />
<dh from="2" to="3" val="-3.004" stdev="3" />
</height-differences>
<coordinates>
<point id="2" z="100.000" adj="z" />
<point id="3" z="97.000" adj="z" />
<cov-mat dim="2" band="1">4 1 4</cov-mat>
</coordinates>
</points-observations></network></gama-local>
"""
    net = read_gkf(_write(tmp_path, text))
    assert net.points["2"].adjusted == {"z"} and net.points["2"].z == 100.0
    adj = adjust(net)
    coords = adj.coordinates()
    assert set(coords) == {"2", "3", "6"}  # 2 and 3 adjusted, not held fixed
    # least squares by hand: unknowns z2, z3, z6; observations the three dh (3 mm) and the two heights
    A = np.array([[-1, 0, 1], [0, 1, -1], [-1, 1, 0], [1, 0, 0], [0, 1, 0.0]])
    y = np.array([2.0, -5.0, -3.004, 100.0, 97.0])
    C = np.diag([9e-6, 9e-6, 9e-6, 0, 0])
    C[3:, 3:] = np.array([[4, 1], [1, 4]]) * 1e-6
    Wt = np.linalg.inv(C)
    z = np.linalg.solve(A.T @ Wt @ A, A.T @ Wt @ y)
    assert np.allclose([coords["2"]["z"], coords["3"]["z"], coords["6"]["z"]], z, atol=1e-9)


def test_dms_with_sixty_seconds_reads_as_gama_does(tmp_path):
    def net(val):
        return gkf_text(WORLD, FLAGS, OBS, approximate=ROUGH,
                        extra=f'<obs from="A"><angle bs="B" fs="C" val="{val}" /></obs>')

    a = next(o for o in read_gkf(_write(tmp_path, net("187-33-60.00"), "a.gkf")).observations if o.kind == "angle")
    b = next(o for o in read_gkf(_write(tmp_path, net("187-34-00"), "b.gkf")).observations if o.kind == "angle")
    assert a.value == pytest.approx(b.value, abs=1e-15) and a.angle_unit == "arcsec"
    assert math.isclose(math.degrees(a.value), 187 + 34 / 60)
    with pytest.raises(FileFormatError, match="must not exceed 60") as e:
        read_gkf(_write(tmp_path, net("187-33-61.5"), "c.gkf"))
    assert e.value.line is not None and e.value.field == "val"


def _angle_network(order):
    """Angles in correlated sets of 3 and 2 (Gama's 'jezerka' layout) and distances, clusters in ``order``."""
    world = {"A": (0.0, 0.0, 0.0), "B": (700.0, 80.0, 0.0), "C": (350.0, 640.0, 0.0), "P": (380.0, 260.0, 0.0),
             "Q": (600.0, 420.0, 0.0)}
    az = {(a, b): math.atan2(world[b][0] - world[a][0], world[b][1] - world[a][1]) for a in world for b in world}

    def angles(at, pairs, wiggle):
        rows = "".join(f'<angle bs="{b}" fs="{f}" val="{float(gon_from_rad((az[at, f] - az[at, b]) % (2 * math.pi))) + w:.6f}" />'
                       for (b, f), w in zip(pairs, wiggle))
        n = len(pairs)
        band = " ".join((["19.22 -9.61"] * (n - 1)) + ["19.22"])
        return f'<obs from="{at}">{rows}<cov-mat dim="{n}" band="1">{band}</cov-mat></obs>'

    clusters = {"P3": angles("P", [("A", "B"), ("B", "Q"), ("Q", "C")], [4e-4, -3e-4, 2e-4]),
                "Q2": angles("Q", [("P", "B"), ("B", "C")], [-2e-4, 3e-4]),
                "dist": "<obs>" + "".join(
                    f'<distance from="{a}" to="{b}" val="{math.dist(world[a][:2], world[b][:2]) + d:.4f}" stdev="2" />'
                    for (a, b), d in zip((("A", "P"), ("B", "P"), ("P", "Q"), ("C", "Q"), ("B", "Q")),
                                         (0.001, -0.002, 0.0015, 0.0, -0.001))) + "</obs>"}
    pts = "".join(f'<point id="{n}" x="{world[n][1]}" y="{world[n][0]}" fix="xy" />' for n in "ABC")
    pts += '<point id="P" adj="xy" /><point id="Q" adj="xy" />'
    return (f'<?xml version="1.0" ?><gama-local><network><parameters sigma-apr="0.31" />'
            f'<points-observations>{pts}{"".join(clusters[k] for k in order)}</points-observations></network></gama-local>')


def test_correlated_angle_sets_of_different_sizes_in_any_order(tmp_path):
    """Angle-only sets with a banded covariance each, in every order: the same adjustment."""
    orders = [("P3", "Q2", "dist"), ("Q2", "P3", "dist"), ("dist", "P3", "Q2"), ("Q2", "dist", "P3")]
    adjs = [adjust(_write(tmp_path, _angle_network(o), f"n{i}.gkf")) for i, o in enumerate(orders)]
    for a in adjs[1:]:
        for pid in "PQ":
            assert np.allclose(_world(a, pid), _world(adjs[0], pid), atol=1e-9)
        assert math.isclose(a.sigma0, adjs[0].sigma0, rel_tol=1e-9)
    # the residuals of each correlated set carry that set's weights: v^T C^-1 v over all = dof s0^2
    total = 0.0
    for cl, rows in _residuals_by_cluster(adjs[0]):
        C = cl.cov if cl.cov is not None else np.diag([o.stdev ** 2 for o in cl.observations])
        total += rows @ np.linalg.solve(C, rows)
    sigma_apr = adjs[0].network.sigma_apr  # s0 is in sigma-apr units: weights sigma-apr^2 / sigma^2
    assert math.isclose(total * sigma_apr ** 2, adjs[0].dof * adjs[0].sigma0 ** 2, rel_tol=1e-9)


def _residuals_by_cluster(adj):
    res = {id(o): v for o, v in adj.residuals()}
    for cl in adj.network.clusters:
        yield cl, np.concatenate([res[id(o)] for o in cl.observations])


def test_starting_values_computed_or_from_the_file_give_the_same_adjustment(tmp_path):
    path = _write(tmp_path, gkf_text(WORLD, FLAGS, OBS, axes="sw", approximate=ROUGH))
    kept, computed = adjust(path), adjust(path, ignore_approximate=True)
    for pid in "BCP":
        assert np.allclose(_world(kept, pid), _world(computed, pid), atol=1e-8)
    assert kept.gp.starting_values == {}
    assert computed.gp.starting_values["P"].startswith(("free station", "polar point", "forward intersection",
                                                         "intersection", "arc section", "resection"))


def test_points_nothing_locates_are_a_file_error_naming_what_they_miss(tmp_path, capsys):
    obs = [("set", "A", ["B", "P"]), ("dist", "A", "B")]
    text = gkf_text(WORLD, {"A": 'fix="xy"', "B": 'adj="xy"', "P": 'adj="xy"'}, obs, approximate={"P": None})
    path = _write(tmp_path, text)
    with pytest.raises(FileFormatError, match="cannot compute approximate coordinates of 2 point") as e:
        adjust(path, ignore_approximate=True)
    assert e.value.path == str(path) and e.value.line == text.splitlines().index(
        next(ln for ln in text.splitlines() if 'id="B"' in ln)) + 1
    assert "B: 1 usable plan observation(s)" in str(e.value)
    code = main(["gama", str(path), "--ignore-approximate", "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith(f"theograph: error: {path}, line ") and "P: 0 usable plan observation(s)" in err


# ----- the comparer ---------------------------------------------------------------------------------
def _gama_result_of(adj) -> GamaResult:
    """A Gama result holding exactly theograph's own adjustment, in Gama's conventions."""
    labels = [(pid, ax) for pid, d in adj.coordinates().items() for ax in d]
    count: dict = {}
    for frm, _ in adj.orientations():
        labels.append((frm, "orientation", count.get(frm, 0)))
        count[frm] = count.get(frm, 0) + 1
    C = adj.covariance(labels)
    ax = adj.gp.axes
    if ax.right_handed != (ax.sense < 0):  # Gama's y-reflected print of inconsistent axes and angles
        d = np.array([-1.0 if lab[1] == "y" else 1.0 for lab in labels])
        C = C * d[:, None] * d[None, :]
    obs = []
    for o, v in adj.residuals():
        if o.kind in ("direction", "angle", "z-angle", "azimuth"):
            obs.append(GamaResultObservation(o.kind, o.frm, o.to, o.bs, o.fs, None, 0.0,
                                             float(gon_from_rad(rad_from_cc(v[0])))))
        else:
            obs.append(GamaResultObservation(o.kind, o.frm, o.to, o.bs, o.fs, None, 0.0, float(v[0]) / 1e3))
    return GamaResult("ours.xml", "", "", adj.network.axes_xy, adj.network.angles, 0, 0, adj.dof, 0, 0.0,
                      adj.network.sigma_apr, adj.sigma0, "aposteriori", 0.95, None, None, None, "passed", 0.0,
                      adjusted=adj.coordinates(), orientations=[(f, g, g) for f, g in adj.orientations()],
                      cov=C, cov_labels=labels, observations=obs)


@pytest.fixture(scope="module")
def en_adjustment(tmp_path_factory):
    path = tmp_path_factory.mktemp("cmp") / "en.gkf"
    path.write_text(gkf_text(WORLD, FLAGS, OBS, axes="en", approximate=ROUGH))
    return adjust(path)


def test_the_comparer_agrees_with_itself_and_names_gamas_covariance_convention(en_adjustment):
    c = compare(en_adjustment, _gama_result_of(en_adjustment))
    assert c.ok() and not c.differences and c.covariance_rel < 1e-12
    assert len(c.notes) == 1 and "y reflected" in c.notes[0]


def test_the_comparer_matches_by_identity_and_reports_what_is_missing(en_adjustment):
    ref = _gama_result_of(en_adjustment)
    # Gama lists the orientations in another order and drops the set at B; a point of ours is missing
    # from its result and it has one we do not
    oris = [o for o in ref.orientations if o[0] != "B"][::-1]
    adjusted = {k: v for k, v in ref.adjusted.items() if k != "C"} | {"Z": {"x": 0.0, "y": 0.0}}
    keep = [i for i, lab in enumerate(ref.cov_labels) if lab[0] not in ("B", "C") or lab[1] != "orientation"]
    keep = [i for i in keep if ref.cov_labels[i][0] != "C"]
    other = dataclasses.replace(ref, orientations=oris, adjusted=adjusted, cov=ref.cov[np.ix_(keep, keep)],
                                cov_labels=[ref.cov_labels[i] for i in keep])
    c = compare(en_adjustment, other)
    assert c.orientation_cc < 1e-9 and c.coordinates_mm < 1e-9 and c.sigma_mm < 1e-9  # the rest still matches
    assert sorted(c.differences) == sorted([
        "orientation shift of set 1 at B: theograph has it, Gama's result does not",
        "point C is adjusted by theograph but not in Gama's result",
        "point Z is adjusted by Gama but not by theograph"])
    assert not c.ok()


def test_sigma0_tolerance_is_relative(en_adjustment):
    ref = _gama_result_of(en_adjustment)
    s0 = ref.sigma_aposteriori
    assert compare(en_adjustment, dataclasses.replace(ref, sigma_aposteriori=s0 * (1 + 5e-4))).ok()
    assert not compare(en_adjustment, dataclasses.replace(ref, sigma_aposteriori=s0 * (1 + 2e-3))).ok()
    dropped = dataclasses.replace(ref, observations=ref.observations[1:])
    c = compare(en_adjustment, dropped)
    assert not c.ok() and any("has no counterpart in Gama's result" in d for d in c.differences)
