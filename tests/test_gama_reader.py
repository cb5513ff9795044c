"""The .gkf reader and the Gama axes conventions on synthetic files (no peer data needed)."""

import math
import re

import numpy as np
import pytest

from theograph.errors import FileFormatError, InputError
from theograph.gama.axes import GamaAxes
from theograph.gama.build import adjust
from theograph.gama.gkf import read_gkf
from theograph.units import gon_from_rad

# a small 2-D network in world coordinates (x east, y north)
WORLD = {"A": (0.0, 0.0), "B": (800.0, 100.0), "C": (300.0, 700.0), "P": (420.0, 260.0)}


def _gkf(axes="ne", angles="left-handed", extra_points="", extra_obs="", sigma_act="aposteriori"):
    ax = GamaAxes(axes, angles)
    pts = []
    for n, (x, y) in WORLD.items():
        g = ax.from_world([x, y, 0.0])
        flag = 'adj="xy"' if n == "P" else 'fix="xy"'
        shift = (0.3, -0.2) if n == "P" else (0.0, 0.0)
        pts.append(f'<point id="{n}" x="{g[0] + shift[0]:.4f}" y="{g[1] + shift[1]:.4f}" {flag} />')

    def bearing(a, b):
        d = np.subtract(WORLD[b], WORLD[a])
        return float(ax.gama_azimuth(math.atan2(d[0], d[1])))

    obs = []
    for stand, targets in (("A", "BPC"), ("B", "APC"), ("C", "ABP")):
        zero = bearing(stand, targets[0])
        lines = [f'<direction to="{t}" val="{gon_from_rad((bearing(stand, t) - zero) % (2 * math.pi)):.6f}" />'
                 for t in targets]
        obs.append(f'<obs from="{stand}">' + "".join(lines) + "</obs>")
    dist = "".join(f'<distance from="P" to="{t}" val="{math.dist(WORLD["P"], WORLD[t]) + 0.002 * (i - 1):.4f}" />'
                   for i, t in enumerate("ABC"))
    obs.append(f"<obs>{dist}</obs>")
    return f"""<?xml version="1.0" ?>
<gama-local xmlns="http://www.gnu.org/software/gama/gama-local">
<network axes-xy="{axes}" angles="{angles}">
<parameters sigma-apr="10" sigma-act="{sigma_act}" />
<points-observations distance-stdev="3.0 2.0" direction-stdev="10.0">
{"".join(pts)}{extra_points}
{"".join(obs)}{extra_obs}
</points-observations>
</network>
</gama-local>
"""


def _write(tmp_path, text, name="net.gkf"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("axes,angles", [("ne", "left-handed"), ("en", "left-handed"), ("sw", "left-handed"),
                                         ("wn", "left-handed"), ("ne", "right-handed"),
                                         ("en", "right-handed")])
def test_every_axes_convention_gives_the_same_world_solution(tmp_path, axes, angles):
    ref = adjust(_write(tmp_path, _gkf(), "ref.gkf"))
    adj = adjust(_write(tmp_path, _gkf(axes, angles)))
    assert np.allclose(adj.gp.problem.value("P"), ref.gp.problem.value("P"), atol=1e-9)
    assert np.isclose(adj.sigma0, ref.sigma0, rtol=1e-9)
    labels_ref, c_ref = ref.result.covariance("P")
    _, c = adj.result.covariance("P")
    assert np.allclose(c, c_ref, rtol=1e-8)
    # with the exact directions the orientation shift of set A is Gama's bearing of its first target
    ax = GamaAxes(axes, angles)
    d = np.subtract(WORLD["B"], WORLD["A"])
    expected = float(gon_from_rad(ax.orientation_from_world(math.atan2(d[0], d[1]))))
    got = adj.orientations()[0][1]
    assert abs((got - expected + 200) % 400 - 200) < 1e-3


def test_defaults_dms_and_distance_model(tmp_path):
    extra = ('<obs from="A"><angle bs="B" fs="C" val="63-30-00" stdev="3.0" /><z-angle to="B" val="100" '
             'stdev="5" /></obs>')
    net = read_gkf(_write(tmp_path, _gkf(extra_obs=extra)))
    dists = [o for o in net.observations if o.kind == "distance"]
    for o in dists:
        assert np.isclose(o.stdev, 3.0 + 2.0 * o.value / 1000.0)  # a + b D_km^c, c = 1
    dirs = [o for o in net.observations if o.kind == "direction"]
    assert all(o.stdev == 10.0 and o.angle_unit == "cc" for o in dirs)
    ang = next(o for o in net.observations if o.kind == "angle")
    assert ang.angle_unit == "arcsec" and np.isclose(ang.value, math.radians(63.5))
    assert net.points["P"].adjusted == {"xy"} and not net.points["P"].constrained


def test_cov_mat_band_and_constrained_flags(tmp_path):
    text = """<?xml version="1.0"?><gama-local><network><parameters sigma-apr="1"/>
<points-observations>
<point id="A" x="0" y="0" z="0" adj="XYz"/><point id="B" x="1" y="1" z="1" adj="xyz"/>
<vectors><vec from="A" to="B" dx="1" dy="1" dz="1"/><vec from="B" to="A" dx="-1" dy="-1" dz="-1"/>
<cov-mat dim="6" band="1">4 1  5 2  6 3  7 0.5  8 0.1  9</cov-mat></vectors>
</points-observations></network></gama-local>"""
    net = read_gkf(_write(tmp_path, text))
    C = net.clusters[0].cov
    assert C.shape == (6, 6) and C[0, 1] == C[1, 0] == 1 and C[4, 5] == 0.1 and C[0, 2] == 0 and C[5, 5] == 9
    assert net.points["A"].constrained == {"xy"} and net.points["A"].adjusted == {"xy", "z"}


@pytest.mark.parametrize("snippet,match", [
    ('<point id="Q" x="abc" adj="xy"/>', "not a number"),
    ('<point id="Q" x="1" y="1" adj="xq"/>', "adj="),
    ('<obs><direction to="A" val="1"/></obs>', "stand point"),
    ('<vectors><vec from="A" to="B" dx="1" dy="1" dz="1"/></vectors>', "cov-mat"),
    ('<coordinates><point id="A" x="1" y="1"/><cov-mat dim="3" band="0">1 1 1</cov-mat></coordinates>', "dim=3"),
    ('<foo/>', "unsupported element"),
    ('<point id="Q" x="1" adj="xy"/>', "only one of x and y"),
    ('<obs from="A"><direction to="A" val="0"/></obs>', "names the same point twice"),
    ('<obs><distance from="A" to="B" val="-5"/></obs>', "positive length"),
    ('<obs from="A"><distance to="B" val="5"/><distance to="C" val="6"/><cov-mat dim="2" band="1">1 2 1</cov-mat>'
     '</obs>', "not positive definite"),
    ('<obs from="A"><distanse to="B" val="5"/></obs>', "<distanse>.*did you mean 'distance'"),
    ('<obs from="A"><distance to="B" val="5" stdv="3"/></obs>', "unknown attribute 'stdv'.*did you mean 'stdev'"),
])
def test_errors_carry_file_and_line(tmp_path, snippet, match):
    text = _gkf(extra_obs="\n" + snippet)
    with pytest.raises(FileFormatError, match=match) as e:
        read_gkf(_write(tmp_path, text))
    assert e.value.path and e.value.line is not None and e.value.line > 3


def test_undeclared_observed_point_and_bad_parameters(tmp_path):
    text = _gkf(extra_obs='\n<obs from="A"><direction to="B" val="0"/><direction to="Z" val="30"/></obs>')
    with pytest.raises(FileFormatError, match="'Z' is observed here but has no x, y") as e:
        adjust(_write(tmp_path, text))
    assert e.value.line == text.splitlines().index(next(ln for ln in text.splitlines() if '"Z"' in ln)) + 1
    with pytest.raises(FileFormatError, match="sigma-apr=0 must be positive"):
        read_gkf(_write(tmp_path, _gkf().replace('sigma-apr="10"', 'sigma-apr="0"'), "s.gkf"))


def test_not_xml_and_missing_stdev(tmp_path):
    with pytest.raises(FileFormatError, match="well-formed"):
        read_gkf(_write(tmp_path, "<gama-local><network>"))
    text = _gkf().replace('direction-stdev="10.0"', "")
    with pytest.raises(FileFormatError, match="standard deviation"):
        read_gkf(_write(tmp_path, text))


def test_free_network_without_datum_points_is_refused(tmp_path):
    text = _gkf().replace('fix="xy"', 'adj="xy"')
    with pytest.raises(Exception, match="datum defect"):
        adjust(_write(tmp_path, text))
    free = _gkf().replace('fix="xy"', 'adj="XY"')
    a = adjust(_write(tmp_path, free, "free.gkf"))
    assert a.gp.datum is not None and sorted(a.gp.datum.defect_names) == ["rz", "tx", "ty"]


def test_missing_approximate_coordinates_are_computed(tmp_path):
    text = re.sub(r'(<point id="P") x="[^"]*" y="[^"]*"', r"\1", _gkf())
    assert 'id="P" adj' in text
    a = adjust(_write(tmp_path, text))
    ref = adjust(_write(tmp_path, _gkf(), "ref.gkf"))
    assert np.allclose(a.gp.problem.value("P"), ref.gp.problem.value("P"), atol=1e-8)
    with pytest.raises(InputError, match="axes-xy"):
        GamaAxes("nn")
