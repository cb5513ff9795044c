"""Lab then field: calibrate the camera's intrinsics with a collimator on a two-axis turntable, save the
result, and use it as a prior in a field calibration of the same camera on a theodolite.

1. Lab (document 001, rigorous): a collimator star imaged over a 13 x 11 grid of turntable pointings that
   fills the sensor (0.05 px centroids, 1" turntable).  Estimated: principal distance, principal point,
   radial distortion k1, the turntable zeros, the collimator's elevation and the camera's yaw and roll on
   the turntable.  Saved with its covariance (``lab_result.json``).
2. Field (the single-station scenario of document 000's kind): the camera on a theodolite images nine
   surveyed control points at 100 m in both faces.  Solved twice: without a prior, and with the lab
   intrinsics as a joint Gaussian prior (full covariance, read back from the saved file).

A long lens (6000 px on a 1280 px sensor, 12 deg field) barely separates a principal-point shift from a
camera rotation: in the field alone cx and mount_yaw (cy and mount_pitch) are almost fully correlated.
The lab prior breaks that near-degeneracy.  Run: ``python examples/lab_then_field.py``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from theograph.factors.projection import ProjectionFactors

from theograph.documents.doc001.rigorous import (
    LabSettings,
    lab_prior,
    simulate_lab_readings,
    solve_lab,
)
from theograph.graph import Problem
from theograph.model import camera_parameters
from theograph.model.parameters import MOUNT_NAMES, split_theodolite_camera, theodolite_camera_parameters
from theograph.simulate.single_station import DEFAULT_CAMERA, single_station
from theograph.solver import SolverSettings, solve
from theograph.units import arcsec_from_rad, rad_from_arcsec

PIXEL_PITCH_M = 5.5e-6
IMAGE_SIZE_PX = (1280, 1024)
LAB_TURNTABLE = {"orientation": 0.012, "index_error": -0.003, "tilt_x": 4e-4, "mount_yaw": 0.004,
                 "mount_roll": -0.006}
STATION_FREE = ("x", "y", "z", "orientation", "mount_pitch", "mount_yaw", "mount_roll")
CAMERA_FREE = ("focal_px", "cx_px", "cy_px", "k1")


def lab_calibration(seed: int = 1):
    """Simulate and solve the lab; returns the :class:`~theograph.documents.doc001.rigorous.LabCalibration`."""
    camera = camera_parameters(dict(DEFAULT_CAMERA))
    turntable, mount = split_theodolite_camera(theodolite_camera_parameters(LAB_TURNTABLE))
    readings = simulate_lab_readings(camera, turntable, mount, axes="two", n_a=13, n_e=11, image_size_px=IMAGE_SIZE_PX,
                                     sigma_px=0.05, reading_sigma_rad=float(rad_from_arcsec(1.0)),
                                     pixel_pitch_m=PIXEL_PITCH_M, seed=seed)
    # the nominal lens: 33 mm on 5.5 um pixels; the start values of the zeros come from the readings
    return solve_lab(readings, LabSettings(axes="two", distortion_terms=("k1",), on_deficiency="raise"),
                     focal_px=0.033 / PIXEL_PITCH_M)


def field_problem(scenario, prior=None) -> Problem:
    """The single-station field calibration (rough start values), optionally with the lab prior family."""
    problem = Problem()
    station = scenario.station.copy().fix(*scenario.station.names).free(*[n for n in STATION_FREE
                                                                          if n not in MOUNT_NAMES])
    mount = scenario.mount.copy().fix(*scenario.mount.names).free(*[n for n in STATION_FREE if n in MOUNT_NAMES])
    camera = scenario.camera.copy().fix(*scenario.camera.names).free(*CAMERA_FREE)
    for name, offset in (("x", 0.08), ("y", -0.05), ("z", 0.1), ("orientation", 3e-3), ("mount_pitch", -5e-3),
                         ("mount_yaw", 8e-3), ("mount_roll", 4e-3)):
        ps = mount if name in MOUNT_NAMES else station
        ps[name] = ps[name] + offset
    camera["focal_px"] = 0.97 * camera["focal_px"]
    camera["cx_px"], camera["cy_px"], camera["k1"] = scenario.width / 2, scenario.height / 2, 0.0
    problem.add_station("S1", station)
    problem.add_mount("S1", "C1", mount)
    problem.add_camera("C1", camera)
    for name, p in zip(scenario.point_names, scenario.points):
        problem.add_point(name, p, fixed=True)
    problem.add_family(ProjectionFactors("S1", "C1", [scenario.point_names[j] for j in scenario.point],
                                         scenario.a, scenario.e, scenario.uv, scenario.sigma_px))
    if prior is not None:
        problem.add_family(prior)
    return problem


def _table(result, truth):
    return {lab: (result.estimate(lab), result.sigma(lab), t) for lab, t in truth.items()}


def _correlation(result, a, b):
    labels, c = result.joint_covariance(["S1", "S1/C1", "C1"])
    i, j = labels.index(a), labels.index(b)
    return float(c[i, j] / np.sqrt(c[i, i] * c[j, j]))


def main(seed: int = 3, out_dir=None, verbose: bool = True) -> dict:
    """Run both stages; returns the numbers (sigmas in internal units: rad, m, px)."""
    lab = lab_calibration(seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(out_dir or tmp) / "lab_result.json"
        lab.save(path)
        prior = lab_prior(path, "C1", parameters=CAMERA_FREE)  # read back from the file, as a later job would
    scenario = single_station(seed=seed, face_right=True)
    truth = {**{f"S1.{n}": scenario.station[n] for n in STATION_FREE if n not in MOUNT_NAMES},
             **{f"S1/C1.{n}": scenario.mount[n] for n in STATION_FREE if n in MOUNT_NAMES},
             **{f"C1.{n}": scenario.camera[n] for n in CAMERA_FREE}}
    settings = SolverSettings(covariance="all")
    without = solve(field_problem(scenario), settings)
    with_prior = solve(field_problem(scenario, prior), settings)
    t0, t1 = _table(without, truth), _table(with_prior, truth)
    ratio = {lab_: t0[lab_][1] / t1[lab_][1] for lab_ in truth}
    corr = {pair: (_correlation(without, *pair), _correlation(with_prior, *pair))
            for pair in (("C1.cx_px", "S1/C1.mount_yaw"), ("C1.cy_px", "S1/C1.mount_pitch"))}
    lab_truth = {f"camera.{n}": scenario.camera[n] for n in CAMERA_FREE}
    lab_rows = {k: (lab.result.estimate(k), lab.result.sigma(k), t) for k, t in lab_truth.items()}
    out = {"lab": lab, "lab_rows": lab_rows, "lab_intrinsics_mm": lab.intrinsics_mm(),
           "without": without, "with_prior": with_prior, "rows_without": t0, "rows_with": t1,
           "sigma_ratio": ratio, "correlation": corr,
           "max_normalised_error": max(abs(e - t) / s for e, s, t in [*t0.values(), *t1.values(),
                                                                       *lab_rows.values()])}
    if verbose:
        _print(out)
    return out


def _fmt(label, value):
    return f"{arcsec_from_rad(value):12.2f}\"" if label.rpartition(".")[2] in ("orientation", "mount_pitch",
                                                                                "mount_yaw", "mount_roll") else f"{value:13.5f}"


def _print(out):
    lab = out["lab"]
    print(f"lab: {len(lab.result.residuals[0].raw)} star images, sigma0 = {lab.result.sigma0:.3f}, "
          f"{lab.result.observability.text()}")
    for k, (e, s, t) in out["lab_rows"].items():
        print(f"  {k:<16} {e:13.5f} +- {s:.5f}   (truth {t:.5f})")
    mm = out["lab_intrinsics_mm"]
    print("  " + ", ".join(f"{k} = {v:.5f} +- {s:.5f} mm" for k, (v, s) in mm.items()))
    print("\nfield: sigma without lab prior | with lab prior | ratio")
    for lab_, (e0, s0, t) in out["rows_without"].items():
        _, s1, _ = out["rows_with"][lab_]
        print(f"  {lab_:<16} {_fmt(lab_, s0)} | {_fmt(lab_, s1)} | {out['sigma_ratio'][lab_]:7.1f}x")
    for (a, b), (c0, c1) in out["correlation"].items():
        print(f"  correlation {a} / {b}: {c0:+.4f} without, {c1:+.4f} with the lab prior")


if __name__ == "__main__":
    res = main()
    if not np.isfinite(res["max_normalised_error"]):
        raise SystemExit(1)
