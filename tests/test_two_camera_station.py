"""One station carrying two cameras (an image-assisted total station's overview and telescope cameras): a
project with [stations.S.cameras.C] tables and a 'camera' column calibrates both mounts and both cameras
on one telescope in one solve."""

from __future__ import annotations

import numpy as np
import pytest

from theograph.cli import main
from theograph.files.writer import TomlWriter, parameter_lines, write_csv, write_text_atomic
from theograph.kinds.image import KIND as IMAGE
from theograph.kinds.image import ImageObservations
from theograph.model import camera_parameters, project, readings_for_pixel
from theograph.model.parameters import mount_parameters, station_parameters
from theograph.project import build_problem, load_project
from theograph.solver import solve

RNG = np.random.default_rng(11)
STATION = station_parameters({"x": 0.0, "y": 0.0, "z": 1.6, "orientation": 0.35})
CAMERAS = {  # name: (camera parameters, mount, placements as fractions of the frame)
    "OVC": (camera_parameters({"focal_px": 1400.0, "cx_px": 962.0, "cy_px": 541.0, "k1": -0.08}),
            mount_parameters({"mount_pitch": 0.012, "mount_yaw": -0.02, "mount_roll": 0.004, "ecc_y": -0.09}),
            ((0.5, 0.5), (0.15, 0.15), (0.85, 0.15), (0.15, 0.85), (0.85, 0.85))),
    "TELE": (camera_parameters({"focal_px": 9000.0, "cx_px": 955.0, "cy_px": 544.0}),
             mount_parameters({"mount_pitch": 0.0015, "mount_yaw": 0.0022, "mount_roll": -0.003}),
             ((0.5, 0.5), (0.3, 0.3), (0.7, 0.7))),
}
SIZE = (1920, 1080)
POINTS = {f"P{i}": np.array([30 * np.cos(t), 30 * np.sin(t) + 40, 2.0 + 3 * np.sin(3 * t)])
          for i, t in enumerate(np.linspace(0.2, 2.9, 9))}


def _images():
    rows = {k: [] for k in ("station", "image", "point", "a", "e", "uv", "face", "camera")}
    for cam, (cp, mp, places) in CAMERAS.items():
        for p, xyz in POINTS.items():
            for face in ("left", "right"):
                for k, frac in enumerate(places):
                    target = np.array(frac) * SIZE
                    S, M, C = STATION.values[None], mp.values[None], cp.values[None]
                    a0, e0 = None, None
                    if face == "right":
                        a1, e1 = readings_for_pixel(S, M, C, xyz[None], target[None], "brown")
                        a0, e0 = a1 + np.pi, np.pi - e1
                    a, e = readings_for_pixel(S, M, C, xyz[None], target[None], "brown", a0=a0, e0=e0)
                    uv = project(S, M, C, a, e, xyz[None], "brown", jacobians=False).uv[0]
                    rows["station"].append("S")
                    rows["image"].append(f"{cam}-{p}-{face}-{k}")
                    rows["point"].append(p)
                    rows["a"].append(float(a[0]))
                    rows["e"].append(float(e[0]))
                    rows["uv"].append(uv + RNG.normal(0, 0.2, 2))
                    rows["face"].append(face)
                    rows["camera"].append(cam)
    m = len(rows["point"])
    return ImageObservations("", "images", "calibration", list(range(1, m + 1)), None, rows["station"], rows["image"],
                             rows["point"], np.array(rows["a"]), np.array(rows["e"]), np.array(rows["uv"]),
                             np.full((m, 2), 0.2), rows["face"], None, rows["camera"])


@pytest.fixture(scope="module")
def iats(tmp_path_factory):
    d = tmp_path_factory.mktemp("iats")
    IMAGE.write(_images(), d / "images.csv")
    write_csv(d / "control.csv", ["point", "x_m", "y_m", "z_m"], [[p, *map(float, x)] for p, x in POINTS.items()])
    w = TomlWriter()
    w.set("schema", "theograph.project/1")
    w.set("name", "iats")
    for cam, (cp, _, _) in CAMERAS.items():
        w.table("cameras", cam)
        w.set("width_px", SIZE[0])
        w.set("height_px", SIZE[1])
        start = cp.copy()
        start["focal_px"] = round(cp["focal_px"], -2) * 1.01
        parameter_lines(w, start.free("focal_px", "cx_px", "cy_px", *(("k1",) if cam == "OVC" else ())))
    w.table("stations", "S")
    st = STATION.copy()
    st["orientation"] += 0.004
    # images alone cannot tell the telescope's collimation from the cameras' yaw (the solver says so): held
    parameter_lines(w, st.fix("x", "y", "z", "collimation").free("orientation"))
    for cam in CAMERAS:
        w.table("stations", "S", "cameras", cam)
        w.set("free", ["mount_pitch", "mount_yaw", "mount_roll"] + (["ecc_y"] if cam == "OVC" else []))
    w.table("control")
    w.set("file", "control.csv")
    w.array_table("observations")
    w.set("type", "image")
    w.set("file", "images.csv")
    return write_text_atomic(d / "project.toml", w.text())


def test_both_mounts_and_cameras_of_one_station(iats):
    built = build_problem(load_project(iats))
    assert set(built.mounts) == {"S/OVC", "S/TELE"}
    result = solve(built.problem)
    assert result.converged
    truth = {"S.orientation": STATION["orientation"]}
    for cam, (cp, mp, _) in CAMERAS.items():
        for n in ("mount_pitch", "mount_yaw", "mount_roll"):
            truth[f"S/{cam}.{n}"] = mp[n]
        for n in ("focal_px", "cx_px", "cy_px"):
            truth[f"{cam}.{n}"] = cp[n]
    truth["S/OVC.ecc_y"] = CAMERAS["OVC"][1]["ecc_y"]
    ratios = {lab: abs(result.estimate(lab) - v) / result.sigma(lab) for lab, v in truth.items()}
    assert max(ratios.values()) < 4.0, ratios


def test_images_of_a_two_camera_station_name_their_camera(iats, tmp_path, capsys):
    text = (iats.parent / "images.csv").read_text().splitlines()
    head = text[0].split(",")
    i = head.index("camera")
    rows = [",".join(c for k, c in enumerate(line.split(",")) if k != i) for line in text]
    (iats.parent / "images.csv").write_text("\n".join(rows) + "\n")
    try:
        assert main(["calibrate", str(iats), "--check"]) == 2
        err = capsys.readouterr().err
        assert "carries the cameras OVC, TELE: name the camera of each image in a 'camera' column" in err
    finally:
        (iats.parent / "images.csv").write_text("\n".join(text) + "\n")
