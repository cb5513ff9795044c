"""The HTML report (theograph.report): what the page says, checked against the result it was made from.

Inputs are real solves: the single-station example (examples/single_station_calibration.py), the same
with a planted blunder or with an undetermined parameter, and the three-station demo project.  The
browser rendering is checked in test_report_browser.py; the builders here are shared with it.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import re
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
from scripts import EXAMPLES, load_script

from theograph.errors import FileFormatError, InputError
from theograph.report import Options, render_report, write_report
from theograph.results import add_test_values, result_to_dict, save_result, write_json_atomic

BLUNDER_OBS = 37
BLUNDER_PX = (6.0, -4.0)


def _example_module():
    return load_script(EXAMPLES / "single_station_calibration.py", "single_station_example")


def example_result():
    """The example's own solve (its main())."""
    return _example_module().main(verbose=False)["result"]


def blunder_result():
    """The example's data with observation BLUNDER_OBS shifted by BLUNDER_PX; returns (result, label)."""
    from theograph.simulate.single_station import single_station
    from theograph.solver import SolverSettings, solve

    ex = _example_module()
    sc = single_station(seed=3, face_right=True)
    sc.uv[BLUNDER_OBS] += BLUNDER_PX
    result = solve(ex.build(sc), SolverSettings())
    label = result.residuals[0].labels[BLUNDER_OBS]
    return result, label


def deficient_result():
    """The example with the index error also free: camera images cannot tell it from the mount pitch."""
    from theograph.simulate.single_station import single_station
    from theograph.solver import SolverSettings, solve

    ex = _example_module()
    ex.STATION_FREE = ex.STATION_FREE + ("index_error",)
    sc = single_station(seed=3, face_right=True)
    return solve(ex.build(sc), SolverSettings(on_deficiency="report", max_iterations=30))


def pan_tilt_result(out: Path) -> Path:
    """The pan_tilt scenario simulated and calibrated from the image size alone: calibrate computes the
    starting values (its notes are in the result), and the control points, far more precise than the
    images, have residual rows with redundancy numbers too small to be tested."""
    from theograph.cli import main
    from theograph.project.scenario import load_scenario, scenario_path, simulate

    sim = simulate(load_scenario(scenario_path("pan_tilt")), out / "project")
    assert main(["calibrate", str(sim.project), "--out", str(out / "out"), "-q"]) == 0
    return out / "out" / "calibration.json"


def demo_results(out: Path):
    """The three-station demo project (calibration and intersection result files)."""
    from theograph.cli.demo import run_demo

    run_demo(out, extras=False)
    return out / "calibration.json", out / "intersection.json"


class _Text(HTMLParser):
    """Visible text of a page (no style element content), whitespace collapsed."""

    def __init__(self):
        super().__init__()
        self.parts, self._skip = [], 0

    def handle_starttag(self, tag, attrs):
        if tag in ("style", "script"):
            self._skip += 1

    def handle_endtag(self, tag):
        if tag in ("style", "script"):
            self._skip -= 1

    def handle_data(self, data):
        if not self._skip:
            self.parts.append(data)


class _Tags(HTMLParser):
    """Names and attributes of the real (parsed) tags of a page."""

    def __init__(self):
        super().__init__()
        self.names, self.attrs = set(), []

    def handle_starttag(self, tag, attrs):
        self.names.add(tag)
        self.attrs += [(k, v or "") for k, v in attrs]


def page_text(markup: str) -> str:
    p = _Text()
    p.feed(markup)
    return " ".join(" ".join(p.parts).split())


def section_of(page: str, sid: str, next_sid: str) -> str:
    """The markup from the element with id ``sid`` to the one with id ``next_sid``."""
    return page[page.index(f'id="{sid}"'):page.index(f'id="{next_sid}"')]


def table_rows(markup: str, cls: str) -> list[list[str]]:
    """The visible text of each cell of the body rows of the tables of class ``cls`` in ``markup``."""
    out = []
    for table in re.findall(rf'<table class="{cls}">(.*?)</table>', markup, re.S):
        body = table.split("<tbody>", 1)[1]
        out += [[page_text(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", r, re.S)]
                for r in re.findall(r"<tr[^>]*>(.*?)</tr>", body, re.S)]
    return out


def parameter_cells(page: str) -> dict[tuple[str, str], list[str]]:
    """(variable, parameter) -> cells (name, estimate, sigma, state, meaning) of the parameter tables."""
    out = {}
    section = section_of(page, "parameters", "points")
    for var, chunk in re.findall(r'<h[34] id="(?:station|mount|camera)-([^"]+)">(.*?)(?=<h[34] id=|$)', section, re.S):
        for row in table_rows(chunk, "params"):
            out[(html.unescape(var), row[0])] = row
    return out


def _minus(text: str) -> str:
    return text.replace("-", "\u2212")


def message_in_arcsec(finding) -> tuple[str, str]:
    """(shift, message) of a finding with angles only, as the report should show them: the shift in
    arcseconds, scaled to 1\u2033 in its largest component, in place of the analysis' plain-text shift
    ('-1" in S1.index_error, ...')."""
    cmax = max(abs(c) for c in finding.coefficients)
    assert set(finding.units) == {"rad"}
    shift = ", ".join(f"{_minus(f'{c / cmax:+.3g}')}\u2033 in {n}"
                      for c, n in zip(finding.coefficients, finding.parameters))
    return shift, re.sub(r'\([^()]*" in [^()]*\)', f"({shift})", finding.message)


# ----------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def example(tmp_path_factory):
    d = tmp_path_factory.mktemp("example")
    result = example_result()
    path = save_result(result, d / "calibration.json", project={"name": "single station <example> & co"})
    return result, path


@pytest.fixture(scope="module")
def pan_tilt(tmp_path_factory):
    path = pan_tilt_result(tmp_path_factory.mktemp("pan_tilt"))
    return json.loads(path.read_text()), path


@pytest.fixture(scope="module")
def blunder(tmp_path_factory):
    d = tmp_path_factory.mktemp("blunder")
    result, label = blunder_result()
    data = add_test_values(result_to_dict(result, {"name": "planted blunder"}), result)
    return result, label, write_json_atomic(d / "blunder.json", data)


# ----------------------------------------------------------------------------------- content
def test_parameter_values_sigmas_and_states_appear_with_units(example, tmp_path):
    result, path = example
    page = write_report(path, tmp_path).read_text(encoding="utf-8")
    text = page_text(page)
    # Independent formatting: two significant digits of the sigma decide the decimals.
    x, sx = result.estimate("S1.x"), result.sigma("S1.x")
    dec = 1 - math.floor(math.log10(sx))
    assert f"{x:.{dec}f} m" in text and f"{sx * 1000:.2f} mm" in text
    ori, so = result.estimate("S1.orientation"), result.sigma("S1.orientation")
    so_deg = math.degrees(so)
    assert f"{math.degrees(ori):.{1 - math.floor(math.log10(so_deg))}f}\u00b0" in text
    assert f"{math.degrees(so) * 3600:.1f}\u2033" in text  # sigma in arcseconds (10 <= s < 100)
    f_, sf = result.estimate("C1.focal_px"), result.sigma("C1.focal_px")
    assert f"{f_:.{1 - math.floor(math.log10(sf))}f} px" in text
    for name in ("mount_pitch", "mount_yaw", "mount_roll", "focal_px", "cx_px", "k1"):
        assert name in text
    # Fixed parameters are listed as such, with their values.
    assert "Held fixed: tilt_x = 0\u2033" in text and "ecc_z = 0 m" in text
    # Strong correlations are computed from the stored covariance block.
    labels, cov = result.covariance("S1")
    i, j = labels.index("S1.x"), labels.index("S1.orientation")
    rho = cov[i, j] / math.sqrt(cov[i, i] * cov[j, j])
    if abs(rho) >= 0.9:
        assert f"x \u2013 orientation {rho:+.3f}".replace("-", "\u2212") in text


def test_statistics_and_global_test_match_an_independent_chi_square(example, tmp_path):
    result, path = example
    text = page_text(write_report(path, tmp_path).read_text(encoding="utf-8"))
    dof = result.dof
    lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], dof) / dof
    vf = result.variance_factor
    assert f"[{lo:.4g}, {hi:.4g}]" in text
    assert f"{dof} degrees of freedom" in text
    passed = lo <= vf <= hi
    verdict = "inside" if passed else "outside"
    assert f"The variance factor {vf:.4g} (\u03c3\u2080 = {math.sqrt(vf):.4g}) is {verdict}" in text
    assert f"{'passed' if passed else 'FAILED'}: {vf:.4g} {'in' if passed else 'outside'} [{lo:.4g}, {hi:.4g}]" in text
    assert f"All {result.n_parameters} estimated parameters are determined by the data" in text
    # Iteration log: every iteration's cost, and the initial cost.
    for it in result.iterations:
        assert f"{it.cost:.8g}"[:6] in text
    assert "Iteration log" in text and "start" in text


def test_a_failed_global_test_says_the_variance_factor_is_outside_the_interval(example, tmp_path):
    result, path = example
    data = json.loads(Path(path).read_text())
    for r in data["residuals"]:  # residuals 1.5 times their sigmas: the variance factor 2.25 times larger
        r["whitened"] = (1.5 * np.asarray(r["whitened"], float)).tolist()
    text = page_text(write_report(write_json_atomic(tmp_path / "loud.json", data), tmp_path).read_text(encoding="utf-8"))
    dof = result.dof
    lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], dof) / dof
    vf = 2.25 * result.variance_factor
    assert vf > hi
    assert f"FAILED: {vf:.4g} outside [{lo:.4g}, {hi:.4g}]" in text
    assert f"{vf:.4g} in [" not in text
    assert f"The variance factor {vf:.4g} (\u03c3\u2080 = {math.sqrt(vf):.4g}) is outside" in text


def test_camera_coefficients_are_described_by_the_cameras_own_distortion_model(example, tmp_path):
    from theograph.model.distortion import get
    from theograph.model.parameters import INTRINSIC_PARAMETERS

    _, path = example
    data = json.loads(Path(path).read_text())
    intrinsics = {q.name: q.description for q in INTRINSIC_PARAMETERS}
    for model in ("brown", "fisheye", "image_radial", "no_such_model"):
        data["cameras"]["C1"]["distortion"] = model
        page = write_report(write_json_atomic(tmp_path / f"{model}.json", data), tmp_path / model).read_text(
            encoding="utf-8")
        meaning = {name: cells[4] for (var, name), cells in parameter_cells(page).items() if var == "C1"}
        assert "k1" in meaning and meaning["focal_px"] == intrinsics["focal_px"]
        coefficients = {c.name: c.description for c in get(model).coefficients} if model != "no_such_model" else {}
        for name, text in meaning.items():
            want = intrinsics.get(name) or (f"{coefficients[name]} ({model})" if name in coefficients else "")
            assert text == want, (model, name)
        # the tooltip of the name says the same
        assert f'<span title="{html.escape(meaning["k1"])}">k1</span>' in page
    brown = get("brown").coefficients[0].description
    assert brown == "radial distortion, r^2 term" and "document 000" in get("image_radial").coefficients[0].description


def test_rows_below_the_minimum_redundancy_are_not_tested_and_not_ranked(pan_tilt, tmp_path):
    from theograph.results import MIN_REDUNDANCY

    data, path = pan_tilt
    fams = {r["family"]: r for r in data["residuals"]}

    def arrays(key):
        return {k: np.array(r[key], dtype=float).reshape(len(r["labels"]), -1) for k, r in fams.items()}

    red, w = arrays("redundancy"), arrays("w_test")
    for d, min_r in ((data, data["tests"]["min_redundancy"]), ({k: v for k, v in data.items() if k != "tests"},
                                                              MIN_REDUNDANCY)):
        page = write_report(write_json_atomic(tmp_path / "pt.json", d), tmp_path / str(min_r)).read_text(
            encoding="utf-8")
        section = section_of(page, "blunders", "iterations")
        text = page_text(section)
        tested = {k: np.nan_to_num(r) >= min_r for k, r in red.items()}
        n_untested = sum(int(np.sum(~m)) for m in tested.values())
        n_rows = sum(m.size for m in tested.values())
        if d is data:  # calibrate counted the same rows
            assert n_untested == data["tests"]["uncontrolled"] > 0
        assert (f"{n_untested} of {n_rows} residual rows are not tested (redundancy below {min_r:g}: the other "
                "observations hardly check them)") in text
        # The ranking: observations with a tested row, by their largest tested |w|.
        ranked = sorted(((float(np.max(np.abs(w[k][j][tested[k][j]]))), lab) for k, r in fams.items()
                         for j, lab in enumerate(r["labels"]) if tested[k][j].any()), reverse=True)
        rows = table_rows(section, "blunders")
        assert [r[1] for r in rows] == [lab for _, lab in ranked[:25]]
        by_label = {lab: (k, j) for k, r in fams.items() for j, lab in enumerate(r["labels"])}
        for r in rows:
            k, j = by_label[r[1]]
            cells = [_minus(f"{x:.2f}") if ok else "not tested" for x, ok in zip(w[k][j], tested[k][j])]
            assert r[6] == (cells[0] if len(cells) == 1 else "(" + ", ".join(cells) + ")")
            assert ("not tested where marked" in r[8]) == (not tested[k][j].all())
        # Observations with no row tested: named in the text, listed after the ranking with the reason.
        none = [lab for k, r in fams.items() for j, lab in enumerate(r["labels"]) if not tested[k][j].any()]
        assert none and f"No row of {len(none)} observation(s) is tested: {', '.join(none[:5])}" in text
        listed = table_rows(section, "untested")
        assert [r[1] for r in listed] == none[:25]
        for r in listed:
            assert r[6] == "not tested"
            assert r[8] == f"not tested (redundancy below {min_r:g}: the other observations hardly check it)"
        # The family table counts them per family and leaves them out of its largest |w|.
        stats = {r[0]: r for r in re.findall(r"<tr>(.*?)</tr>", section_of(page, "statistics", "observability"), re.S)
                 for r in [[page_text(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", r, re.S)]] if r}
        for k in fams:
            assert stats[k][11] == str(int(np.sum(~tested[k])))
            assert stats[k][9] == (f"{np.max(np.abs(w[k][tested[k]])):#.3g}" if tested[k].any() else "n/a")
    # calibrate's own ranking of the rows (labelled "<observation>.<component>") agrees with the report's
    top = list(dict.fromkeys(e["label"].rsplit(".", 1)[0] for e in data["tests"]["largest_w"]))
    assert [r[1] for r in rows][:len(top)] == top


def test_starting_values_are_shown_with_the_solution_labelled_as_such(pan_tilt, tmp_path):
    data, path = pan_tilt
    page = write_report(path, tmp_path).read_text(encoding="utf-8")
    section = section_of(page, "starting", "statistics")
    text = page_text(section)
    assert "The result file does not store the starting values themselves" in text
    assert "it is not the starting value" in text
    header = [page_text(h) for h in re.findall(r"<th[^>]*>(.*?)</th>", section, re.S)]
    assert header == ["variable", "parameters", "how the starting value was found", "solution (final estimate)"]
    rows = table_rows(section, "starting")
    notes = data["starting_values"]["notes"]
    assert [r[:3] for r in rows] == [[n["variable"], ", ".join(n["parameters"]), n["how"]] for n in notes]
    cells = parameter_cells(page)
    variables = {**data["stations"], **data["mounts"], **data["cameras"]}
    for n, r in zip(notes, rows):
        entries = variables.get(n["variable"], {}).get("parameters", {})
        shown = [f"{q} = {cells[(n['variable'], q)][1]} \u00b1 {cells[(n['variable'], q)][2]}"
                 for q in n["parameters"] if q in entries]
        assert r[3] == (" ".join(shown) if shown else "\u2014"), r
    # The angles in degrees, as in the parameter table and as calibrate's note gives the starting tilt.
    tilt = next(r for n, r in zip(notes, rows) if n["parameters"] == ["tilt_x", "tilt_y"])
    station = data["stations"][notes[rows.index(tilt)]["variable"]]["parameters"]
    start = [float(x) for x in re.findall(r"-?\d+\.\d+", tilt[2])]
    assert len(start) == 2 and "deg" in tilt[2]
    for name, s0 in zip(("tilt_x", "tilt_y"), start):
        v, sig = math.degrees(station[name]["value"]), math.degrees(station[name]["sigma"])
        dec = 1 - math.floor(math.log10(sig))
        assert f"{name} = {_minus(f'{v:.{dec}f}')}\u00b0" in tilt[3]
        assert f"\u00b1 {sig * 3600:.0f}\u2033" in tilt[3]
        assert abs(v - s0) < 3.0  # the start is within a few degrees of the solution: the same unit
    focal = next(r for r in rows if r[1] == "focal_px")
    assert re.match(r"\d+\.\d px", focal[2]) and re.match(r"focal_px = \d+\.\d px", focal[3])


def test_observability_shifts_are_in_the_units_of_the_tables(example, tmp_path):
    from theograph.observability import _describe

    _, path = example
    data = json.loads(Path(path).read_text())

    def arcsec(rad):
        return rad * 180.0 / math.pi * 3600.0

    two = dict(kind="weak", parameters=["S1.x", "S1.orientation"], coefficients=[1.0, -0.0123], units=["m", "rad"],
               eigenvalue=3e-8, sigma=0.0042)
    one = dict(kind="weak", parameters=["S1.orientation"], coefficients=[1.0], units=["rad"], eigenvalue=2e-8,
               sigma=2.5e-5)
    for f in (two, one):  # the messages as the observability analysis writes them (in rad and m)
        f["message"] = _describe(f["kind"], f["parameters"], f["units"], f["coefficients"], f["eigenvalue"],
                                 f["sigma"])
    # the analysis itself writes arcseconds and millimetres (the text the command line prints)
    assert f'(+1 mm in S1.x, {arcsec(-0.0123) / 1000.0:+.3g}" in S1.orientation)' in two["message"]
    assert f'(sigma {arcsec(2.5e-5):.3g}")' in one["message"] and "rad" not in one["message"] + two["message"]
    data["observability"]["findings"] = [two, one]
    page = write_report(write_json_atomic(tmp_path / "weak.json", data), tmp_path).read_text(encoding="utf-8")
    items = [page_text(li) for li in re.findall(r"<li>(.*?)</li>", section_of(page, "observability", "parameters"),
                                                 re.S)]

    # the direction scaled to 1 mm in S1.x: the orientation moves 0.0123 rad per metre, so per millimetre
    turn = _minus(f"{arcsec(-0.0123) / 1000.0:+.3g}")
    assert f"a change of (+1 mm in S1.x, {turn}\u2033 in S1.orientation) is hardly seen by the data" in items[0]
    assert f"(\u03c3 along it: {0.0042 * 1000:#.3g} mm in S1.x)" in items[0]
    assert f"(sigma {arcsec(2.5e-5):#.3g}\u2033)" in items[1]
    assert f"(\u03c3 along it: {arcsec(2.5e-5):#.3g}\u2033)" in items[1]
    assert not any(re.search(r"\brad\b", t) for t in items)
    # The parameter table shows the orientation in degrees and its sigma in arcseconds: the units people read.
    ori = parameter_cells(page)[("S1", "orientation")]
    assert ori[1].endswith('")') and "\u00b0" in ori[1] and ori[2].endswith("\u2033")


def test_text_from_the_file_is_escaped_and_the_page_is_self_contained(example, tmp_path):
    result, path = example
    data = json.loads(Path(path).read_text())
    data["project"]["description"] = '<img src="http://x/y.png" onerror="alert(1)">'
    data["residuals"][0]["labels"][0] = "<script>alert('x')</script>"
    bad = write_json_atomic(tmp_path / "nasty.json", data)
    page = write_report(bad, tmp_path / "out").read_text(encoding="utf-8")
    assert "<script" not in page.lower() and "<img" not in page.lower()
    assert html.escape("single station <example> & co") in page
    assert "&lt;script&gt;" in page or "&lt;img" in page
    # No external assets: no src attributes, links only to anchors in the page, no stylesheets to load.
    tags = _Tags()
    tags.feed(page)
    assert "script" not in tags.names and "img" not in tags.names and "link" not in tags.names
    assert not [a for a in tags.attrs if a[0] == "src" or a[0].startswith("on")]
    assert all(v.startswith("#") for k, v in tags.attrs if k in ("href", "xlink:href"))
    assert "@import" not in page and "url(http" not in page
    # Every inline SVG is well-formed XML.
    svgs = re.findall(r"<svg\b.*?</svg>", page, re.S)
    assert len(svgs) >= 4
    for s in svgs:
        ET.fromstring(s)
    ids = re.findall(r'\bid="([^"]+)"', page)
    assert len(ids) == len(set(ids)), "duplicate element ids break clip paths between figures"


def test_blunder_list_names_the_planted_blunder_with_w_test_and_redundancy(blunder, tmp_path):
    result, label, path = blunder
    page = write_report(path, tmp_path).read_text(encoding="utf-8")
    section = page[page.index('id="blunders"'):page.index('id="iterations"')]
    rows = re.findall(r"<tr[^>]*>(.*?)</tr>", section, re.S)[1:]
    first = page_text(rows[0])
    assert html.unescape(first).split()[1] == label, first
    assert "suspect" in first
    assert "Baarda's w-test" in page_text(section)
    # The w value shown is the statistics module's, and redundancy numbers lie in (0, 1).
    from theograph.statistics import observation_statistics

    st = observation_statistics(result)
    k = [i for i, lab in enumerate(st.labels) if lab.startswith(label)]
    w = st.w[k]
    assert f"{w[np.argmax(np.abs(w))]:.2f}".replace("-", "\u2212") in first
    red = [float(x.replace("\u2212", "-")) for x in re.findall(r"0\.\d\d", first)]
    assert red and all(0 < r < 1 for r in red)
    n_over = int(np.sum(np.max(np.abs(st.w.reshape(-1, 2)), axis=1) > 3.29))
    assert f"{n_over} of {len(result.residuals[0].labels)} observations exceed 3.29" in page_text(section)


def test_observability_findings_are_given_in_words_and_parameters_flagged(tmp_path):
    result = deficient_result()
    assert result.undetermined == {"S1.index_error", "S1/C1.mount_pitch"}
    path = save_result(result, tmp_path / "deficient.json")
    page = write_report(path, tmp_path).read_text(encoding="utf-8")
    text = page_text(page)
    for f in result.observability.findings:
        # the same sentence with the shift in arcseconds, scaled to 1" in its largest component
        shift, message = message_in_arcsec(f)
        assert f"({shift})" in text and message in text
    assert "(\u22121\u2033 in S1.index_error, +1\u2033 in S1/C1.mount_pitch)" in text
    assert " rad " not in text
    assert "Marked undetermined in the tables below: S1.index_error, S1/C1.mount_pitch." in text
    assert "The data do not determine everything" in text
    rows = re.findall(r'<tr class="undetermined">(.*?)</tr>', page, re.S)
    names = sorted(page_text(r).split()[0] for r in rows)
    assert names == ["index_error", "mount_pitch"]
    assert all("undetermined" in page_text(r) for r in rows)


def test_error_ellipse_geometry_from_a_known_covariance(example, tmp_path):
    _, path = example
    data = json.loads(Path(path).read_text())
    az = math.radians(30.0)
    u = np.array([math.sin(az), math.cos(az)])  # major axis, clockwise from north
    v = np.array([u[1], -u[0]])
    s1, s2, s3 = 0.004, 0.001, 0.002
    cov = np.zeros((3, 3))
    cov[:2, :2] = s1**2 * np.outer(u, u) + s2**2 * np.outer(v, v)
    cov[2, 2] = s3**2
    data["points"]["CP1"].update(fixed=False, kind="unknown", cov_m2=cov.tolist())
    p = write_json_atomic(tmp_path / "ell.json", data)
    page = write_report(p, tmp_path, confidence=0.95).read_text(encoding="utf-8")
    k = math.sqrt(-2 * math.log(1 - 0.95))  # chi-square(2) quantile in closed form
    row = next(page_text(r) for r in re.findall(r"<tr>(.*?)</tr>", page, re.S) if page_text(r).startswith("CP1 "))
    assert f"{k * s1 * 1000:.2f}" in row and f"{k * s2 * 1000:.2f}" in row and "30.0\u00b0" in row
    assert f"{scipy.stats.norm.ppf(0.975) * s3 * 1000:.2f}" in row
    ell = re.findall(r'<ellipse [^>]*rx="([\d.]+)" ry="([\d.]+)" transform="rotate\(([-\d.]+)', page)
    assert len(ell) == 1
    rx, ry, rot = map(float, ell[0])
    assert rx / ry == pytest.approx(s1 / s2, abs=s1 / s2 * 0.01 / ry)  # rx, ry carry 2 decimals
    assert rot == pytest.approx(30.0 - 90.0, abs=1e-3)  # SVG turns clockwise on screen from east


def test_multi_station_report_has_a_section_per_station_with_its_residuals(tmp_path):
    cal, ix = demo_results(tmp_path / "demo")
    data = json.loads(cal.read_text())
    page = write_report(cal, tmp_path / "report").read_text(encoding="utf-8")
    text = page_text(page)
    images = next(r for r in data["residuals"] if r["group"] == "image")
    for s in data["stations"]:
        assert f"Station {s} (camera{'s' if len(data['stations'][s]['cameras']) > 1 else ''} {', '.join(data['stations'][s]['cameras'])})" in text
        rows = [i for i, lab in enumerate(images["labels"]) if lab.split()[1] == s]
        rms = math.sqrt(np.mean(np.square(np.asarray(images["raw"])[rows])))
        assert f"Station {s}: images" in text
        assert f"{len(rows)} observations \u00b7 RMS residual {rms:.3g} px" in text
    assert "local east-north-up frame at origin (116.3913, 39.9075, 45) in EPSG:4326" in text
    assert "x (east) [m]" in page and "clockwise from north" in text  # a geodetic frame's plan view
    assert "<title>Calibration of demo</title>" in page and "<h1>Calibration of demo</h1>" in page


# ----------------------------------------------------------------------------------- the intersection page
@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return demo_results(tmp_path_factory.mktemp("demo"))


def _cells(markup: str, cls: str) -> dict[str, list[str]]:
    return {r[0]: r for r in table_rows(markup, cls)}


def test_the_intersection_page_gives_each_target_its_coordinates_and_both_sigmas(demo, tmp_path):
    _, ix = demo
    data = json.loads(ix.read_text())
    page = write_report(ix, tmp_path / "report").read_text(encoding="utf-8")
    assert "<title>Intersection of demo</title>" in page and "<h1>Intersection of demo</h1>" in page
    text = page_text(page)
    for heading in ("Summary", "Targets", "Error ellipses and ellipsoids", "Residuals per station"):
        assert f"{heading}</h2>" in page
    assert "Parameters</h2>" not in page and "Iteration log" not in page  # not the calibration's sections
    assert "calibration uncertainty propagated" in text
    rows = _cells(page, "targets")
    k3 = math.sqrt(scipy.stats.chi2.ppf(0.95, 3))
    assert set(rows) == {t["name"] for t in data["intersection"]["targets"]}
    for t in data["intersection"]["targets"]:
        r = rows[t["name"]]
        assert r[1] == ",".join(t["stations"])
        assert [float(v.replace("\u2212", "-")) for v in r[2:5]] == pytest.approx(t["xyz_m"], abs=5e-5)
        prop = [float(v) for v in r[5].split(" / ")]
        negl = [float(v) for v in r[6].split(" / ")]
        assert prop == pytest.approx([1000 * s for s in t["sigma_m"]], abs=0.006)
        assert negl == pytest.approx([1000 * s for s in t["sigma_measurement_m"]], abs=0.006)
        assert all(p > n for p, n in zip(prop, negl))  # the calibration adds to every sigma
        growth = max(a / b for a, b in zip(t["sigma_m"], t["sigma_measurement_m"])) - 1
        assert r[7] == f"+{100 * growth:.0f} %"
        axes = k3 * np.sqrt(np.linalg.eigvalsh(np.asarray(t["cov_m2"])))[::-1] * 1000
        assert [float(v) for v in r[8].split(" / ")] == pytest.approx(axes, rel=0.006)
        assert r[9] == f"{t['chi2']:.3g} / {t['dof']}" and r[10] == "yes"
    # one plan view with an ellipse per target, one ellipsoid figure per target (3 panels, 2 outlines each)
    assert page.count("<ellipse") == len(rows)
    assert page.count('class="plot ellipsoid"') == len(rows)
    drawn = section_of(page, "ellipses", "residuals")
    assert len(re.findall(r'<path d="M[^"]*"[^>]*stroke-dasharray="5,3"', drawn)) == 3 * len(rows)  # neglected
    assert len(re.findall(r'<path d="M[^"]*"[^>]*stroke-width="1.4"/>', drawn)) == 3 * len(rows)  # propagated


def test_the_intersection_page_lists_every_residual_per_station(demo, tmp_path):
    _, ix = demo
    data = json.loads(ix.read_text())
    page = write_report(ix, tmp_path / "report").read_text(encoding="utf-8")
    res = data["residuals"][0]
    rec = data["observations"]["families"][0]
    listed = table_rows(page, "ixresiduals")
    assert len(listed) == len(res["labels"])
    by_label = {r[1]: r for r in listed}
    for i, lab in enumerate(res["labels"]):
        r = by_label[lab]
        assert r[0] == res["target_epoch"][i]
        du, dv = (float(v.replace("\u2212", "-")) for v in r[2:4])
        assert (du, dv) == pytest.approx(res["raw"][i], rel=5e-3, abs=1e-6)  # 3 significant digits
    for s in data["stations"]:
        n = sum(1 for x in rec["station"] if x == s)
        assert f"Station {s}: every residual (targets)" in page_text(page)
        assert f"Station {s}: targets" in page_text(page) and f"{n} observations" in page_text(page)


def test_an_intersection_that_neglected_the_calibration_says_so(demo, tmp_path):
    from theograph.cli import main

    cal, ix = demo
    project = json.loads(ix.read_text())["project"]["file"]
    assert main(["intersect", project, "--calibration", str(cal), "--out", str(tmp_path / "n"), "-q",
                 "--calibration-uncertainty", "neglect"]) == 0
    page = write_report(tmp_path / "n" / "intersection.json", tmp_path / "r").read_text(encoding="utf-8")
    assert "calibration uncertainty neglected" in page_text(page)
    assert all(r[5] == "\u2014" and r[7] == "\u2014" for r in table_rows(page, "targets"))
    assert "stroke-dasharray" not in page.split('id="ellipses"')[1].split('id="residuals"')[0]


def test_a_malformed_intersection_section_names_the_field(demo, tmp_path):
    _, ix = demo
    data = json.loads(ix.read_text())
    data["intersection"]["targets"][2]["cov_m2"] = [[1.0, 0.0], [0.0, 1.0]]
    with pytest.raises(FileFormatError, match=r"intersection\.targets\[2\]\.cov_m2': expected shape \(3, 3\)"):
        write_report(write_json_atomic(tmp_path / "bad.json", data), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_ellipsoid_outline_is_the_marginal_ellipse_at_the_chi_square_3_quantile():
    from theograph.report import svg

    cov = np.array([[9.0, 2.0], [2.0, 4.0]])
    k = math.sqrt(scipy.stats.chi2.ppf(0.95, 3))
    m = svg._Map((-10.0, 10.0), (-10.0, 10.0), (50.0, 20.0, 120.0, 120.0))
    pts = np.array([[float(v) for v in p.split(",")] for p in re.findall(r"[ML]([\d.\-]+,[\d.\-]+)",
                                                                           svg._ellipse_path(m, cov, k))])
    xy = np.column_stack([(pts[:, 0] - m.ox) / m.scale, (m.oy - pts[:, 1]) / m.scale])  # y up
    q = np.einsum("ni,ij,nj->n", xy, np.linalg.inv(cov), xy)
    assert q == pytest.approx(k**2, rel=2e-3)  # on the ellipse (to the path's 0.01 px rounding)
    assert xy[:, 0].max() == pytest.approx(k * 3.0, rel=2e-3)  # its extent in x is k sigma_x


# ----------------------------------------------------------------------------------- errors, writing
def test_user_errors_name_the_file_and_field_and_write_nothing(example, tmp_path):
    _, path = example
    out = tmp_path / "out"
    with pytest.raises(FileFormatError, match="missing.json"):
        write_report(tmp_path / "missing.json", out)
    (tmp_path / "broken.json").write_text("{not json")
    with pytest.raises(FileFormatError, match="broken.json, line 1"):
        write_report(tmp_path / "broken.json", out)
    data = json.loads(Path(path).read_text())
    data["stations"]["S1"]["parameters"]["x"]["value"] = "1.2 m"
    with pytest.raises(FileFormatError, match=r"field 'stations\.S1\.parameters\.x\.value'.*'1\.2 m'"):
        write_report(write_json_atomic(tmp_path / "bad1.json", data), out)
    data = json.loads(Path(path).read_text())
    data["residuals"][0]["raw"] = data["residuals"][0]["raw"][:-1]
    with pytest.raises(FileFormatError, match=r"field 'residuals\[0\]\.raw': expected shape \(90, m\), got \(89, 2\)"):
        write_report(write_json_atomic(tmp_path / "bad2.json", data), out)
    data = json.loads(Path(path).read_text())
    data["stations"]["S1"]["parameters"]["x"]["state"] = "loose"
    with pytest.raises(FileFormatError, match="state.*'loose'"):
        write_report(write_json_atomic(tmp_path / "bad3.json", data), out)
    with pytest.raises(InputError, match="confidence"):
        write_report(path, out, confidence=1.5)
    assert not out.exists()


def test_writing_is_atomic(example, tmp_path, monkeypatch):
    _, path = example
    first = write_report(path, tmp_path)
    before = first.read_bytes()

    def fail(src, dst):
        raise OSError("disk full")

    from theograph.errors import OutputError

    monkeypatch.setattr("theograph.files.output.os.replace", fail)
    with pytest.raises(OutputError, match=f"cannot write {first}: disk full"):
        write_report(path, tmp_path, confidence=0.5)
    assert first.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [first.name]


def test_command_line(example, tmp_path, capsys):
    from theograph.cli import cmd_report, main

    _, path = example
    assert main(["report", str(path), "--out", str(tmp_path / "r"), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] and Path(out["reports"][0]["report"]) == tmp_path / "r" / "calibration.html"
    assert "<title>Adjustment of single station" in (tmp_path / "r" / "calibration.html").read_text(encoding="utf-8")
    data = json.loads(Path(path).read_text())
    del data["points"]
    bad = write_json_atomic(tmp_path / "bad.json", data)
    assert main(["report", str(path), str(bad), "--out", str(tmp_path / "r2"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"theograph: error: {bad}, field 'points': missing or malformed section"]
    assert not (tmp_path / "r2").exists()  # the valid first file was not written either
    # register() works on a plain argparse parser too.
    parser = argparse.ArgumentParser()
    cmd_report.register(parser.add_subparsers())
    args = parser.parse_args(["report", "a.json", "--confidence", "0.99"])
    assert args.confidence == 0.99 and args.out is None and args.func is cmd_report.run


def test_options_are_checked(example):
    result, path = example
    with pytest.raises(InputError, match="unknown report option"):
        render_report(path, colour="red")
    content, page = render_report(path, Options(max_blunders=3, confidence=0.99))
    section = page[page.index('id="blunders"'):page.index('id="iterations"')]
    assert len(re.findall(r"<tr", section)) == 4
    # A-posteriori sigmas are the stored ones times sigma0.
    result, _ = example
    _, page = render_report(path, aposteriori=True)
    text = page_text(page)
    s0 = math.sqrt(result.variance_factor)
    assert f"a posteriori (scaled by \u03c3\u2080 = {s0:.3f})" in text
    assert f"{result.sigma('S1.x') * s0 * 1000:.2f} mm" in text


def test_sighting_and_distance_families_are_shown_in_arcseconds_and_millimetres(example, tmp_path):
    _, path = example
    data = json.loads(Path(path).read_text())
    rng = np.random.default_rng(4)
    sig_rad, sig_m = 1e-5, 0.002
    ang = rng.normal(0, sig_rad, (12, 2))
    dist = rng.normal(0, sig_m, 7)
    data["residuals"] += [
        {"family": "sightings", "group": "sighting", "unit": "rad",
         "labels": [f"sightings.csv:{i + 3} S1 CP{i % 9 + 1} left" for i in range(12)],
         "raw": ang.tolist(), "whitened": (ang / sig_rad).tolist(), "weights": [1.0] * 12},
        {"family": "distances", "group": "distance", "unit": "m",
         "labels": [f"distances.csv:{i + 3} S1 CP{i + 1}" for i in range(7)],
         "raw": dist.tolist(), "whitened": (dist / sig_m).tolist()},  # one component, stored flat
    ]
    page = write_report(write_json_atomic(tmp_path / "more.json", data), tmp_path).read_text(encoding="utf-8")
    text = page_text(page)
    rms_as = math.sqrt(np.mean(ang**2)) * 180 / math.pi * 3600
    assert "Station S1: sightings" in text and f"12 observations \u00b7 RMS residual {rms_as:.3g} arcsec" in text
    assert "Station S1: distances" in text
    assert f"7 observations \u00b7 RMS residual {math.sqrt(np.mean(dist**2)) * 1000:.3g} mm" in text
    # The sighting scatter is drawn in arcseconds with 'right'/'up' axes; a distance has no 2-D scatter.
    assert "right [arcsec]" in page and "up [arcsec]" in page
    assert page.count('class="plot residual-scatter"') == 2  # images and sightings of S1
