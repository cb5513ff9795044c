"""Free images' exterior orientations given in a project (``[poses]``, docs/project-format.md 3.7): read with
errors naming file, line and field; used as starting values (the other images resected outward from them),
held, or under a prior; the same minimum as the start from the images alone, also from a poor orientation."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from test_aicon import DATA, _free_project

from theograph.cli import main
from theograph.errors import FileFormatError
from theograph.model.free_camera import POSE_NAMES, opk_from_pose, pose_from_opk, pose_matrices
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.units import arcsec_from_rad, deg_from_rad, rad_from_deg

HEADER = "image,x_m,y_m,z_m,omega_deg,phi_deg,kappa_deg"


def _project(folder: Path, points: bool = True) -> Path:
    """The shipped example's free images and scale bars as a free network of their own (test_aicon), solved
    to a tight tolerance so that two starts reach one minimum to 1e-9; with ``points`` its points start from
    the truth (the datum, minimum norm of the corrections to them, is then the same from any start), else from
    the images."""
    project = _free_project(folder)
    seen = {line.split(",")[2] for line in (DATA / "free_images.csv").read_text().splitlines()[2:] if line}
    pts = (folder / "points.csv").read_text().splitlines()
    (folder / "points.csv").write_text("\n".join([pts[0]] + [r for r in pts[1:] if r.split(",")[0] in seen]) + "\n")
    text = project.read_text() + "\n[solver]\nrelative_tolerance = 1e-14\n"
    if not points:
        text = text.replace('[points]\nfile = "points.csv"\n', "")
    project.write_text(text)
    return project


def _with_poses(project: Path, rows: list[str], header: str = HEADER, table: str = "") -> Path:
    (project.parent / "poses.csv").write_text("\n".join([header] + rows) + "\n")
    text = project.read_text()
    if "[poses]" not in text:
        project.write_text(text.replace("[datum]", f'[poses]\nfile = "poses.csv"\n{table}\n[datum]'))
    return project


def _pose(data: dict, image: str) -> np.ndarray:
    return np.array([data["poses"][image]["parameters"][n]["value"] for n in POSE_NAMES])


def _rows(data: dict, images, offset_m=0.0, offset_deg=0.0, extra: str = "", seed: int = 0) -> list[str]:
    """poses.csv rows of the solution's poses of ``images``, moved by Gaussian offsets (m, deg per axis)."""
    rng = np.random.default_rng(seed)
    out = []
    for n in images:
        om, ph, ka, p = opk_from_pose(_pose(data, n))
        p = p + rng.normal(size=3) * offset_m
        a = deg_from_rad(np.array([om, ph, ka])) + rng.normal(size=3) * offset_deg
        out.append(",".join([n, *(repr(float(v)) for v in (*p, *a))]) + extra)
    return out


def _largest_difference(a: dict, b: dict) -> tuple[float, float]:
    """Largest difference of the points (m) and of the poses (centres m, rotation matrices) of two results (the
    rotation vectors of one rotation may differ by a turn near a half turn)."""
    points = max(float(np.max(np.abs(np.subtract(b["points"][n]["xyz_m"], e["xyz_m"])))) for n, e in a["points"].items())
    poses = 0.0
    for n in a["poses"]:
        (Ra, ca), (Rb, cb) = pose_matrices(_pose(a, n)), pose_matrices(_pose(b, n))
        poses = max(poses, float(np.max(np.abs(Ra - Rb))), float(np.max(np.abs(ca - cb))))
    return points, poses


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The network solved from the images alone: (folder, project file, result dictionary)."""
    base = tmp_path_factory.mktemp("poses")
    project = _project(base / "reference")
    return base, project, solve_project(load_project(project)).data


def _copy(reference, name: str, points: bool = True) -> Path:
    base = reference[0]
    if (base / name).exists():
        shutil.rmtree(base / name)
    return _project(base / name, points)


@pytest.mark.parametrize("images", [["I01", "I05", "I09"], ["I07"], "all"])
def test_given_poses_reach_the_minimum_of_the_start_from_the_images(reference, images):
    """Three given poses (the others resected outward from them), one (the images oriented by themselves and
    placed by it) or every pose: the same points, poses and sigma0 as the start from the images, to 1e-9."""
    _, _, a = reference
    images = list(a["poses"]) if images == "all" else images
    project = _with_poses(_copy(reference, "some"), _rows(a, images))
    b = solve_project(load_project(project)).data
    points, poses = _largest_difference(a, b)
    assert points < 1e-9 and poses < 1e-9
    assert b["statistics"]["sigma0"] == pytest.approx(a["statistics"]["sigma0"], rel=1e-9)
    notes = b["starting_values"]["notes"]
    given = [n for n in notes if n["given"]]
    assert len(given) == 1 and given[0]["variable"] == ", ".join(images) and "poses.csv" in given[0]["how"]
    computed = [n for n in notes if not n["given"] and n["computed"]]
    assert (computed == []) == (len(images) == 20)
    if len(images) == 3:  # started from the given poses, not from a relative orientation
        assert "outward from the 3 given pose(s)" in computed[0]["how"]
        assert "I01" not in computed[0]["variable"] and "I02" in computed[0]["variable"]


@pytest.mark.parametrize("offset_m, offset_deg, points", [(0.05, 2.0, True), (0.05, 2.0, False), (0.2, 10.0, True)])
def test_a_poor_exterior_orientation_still_converges(reference, offset_m, offset_deg, points):
    """Every pose given 5 cm and 2 deg (per axis) off, or 20 cm and 10 deg: the same minimum; without
    approximate coordinates the points start from rays of those poses (a free network's datum then follows the
    start: compared are the datum-free quantities, the camera and sigma0, and the shape, a distance)."""
    _, _, a = reference
    project = _with_poses(_copy(reference, "poor", points), _rows(a, a["poses"], offset_m, offset_deg, seed=4))
    b = solve_project(load_project(project)).data
    assert b["solver"]["converged"]
    assert b["statistics"]["sigma0"] == pytest.approx(a["statistics"]["sigma0"], rel=1e-9)
    if points:
        # the two solves stop at the same cost to the solver's tolerance, not at the same iterate: a few nm
        # (1e-5 of the points' sigmas of ~0.1 mm) is where a different start leaves them
        assert max(_largest_difference(a, b)) < 1e-8
    else:
        for n, e in a["cameras"]["K1"]["parameters"].items():
            if e["state"] != "fixed":  # to a ten-thousandth of its sigma
                assert abs(b["cameras"]["K1"]["parameters"][n]["value"] - e["value"]) < 1e-4 * e["sigma"]
        names = sorted(a["points"])[:2]
        dist = [np.linalg.norm(np.subtract(d["points"][names[0]]["xyz_m"], d["points"][names[1]]["xyz_m"]))
                for d in (a, b)]
        assert dist[1] == pytest.approx(dist[0], rel=1e-9)


def test_a_poor_start_reports_the_same_poses_and_sigmas(reference):
    """Every pose given 20 cm and 15 deg off (a start from which some rotation vectors end more than a half turn
    long): the result holds each pose's rotation vector at most a half turn long, and the same vector, omega,
    phi, kappa and their sigmas as the start from the images, to 1e-6 relative; the truth is compared in
    omega, phi, kappa."""
    from theograph.project.truth import truth_errors

    _, _, a = reference
    project = _with_poses(_copy(reference, "poorer"), _rows(a, a["poses"], 0.2, 15.0, seed=0))
    b = solve_project(load_project(project)).data
    assert b["solver"]["converged"]
    for n, ea in a["poses"].items():
        eb = b["poses"][n]
        assert np.linalg.norm(_pose(b, n)[3:]) <= np.pi
        np.testing.assert_allclose(_pose(b, n), _pose(a, n), atol=1e-9)
        for k in ("x", "y", "z", "rx", "ry", "rz"):
            assert eb["parameters"][k]["sigma"] == pytest.approx(ea["parameters"][k]["sigma"], rel=1e-6)
        for k in ("omega", "phi", "kappa"):
            assert eb["omega_phi_kappa"][k]["sigma"] == pytest.approx(ea["omega_phi_kappa"][k]["sigma"], rel=1e-6)
            assert eb["omega_phi_kappa"][k]["value"] == pytest.approx(ea["omega_phi_kappa"][k]["value"], abs=1e-7)
        labels, cov = b["covariance"][n]["labels"], np.array(b["covariance"][n]["matrix"])
        assert labels[3].endswith(".rx")
        assert np.sqrt(cov[3, 3]) == pytest.approx(eb["parameters"]["rx"]["sigma"], rel=1e-12)
    truth = {"poses": {n: {"parameters": {k: e["parameters"][k]["value"] for k in POSE_NAMES}}
                       for n, e in a["poses"].items()}}
    errors = [e for e in truth_errors(b, truth) if e.label.startswith("I")]
    assert {e.label.rpartition(".")[2] for e in errors} == {"x", "y", "z", "omega", "phi", "kappa"}
    assert max(e.ratio for e in errors) < 1e-3


def test_a_held_pose_stays_at_its_value_and_a_prior_holds_its_pose(reference):
    """``state = fixed``: the pose is not estimated and ends where the file puts it (2 cm and 0.5 deg off the
    free solution); in a free network that pose then fixes the datum, so the network moves onto it with the
    same sigma0.  A prior (1 mm, 0.01 deg) at another such place does the same within its sigmas; one at the free
    solution moves nothing."""
    _, _, a = reference
    held, prior = "I04", "I11"
    header = HEADER + ",state,sigma_x_m,sigma_y_m,sigma_z_m,sigma_omega_deg,sigma_phi_deg,sigma_kappa_deg"
    for state, extra in (("fixed", ",fixed,,,,,,"), ("prior", ",prior,0.001,0.001,0.001,0.01,0.01,0.01")):
        name = held if state == "fixed" else prior
        rows = _rows(a, [name], 0.02, 0.5, extra, seed=2)
        project = _with_poses(_copy(reference, state), rows, header)
        assert load_project(project).poses.state == [state]
        b = solve_project(load_project(project)).data
        x, y, z, om, ph, ka = (float(v) for v in rows[0].split(",")[1:7])
        expected = pose_from_opk(*rad_from_deg(np.array([om, ph, ka])), np.array([x, y, z]))
        assert float(np.max(np.abs(_pose(b, name) - expected))) <= (0.0 if state == "fixed" else 1e-9)
        assert float(np.max(np.abs(_pose(b, name) - _pose(a, name)))) > 1e-3
        assert b["statistics"]["sigma0"] == pytest.approx(a["statistics"]["sigma0"], rel=1e-9)
        notes = [n for n in b["starting_values"]["notes"] if n["given"]][0]["how"]
        assert f"no datum defect (the poses [poses] holds or puts under a prior ({name}) fix it)" in b["notes"][0]
        if state == "fixed":
            assert all(p["state"] == "fixed" for p in b["poses"][held]["parameters"].values())
            assert f"held: {held}" in notes
            from theograph.project.run import format_estimates

            row = next(line for line in format_estimates(b).splitlines() if line.strip().startswith(held + " "))
            assert row.count("held") == 2  # the centre's and the angles' sigmas: held, not 0 or '-'
        else:
            fams = {f["family"]: f for f in b["residuals"] if f["family"].startswith("pose priors: ")}
            assert set(fams) == {"pose priors: centres (poses.csv)", "pose priors: rotations (poses.csv)"}
            assert all(f["labels"] == [f"{prior} (poses.csv:2)"] for f in fams.values())
            assert fams["pose priors: rotations (poses.csv)"]["unit"] == "rad"
            from theograph.project.tables import residual_rows

            rows = {(r[0], r[2]): r for r in residual_rows(b) if r[0].startswith("pose priors")}
            rot = rows[("pose priors: rotations (poses.csv)", f"{prior} (poses.csv:2)")]
            raw = fams["pose priors: rotations (poses.csv)"]["raw"][0]
            assert rot[3] == "arcsec" and rot[4:7] == pytest.approx([float(arcsec_from_rad(x)) for x in raw], rel=1e-12)
            assert rows[("pose priors: centres (poses.csv)", f"{prior} (poses.csv:2)")][3] == "m"
            assert f"centres and rotations under a prior: {prior}" in notes
    project = _with_poses(_copy(reference, "at"), _rows(a, [prior], extra=extra), header)
    assert max(_largest_difference(a, solve_project(load_project(project)).data)) < 1e-9
    # a prior on the projection centres only (a camera's GNSS positions): three of them fix the network's
    # translation and rotation, so the centres are fitted in least squares and the rotations left free
    rows = _rows(a, ["I01", "I08", "I15"], 0.01, extra=",,0.002,0.002,0.002,,,")
    d = solve_project(load_project(_with_poses(_copy(reference, "centres"), rows, header))).data
    families = [f for f in d["residuals"] if f["family"].startswith("pose priors")]
    assert [f["family"] for f in families] == ["pose priors: centres (poses.csv)"]
    assert families[0]["labels"] == ["I01 (poses.csv:2)", "I08 (poses.csv:3)", "I15 (poses.csv:4)"]
    assert all(p["state"] != "fixed" for p in d["poses"]["I08"]["parameters"].values())
    miss = np.array(families[0]["raw"])  # estimated minus given centre (3, 3), m
    assert 1e-4 < float(np.max(np.abs(miss))) < 0.03  # 1 cm scatter no rigid motion removes, least squares


def test_a_pose_that_does_not_fit_its_image_is_a_warning(reference):
    """A pose turned by a half turn about its own viewing direction (kappa + 180 deg: the image upside down)
    among correct ones: the build warns, naming the image and its line, before anything is solved."""
    from theograph.project import build_problem

    _, _, a = reference
    rows = _rows(a, ["I01", "I05", "I09"])
    cells = rows[1].split(",")
    cells[6] = repr(float(cells[6]) + 180.0)
    rows[1] = ",".join(cells)
    built = build_problem(load_project(_with_poses(_copy(reference, "upside-down"), rows)))
    assert len(built.start_warnings) == 1 and built.warnings == []
    assert built.start_warnings[0].startswith("pose I05 (poses.csv line 3): its rays miss the points placed from the "
                                        "images by ")
    assert "deg (median); check the angle convention" in built.start_warnings[0]
    assert "I01" not in built.start_warnings[0]
    correct = build_problem(load_project(_with_poses(_copy(reference, "upright"), _rows(a, ["I01", "I05", "I09"]))))
    assert correct.start_warnings == []


def test_a_start_off_its_image_that_converges_is_no_doubt_for_strict(reference, capsys):
    """One pose given 20 cm and 15 deg off: the build warns about the start, and the solve reaches the minimum of
    the start from the images; ``--strict`` accepts that solution (exit 0) and the warning is printed once, as
    one about the start."""
    _, _, a = reference
    rows = _rows(a, ["I01", "I03", "I09"])
    om, ph, ka, p = opk_from_pose(_pose(a, "I03"))
    a_deg = deg_from_rad(np.array([om, ph, ka])) + [15.0, -15.0, 15.0]
    rows[1] = ",".join(["I03", *(repr(float(v)) for v in (*(p + [0.2, -0.1, 0.1]), *a_deg))])
    project = _with_poses(_copy(reference, "off"), rows)
    out = project.parent / "out"
    assert main(["calibrate", str(project), "--out", str(out), "--strict", "-q"]) == 0
    err = capsys.readouterr().err
    assert err.count("theograph: warning:") == 1 and "Traceback" not in err
    assert "warning: about the start: pose I03 (poses.csv line 3): its rays miss the points placed from" in err
    import json

    data = json.loads((out / "calibration.json").read_text())
    assert max(_largest_difference(a, data)) < 1e-9
    assert main(["calibrate", str(project), "--out", str(out), "--strict", "--json", "-q"]) == 0
    assert json.loads(capsys.readouterr().out)["doubts"] == []
    # the recording of a result of free images only counts them
    assert main(["view", str(out / "calibration.json"), "--rrd", str(out / "c.rrd")]) == 0
    text = capsys.readouterr().out
    assert "20 free image(s)," in text and "theodolite-camera" not in text


def test_poses_facing_away_are_exit_2_with_the_misfit(reference, capsys):
    """Every given pose turned about world x by a half turn (omega + 180 deg): points behind the cameras at
    the start; the error (exit code 2) says which poses of the file do not fit."""
    _, _, a = reference
    rows = []
    for row in _rows(a, ["I01", "I05", "I09"]):
        cells = row.split(",")
        cells[4] = repr(float(cells[4]) + 180.0)
        rows.append(",".join(cells))
    project = _with_poses(_copy(reference, "away"), rows)
    assert main(["calibrate", str(project), "--out", str(project.parent / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "behind the camera" in err and "3 poses of poses.csv start off their images: their rays miss" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_the_worst_given_pose_is_named_first_in_free_image_words(reference, capsys):
    """I01 (first in the files) given 85 deg off in phi, some of its points behind it, and I05 turned by a half
    turn, all of its points behind it: the error names I05 first (the image with the most points behind,
    and the largest misfit among the given poses), in words of images and poses, not of stations."""
    _, _, a = reference
    rows = _rows(a, ["I01", "I05", "I09"])
    for k, field, add in ((0, 5, 85.0), (1, 4, 180.0)):
        cells = rows[k].split(",")
        cells[field] = repr(float(cells[field]) + add)
        rows[k] = ",".join(cells)
    project = _with_poses(_copy(reference, "worst"), rows)
    assert main(["calibrate", str(project), "--out", str(project.parent / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "behind the camera (depth <= 0), most in image I05 (" in err and "; also in I01 (" in err
    assert err.index("I05") < err.index("I01")
    assert "the current pose of image I05 faces away" in err and "station" not in err
    assert err.index("I05 (line 3) by ") < err.index("I01 (line 2) by ")


@pytest.mark.parametrize("header, row, table, field, line, words", [
    (HEADER, "I01,1.0,2.0,3.0,10.0,nan,5.0", "", "phi_deg", 3, "finite"),
    (HEADER, "I01,1.0,2.0,3.0,10.0,inf,5.0", "", "phi_deg", 3, "finite"),
    (HEADER, "I99,1.0,2.0,3.0,10.0,20.0,5.0", "", "image", 3, "no free-image observation has the image 'I99'"),
    (HEADER, "I02,1.0,2.0,3.0,10.0,20.0,5.0\nI02,1.0,2.0,3.0,10.0,20.0,5.0", "", "image", 4, "appears twice"),
    (HEADER + ",state", "I01,1.0,2.0,3.0,10.0,20.0,5.0,held", "", "state", 3, "expected a state"),
    (HEADER + ",state", "I01,1.0,2.0,3.0,10.0,20.0,5.0,prior", "", "state", 3, "a prior needs sigmas"),
    (HEADER + ",sigma_x_mm,sigma_y_mm", "I01,1.0,2.0,3.0,10.0,20.0,5.0,1,1", "", "sigma_x_mm", 3,
     "sigma_z is missing"),
    (HEADER + ",sigma_omega_deg,sigma_phi_deg,sigma_kappa_deg", "I01,1.0,2.0,3.0,10.0,20.0,5.0,0.1,,0.1", "",
     "sigma_phi_deg", 3, "sigma_phi_deg is empty"),
    (HEADER + ",sigma_omega_deg,sigma_phi_deg,sigma_kappa_deg", "I01,1.0,2.0,3.0,10.0,90,5.0,0.1,0.1,0.1", "",
     "phi_deg", 3, "phi = 90 is at the gimbal lock of omega, phi, kappa"),
    (HEADER + ",state,sigma_x_mm,sigma_y_mm,sigma_z_mm", "I01,1.0,2.0,3.0,10.0,20.0,5.0,fixed,1,1,1", "",
     "sigma_x_mm", 3, "make a prior"),
    (HEADER + ",sigma_omega_deg,sigma_phi_deg,sigma_kappa_deg", "I01,1.0,2.0,3.0,10.0,20.0,5.0,0,0,0", "",
     "sigma_omega_deg", 3, "angle sigma"),
    ("image,x_m,y_m,z_m,omega_deg,phi_deg", "I01,1.0,2.0,3.0,10.0,20.0", "", "kappa", 1, "missing column"),
    (HEADER, "I01,1.0,2.0,3.0,10.0,20.0,5.0", 'state = "prior"\n', "poses.state", None, "expected one of"),
])
def test_bad_poses_are_errors_naming_file_line_and_field(reference, capsys, header, row, table, field, line,
                                                         words):
    project = _copy(reference, "bad")
    n = len(header.split(","))
    first = ",".join((["I03", "0.1", "0.2", "0.3", "180.0", "0.0", "0.0"] + [""] * n)[:n])
    (project.parent / "poses.csv").write_text(f"{header}\n{first}\n{row}\n")
    project.write_text(project.read_text().replace("[datum]", f'[poses]\nfile = "poses.csv"\n{table}\n[datum]'))
    with pytest.raises(FileFormatError, match=words) as info:
        load_project(project)
    assert info.value.field == field
    if line is not None:
        assert Path(info.value.path).name == "poses.csv" and info.value.line == line
    assert main(["calibrate", str(project), "--check", "-q"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_the_kinds_description_names_the_poses_table(capsys):
    """``theograph kinds free-image`` points to ``[poses]``, where given poses go."""
    assert main(["kinds", "free-image"]) == 0
    assert "given in [poses]" in capsys.readouterr().out


def test_a_results_poses_and_points_fed_back_reproduce_its_coordinates(reference, tmp_path):
    """A free network's coordinates follow the points' start (the inner constraints are about it): the
    result's own poses.csv (its sigma columns dropped: starting values) with its points.csv as ``[points]``,
    both read as they are, give back its coordinates; the poses alone give the same shape, moved."""
    from theograph.project.tables import write_tables

    project = _copy(reference, "images_only", points=False)
    a = solve_project(load_project(project)).data
    write_tables(a, tmp_path, which=("points", "poses"))
    poses = [ln for ln in (tmp_path / "poses.csv").read_text().splitlines() if not ln.startswith("#")]
    n = poses[0].split(",").index("sigma_x_mm")
    rows = [",".join(r.split(",")[:n]) for r in poses]
    _with_poses(project, rows[1:], header=rows[0])
    b = solve_project(load_project(project)).data  # the poses alone
    assert b["statistics"]["sigma0"] == pytest.approx(a["statistics"]["sigma0"], rel=1e-9)
    shutil.copy(tmp_path / "points.csv", project.parent / "result_points.csv")
    text = project.read_text()
    project.write_text(text.replace("[poses]", '[points]\nfile = "result_points.csv"\n\n[poses]'))
    c = solve_project(load_project(project)).data
    assert max(_largest_difference(a, c)) < 1e-8
    assert max(_largest_difference(a, b)) > 1e-6  # what the points' start fixes
