"""Estimates against a simulation's truth (``truth.json``, schema ``theograph.truth/1``): the error of every
estimated value over its standard deviation, what a simulation study reports."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError
from theograph.files.reading import read_input_json
from theograph.units import quantity_text, wrap_pi

SCHEMA = "theograph.truth/1"


@dataclass(frozen=True)
class TruthError:
    """One estimated value: ``label`` ('S1.orientation', 'T3.x'), ``unit``, ``estimate``, ``truth``,
    ``error`` = estimate - truth (angles wrapped), ``sigma`` and ``ratio`` = |error| / sigma."""

    label: str
    unit: str
    estimate: float
    truth: float
    error: float
    sigma: float

    @property
    def ratio(self) -> float:
        return abs(self.error) / self.sigma if self.sigma > 0 else math.inf


def read_truth(path) -> dict:
    path = Path(path)
    data = read_input_json(path)
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise FileFormatError(f"expected schema {SCHEMA!r}, got {data.get('schema') if isinstance(data, dict) else data!r}",
                              path=str(path), field="schema")
    return data


def in_free_datum(result: dict, truth: dict) -> dict:
    """The truth moved into a free network's frame (``result["datum"]["type"] == "free"``): the rigid motion
    (with scale where the datum removed it) that fits the truth's points onto the estimated ones, applied to
    the points, the stations' positions and orientations and the free images' poses; the truth itself for
    any other datum.  (A free network's estimates are in the frame its inner constraints chose.)"""
    datum = result.get("datum") or {}
    if datum.get("type") != "free":
        return truth
    from theograph.model.free_camera import POSE_NAMES, pose_matrices, pose_vector
    from theograph.starting.bundle import similarity_3d

    names = [n for n, p in (result.get("points") or {}).items() if not p.get("fixed") and n in (truth.get("points") or {})]
    if len(names) < 3:
        return truth
    s, R, t = similarity_3d(np.array([truth["points"][n]["xyz_m"] for n in names]),
                            np.array([result["points"][n]["xyz_m"] for n in names]),
                            scale="scale" in datum.get("text", ""))
    out = {**truth, "points": {n: {**p, "xyz_m": (s * R @ np.array(p["xyz_m"]) + t).tolist()}
                               for n, p in truth["points"].items()}}
    stations = {}
    for n, st in (truth.get("stations") or {}).items():
        par = dict(st["parameters"])
        xyz = s * R @ np.array([par["x"], par["y"], par["z"]]) + t
        par.update(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
        # a levelled station turns about z only: its orientation (clockwise) by minus the turn about z
        par["orientation"] = float(par["orientation"] - np.arctan2(R[1, 0], R[0, 0]))
        stations[n] = {**st, "parameters": par}
    out["stations"] = stations
    poses = {}
    for n, ps in (truth.get("poses") or {}).items():
        R_wc, c = pose_matrices(np.array([ps["parameters"][k] for k in POSE_NAMES]))
        poses[n] = {"parameters": dict(zip(POSE_NAMES, pose_vector(R @ R_wc, s * R @ c + t).tolist()))}
    out["poses"] = poses
    return out


def truth_errors(result: dict, truth: dict) -> list[TruthError]:
    """Every value the result estimated (with a finite sigma) that the truth knows, worst ratio first (a free
    network's against the truth in its frame, :func:`in_free_datum`)."""
    truth = in_free_datum(result, truth)
    out = []
    for section in ("stations", "mounts", "cameras", "poses"):
        for name, entry in (result.get(section) or {}).items():
            known = ((truth.get(section) or {}).get(name) or {}).get("parameters") or {}
            if section == "poses":
                known = _pose_angles(known)
                # a rotation vector's components are no angles to subtract: the pose's omega, phi, kappa are
                params = {**{k: p for k, p in entry["parameters"].items() if k in ("x", "y", "z")},
                          **(entry.get("omega_phi_kappa") or {})}
            else:
                params = entry["parameters"]
            for pname, p in params.items():
                if pname in known and p.get("state") != "fixed" and p.get("sigma"):
                    out.append(_error(f"{name}.{pname}", p["unit"], p["value"], known[pname], p["sigma"]))
    for name, entry in (result.get("points") or {}).items():
        known = (truth.get("points") or {}).get(name)
        if known is None or entry.get("fixed") or entry.get("cov_m2") is None:
            continue
        for k, axis in enumerate("xyz"):
            s = entry["sigma_m"][k]
            if s:
                out.append(_error(f"{name}.{axis}", "m", entry["xyz_m"][k], known["xyz_m"][k], s))
    cov = result.get("covariance") or {}
    for name, entry in (result.get("vectors") or {}).items():
        known = (truth.get("vectors") or {}).get(name)
        if known is None or name not in cov:
            continue
        labels, m = cov[name]["labels"], cov[name]["matrix"]
        for i, lab in enumerate(labels):
            k = list(entry["labels"]).index(lab)
            unit = "rad" if lab.endswith("orientation") else ""
            if m[i][i]:
                out.append(_error(lab, unit, entry["values"][k], known["values"][k], math.sqrt(m[i][i])))
    return sorted(out, key=lambda e: -e.ratio)


def _pose_angles(known: dict) -> dict:
    """A truth pose's parameters (x, y, z m, rotation vector rad) with its omega, phi, kappa (rad) added."""
    from theograph.model.free_camera import POSE_NAMES, opk_from_pose

    if not all(k in known for k in POSE_NAMES):
        return known
    omega, phi, kappa, _ = opk_from_pose(np.array([known[k] for k in POSE_NAMES], float))
    return {**known, "omega": float(omega), "phi": float(phi), "kappa": float(kappa)}


def _error(label, unit, est, true, sigma) -> TruthError:
    err = float(wrap_pi(est - true)) if unit == "rad" else float(est - true)
    return TruthError(label, unit, float(est), float(true), err, float(sigma))


def format_truth(errors: list[TruthError], source: str, worst: int = 5) -> str:
    if not errors:
        return f"Against the truth ({source}): no estimated value is in the truth file"
    ratios = np.array([e.ratio for e in errors])
    lines = [f"Against the truth ({source}): {len(errors)} estimated values, |error|/sigma: max "
             f"{ratios.max():.2f} ({errors[0].label}), RMS {math.sqrt(float(np.mean(ratios ** 2))):.2f}; "
             f"{int(np.sum(ratios > 3))} above 3"]
    for e in errors[:worst]:
        err, sig = quantity_text(e.error, e.unit, signed=True), quantity_text(e.sigma, e.unit)
        lines.append(f"  {e.label:24s} error {err:>11}  sigma {sig:>10}  ratio {e.ratio:5.2f}")
    return "\n".join(lines)
