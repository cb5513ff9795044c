"""Document 002's measurement set as an ordinary project: round trip, the document's mirrored raster through
the pole kind, errors that name the file, line and field."""

import numpy as np
import pytest

from theograph.documents.doc002.experiment import simulate_sightings
from theograph.documents.doc002.rigorous import (
    calibrate_two_pole,
    load_two_pole_measurements,
    measurements_from_doc002,
    write_two_pole_project,
)
from theograph.documents.doc002.scenario import FieldSettings, field_section42
from theograph.errors import FileFormatError
from theograph.units import rad_from_arcsec


@pytest.fixture(scope="module")
def data():
    fs = FieldSettings()
    rng = np.random.default_rng(8)
    sc = field_section42(rng, fs)
    ms = measurements_from_doc002(sc.measurements, sigma_px=fs.sigma_px)
    sg = simulate_sightings(rng, sc.truth, ms, float(rad_from_arcsec(2.0)), station_w=fs.station_m)
    return sc, measurements_from_doc002(sc.measurements, sigma_px=fs.sigma_px, station_sigma_m=0.005,
                                        pole_sigma_m=0.004, sightings=sg,
                                        sighting_sigma_rad=float(rad_from_arcsec(2.0)))


def test_round_trip_and_calibrate_from_the_project(tmp_path, data):
    _, ms = data
    path = write_two_pole_project(ms, tmp_path)
    back = load_two_pole_measurements(path)
    np.testing.assert_allclose(back.station_m, ms.station_m)
    np.testing.assert_allclose(back.station_sigma_m, ms.station_sigma_m)
    for k in ms.poles_m:
        np.testing.assert_allclose(back.poles_m[k], ms.poles_m[k])
        np.testing.assert_allclose(back.pole_sigma_m[k], ms.pole_sigma_m[k])
    np.testing.assert_allclose(back.image_a_rad, ms.image_a_rad, atol=1e-15)
    np.testing.assert_allclose(back.image_uv_px, ms.image_uv_px)
    np.testing.assert_allclose(back.image_sigma_px, ms.image_sigma_px)
    np.testing.assert_allclose(back.sighting_e_rad, ms.sighting_e_rad, atol=1e-15)
    np.testing.assert_allclose(back.sighting_sigma_rad, ms.sighting_sigma_rad, rtol=1e-12)
    assert back.image_pole == ms.image_pole and back.camera.values.tolist() == ms.camera.values.tolist()
    a, b = calibrate_two_pole(ms), calibrate_two_pole(back)
    np.testing.assert_allclose(b.doc002.as_vector(), a.doc002.as_vector(), atol=1e-12)


def test_the_documents_mirrored_raster(tmp_path, data):
    sc, ms = data
    path = write_two_pole_project(ms.without_sightings(), tmp_path)
    text = (tmp_path / "poles.csv").read_text().splitlines()
    header = text[1].split(",")
    iu = header.index("u_px")
    rows = []
    for line in text[2:]:
        cells = line.split(",")
        cells[iu] = repr(2 * 640.0 - float(cells[iu]))  # the document's pixels: mirrored about u0
        rows.append(",".join(cells))
    (tmp_path / "poles.csv").write_text("\n".join(text[:2] + rows) + "\n")
    project = path.read_text().replace('type = "pole"', 'type = "pole"\nraster = "mirrored"')
    path.write_text(project.replace('fixed = ["focal_px"]', 'fixed = ["focal_px", "cx_px"]'))
    got = load_two_pole_measurements(path)
    np.testing.assert_allclose(got.image_uv_px, ms.image_uv_px, atol=1e-9)
    res = calibrate_two_pole(got)
    assert res.held == ("index_error",)
    assert res.h_plus_c_y == pytest.approx(sc.truth.h + sc.truth.c_y, abs=4 * res.doc002_sigma["h_plus_c_y"])
    path.write_text(project.replace('fixed = ["focal_px"]', 'free = ["cx_px"]\nfixed = ["focal_px"]', 1)
                    .replace("free = []\n", ""))
    with pytest.raises(FileFormatError, match="must then be fixed") as exc:
        load_two_pole_measurements(path)
    assert exc.value.field == "u_px"


def test_errors_name_file_line_and_field(tmp_path, data):
    _, ms = data
    path = write_two_pole_project(ms, tmp_path)
    lines = (tmp_path / "poles.csv").read_text().splitlines()
    lines[3] = lines[3].replace(",left", ",right")
    (tmp_path / "poles.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match="does not match") as exc:
        load_two_pole_measurements(path)
    assert exc.value.line == 4 and exc.value.field == "face"
    (tmp_path / "poles.csv").write_text("station,pole,a_deg,e_deg\nS,near,1.0,0.5\n")
    with pytest.raises(FileFormatError, match="telescope reading sigma") as exc:
        load_two_pole_measurements(path)
    assert exc.value.line == 2
    path.write_text(path.read_text().replace('[control]\nfile = "control.csv"\n', ""))
    (tmp_path / "poles.csv").write_text("station,pole,a_deg,e_deg,sigma_a_arcsec,sigma_e_arcsec\nS,near,1.0,0.5,2,2\n")
    with pytest.raises(FileFormatError, match=r"\[control\]"):
        load_two_pole_measurements(path)
    with pytest.raises(FileFormatError, match="not found"):
        load_two_pole_measurements(tmp_path / "nope.toml")
