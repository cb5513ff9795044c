"""Coded targets: images of a ChArUco board, named in a project file and calibrated without any manual point
identification.

1. Render five 640 x 480 images of a 7 x 5 ChArUco board (40 mm squares) from cameras half a metre away, tilted
   20-40 degrees, at known poses (:mod:`theograph.simulate.coded_images`).
2. Write a project whose ``coded-image`` entry names the image files and the board: reading it detects the 24
   chessboard corners in every image.  Four board corners are control points (0.1 mm) at their board
   coordinates, which give the network its datum and scale; the camera's focal length is estimated.
3. Calibrate through the API (``load_project`` and ``solve_project``) and compare the image poses, the other
   20 corners and the focal length with the truth, each error against its estimated sigma.

Run: ``python examples/coded_targets.py [--out DIR]`` (default: a temporary folder).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.project.truth import truth_errors
from theograph.simulate.coded_images import charuco_scene, write_coded_project
from theograph.units import mm_from_m

CONTROL = ("C0", "C5", "C18", "C23")  # the four outer corners of the 6 x 4 inner-corner grid


def calibrate(out: Path, seed: int = 0, n_images: int = 5) -> dict:
    scene = charuco_scene(seed, n_images)
    # the solver starts from a focal length 3 % off
    project_file = write_coded_project(scene, out, control=CONTROL, sigma_px=0.1, free=("focal_px",),
                                       focal_start_px=1.03 * scene.camera["focal_px"])
    solved = solve_project(load_project(project_file))
    truth = json.loads((out / "truth.json").read_text())
    errors = [e for e in truth_errors(solved.data, truth) if e.label.split(".")[0] not in CONTROL]
    by = lambda *suffix: [e for e in errors if e.label.endswith(suffix)]  # noqa: E731
    points = [e for e in by(".x", ".y", ".z") if e.label.split(".")[0] not in scene.poses]
    return {"converged": solved.result.converged, "sigma0": float(solved.result.sigma0),
            "rows": int(sum(len(o) for o in solved.project.observations)),
            "max_normalised_error": max(e.ratio for e in errors),
            "point_error_mm": float(mm_from_m(np.sqrt(np.mean([e.error**2 for e in points])))),
            "focal_error_px": next(e.error for e in errors if e.label == "K1.focal_px"),
            "focal_sigma_px": next(e.sigma for e in errors if e.label == "K1.focal_px"),
            "errors": errors}


def main(out: Path | None = None, verbose: bool = True, seed: int = 0, n_images: int = 5) -> dict:
    if out is None:
        with tempfile.TemporaryDirectory() as tmp:
            r = calibrate(Path(tmp), seed, n_images)
    else:
        r = calibrate(Path(out), seed, n_images)
    if verbose:
        print(f"{n_images} images, {r['rows']} coded points detected: "
              f"{'converged' if r['converged'] else 'NOT converged'}, sigma0 {r['sigma0']:.2f}")
        print(f"board corners (not control): rms error {r['point_error_mm']:.3f} mm; focal length error "
              f"{r['focal_error_px']:+.2f} px (sigma {r['focal_sigma_px']:.2f} px)")
        print(f"largest |error| / sigma over {len(r['errors'])} estimates (poses, corners, focal): "
              f"{r['max_normalised_error']:.2f}")
    return r


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for the project (default: a temporary one)")
    main(parser.parse_args().out)
