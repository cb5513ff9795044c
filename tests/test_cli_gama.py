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
    assert _error_line(err) == f"theograph: error: {tmp_path / 'none.gkf'}: cannot read: No such file or directory"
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


@needs_data
def test_observation_tests_are_printed_and_match_gamas_redundancy(capsys):
    from theograph.gama.compare import gama_redundancy
    from theograph.gama.results import read_gama_result

    code, out, _ = _run(capsys, "gama", GAMA / "krumm/2D/Benning85.gkf", "--json")
    assert code == 0
    s = json.loads(out)
    t = s["observation_tests"]
    rows = t["rows"]
    # the redundancy numbers add up to the degrees of freedom, and match Gama's f (as a multiset: Gama
    # lists its observations in its own order)
    assert sum(r["redundancy"] for r in rows) == pytest.approx(s["dof"], abs=1e-9)
    ref = read_gama_result(GAMA / "krumm/2D/Benning85.xml")
    ours = sorted(r["redundancy"] for r in rows)
    theirs = sorted(gama_redundancy(g) for g in ref.observations)
    assert len(ours) == len(theirs)
    assert max(abs(a - b) for a, b in zip(ours, theirs)) < 6e-5
    code, out, _ = _run(capsys, "gama", GAMA / "krumm/2D/Benning85.gkf")
    assert "observation tests (alpha 0.001): Baarda w with the a-priori sigmas" in out and "r %" in out
