"""Comparing a theograph adjustment of a Gama network with Gama's own results.

Points, orientation shifts and observations are matched by identity (point id; stand point and the set's
place among that point's sets; kind, ends and component), never by position in the lists.  Whatever one
side has and the other lacks is a difference, and so is a different number of degrees of freedom.

Gama prints the covariance matrix of a network whose axes and angles have opposite handedness (``axes-xy``
'en', 'nw', 'se', 'ws' with left-handed angles, or the others with right-handed ones) for the frame it
adjusts in, with y reflected: the y rows and columns have the opposite sign.  The comparison reflects ours
the same way before comparing and says so in its notes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from theograph.gama.build import GamaAdjustment
from theograph.gama.results import GamaResult
from theograph.units import cc_from_rad, mm_from_m, rad_from_gon, wrap_pi

SIGMA0_RELATIVE = 1e-3  # default tolerance of the a-posteriori sigma, relative to Gama's


@dataclass
class Comparison:
    """Largest differences theograph - Gama: coordinates and their standard deviations (mm), residuals of
    lengths (mm) and angles (cc), orientation shifts (cc), covariance entries (relative to the largest
    variance, in Gama's sign convention), a-posteriori sigma (sigma-apr units, ours / Gama's).
    ``differences``: what one side has and the other lacks (points, coordinates, orientation shifts,
    observations); ``notes``: conventions the comparison had to bridge."""

    name: str
    dof: tuple[int, int]
    coordinates_mm: float = 0.0
    sigma_mm: float = 0.0
    covariance_rel: float = 0.0
    residual_mm: float = 0.0
    residual_cc: float = 0.0
    orientation_cc: float = 0.0
    sigma0: tuple[float, float] = (0.0, 0.0)
    redundancy: float = 0.0
    differences: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def sigma0_diff(self) -> float:
        return abs(self.sigma0[0] - self.sigma0[1])

    @property
    def sigma0_rel(self) -> float:
        """|s0 ours - s0 Gama| / s0 Gama (0 where both are 0)."""
        return self.sigma0_diff / abs(self.sigma0[1]) if self.sigma0[1] else (0.0 if not self.sigma0_diff else math.inf)

    def ok(self, mm: float = 0.01, cc: float = 0.01, sigma0_rel: float = SIGMA0_RELATIVE) -> bool:
        return (not self.differences and self.dof[0] == self.dof[1] and self.coordinates_mm <= mm
                and self.sigma_mm <= mm and self.residual_mm <= mm and self.residual_cc <= cc
                and self.orientation_cc <= cc and self.sigma0_rel <= sigma0_rel)

    def row(self) -> str:
        return (f"{self.name:42s} dof {self.dof[0]:>3}/{self.dof[1]:<3} xyz {self.coordinates_mm:9.2e} mm  "
                f"sigma {self.sigma_mm:9.2e} mm  v {self.residual_mm:9.2e} mm {self.residual_cc:9.2e} cc  "
                f"ori {self.orientation_cc:9.2e} cc  s0 {self.sigma0[0]:.8g}/{self.sigma0[1]:.8g}  "
                f"{'OK' if self.ok() else 'DIFFERS'}"
                + (f"  ({len(self.differences)} difference(s))" if self.differences else ""))


def _numbered(stations) -> list[tuple[str, int]]:
    """(stand point, how many sets of that point came before) for each set in order."""
    seen: dict = {}
    out = []
    for s in stations:
        out.append((s, seen.get(s, 0)))
        seen[s] = seen.get(s, 0) + 1
    return out


def _coordinates(cmp: Comparison, ours: dict, ref: GamaResult) -> None:
    d = 0.0
    for pid in sorted(set(ours) | set(ref.adjusted)):
        if pid not in ours:
            cmp.differences.append(f"point {pid} is adjusted by Gama but not by theograph")
            continue
        if pid not in ref.adjusted:
            cmp.differences.append(f"point {pid} is adjusted by theograph but not in Gama's result")
            continue
        for ax in sorted(set(ours[pid]) | set(ref.adjusted[pid])):
            if ax not in ours[pid] or ax not in ref.adjusted[pid]:
                who = "Gama" if ax in ref.adjusted[pid] else "theograph"
                cmp.differences.append(f"coordinate {pid}.{ax} is adjusted only by {who}")
                continue
            d = max(d, float(mm_from_m(abs(ours[pid][ax] - ref.adjusted[pid][ax]))))
    cmp.coordinates_mm = d


def _covariance(cmp: Comparison, adj: GamaAdjustment, ref: GamaResult, ours_coords: dict,
                orientation_keys: set) -> None:
    if not ref.cov_labels or ref.cov is None:
        return
    keep = [i for i, lab in enumerate(ref.cov_labels)
            if (lab[1] == "orientation" and (lab[0], lab[2]) in orientation_keys)
            or (lab[1] != "orientation" and lab[1] in ours_coords.get(lab[0], {}))]
    if not keep:
        return
    labels = [ref.cov_labels[i] for i in keep]
    R = ref.cov[np.ix_(keep, keep)]
    C = adj.covariance(labels)
    coord = [i for i, lab in enumerate(labels) if lab[1] != "orientation"]
    if coord:
        cmp.sigma_mm = float(np.max(np.abs(np.sqrt(np.diag(C)[coord]) - np.sqrt(np.diag(R)[coord]))))
    big = max(float(np.max(np.abs(np.diag(R)))), 1e-300)
    axes = adj.gp.axes
    if axes.right_handed != (axes.sense < 0):
        d = np.array([-1.0 if lab[1] == "y" else 1.0 for lab in labels])
        flipped = C * d[:, None] * d[None, :]
        if np.any(flipped != C):
            cmp.notes.append(f"Gama prints the covariances of axes-xy '{axes.axes_xy}' with {axes.angles} angles "
                             "for its internal frame with y reflected (the y rows and columns change sign); "
                             "ours are compared in that convention")
        C = flipped
    cmp.covariance_rel = float(np.max(np.abs(C - R))) / big


def _orientations(cmp: Comparison, adj: GamaAdjustment, ref: GamaResult) -> set:
    ours = dict(zip(_numbered([frm for frm, _ in adj.orientations()]), [g for _, g in adj.orientations()]))
    theirs = dict(zip(_numbered([rid for rid, _, _ in ref.orientations]), [g for _, _, g in ref.orientations]))
    diffs = []
    for key in sorted(set(ours) | set(theirs), key=lambda k: (str(k[0]), k[1])):
        nth = f"set {key[1] + 1} at {key[0]}"
        if key not in theirs:
            cmp.differences.append(f"orientation shift of {nth}: theograph has it, Gama's result does not")
        elif key not in ours:
            cmp.differences.append(f"orientation shift of {nth}: Gama has it, theograph does not")
        else:
            diffs.append(abs(float(cc_from_rad(wrap_pi(rad_from_gon(ours[key] - theirs[key]))))))
    cmp.orientation_cc = max(diffs) if diffs else 0.0
    return set(ours) & set(theirs)


def _same(r, o, comp) -> bool:
    if r.kind != o.kind or r.component != comp:
        return False
    if o.kind == "angle":
        return (r.frm, r.bs, r.fs) == (o.frm, o.bs, o.fs)
    if o.kind == "coordinates":
        return r.frm == o.frm
    return (r.frm, r.to) == (o.frm, o.to)


def _residuals(cmp: Comparison, adj: GamaAdjustment, ref: GamaResult) -> None:
    pool: dict = {}
    for k, r in enumerate(ref.observations):
        pool.setdefault(r.kind, []).append((k, r))
    used = set()
    dmm, dcc = 0.0, 0.0
    for o, v in adj.residuals():
        comps = list(o.value) if o.kind == "coordinates" else ["x", "y", "z"] if o.kind == "vector" else [None]
        for comp, vi in zip(comps, v):
            match = next(((k, r) for k, r in pool.get(o.kind, []) if k not in used and _same(r, o, comp)), None)
            if match is None:
                cmp.differences.append(f"{o.kind} {o.frm}->{o.to or o.fs}{' ' + comp if comp else ''} (line "
                                       f"{o.line}) has no counterpart in Gama's result")
                continue
            used.add(match[0])
            r = match[1]
            if o.kind in ("direction", "angle", "z-angle", "azimuth"):
                dcc = max(dcc, abs(vi - float(cc_from_rad(wrap_pi(rad_from_gon(r.adj - r.obs))))))
            else:
                dmm = max(dmm, abs(vi - float(mm_from_m(r.adj - r.obs))))
    for k, r in enumerate(ref.observations):
        if k not in used:
            cmp.differences.append(f"Gama's {r.kind} {r.frm}->{r.to or r.fs}{' ' + r.component if r.component else ''}"
                                   " has no counterpart in theograph's adjustment")
    cmp.residual_mm, cmp.residual_cc = dmm, dcc


def compare(adj: GamaAdjustment, ref: GamaResult, name: str = "") -> Comparison:
    """Compare ``adj`` with Gama's result ``ref`` (see the module docstring)."""
    cmp = Comparison(name or adj.network.path, (adj.dof, ref.dof), sigma0=(adj.sigma0, ref.sigma_aposteriori))
    if (ref.axes_xy, ref.angles) != (adj.network.axes_xy, adj.network.angles):
        cmp.differences.append(f"Gama's result is for axes-xy '{ref.axes_xy}' with {ref.angles} angles, the "
                               f"network has '{adj.network.axes_xy}' with {adj.network.angles} angles")
    ours = adj.coordinates()
    _coordinates(cmp, ours, ref)
    keys = _orientations(cmp, adj, ref)
    _covariance(cmp, adj, ref, ours, keys)
    _residuals(cmp, adj, ref)
    return cmp


def gama_redundancy(r) -> float:
    """Redundancy number from Gama's printed ``f`` = 100 (1 - sqrt(1 - r))."""
    return 1.0 - (1.0 - r.f / 100.0) ** 2 if math.isfinite(r.f) else float("nan")
