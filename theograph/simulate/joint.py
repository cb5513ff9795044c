"""The joint example (``theograph/data/joint``): every kind of field observation in one project and one graph.

``python -m theograph.simulate.joint OUT`` writes it (the shipped copy is this function's output):

- ``lab/``: camera C1 calibrated in a laboratory with a collimator on a two-axis turntable (document 001's
  method as the ``collimator`` kind): ``lab/project.toml``, ``lab/collimator.csv``, its solution
  ``lab/result.json`` and ``lab/truth.json``;
- the field project (the shipped scenario ``joint``, see ``theograph/data/scenarios/joint.toml``): two
  theodolite-cameras S1 (camera C1) and S2 (camera C2) imaging control and tie points in both faces,
  two-face telescope sightings, slope distances, direction sets, zenith angles and a GNSS baseline, plus the
  lab result as a ``parameter-prior`` on C1's intrinsics; ``truth.json`` holds the truth of everything.

``theograph calibrate theograph/data/joint/project.toml --truth theograph/data/joint/truth.json`` solves it
and compares every estimate with the truth.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from theograph.files.output import prepare_folder
from theograph.files.writer import TomlWriter, parameter_lines, write_text_atomic

LAB_SEED = 1001
#: What the lab carries into the field: C1's intrinsics and radial distortion, with their covariance.
PRIOR_PARAMETERS = ("focal_px", "cx_px", "cy_px", "k1")
LAB_TURNTABLE = {"orientation": 0.0071, "index_error": -0.0043, "tilt_x": 0.0012, "mount_pitch": 0.0,
                 "mount_yaw": -0.0018, "mount_roll": 0.0034}


def make_joint(out_dir, progress=None) -> Path:
    """Write the joint example into ``out_dir`` (see the module docstring); returns the project file."""
    from theograph.kinds.parameter_prior import KIND as PRIOR
    from theograph.project.scenario import load_scenario, simulate

    out = Path(out_dir)
    say = progress or (lambda msg: None)
    sc = load_scenario("joint")
    say("simulating the field project")
    sim = simulate(sc, out)
    cam = sc.cameras["C1"]
    say("simulating and solving the laboratory calibration of C1")
    lab_result = _lab(out / "lab", cam)
    text = sim.project.read_text(encoding="utf-8")
    w = TomlWriter()
    w.array_table("observations")
    w.set("type", PRIOR.name)
    w.set("name", "lab_prior")
    w.set("file", str(lab_result.relative_to(out)))
    w.set("map", {"C1": "C1"})
    w.set("parameters", list(PRIOR_PARAMETERS))
    write_text_atomic(sim.project, text.rstrip() + "\n\n# C1 was calibrated in the lab (lab/): its intrinsics "
                                                   "as a prior with their covariance\n" + w.text())
    return sim.project


def _lab(lab: Path, cam) -> Path:
    """The collimator calibration of camera ``cam`` (its truth): files, solution and truth in ``lab``."""
    from theograph.documents.doc001.rigorous import simulate_lab_readings
    from theograph.kinds.collimator import KIND as COLLIMATOR
    from theograph.kinds.collimator import CollimatorObservations
    from theograph.model.parameters import split_theodolite_camera, theodolite_camera_parameters
    from theograph.project import load_project
    from theograph.project.run import save, solve_project

    prepare_folder(lab)
    table = theodolite_camera_parameters(LAB_TURNTABLE)
    station, mount = split_theodolite_camera(table)
    readings = simulate_lab_readings(cam.params, station, mount, axes="two", n_a=9, n_e=7, margin=0.05,
                                     image_size_px=(cam.width_px, cam.height_px), sigma_px=0.05,
                                     face_right=True, distortion=cam.distortion, seed=LAB_SEED)
    m = len(readings.a_rad)
    obs = CollimatorObservations("", "collimator", "calibration", list(range(1, m + 1)), None, ["LAB"] * m,
                                 [f"star{i + 1:03d}" for i in range(m)], readings.a_rad, readings.e_rad,
                                 readings.uv_px, np.full((m, 2), 0.05), ["C1"] * m, np.array([0.0, 1.0, 0.0]))
    COLLIMATOR.write(obs, lab / "collimator.csv", "Star centroids of the collimator at turntable angles "
                                                  "(simulated)")
    start = cam.params.copy()
    start["focal_px"] = round(cam.params["focal_px"], -2)  # the lens's nominal focal length
    start["cx_px"], start["cy_px"] = (cam.width_px - 1) / 2.0, (cam.height_px - 1) / 2.0
    start["k1"] = 0.0
    w = TomlWriter()
    w.comment("Laboratory calibration of camera C1: a collimator's star imaged at the angles of a two-axis\n"
              "turntable LAB, in both faces (document 001's method).  Simulated by theograph.simulate.joint;\n"
              "truth.json has the truth.")
    w.set("schema", "theograph.project/1")
    w.set("name", "lab")
    w.table("cameras", "C1")
    w.set("distortion", cam.distortion)
    w.set("width_px", cam.width_px)
    w.set("height_px", cam.height_px)
    parameter_lines(w, start.fix(*start.names).free(*PRIOR_PARAMETERS))
    w.table("stations", "LAB")
    w.set("camera", "C1")
    lab_start = theodolite_camera_parameters()
    lab_start.fix(*lab_start.names).free("orientation", "index_error", "tilt_x", "mount_yaw", "mount_roll")
    parameter_lines(w, lab_start)
    w.array_table("observations")
    w.set("type", COLLIMATOR.name)
    w.set("file", "collimator.csv")
    write_text_atomic(lab / "project.toml", w.text())
    solved = solve_project(load_project(lab / "project.toml"))
    # a result that names its project relative to itself, so the shipped copy holds no path of this machine
    solved.data["project"]["file"] = "project.toml"
    path = save(solved, lab / "result.json")
    truth = {"schema": "theograph.truth/1", "stations": {"LAB": {"parameters": dict(zip(station.names,
                                                                                        station.values.tolist()))}},
             "mounts": {"LAB/C1": {"station": "LAB", "camera": "C1",
                                   "parameters": dict(zip(mount.names, mount.values.tolist()))}},
             "cameras": {"C1": {"distortion": cam.distortion,
                                "parameters": dict(zip(cam.params.names, cam.params.values.tolist()))}},
             "points": {}}
    write_text_atomic(lab / "truth.json", json.dumps(truth, indent=1) + "\n")
    return path


def main(argv=None) -> int:
    """``python -m theograph.simulate.joint OUT_DIR``: write the joint example into OUT_DIR."""
    from theograph.simulate import module_main

    return module_main(argv, "python -m theograph.simulate.joint",
                       "Write the joint example (theograph/data/joint) into OUT_DIR.", make_joint)


if __name__ == "__main__":
    raise SystemExit(main())
