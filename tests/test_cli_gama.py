"""``theograph gama FILE.gkf [--compare FILE.xml]`` on GNU Gama's own example networks: the printed
coordinates and sigmas against Gama's adjustment XML (independent truth), --json, and one-line errors.

The networks live outside the repository (../shared/peer-data/gnu-gama relative to the repo root); the
tests that need them skip with a message where they are absent.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from theograph.cli import main

REPO = Path(__file__).resolve().parent.parent
GAMA = REPO / ".." / "shared" / "peer-data" / "gnu-gama"
FILES = sorted(str(p.relative_to(GAMA)) for p in GAMA.rglob("*.gkf")) if GAMA.is_dir() else []
needs_data = pytest.mark.skipif(not (GAMA / "local_3d.gkf").is_file(),
                                reason=f"GNU Gama peer data not found at {GAMA.resolve()}")

NETWORKS = [  # (file, --gama-covariance): 3-D free network ('sw' axes), 2-D free, fixed levelling, GNSS vectors
    ("local_3d.gkf", False),
    ("krumm/2D/Benning85.gkf", False),
    ("mikhail-7.4.gkf", False),
    ("krumm/3D/Ghilani_GNSS_Baselines.gkf", True),
]


def _run(capsys, *argv):
    capsys.readouterr()
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _error_line(err: str) -> str:
    """The one error line (progress lines start with the elapsed time)."""
    lines = [ln for ln in err.splitlines() if ln.startswith("theograph: error:")]
    assert len(lines) == 1, err
    return lines[0]


@needs_data
@pytest.mark.parametrize("name, as_gama", NETWORKS)
def test_json_coordinates_and_sigmas_match_gama(capsys, name, as_gama):
    from theograph.gama import read_gama_result

    gkf = GAMA / name
    xml = gkf.with_suffix(".xml")
    argv = ["gama", gkf, "--compare", xml, "--json", "-q"] + (["--gama-covariance"] if as_gama else [])
    code, out, err = _run(capsys, *argv)
    assert code == 0 and err == ""
    s = json.loads(out)
    ref = read_gama_result(xml)
    assert s["ok"] and s["converged"] and s["dof"] == ref.dof
    assert s["sigma0"] == pytest.approx(ref.sigma_aposteriori, rel=1e-4, abs=1e-6)
    assert set(s["points"]) == set(ref.adjusted)
    for pid, axes in ref.adjusted.items():
        assert set(s["points"][pid]) == set(axes)
        for ax, v in axes.items():
            assert abs(s["points"][pid][ax]["value_m"] - v) < 1e-5  # 0.01 mm
            assert abs(s["points"][pid][ax]["sigma_mm"] - ref.sigma_mm(pid, ax)) < 0.01
    assert [o["point"] for o in s["orientations"]] == [o[0] for o in ref.orientations]
    for o, (_, _, gon) in zip(s["orientations"], ref.orientations):
        assert abs(o["value_gon"] - gon) < 2e-6  # Gama prints 1e-6 gon
    c = s["comparison"]
    assert c["agrees"] and c["dof"] == {"theograph": ref.dof, "gama": ref.dof} and c["differences"] == []
    # Gama prints covariances of 'en' with left-handed angles for its y-reflected frame, and says nothing else
    assert [n for n in c["notes"] if "y reflected" not in n] == []
    assert bool(c["notes"]) == (s["axes_xy"] == "en")
    assert c["max_sigma0_relative"] < 1e-3
    assert c["max_coordinate_mm"] < 0.01 and c["max_sigma_mm"] < 0.01
    assert c["max_residual_mm"] < 0.01 and c["max_residual_cc"] < 0.01 and c["max_orientation_cc"] < 0.01
    assert s["datum"]


@needs_data
def test_text_output(capsys):
    gkf = GAMA / "krumm" / "2D" / "Benning85.gkf"
    code, out, err = _run(capsys, "gama", gkf, "--compare", gkf.with_suffix(".xml"))
    assert code == 0
    assert "dof = 4, s0 = 3.96124" in out and "sigmas a posteriori" in out
    assert "datum: free network: inner constraints" in out
    assert re.search(r"^  4 +999\.99231 +0\.01668 +- +1\.93/1\.97/-$", out, re.M), out
    assert "orientation" in out and "agrees within 0.01 mm / 0.01 cc / s0 0.001 relative" in out
    assert "adjusting" in err  # progress on stderr
    code, out, err = _run(capsys, "gama", GAMA / "local_3d.gkf", "-q")
    assert code == 0 and err == "" and "Compared with" not in out and "sigmas a priori" in out


def test_missing_and_malformed_files(capsys, tmp_path):
    code, out, err = _run(capsys, "gama", tmp_path / "none.gkf")
    assert code == 2
    assert _error_line(err) == f"theograph: error: {tmp_path / 'none.gkf'}: file not found"
    bad = tmp_path / "bad.gkf"
    bad.write_text('<?xml version="1.0"?>\n<gama-local>\n<network>\n</gama-local>\n')
    code, out, err = _run(capsys, "gama", bad, "--json", "-q")
    s = json.loads(out)
    assert code == 2 and s["ok"] is False and s["exit_code"] == 2
    assert s["error"].startswith(f"{bad}, line 4: not well-formed XML")
    assert _error_line(err) == f"theograph: error: {s['error']}"


def test_bad_attribute_names_file_line_and_field(capsys, tmp_path):
    net = tmp_path / "net.gkf"
    net.write_text('<?xml version="1.0"?>\n<gama-local>\n<network axes-xy="ne">\n<parameters sigma-apr="10" />\n'
                   '<points-observations>\n<point id="A" x="0" y="0" fix="xy"/>\n'
                   '<point id="B" x="1O.5" y="0" adj="xy"/>\n</points-observations>\n</network>\n</gama-local>\n')
    code, out, err = _run(capsys, "gama", net, "-q")
    assert code == 2
    assert _error_line(err) == f"theograph: error: {net}, line 7, field 'x': <point> x='1O.5' is not a number"


@needs_data
def test_compare_with_a_file_that_is_no_gama_result(capsys, tmp_path):
    other = tmp_path / "other.xml"
    other.write_text('<?xml version="1.0"?>\n<something/>\n')
    code, out, err = _run(capsys, "gama", GAMA / "local_3d.gkf", "--compare", other)
    assert code == 2 and "expected <gama-local-adjustment>, got <something>" in err and str(other) in err


@needs_data
def test_datum_defect_without_constrained_points_is_exit_3(capsys, tmp_path):
    src = (GAMA / "krumm" / "2D" / "Benning85.gkf").read_text()
    # Benning85 is a free network held by inner constraints on capitals: make them ordinary points
    lowered = re.sub(r"adj=(['\"])([A-Za-z]+)\1", lambda m: f"adj='{m.group(2).lower()}'", src)
    assert lowered != src
    net = tmp_path / "free.gkf"
    net.write_text(lowered)
    code, out, err = _run(capsys, "gama", net, "--json", "-q")
    s = json.loads(out)
    assert code == 3 and s["ok"] is False and "datum defect" in s["error"] and "constrained" in s["error"]
    assert _error_line(err) == f"theograph: error: {s['error']}"


@needs_data
def test_starting_values_computed_from_the_observations(capsys):
    """Niemeier's free stations: with --ignore-approximate both stations are located by resection from
    their directions and distances, and the result still agrees with Gama's."""
    gkf = GAMA / "krumm" / "2D" / "Niemeier_DistanceDirection_fix.gkf"
    code, out, err = _run(capsys, "gama", gkf, "--ignore-approximate", "--compare", gkf.with_suffix(".xml"),
                          "--json", "-q")
    s = json.loads(out)
    assert code == 0 and s["comparison"]["agrees"] and s["comparison"]["differences"] == []
    assert set(s["computed_starting_values"]) == {"Z108", "Z110"}
    assert all(v.startswith("free station") for v in s["computed_starting_values"].values())
    code, out, err = _run(capsys, "gama", gkf, "--ignore-approximate")
    assert code == 0 and "starting values computed for 2 point(s):" in out and "Z108: free station" in out


def _gama_match(row, pool):
    """Gama's result observation of one row of our observation tests (kind, ends, component), taken from
    ``pool``."""
    for g in pool:
        if g.kind != row["kind"] or g.component != row["component"]:
            continue
        ends = (f"{g.frm}: {g.bs}->{g.fs}" if g.kind == "angle" else g.frm if g.kind == "coordinates"
                else f"{g.frm}->{g.to}")
        if ends == row["observation"]:
            pool.remove(g)
            return g
    raise AssertionError(f"no Gama observation for {row}")


@needs_data
@pytest.mark.parametrize("name", FILES)
def test_observation_tests_name_each_row_and_match_gama(capsys, name):
    """Each row of the observation tests is one Gama observation row (kind, ends, component in Gama's axes:
    cube-1 has 'ne' axes, whose x is theograph's world y), with Gama's residual (adjusted - observed, mm or
    cc, in Gama's sign) and redundancy number; the redundancy numbers add up to the degrees of freedom."""
    from theograph.gama.compare import gama_redundancy
    from theograph.gama.results import read_gama_result
    from theograph.units import cc_from_rad, rad_from_gon, wrap_pi

    gkf = GAMA / name
    code, out, _ = _run(capsys, "gama", gkf, "--json", "-q", "--gama-covariance")
    assert code == 0
    s = json.loads(out)
    if s["dof"] == 0:
        assert "observation_tests" not in s
        return
    rows = s["observation_tests"]["rows"]
    assert sum(r["redundancy"] for r in rows) == pytest.approx(s["dof"], abs=1e-6)
    pool = list(read_gama_result(gkf.with_suffix(".xml")).observations)
    assert len(rows) == len(pool)
    for r in rows:
        g = _gama_match(r, pool)
        v = float(cc_from_rad(wrap_pi(rad_from_gon(g.adj - g.obs)))) if r["unit"] == "cc" else (g.adj - g.obs) * 1e3
        assert r["residual"] == pytest.approx(v, abs=1e-3), r
        assert abs(r["redundancy"] - gama_redundancy(g)) < 6e-5, r
        assert r["line"] > 0 and r["unit"] == ("cc" if r["kind"] in ("direction", "angle", "azimuth", "z-angle") else "mm")
    assert pool == []


@needs_data
def test_text_table_gives_the_kind_of_each_row(capsys):
    """Benning85 has a direction and a distance 2->3: the table tells them apart by kind, each with the
    residual Gama printed for it (direction +3.916 cc, distance +0.420 mm)."""
    code, out, _ = _run(capsys, "gama", GAMA / "krumm/2D/Benning85.gkf", "-q")
    assert code == 0
    assert "observation tests (alpha 0.001): Baarda w with the a-priori sigmas" in out and "r %" in out
    assert re.search(r"^ +41 2->3 +direction +3\.916 cc ", out, re.M), out
    assert re.search(r"^ +54 2->3 +distance +0\.420 mm ", out, re.M), out
    code, out, _ = _run(capsys, "gama", GAMA / "cube-1.gkf", "-q")
    assert re.search(r"^ +\d+ \S+->\S+ +vector d[xyz] ", out, re.M), out


def _tau_critical(alpha, dof):
    """Pope's critical tau from Student's t (Pope 1976): sqrt(f t^2 / (f - 1 + t^2)), t at f - 1 dof."""
    import scipy.stats

    t = scipy.stats.t.ppf(1 - alpha / 2, dof - 1)
    return (dof * t * t / (dof - 1 + t * t)) ** 0.5


@needs_data
def test_tau_beyond_its_critical_value_is_marked(capsys):
    """Wolf's 3-D distances and zenith angles (dof 5, s0 / sigma-apr 0.47): no w beyond 3.29, but the slope
    distance 4->P has |tau| 2.20 above its critical 2.18, and only that row is marked, as tau."""
    gkf = GAMA / "krumm/3D/Wolf_3D_DistanceVerticalAngle_fix.gkf"
    code, out, _ = _run(capsys, "gama", gkf, "--json", "-q")
    t = json.loads(out)["observation_tests"]
    assert t["critical_tau"] == pytest.approx(_tau_critical(0.001, 5), rel=1e-12)
    assert t["tau_can_reject"] and t["flagged_w"] == 0 and t["flagged_tau"] == 1
    over = [r for r in t["rows"] if abs(r["tau"]) > t["critical_tau"]]
    assert [(r["observation"], r["kind"]) for r in over] == [("4->P", "s-distance")]
    assert over[0]["flagged_tau"] and not over[0]["flagged_w"]
    assert all(abs(r["tau"]) <= t["tau_max"] + 1e-9 for r in t["rows"])
    code, out, _ = _run(capsys, "gama", gkf, "-q")
    assert "0 row(s) flagged by w, 1 by tau" in out
    marked = [ln for ln in out.splitlines() if "<-" in ln]
    assert len(marked) == 1 and re.search(r"4->P +slope distance .*<- tau$", marked[0]), marked


@needs_data
@pytest.mark.parametrize("name, dof", [("krumm/2D/Ghilani15_4_Angle_fix.gkf", 2), ("krumm/2D/Benning85.gkf", 4),
                                       ("krumm/2D/Ghilani14_5_Distance_fix.gkf", 1)])
def test_tau_test_that_cannot_reject_says_so(capsys, name, dof):
    """With 1, 2 or 4 degrees of freedom the critical tau is at least 0.99 sqrt(dof), the largest |tau|
    there is (Ghilani 15.4 has a w of 3.78 beyond 3.29 but a tau of 1.41 = sqrt(2))."""
    code, out, _ = _run(capsys, "gama", GAMA / name, "--json", "-q")
    t = json.loads(out)["observation_tests"]
    assert t["tau_max"] == pytest.approx(dof ** 0.5) and not t["tau_can_reject"] and t["flagged_tau"] == 0
    if dof > 1:
        assert t["critical_tau"] == pytest.approx(_tau_critical(0.001, dof), rel=1e-12)
        assert t["critical_tau"] >= 0.99 * dof ** 0.5
    else:
        assert t["critical_tau"] is None  # infinite: no critical value
    code, out, _ = _run(capsys, "gama", GAMA / name, "-q")
    assert (f"the tau test cannot reject here: with {dof} degree(s) of freedom |tau| is at most sqrt({dof}) = "
            f"{dof ** 0.5:.2f} and ") in out
    code, out, _ = _run(capsys, "gama", GAMA / "krumm/3D/Ghilani_GNSS_Baselines.gkf", "-q")
    assert "the tau test cannot reject" not in out  # dof 27: critical 3.06 < sqrt(27)


@needs_data
@pytest.mark.parametrize("name", ["krumm/2D/Ghilani16_2_DistanceAngleAzimuth_fix.gkf",
                                  "krumm/2D/Ghilani_Wolf_Distance_Angle.gkf", "krumm/2D/Benning88_Distance_fix.gkf"])
def test_rows_with_too_little_redundancy_are_not_tested(capsys, name):
    """Rows whose redundancy number is below MIN_REDUNDANCY (Gama's f says which: an azimuth between the two
    fixed points of Ghilani 16.2 and Ghilani-Wolf, r = 3e-15 and -2e-9 here, 0 in Gama) are not tested: JSON
    ``tested: false`` without w and tau, the header counts them, the table says 'not tested' and shows their
    redundancy as 0, not as a negative number."""
    from theograph.gama.compare import gama_redundancy
    from theograph.gama.results import read_gama_result
    from theograph.results import MIN_REDUNDANCY

    gkf = GAMA / name
    ref = read_gama_result(gkf.with_suffix(".xml"))
    code, out, _ = _run(capsys, "gama", gkf, "--json", "-q")
    t = json.loads(out)["observation_tests"]
    assert t["min_redundancy"] == MIN_REDUNDANCY
    low = sorted(gama_redundancy(g) < MIN_REDUNDANCY for g in ref.observations)
    untested = [r for r in t["rows"] if not r["tested"]]
    assert t["not_tested"] == len(untested) == sum(low)
    pool = list(ref.observations)
    for r in t["rows"]:
        g = _gama_match(r, pool)
        assert r["tested"] == (gama_redundancy(g) >= MIN_REDUNDANCY), r
        assert 0.0 <= r["redundancy"] <= 1.0
        if not r["tested"]:
            assert r["w"] is None and r["tau"] is None and not r["flagged_w"] and not r["flagged_tau"]
    code, out, _ = _run(capsys, "gama", gkf, "-q")
    if untested:
        assert f"; {len(untested)} row(s) not tested (redundancy below {MIN_REDUNDANCY:g}" in out
        shown = [ln for ln in out.splitlines() if "not tested" in ln and "observation tests" not in ln]
        assert len(shown) == len(untested)
        assert all(re.search(r" (\d+\.\d) +not tested", ln) for ln in shown), shown
    assert " -0.0 " not in out


@needs_data
@pytest.mark.parametrize("name", FILES)
def test_global_test_against_gamas(capsys, name):
    """The chi-square test of the variance factor at the file's conf-pr (95 %) against Gama's: the ratio
    s0 / sigma-apr, its bounds (3 printed decimals) and passed / failed (mikhail-7.4: s0 63.6 against
    sigma-apr 10, too large; the Ghilani GNSS baselines 0.707 below 0.735, too small); in words, why it
    fails.  Gama does not test networks with sigma-act="apriori" (it prints bounds 0); we do."""
    from theograph.gama.results import read_gama_result

    gkf = GAMA / name
    ref = read_gama_result(gkf.with_suffix(".xml"))
    code, out, _ = _run(capsys, "gama", gkf, "--json", "-q", "--gama-covariance")
    s = json.loads(out)
    if ref.dof == 0:
        assert "global_test" not in s
        return
    g = s["global_test"]
    assert g["dof"] == ref.dof and g["alpha"] == pytest.approx(1 - ref.probability)
    assert g["ratio"] == pytest.approx(ref.ratio if ref.upper else s["sigma0"] / s["sigma_apriori"], abs=5e-4)
    assert g["lower"] == pytest.approx(g["ratio_bounds"][0] ** 2) and g["upper"] == pytest.approx(g["ratio_bounds"][1] ** 2)
    if ref.upper:
        assert g["ratio_bounds"] == pytest.approx([ref.lower, ref.upper], abs=5e-4)
        assert g["passed"] == (ref.test == "passed")
    verdict = "passed" if g["ratio_bounds"][0] <= g["ratio"] <= g["ratio_bounds"][1] else (
        "too large" if g["ratio"] > g["ratio_bounds"][1] else "too small")
    assert g["verdict"] == verdict
    code, out, _ = _run(capsys, "gama", gkf, "-q", "--gama-covariance")
    line = next(ln for ln in out.splitlines() if "global test" in ln)
    assert line.strip() == g["text"]
    if verdict == "passed":
        assert line.startswith("  global test: variance factor ") and "agree with the a-priori sigmas" in line
    else:
        assert line.startswith("  global test REJECTED: variance factor ")
        assert ("blunders, or sigmas too small" if verdict == "too large" else "sigmas too large") in line
    lo, hi = g["ratio_bounds"]
    assert f"s0 / sigma-apr = {g['ratio']:.3f}, accepted in [{lo:.3f}, {hi:.3f}]" in out


@needs_data
def test_datum_and_description_in_words(capsys):
    """The datum names the fixed and constrained points and the defect in words (no Python list); the
    description is cut at a word boundary."""
    gkf = GAMA / "krumm/2D/Benning85.gkf"
    code, out, _ = _run(capsys, "gama", gkf, "-q")
    datum = next(ln for ln in out.splitlines() if ln.startswith("  datum: "))
    assert datum == ("  datum: free network: inner constraints (minimum norm of the corrections) on the constrained "
                     "coordinates x, y of points 1, 2, 3 and 4, removing the datum defect (translations in x and y, "
                     "rotation about z: 3 conditions)")
    first = out.splitlines()[0]
    desc = " ".join(re.search(r"<description>(.*)</description>", gkf.read_text(), re.S).group(1).split())
    shown = first.split(f"{gkf}: ", 1)[1]
    assert len(desc) > 100 and len(shown) <= 100 and shown.endswith(" ...")
    assert desc.startswith(shown[:-4]) and desc[len(shown) - 4] == " "  # cut between two words
    # fixed points: the file's fix='xy' points, whatever else is constant in the adjustment
    gkf = GAMA / "krumm/2D/Benning83_DistanceDirection_fix.gkf"
    fixed = re.findall(r"<point id='([^']+)'[^>]*fix='xy'", gkf.read_text())
    code, out, _ = _run(capsys, "gama", gkf, "-q")
    names = f"{', '.join(fixed[:-1])} and {fixed[-1]}" if len(fixed) > 1 else fixed[0]
    assert f"  datum: fixed coordinates x, y of point{'s' if len(fixed) > 1 else ''} {names}\n" in out


@needs_data
def test_compare_hints_at_gama_covariance_where_it_matters(capsys):
    """Read rigorously, the Ghilani GNSS baselines ('en', correlated vectors) differ from Gama by 0.04 mm: the
    output says why and names --gama-covariance; with it they agree and no hint is given.  A comparison that
    differs for other reasons (another network's result) gets no such hint."""
    gkf = GAMA / "krumm/3D/Ghilani_GNSS_Baselines.gkf"
    code, out, _ = _run(capsys, "gama", gkf, "--compare", gkf.with_suffix(".xml"), "-q")
    assert code == 3 and "DIFFERS by more than" in out
    assert re.search(r"^  hint: gama-local reads the vector and coordinate covariances of a right-handed axes-xy "
                     r"\('en'\) with y reflected .*--gama-covariance reads them that way", out, re.M), out
    code, out, _ = _run(capsys, "gama", gkf, "--compare", gkf.with_suffix(".xml"), "--json", "-q")
    s = json.loads(out)
    c = s["comparison"]
    assert not c["agrees"] and 0.03 < c["max_coordinate_mm"] < 0.05 and len(c["hints"]) == 1
    assert code == 3 and s["ok"] is False and s["exit_code"] == 3
    code, out, _ = _run(capsys, "gama", gkf, "--compare", gkf.with_suffix(".xml"), "--gama-covariance", "--json", "-q")
    c = json.loads(out)["comparison"]
    assert c["agrees"] and c["hints"] == []
    other = GAMA / "krumm/2D/Benning83_DistanceDirection_fix.gkf"
    code, out, _ = _run(capsys, "gama", other, "--compare", GAMA / "krumm/2D/Benning85.xml", "-q")
    assert "DIFFERS" in out and "hint:" not in out
    # the convention changes nothing for left-handed axes ('ne', cube-1's correlated vectors) or without
    # covariance matrices
    from theograph.gama import read_gkf
    from theograph.gama.build import covariance_convention_matters

    assert covariance_convention_matters(read_gkf(gkf))
    assert not covariance_convention_matters(read_gkf(GAMA / "cube-1.gkf"))
    assert not covariance_convention_matters(read_gkf(other))


@needs_data
def test_ignore_approximate_says_what_it_ignored(capsys):
    """Benning85's points are all constrained (adj='XY'): --ignore-approximate ignores nothing and says
    why; Niemeier's two adjusted points lose their coordinates, the fixed ones keep theirs."""
    gkf = GAMA / "krumm/2D/Benning85.gkf"
    code, out, _ = _run(capsys, "gama", gkf, "--ignore-approximate", "-q")
    assert code == 0
    assert re.search(r"^  --ignore-approximate: no approximate values were ignored: every coordinate of an adjusted "
                     r"point the file gives is constrained \(x, y of points 1, 2, 3 and 4; adj in capitals\)", out, re.M)
    assert "free network's datum" in out
    code, out, _ = _run(capsys, "gama", gkf, "--ignore-approximate", "--json", "-q")
    s = json.loads(out)["ignore_approximate"]
    assert s["ignored_coordinates"] == [] and s["ignored_orientations"] == []
    assert s["kept_constrained"] == ["1.xy", "2.xy", "3.xy", "4.xy"]
    code, out, _ = _run(capsys, "gama", gkf, "-q")
    assert "--ignore-approximate" not in out
    gkf = GAMA / "krumm/2D/Niemeier_DistanceDirection_fix.gkf"
    adjusted = re.findall(r"<point id='([^']+)'[^>]*adj='xy'", gkf.read_text())
    code, out, _ = _run(capsys, "gama", gkf, "--ignore-approximate", "--json", "-q")
    s = json.loads(out)["ignore_approximate"]
    assert s["ignored_coordinates"] == [f"{p}.xy" for p in adjusted] and s["kept_constrained"] == []
    assert s["text"] == f"ignored the approximate coordinates x, y of points {' and '.join(adjusted)}: computed " \
                        "from the observations"


# ------------------------------------------------------------------ the shipped, simulated network
def test_the_shipped_network_is_what_the_simulation_writes():
    """theograph/data/gama holds theograph.simulate.gama.demo_network()'s output; after a change there,
    write_demo_network('theograph/data/gama') writes it again."""
    from theograph.gama.gkf import network_directory
    from theograph.simulate.gama import demo_network

    text, truth = demo_network()
    assert (network_directory() / "demo.gkf").read_text(encoding="utf-8") == text
    assert json.loads((network_directory() / "demo.truth.json").read_text(encoding="utf-8")) == truth
    assert len(text.splitlines()) < 40  # tiny


def test_gama_demo_solves_from_any_folder_and_reaches_the_truth(tmp_path, monkeypatch, capsys):
    from theograph.gama.gkf import network_directory

    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(capsys, "gama", "demo", "--json", "-q")
    s = json.loads(out)
    assert code == 0 and s["ok"] and s["converged"] and s["dof"] == 11
    assert Path(s["network"]) == network_directory() / "demo.gkf" and s["global_test"]["passed"]
    truth = json.loads((network_directory() / "demo.truth.json").read_text())["points"]
    assert set(s["points"]) == {"P1", "P2", "P3"}
    for pid, axes in s["points"].items():
        for ax in "xy":
            error_mm = 1000 * (axes[ax]["value_m"] - truth[pid][ax])
            assert abs(error_mm) < 4 * axes[ax]["sigma_mm"], (pid, ax, error_mm)
    assert not list(tmp_path.iterdir())  # nothing written


def test_the_printed_gama_command_lines_work(tmp_path, monkeypatch, capsys):
    """The README's quick start and 'theograph gama --help' name the shipped network; each line runs."""
    import shlex

    from theograph.cli import build_parser

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    quick = readme[readme.index("## Two commands"):readme.index("## Data flow")]
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["gama"]
    lines = re.findall(r"`(theograph gama demo[^`]*)`", quick) + \
        [ln.split("(")[0].strip() for ln in sub.epilog.splitlines() if ln.strip().startswith("theograph gama demo")]
    assert len(lines) >= 2
    monkeypatch.chdir(tmp_path)
    for line in lines:
        code, out, err = _run(capsys, *shlex.split(line)[1:], "-q")
        assert code == 0 and "P3" in out, (line, err)
    code, _, err = _run(capsys, "gama", "dmeo")
    assert code == 2 and "no file 'dmeo' and no shipped network of that name; did you mean 'demo'?" in err
