"""What the command line prints reads in the units and words people use: angles wrapped and in degrees when
large, sigmas with units, observability in arcseconds, counts that match the tables, errors that say what
was expected, and the README and --help agreeing."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from scripts import EXAMPLES, load_script

from theograph.cli import build_parser, main
from theograph.project.run import format_estimates, format_points
from theograph.results import determined_sentence
from theograph.units import angle_text

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("rad, azimuth, text", [
    (math.pi, False, "-180.000000 deg"),                  # a head turned half round
    (-3.03, False, "-173.606212 deg"),                    # not -624977"
    (2 * math.pi - 0.1, False, "-5.729578 deg"),          # wrapped, not 354 deg
    (-0.5, True, "331.352110 deg"),                       # an azimuth in [0, 360)
    (1e-5, False, '2.06"'),                               # small angles in arcseconds
    (2 * math.pi + 1e-5, False, '2.06"'),
    (math.radians(0.99), False, '3564.00"'),
])
def test_angles_are_wrapped_and_in_degrees_when_large(rad, azimuth, text):
    assert angle_text(rad, azimuth=azimuth) == text


@pytest.mark.parametrize("rad, unit, signed, text", [
    (math.radians(101.4 / 3600), "rad", False, '101"'), (math.radians(8.284 / 3600), "rad", True, '+8.28"'),
    (math.radians(-0.9841 / 3600), "rad", True, '-0.984"'), (0.00554, "m", False, "5.54 mm"),
    (0.418, "px", True, "+0.418 px"), (0.00341, "1", False, "0.00341")])
def test_sigmas_and_errors_have_one_format(rad, unit, signed, text):
    from theograph.units import quantity_text

    assert quantity_text(rad, unit, signed=signed) == text


def test_the_calibrate_table_uses_the_one_angle_format():
    data = {"mounts": {"S1/C1": {"station": "S1", "camera": "C1", "parameters": {
        "mount_yaw": {"value": -3.03, "sigma": 1e-5, "unit": "rad", "state": "free"},
        "mount_pitch": {"value": 2e-4, "sigma": 1e-5, "unit": "rad", "state": "free"}}}},
        "stations": {"S1": {"cameras": ["C1"], "parameters": {
            "orientation": {"value": -0.5, "sigma": 1e-5, "unit": "rad", "state": "free"},
            "x": {"value": 1.0, "sigma": 0.002, "unit": "m", "state": "free"}}}}}
    text = format_estimates(data)
    assert re.search(r"mount_yaw\s+-173.606212 deg\s+2.06\"", text)
    assert re.search(r"mount_pitch\s+41.25\"\s+2.06\"", text)
    assert re.search(r"orientation\s+331.352110 deg\s+2.06\"", text)
    assert re.search(r"x\s+1.0000 m\s+2.00 mm", text)


def test_point_sigmas_and_errors_have_two_significant_digits():
    """A close-range network's sigmas of 0.075 to 0.15 mm read as such, not all as 0.1 mm."""
    data = {"points": {"T1": {"xyz_m": [1.0, 2.0, 3.0], "sigma_m": [7.5e-5, 1.5e-4, 1.23e-3]},
                       "T2": {"xyz_m": [1.0, 2.0, 3.0], "sigma_m": [None, 2e-3, 12.6e-3]}}}
    text = format_points(data, truth={"T1": [1.0 - 4.2e-5, 2.0, 3.0 + 3e-4]})
    assert "0.075/0.15/1.2" in text and "+0.042/+0/-0.30" in text
    assert "-/2.0/13" in text


def test_the_single_station_example_prints_its_orientation_in_degrees(capsys):
    load_script(EXAMPLES / "single_station_calibration.py", "single_station_wording").main(verbose=True)
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("S1.orientation"))
    est, sigma, truth = re.findall(r"(-?\d+\.\d+)( deg|\")", line)[:3]
    assert est[1] == " deg" and truth[1] == " deg" and sigma[1] == '"'
    assert 0 <= float(est[0]) < 360


def test_observability_messages_are_in_arcseconds_and_millimetres():
    from test_report_content import deficient_result

    text = deficient_result().observability.text()
    assert '(-1" in S1.index_error, +1" in S1/C1.mount_pitch)' in text or \
        '(+1" in S1.index_error, -1" in S1/C1.mount_pitch)' in text
    assert not re.search(r"\brad\b", text)
    from theograph.observability import _describe

    weak = _describe("weak", ["S1.orientation"], ["rad"], [1.0], 2e-8, 2.5e-5)
    assert weak.endswith('(sigma 5.16").')


def test_the_determined_sentence_counts_the_images_readings_apart():
    labels = ["S1.orientation", "S1/C1.mount_pitch", "S1/C1.mount_roll", "C1.focal_px"] + [
        f"images:S1/C1/S1-{k:04d}.{c}" for k in range(1, 31) for c in "AE"]
    assert determined_sentence(labels, 7.03) == (
        "All 64 estimated unknowns are determined by the data: 4 station, mount and camera parameters and 60 "
        "unknowns of single images or observation sets (such as an image's encoder readings) (scaled condition "
        "number 7.03).")
    assert determined_sentence(labels[:4], 2.0) == (
        "All 4 estimated parameters are determined by the data (scaled condition number 2).")


def test_a_report_of_a_project_file_says_a_result_file_is_expected(tmp_path, capsys):
    project = ROOT / "theograph" / "data" / "two_pole" / "project.toml"
    assert main(["report", str(project), "--out", str(tmp_path / "r"), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"{project}, line 1: expected a result file (JSON, schema 'theograph.result/2'" in err
    assert "got a file that is not valid JSON" in err and "this looks like a project file" in err
    assert not (tmp_path / "r").exists()


def test_the_help_and_the_readme_name_the_same_demo_folder():
    start = re.search(r"theograph demo --out (\S+)", build_parser().epilog).group(1)
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert f"theograph demo --out {start}" in readme
    assert set(re.findall(r"theograph demo --out ([\w./-]+)", readme)) == {start}


def test_the_estimates_table_names_its_sigmas_and_counts_cameras():
    data = {"stations": {"S1": {"cameras": ["C1"], "parameters": {
        "x": {"value": 1.0, "sigma": 0.002, "unit": "m", "state": "free"}}},
        "S2": {"cameras": ["C2", "C3"], "parameters": {
            "x": {"value": 1.0, "sigma": 0.002, "unit": "m", "state": "free"}}}}}
    text = format_estimates(data)
    assert "a-priori sigma" not in text and "multiply by sigma0 for a-posteriori" in text
    assert "Station S1 (camera C1)\n" in text and "Station S2 (cameras C2, C3)\n" in text


def test_a_result_file_given_as_a_project_says_what_it_is(tmp_path, capsys):
    result = tmp_path / "calibration.json"
    result.write_text('{"schema": "theograph.result/2"}\n')
    assert main(["calibrate", str(result), "--out", str(tmp_path / "c"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "not valid TOML" in err and "this looks like a result file" in err
    assert not (tmp_path / "c").exists()


def test_diff_refuses_an_intersection_result_and_a_pointing_off_the_sphere(tmp_path, capsys):
    lab = ROOT / "theograph" / "data" / "joint" / "lab" / "result.json"
    ix = tmp_path / "intersection.json"
    import json

    data = json.loads(lab.read_text())
    data["intersection"] = {"targets": {}}
    ix.write_text(json.dumps(data))
    assert main(["diff", str(lab), str(ix), "-q"]) == 2
    assert "is an intersection result" in capsys.readouterr().err
    assert main(["diff", str(lab), str(lab), "--pointing", "0", "400", "-q"]) == 2
    assert "the elevation within +-90 deg, got 0 400" in capsys.readouterr().err


def test_a_port_that_cannot_be_opened_is_named_once(capsys):
    assert main(["acquire", "--device", "ptu", "--port", "/dev/theograph-no-such-port", "--out", "x", "-q"]) == 2
    err = capsys.readouterr().err
    assert "cannot open port '/dev/theograph-no-such-port': No such file or directory" in err
    assert err.count("Errno") == 0 and err.count("no-such-port") == 1
