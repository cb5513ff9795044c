"""A pan-tilt head mounted upright, upside down (hanging from a ceiling) or on its side (on a wall),
calibrated from a project that gives no starting values.

``tilt_x`` and ``tilt_y`` (docs/conventions.md) are levelling errors for a levelled instrument, but they are
rotations of any size: a head hanging upside down has ``tilt_y = 180 deg``, one screwed to a wall has
``tilt_x = +-90 deg``.  Nothing else changes: the starting values' resection of the lines of sight finds the
mounting, ``calibrate`` frees ``tilt_x``/``tilt_y`` when the mounting is more than 0.5 deg from level (and
says so), and the solve converges to the truth.  The station frame of a head upside down has two
parameterisations (``tilt_y = 180 deg``, or ``tilt_x = 180 deg`` with the orientation turned by 180 deg),
so the result is compared with the truth as a rotation, not parameter by parameter.

    python examples/mounted_head.py

prints, per mounting, the station's rotation error (arcsec), its position error (mm), sigma0 and how
the starting values were found.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from theograph.model import world_from_station
from theograph.model.parameters import STATION_INDEX
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.project.scenario import load_scenario, simulate
from theograph.rotations import log_so3
from theograph.units import arcsec_from_rad, mm_from_m, rad_from_deg

#: (name, tilt_x_deg, tilt_y_deg) of the mountings.
MOUNTINGS = (("upright", 0.0, 0.0), ("upside down", 0.0, 180.0), ("on its side", 90.0, 0.0))
ORIENTATION_DEG = 30.0
CENTRE_M = np.array([0.4, -0.3, 2.5])


def _directions(az, el):
    return np.column_stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def _station_vector(parameters: dict) -> np.ndarray:
    """(1, 15) station values from a result's or truth's ``{name: value}`` (internal units)."""
    st = np.zeros((1, len(STATION_INDEX)))
    for name, i in STATION_INDEX.items():
        if name in parameters:
            v = parameters[name]
            st[0, i] = v["value"] if isinstance(v, dict) else v
    return st


def scenario(tilt_x_deg: float, tilt_y_deg: float) -> str:
    """A pan-tilt head with six targets 2-4 m away, placed in the head's own frame (pan -70..70 deg, tilt
    10..50 deg) and turned into the world with the mounting, so that every mounting sees the same picture."""
    st = np.zeros((1, len(STATION_INDEX)))
    for name, deg in (("orientation", ORIENTATION_DEG), ("tilt_x", tilt_x_deg), ("tilt_y", tilt_y_deg)):
        st[0, STATION_INDEX[name]] = float(rad_from_deg(deg))
    pan = rad_from_deg(np.linspace(-70.0, 70.0, 6))
    tilt = rad_from_deg(np.array([10.0, 40.0, 20.0, 50.0, 15.0, 35.0]))
    ranges_m = np.array([2.0, 3.0, 4.0, 2.5, 3.5, 3.0])
    xyz = CENTRE_M + (_directions(pan, tilt) * ranges_m[:, None]) @ world_from_station(st)[0].T
    points = ", ".join(f"T{i + 1} = [{x:.4f}, {y:.4f}, {z:.4f}]" for i, (x, y, z) in enumerate(xyz))
    return f"""schema = "theograph.scenario/1"
name = "mounted_head"
seed = 11
[noise]
sigma_px = 0.5
control_sigma_m = 0.0005
[start]
given = false
[cameras.PTZ]
width_px = 640
height_px = 480
focal_px = 600.0
cx_px = 322.0
cy_px = 238.0
k1 = -0.05
free = ["focal_px", "cx_px", "cy_px", "k1"]
[stations.HEAD]
camera = "PTZ"
x_m = {CENTRE_M[0]}
y_m = {CENTRE_M[1]}
z_m = {CENTRE_M[2]}
orientation_deg = {ORIENTATION_DEG}
tilt_x_deg = {tilt_x_deg}
tilt_y_deg = {tilt_y_deg}
mount_pitch_deg = 1.0
mount_yaw_deg = -0.5
mount_roll_deg = 0.8
ecc_x_m = 0.01
ecc_y_m = -0.02
ecc_z_m = 0.03
free = ["x", "y", "z", "orientation", "tilt_x", "tilt_y", "mount_pitch", "mount_yaw", "mount_roll",
        "ecc_x", "ecc_y", "ecc_z"]
images = "control"
faces = ["left"]
placements = 9
[control]
points = {{ {points} }}
"""


def calibrate(tilt_x_deg: float, tilt_y_deg: float, directory: Path) -> dict:
    """Simulate and calibrate one mounting; the station's errors against the truth."""
    path = directory / "scenario.toml"
    path.write_text(scenario(tilt_x_deg, tilt_y_deg))
    sim = simulate(load_scenario(path), directory / "project")
    solved = solve_project(load_project(sim.project), covariance="none")
    est = _station_vector(solved.data["stations"]["HEAD"]["parameters"])
    true = _station_vector(sim.truth["stations"]["HEAD"]["parameters"])
    R_est, R_true = world_from_station(est)[0], world_from_station(true)[0]
    xyz = [STATION_INDEX[k] for k in ("x", "y", "z")]
    return {"converged": bool(solved.result.converged), "sigma0": float(solved.result.sigma0),
            "rotation_error_arcsec": float(arcsec_from_rad(np.linalg.norm(log_so3(R_true.T @ R_est)))),
            "position_error_mm": float(mm_from_m(np.linalg.norm(est[0, xyz] - true[0, xyz]))),
            "starting_values": solved.data.get("starting_values", {})}


def main(verbose: bool = True) -> dict:
    out = {}
    for name, tx, ty in MOUNTINGS:
        with tempfile.TemporaryDirectory() as tmp:
            r = calibrate(tx, ty, Path(tmp))
        out[name] = r
        if verbose:
            print(f"{name:12s} (tilt_x {tx:5.1f} deg, tilt_y {ty:5.1f} deg): "
                  f"{'converged' if r['converged'] else 'NOT converged'}, station rotation error "
                  f"{r['rotation_error_arcsec']:.1f}\", position error {r['position_error_mm']:.2f} mm, "
                  f"sigma0 {r['sigma0']:.2f}")
    return out


if __name__ == "__main__":
    main()
