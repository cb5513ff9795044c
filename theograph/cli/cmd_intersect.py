"""``theograph intersect PROJECT --calibration RESULT --out DIR``: targets, epoch by epoch, from calibrated
stations (see theograph/project/intersection.py and docs/intersection.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from theograph.cli import (
    EXIT_UNSOLVED,
    HelpFormatter,
    add_output_options,
    command,
    emit_json,
    output_directory,
    progress_for,
    say,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "intersect", help="intersect targets (per epoch) with calibrated stations, with covariances",
        formatter_class=HelpFormatter,
        description="Intersect the project's role = \"intersection\" image and sighting observations with the\n"
                    "stations and cameras of a calibration result (theograph calibrate), one target-epoch at a\n"
                    "time but all of them in one batched computation.  A target-epoch is one target at one\n"
                    "epoch: the text after the last '@' of an image name (S1@0001, S2@0001) or of a point\n"
                    "name (T1@0001) is the epoch; names without '@' are static targets.  Each target-epoch\n"
                    "needs two different stations; those seen by one station only are reported, not guessed.\n"
                    "Writes DIR/intersection.json (a result file with an 'intersection' section),\n"
                    "DIR/intersection.csv (x, y, z, sigmas; longitude/latitude/height or the project CRS's\n"
                    "coordinates when the project has a [frame]) and DIR/intersection_residuals.csv.",
        epilog="exit codes: 0 every target-epoch intersected, 2 invalid input (the message names file, line\n"
               "            and field), 3 some target-epoch(s) could not be intersected (the others are\n"
               "            written; --allow-unresolved makes that 0) or none could\n"
               "examples:\n"
               "  theograph intersect sim/project.toml --calibration sim/results/calibration.json --out sim/ix\n"
               "  theograph intersect project.toml --calibration calibration.json --out ix \\\n"
               "      --calibration-uncertainty neglect --json")
    p.add_argument("project", type=Path, help="project file (.toml) with role = \"intersection\" observation files")
    p.add_argument("--calibration", type=Path, required=True,
                   help="result file of the calibration (theograph calibrate's calibration.json)")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--calibration-uncertainty", choices=("neglect", "propagate"), default="propagate",
                   help="add the calibration's own uncertainty to the targets' covariances (propagate, the "
                        "default) or report the measurement noise only (neglect)")
    p.add_argument("--calibration-covariance", choices=("joint", "blocks"), default="joint",
                   help="joint (default): with the cross-covariances between stations and cameras, rebuilt "
                        "from the calibration's project when the file holds only per-variable blocks; "
                        "blocks: the file's per-variable blocks only (cross-covariances taken as zero)")
    p.add_argument("--epochs", choices=("auto", "none"), default="auto",
                   help="auto (default): epochs from '@' in image or point names; none: every point static")
    p.add_argument("--allow-unresolved", action="store_true",
                   help="exit with 0 even when some target-epochs could not be intersected (still reported)")
    p.add_argument("--rows", type=int, default=60, help="target-epochs printed (default 60; the files hold all)")
    add_output_options(p)
    p.set_defaults(func=run)


def _summary(ix, files) -> dict:
    sec = ix.document["intersection"]
    return {"ok": ix.ok, "project": str(ix.project.path), "calibration": sec["calibration"],
            "epochs": sec["epochs"]["mode"], "statistics": sec["statistics"],
            "target_epochs": {t["name"]: {"target": t["target"], "epoch": t["epoch"], "stations": t["stations"],
                                          "xyz_m": t["xyz_m"], "sigma_m": t["sigma_m"],
                                          "sigma_measurement_m": t["sigma_measurement_m"], "chi2": t["chi2"],
                                          "dof": t["dof"], "converged": t["converged"]}
                              for t in sec["targets"]},
            "unresolved": sec["unresolved"], "notes": sec["notes"], "files": [str(f) for f in files]}


def run(args):
    from theograph.errors import InputError
    from theograph.project import load_project
    from theograph.project.intersection import format_intersection, intersect_project, write_outputs

    if args.rows < 0:
        raise InputError(f"--rows must be >= 0, got {args.rows}")
    output_directory(args.out, create=False)
    progress = progress_for(args)
    progress(f"loading {args.project}")
    project = load_project(args.project)
    progress(f"calibration {args.calibration}")
    ix = intersect_project(project, args.calibration, uncertainty=args.calibration_uncertainty,
                           covariance=args.calibration_covariance, epochs=args.epochs, progress=progress)
    files = write_outputs(ix, args.out)
    progress(f"wrote {', '.join(str(f) for f in files)}")
    for n in ix.notes:
        progress(f"note: {n}")
    problems = []
    if ix.unresolved:
        problems.append(f"{len(ix.unresolved)} target-epoch(s) could not be intersected: "
                        + "; ".join(u.text() for u in ix.unresolved[:3])
                        + ("; ..." if len(ix.unresolved) > 3 else ""))
    nc = int((~ix.converged).sum())
    if nc:
        problems.append(f"{nc} target-epoch(s) did not converge")
    code = EXIT_UNSOLVED if problems and not (args.allow_unresolved and not nc) else 0
    if args.json:
        s = _summary(ix, files)
        if code:
            s.update({"ok": False, "exit_code": code, "error": "; ".join(problems)})
        emit_json(s)
    else:
        say(args, format_intersection(ix, max_rows=args.rows))
        say(args, "")
        for f in files:
            say(args, f"wrote: {f}")
        say(args, "next: " + command("theograph", "report", files[0]))
    if code:
        sys.stderr.write(f"theograph: error: {'; '.join(problems)}; the {len(ix.targets)} others are in "
                         f"{files[0]}\n")
    return code
