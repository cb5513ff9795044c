"""One theodolite-camera observing nine surveyed control points: simulate, calibrate, print estimates.

The station position and orientation, the camera's mount on the telescope and its intrinsics are estimated from images of control
points taken at several pointings each (face left and face right).  Run: ``python
examples/single_station_calibration.py``.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.projection import ProjectionFactors

from theograph.graph import Problem
from theograph.simulate.single_station import single_station
from theograph.solver import SolverSettings, solve
from theograph.units import angle_text, arcsec_from_rad

# The index error is not free: with camera images alone it cannot be told from the mount pitch (both tilt
# the view about the trunnion axis by the same amount in face left and face right; the solver says so).
STATION_FREE = ("x", "y", "z", "orientation")
MOUNT_FREE = ("mount_pitch", "mount_yaw", "mount_roll")
CAMERA_FREE = ("focal_px", "cx_px", "cy_px", "k1")
# rough starting values: a surveyed position within 10 cm, the angles a few milliradians off
START_OFFSETS = {"x": 0.08, "y": -0.05, "z": 0.1, "orientation": 3e-3, "mount_pitch": -5e-3, "mount_yaw": 8e-3,
                 "mount_roll": 4e-3}


def build(scenario) -> Problem:
    problem = Problem()
    station = scenario.station.copy().fix(*scenario.station.names).free(*STATION_FREE)
    mount = scenario.mount.copy().fix(*scenario.mount.names).free(*MOUNT_FREE)
    camera = scenario.camera.copy().fix(*scenario.camera.names).free(*CAMERA_FREE)
    for name, offset in START_OFFSETS.items():
        ps = mount if name in MOUNT_FREE else station
        ps[name] = ps[name] + offset
    camera["focal_px"] = 0.97 * camera["focal_px"]  # nominal intrinsics
    camera["cx_px"], camera["cy_px"], camera["k1"] = scenario.width / 2, scenario.height / 2, 0.0
    problem.add_station("S1", station)
    problem.add_mount("S1", "C1", mount)  # the camera C1 on the station's telescope: variable 'S1/C1'
    problem.add_camera("C1", camera)
    for name, p in zip(scenario.point_names, scenario.points):
        problem.add_point(name, p, fixed=True)
    labels = [f"{scenario.point_names[j]}@{f}#{i}" for i, (j, f) in enumerate(zip(scenario.point, scenario.face))]
    problem.add_family(ProjectionFactors("S1", "C1", [scenario.point_names[j] for j in scenario.point],
                                         scenario.a, scenario.e, scenario.uv, scenario.sigma_px, labels=labels))
    return problem


def main(seed: int = 3, verbose: bool = True) -> dict:
    scenario = single_station(seed=seed, face_right=True)
    result = solve(build(scenario), SolverSettings())
    rows = {}
    truth = {**{f"S1.{n}": scenario.station[n] for n in STATION_FREE},
             **{f"S1/C1.{n}": scenario.mount[n] for n in MOUNT_FREE},
             **{f"C1.{n}": scenario.camera[n] for n in CAMERA_FREE}}
    for label, true in truth.items():
        est, sig = result.estimate(label), result.sigma(label)
        rows[label] = (est, sig, true)
    if verbose:
        print(f"converged: {result.converged} ({result.reason}) after {len(result.iterations)} steps")
        print(f"sigma0 = {result.sigma0:.3f} with {result.dof} degrees of freedom")
        print(f"{'parameter':<16} {'estimate':>16} {'sigma':>12} {'truth':>16} {'error/sigma':>11}")
        for label, (est, sig, true) in rows.items():
            if result.unit(label) == "rad":
                azimuth = label.endswith(".orientation")
                print(f"{label:<16} {angle_text(est, azimuth=azimuth):>16} {arcsec_from_rad(sig):>10.2f}\" "
                      f"{angle_text(true, azimuth=azimuth):>16} {(est - true) / sig:>11.2f}")
            else:
                print(f"{label:<16} {est:>16.5f} {sig:>12.5f} {true:>16.5f} {(est - true) / sig:>11.2f}")
        print(result.observability.text())
    return {"result": result, "rows": rows, "max_normalised_error": max(abs(e - t) / s for e, s, t in rows.values())}


if __name__ == "__main__":
    out = main()
    if not np.isfinite(out["max_normalised_error"]):
        raise SystemExit(1)
