"""Starting values from geodetic observations (theograph.geodesy.approximate): each construction on exact
observations of a known world, checked against that world; ambiguous and unlocatable points reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theograph.geodesy import loci
from theograph.geodesy.approximate import MIRROR, WorldObservation, approximate, locate

# world coordinates (x east, y north, z up, m)
W = {"A": (0.0, 0.0, 100.0), "B": (800.0, 100.0, 104.0), "C": (300.0, 700.0, 98.0), "D": (-200.0, 450.0, 101.0),
     "P": (420.0, 260.0, 112.5), "Q": (610.0, 480.0, 95.2), "R": (150.0, 330.0, 99.9)}
KNOWN = ("A", "B", "C", "D")


def xy(n):
    return np.array(W[n][:2])


def az(a, b):
    return loci.azimuth(xy(a), xy(b))


def dist(a, b):
    return float(np.hypot(*(xy(b) - xy(a))))


def direction_set(stand, targets, sid=None, zero=0.3):
    """Directions of one set (its zero at world azimuth ``zero``)."""
    return [WorldObservation("direction", stand, t, (az(stand, t) - zero) % (2 * math.pi), set_id=sid or stand)
            for t in targets]


def distance(a, b):
    return WorldObservation("distance", a, b, dist(a, b))


def known(names=KNOWN, heights=False):
    return ({n: xy(n) for n in names}, {n: W[n][2] for n in names} if heights else {})


def assert_located(found, names, tol=1e-6, heights=False):
    assert not found.unresolved, found.unresolved
    for n in names:
        assert np.allclose(found.xy[n], xy(n), atol=tol), (n, found.xy[n], found.how.get(n))
        if heights:
            assert abs(found.z[n] - W[n][2]) < tol, (n, found.z[n])


def test_polar_points_from_an_oriented_set_and_distances():
    obs = direction_set("A", ["B", "P", "Q"]) + [distance("A", "P"), distance("A", "Q")]
    found = locate(*known(), obs)
    assert_located(found, ["P", "Q"])
    assert found.how["P"].startswith("polar point")
    assert abs(found.orientation["A"] - 0.3) < 1e-12


def test_forward_intersection_of_two_oriented_sets():
    obs = direction_set("A", ["B", "P"]) + direction_set("C", ["D", "P"], zero=-1.1)
    found = locate(*known(), obs)
    assert_located(found, ["P"])
    assert found.how["P"].startswith("forward intersection")


def test_arc_section_chooses_the_side_a_third_distance_fits():
    obs = [distance("A", "P"), distance("B", "P"), distance("C", "P")]
    found = locate(*known(), obs)
    assert_located(found, ["P"])
    assert found.how["P"].startswith("arc section")


def test_free_station_from_a_direction_set_and_two_distances():
    # two circles meet twice; the angle between the two directions at P picks the right crossing
    obs = direction_set("P", ["A", "B"], zero=2.0) + [distance("P", "A"), distance("P", "B")]
    found = locate(*known(), obs)
    assert_located(found, ["P"])
    assert found.how["P"].startswith("free station")


def test_resection_from_directions_only_to_three_known_points():
    found = locate(*known(), direction_set("P", ["A", "B", "C"], zero=-0.7))
    assert_located(found, ["P"])
    assert found.how["P"].startswith("resection")
    # the set is oriented once P is known
    assert abs(float(np.angle(np.exp(1j * (found.orientation["P"] + 0.7))))) < 1e-9


def test_resection_from_angles_at_the_point():
    obs = [WorldObservation("angle", "P", None, (az("P", b) - az("P", a)) % (2 * math.pi), bs=a, fs=b)
           for a, b in (("A", "B"), ("B", "C"), ("C", "D"))]
    found = locate(*known(), obs)
    assert_located(found, ["P"])


def test_point_fixed_by_an_azimuth_and_directions_only():
    # nothing at P is tied to a known point but directions; the azimuth P->A orients P's set
    obs = direction_set("P", ["A", "B"], zero=1.7) + [WorldObservation("azimuth", "P", "A", az("P", "A"))]
    found = locate(*known(), obs)
    assert_located(found, ["P"])
    assert found.how["P"].startswith("forward intersection")


def test_height_difference_chain_in_both_directions():
    z0 = {"A": W["A"][2]}
    obs = [WorldObservation("dh", "A", "P", W["P"][2] - W["A"][2]),
           WorldObservation("dh", "Q", "P", W["P"][2] - W["Q"][2]),  # Q reached backwards
           WorldObservation("dh", "R", "Q", W["Q"][2] - W["R"][2])]
    found = locate({}, z0, obs)
    assert not found.unresolved
    for n in "PQR":
        assert abs(found.z[n] - W[n][2]) < 1e-12


def _slope(a, b):
    return float(np.linalg.norm(np.subtract(W[b], W[a])))


def _zenith(a, b):
    d = np.subtract(W[b], W[a])
    return math.atan2(math.hypot(d[0], d[1]), d[2])


def test_3d_polar_point_from_slope_distance_and_zenith_angle_with_heights_of_instrument_and_target():
    ih, th = 1.55, 2.0  # instrument above A, target above P: the observations refer to those
    d = np.subtract(W["P"], W["A"]) + [0.0, 0.0, th - ih]
    s, zen = float(np.linalg.norm(d)), math.atan2(math.hypot(d[0], d[1]), d[2])
    obs = direction_set("A", ["B", "P"]) + [
        WorldObservation("s-distance", "A", "P", s, from_dh=ih, to_dh=th),
        WorldObservation("z-angle", "A", "P", zen, from_dh=ih, to_dh=th)]
    found = locate(*known(heights=True), obs)
    assert_located(found, ["P"], heights=True)


def test_height_from_slope_distances_between_known_plan_positions():
    # one slope distance leaves the sign of the height difference open; the second one decides
    obs = [WorldObservation("s-distance", k, "P", _slope(k, "P")) for k in ("A", "B")]
    xy0, z0 = known(heights=True)
    found = locate(xy0 | {"P": xy("P")}, z0, obs, want_z={"P"})
    assert not found.unresolved and abs(found.z["P"] - W["P"][2]) < 1e-9
    assert "slope distance" in found.how["P.z"]


def test_vectors_carry_positions():
    obs = [WorldObservation("vector", "A", "P", np.subtract(W["P"], W["A"])),
           WorldObservation("vector", "Q", "P", np.subtract(W["P"], W["Q"]))]
    found = locate(*known(("A",), heights=True), obs)
    assert_located(found, ["P", "Q"], heights=True)


def test_sphere_intersection_from_slope_distances_to_four_points():
    obs = [WorldObservation("s-distance", k, "P", _slope(k, "P")) for k in KNOWN]
    found = locate(*known(heights=True), obs, want_z={"P"})
    assert_located(found, ["P"], heights=True, tol=1e-6)
    assert found.how["P"].startswith("sphere intersection")


def test_inserted_traverse_in_a_local_frame():
    # A - R - P - Q - B: angles at the inner points only, no orientation at either end
    pts = ["A", "R", "P", "Q", "B"]
    obs = [distance(a, b) for a, b in zip(pts, pts[1:])]
    obs += [WorldObservation("angle", m, None, (az(m, f) - az(m, b)) % (2 * math.pi), bs=b, fs=f)
            for b, m, f in zip(pts, pts[1:], pts[2:])]
    found = locate(*known(), obs)
    assert_located(found, ["R", "P", "Q"], tol=1e-6)
    assert all("local frame" in found.how[n] for n in ("R", "P", "Q") if "seed" not in found.how[n])


def test_noisy_observations_still_give_close_starting_values():
    rng = np.random.default_rng(3)
    obs = direction_set("P", ["A", "B", "C", "D"], zero=0.4) + [distance("P", k) for k in KNOWN]
    for o in obs:
        o.value += rng.normal(0, 1e-4 if o.kind == "direction" else 0.01)
    found = locate(*known(), obs)
    assert np.hypot(*(found.xy["P"] - xy("P"))) < 0.1


def test_a_network_tied_by_distances_to_two_points_only_is_reported_as_mirrored():
    obs = [distance("A", "P"), distance("B", "P"), distance("A", "Q"), distance("B", "Q"), distance("P", "Q")]
    found = locate(*known(("A", "B")), obs)
    assert found.unresolved == {"P": MIRROR, "Q": MIRROR}
    assert "P" not in found.xy and "Q" not in found.xy
    assert "P, Q: two positions, mirror images" in found.message()
    # one rough position (5 m off) decides which image: Q lands near its true place, not its mirror image
    hint = known(("A", "B"))[0] | {"P": xy("P") + [4.0, -3.0]}
    assert np.hypot(*(locate(hint, {}, obs).xy["Q"] - xy("Q"))) < 0.5


def test_what_a_point_that_cannot_be_located_is_missing():
    obs = direction_set("A", ["P"]) + [distance("P", "Q")]
    found = locate(*known(("A",)), obs)
    assert set(found.unresolved) == {"P", "Q"}
    assert "direction from A (its set has no located target to orient it)" in found.unresolved["P"]
    assert "distance to Q (not located)" in found.unresolved["P"]
    msg = found.message()
    assert msg.startswith("cannot compute approximate coordinates of 2 point(s)")


def test_approximate_fills_the_dicts_in_place_and_returns_the_orientations():
    xy0, z0 = known()
    obs = direction_set("A", ["B", "P"]) + [distance("A", "P")]
    ori = approximate(xy0, z0, obs)
    assert np.allclose(xy0["P"], xy("P")) and abs(ori["A"] - 0.3) < 1e-12


@pytest.mark.parametrize("fn,args,expected", [
    (loci.ray_ray, ((0, 0), 0.0, (10, 0), -math.pi / 4), [(0, 10)]),
    (loci.ray_ray, ((0, 0), 0.0, (10, 0), 0.0), []),
    (loci.ray_circle, ((0, -20), 0.0, (0, 0), 5.0), [(0, -5), (0, 5)]),
    (loci.circle_circle, ((0, 0), 5.0, (8, 0), 5.0), [(4, -3), (4, 3)]),
    (loci.circle_circle, ((0, 0), 1.0, (8, 0), 1.0), []),
])
def test_plane_loci(fn, args, expected):
    got = sorted(tuple(np.round(p, 9)) for p in fn(*args))
    assert got == sorted(tuple(map(float, e)) for e in expected)


def test_inscribed_angle_arcs_and_spheres_and_similarity():
    a, b, p = np.array([0.0, 0.0]), np.array([10.0, 0.0]), np.array([3.0, 4.0])
    alpha = loci.azimuth(p, b) - loci.azimuth(p, a)
    assert any(abs(np.hypot(*(p - c)) - r) < 1e-9 for c, r in loci.arc_circles(a, b, alpha))
    assert loci.sees(p, a, b, alpha) and not loci.sees(p * [1, -1], a, b, alpha)
    K = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10.0]])
    x = np.array([2.0, 3.0, 4.0])
    r = np.linalg.norm(K - x, axis=1)
    assert np.allclose(loci.spheres(K, r)[0], x)
    two = loci.spheres(K[:3], r[:3])
    assert len(two) == 2 and any(np.allclose(s, x) for s in two) and any(np.allclose(s, x * [1, 1, -1]) for s in two)
    local = np.array([[0.0, 0.0], [0.0, 5.0], [3.0, 1.0]])
    rot = np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]])
    world = local @ rot.T + [100.0, -20.0]
    f, rms = loci.similarity(local[:2], world[:2])
    assert rms < 1e-9 and np.allclose(f(local[2]), world[2])
