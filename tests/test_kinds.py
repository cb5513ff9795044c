"""The registry of observation kinds: every kind in one project and one graph, read, written and checked.

The joint example (theograph/data/joint) holds images, sightings, slope distances, direction sets, zenith
angles, a GNSS baseline and a parameter prior; this test adds the remaining kinds to a copy of it (pole
observations made from some of its rows, the laboratory's collimator rows, azimuths, an angle, horizontal
distances, height differences, coordinates and a point prior computed from the truth), solves everything in
one graph and checks each family's Jacobians, each kind's write-read round trip and the estimates against
the truth.
"""

from __future__ import annotations

import csv
import importlib
import json
import math
import pkgutil
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from theograph.factors.check import check_family

import theograph.kinds as kinds
from theograph.errors import FileFormatError, InputError
from theograph.project import build_problem, load_project
from theograph.project.truth import truth_errors
from theograph.solver import SolverSettings, solve

JOINT = Path(__file__).resolve().parents[1] / "theograph" / "data" / "joint"


def _rows(path: Path) -> tuple[list[str], list[str], list[list[str]]]:
    lines = path.read_text(encoding="utf-8").splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if ln and not ln.startswith("#")]
    rows = list(csv.reader(body))
    return comments, rows[0], rows[1:]


def _write(path: Path, header, rows) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def _positions(truth) -> dict[str, np.ndarray]:
    out = {n: np.array(p["xyz_m"]) for n, p in truth["points"].items()}
    for n, s in truth["stations"].items():
        out[n] = np.array([s["parameters"][c] for c in "xyz"])
    return out


@pytest.fixture(scope="module")
def all_kinds(tmp_path_factory) -> Path:
    """A copy of the joint project with every other kind added (see the module docstring)."""
    d = tmp_path_factory.mktemp("all_kinds")
    for f in JOINT.iterdir():
        if f.is_file():
            shutil.copy(f, d)
    shutil.copytree(JOINT / "lab", d / "lab")
    truth = json.loads((JOINT / "truth.json").read_text())
    pos = _positions(truth)
    deg = 180 / math.pi
    # pole: station S2's images and telescope readings of CP4, moved out of images.csv and sightings.csv
    _, ih, irows = _rows(d / "images.csv")
    _, sh, srows = _rows(d / "sightings.csv")
    take = lambda r, h: r[h.index("station")] == "S2" and r[h.index("point")] == "CP4"  # noqa: E731
    pole = [[r[ih.index(c)] for c in ("station", "camera", "point", "a_deg", "e_deg", "u_px", "v_px")]
            + [r[ih.index("sigma_u_px")], "", "", r[ih.index("face")]] for r in irows if take(r, ih)]
    pole += [[r[sh.index("station")], "", r[sh.index("point")], r[sh.index("hz_deg")],
              repr(90.0 - float(r[sh.index("zenith_deg")])), "", "", "", r[sh.index("sigma_hz_arcsec")],
              r[sh.index("sigma_v_arcsec")], r[sh.index("face")]] for r in srows if take(r, sh)]
    assert len(pole) == 20
    _write(d / "images.csv", ih, [r for r in irows if not take(r, ih)])
    _write(d / "sightings.csv", sh, [r for r in srows if not take(r, sh)])
    _write(d / "pole.csv", ["station", "camera", "pole", "a_deg", "e_deg", "u_px", "v_px", "sigma_px",
                            "sigma_a_arcsec", "sigma_e_arcsec", "face"], pole)
    # collimator rows of the lab, on the lab's turntable as another station carrying C1
    shutil.copy(JOINT / "lab" / "collimator.csv", d / "collimator.csv")
    # error-free geodetic observations computed from the truth
    def az(a, b):
        v = pos[b] - pos[a]
        return math.atan2(v[0], v[1]) % (2 * math.pi)

    _write(d / "azimuths.csv", ["from", "to", "azimuth_deg", "sigma_arcsec"],
           [["S1", "CP3", az("S1", "CP3") * deg, 2.0], ["S2", "T4", az("S2", "T4") * deg, 2.0]])
    ang = (az("S2", "T6") - az("S2", "CP5")) % (2 * math.pi)
    _write(d / "angles.csv", ["at", "bs", "fs", "angle_deg", "sigma_arcsec"], [["S2", "CP5", "T6", ang * deg, 1.5]])
    hd = lambda a, b: float(np.hypot(*(pos[b] - pos[a])[:2]))  # noqa: E731
    _write(d / "hdist.csv", ["from", "to", "dist_m", "sigma_m"], [["T1", "T2", hd("T1", "T2"), 0.002],
                                                                  ["CP1", "T1", hd("CP1", "T1"), 0.002]])
    _write(d / "levelling.csv", ["from", "to", "dh_m", "sigma_m"],
           [["T5", "T4", float(pos["T4"][2] - pos["T5"][2]), 0.001]])
    _write(d / "coordinates.csv", ["point", "x_m", "y_m", "sigma_m"],
           [["T3", float(pos["T3"][0]), float(pos["T3"][1]), 0.01]])
    _write(d / "scale_bar.csv", ["from", "to", "length_m", "sigma_m"],
           [["T1", "T5", float(np.linalg.norm(pos["T5"] - pos["T1"])), 0.0005]])
    _write(d / "point_prior.csv", ["point", "x_m", "y_m", "z_m", "sigma_x_m", "sigma_y_m", "sigma_z_m"],
           [["T6", *map(float, pos["T6"]), 0.05, 0.05, 0.05]])
    # three drone images of the network by a free camera K1 (nadir, slightly tilted), poses not given
    from theograph.model import camera_parameters
    from theograph.model.free_camera import pose_vector, project_free
    from theograph.simulate.close_range import look_at

    k1 = camera_parameters({"focal_px": 2000.0, "cx_px": 1999.5, "cy_px": 1499.5})
    free_rows = []
    names = [n for n in truth["points"]]
    for i, c in enumerate([(20.0, 0.0, 150.0), (45.0, 10.0, 150.0), (30.0, 25.0, 140.0)]):
        pose = pose_vector(look_at(np.array(c), np.array([30.0 + i, 5.0, 0.0]), 0.3 * i), np.array(c))
        xyz = np.array([pos[n] for n in names])
        uv = project_free(np.repeat(pose[None], len(names), 0), np.repeat(k1.values[None], len(names), 0), xyz,
                          jacobians=False).uv
        free_rows += [[f"D{i + 1}", "K1", n, float(u), float(v), 0.2] for n, (u, v) in zip(names, uv)]
    _write(d / "free_images.csv", ["image", "camera", "point", "u_px", "v_px", "sigma_px"], free_rows)
    # the same drone images show a ChArUco board of 8 m squares lying face up on the ground: coded-image rows
    # of the poses D1-D3, whose corners B0 .. B23 the network's points place
    import cv2

    from theograph.rotations import rot_x
    from theograph.simulate.coded_images import board_sheet, render_sheet
    from theograph.targets.coded import Board

    sheet, m_per_px = board_sheet(Board((7, 5), 8.0, 6.0), px_per_square=100)
    K1 = {"focal_px": 2000.0, "cx_px": 1999.5, "cy_px": 1499.5}
    (d / "drone").mkdir()
    for i, c in enumerate([(20.0, 0.0, 150.0), (45.0, 10.0, 150.0), (30.0, 25.0, 140.0)]):
        pose = pose_vector(look_at(np.array(c), np.array([30.0 + i, 5.0, 0.0]), 0.3 * i), np.array(c))
        img = render_sheet(sheet, m_per_px, pose, K1, (4000, 3000), R_world_sheet=rot_x(np.pi),
                           p_world_sheet=np.array([2.0, 25.0, 0.0]), supersample=1, blur_sigma_px=0.7)
        cv2.imwrite(str(d / "drone" / f"D{i + 1}.png"), np.clip(np.round(img), 0, 255).astype(np.uint8))
    _write(d / "coded_images.csv", ["image", "camera", "file", "sigma_px"],
           [[f"D{i}", "K1", f"drone/D{i}.png", 0.2] for i in (1, 2, 3)])
    text = (d / "project.toml").read_text()
    text = text.replace('[stations.S1]', '[cameras.K1]\ndistortion = "pinhole"\nwidth_px = 4000\nheight_px = 3000\n'
                        'focal_px = 2000.0\ncx_px = 1999.5\ncy_px = 1499.5\nfree = []\n\n[stations.S1]')
    text = text.replace('[stations.S2]', '[stations.LAB]\ncamera = "C1"\nfree = ["orientation", "index_error", '
                        '"tilt_x", "mount_yaw", "mount_roll"]\nfixed = ["x", "y", "z", "mount_pitch"]\n\n'
                        '[stations.S2]')
    # the lab's result would count the collimator rows twice: keep the prior on k1 only
    text = text.replace('parameters = ["focal_px", "cx_px", "cy_px", "k1"]', 'parameters = ["k1"]')
    for kind, file, extra in (("pole", "pole.csv", ""), ("collimator", "collimator.csv", ""),
                              ("azimuth", "azimuths.csv", ""), ("angle", "angles.csv", ""),
                              ("horizontal-distance", "hdist.csv", ""), ("height-difference", "levelling.csv", ""),
                              ("coordinates", "coordinates.csv", ""), ("point-prior", "point_prior.csv", ""),
                              ("scale-bar", "scale_bar.csv", ""), ("free-image", "free_images.csv", ""),
                              ("coded-image", "coded_images.csv", 'prefix = "B"\nboard = {squares = [7, 5], '
                               'square_m = 8.0, marker_m = 6.0}\n')):
        text += f'\n[[observations]]\ntype = "{kind}"\nfile = "{file}"\n{extra}'
    (d / "project.toml").write_text(text)
    (d / "truth.json").write_text(json.dumps(truth))
    return d / "project.toml"


@pytest.fixture(scope="module")
def solved(all_kinds):
    project = load_project(all_kinds)
    built = build_problem(project)
    return project, built, solve(built.problem, SolverSettings(max_iterations=50))


def test_every_module_of_the_package_is_registered():
    found = {m.name for m in pkgutil.iter_modules(kinds.__path__) if not m.name.startswith("_") and m.name != "base"}
    assert found == set(kinds.MODULES)
    for m in kinds.MODULES:
        k = importlib.import_module(f"theograph.kinds.{m}").KIND
        assert kinds.get(k.name) is k and all(kinds.get(a) is k for a in k.aliases)
        assert k.residuals is not None and k.title and k.constrains
    with pytest.raises(InputError, match="did you mean 'sighting'"):
        kinds.get("sightings")


def test_every_kind_in_one_graph(solved):
    project, built, result = solved
    made = {f.kind for f in built.problem.families if f.kind}
    assert made == set(kinds.KINDS), set(kinds.KINDS) - made
    assert result.converged
    truth = json.loads((Path(project.path).parent / "truth.json").read_text())
    from theograph.project.run import result_dict

    errors = truth_errors(result_dict(project, built, result), truth)
    assert len(errors) > 60
    assert max(e.ratio for e in errors) < 4.0, errors[:3]


def test_the_report_and_the_recording_show_every_kind(all_kinds, tmp_path, capsys):
    from theograph.viz import read_recording

    from theograph.cli import main

    out = tmp_path / "out"
    assert main(["calibrate", str(all_kinds), "--out", str(out), "-q"]) == 0
    printed = capsys.readouterr().out
    result = out / "calibration.json"
    assert f"next: theograph report {result}" in printed and f"theograph view {result}" in printed
    assert main(["report", str(result), "--out", str(out), "-q"]) == 0
    assert main(["view", str(result), "--rrd", str(out / "all.rrd"), "-q"]) == 0
    html = (out / "calibration.html").read_text()
    text = read_recording(out / "all.rrd").values("/summary", "TextDocument:text")[-1]
    for kind in kinds.KINDS:
        assert f">{kind}<" in html and f"| {kind} |" in text, kind


def test_observations_between_two_points_take_the_statistics_off_the_point_elimination(solved):
    """Scale bars, levelling and angles between points couple two points: no arrow-shaped normal matrix."""
    from theograph.leverage import hat_blocks_by_points
    from theograph.statistics import observation_statistics

    _, built, result = solved
    evaluated = result.problem.evaluate(jacobians=True, robust=False)
    assert hat_blocks_by_points(result, evaluated) is None
    st = observation_statistics(result)
    assert np.all((st.redundancy > -1e-9) & (st.redundancy < 1 + 1e-9))


def test_every_family_of_the_joint_graph_passes_the_jacobian_check(solved):
    _, built, _ = solved
    problem = built.problem.copy(built.problem.families)  # the solved problem, at the solution
    for fam in problem.families:
        if fam.kind:
            check_family(fam, problem, seed=3, scale=0.5).assert_ok()


def test_every_kind_writes_what_it_reads(solved, tmp_path):
    project, _, _ = solved
    seen = set()
    for o in project.observations:
        kind = kinds.kind_of(o)
        if not kind.reads_csv:
            continue
        seen.add(kind.name)
        path = kind.write(o, tmp_path / f"{o.name}.csv")
        again = kinds.read_file(kind.name, path, name=o.name, **_options(o))
        for field, value in vars(o).items():
            if field in ("path", "lines", "header", "entry", "camera"):  # where it was read from, not what
                continue
            other = getattr(again, field)
            if isinstance(value, np.ndarray):
                np.testing.assert_allclose(other, value, rtol=1e-12, atol=1e-12, err_msg=f"{kind.name}.{field}")
            else:
                assert other == value, (kind.name, field)
    assert seen == {k.name for k in kinds.KINDS.values() if k.reads_csv}


def _options(o) -> dict:
    """Entry options a file does not carry itself."""
    if o.kind == "sighting":
        return {"centring_sigma": o.centring_sigma_m}
    if o.kind == "collimator":
        return {}
    if o.kind == "coded-image":
        return {"dictionary": o.dictionary, "prefix": o.prefix, "board": o.board}
    return {}


def test_kinds_command_lists_every_kind_and_column(capsys):
    from theograph.cli import main
    from theograph.kinds.base import spelled

    assert main(["kinds"]) == 0
    out = capsys.readouterr().out
    for k in kinds.KINDS.values():
        assert f"\n{k.name}" in "\n" + out
        for c in k.columns:
            assert spelled(c) in out
    assert main(["kinds", "--json", "gnss-vector"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [k["name"] for k in data["kinds"]] == ["gnss-vector"]
    assert main(["kinds", "gnss-vectors"]) == 2


def test_kinds_explains_its_notation_first_and_gives_angular_residuals_in_arcsec(capsys):
    from theograph.cli import main

    assert main(["kinds"]) == 0
    out = capsys.readouterr().out
    first_use = min(out.index("<angle>"), out.index("<length>"))
    assert out.index("<angle> is one of") == first_use  # read before the first column that uses it
    assert "<length> one of" in out[:out.index("\n\n")]
    sighting = next(b for b in out.split("\n\n") if b.startswith("sighting"))
    assert "hz, v in arcsec" in sighting
    angular = [k for k in kinds.KINDS.values() if k.residuals is not None and "rad" in k.residuals.unit.split(" | ")]
    assert {k.name for k in angular} >= {"sighting", "direction", "angle", "azimuth", "zenith-angle", "pole"}
    lines = [line for line in out.splitlines() if line.startswith("  residuals:")]
    assert lines and not any(re.search(r"\brad\b", line) for line in lines)
    assert main(["kinds", "--json", "sighting"]) == 0
    entry = json.loads(capsys.readouterr().out)["kinds"][0]["residuals"]
    assert entry["unit"] == "rad" and entry["shown_unit"] == "arcsec"


@pytest.mark.parametrize("kind, header, row, field, words", [
    ("direction", "from,to,direction_deg", "S1,CP1,10.0", "sigma_arcsec", "no standard deviation"),
    ("angle", "at,bs,fs,angle_deg,sigma_arcsec", "S1,CP1,S1,10.0,1", "fs", "three different places"),
    ("gnss-vector", "from,to,dx_m,dy_m,dz_m,sigma_x_m", "S1,S2,1,2,3,0.01", "sigma_y_m", "come together"),
    ("coordinates", "point,x_m,sigma_z_m", "T1,1.0,0.01", "sigma_z_m", "without a column"),
    ("pole", "station,pole,a_deg,e_deg,u_px", "S1,CP1,1,2,3", "v_px", "come together"),
    ("slope-distance", "from,to,dist_m,sigma_m", "S1,S1,10,0.01", "to", "the same place"),
])
def test_kind_files_with_mistakes_name_line_and_column(tmp_path, kind, header, row, field, words):
    path = tmp_path / "bad.csv"
    path.write_text(f"{header}\n{row}\n")
    with pytest.raises(FileFormatError) as err:
        kinds.read_file(kind, path)
    e = err.value
    assert Path(e.path).name == "bad.csv" and e.field == field and words in str(e), str(e)


def test_the_readme_counts_and_names_every_kind():
    """README's sentence on ``theograph kinds`` gives the registry's number of kinds and names each of them."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = readme.index("`theograph kinds` lists the ")
    sentence = readme[start:readme.index("All of them go into one graph", start)]
    canonical = list(dict.fromkeys(kinds.get(n).name for n in kinds.names()))
    assert int(re.match(r"`theograph kinds` lists the (\d+) kinds", sentence).group(1)) == len(canonical)
    assert set(re.findall(r"`([a-z-]+)`", sentence)) == set(canonical)


def test_the_kinds_header_says_in_which_units_residuals_are(capsys):
    from theograph.cli import main

    assert main(["kinds", "angle"]) == 0
    out = capsys.readouterr().out
    assert "Each kind's residuals are in the unit named below (arcsec for angles)" in out
    assert "one value in arcsec" in out


def test_the_stations_lines_of_sight_are_made_once_for_both_starts(all_kinds, tmp_path, monkeypatch):
    """With free images and a point that only the stations see (T2's free-image rows removed), the free images'
    start and the points' starts share the stations' rays: each observation's rays are made once, and T2 starts
    at the least-squares intersection of its rays at the stations' starting values."""
    from theograph.project import build

    shutil.copytree(all_kinds.parent, tmp_path / "p")
    _, header, rows = _rows(tmp_path / "p" / "free_images.csv")
    _write(tmp_path / "p" / "free_images.csv", header, [r for r in rows if r[header.index("point")] != "T2"])
    project = load_project(tmp_path / "p" / "project.toml")
    made = []
    real_rays = build.rays
    monkeypatch.setattr(build, "rays", lambda problem, pt: made.append(pt) or real_rays(problem, pt))
    built = build_problem(project)
    pointings = [pt for o in project.observations_for("calibration")
                 if (pt := kinds.kind_of(o).pointings(o)) is not None and len(pt)]
    assert len(made) == len(pointings) > 1
    A, b = np.zeros((3, 3)), np.zeros(3)
    for pt in pointings:
        origin, d = real_rays(built.problem, pt)
        for i in np.flatnonzero(np.asarray(pt.point) == "T2"):
            P = np.eye(3) - np.outer(d[i], d[i])
            A += P
            b += P @ origin[i]
    assert np.linalg.eigvalsh(A)[0] > 1e-3
    np.testing.assert_allclose(built.problem.value("T2"), np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)
