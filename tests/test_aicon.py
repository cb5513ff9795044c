"""AICON-style flat files (theograph.files.aicon, docs/close-range.md): the shipped close-range example's free
images exported and imported back solve exactly as the project they came from; the exported files follow the
collinearity equations of the layout's reference reader; bad files are exit code 2 with file, line and field."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from theograph.cli import main
from theograph.errors import FileFormatError
from theograph.files.aicon import Camera, camera_of, read_flat_files
from theograph.model.free_camera import POSE_NAMES, pose_from_opk, project_free

DATA = Path(__file__).resolve().parents[1] / "theograph" / "data" / "close_range"
PIXEL_UM = 4.5


def _rot(omega, phi, kappa):
    """``rot_x(omega) rot_y(phi) rot_z(kappa)`` written out element by element (Luhmann's omega-phi-kappa
    matrix), independently of theograph.rotations."""
    co, so, cp, sp, ck, sk = np.cos(omega), np.sin(omega), np.cos(phi), np.sin(phi), np.cos(kappa), np.sin(kappa)
    return np.array([[cp * ck, -cp * sk, sp],
                     [co * sk + so * sp * ck, co * ck - so * sp * sk, -so * cp],
                     [so * sk - co * sp * ck, so * ck + co * sp * sk, co * cp]])


def aicon_image_mm(cam: Camera, p_mm, opk, X_mm) -> np.ndarray:
    """Image coordinates (N, 2) mm of object points ``X_mm`` (N, 3): the collinearity equations with the
    corrections at the ideal point and added, AICON's balanced radial term (r0), written out here."""
    k = (np.asarray(X_mm) - p_mm) @ _rot(*opk)  # rows: R^T (X - X0)
    xs, ys = -cam.c_mm * k[:, 0] / k[:, 2], -cam.c_mm * k[:, 1] / k[:, 2]
    r2, r02 = xs * xs + ys * ys, cam.r0_mm**2
    A1, A2, A3 = cam.A
    (B1, B2), (C1, C2) = cam.B, cam.C
    dr = A1 * (r2 - r02) + A2 * (r2**2 - r02**2) + A3 * (r2**3 - r02**3)
    dx = xs * dr + B1 * (r2 + 2 * xs * xs) + 2 * B2 * xs * ys + C1 * xs + C2 * ys
    dy = ys * dr + B2 * (r2 + 2 * ys * ys) + 2 * B1 * xs * ys
    return np.column_stack([cam.x0_mm + xs + dx, cam.y0_mm + ys + dy])


def _free_project(folder: Path) -> Path:
    """The shipped example's free images and scale bars as a project of their own, its points started from the
    truth (a free network's datum is the minimum norm of the corrections to the starting coordinates)."""
    folder.mkdir()
    for f in ("free_images.csv", "scale_bars.csv"):
        shutil.copy(DATA / f, folder / f)
    truth = json.loads((DATA / "truth.json").read_text())
    text = (DATA / "project.toml").read_text()
    k1 = text[text.index("[cameras.K1]"):text.index("[cameras.C1]")]
    lines = ["point,x_m,y_m,z_m"] + [f"{n},{x!r},{y!r},{z!r}" for n, e in truth["points"].items()
                                     for x, y, z in [e["xyz_m"]]]
    (folder / "points.csv").write_text("\n".join(lines) + "\n")
    (folder / "project.toml").write_text(
        'schema = "theograph.project/1"\nname = "close_range_free"\n\n' + k1
        + '[points]\nfile = "points.csv"\n\n[datum]\ntype = "free"\n\n'
        '[[observations]]\ntype = "free-image"\nfile = "free_images.csv"\n\n'
        '[[observations]]\ntype = "scale-bar"\nfile = "scale_bars.csv"\n')
    return folder / "project.toml"


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    from theograph.project import load_project
    from theograph.project.run import solve_project

    base = tmp_path_factory.mktemp("aicon")
    project = _free_project(base / "original")
    # the points the images see: the truth lists unobserved ones too, which [points] refuses
    names = {line.split(",")[2] for line in (DATA / "free_images.csv").read_text().splitlines()[2:] if line}
    pts = (base / "original" / "points.csv").read_text().splitlines()
    (base / "original" / "points.csv").write_text("\n".join([pts[0]] + [r for r in pts[1:] if r.split(",")[0] in
                                                                        names]) + "\n")
    return base, project, solve_project(load_project(project)).data


def test_export_import_round_trip_solves_identically(solved):
    from theograph.project import load_project
    from theograph.project.run import solve_project

    base, project, a = solved
    assert main(["export-aicon", str(project), "--out", str(base / "flat"), "--pixel-um", str(PIXEL_UM), "-q"]) == 0
    assert sorted(p.suffix for p in (base / "flat").iterdir()) == [".eor", ".ior", ".obc", ".phc", ".scale"]
    assert main(["import-aicon", str(base / "flat"), "--out", str(base / "imported"), "-q"]) == 0
    b = solve_project(load_project(base / "imported" / "project.toml")).data
    assert b["cameras"]["K1"]["distortion"] == "photogrammetric"
    assert set(a["points"]) == set(b["points"])
    for n, e in a["points"].items():
        assert np.allclose(b["points"][n]["xyz_m"], e["xyz_m"], rtol=0, atol=1e-9)
        assert np.allclose(b["points"][n]["sigma_m"], e["sigma_m"], rtol=1e-9, atol=0)
    ca, cb = a["cameras"]["K1"]["parameters"], b["cameras"]["K1"]["parameters"]
    # brown = photogrammetric with k1, k2, k3 = a1, a2, a3, p1 = b2, p2 = b1 (theograph.model.distortion)
    for x, y in (("focal_px", "focal_px"), ("cx_px", "cx_px"), ("cy_px", "cy_px"), ("k1", "a1"), ("k2", "a2"),
                 ("p1", "b2"), ("p2", "b1")):
        assert cb[y]["value"] == pytest.approx(ca[x]["value"], rel=1e-9, abs=1e-12)
        assert cb[y]["sigma"] == pytest.approx(ca[x]["sigma"], rel=1e-9)
    # images are numbered in the order of the file: I01 -> 1 -> I1
    for name, e in a["poses"].items():
        other = b["poses"][f"I{int(name[1:])}"]["parameters"]
        for p, v in e["parameters"].items():
            assert other[p]["value"] == pytest.approx(v["value"], rel=0, abs=1e-9)
    assert b["statistics"]["sigma0"] == pytest.approx(a["statistics"]["sigma0"], rel=1e-9)


def test_an_imported_result_starts_from_its_exterior_orientations_and_solves_as_the_original(solved, tmp_path):
    """A solved network exported (its poses 'adjusted'), imported (the exterior orientations as [poses],
    omega, phi, kappa as AICON states them) and solved gives the original's points, poses, camera and sigma0
    (to 1e-9); the start says the poses came from the file."""
    from theograph.project import load_project
    from theograph.project.run import solve_project

    base, project, a = solved
    result = tmp_path / "calibration.json"
    result.write_text(json.dumps(a))
    assert main(["export-aicon", str(result), "--out", str(tmp_path / "flat"), "--pixel-um", str(PIXEL_UM),
                 "-q"]) == 0
    assert main(["import-aicon", str(tmp_path / "flat"), "--out", str(tmp_path / "imported"), "-q"]) == 0
    imported = load_project(tmp_path / "imported" / "project.toml")
    poses = imported.poses
    assert poses is not None and len(poses) == 20 and set(poses.state) == {"free"}
    for r, name in enumerate(poses.images):
        original = np.array([a["poses"][f"I{int(name[1:]):02d}"]["parameters"][n]["value"] for n in POSE_NAMES])
        assert np.max(np.abs(poses.pose[r] - original)) < 1e-12
    b = solve_project(imported).data
    assert [n["variable"].split(", ")[:2] for n in b["starting_values"]["notes"] if n["given"]] == [["I1", "I2"]]
    assert not [n for n in b["starting_values"]["notes"] if n["computed"]]
    for n, e in a["points"].items():
        assert np.allclose(b["points"][n]["xyz_m"], e["xyz_m"], rtol=0, atol=1e-9)
    for name, e in a["poses"].items():
        other = b["poses"][f"I{int(name[1:])}"]["parameters"]
        for p, v in e["parameters"].items():
            assert other[p]["value"] == pytest.approx(v["value"], rel=0, abs=1e-9)
    assert b["cameras"]["K1"]["parameters"]["focal_px"]["value"] == pytest.approx(
        a["cameras"]["K1"]["parameters"]["focal_px"]["value"], rel=1e-9)
    assert b["statistics"]["sigma0"] == pytest.approx(a["statistics"]["sigma0"], rel=1e-9)


def test_exported_result_follows_the_collinearity_equations(solved, tmp_path):
    """The result's cameras, poses and points written as flat files predict the photo coordinates the way the
    layout's reference reader computes them: measured + residual (adjusted minus measured), to 1e-9 mm."""
    from theograph.files.aicon import export_flat_files
    from theograph.project import load_project

    _, project, data = solved
    files, _ = export_flat_files(load_project(project), tmp_path, {"*": PIXEL_UM * 1e-3}, data)
    assert len(files) == 5
    ff = read_flat_files(tmp_path)
    assert all(img.oriented for img in ff.images.values())
    cam = ff.cameras["1"]
    by_image: dict[str, list] = {}
    for p in ff.photos:
        by_image.setdefault(p.image, []).append(p)
    worst = 0.0
    for number, photos in by_image.items():
        img = ff.images[number]
        xy = aicon_image_mm(cam, img.p_mm, img.opk_rad, [ff.points[p.point].xyz_mm for p in photos])
        adjusted = np.array([p.xy_mm + p.residual_mm for p in photos])
        worst = max(worst, float(np.max(np.abs(xy - adjusted))))
    assert worst < 1e-9
    assert np.max(np.abs([p.residual_mm for p in ff.photos])) > 1e-5  # the residuals are there


def test_balanced_radial_distortion_is_folded_exactly():
    """A camera with AICON's r0 and every correction: theograph's pixels of the imported camera equal the flat
    files' collinearity equations (through the pixel pitch) to 1e-9 px."""
    cam = Camera("1", 24.3, 0.021, -0.034, (-2.1e-4, 3.0e-7, -1.0e-10), (4.0e-6, -7.0e-6), (1.5e-4, -3.0e-5), 9.5,
                 (23.5, 15.6), (6000, 4000))
    ps = camera_of(cam)
    rng = np.random.default_rng(3)
    X = rng.uniform([-400, -300, 1500], [400, 300, 2500], (50, 3))
    opk, p_mm = np.array([0.02, -0.03, 0.4]), np.array([10.0, -20.0, 0.0])
    # a camera looking along +Z: the photo frame looks along its -z, so turn it over (omega = pi)
    opk[0] += np.pi
    expected_mm = aicon_image_mm(cam, p_mm, opk, X)
    px, py = cam.pixel_mm
    expected = np.column_stack([(6000 - 1) / 2 + expected_mm[:, 0] / px, (4000 - 1) / 2 - expected_mm[:, 1] / py])
    pose = pose_from_opk(opk[0], opk[1], opk[2], p_mm * 1e-3)
    uv = project_free(np.repeat(pose[None], len(X), 0), np.repeat(ps.values[None], len(X), 0), X * 1e-3,
                      distortion="photogrammetric", jacobians=False).uv
    assert np.max(np.abs(uv - expected)) < 1e-9
    assert np.max(np.abs(expected_mm - aicon_image_mm(Camera(**{**cam.__dict__, "r0_mm": 0.0}), p_mm, opk, X))) > 1e-3


IOR = """# camera 1
       1   -999   -24.3   0.02   -0.03   -2.0e-4   3.0e-7   0.0
                  0.0
                  1.0e-6  -2.0e-6
                  0.0  0.0
                  23.5  15.6  6000  4000
"""
EOR = """       1      1   0.0  0.0  2000.0   3.141592653589793  0.0  0.0  0  1  1
       2      1   300.0  0.0  2000.0   3.141592653589793  0.1  0.0  0  1  2
       3      1   0.0  0.0  2000.0   3.141592653589793  0.0  0.0  0  0  1
"""
PHC = """       1      101   1.0   2.0   0.0005 0.0005   0 0   1 1 1
       1      102   -1.0  0.5   0.0005 0.0005   0 0   1 1 1
       2      101   1.2   2.1   0.0005 0.0005   0 0   1 1 1
       2      102   -0.8  0.4   0.0005 0.0005   0 0   1 0 1
       3      101   0.0   0.0   0.0005 0.0005   0 0   1 1 1
"""
OBC = """       101   10.0  20.0  0.0   0 0 0   2 1 1 0
       102   -10.0  5.0  0.0   0.01 0.01 0.01   2 1 0 0
       103   0.0  0.0  0.0   0 0 0   0 0 1 0
"""
SCALE = '         0 "bar one"   101   102   22.9   0.01  1\n'


def _write(folder: Path, **changes) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for ext, text in {"ior": IOR, "eor": EOR, "phc": PHC, "obc": OBC, "scale": SCALE, **changes}.items():
        (folder / f"net.{ext}").write_text(text)
    return folder


def test_reading_statuses_and_the_scale_bar_name(tmp_path):
    ff = read_flat_files(_write(tmp_path / "ok"))
    assert ff.cameras["1"].c_mm == 24.3
    assert not ff.images["1"].oriented and ff.images["2"].oriented and not ff.images["3"].active
    # the inactive measurement (status 0) and those of the inactive image are left out
    assert [(p.image, p.point) for p in ff.photos] == [("1", "101"), ("1", "102"), ("2", "101")]
    assert ff.points["101"].new and not ff.points["102"].new and not ff.points["103"].active
    assert ff.bars[0].name == "bar one" and ff.bars[0].ends == ("101", "102")
    assert main(["import-aicon", str(tmp_path / "ok"), "--out", str(tmp_path / "p"), "-q"]) == 0
    text = (tmp_path / "p" / "project.toml").read_text()
    assert "[control]" in text and "[datum]" not in text and 'distortion = "photogrammetric"' in text
    assert (tmp_path / "p" / "control.csv").read_text().count("\n") == 3  # comment, header, point 102
    # the exterior orientation of the oriented image (status 2) is its starting pose; image 1 is not oriented
    assert '[poses]\nfile = "poses.csv"' in text
    assert (tmp_path / "p" / "poses.csv").read_text().splitlines()[2:] == ["I2,300.0,0.0,2000.0,3.141592653589793,"
                                                                           "0.1,0.0"]


@pytest.mark.parametrize("ext, old, new, where", [
    ("phc", "       1      102   -1.0  0.5   0.0005 0.0005   0 0   1 1 1",
     "       1      102   -1.0  0.5   0.0005 0.0005   0 0   1 1", "net.phc, line 2, field 'internal'"),
    ("eor", "0.1  0.0  0  1  2", "0.1  0.0  0  1", "net.eor, line 2, field 'orientation_status': expected 11 fields"),
    ("eor", "0.1  0.0  0  1  2", "0.1  0.0  0  1  2  7", "net.eor, line 2, field 'orientation_status': expected 11 fields "
                                                 "(image, camera"),
    ("ior", "23.5  15.6  6000  4000", "23.5  15.6", "net.ior, line 6, field 'width_px'"),
    ("obc", "   -10.0  5.0  0.0", "   -10.0  five  0.0", "net.obc, line 2, field 'Y_mm'"),
    ("phc", "       2      101   1.2", "       7      101   1.2", "net.phc, line 3, field 'image'"),
    ("eor", "       2      1   300.0", "       2      4   300.0", "net.eor, line 2, field 'camera'"),
    ("ior", "-24.3", "24.3", "net.ior, line 2, field 'ck_mm'"),
    ("scale", "101   102", "101   109", "net.scale, line 1, field 'to'"),
    ("eor", "0  1  2", "1  1  2", "net.eor, line 2, field 'rotation_order'"),
])
def test_bad_files_exit_2_naming_file_line_and_field(tmp_path, capsys, ext, old, new, where):
    text = {"ior": IOR, "eor": EOR, "phc": PHC, "obc": OBC, "scale": SCALE}[ext]
    assert old in text
    folder = _write(tmp_path / "bad", **{ext: text.replace(old, new, 1)})
    assert main(["import-aicon", str(folder), "--out", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert where in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out" / "project.toml").exists()


def test_missing_file_and_missing_pixel_size_are_exit_2(tmp_path, capsys, solved):
    folder = _write(tmp_path / "nophc")
    (folder / "net.phc").unlink()
    assert main(["import-aicon", str(folder), "--out", str(tmp_path / "out"), "-q"]) == 2
    assert "no .phc file" in capsys.readouterr().err
    assert main(["export-aicon", str(solved[1]), "--out", str(tmp_path / "flat"), "-q"]) == 2
    assert "pixel size" in capsys.readouterr().err
    assert not (tmp_path / "flat").exists() or not any((tmp_path / "flat").iterdir())


def test_imported_numbers_come_back_on_export(tmp_path):
    """An imported project exported again keeps the files' camera and image numbers (compared line by line)."""
    eor = EOR.splitlines()
    eor = "\n".join(["1 4" + eor[0][15:], "12 4" + eor[1][15:]]) + "\n"
    folder = _write(tmp_path / "ok", ior=IOR.replace("       1   -999", "       4   -999"), eor=eor,
                    phc=PHC.replace("       2      1", "      12      1").replace("       3      101", "#"))
    assert main(["import-aicon", str(folder), "--out", str(tmp_path / "p"), "-q"]) == 0
    assert main(["export-aicon", str(tmp_path / "p" / "project.toml"), "--out", str(tmp_path / "back"),
                 "--pixel-um", "3.9166666666666665", "-q"]) == 0
    eor = [line.split() for line in (tmp_path / "back" / "ok.eor").read_text().splitlines()]
    assert [line[:2] for line in eor] == [["1", "4"], ["12", "4"]]
    # the given pose comes back pre-oriented (status 2), the image without one not oriented (1)
    assert eor[1][2:8] == ["300.0", "0.0", "2000.0", "3.141592653589793", "0.1", "0.0"] and eor[1][-1] == "2"
    assert eor[0][-1] == "1"


@pytest.mark.parametrize("ext, old, new, words", [
    ("eor", "0.1  0.0  0  1  2", "0.1  0.0  0  1", "got 10: the last field (orientation_status) is missing"),
    ("eor", "0.1  0.0  0  1  2", "0.1  0.0  0", "got 9: the last 2 fields (image_status, orientation_status) are missing"),
    ("eor", "0.1  0.0  0  1  2", "0.1  0.0  0  1  2  7", "got 12: 1 field(s) too many after orientation_status"),
    ("obc", "0.01 0.01 0.01   2 1 0 0", "0.01", "expected 4 or 11 fields (point, X_mm, Y_mm, Z_mm, sigma_X_mm, "
     "sigma_Y_mm, sigma_Z_mm, rays, status, new, datum), got 5: the last 6 fields (sigma_Y_mm, sigma_Z_mm, rays, "
     "status, new, datum) are missing"),
    ("ior", "23.5  15.6  6000  4000", "23.5  15.6", "on line 5 of a camera's five (sensor_width_mm, sensor_height_mm, "
     "width_px, height_px), got 2: the last 2 fields (width_px, height_px) are missing"),
])
def test_a_short_line_names_its_missing_fields(tmp_path, ext, old, new, words):
    text = {"ior": IOR, "eor": EOR, "obc": OBC}[ext]
    assert old in text
    with pytest.raises(FileFormatError) as err:
        read_flat_files(_write(tmp_path / "bad", **{ext: text.replace(old, new, 1)}))
    assert words in str(err.value), str(err.value)


def test_import_replaces_an_existing_project_only_with_overwrite(tmp_path, capsys):
    """An edited project.toml and poses.csv in --out are refused (exit 2, named, --overwrite suggested, nothing
    written); with --overwrite they are replaced and the run says which files."""
    folder, out = _write(tmp_path / "flat"), tmp_path / "p"
    assert main(["import-aicon", str(folder), "--out", str(out), "-q"]) == 0
    (out / "project.toml").write_text((out / "project.toml").read_text() + "# edited\n")
    (out / "poses.csv").write_text("image,x_mm,y_mm,z_mm,omega_rad,phi_rad,kappa_rad\nI2,1,2,3,0,0,0\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert main(["import-aicon", str(folder), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"import-aicon would replace {out / 'control.csv'}, " in err and str(out / "poses.csv") in err
    assert str(out / "project.toml") in err and "--overwrite" in err and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing written, no staging left
    assert main(["import-aicon", str(folder), "--out", str(out), "--overwrite"]) == 0
    said = capsys.readouterr().out
    assert "replaced the earlier control.csv, free_images.csv, points.csv, poses.csv, project.toml, scale_bars.csv" \
           in said
    assert "# edited" not in (out / "project.toml").read_text() and "I2,300.0" in (out / "poses.csv").read_text()
    assert sorted(p.name for p in out.iterdir()) == sorted(before)


def test_export_counts_what_it_leaves_out_and_numbers_as_jaicov(tmp_path, capsys):
    """The shipped example's theodolite-camera images have no place in the flat files: the export says how many
    rows of which kind it left out, and why, on stdout (-q or not).  Cameras and images are numbered from 1,
    scale bars from 0, as JAiCov's example files number them."""
    from theograph.project import load_project

    project = load_project(DATA / "project.toml")
    rows = sum(len(o) for o in project.observations if o.kind == "image")
    assert rows > 0
    assert main(["export-aicon", str(DATA / "project.toml"), "--out", str(tmp_path / "flat"), "--pixel-um",
                 str(PIXEL_UM), "-q"]) == 0
    said = capsys.readouterr().out
    assert "note: left out, as the flat files hold only the calibration's images of free cameras" in said
    assert f"{rows} 'image' row(s) (images of theodolite-cameras)" in said
    bars = [ln.split()[0] for ln in (tmp_path / "flat" / "close_range.scale").read_text().splitlines()]
    images = [ln.split()[0] for ln in (tmp_path / "flat" / "close_range.eor").read_text().splitlines()]
    assert bars == ["0", "1"] and images[0] == "1"
