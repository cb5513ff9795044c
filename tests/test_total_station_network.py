"""A total-station network without cameras, from a scenario's [[observations]]: direction sets, zenith angles
and slope distances locate the new points (no [points] needed), and the mistakes a surveyor makes in such a
project are refused with file, line and field."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from theograph.cli import main

SCENARIO = """
schema = "theograph.scenario/1"
name = "traverse"
seed = 5

[noise]
control_sigma_m = 0.002

[start]
position_m = 0.05

[stations.TS1]
x_m = 0.0
y_m = 0.0
z_m = 1.55
free = ["x", "y", "z"]

[stations.TS2]
x_m = 120.0
y_m = 45.0
z_m = 2.10
free = ["x", "y", "z"]

[control]
points = { A = [40.0, 90.0, 3.2], B = [150.0, -30.0, 0.8], C = [-35.0, 60.0, 5.1] }

[tie]
points = { N1 = [60.0, 30.0, 1.0], N2 = [100.0, -10.0, 2.5], N3 = [20.0, -40.0, 0.3] }

[[observations]]
type = "direction"
from = "stations"
to = "all"
sigma_arcsec = 1.0

[[observations]]
type = "zenith-angle"
from = "stations"
to = "all"
sigma_arcsec = 2.0

[[observations]]
type = "slope-distance"
from = "stations"
to = "all"
sigma_m = 0.001

[[observations]]
type = "gnss-vector"
from = ["TS1"]
to = ["TS2"]
sigma_m = 0.005
"""


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("traverse")
    (d / "traverse.toml").write_text(SCENARIO)
    assert main(["simulate", str(d / "traverse.toml"), "--out", str(d / "project"), "-q"]) == 0
    return d / "project"


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst / "project.toml"


def test_new_points_start_from_polar_measurements_and_match_the_truth(simulated, tmp_path, capsys):
    project = simulated / "project.toml"
    assert "[points]" not in project.read_text()
    code = main(["calibrate", str(project), "--out", str(tmp_path / "out"), "--truth",
                 str(simulated / "truth.json"), "--json", "-q"])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["converged"]
    assert summary["truth"]["max_ratio"] < 3.5
    labels = {e["label"] for e in summary["truth"]["errors"]}
    assert {"N1.x", "N2.z", "N3.y", "TS2.x"} <= labels
    # the direction sets' orientations are reported with the stations
    assert main(["calibrate", str(project), "--out", str(tmp_path / "out"), "-q"]) == 0
    text = capsys.readouterr().out
    assert "ori:TS1:directions.orientation" in text and "global test" in text
    assert "ori:TS2:directions" in (tmp_path / "out" / "estimates.csv").read_text()


def test_a_misspelt_station_is_named_with_its_line(simulated, tmp_path, capsys):
    project = _copy(simulated, tmp_path / "p")
    rows = (project.parent / "slope_distances.csv").read_text().splitlines()
    k = next(i for i, r in enumerate(rows) if r.startswith("TS2,"))
    rows[k] = "TS3" + rows[k][3:]
    (project.parent / "slope_distances.csv").write_text("\n".join(rows) + "\n")
    assert main(["calibrate", str(project), "--check"]) == 2
    err = capsys.readouterr().err
    assert f"slope_distances.csv, line {k + 1}, field 'from'" in err and "did you mean the station 'TS" in err


def test_approximate_coordinates_must_name_observed_points(simulated, tmp_path, capsys):
    project = _copy(simulated, tmp_path / "p")
    (project.parent / "approx.csv").write_text("point,x_m,y_m,z_m\nN1,60,30,1\nNI,1,2,3\n")
    project.write_text(project.read_text() + '\n[points]\nfile = "approx.csv"\n')
    assert main(["calibrate", str(project), "--check"]) == 2
    err = capsys.readouterr().err
    assert "approx.csv, line 3, field 'point': no observation names the point 'NI'; did you mean 'N" in err
    (project.parent / "approx.csv").write_text("point,x_m,y_m,z_m\nTS1,0,0,1.5\n")
    assert main(["calibrate", str(project), "--check"]) == 2
    assert "'TS1' is a station, not a point" in capsys.readouterr().err


def test_output_that_is_a_file_and_a_scenario_hidden_by_a_directory(simulated, tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    assert main(["calibrate", str(simulated / "project.toml"), "--out", str(tmp_path / "afile")]) == 2
    assert "--out" in capsys.readouterr().err
    (tmp_path / "joint").mkdir()
    here = os.getcwd()
    try:
        os.chdir(tmp_path)
        assert main(["simulate", "--list"]) == 0
        assert "joint" in capsys.readouterr().out
    finally:
        os.chdir(here)


def test_a_prior_from_a_result_names_its_mistakes(simulated, tmp_path, capsys):
    project = _copy(simulated, tmp_path / "p")
    result = tmp_path / "first"
    assert main(["calibrate", str(project), "--out", str(result), "-q"]) == 0
    capsys.readouterr()
    base = project.read_text()
    for entry, words in (
            ('map = {TS1 = "TS1"}\nparameters = ["x", "zz"]', "estimated no parameter 'zz'; did you mean 'z'?"),
            ('map = {TS9 = "TS1"}', "'TS9' is no station, mount or camera of this project"),
            ('map = {TS1 = "TS1"}\nparameters = ["x"]\n', None)):
        project.write_text(base + f'\n[[observations]]\ntype = "parameter-prior"\nfile = "{result}/calibration.json"\n'
                           + entry + "\n")
        code = main(["calibrate", str(project), "--check"])
        err = capsys.readouterr().err
        if words is None:
            assert code == 0, err
        else:
            assert code == 2 and "project.toml, line" in err and words in err, err
    # a prior on a parameter the project holds fixed
    project.write_text(base.replace('free = ["x", "y", "z"]\nfixed = ["orientation"]',
                                    'free = ["y", "z"]\nfixed = ["orientation", "x"]', 1)
                       + f'\n[[observations]]\ntype = "parameter-prior"\nfile = "{result}/calibration.json"\n'
                       'map = {TS1 = "TS1"}\n')
    assert main(["calibrate", str(project), "--check"]) == 2
    assert "TS1.x, which this project holds fixed" in capsys.readouterr().err
