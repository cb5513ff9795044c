"""The direction-uncertainty maps where a user finds them: calibration.json, the HTML report, the rerun
recording (the demo writes all three)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from theograph.cli import main
from theograph.direction_uncertainty import SCHEMA


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    d = tmp_path_factory.mktemp("demo_maps")
    assert main(["demo", "--out", str(d), "-q"]) == 0
    return d


def test_calibration_json_holds_the_maps_of_every_camera(demo):
    data = json.loads((demo / "calibration.json").read_text())
    du = data["direction_uncertainty"]
    assert du["schema"] == SCHEMA and du["covariance"].startswith("joint") and not du["notes"]
    assert sorted(du["cameras"]) == ["S1/C1", "S2/C2", "S3/C3"]
    for cam in du["cameras"].values():
        w, h = cam["image_size_px"]
        assert cam["image"]["u_px"][0] == 0 and cam["image"]["u_px"][-1] == w - 1 and cam["image"]["v_px"][-1] == h - 1
        for face in ("left", "right"):
            major = np.array(cam["image"][face]["major_arcsec"])
            minor = np.array(cam["image"][face]["minor_arcsec"])
            assert major.shape == (7, 9) and np.all(major >= minor) and np.all(minor > 0)
            assert np.array(cam["pointings"][face]["orientation_deg"]).shape == (5, 7, 8)
        # the station's orientation sigma is a floor of the horizontal uncertainty at the horizon
        st = cam["station"]
        sigma_or = data["stations"][st]["parameters"]["orientation"]["sigma_arcsec"]
        el0 = cam["pointings"]["elevation_deg"].index(0.0)
        assert np.all(np.array(cam["pointings"]["left"]["major_arcsec"])[:, el0] >= 0.5 * sigma_or)


def test_report_draws_the_maps_with_the_json_numbers(demo):
    page = (demo / "report" / "calibration.html").read_text()
    assert 'href="#direction-maps"' in page
    sec = page[page.index('<section id="direction-maps">'):]
    sec = sec[:sec.index("</section>")]
    assert sec.count('class="plot sigma-grid"') == 3 * 4  # per camera: image and pointings, both faces
    data = json.loads((demo / "calibration.json").read_text())
    first = data["direction_uncertainty"]["cameras"]["S1/C1"]["image"]["left"]["major_arcsec"][0][0]
    grid = re.search(r'<svg[^>]*class="plot sigma-grid".*?</svg>', sec, re.S).group(0)
    assert f">{first:.1f}<" in grid


def test_report_without_maps_has_no_section(demo, tmp_path):
    data = json.loads((demo / "calibration.json").read_text())
    data.pop("direction_uncertainty")
    (tmp_path / "plain.json").write_text(json.dumps(data))
    assert main(["report", str(tmp_path / "plain.json"), "--out", str(tmp_path / "r"), "-q"]) == 0
    page = (tmp_path / "r" / "plain.html").read_text()
    assert "direction-maps" not in page


def test_recording_has_the_map_layers(demo):
    pytest.importorskip("rerun")
    from theograph.viz import read_recording

    rec = read_recording(demo / "demo.rrd")
    ents = rec.entities("/world/direction_uncertainty") + rec.entities("/sensor")
    for face in ("left", "right"):
        assert f"/world/direction_uncertainty/S1/C1/{face}" in ents
        assert f"/sensor/C2/direction_uncertainty/{face}" in ents
    data = json.loads((demo / "calibration.json").read_text())
    cam = data["direction_uncertainty"]["cameras"]["S1/C1"]
    labels = rec.rows("/sensor/C1/direction_uncertainty/left", "Points2D:labels")[0]
    assert len(labels) == 63 and labels[0].startswith(f"{cam['image']['left']['major_arcsec'][0][0]:.2f}\"")
    pos = rec.values("/world/direction_uncertainty/S1/C1/left", "Points3D:positions").reshape(-1, 3)
    centre = np.array([data["stations"]["S1"]["parameters"][k]["value"] for k in ("x", "y", "z")])
    r = np.linalg.norm(pos - centre, axis=1)
    assert len(pos) == 7 * 8 and np.allclose(r, r[0])  # on a sphere about the station
