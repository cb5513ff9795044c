"""The coded-image kind and ``theograph detect-targets``: image files of coded targets reach a project file.

Rendered ChArUco images (theograph.simulate.coded_images) are detected by reading the entry, give the rows
the library's detection gives, fail with file, line and field on a bad image or option, and solve to the
truth; the command writes the same measurements as a free-image file and a project that calibrates.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from theograph import kinds
from theograph.cli import main
from theograph.errors import FileFormatError, InputError
from theograph.kinds.coded_image import free_image_observations
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.project.truth import truth_errors
from theograph.simulate.coded_images import charuco_scene, write_coded_project
from theograph.targets.coded import Board, detector, read_image

CONTROL = ("C0", "C5", "C18", "C23")


@pytest.fixture(scope="module")
def scene():
    return charuco_scene(3, n_images=4)


@pytest.fixture
def project(scene, tmp_path):
    return write_coded_project(scene, tmp_path / "coded", control=CONTROL, sigma_px=0.1)


def test_reading_the_entry_detects_the_rows_the_library_detects(scene, project):
    obs = load_project(project).observations[0]
    assert obs.kind == "coded-image" and kinds.kind_of(obs).free_images(obs) is obs
    find = detector(scene.dictionary, None, scene.board)
    folder = project.parent / "images"
    expected = free_image_observations({n: find(read_image(folder / f"{n}.png")) for n in scene.images}, "K1", 0.1)
    assert obs.image == expected.image and obs.point == expected.point and obs.camera == expected.camera
    np.testing.assert_array_equal(obs.uv_px, expected.uv_px)
    np.testing.assert_array_equal(obs.sigma_px, expected.sigma_px)
    assert len(obs) == 4 * 24 and obs.prefix == "C" and obs.board == scene.board
    # each row is on its image's line of the CSV file (the header is line 2, after the comment)
    assert obs.lines[0] == 3 and obs.lines[-1] == 6


def test_markers_without_a_board_are_named_by_marker_id(scene, project):
    text = project.read_text()
    project.write_text(text[:text.index("board = ")] + 'prefix = "A"\n')
    obs = load_project(project).observations[0]
    assert obs.board is None and len(obs) == 4 * 17 * 4  # 17 markers on the board, four corners each
    assert all(p.startswith("A") and p.rsplit(".", 1)[1] in "0123" for p in obs.point)


def test_a_long_list_of_images_shows_a_bar(project):
    lines = []
    load_project(project, progress=lines.append)
    assert any("images of coded_images searched for coded targets" in ln and "4/4" in ln for ln in lines), lines


def test_write_and_read_again_names_the_same_files(project, tmp_path):
    obs = load_project(project).observations[0]
    path = kinds.get("coded-image").write(obs, tmp_path / "elsewhere" / "again.csv")
    again = kinds.read_file("coded-image", path, dictionary=obs.dictionary, board=obs.board)
    assert again.files == obs.files and again.point == obs.point
    np.testing.assert_array_equal(again.uv_px, obs.uv_px)


def _csv_row(project, r: int, row: str) -> None:
    csv = project.parent / "coded_images.csv"
    lines = csv.read_text().splitlines()
    lines[2 + r] = row
    csv.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("row, words", [
    ("IMG2,K1,images/missing.png", r"'images/missing.png'.*file not found"),
    ("IMG2,K1,coded_images.csv", "OpenCV cannot read it as an image"),
    ("IMG2,K1,images/blank.png", r"no ArUco marker of DICT_4X4_50 \(and so no ChArUco corner\) found in "
                                 r"'images/blank.png'"),
])
def test_a_bad_image_names_the_csv_file_line_and_field(project, row, words):
    import cv2

    cv2.imwrite(str(project.parent / "images" / "blank.png"), np.full((480, 640), 255, np.uint8))
    _csv_row(project, 1, row)
    with pytest.raises(FileFormatError, match=words) as err:
        load_project(project)
    assert err.value.path.endswith("coded_images.csv") and err.value.line == 4 and err.value.field == "file"


@pytest.mark.parametrize("entry, key, words", [
    ('dictionary = "DICT_9X9"', "dictionary", "unknown ArUco dictionary 'DICT_9X9'"),
    ("board = {squares = [7, 5], square_mm = 40.0, marker_mm = 45.0}", "board.marker_mm", "smaller than its square"),
    ("board = {squares = [7], square_mm = 40.0, marker_mm = 30.0}", "board.squares", r"got \[7\]"),
    ("board = {squares = [7, 5], square = 40.0, marker_mm = 30.0}", "board.square", "unknown key 'square'"),
])
def test_a_bad_option_names_the_project_file_line_and_key(project, entry, key, words):
    text = project.read_text()
    start = text.index("dictionary = ") if key == "dictionary" else text.index("board = ")
    end = text.index("\n", start)
    project.write_text(text[:start] + entry + text[end:])
    with pytest.raises(FileFormatError, match=words) as err:
        load_project(project)
    assert err.value.path.endswith("project.toml") and err.value.field == f"observations[0].{key}"
    assert err.value.line is not None


@pytest.mark.parametrize("squares, words", [
    ("[5, 7]", r"17 marker\(s\) of DICT_4X4_50 found in 'images/IMG1.png' but no ChArUco corner of a 5x7 board "
               r"\(40 mm squares, 30 mm markers\): check its squares \(columns x rows: is it 7x5\?\)"),
    ("[70, 50]", "a 70x50 ChArUco board has 1750 markers, more than the 50 of DICT_4X4_50"),
])
def test_a_wrong_board_says_the_markers_were_found(project, squares, words):
    project.write_text(project.read_text().replace("squares = [7, 5]", f"squares = {squares}"))
    with pytest.raises(FileFormatError, match=words):
        load_project(project)


def test_the_command_line_reports_a_bad_image_without_a_traceback(project, capsys):
    _csv_row(project, 0, "IMG1,K1,images/missing.png")
    assert main(["calibrate", str(project), "-q"]) == 2
    err = capsys.readouterr().err
    assert "coded_images.csv" in err and "line 3" in err and "missing.png" in err and "Traceback" not in err
    assert not (project.parent / "results").exists()


def test_a_project_with_coded_images_solves_to_the_truth(project):
    solved = solve_project(load_project(project))
    assert solved.result.converged
    truth = json.loads((project.parent / "truth.json").read_text())
    errors = truth_errors(solved.data, truth)
    labels = {e.label.split(".")[0] for e in errors}
    assert set(truth["poses"]) <= labels and len(errors) >= 4 * 6 + 20 * 3
    assert max(e.ratio for e in errors) < 4.0, max(errors, key=lambda e: e.ratio)


def test_detect_targets_writes_a_free_image_file_and_a_project_that_calibrates(scene, project, tmp_path, capsys):
    images = sorted((project.parent / "images").glob("IMG*.png"))
    out, control, toml = tmp_path / "free.csv", tmp_path / "board.csv", tmp_path / "p.toml"
    argv = ["detect-targets", *map(str, images), "--camera", "K1", "--board", "7x5", "--square-mm", "40",
            "--marker-mm", "30", "--out", str(out), "--control", str(control), "-q"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert all(f"IMG{k}    24 ChArUco corners" in printed for k in range(1, 5)), printed
    obs = kinds.read_file("free-image", out)
    coded = load_project(project).observations[0]
    assert obs.point == coded.point and obs.image == coded.image
    np.testing.assert_allclose(obs.uv_px, coded.uv_px, rtol=1e-12)
    # the printed lines are the entries of a project file beside the CSV file
    shown = printed[printed.index("[control]"):].splitlines()
    toml.write_text('schema = "theograph.project/1"\n[cameras.K1]\ndistortion = "pinhole"\nfocal_px = 700.0\n'
                    'cx_px = 319.5\ncy_px = 239.5\nfree = []\n\n' + "\n".join(ln.strip() for ln in shown) + "\n")
    assert main(["calibrate", str(toml), "-q"]) == 0
    # or the command writes the project itself (replacing its CSV files only when told)
    q = tmp_path / "sub" / "q.toml"
    assert main([*argv, "--project", str(q), "--focal-px", "700", "--overwrite"]) == 0
    assert f"next: theograph calibrate {q}" in capsys.readouterr().out
    assert main(["calibrate", str(q), "-q"]) == 0
    # its camera block says what calibrate does: the focal length is estimated, the rest held
    text = q.read_text()
    assert 'free = ["focal_px"]' in text and "its focal length is estimated" in text
    assert load_project(q).cameras["K1"].params.estimated_names() == ("focal_px",)
    assert "sigma0" not in capsys.readouterr().err  # the default sigma fits the detections: no global-test warning


def test_detect_targets_writes_float64_numbers_that_read_back_exactly(project, tmp_path):
    """Board corners from the square side in float64 (0.04, not float32's 0.03999999910593033); pixels as the
    shortest decimal of OpenCV's float32 values (306.3616, not 306.3616027832031)."""
    import cv2

    from theograph.targets.coded import (
        _subpixel_parameters,
        board_points,
        charuco_board,
        charuco_points,
        detect_charuco,
    )

    image = project.parent / "images" / "IMG1.png"
    out, control = tmp_path / "free.csv", tmp_path / "board.csv"
    assert main(["detect-targets", str(image), "--camera", "K1", "--board", "7x5", "--square-mm", "40",
                 "--marker-mm", "30", "--out", str(out), "--control", str(control), "-q"]) == 0
    assert "C0,0.04,0.04,0.0\n" in control.read_text() and "C23,0.24,0.16,0.0\n" in control.read_text()
    board = Board((7, 5), 0.04, 0.03)
    opencv = charuco_points(charuco_board(board.squares, board.square_m, board.marker_m))
    ours = board_points(board)
    assert list(ours) == list(opencv)
    np.testing.assert_allclose(np.array(list(ours.values())), np.array(list(opencv.values())), atol=1e-8)
    assert ours["C23"].tolist() == [0.24, 0.16, 0.0]
    assert "\nC0,0.04,0.04,0.0," in (project.parent / "control.csv").read_text()  # the simulated project's too
    rows = [ln.split(",") for ln in out.read_text().splitlines()[2:]]
    assert max(len(r[3].replace(".", "").lstrip("0")) for r in rows) <= 9  # float32 holds ~7 digits, not 16
    uv = kinds.read_file("free-image", out).uv_px
    grey = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    np.testing.assert_array_equal(uv, detect_charuco(grey, charuco_board((7, 5), 0.04, 0.03)).uv_px)  # read back
    det = cv2.aruco.CharucoDetector(charuco_board((7, 5), 0.04, 0.03))
    det.setDetectorParameters(_subpixel_parameters())
    corners = det.detectBoard(grey)[0]
    np.testing.assert_array_equal(uv.astype(np.float32), corners.reshape(-1, 2))  # OpenCV's values, to the bit


def test_detect_targets_replaces_files_only_with_overwrite(project, tmp_path, capsys):
    """An edited project and its CSV files are refused (exit 2, every file named, nothing written); with
    --overwrite they are replaced, and the run says so."""
    images = [str(p) for p in sorted((project.parent / "images").glob("IMG*.png"))]
    tmp_path = tmp_path / "run"
    out, toml = tmp_path / "free.csv", tmp_path / "p.toml"
    argv = ["detect-targets", *images, "--camera", "K1", "--out", str(out), "--project", str(toml),
            "--focal-px", "700", "-q"]
    assert main(argv) == 0
    toml.write_text(toml.read_text() + "# my edit\n")
    before = {p: p.read_bytes() for p in (out, toml)}
    capsys.readouterr()
    assert main([*argv, "--sigma-px", "0.5"]) == 2
    err = capsys.readouterr().err
    assert f"would replace {out}, {toml}" in err and "--overwrite" in err and "Traceback" not in err
    assert {p: p.read_bytes() for p in (out, toml)} == before and sorted(tmp_path.iterdir()) == [out, toml]
    assert main([*argv, "--sigma-px", "0.5", "--overwrite", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["replaced"] == [str(out), str(toml)] and "# my edit" not in toml.read_text()
    assert sorted(tmp_path.iterdir()) == [out, toml] and ",0.5,0.5" in out.read_text()
    assert main([*argv, "--sigma-px", "0.4", "--overwrite"]) == 0
    assert f"replaced the earlier {out}, {toml} (--overwrite)" in capsys.readouterr().out


def test_markers_without_a_board_print_that_the_network_has_no_scale(tmp_path, capsys):
    """The printed (and written) lines of a free network say it has no scale and how to give it one;
    calibrate warns, once, and not once a scale bar gives it one."""
    import cv2

    images = []
    for n, img in charuco_scene(0, n_images=5).images.items():
        images.append(str(tmp_path / f"{n}.png"))
        cv2.imwrite(images[-1], img)
    out = tmp_path / "free.csv"
    assert main(["detect-targets", *images, "--camera", "K1", "--out", str(out), "-q"]) == 0
    printed = capsys.readouterr().out
    assert "this network has no scale" in printed and 'type = "scale-bar"' in printed
    assert "sigma 0.08 px" in printed
    # the default sigma is a typical value: the printed next step says the global test tells whether it fits
    assert "sigma 0.08 px is the default" in printed and "--sigma-px set to sigma0 x 0.08" in printed
    toml = tmp_path / "p.toml"
    assert main(["detect-targets", *images, "--camera", "K1", "--out", str(out), "--project", str(toml),
                 "--focal-px", "700", "-q", "--overwrite"]) == 0
    assert "this network has no scale" in toml.read_text()
    # said on stdout too, not only inside the project file; markers are no board
    printed = capsys.readouterr().out
    assert "WARNING: Without control points or scale bars this network has no scale" in printed, printed
    assert f"({toml} says how to give it one)" in printed and "board's corners" not in printed
    assert printed.index("WARNING") < printed.index("next: theograph calibrate")
    assert main(["calibrate", str(toml), "-q", "--out", str(tmp_path / "r1")]) == 0
    err = capsys.readouterr().err
    assert err.count("nothing observes the scale of this free network") == 1, err
    (tmp_path / "scale_bars.csv").write_text("from,to,length_mm,sigma_mm\nM0.0,M16.2,200.0,0.1\n")
    toml.write_text(toml.read_text() + '\n[[observations]]\ntype = "scale-bar"\nfile = "scale_bars.csv"\n')
    assert main(["calibrate", str(toml), "-q", "--out", str(tmp_path / "r2")]) == 0
    assert "nothing observes the scale" not in capsys.readouterr().err


def test_a_board_without_control_prints_wrapped_comments_for_a_board(project, tmp_path, capsys):
    """With --board and no --control the printed (and written) comments fit the wrap width, suggest the
    board's corners (as control, or two of them as a scale bar), and say so on stdout with --project; with
    --sigma-px given, no note on the default."""
    from theograph.cli.cmd_detect_targets import COMMENT_WIDTH

    images = [str(p) for p in sorted((project.parent / "images").glob("IMG*.png"))]
    board = ["--board", "7x5", "--square-mm", "40", "--marker-mm", "30"]
    toml = tmp_path / "p.toml"
    assert main(["detect-targets", *images, "--camera", "K1", "--out", str(tmp_path / "free.csv"), *board,
                 "--project", str(toml), "--focal-px", "700", "-q"]) == 0
    printed = capsys.readouterr().out
    assert "WARNING: Without a board's corners as control, control points or scale bars" in printed
    assert "sigma 0.06 px is the default" in printed and "sigma0 x 0.06" in printed
    comments = [ln for ln in toml.read_text().splitlines() if ln.startswith("# ")]
    assert max(map(len, comments)) <= COMMENT_WIDTH, max(comments, key=len)
    text = " ".join(c[2:] for c in comments)
    assert "--control board.csv" in text and "two board corners whose distance is known" in text
    assert "marker corners" not in text and "corners of one marker" not in text
    assert main(["detect-targets", *images, "--camera", "K1", "--out", str(tmp_path / "free.csv"), *board,
                 "--sigma-px", "0.1", "-q", "--overwrite"]) == 0
    printed = capsys.readouterr().out
    shown = [ln for ln in printed.splitlines() if ln.startswith("  # ")]
    assert shown and max(len(ln) - 2 for ln in shown) <= COMMENT_WIDTH
    assert "is the default" not in printed and "sigma 0.1 px" in printed


def test_the_sigma_defaults_in_the_help_are_the_library_s():
    from theograph.cli.cmd_detect_targets import SIGMA_HELP
    from theograph.targets.coded import BOARD_SIGMA_PX, MARKER_SIGMA_PX

    assert f"default {BOARD_SIGMA_PX} for ChArUco corners, {MARKER_SIGMA_PX} for marker corners" in SIGMA_HELP


@pytest.mark.parametrize("extra, words", [
    (["--board", "7x5"], "--board 7x5 needs the board's sizes: give --square-mm and --marker-mm"),
    (["--board", "7x5", "--square-mm", "40"], "give --marker-mm (e.g."),
    (["--board", "7x5", "--square-mm", "40", "--marker-mm", "50"],
     "a ChArUco marker must be smaller than its square; got --marker-mm 50, --square-mm 40"),
    (["--board", "7x5", "--square-mm", "-40", "--marker-mm", "30"], "--square-mm must be a positive length in mm"),
    (["--board", "5x7", "--square-mm", "40", "--marker-mm", "30"],
     "17 marker(s) of DICT_4X4_50 found in IMG1.png but no ChArUco corner of a 5x7 board (40 mm squares, 30 mm "
     "markers): check its squares (columns x rows: is it 7x5?), its square and marker sizes and the dictionary"),
    (["--board", "9x7", "--square-mm", "40", "--marker-mm", "30"], "but no ChArUco corner of a 9x7 board"),
    (["--board", "70x50", "--square-mm", "40", "--marker-mm", "30"], "more than the 50 of DICT_4X4_50"),
    (["--dictionary", "DICT_9X9"], "unknown ArUco dictionary 'DICT_9X9'"),
    (["--dictionary", "DICT_5X5_250"], "no ArUco marker of DICT_5X5_250 found in IMG1.png"),
    (["--focal-px", "700"], "--focal-px is the starting focal length of the project --project writes"),
    (["--project", "p.toml"], "--project needs --focal-px: the free images' starting values"),
    (["--project", "p.toml", "--focal-px", "0"], "--focal-px must be positive, got 0"),
    (["--project", "p.toml", "--focal-px", "-4"], "--focal-px must be positive, got -4"),
    (["--sigma-px", "-0.5"], "--sigma-px must be positive, got -0.5"),
    (["--control", "c.csv"], "give --board too"),
])
def test_detect_targets_mistakes_exit_2_and_write_nothing(project, tmp_path, capsys, extra, words):
    out = tmp_path / "free.csv"
    image = project.parent / "images" / "IMG1.png"
    assert main(["detect-targets", str(image), "--camera", "K1", "--out", str(out), "-q", *extra]) == 2
    err = capsys.readouterr().err
    assert words in err and "None" not in err and not out.exists()


def test_detect_targets_on_a_missing_or_empty_image(project, tmp_path, capsys):
    out = tmp_path / "free.csv"
    assert main(["detect-targets", str(tmp_path / "none.png"), "--camera", "K1", "--out", str(out), "-q"]) == 2
    assert "none.png" in capsys.readouterr().err and not out.exists()
    blank = tmp_path / "blank.png"
    shutil.copy(project.parent / "images" / "IMG1.png", tmp_path / "IMG1.png")
    import cv2

    cv2.imwrite(str(blank), np.full((40, 40), 255, np.uint8))
    assert main(["detect-targets", str(blank), "--camera", "K1", "--out", str(out), "--json"]) == 2
    assert "no ArUco marker of DICT_4X4_50 found in blank.png" in capsys.readouterr().err and not out.exists()
    assert main(["detect-targets", str(blank), str(tmp_path / "IMG1.png"), "--camera", "K1", "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["points_per_image"] == {"blank": 0, "IMG1": 68} and summary["rows"] == 68 and out.exists()


def test_a_board_from_code_or_from_its_table():
    from theograph.kinds.coded_image import board_from_table

    def fail(message, key):
        return InputError(f"{key}: {message}")

    b = Board((7, 5), 0.04, 0.03)
    assert board_from_table(b, fail) is b
    assert board_from_table({"squares": [7, 5], "square_m": 0.04, "marker_cm": 3.0}, fail) == b
    with pytest.raises(InputError, match="marker_mm: expected one marker_<length>"):
        board_from_table({"squares": [7, 5], "square_m": 0.04}, fail)


def test_theodolite_camera_images_of_a_board_are_image_rows_that_resect_the_station(tmp_path):
    """Images named with station and readings a, e: image-kind rows, whose solve puts the station (position
    and orientation) within 4 sigma of the truth."""
    import cv2

    from theograph.model import camera_parameters, mount_parameters, station_parameters
    from theograph.model.free_camera import pose_vector
    from theograph.model.instrument import camera_pose, readings_for_pixel
    from theograph.simulate.coded_images import board_sheet, render_sheet
    from theograph.targets.coded import board_points
    from theograph.units import deg_from_rad

    board = Board((7, 5), 0.1, 0.075)
    sheet, m_per_px = board_sheet(board, px_per_square=40)
    # the board stands 2.5 m north of the station, its printed side (its -z) facing south
    R_world_board = np.column_stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    centre = np.array([0.0, 2.5, 1.5])
    p_world_board = centre - R_world_board @ np.array([0.35, 0.25, 0.0])
    truth = {"x": 0.02, "y": -0.01, "z": 1.48, "orientation": 0.05}
    st = station_parameters(truth).values[None]
    mt = mount_parameters().values[None]
    cam = {"focal_px": 700.0, "cx_px": 319.5, "cy_px": 239.5}
    a0, e0 = readings_for_pixel(st, mt, camera_parameters(dict(cam), "pinhole").values[None], centre[None],
                                np.array([[319.5, 239.5]]), "pinhole")
    rows = []
    for k, (da, de) in enumerate([(0.0, 0.0), (0.12, 0.05), (-0.12, -0.05), (0.1, -0.08), (-0.1, 0.08)]):
        a, e = a0 + da, e0 + de
        R_world_camera, p_world_camera = camera_pose(st, mt, a, e)
        img = render_sheet(sheet, m_per_px, pose_vector(R_world_camera[0], p_world_camera[0]), cam, (640, 480),
                           R_world_sheet=R_world_board, p_world_sheet=p_world_board)
        cv2.imwrite(str(tmp_path / f"T{k + 1}.png"), np.clip(np.round(img), 0, 255).astype(np.uint8))
        rows.append(f"T{k + 1},K1,T{k + 1}.png,S1,{float(deg_from_rad(a[0]))!r},{float(deg_from_rad(e[0]))!r}")
    (tmp_path / "coded.csv").write_text("image,camera,file,station,a_deg,e_deg\n" + "\n".join(rows) + "\n")
    corners = board_points(board)
    (tmp_path / "control.csv").write_text("point,x_m,y_m,z_m\n" + "".join(
        f"{n},{','.join(repr(float(v)) for v in R_world_board @ x + p_world_board)}\n" for n, x in corners.items()))
    (tmp_path / "project.toml").write_text(
        'schema = "theograph.project/1"\n[cameras.K1]\ndistortion = "pinhole"\nwidth_px = 640\nheight_px = 480\n'
        'focal_px = 700.0\ncx_px = 319.5\ncy_px = 239.5\nfree = []\n\n[stations.S1]\ncamera = "K1"\nx_m = 0.0\n'
        'y_m = 0.0\nz_m = 1.5\norientation_deg = 2.0\nfree = ["x", "y", "z", "orientation"]\n'
        'fixed = ["mount_pitch", "mount_yaw", "mount_roll"]\n\n[control]\nfile = "control.csv"\n\n'
        '[[observations]]\ntype = "coded-image"\nfile = "coded.csv"\nsigma_px = 0.1\n'
        'board = {squares = [7, 5], square_m = 0.1, marker_m = 0.075}\n')
    project = load_project(tmp_path / "project.toml")
    obs = project.observations[0]
    assert obs.kind == "coded-image" and obs.station == ["S1"] * len(obs) and len(obs) == 5 * 24
    assert obs.camera == ["K1"] * len(obs) and obs.face == ["left"] * len(obs)
    solved = solve_project(project)
    assert solved.result.converged and {f.kind for f in solved.built.problem.families if f.kind} == {"coded-image"}
    errors = truth_errors(solved.data, {"stations": {"S1": {"camera": "K1", "parameters": truth}}})
    assert {e.label for e in errors} >= {"S1.x", "S1.y", "S1.z", "S1.orientation"}
    assert max(e.ratio for e in errors) < 4.0, errors
    again = kinds.read_file("coded-image", kinds.get("coded-image").write(obs, tmp_path / "w" / "again.csv"),
                            board=obs.board)
    assert again.station == obs.station and again.point == obs.point
    np.testing.assert_allclose(again.a_rad, obs.a_rad, rtol=1e-12)


@pytest.mark.parametrize("header, cells, column, words", [
    ("image,camera,file,station,a_deg", ",S1,10.0", "e_deg", "needs station and readings a, e: add a column 'e_deg'"),
    ("image,camera,file,face", ",left", "face", "a face belongs to a station's image"),
])
def test_a_station_image_without_its_readings_names_the_column(project, header, cells, column, words):
    csv = project.parent / "coded_images.csv"
    body = [ln for ln in csv.read_text().splitlines()[2:] if ln]
    csv.write_text("\n".join([header] + [ln + cells for ln in body]) + "\n")
    with pytest.raises(FileFormatError, match=words) as err:
        load_project(project)
    assert err.value.field == column and err.value.line == 1


def test_coded_images_export_as_aicon_photo_coordinates(scene, project, tmp_path, capsys):
    from theograph.files.aicon import read_flat_files

    obs = load_project(project).observations[0]
    assert main(["export-aicon", str(project), "--out", str(tmp_path / "flat"), "--pixel-um", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert not any("coded-image" in n for n in out["notes"]), out["notes"]
    ff = read_flat_files(tmp_path / "flat")
    assert len(ff.photos) == len(obs)
