"""The corpus of absurd numbers: every numeric field of the demo project's files and tables, set to each of
1e308, -1e308, 1e-300, nan, inf and a value just outside its plausible range (theograph.files.ranges),
must end in exit 2 with a message naming the file, line and field (and the allowed range for a finite value
outside it), no traceback, the project folder byte-identical.  Values a field accepts (1e-300 as a
coordinate, -1e308 where the range has no lower bound below it ...) are not cases.  Beside the generated
grid: zenith angles and vertical readings beyond a turn, coincident control points in a control CSV and in
a scenario, a scenario with a negative focal length, and the exit code of ``calibrate --strict`` on a
solution that fails the global test.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import pytest
from badinput import BadInput, check

from theograph.cli import main
from theograph.files.ranges import RANGES, parameter_quantity
from theograph.project.scenario import simulate
from theograph.units import from_internal, to_internal

SCENARIO = Path(__file__).resolve().parents[1] / "theograph" / "data" / "scenarios" / "demo.toml"
EXTREMES = ("1e308", "-1e308", "1e-300", "nan", "inf")

# (table, key, quantity, unit) of the project file: one camera, one station, the frame origin
TOML_FIELDS = [("cameras.C1", k, parameter_quantity(k, u), u) for k, u in
               (("focal_px", "px"), ("cx_px", "px"), ("cy_px", "px"), ("k1", "1"))]
TOML_FIELDS += [("stations.S1", k, parameter_quantity(k.rsplit("_", 1)[0], "m" if k.endswith("_m") else "rad"),
                 k.rsplit("_", 1)[1]) for k in ("x_m", "y_m", "z_m", "orientation_deg", "mount_pitch_arcsec",
                                                "mount_yaw_arcsec", "mount_roll_arcsec")]
TOML_FIELDS += [("frame", "origin[0]", "longitude", "deg"), ("frame", "origin[1]", "latitude", "deg")]

# (file, column, quantity, unit) of the CSV tables
CSV_FIELDS = [("images.csv", c, q, u) for c, q, u in (
    ("a_deg", "reading", "deg"), ("e_deg", "elevation_reading", "deg"), ("u_px", "pixel", "px"),
    ("v_px", "pixel", "px"), ("sigma_u_px", "sigma_px", "px"), ("sigma_v_px", "sigma_px", "px"))]
CSV_FIELDS += [("control.csv", c, q, "m") for c, q in (
    ("x_m", "coordinate"), ("y_m", "coordinate"), ("z_m", "coordinate"), ("sigma_x_m", "sigma_length"),
    ("sigma_z_m", "sigma_length"))]
CSV_FIELDS += [("targets.csv", c, q, u) for c, q, u in (
    ("a_deg", "reading", "deg"), ("e_deg", "elevation_reading", "deg"), ("u_px", "pixel", "px"),
    ("sigma_u_px", "sigma_px", "px"))]

ROW = 4  # the data row corrupted in a CSV table (0-based)


def just_outside(quantity: str, unit: str) -> list[str]:
    """Values in ``unit`` a thousandth beyond each bound of the quantity's range."""
    rng = RANGES[quantity]
    out = []
    for bound, side in ((rng.low, -1), (rng.high, 1)):
        x = bound + side * (abs(bound) * 1e-3 if bound else 1e-3)
        out.append(f"{float(from_internal(x, unit)) if unit in ('deg', 'arcsec', 'm') else x:.9g}")
    return out


def refused(text: str, quantity: str, unit: str) -> bool:
    """Whether the value ``text`` in ``unit`` is one the field must refuse."""
    x = float(text)
    if not math.isfinite(x):
        return True
    x = float(to_internal(x, unit)) if unit in ("deg", "arcsec", "m") else x
    return RANGES[quantity].refuses(x)


def bad_values(quantity: str, unit: str) -> list[tuple[str, bool]]:
    """(value text, whether it is finite and just outside the range) of every value the field refuses."""
    cands = [(v, False) for v in EXTREMES] + [(v, True) for v in just_outside(quantity, unit)]
    return [(v, near) for v, near in cands if refused(v, quantity, unit)]


def set_toml(text: str, table: str, key: str, value: str) -> tuple[str, int]:
    """``text`` with ``key`` of ``[table]`` set to ``value``, and the line changed (1-based)."""
    lines = text.splitlines(keepends=True)
    start = lines.index(f"[{table}]\n")
    m = re.fullmatch(r"(\w+)\[(\d)\]", key)
    name = m.group(1) if m else key
    for i in range(start + 1, len(lines)):
        if lines[i].startswith(f"{name} = "):
            if m:
                items = lines[i].split("=", 1)[1].strip().strip("[]").split(",")
                items[int(m.group(2))] = value
                lines[i] = f"{name} = [{', '.join(s.strip() for s in items)}]\n"
            else:
                lines[i] = f"{name} = {value}\n"
            return "".join(lines), i + 1
    raise KeyError(key)


def set_cell(text: str, column: str, row: int, value: str) -> tuple[str, int]:
    """``text`` (a CSV table) with the cell of ``column`` in data row ``row`` set to ``value``, and its line."""
    lines = text.splitlines(keepends=True)
    data = [i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    header = lines[data[0]].strip().split(",")
    i = data[1 + row]
    cells = lines[i].rstrip("\n").split(",")
    cells[header.index(column)] = value
    lines[i] = ",".join(cells) + "\n"
    return "".join(lines), i + 1


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo") / "project"
    simulate(str(SCENARIO), out)
    return out


def _cases():
    for table, key, quantity, unit in TOML_FIELDS:
        for value, near in bad_values(quantity, unit):
            yield pytest.param("project.toml", (table, key), value, near, id=f"{table}.{key}={value}")
    for name, column, quantity, unit in CSV_FIELDS:
        for value, near in bad_values(quantity, unit):
            yield pytest.param(name, column, value, near, id=f"{name}:{column}={value}")


CASES = list(_cases())


def corrupt(demo: Path, tmp_path: Path, name: str, field, value: str) -> tuple[Path, int]:
    """A copy of the demo project with one field of ``name`` set to ``value``; its project file and the line."""
    proj = tmp_path / "project"
    shutil.copytree(demo, proj)
    path = proj / name
    text = path.read_text()
    text, line = set_toml(text, *field, value) if name.endswith(".toml") else set_cell(text, field, ROW, value)
    path.write_text(text)
    return proj / "project.toml", line


@pytest.mark.parametrize("name, field, value, near", CASES)
def test_absurd_number(demo, tmp_path, capsys, name, field, value, near):
    project, line = corrupt(demo, tmp_path, name, field, value)
    words = (name, f"line {line}", field[1].split("[")[0] if isinstance(field, tuple) else field)
    case = BadInput(f"{name} {field} = {value}", ("calibrate", "--check", project), 2,
                    words + (("plausible range",) if near else ()))
    check(case, capsys, watched=[project.parent])


def test_the_corpus_covers_every_field_and_value():
    """Each field has its cases, and each extreme value is refused by some field (the corpus is what the
    module docstring says)."""
    fields = {(c.values[0], str(c.values[1])) for c in CASES}
    assert len(fields) == len(TOML_FIELDS) + len(CSV_FIELDS)
    assert {c.values[2] for c in CASES} >= set(EXTREMES)
    assert sum(c.values[3] for c in CASES) >= len(TOML_FIELDS) + len(CSV_FIELDS)


# ----------------------------------------------------------------------------- angles beyond a turn
def _with_observations(project: Path, kind: str, file: str, header: str, rows: list[str]) -> None:
    (project.parent / file).write_text(header + "\n" + "\n".join(rows) + "\n")
    with project.open("a") as f:
        f.write(f'\n[[observations]]\ntype = "{kind}"\nfile = "{file}"\n')


@pytest.mark.parametrize("column, value", [("zenith_deg", "500"), ("zenith_gon", "200.5"), ("zenith_deg", "-1")])
def test_zenith_angle_outside_zenith_to_nadir(demo, tmp_path, capsys, column, value):
    project, _ = corrupt(demo, tmp_path, "images.csv", "a_deg", "1")
    _with_observations(project, "zenith-angle", "zenith.csv", f"from,to,{column},sigma_arcsec",
                       ["S1,CP1,80.0,2", f"S1,CP2,{value},2"])
    check(BadInput(f"zenith {value}", ("calibrate", "--check", project), 2,
                   ("zenith.csv", "line 3", column, "plausible range", "[0 .. 180] deg" if column == "zenith_deg"
                    else "[0 .. 200] gon")), capsys, watched=[project.parent])


def test_vertical_reading_beyond_a_turn(demo, tmp_path, capsys):
    project, _ = corrupt(demo, tmp_path, "images.csv", "a_deg", "1")
    _with_observations(project, "sighting", "sightings.csv", "station,point,hz_deg,v_deg,sigma_hz_arcsec,sigma_v_arcsec",
                       ["S1,CP1,10.0,80.0,2,2", "S1,CP2,12.0,500,2,2"])
    check(BadInput("sighting v = 500", ("calibrate", "--check", project), 2,
                   ("sightings.csv", "line 3", "v_deg", "[-360 .. 360] deg")), capsys, watched=[project.parent])


# ----------------------------------------------------------------------------- coincident control points
def test_control_points_at_one_place(demo, tmp_path, capsys):
    project = tmp_path / "project"
    shutil.copytree(demo, project)
    control = project / "control.csv"
    lines = control.read_text().splitlines()
    cp2 = lines[3].split(",")
    lines[3] = ",".join([cp2[0]] + lines[2].split(",")[1:])  # CP2 at CP1's coordinates
    control.write_text("\n".join(lines) + "\n")
    check(BadInput("CP2 at CP1", ("calibrate", "--check", project / "project.toml"), 2,
                   ("control.csv", "line 4", "x_m", "'CP1' (line 3)", "'CP2'")), capsys, watched=[project])


def _scenario(tmp_path: Path, old: str, new: str) -> Path:
    text = SCENARIO.read_text()
    assert old in text
    path = tmp_path / "scenario.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_scenario_with_coincident_control_points(tmp_path, capsys):
    sc = _scenario(tmp_path, "CP2 = [-8.592, 8.405, 6.483]", "CP2 = [-9.426, -7.041, 9.282]")
    out = tmp_path / "out"
    line = 1 + next(i for i, ln in enumerate(sc.read_text().splitlines()) if ln.startswith("points = { CP1"))
    check(BadInput("scenario CP2 at CP1", ("simulate", sc, "--out", out), 2,
                   ("scenario.toml", f"line {line}", "control.points.CP2", "'CP1'", "'CP2'")), capsys,
          watched=[tmp_path])
    assert not out.exists()


@pytest.mark.parametrize("old, new, field", [
    ("focal_px = 2800.0", "focal_px = -2800.0", "focal_px"),
    ("focal_px = 2800.0", "focal_px = 1e308", "focal_px"),
    ("sigma_px = 0.3 ", "sigma_px = 1e-300 ", "sigma_px"),
])
def test_scenario_truth_outside_the_ranges(tmp_path, capsys, old, new, field):
    sc = _scenario(tmp_path, old, new)
    line = 1 + sc.read_text().splitlines().index(next(ln for ln in sc.read_text().splitlines() if ln.startswith(new)))
    out = tmp_path / "out"
    check(BadInput(f"scenario {new}", ("simulate", sc, "--out", out), 2,
                   ("scenario.toml", f"line {line}", field, "plausible range")), capsys, watched=[tmp_path])
    assert not out.exists()


# ----------------------------------------------------------------------------- numbers the API lets through
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy's overflow on the way to the breakdown
@pytest.mark.parametrize("sigma_px", [1e-300, 1e308])
def test_numeric_breakdown_is_the_projects_error(demo, sigma_px):
    """Sigmas set in code (past the file checks) that make the normal equations singular or non-finite end
    in a ConvergenceError with words, not numpy's LinAlgError."""
    from theograph.errors import ConvergenceError
    from theograph.project import load_project
    from theograph.project.run import solve_project

    project = load_project(demo / "project.toml")
    project.observations[0].sigma_px[:] = sigma_px
    with pytest.raises(ConvergenceError, match="broke down numerically .*extreme magnitude"):
        solve_project(project, "calibration")


# ----------------------------------------------------------------------------- --strict
def test_strict_exits_3_when_the_global_test_rejects(demo, tmp_path, capsys):
    """Pixel sigmas ten times too small give sigma0 near 10: calibrate says so last and exits 0; with
    --strict it exits 3 (the result is written either way)."""
    project = tmp_path / "project"
    shutil.copytree(demo, project)
    images = project / "images.csv"
    images.write_text(images.read_text().replace(",0.3,0.3,", ",0.03,0.03,"))
    codes, errs = [], []
    for strict in ((), ("--strict",)):
        argv = ["calibrate", "-q", str(project / "project.toml"), "--out", str(tmp_path / "out"),
                "--statistics", "never", *strict]
        capsys.readouterr()
        codes.append(main(argv))
        errs.append(capsys.readouterr().err)
    assert codes == [0, 3], errs
    s0 = float(re.search(r"theograph: warning: sigma0 = ([0-9.]+) is far from 1 \(the global test rejects", errs[0]).group(1))
    assert 9.0 < s0 < 11.0
    assert "theograph: error: --strict" in errs[1] and "Traceback" not in errs[1]
    assert (tmp_path / "out" / "calibration.json").exists()
    # the summary of --json says what the exit code says
    capsys.readouterr()
    code = main(["calibrate", "-q", str(project / "project.toml"), "--out", str(tmp_path / "out"), "--strict",
                 "--json"])
    import json

    summary = json.loads(capsys.readouterr().out)
    assert code == 3 and summary["ok"] is False and summary["exit_code"] == 3 and summary["doubts"]
    assert "sigmas look about" in summary["doubts"][0]


def test_a_good_solution_has_no_doubts(demo, tmp_path, capsys):
    capsys.readouterr()
    assert main(["calibrate", "-q", str(demo / "project.toml"), "--out", str(tmp_path / "out"),
                 "--statistics", "never", "--strict"]) == 0
    assert "warning" not in capsys.readouterr().err


@pytest.mark.parametrize("key, value, words", [
    ("focal_px", "20.0", ("focal_px = 20 on a 1280 x 1024 px image", "[0.05 .. 10000]")),
    ("width_px", "2000000", ("2e+06 px is outside the plausible range of an image side",)),
])
def test_focal_length_against_the_image_size(demo, tmp_path, capsys, key, value, words):
    """A focal length within 1 .. 1e7 px but far from the image size (mm written as px) is refused."""
    project, line = corrupt(demo, tmp_path, "project.toml", ("cameras.C1", key), value)
    check(BadInput(f"{key} = {value}", ("calibrate", "--check", project), 2,
                   ("project.toml", f"line {line}", f"cameras.C1.{key}") + words), capsys, watched=[project.parent])
