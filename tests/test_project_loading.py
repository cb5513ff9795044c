"""Project files: a hand-written project loads into internal units; broken files fail naming file, line, field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from theograph.errors import FileFormatError
from theograph.model.parameters import Fixed, Free, Prior
from theograph.project import build_problem, load_project

PROJECT = '''schema = "theograph.project/1"
name = "hand"

[frame]
crs = "EPSG:4326"
origin = [116.4, 39.9, 50.0]

[cameras.CAM]
distortion = "brown"
width_px = 1000
height_px = 800
focal_px = 2000.0
k1 = -0.1
free = ["focal_px", "k1"]
prior.cx_px = {value = 500.0, sigma = 2.0}

[stations.ST]
camera = "CAM"
x_m = 1.0
y_m = 2.0
z_mm = 1500.0
orientation_dms = "30°15'00\\""
index_error_gon = 0.001
ecc_z_mm = 35.0
free = ["x", "y", "z", "orientation"]
fixed = ["mount_roll"]
prior.index_error = {value_arcsec = 0.0, sigma_arcsec = 5.0}

[stations.TS]
x_m = 10.0
y_m = -5.0
z_m = 1.2
orientation_gon = 50.0
free = ["orientation", "collimation"]

[control]
file = "control.csv"

[[observations]]
type = "image"
file = "images.csv"
sigma_px = 0.5

[[observations]]
type = "sighting"
file = "sightings.csv"
sigma_hz_arcsec = 1.5
sigma_v_arcsec = 2.0

[[observations]]
type = "distance"
file = "distances.csv"
sigma_mm = 2.0
sigma_ppm = 2.0
'''

FILES = {
    "control.csv": "# surveyed\npoint,x_m,y_m,z_m,cov_xx_mm2,cov_xy_mm2,cov_xz_mm2,cov_yy_mm2,cov_yz_mm2,cov_zz_mm2\n"
                   "A,5.0,30.0,2.0,4,1,0,4,0,9\n"
                   "B,-4.0,28.0,3.0,,,,,,\n",
    "images.csv": "station,image,point,a_gon,e_deg,u_px,v_px,face\n"
                  "ST,I1,A,10.0,10d30m00s,510.5,400.25,left\n"
                  "ST,I1,B,10.0,10d30m00s,600,300,L\n"
                  "\n"
                  "# face right\n"
                  "ST,I2,A,210.0,169.5,480,420,right\n",
    "sightings.csv": "station,point,hz_gon,zenith_gon,face\n"
                     "TS,A,50.0,95.0,left\n"
                     "TS,A,250.0,305.0,right\n"
                     "TS,B,60.0,96.0,\n",
    "distances.csv": "station,point,dist_mm\nTS,A,12345.6\nTS,B,23000\n",
}


def write_project(directory: Path, project: str = PROJECT, **files) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "project.toml").write_text(project, encoding="utf-8")
    for name, text in {**FILES, **files}.items():
        (directory / name).write_text(text, encoding="utf-8")
    return directory / "project.toml"


def line_of(text: str, fragment: str) -> int:
    return text[:text.index(fragment)].count("\n") + 1


def test_good_project_loads_in_internal_units(tmp_path):
    p = load_project(write_project(tmp_path))
    assert p.name == "hand" and p.frame.crs == "EPSG:4326"
    st = p.stations["ST"].params
    mt = p.stations["ST"].mounts["CAM"]  # the one camera's mount, given in the station's table
    assert p.stations["ST"].camera == "CAM"
    assert st["z"] == pytest.approx(1.5)
    assert st["orientation"] == pytest.approx(math.radians(30.25))
    assert st["index_error"] == pytest.approx(0.001 * math.pi / 200)
    assert mt["ecc_z"] == pytest.approx(0.035)
    assert isinstance(st.states["x"], Free) and isinstance(mt.states["mount_roll"], Fixed)
    assert isinstance(mt.states["mount_yaw"], Free)  # default state of a mount
    assert st.states["index_error"] == Prior(0.0, 5.0 * math.pi / 648000)
    ts = p.stations["TS"]
    assert ts.params["orientation"] == pytest.approx(math.pi / 4)
    assert ts.mounts == {} and ts.camera is None  # no camera: no mount
    cam = p.cameras["CAM"].params
    assert cam["cy_px"] == pytest.approx(399.5)  # sensor centre when not given
    assert cam.states["cx_px"] == Prior(500.0, 2.0)
    c = p.control
    assert c.names == ["A", "B"] and c.fixed.tolist() == [False, True]
    np.testing.assert_allclose(c.cov_m2[0], np.array([[4, 1, 0], [1, 4, 0], [0, 0, 9]]) * 1e-6)
    img, sig, dist = p.observations
    np.testing.assert_allclose(img.a_rad, [math.pi / 20, math.pi / 20, 210 * math.pi / 200])
    np.testing.assert_allclose(img.e_rad[:2], math.radians(10.5))
    assert img.face == ["left", "left", "right"] and img.lines == [2, 3, 6]
    np.testing.assert_allclose(img.sigma_px, 0.5)
    np.testing.assert_allclose(sig.e_rad, [math.pi / 2 - 95 * math.pi / 200, math.pi / 2 - 305 * math.pi / 200,
                                           math.pi / 2 - 96 * math.pi / 200])
    assert sig.face == ["left", "right", "left"]
    np.testing.assert_allclose(sig.sigma_a_rad, 1.5 * math.pi / 648000)
    np.testing.assert_allclose(dist.value, [12.3456, 23.0])
    np.testing.assert_allclose(dist.sigma, 0.002 + 2e-6 * np.array([12.3456, 23.0]))


def test_built_problem_has_every_family_and_point(tmp_path):
    built = build_problem(load_project(write_project(tmp_path)))
    prob = built.problem
    assert built.control_points == ["A", "B"] and built.tie_points == []
    assert prob["B"].dim == 0 and prob["A"].dim == 3  # B fixed, A under its covariance
    names = [f.name for f in prob.families]
    assert names == ["control points", "images", "sightings", "distances"]
    assert prob["ST/CAM"].params["ecc_z"] == pytest.approx(0.035)


def test_robust_key_gives_the_kernel_and_its_scaling(tmp_path):
    text = PROJECT.replace('type = "image"', 'type = "image"\nrobust = {kernel = "huber", k = 2.0, scale = "a-priori"}')
    text = text.replace('type = "sighting"', 'type = "sighting"\nrobust = "tukey"')
    fams = {f.name: f.robust for f in build_problem(load_project(write_project(tmp_path, text))).problem.families}
    assert (fams["images"].name, fams["images"].k, fams["images"].scaling) == ("huber", 2.0, "a-priori")
    assert (fams["sightings"].name, fams["sightings"].k, fams["sightings"].scaling) == ("tukey", 4.6851, "estimated")
    assert fams["distances"] is None


def test_control_points_in_a_map_grid_reach_the_local_frame(tmp_path):
    # The origin itself, in UTM 50N by pyproj directly, must land at the local origin.
    from pyproj import Transformer

    e, n = Transformer.from_crs("EPSG:4326", "EPSG:32650", always_xy=True).transform(116.4, 39.9)
    control = f"point,x_crs,y_crs,z_crs,sigma_x_m,sigma_y_m,sigma_z_m\nA,{e!r},{n!r},50.0,0.01,0.02,0.03\n" \
              f"B,{e + 100.0!r},{n!r},50.0,,,\n"
    text = PROJECT.replace('file = "control.csv"', 'file = "control.csv"\ncrs = "EPSG:32650"')
    p = load_project(write_project(tmp_path, text, **{"control.csv": control}))
    np.testing.assert_allclose(p.control.xyz_m[0], 0.0, atol=1e-6)
    # 100 m of grid easting: about 100 m / k east (k = 0.99962 + small), slightly below the horizon.
    b = p.control.xyz_m[1]
    assert 100.0 < b[0] < 100.2 and abs(b[1]) < 2.0 and -0.01 < b[2] < 0
    # The covariance is rotated by the meridian convergence (about 2.2 deg here), not scaled.
    cov = p.control.cov_m2[0]
    assert np.trace(cov) == pytest.approx(0.01**2 + 0.02**2 + 0.03**2, rel=2e-3)
    assert cov[0, 1] != 0.0


# (file, text to replace, replacement, expected file, line relative to the replacement's first line, field,
#  words in the message)
BROKEN = [
    ("project.toml", 'free = ["x", "y", "z", "orientation"]', 'free = ["x", "y", "z", "orientatoin"]',
     "project.toml", 0, "stations.ST.free", "did you mean 'orientation'"),
    ("project.toml", "ecc_z_mm = 35.0", "ecc_z_mn = 35.0", "project.toml", 0, "stations.ST.ecc_z_mn",
     "unknown key 'ecc_z_mn'; did you mean"),
    ("project.toml", "x_m = 1.0", "x = 1.0", "project.toml", 0, "stations.ST.x", "needs a unit, e.g. 'x_m'"),
    ("project.toml", "focal_px = 2000.0", 'focal_px = "big"', "project.toml", 0, "cameras.CAM.focal_px",
     "expected a number"),
    ("project.toml", "prior.index_error = {value_arcsec = 0.0, sigma_arcsec = 5.0}",
     "prior.index_error = {value_arcsec = 0.0, sigma_arcsex = 5.0}", "project.toml", 0,
     "stations.ST.prior.index_error.sigma_arcsex", "unknown key 'sigma_arcsex'"),
    ("project.toml", 'camera = "CAM"', 'camera = "CMA"', "project.toml", 0, "stations.ST.camera",
     "unknown camera 'CMA'"),
    ("project.toml", 'type = "sighting"', 'type = "sightings"', "project.toml", 0, "observations[1].type",
     "did you mean 'sighting'"),
    ("project.toml", "sigma_ppm = 2.0", "sigma_ppn = 2.0", "project.toml", 0, "observations[2].sigma_ppn",
     "did you mean 'sigma_ppm'"),
    ("project.toml", 'schema = "theograph.project/1"', 'schema = "theograph.project/9"', "project.toml", 0,
     "schema", "expected schema"),
    ("project.toml", "[control]", "[controls]", "project.toml", 0, "controls", "did you mean 'control'"),
    ("project.toml", 'type = "image"', 'type = "image"\nrobust = {kernel = "tukey", scale = "fixed"}', "project.toml",
     1, "observations[0].robust.scale", "expected one of 'estimated', 'a-priori', got 'fixed'"),
    ("project.toml", "origin = [116.4, 39.9, 50.0]", "origin = [116.4, 39.9]", "project.toml", 0, "frame.origin",
     "expected 3 numbers"),
    ("project.toml", 'free = ["orientation", "collimation"]', 'free = ["orientation", "collimation"]\n'
     'fixed = ["collimation"]', "project.toml", 1, "stations.TS.fixed", "both 'free' and 'fixed'"),
    ("images.csv", "ST,I1,B,10.0,10d30m00s,600,300,L", "ST,I1,B,10.0,10d30m00s,6OO,300,L", "images.csv", 0,
     "u_px", "expected a number in px, got '6OO'"),
    ("images.csv", "ST,I2,A,210.0,169.5,480,420,right", "ST,I2,A,210.0,169.5,480,420,left", "images.csv", 0,
     "face", "does not match"),
    ("images.csv", "ST,I1,B,10.0,10d30m00s,600,300,L", "SX,I1,B,10.0,10d30m00s,600,300,L", "images.csv", 0,
     "station", "unknown station 'SX'; expected one of ST, TS"),
    ("images.csv", "ST,I1,B,10.0,10d30m00s,600,300,L", "ST,I1,B,10.0,10d30m00s,1600,300,L", "images.csv", 0,
     "u_px", "outside the sensor"),
    ("images.csv", "ST,I1,B,10.0,10d30m00s,600,300,L", "ST,I1,A,10.0,10d30m00s,600,300,L", "images.csv", 0,
     "point", "measured twice"),
    ("images.csv", "station,image,point,a_gon,e_deg,u_px,v_px,face", "station,image,point,a_gon,e_dg,u_px,v_px,face",
     "images.csv", 0, "e_dg", "did you mean 'e_deg'"),
    ("images.csv", "ST,I1,B,10.0,10d30m00s,600,300,L", "ST,I1,B,10.0,10d30m00s,600,300", "images.csv", 0, None,
     "expected 8 cells"),
    ("images.csv", "ST,I1,B,10.0,10d30m00s,600,300,L", "ST,I1,B,10.5,10d30m00s,600,300,L", "images.csv", 0, "a_gon",
     "one image has one pointing"),
    ("sightings.csv", "TS,A,50.0,95.0,left", "TS,A,50.0,,left", "sightings.csv", 0, "zenith_gon", "empty cell"),
    ("distances.csv", "TS,B,23000", "TS,B,-23000", "distances.csv", 0, "dist_mm", "positive"),
    ("distances.csv", "TS,B,23000", "TS,TS,23000", "distances.csv", 0, "point", "the same place 'TS'"),
    ("distances.csv", "TS,B,23000", "TS,CAM,23000", "distances.csv", 0, "point", "also a camera name"),
    ("control.csv", "A,5.0,30.0,2.0,4,1,0,4,0,9", "A,5.0,30.0,2.0,4,5,0,4,0,9", "control.csv", 0, "cov_xx_mm2",
     "not positive definite"),
    ("control.csv", "B,-4.0,28.0,3.0,,,,,,", "A,-4.0,28.0,3.0,,,,,,", "control.csv", 0, "point", "appears twice"),
]


@pytest.mark.parametrize("file,old,new,where,line,field,words", BROKEN, ids=[b[6][:30] for b in BROKEN])
def test_broken_files_name_file_line_field(tmp_path, file, old, new, where, line, field, words):
    files = dict(FILES)
    project = PROJECT
    text = project if file == "project.toml" else files[file]
    assert text.count(old) == 1
    line += line_of(text, old)
    if file == "project.toml":
        project = project.replace(old, new)
    else:
        files[file] = files[file].replace(old, new)
    path = write_project(tmp_path, project, **files)
    with pytest.raises(FileFormatError) as err:
        load_project(path)
    e = err.value
    assert Path(e.path).name == where
    assert e.line == line, str(e)
    assert e.field == field, str(e)
    assert words in str(e)
    assert str(e).startswith(str(e.path))


def test_invalid_toml_names_the_line(tmp_path):
    path = write_project(tmp_path, PROJECT.replace("k1 = -0.1", "k1 = = -0.1"))
    with pytest.raises(FileFormatError) as err:
        load_project(path)
    assert err.value.line == line_of(PROJECT, "k1 = -0.1") and "not valid TOML" in str(err.value)


def test_missing_observation_file_is_named(tmp_path):
    path = write_project(tmp_path)
    (tmp_path / "distances.csv").unlink()
    with pytest.raises(FileFormatError) as err:
        load_project(path)
    assert err.value.line == line_of(PROJECT, 'file = "distances.csv"') and err.value.field == "observations[2].file" and "does not exist" in str(err.value)
