"""Is a converged calibration physically plausible?  A least-squares solve that converges may still have
stopped in a local minimum far from the instrument's truth; these checks catch the usual signs of one.

- a principal point off the sensor;
- a camera's projection centre further from the rotation centre than a tenth of the station's shortest line
  of sight (the eccentricity of a camera on a theodolite or pan-tilt head is centimetres);
- a focal length that is not positive (a mirror-image solution) or moved by more than a factor of two from its
  start;
- an encoder scale error beyond 30 % (a wrong encoder sense absorbed into the scale);
- sigma0 above 3 (the residuals three times the stated noise: a wrong minimum, or a model error).
"""

from __future__ import annotations

import numpy as np

from theograph.model.parameters import INTRINSIC_INDEX

SIGMA0_LIMIT = 3.0
SIGMA0_REASON = "sigma0 = "  # how the sigma0 reason begins: the global test reports it too
SCALE_LIMIT = 0.3
FOCAL_FACTOR = 2.0
ECC_FRACTION = 0.1


def _shortest_sights(problem) -> dict[str, float]:
    """Station -> the shortest distance (m) from its rotation centre to a point it observes."""
    out: dict[str, float] = {}
    points = {v.name: problem.value(v)[:3] for v in problem.variables if v.kind == "point"}
    for fam in problem.families:
        roles = {r for r, _ in getattr(fam, "roles", ())}
        if not {"station", "point"} <= roles:
            continue
        stations, pts = fam.role_names(problem, "station"), fam.role_names(problem, "point")
        if stations is None or pts is None:
            continue
        for s, p in set(zip(stations, pts)):
            if p in points:
                d = float(np.linalg.norm(points[p] - problem.value(s)[:3]))
                out[s] = min(out.get(s, np.inf), d)
    return out


def implausible(problem, result, cameras: dict, starts: dict) -> list[str]:
    """Reasons (words) why the solution of ``problem`` looks like a wrong minimum; empty when none.
    ``cameras``: camera -> (width_px, height_px) (None where unknown); ``starts``: camera -> starting
    focal length (px)."""
    reasons = []
    values = {v.name: (v, problem.value(v)) for v in problem.variables}
    for c, (w, h) in cameras.items():
        if c not in values:
            continue
        vec = values[c][1]
        cx, cy = vec[INTRINSIC_INDEX["cx_px"]], vec[INTRINSIC_INDEX["cy_px"]]
        if w is not None and h is not None and not (0.0 <= cx <= w and 0.0 <= cy <= h):
            reasons.append(f"the principal point of {c} ({cx:.1f}, {cy:.1f}) px is off its {w} x {h} px sensor")
        f0, f = starts.get(c), vec[INTRINSIC_INDEX["focal_px"]]
        if f <= 0:
            reasons.append(f"the focal length of {c} is {f:.1f} px: a mirror image of the solution")
        elif f0 and not (f0 / FOCAL_FACTOR <= f <= f0 * FOCAL_FACTOR):
            reasons.append(f"the focal length of {c} moved from {f0:.1f} px to {f:.1f} px")
    shortest = _shortest_sights(problem)
    for v, vec in values.values():
        if v.kind == "station":
            for n in ("scale_a", "scale_e"):
                x = vec[v.params.index(n)]
                if abs(x) > SCALE_LIMIT:
                    reasons.append(f"the {'azimuth' if n == 'scale_a' else 'elevation'} encoder of {v.name} has a "
                                   f"scale error of {100 * x:.0f} % (a reading counting the other way?)")
        if v.kind != "mount":
            continue
        s = v.name.partition("/")[0]
        ecc = float(np.linalg.norm(vec[3:6]))
        if s in shortest and ecc > ECC_FRACTION * shortest[s]:
            reasons.append(f"the projection centre of {v.name} is {ecc:.3f} m from the rotation centre, beyond a "
                           f"tenth of the station's shortest line of sight ({shortest[s]:.2f} m)")
    if result.dof > 0 and result.sigma0 > SIGMA0_LIMIT:
        reasons.append(f"{SIGMA0_REASON}{result.sigma0:.3g} (the residuals are {result.sigma0:.3g} times the stated "
                       "noise)")
    return reasons
