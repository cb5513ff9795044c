"""Rays of telescope sightings and slope distances: a total-station resection on nine control points."""

import numpy as np
import pytest
from theograph.factors.geodetic import SlopeDistances
from theograph.factors.sighting import SightingFactors
from theograph.viz import colors as C
from theograph.viz import read_recording, record

from theograph.graph import Problem
from theograph.model import station_parameters
from theograph.rotations import angles_from_direction, direction_from_angles
from theograph.solver import solve
from theograph.units import rad_from_arcsec


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    rng = np.random.default_rng(4)
    truth = station_parameters({"x": 1.0, "y": -2.0, "z": 1.6, "orientation": 0.4})
    pts = rng.uniform([-50, 20, -5], [50, 80, 20], (9, 3))
    az, el = angles_from_direction(pts - truth.values[:3])
    # a perfect instrument: A = azimuth - orientation, E = elevation; face right reads (A + pi, pi - E)
    a = np.concatenate([az - 0.4, az - 0.4 + np.pi])
    e = np.concatenate([el, np.pi - el])
    names = [f"CP{i + 1}" for i in range(9)]
    p = Problem()
    start = truth.copy()
    start["x"] += 0.05
    start["orientation"] += 1e-3
    p.add_station("T1", start.fix(*start.names).free("x", "y", "z", "orientation"))
    for n, x in zip(names, pts):
        p.add_point(n, x, fixed=True)
    sig = rad_from_arcsec(1.0)
    p.add_family(SightingFactors("T1", names + names, a, e, sig, sig, name="angles"))
    d = np.linalg.norm(pts - truth.values[:3], axis=1)
    d[2] += 0.5  # one blunder: flagged by its w-test
    p.add_family(SlopeDistances("T1", names, d, 0.002, name="distances"))
    result = solve(p)
    rec = read_recording(record(result, tmp_path_factory.mktemp("viz") / "ts.rrd"))
    return result, pts, names, rec


def test_sighting_rays_follow_the_line_of_sight(case):
    result, pts, names, rec = case
    strips = rec.rows("/world/rays/T1/sightings", "LineStrips3D:strips")[-1]
    assert len(strips) == 18
    centre = [result.estimate(f"T1.{c}") for c in "xyz"]
    ends = np.array([s[1] for s in strips])
    assert all(np.allclose(s[0], centre, atol=1e-5) for s in strips)
    # docs/conventions.md: a perfect instrument looks along world azimuth orientation + A, elevation E (face
    # left); face right reads (A + pi, pi - E) for the same line; each ray is as long as the target distance
    ori = result.estimate("T1.orientation")
    fam = result.problem.families[0]
    left = np.arange(18) < 9
    az = np.where(left, fam.a, fam.a - np.pi) + ori
    el = np.where(left, fam.e, np.pi - fam.e)
    dist = np.linalg.norm(np.concatenate([pts, pts]) - centre, axis=1)
    assert np.allclose(ends, centre + direction_from_angles(az, el) * dist[:, None], atol=2e-5)
    assert np.max(np.linalg.norm(ends - np.concatenate([pts, pts]), axis=1)) < 0.05  # near the targets
    labels = rec.values("/world/rays/T1/sightings", "LineStrips3D:labels")
    assert list(labels) == [f"{n} (left)" for n in names] + [f"{n} (right)" for n in names]


def test_distance_lines_and_their_blunder(case):
    result, pts, names, rec = case
    strips = rec.rows("/world/rays/T1/distances", "LineStrips3D:strips")[-1]
    assert np.allclose([s[1] for s in strips], pts, atol=1e-5)
    rgb = rec.rgb("/world/rays/T1/distances", "LineStrips3D:colors")
    st = result.statistics
    w = st.w[[i for i, f in enumerate(st.family) if f == "distances"]]
    assert int(np.argmax(np.abs(w))) == 2  # the blunder, and the rows its error spreads to, by their w-tests
    assert [tuple(c) == C.FLAGGED for c in rgb] == list(np.abs(w) > 3.29)
    w_angles = np.abs(st.w[[i for i, f in enumerate(st.family) if f == "angles"]]).reshape(18, 2).max(axis=1)
    colors = rec.rgb("/world/rays/T1/sightings", "LineStrips3D:colors")
    assert [tuple(c) == C.FLAGGED for c in colors] == list(w_angles > 3.29)
    assert all(tuple(c) == C.SIGHTING for c, w in zip(colors, w_angles) if w <= 3.29)
    assert rec.entities("/world/images") == []  # no camera, no frusta
