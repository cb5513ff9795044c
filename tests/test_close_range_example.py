"""The close-range example (theograph/data/close_range): its files are what the generator writes; ``theograph
calibrate`` solves it as a free network within its sigmas of the truth; the report shows every camera's and
point's precision and the free images; the recording shows the cameras, the rays and the point ellipsoids."""

from __future__ import annotations

import json

import pytest
from scripts import ROOT
from test_joint_example import _numbers_close

from theograph.cli import main
from theograph.simulate.close_range import make_close_range

EXAMPLE = ROOT / "theograph" / "data" / "close_range"


def test_the_shipped_files_are_the_generator_output(tmp_path):
    make_close_range(tmp_path)
    shipped = sorted(p.relative_to(EXAMPLE) for p in EXAMPLE.rglob("*") if p.is_file())
    assert shipped == sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    for rel in shipped:
        if rel.suffix == ".json":
            _numbers_close(json.loads((EXAMPLE / rel).read_text()), json.loads((tmp_path / rel).read_text()), str(rel))
        else:
            assert (EXAMPLE / rel).read_text() == (tmp_path / rel).read_text(), rel


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("close_range")
    assert main(["calibrate", str(EXAMPLE / "project.toml"), "--out", str(out), "-q"]) == 0
    return out


def test_calibrate_solves_the_free_network_within_its_sigmas(calibrated, capsys):
    assert main(["calibrate", str(EXAMPLE / "project.toml"), "--out", str(calibrated), "--truth",
                 str(EXAMPLE / "truth.json"), "--json", "-q"]) == 0
    data = json.loads((calibrated / "calibration.json").read_text())
    assert data["datum"]["type"] == "free" and "tx, ty, tz, rz" in data["datum"]["text"]
    assert 0.9 < data["statistics"]["sigma0"] < 1.1
    assert len(data["poses"]) == 20 and len(data["points"]) == 204
    assert {r["kind"] for r in data["residuals"] if r.get("kind")} == {"free-image", "image", "scale-bar"}
    summary = json.loads(capsys.readouterr().out)
    truth = summary["truth"]
    assert len(truth["errors"]) > 700 and truth["max_ratio"] < 4.5, truth["errors"][:3]


def test_the_calibrate_text_names_poses_in_omega_phi_kappa_words(calibrated, capsys):
    """A free image's pose in calibrate's text is a centre and a rotation (omega/phi/kappa), never the rotation
    vector's rx, ry, rz; an image near phi = +-90 deg gets the note that only omega +- kappa is determined."""
    assert main(["calibrate", str(EXAMPLE / "project.toml"), "--out", str(calibrated)]) == 0
    cap = capsys.readouterr()
    text = cap.out + cap.err
    inflated = next(line for line in text.splitlines() if line.startswith("Variance inflated"))
    assert "rotation (omega/phi/kappa)" in inflated
    for word in ("rx", "ry", "rz"):
        assert f".{word} " not in text and f" {word}," not in text and f" {word})" not in text, word
    assert "I01, I02" in text and "(centre and rotation)" in text
    data = json.loads((calibrated / "calibration.json").read_text())
    assert any(r["parameter"].endswith((".rx", ".ry", ".rz")) for r in data["observability"]["inflated"])
    near = {n for n, e in data["poses"].items() if abs(e["omega_phi_kappa_deg"][1]) > 80}
    assert near == {"I01", "I11"}  # phi +85 and -85 deg
    table = text[text.index("Free images (20)"):text.index("Unknown points")]
    note = next(line for line in table.splitlines() if "|phi| > 80 deg" in line)
    assert "I01 (omega + kappa)" in note and "I11 (omega - kappa)" in note
    assert "I02" not in note
    # the report's free-image table carries the same note
    assert main(["report", str(calibrated / "calibration.json"), "--out", str(calibrated / "report"), "-q"]) == 0
    page = next((calibrated / "report").glob("*.html")).read_text()
    tail = page[page.index('id="free-images"'):]
    assert "|phi| &gt; 80 deg" in tail[:tail.index("</section>")] and "I01 (omega + kappa)" in tail


def test_the_poses_table_reads_back_as_the_projects_poses(calibrated):
    """calibrate's poses.csv: every free image with its camera, centre, omega, phi, kappa and their sigmas, in
    the columns [poses] reads: read back, the same poses (to the digits written) and priors of those sigmas."""
    import numpy as np

    from theograph.model.free_camera import POSE_NAMES
    from theograph.project.control import read_poses_file
    from theograph.units import rad_from_arcsec

    data = json.loads((calibrated / "calibration.json").read_text())
    text = (calibrated / "poses.csv").read_text()
    assert "image,camera,state,x_m,y_m,z_m,omega_deg,phi_deg,kappa_deg,sigma_x_mm" in text
    assert ",K1,," in text
    given = read_poses_file(calibrated / "poses.csv")
    assert given.images == list(data["poses"]) and set(given.state) == {"prior"}
    for r, n in enumerate(given.images):
        pose = np.array([data["poses"][n]["parameters"][k]["value"] for k in POSE_NAMES])
        np.testing.assert_allclose(given.pose[r], pose, atol=1e-12)
        angles = data["poses"][n]["omega_phi_kappa"]
        np.testing.assert_allclose(given.sigma[r, 3:], [angles[k]["sigma"] for k in ("omega", "phi", "kappa")],
                                   rtol=1e-12)
        assert 0 < given.sigma[r, 3] < float(rad_from_arcsec(1000.0))  # omega, kappa: large where phi is near 90 deg


def test_the_report_shows_cameras_points_and_free_images(calibrated):
    assert main(["report", str(calibrated / "calibration.json"), "--out", str(calibrated), "-q"]) == 0
    html = (calibrated / "calibration.html").read_text()
    assert "Free images (20)" in html and "Camera K1" in html and "Camera C2" in html
    assert "T200" in html and "I20" in html
    assert "\u03c3omega \u2033" in html and "\u03c3rx" not in html
    assert "<td>I11 rotation (omega/phi/kappa)</td>" in html and "I11.rx" not in html and "I11.ry" not in html
    assert "<td>centre and rotation</td>" in html and "x, y, z, rx, ry, rz" not in html
    # a free network's axes are its own: no compass words
    assert ">x [m]</text>" in html and ">y [m]</text>" in html and "(east) [m]" not in html
    assert "clockwise from the y axis" in html and "clockwise from north" not in html


def test_the_recording_shows_cameras_rays_and_ellipsoids(calibrated, capsys):
    from viz.readback import read_recording

    rrd = calibrated / "calibration.rrd"
    assert main(["view", str(calibrated / "calibration.json"), "--rrd", str(rrd)]) == 0
    cap = capsys.readouterr()
    assert "24 theodolite-camera image(s) (24 frusta) and 20 free image(s)" in cap.out
    # the bar counts every image it draws, the free ones too
    assert "images (frusta, points, residuals)" in cap.err and "44/44" in cap.err and "24/24" not in cap.err
    assert "residual arrows x 100 (the RMS of " in cap.out and "image residuals drawn as about 3 %" in cap.out
    rec = read_recording(rrd)
    frusta = [e for e in rec.entities("/world/free_images") if e.count("/") == 3]
    assert len(frusta) == 20 and "Pinhole:image_from_camera" in rec.components(frusta[0])
    assert len(rec.entities("/world/rays/free")) == 20
    assert rec.values("/world/points/tie/ellipsoids", "Ellipsoids3D:half_sizes").shape == (204, 3)
    assert rec.entities("/world/images")  # the theodolite-cameras' frusta


def test_free_images_alone_get_the_residual_scale_of_their_residuals(calibrated):
    """A result of free images only (as an imported AICON project gives) has its arrows scaled by its own
    residuals as the theodolite-cameras' are, not left at x 1."""
    import dataclasses

    import numpy as np
    from theograph.viz import layers
    from theograph.viz.geometry import residual_scale
    from theograph.viz.scene import scene_from

    scene = scene_from(calibrated / "calibration.json")
    fi = scene.free_images
    free_only = dataclasses.replace(scene, images=None)
    ok = ~fi.flagged
    expected = residual_scale(fi.residual_px[ok], np.median([scene.cameras[c].width_px for c in set(fi.camera)]))
    assert expected > 1
    style = layers.style_for(free_only)
    assert style.residual_scale == expected and f"RMS of {int(ok.sum())} unflagged" in style.residual_scale_why
    assert layers.images_drawn(free_only, style) == 20
    assert layers.style_for(free_only, residual_scale_=7.0).residual_scale_why == "as given"
