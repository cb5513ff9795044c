"""The HTML report as a reader sees it: rendered by headless Chromium, checked on the page text (the DOM
Chromium built) and on the screenshot (pixels drawn where the residual plots are).

Skipped, with a message, only when no Chromium is installed (Debian: ``apt-get install -y chromium``).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import cv2
import numpy as np
import pytest
from test_report_content import (
    deficient_result,
    demo_results,
    message_in_arcsec,
    page_text,
    pan_tilt_result,
    parameter_cells,
    table_rows,
)

from theograph.report import write_report
from theograph.report.svg import FRAME_COLOR
from theograph.results import save_result

CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
                None)
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed "
                                "(apt-get install -y chromium); the report's browser test needs it")

WIDTH = 1280


def chromium(args: list[str], profile) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--hide-scrollbars", f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=True)


def dump_dom(page, profile) -> str:
    return chromium(["--dump-dom", page.resolve().as_uri()], profile).stdout


def screenshot(page, png, height, profile) -> np.ndarray:
    chromium([f"--screenshot={png}", f"--window-size={WIDTH},{height}", page.resolve().as_uri()], profile)
    img = cv2.imread(str(png))
    assert img is not None, f"Chromium wrote no readable screenshot {png}"
    return img


@pytest.fixture(scope="module")
def demo_pages(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo")
    cal, ix = demo_results(d / "run")
    return {"calibration": (json.loads(cal.read_text()), write_report(cal, d / "report")),
            "intersection": (json.loads(ix.read_text()), write_report(ix, d / "report"))}


@pytest.fixture(scope="module")
def demo_page(demo_pages):
    return demo_pages["calibration"]


def test_the_rendered_page_shows_parameters_values_and_the_observability_sentence(demo_page, tmp_path):
    data, page = demo_page
    text = page_text(dump_dom(page, tmp_path / "profile"))
    assert "Calibration of demo" in text
    for s, entry in data["stations"].items():
        assert f"Station {s} (camera{'s' if len(entry['cameras']) > 1 else ''} {', '.join(entry['cameras'])})" in text
    for c, entry in data["cameras"].items():
        f = entry["parameters"]["focal_px"]
        assert f"{f['value']:.2f} px" in text and f"{f['sigma']:.3f} px" in text
    x = data["stations"]["S2"]["parameters"]["x"]
    assert f"{x['value']:.4f} m".replace("-", "\u2212") in text and f"{x['sigma'] * 1000:.2f} mm" in text
    for name in ("orientation", "mount_pitch", "mount_yaw", "mount_roll", "cx_px", "cy_px", "k1"):
        assert name in text
    n = len(data["observability"]["labels"])
    assert f"All {n} estimated parameters are determined by the data" in text
    for section in ("Project summary", "Statistics", "Observability", "Parameters", "Points and error ellipses",
                    "Residuals per station", "Blunder list", "Iteration log"):
        assert section in text


def test_an_undetermined_parameter_is_explained_on_the_rendered_page(tmp_path):
    result = deficient_result()
    page = write_report(save_result(result, tmp_path / "deficient.json"), tmp_path)
    text = page_text(dump_dom(page, tmp_path / "profile"))
    shift, msg = message_in_arcsec(result.observability.findings[0])
    assert msg in text and "Only S1.index_error + S1/C1.mount_pitch is determined" in msg
    assert shift == "\u22121\u2033 in S1.index_error, +1\u2033 in S1/C1.mount_pitch"
    assert "index_error" in text and text.count("undetermined") >= 3


def test_the_rendered_page_shows_untested_rows_the_solution_beside_the_starting_values_and_lens_meanings(tmp_path):
    import scipy.stats

    from theograph.model.parameters import camera_specs

    path = pan_tilt_result(tmp_path / "run")
    data = json.loads(path.read_text())
    dom = dump_dom(write_report(path, tmp_path / "report"), tmp_path / "profile")
    text = page_text(dom)
    t = data["tests"]
    n_rows = sum(np.asarray(r["raw"], float).size for r in data["residuals"])
    assert (f"{t['uncontrolled']} of {n_rows} residual rows are not tested (redundancy below {t['min_redundancy']:g}: "
            "the other observations hardly check them)") in text
    listed = table_rows(dom, "untested")
    assert listed and all(r[6] == "not tested" and r[8].startswith("not tested (redundancy below") for r in listed)
    assert not {r[1] for r in listed} & {r[1] for r in table_rows(dom, "blunders")}
    # the lens coefficients mean what the camera's own model says
    for (cam, name), cells in parameter_cells(dom).items():
        if cam in data["cameras"]:
            specs = {q.name: q.description for q in camera_specs(data["cameras"][cam]["distortion"])}
            assert cells[4] == specs[name]
    # each starting-value note beside the solution of its parameters, in the tables' units
    rows = table_rows(dom, "starting")
    assert len(rows) == len(data["starting_values"]["notes"])
    tilt = next(r for r in rows if r[1] == "tilt_x, tilt_y")
    assert len(re.findall(r"tilt_[xy] = \u2212?\d+\.\d+\u00b0 \(", tilt[3])) == 2 and "solution (final estimate)" in text
    st = data["statistics"]
    lo, hi = scipy.stats.chi2.ppf([0.025, 0.975], st["dof"]) / st["dof"]
    vf = st["variance_factor"]
    word = ("passed", "in") if lo <= vf <= hi else ("FAILED", "outside")
    assert f"{word[0]}: {vf:.4g} {word[1]} [{lo:.4g}, {hi:.4g}]" in text


def _frames(img: np.ndarray, color: str) -> list[tuple[int, int, int, int]]:
    """Rectangles (x, y, w, h) outlined in exactly ``color`` (#rrggbb), larger than 100 x 100 px."""
    rgb = tuple(int(color[i:i + 2], 16) for i in (1, 3, 5))
    mask = np.all(img == np.array(rgb[::-1], np.uint8), axis=2).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    return [tuple(int(v) for v in stats[i, :4]) for i in range(1, n) if stats[i, 2] > 100 and stats[i, 3] > 100]


def test_the_screenshot_is_not_blank_and_the_residual_plots_are_drawn(demo_page, tmp_path):
    data, page = demo_page
    img = screenshot(page, tmp_path / "page.png", 10000, tmp_path / "profile")
    assert img.shape[1] == WIDTH
    top = img[:1500]
    dark = np.mean(np.all(top < 100, axis=2))
    assert 0.005 < dark < 0.5, f"the top of the page looks blank or black (dark fraction {dark:.4f})"
    # The residual plots: per station a scatter of the residual vectors and, when the file holds the
    # observed pixels, the vectors in the image (every demo image holds one observation: no per-image plots).
    records = (data.get("observations") or {}).get("families", [])
    has_uv = any(r.get("kind") == "image" and r.get("uv_px") for r in records)
    frames = _frames(img, FRAME_COLOR)
    expected = len(data["stations"]) * (2 if has_uv else 1)
    assert len(frames) == expected, f"found {len(frames)} residual plot frames, expected {expected}: {frames}"
    assert not _frames(img[:1500], FRAME_COLOR)  # the summary at the top has none
    blue = np.array([0x1f, 0x77, 0xb4], float)[::-1]  # the markers' colour (BGR), drawn semi-transparent
    for x, y, w, h in frames:
        inner = img[y + 3:y + h - 3, x + 3:x + w - 3].astype(float)
        # A marker pixel lies on the line from white towards the marker colour, well away from white.
        t = np.clip(((255 - inner) @ (255 - blue)) / np.dot(255 - blue, 255 - blue), 0, 1)
        off = np.linalg.norm(inner - (255 - t[..., None] * (255 - blue)), axis=2)
        markers = int(np.sum((t > 0.4) & (off < 25)))
        # Hundreds of observations per station, markers of radius 2.2 px: far more than 150 pixels unless
        # the points are missing (overlaps reduce the count, but not by that much).
        assert markers > 150, f"residual plot at ({x}, {y}) has only {markers} marker pixels"


def test_the_rendered_intersection_page_shows_targets_ellipsoids_and_residual_plots(demo_pages, tmp_path):
    data, page = demo_pages["intersection"]
    dom = dump_dom(page, tmp_path / "profile")
    text = page_text(dom)
    assert "Intersection of demo" in text and "calibration uncertainty propagated" in text
    rows = {r[0]: r for r in table_rows(dom, "targets")}
    for t in data["intersection"]["targets"]:
        assert rows[t["name"]][5] == " / ".join(f"{1000 * s:.2f}" for s in t["sigma_m"])
        assert rows[t["name"]][6] == " / ".join(f"{1000 * s:.2f}" for s in t["sigma_measurement_m"])
    img = screenshot(page, tmp_path / "page.png", 6000, tmp_path / "profile")
    # per station the residual scatter and the residuals in the image, framed in FRAME_COLOR ...
    frames = _frames(img, FRAME_COLOR)
    assert len(frames) == 2 * len(data["stations"]), frames
    # ... and framed in #333333 the plan view and three panels per target's ellipsoid, each with its outlines
    panels = _frames(img, "#333333")
    assert len(panels) == 1 + 3 * len(data["intersection"]["targets"]), panels
    for x, y, w, h in panels[1:]:
        inner = img[y + 3:y + h - 3, x + 3:x + w - 3].astype(int)
        coloured = (inner.max(axis=2) - inner.min(axis=2)) > 60  # the blue and red strokes, not grey or white
        assert coloured.sum() > 100, f"ellipsoid panel at ({x}, {y}) shows no outline"
