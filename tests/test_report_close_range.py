"""The report of close-range results (free images of free cameras): a row per image in the table of images,
free images beside the theodolite-cameras' own, the residual section titled for what the result holds, and
every residual figure in its unit, parameter priors of several units included."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from test_close_range_example import EXAMPLE
from test_given_poses import _project, _rows, _with_poses
from test_report_content import page_text, section_of, table_rows

from theograph.cli import main
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.report import render_report

CRITICAL = 3.29  # the report's default: Baarda's alpha0 = 0.001
POSE_HEADER = ("image,x_m,y_m,z_m,omega_deg,phi_deg,kappa_deg,state,sigma_x_m,sigma_y_m,sigma_z_m,sigma_omega_deg,"
               "sigma_phi_deg,sigma_kappa_deg")


def free_result(folder: Path) -> dict:
    """The shipped close-range example's free images and scale bars alone (no station), two images' poses under
    a prior (1 mm, 0.01 deg), K1's p1 under a prior and a joint prior on K1's focal length and k1 from the
    network's own first solve."""
    project = _project(folder)
    first = solve_project(load_project(project)).data
    (folder / "first.json").write_text(json.dumps(first))
    _with_poses(project, _rows(first, ["I04", "I11"], 0.002, 0.01, extra=",prior,0.001,0.001,0.001,0.01,0.01,0.01"),
                POSE_HEADER)
    text = project.read_text().replace('"p1", ', "")
    k1 = text.index("\n", text.index("free = [", text.index("[cameras.K1]"))) + 1
    text = (text[:k1] + "prior.p1 = {value = 0.0, sigma = 0.0001}\n" + text[k1:]
            + '\n[[observations]]\ntype = "parameter-prior"\nfile = "first.json"\nparameters = ["focal_px", "k1"]\n')
    project.write_text(text)
    return solve_project(load_project(project)).data


@pytest.fixture(scope="module")
def free(tmp_path_factory):
    return free_result(tmp_path_factory.mktemp("free") / "project")


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    """The shipped example as calibrate writes it: two theodolite-cameras' 24 images and 20 free images."""
    out = tmp_path_factory.mktemp("mixed")
    assert main(["calibrate", str(EXAMPLE / "project.toml"), "--out", str(out), "-q"]) == 0
    return json.loads((out / "calibration.json").read_text())


def _number(text: str) -> float:
    return float(text.replace("\u2212", "-"))


def _free_images_expected(data: dict) -> dict[str, tuple]:
    """Image -> (observations, RMS px per coordinate, longest residual px, largest test value, how many above the
    critical value) of the free images, from the residuals and the image each observation record names."""
    res = next(r for r in data["residuals"] if r.get("kind") == "free-image")
    rec = next(r for r in data["observations"]["families"] if r["name"] == res["family"])
    raw = np.asarray(res["raw"])
    test = np.abs(np.asarray(res.get("w_test") or res["whitened"], dtype=float))
    out = {}
    for image in dict.fromkeys(rec["pose"]):
        idx = [j for j, p in enumerate(rec["pose"]) if p == image]
        t = np.nanmax(test[idx], axis=1)
        out[image] = (len(idx), math.sqrt(np.mean(raw[idx] ** 2)), float(np.max(np.linalg.norm(raw[idx], axis=1))),
                      float(np.max(t)), int(np.sum(t > CRITICAL)))
    return out


def _check_image_row(cells: list[str], expected: tuple):
    n, rms, largest, test_max, above = expected
    assert cells[0] == "K1" and cells[1] == "free_images" and int(cells[2]) == n
    assert cells[3].endswith(" px") and _number(cells[3][:-3]) == pytest.approx(rms, rel=6e-3)
    assert cells[4].endswith(" px") and _number(cells[4][:-3]) == pytest.approx(largest, rel=6e-3)
    assert _number(cells[5]) == pytest.approx(test_max, rel=6e-3) and int(cells[6]) == above


def test_a_result_of_free_images_alone_lists_each_image_with_its_residuals(free):
    page = render_report(free, source="free.json")[1]
    text = page_text(page)
    assert "does not say which image" not in text
    expected = _free_images_expected(free)
    rows = table_rows(section_of(page, "images", "blunders"), "images")
    assert len(rows) == len(expected) == 20
    for cells in rows:  # no station column: image, camera, family, observations, RMS, largest, |v/sigma|, count
        _check_image_row(cells[1:], expected[cells[0]])
    rms = [expected[r[0]][1] for r in rows]
    assert rms == sorted(rms, reverse=True)  # the largest RMS first, and those 12 drawn one by one
    assert all(f">image {r[0]}<" in page for r in rows[:12]) and f">image {rows[12][0]}<" not in page
    # no station anywhere: the residuals are shown per camera, and nothing counts or lists stations
    assert "<h2>Residuals per camera</h2>" in page and ">Residuals per camera</a>" in page
    assert "Camera K1: free_images" in text and "Residuals per station" not in page
    summary = section_of(page, "summary", "starting")
    assert "<th>Stations</th>" not in summary and "<th>Free images</th><td>20</td>" in summary
    assert "<th>station</th>" not in section_of(page, "blunders", "iterations")
    # without the observations section the image is the label's ('free_images.csv:3 I01 T002')
    bare = render_report({k: v for k, v in free.items() if k != "observations"}, source="bare.json")[1]
    assert sorted(r[0] for r in table_rows(bare, "images")) == sorted(expected)


def test_a_mixed_result_lists_the_free_images_beside_the_stations_images(mixed):
    page = render_report(mixed, source="calibration.json")[1]
    assert "<h2>Residuals per station and camera</h2>" in page
    text = page_text(page)
    assert all(f"{t}: {f}" in text for t, f in (("Station S1", "images"), ("Station S2", "images"),
                                                 ("Camera K1", "free_images")))
    rows = table_rows(section_of(page, "images", "blunders"), "images")
    expected = _free_images_expected(mixed)
    free = [r for r in rows if r[0] == "\u2014"]
    assert len(rows) == 44 and len(free) == 20
    for cells in free:
        _check_image_row(cells[2:], expected[cells[1]])
    stations = [r for r in rows if r[0] != "\u2014"]
    assert {(r[0], r[2]) for r in stations} == {("S1", "C1"), ("S2", "C2")}
    assert all(r[1].startswith(r[0] + "-") for r in stations)
    assert "44 images (24 of theodolite-cameras, 20 free)" in text
    # drawn one by one: the six largest of each family, though every theodolite-camera image has a larger RMS
    drawn = re.findall(r">((?:S\d )?image [^<]+)<", section_of(page, "images", "blunders"))
    assert drawn == [x for pair in zip([f"{r[0]} image {r[1]}" for r in stations[:6]],
                                       [f"image {r[1]}" for r in free[:6]]) for x in pair]


def _row_units(entry: dict) -> list[str]:
    """The units of a pose prior's rows: its family's, or (one family per image) x, y, z in m and omega, phi,
    kappa in rad."""
    return [entry["unit"]] * len(entry["raw"][0]) if entry["unit"] != "internal" else ["m"] * 3 + ["rad"] * 3


DISPLAY = {"m": (1000.0, "mm"), "rad": (180 / math.pi * 3600, "arcsec"), "px": (1.0, "px")}


def _amounts(cell: str) -> list[tuple[float, str]]:
    """(value, unit) of every number of a residual cell: '0.31 mm', '(0.1, 0.2) px', '(0.5 mm, 7.5 arcsec)'."""
    common = re.fullmatch(r"\((.*)\) (\w+)", cell)
    if common:
        return [(_number(v), common.group(2)) for v in common.group(1).split(", ")]
    return [(_number(v), u) for v, u in re.findall(r"([\u2212\d.e]+) (mm|arcsec|px)", cell)]


def test_every_residual_figure_carries_its_unit_priors_included(free):
    page = render_report(free, source="free.json", max_blunders=10_000)[1]
    priors = [r for r in free["residuals"] if r["family"].startswith("pose prior")]
    assert priors
    # the statistics table: the RMS residual of every pose prior per unit, mm and arcsec
    stats = {r[0]: r for r in table_rows(section_of(page, "statistics", "observability"), "")}
    for entry in priors:
        raw, units = np.asarray(entry["raw"]), np.array(_row_units(entry))
        cell = stats[entry["family"]][6]
        for u in dict.fromkeys(units):
            scale, name = DISPLAY[u]
            rms = math.sqrt(np.mean(raw[:, units == u] ** 2)) * scale
            shown = [v for v, n in _amounts(cell) if n == name]
            assert shown and shown[0] == pytest.approx(rms, rel=6e-3), cell
        # and the blunder list gives every row of every prior observation in its own unit
        blunders = {(r[1], r[2]): r for r in table_rows(section_of(page, "blunders", "iterations"), "blunders")}
        for label, row in zip(entry["labels"], raw):
            shown = _amounts(blunders[label, entry["family"]][3])
            assert [n for _, n in shown] == [DISPLAY[u][1] for u in units]
            assert [v for v, _ in shown] == pytest.approx([x * DISPLAY[u][0] for x, u in zip(row, units)], rel=6e-3)
    # a prior of parameters of different units names each; a unitless one says so
    assert "px (K1.focal_px)" in stats["first"][6] and "(K1.k1, unitless)" in stats["first"][6]
    assert stats["first"][5] == "px, unitless" and stats["parameter priors"][6].endswith("(unitless)")
    # no RMS residual in the table and no residual in the blunder list is a bare number of an unknown unit
    for r in stats.values():
        assert not re.fullmatch(r"[\u2212\d.e]+", r[6]), r
    assert "internal" not in page_text(section_of(page, "statistics", "iterations"))
