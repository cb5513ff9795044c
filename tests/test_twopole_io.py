"""The interim two-pole measurement format: round trip, the document's frame and raster, errors that name the
file, line and field."""

import numpy as np
import pytest

from theograph.documents.doc002.conversions import doc002_points_to_world
from theograph.documents.doc002.experiment import simulate_sightings
from theograph.documents.doc002.rigorous import (
    calibrate_two_pole,
    load_two_pole_measurements,
    measurements_from_doc002,
    save_two_pole_measurements,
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


def test_round_trip_and_calibrate_from_the_file(tmp_path, data):
    _, ms = data
    path = save_two_pole_measurements(ms, tmp_path / "field.toml")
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
    a, b = calibrate_two_pole(ms), calibrate_two_pole(path)
    np.testing.assert_allclose(b.doc002.as_vector(), a.doc002.as_vector(), atol=1e-12)


def test_document_frame_and_mirrored_raster(tmp_path, data):
    sc, ms = data
    meas = sc.measurements
    rows = ["pole,a_gon,e_gon,u_px,v_px"]
    for im in meas.images:
        rows.append(f"{im.pole},{im.a * 200 / np.pi!r},{im.e * 200 / np.pi!r},{im.u!r},{im.v!r}")
    (tmp_path / "img.csv").write_text("# the document's pixels\n" + "\n".join(rows) + "\n")
    st, nr, fr = meas.station, meas.near_pole, meas.far_pole
    (tmp_path / "p.toml").write_text(f"""
format = "theograph.two-pole/1"
frame = "doc002"
[camera]
focal_px = 9750.0
cx_px = 640.0
cy_px = 400.0
raster = "doc002-mirrored"
[station]
xyz_m = {[float(x) for x in st]}
[poles.near]
xyz_m = {[float(x) for x in nr]}
[poles.far]
xyz_m = {[float(x) for x in fr]}
[images]
file = "img.csv"
sigma_px = 0.33
""")
    got = load_two_pole_measurements(tmp_path / "p.toml")
    np.testing.assert_allclose(got.station_m, doc002_points_to_world(st))
    np.testing.assert_allclose(got.image_uv_px, ms.image_uv_px, atol=1e-9)
    np.testing.assert_allclose(got.image_e_rad, ms.image_e_rad, atol=1e-14)
    assert np.all(got.image_sigma_px == 0.33)
    res = calibrate_two_pole(got)
    assert res.held == ("index_error",)
    assert res.h_plus_c_y == pytest.approx(sc.truth.h + sc.truth.c_y, abs=4 * res.doc002_sigma["h_plus_c_y"])


def test_errors_name_file_line_and_field(tmp_path):
    (tmp_path / "img.csv").write_text("pole,a_deg,e_deg,u_px,v_px\nnear,1.0,0.5,600,400\nnear,1.0,abc,600,400\n")
    base = """
format = "theograph.two-pole/1"
[camera]
focal_px = 9750.0
cx_px = 640.0
cy_px = 400.0
[station]
xyz_m = [0, 0, 0]
[poles.near]
xyz_m = [10, 90, 1]
[images]
file = "img.csv"
"""
    (tmp_path / "a.toml").write_text(base)
    with pytest.raises(FileFormatError, match="e_deg: expected a number, got 'abc'") as exc:
        load_two_pole_measurements(tmp_path / "a.toml")
    assert exc.value.line == 3 and exc.value.field == "e_deg"
    (tmp_path / "b.toml").write_text(base.replace("cx_px = 640.0\n", ""))
    with pytest.raises(FileFormatError, match="missing camera.cx_px"):
        load_two_pole_measurements(tmp_path / "b.toml")
    (tmp_path / "img2.csv").write_text("pole,a,e_deg,u_px,v_px\nnear,1.0,0.5,600,400\n")
    (tmp_path / "c.toml").write_text(base.replace("img.csv", "img2.csv"))
    with pytest.raises(FileFormatError, match="angle unit"):
        load_two_pole_measurements(tmp_path / "c.toml")
    (tmp_path / "img3.csv").write_text("pole,a_deg,e_deg,u_px,v_px\nnear,1.0,0.5,600,400\n")
    (tmp_path / "d.toml").write_text(base.replace("[poles.near]", "[poles.middle]").replace("img.csv", "img3.csv"))
    with pytest.raises(FileFormatError, match="unknown poles"):
        load_two_pole_measurements(tmp_path / "d.toml")
    with pytest.raises(FileFormatError, match="file not found"):
        load_two_pole_measurements(tmp_path / "nope.toml")
