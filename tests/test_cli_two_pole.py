"""``theograph calibrate`` on document 002's field data, an ordinary project with 'pole' observations."""

import json
import math
from pathlib import Path

import theograph
from theograph.cli import main
from theograph.documents.doc002.rigorous import calibrate_two_pole, load_two_pole_measurements, write_two_pole_project
from theograph.results import read_result

SHIPPED = Path(theograph.__file__).parent / "data" / "two_pole" / "project.toml"


def test_calibrate_the_two_pole_project(tmp_path, capsys):
    assert main(["calibrate", str(SHIPPED), "--out", str(tmp_path), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["observability"]["ok"]
    data = read_result(tmp_path / "calibration.json")
    assert data["solver"]["converged"]
    g = data["stations"]["S"]["parameters"]["orientation"]  # the document's g (docs/method-002.md section 2)
    # the document's Table 1 optimised g is 0.3771 deg; the simulation uses it as the truth
    assert abs(math.degrees(g["value"]) - 0.3771) < 4 * math.degrees(g["sigma"])
    # the document's rigorous function and the project give the same solution
    doc = calibrate_two_pole(load_two_pole_measurements(SHIPPED))
    assert abs(doc.station["orientation"] - g["value"]) < 1e-12
    assert abs(doc.sigma["orientation"] - g["sigma"]) < 1e-9 * g["sigma"]


def test_a_measurement_set_written_as_a_project_reads_back(tmp_path):
    ms = load_two_pole_measurements(SHIPPED)
    again = load_two_pole_measurements(write_two_pole_project(ms, tmp_path))
    for k in ("image_a_rad", "image_uv_px", "image_sigma_px", "sighting_e_rad", "sighting_sigma_rad", "station_m",
              "station_sigma_m"):
        assert (getattr(ms, k) == getattr(again, k)).all(), k
    assert ms.poles_m.keys() == again.poles_m.keys()


def test_the_retired_two_pole_format_says_what_replaced_it(tmp_path, capsys):
    old = tmp_path / "old.toml"
    old.write_text('format = "theograph.two-pole/1"\nframe = "enu"\n')
    assert main(["calibrate", str(old)]) == 2
    err = capsys.readouterr().err
    assert "old.toml" in err and "'pole' observations" in err and "Traceback" not in err


def test_a_shipped_project_writes_nothing_into_the_package(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["calibrate", str(SHIPPED), "-q"]) == 0
    assert (tmp_path / "field-section-4.2-results" / "calibration.json").is_file()
    assert not (SHIPPED.parent / "results").exists()
