"""What each kind of observation adds to the joint example: sigmas with all of them, and without each one.

The shipped project ``theograph/data/joint`` (two theodolite-cameras; images, two-face sightings, slope
distances, direction sets, zenith angles, a GNSS baseline and a laboratory prior on camera C1) is solved once
with everything and once without each observation entry; the table gives the a-priori standard deviations of
a few parameters that show what each kind determines.  Run: ``python examples/joint_contributions.py``
(prints the markdown table that docs/joint.md shows).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
from pathlib import Path

from theograph.errors import TheographError
from theograph.project import load_project
from theograph.project.run import solve_project
from theograph.units import arcsec_from_rad, mm_from_m

PROJECT = Path(str(importlib.resources.files("theograph") / "data" / "joint" / "project.toml"))
#: (column title, parameter label, unit shown): what the table reports.
COLUMNS = (
    ("S1 orientation", "S1.orientation", "arcsec"),
    ("S1 collimation", "S1.collimation", "arcsec"),
    ("S1 trunnion tilt", "S1.trunnion_tilt", "arcsec"),
    ("S1/C1 mount yaw", "S1/C1.mount_yaw", "arcsec"),
    ("C1 focal", "C1.focal_px", "px"),
    ("C1 cx", "C1.cx_px", "px"),
    ("S2 z", "S2.z", "mm"),
    ("tie points", "tie", "mm"),
    ("redundancy", "dof", ""),
)
_SCALE = {"arcsec": float(arcsec_from_rad(1.0)), "mm": float(mm_from_m(1.0)), "px": 1.0, "": 1.0}


def sigmas(project) -> dict[str, float]:
    """The sigmas of :data:`COLUMNS` for one solve (NaN where undetermined); 'tie' is the RMS of the tie
    points' 3-D sigmas."""
    solved = solve_project(project, on_deficiency="report")
    res = solved.result
    out = {}
    for _, label, unit in COLUMNS:
        if label == "dof":
            out[label] = float(res.dof)
        elif label == "tie":
            s3 = [math.sqrt(sum(res.sigma(f"{p}.{c}") ** 2 for c in "xyz")) for p in solved.built.tie_points]
            out[label] = math.sqrt(sum(s * s for s in s3) / len(s3)) * _SCALE[unit]
        else:
            out[label] = (res.sigma(label) if label not in res.undetermined else math.nan) * _SCALE[unit]
    return out


def table(path: Path = PROJECT) -> str:
    project = load_project(path)
    rows = [("all observations", sigmas(project))]
    for o in project.observations:
        rest = [x for x in project.observations if x is not o]
        try:
            rows.append((f"without {o.name} ({o.kind})", sigmas(dataclasses.replace(project, observations=rest))))
        except TheographError as exc:  # e.g. without the images nothing determines the cameras
            rows.append((f"without {o.name} ({o.kind})", {"error": str(exc).splitlines()[0]}))
    head = "| solve | " + " | ".join(f"{t} ({u.replace('arcsec', '″')})" if u else t for t, _, u in COLUMNS) + " |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 1)]
    for name, s in rows:
        if "error" in s:
            lines.append(f"| {name} | not solvable: {s['error']} |" + " |" * (len(COLUMNS) - 1))
            continue
        lines.append(f"| {name} | " + " | ".join("undetermined" if math.isnan(s[label]) else
                                                 f"{s[label]:.0f}" if label == "dof" else f"{s[label]:.3g}"
                                                 for _, label, _ in COLUMNS) + " |")
    return "\n".join(lines)


def main() -> str:
    text = table()
    print(text)
    return text


if __name__ == "__main__":
    main()
