"""How often do computed starting values reach the global minimum?  Random pan-tilt heads and random
theodolite-cameras are simulated with projects that give no starting values (only the image size), and
calibrated; each is also calibrated from a start near the truth (the scenario's truth with small
scatter), whose minimum is taken as the global one.  A trial succeeds when the computed start converges to
the same cost (relative difference below 1e-6).

    python examples/starting_values_success.py --trials 100

prints the success rate per instrument type and every failure with its reason.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from theograph.errors import TheographError
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.project.scenario import load_scenario, simulate
from theograph.units import rad_from_deg

NEAR_TRUTH = ("position_m = 0.02\norientation_deg = 0.2\nmount_deg = 0.1\nangle_arcsec = 10.0\n"
              "focal_fraction = 0.005\n")


def _point_table(names, xyz) -> str:
    return ", ".join(f"{n} = [{x:.4f}, {y:.4f}, {z:.4f}]" for n, (x, y, z) in zip(names, xyz))


def _directions(az, el):
    return np.column_stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def pan_tilt_scenario(rng) -> str:
    """A random pan-tilt head (the shipped pan_tilt scenario's kind): 320 x 240 px, five targets 1.5-3.5 m
    away within pan +-75 deg and tilt 5-55 deg (so that no image needs a tilt beyond 90 deg), encoder scale errors up to 8 %, any encoder senses, the head
    tilted by up to 45 deg in the world."""
    from theograph.model import world_from_station
    from theograph.model.parameters import STATION_INDEX

    ori, tx, ty = rng.uniform(0, 360), rng.uniform(-45, 45), rng.uniform(-45, 45)
    st = np.zeros((1, 15))
    for n, v in zip(("orientation", "tilt_x", "tilt_y"), rad_from_deg([ori, tx, ty])):
        st[0, STATION_INDEX[n]] = v
    centre = rng.uniform(-2, 2, 3)
    pan = rad_from_deg(np.sort(rng.uniform(-75, 75, 5)))
    tilt = rad_from_deg(rng.uniform(5, 55, 5))
    xyz = centre + (_directions(pan, tilt) * rng.uniform(1.5, 3.5, (5, 1))) @ world_from_station(st)[0].T
    az = rng.choice(["clockwise", "counterclockwise"])
    el = rng.choice(["up", "down"])
    m = rng.uniform(-3, 3, 3)
    ecc = rng.uniform(-0.04, 0.04, 3)
    return f"""schema = "theograph.scenario/1"
name = "pan_tilt_random"
seed = {int(rng.integers(1 << 30))}
[noise]
sigma_px = 1.0
pixel_step_px = 1.0
control_sigma_m = 0.0005
[start]
given = false
[cameras.PTZ]
width_px = 320
height_px = 240
focal_px = {rng.uniform(280, 450):.1f}
cx_px = {160 + rng.uniform(-8, 8):.1f}
cy_px = {120 + rng.uniform(-8, 8):.1f}
k1 = {rng.uniform(-0.15, 0.05):.3f}
free = ["focal_px", "cx_px", "cy_px", "k1"]
[stations.HEAD]
camera = "PTZ"
azimuth_counts = "{az}"
elevation_counts = "{el}"
x_m = {centre[0]:.4f}
y_m = {centre[1]:.4f}
z_m = {centre[2]:.4f}
orientation_deg = {ori:.3f}
tilt_x_deg = {tx:.3f}
tilt_y_deg = {ty:.3f}
scale_a = {rng.uniform(-0.08, 0.08):.4f}
scale_e = {rng.uniform(-0.08, 0.08):.4f}
mount_pitch_deg = {m[0]:.3f}
mount_yaw_deg = {m[1]:.3f}
mount_roll_deg = {m[2]:.3f}
ecc_x_m = {ecc[0]:.4f}
ecc_y_m = {ecc[1]:.4f}
ecc_z_m = {ecc[2]:.4f}
free = ["x", "y", "z", "orientation", "tilt_x", "tilt_y", "scale_a", "scale_e", "mount_pitch", "mount_yaw",
        "mount_roll", "ecc_x", "ecc_y", "ecc_z"]
images = "control"
faces = ["left"]
placements = 9
[control]
points = {{ {_point_table([f"T{i + 1}" for i in range(5)], xyz)} }}
"""


def theodolite_scenario(rng) -> str:
    """A random theodolite-camera: 1280 x 1024 px, focal length 1500-4000 px, levelled, 8-12 control
    points 15-40 m away over 120 deg of azimuth, both faces."""
    n = int(rng.integers(8, 13))
    ori = rng.uniform(0, 360)
    centre = rng.uniform(-50, 50, 3) * [1, 1, 0.05]
    az = rad_from_deg(ori + rng.uniform(-60, 60, n))
    el = rad_from_deg(rng.uniform(-10, 25, n))
    xyz = centre + _directions(az, el) * rng.uniform(15, 40, (n, 1))
    m = rng.uniform(-1800, 1800, 3)
    return f"""schema = "theograph.scenario/1"
name = "theodolite_random"
seed = {int(rng.integers(1 << 30))}
[noise]
sigma_px = 0.3
control_sigma_m = 0.002
[start]
given = false
[cameras.C]
width_px = 1280
height_px = 1024
focal_px = {rng.uniform(1500, 4000):.1f}
cx_px = {640 + rng.uniform(-15, 15):.1f}
cy_px = {512 + rng.uniform(-15, 15):.1f}
k1 = {rng.uniform(-0.1, 0.1):.3f}
free = ["focal_px", "cx_px", "cy_px", "k1"]
[stations.S]
camera = "C"
x_m = {centre[0]:.4f}
y_m = {centre[1]:.4f}
z_m = {centre[2]:.4f}
orientation_deg = {ori:.3f}
mount_pitch_arcsec = {m[0]:.1f}
mount_yaw_arcsec = {m[1]:.1f}
mount_roll_arcsec = {m[2]:.1f}
free = ["x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll"]
images = "control"
faces = ["left", "right"]
placements = 5
[control]
points = {{ {_point_table([f"P{i + 1}" for i in range(n)], xyz)} }}
"""


def _simulate(make, rng, directory: Path):
    """Draw scenarios until one can be simulated (a random target may fall where no image can see it at
    its planned place); returns the two simulations (no starting values; starts near the truth)."""
    while True:
        text = make(rng)
        sims = []
        try:
            for label, scenario in (("computed", text), ("near_truth", text.replace("given = false", NEAR_TRUTH))):
                path = directory / f"{label}.toml"
                path.write_text(scenario)
                sims.append((label, simulate(load_scenario(path), directory / label)))
            return sims
        except TheographError:
            continue


def trial(sims) -> dict:
    """Calibrate both simulations of :func:`_simulate`."""
    out = {}
    for label, sim in sims:
        try:
            solved = solve_project(load_project(sim.project), covariance="none", on_deficiency="report")
            out[label] = solved.result.cost if solved.result.converged else f"not converged: {solved.result.reason}"
            if label == "computed":
                out["restarts"] = len(solved.data["starting_values"]["restarts"])
        except TheographError as exc:
            out[label] = f"{type(exc).__name__}: {exc}"
    a, b = out["computed"], out["near_truth"]
    out["success"] = isinstance(a, float) and isinstance(b, float) and abs(a - b) <= 1e-6 * max(b, 1e-12)
    return out


def main(trials: int = 100, seed: int = 0, verbose: bool = True) -> dict:
    rng = np.random.default_rng(seed)
    summary = {}
    for kind, make in (("pan-tilt", pan_tilt_scenario), ("theodolite", theodolite_scenario)):
        rows = []
        t0 = time.perf_counter()
        for i in range(trials):
            with tempfile.TemporaryDirectory() as tmp:
                r = trial(_simulate(make, rng, Path(tmp)))
            rows.append(r)
            if verbose and not r["success"]:
                print(f"{kind} trial {i}: computed start {r['computed']!r}, near-truth start {r['near_truth']!r}")
        ok = sum(r["success"] for r in rows)
        summary[kind] = {"trials": trials, "success": ok, "restarted": sum(bool(r.get("restarts")) for r in rows),
                         "seconds_per_trial": (time.perf_counter() - t0) / max(trials, 1), "rows": rows}
        if verbose:
            print(f"{kind}: {ok} of {trials} reached the minimum of the near-truth start "
                  f"({summary[kind]['restarted']} after a restart)")
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=100, help="random scenarios per instrument type (default 100)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    main(args.trials, args.seed)
