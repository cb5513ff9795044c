"""The page of an intersection result (``theograph intersect``'s ``intersection.json``).

A result file with an ``intersection`` section (schema ``theograph.intersection/1``) gets its own page:
what was intersected with which calibration, per target-epoch the coordinates with their sigmas with the
calibration's uncertainty neglected (measurement noise only) and propagated, the error ellipses in plan and
each target's 3-D error ellipsoid seen along the three axes, and the residuals per station.  The section is
read and checked here (FileFormatError naming the file and field); the rest of the file is the ordinary
result read by :mod:`theograph.report.content`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.stats

from theograph.report import fmt
from theograph.report import sections as S
from theograph.report import svg as svgplot
from theograph.report.content import Content, _Reader

SECTIONS = (("summary", "Summary"), ("targets", "Targets"), ("ellipses", "Error ellipses and ellipsoids"),
            ("residuals", "Residuals per station"))
MAX_ELLIPSOIDS = 40  # target-epochs whose ellipsoids are drawn one by one (the table holds all)
MAX_RESIDUAL_ROWS = 400
PROPAGATED_COLOR = "#1f77b4"
MEASUREMENT_COLOR = "#d62728"


@dataclass
class TargetEpoch:
    """One intersected target-epoch: ``xyz_m`` (3,) world frame (m); ``cov_m2`` (3, 3) the reported
    covariance (m^2; the calibration's share included when it was propagated); ``cov_measurement_m2``
    (3, 3) the measurement noise alone; ``cov_calibration_m2`` (3, 3) the calibration's share or None."""

    name: str
    stations: list[str]
    observations: list[str]
    xyz_m: np.ndarray
    cov_m2: np.ndarray
    cov_measurement_m2: np.ndarray
    cov_calibration_m2: np.ndarray | None
    chi2: float | None
    dof: int
    converged: bool


@dataclass
class Intersection:
    """The ``intersection`` section: ``uncertainty`` 'propagate' or 'neglect'; ``calibration`` the
    calibration file (or what the intersection was given); ``unresolved`` (name, reason) pairs."""

    calibration: str
    uncertainty: str
    covariance: str
    epochs: str
    statistics: dict
    targets: list[TargetEpoch]
    unresolved: list[tuple[str, str]]
    notes: list[str]


def is_intersection(data: dict) -> bool:
    return isinstance(data, dict) and isinstance(data.get("intersection"), dict)


def read_intersection(c: Content) -> Intersection:
    """The checked ``intersection`` section of ``c``'s result (FileFormatError naming the field)."""
    rd = _Reader(c.path)
    sec = rd.section(c.data, "intersection")
    cal = sec.get("calibration") if isinstance(sec.get("calibration"), dict) else {}
    targets = []
    entries = sec.get("targets")
    if not isinstance(entries, list):
        rd.fail("intersection.targets", f"expected a list of target-epochs, got {type(entries).__name__}")
    for j, t in enumerate(entries):
        where = f"intersection.targets[{j}]"
        if not isinstance(t, dict) or not isinstance(t.get("name"), str):
            rd.fail(where, "expected an object with a 'name'")
        cov = rd.array(t, "cov_m2", where, (3, 3))
        meas = rd.array(t, "cov_measurement_m2", where, (3, 3), optional=True)
        targets.append(TargetEpoch(t["name"], [str(s) for s in t.get("stations") or []],
                                   [str(s) for s in t.get("observations") or []], rd.array(t, "xyz_m", where, (3,)),
                                   cov, cov if meas is None else meas,
                                   rd.array(t, "cov_calibration_m2", where, (3, 3), optional=True),
                                   rd.number(t, "chi2", where, optional=True), int(rd.number(t, "dof", where) or 0),
                                   bool(t.get("converged", True))))
    unresolved = [(str(u.get("name", "?")), str(u.get("reason", ""))) for u in sec.get("unresolved") or []
                  if isinstance(u, dict)]
    uncertainty = str(cal.get("uncertainty", "propagate" if any(t.cov_calibration_m2 is not None for t in targets)
                              else "neglect"))
    return Intersection(str(cal.get("file", "not recorded")), uncertainty, str(cal.get("covariance", "")),
                        str((sec.get("epochs") or {}).get("mode", "")), sec.get("statistics") or {}, targets,
                        unresolved, [str(n) for n in sec.get("notes") or []])


def _propagated(ix: Intersection) -> bool:
    return ix.uncertainty == "propagate"


# ----------------------------------------------------------------------------------- sections
def header(c: Content, ix: Intersection, test) -> str:
    nc = sum(not t.converged for t in ix.targets)
    chips = [("info", f"{len(ix.targets)} target-epochs"),
             ("ok", "all converged") if not nc else ("bad", f"{nc} NOT converged")]
    if ix.unresolved:
        chips.append(("warn", f"{len(ix.unresolved)} not intersected"))
    if c.statistics.get("sigma0") is not None:
        chips.append(("info", f"\u03c3\u2080 = {c.statistics['sigma0']:.3f}"))
    if test is not None:
        chips.append(("ok" if test.passed else "warn", "global test passed" if test.passed else "global test failed"))
    chips.append(("info", "calibration uncertainty " + ("propagated" if _propagated(ix) else "neglected")))
    desc = c.project.get("description")
    return (f"<header><h1>{S.e(S.page_title(c))}</h1>"
            + (f'<p class="subtitle">{S.e(desc)}</p>' if desc else "")
            + '<p class="chips">' + "".join(f'<span class="chip {k}">{S.e(t)}</span>' for k, t in chips) + "</p>"
            + "</header>")


def summary(c: Content, o: S.Options, ix: Intersection, test) -> str:
    p, st = c.project, ix.statistics
    rows = [("Project", S.e(c.name))]
    if p.get("file"):
        rows.append(("Project file", S.e(p["file"])))
    rows += [("Calibration", S.e(ix.calibration)),
             ("Calibration uncertainty",
              S.e("propagated into every target's covariance (" + ix.covariance + ")" if _propagated(ix) else
                  "neglected: the sigmas are the measurement-only ones (the measurement noise's alone)")),
             ("Datum / frame", S.e(S._datum_text(p))), ("Epochs", S.e(ix.epochs or "not recorded")),
             ("Result file", S.e(str(c.path)))]
    counts = [("Target-epochs", S.e(len(ix.targets))), ("Not intersected", S.e(len(ix.unresolved))),
              ("Observations", S.e(st.get("observations", "?"))), ("Stations", S.e(len(c.stations)))]
    if st.get("chi2") is not None:
        counts.append(("\u03c7\u00b2 / degrees of freedom", S.e(f"{st['chi2']:.4g} / {st.get('dof', '?')}")))
    html = ['<section id="summary"><h2>Summary</h2><div class="cols">', S._kv(rows), S._kv(counts), "</div>"]
    if test is not None:
        html.append(f'<p class="{"good" if test.passed else "warnbox"}">{S.e(S.global_test_sentence(test))}</p>')
    sf = S._sigma_factor(c, o)
    html.append('<p class="note">Sigmas and ellipses on this page are '
                + (f"a posteriori (scaled by \u03c3\u2080 = {sf:.3f})." if sf != 1.0 else
                   "a priori (not scaled by the variance factor).") + "</p>")
    if ix.unresolved:
        html.append("<h3>Not intersected</h3>")
        html.append(S._table(["target-epoch", "why"], [[n, r] for n, r in ix.unresolved], cls="unresolved"))
    for n in ix.notes:
        html.append(f'<p class="note">{S.e(n)}</p>')
    html.append("</section>")
    return "".join(html)


def _sig_mm(cov: np.ndarray | None, sf: float) -> str:
    """'σx / σy / σz' in mm of ``cov`` (3, 3) m^2 times ``sf``."""
    if cov is None:
        return "\u2014"
    return " / ".join(fmt.sigma_text(fmt.mm(s)) for s in np.sqrt(np.clip(np.diag(cov), 0.0, None)) * sf)


def _semi_axes(cov: np.ndarray, k: float) -> np.ndarray:
    """(3,) semi-axes (m) of the ellipsoid ``x^T cov^-1 x = k^2``, largest first."""
    return k * np.sqrt(np.clip(np.linalg.eigvalsh(0.5 * (cov + cov.T)), 0.0, None))[::-1]


def _k3(o: S.Options, sf: float) -> float:
    return math.sqrt(float(scipy.stats.chi2.ppf(o.confidence, 3))) * sf


def targets(c: Content, o: S.Options, ix: Intersection) -> str:
    sf = S._sigma_factor(c, o)
    k3 = _k3(o, sf)
    level = f"{o.confidence * 100:g} %"
    prop = _propagated(ix)
    rows, classes = [], []
    for t in sorted(ix.targets, key=lambda t: S._natural(t.name)):
        axes = _semi_axes(t.cov_m2, k3)
        s_n = np.sqrt(np.clip(np.diag(t.cov_measurement_m2), 0.0, None))
        s_p = np.sqrt(np.clip(np.diag(t.cov_m2), 0.0, None))
        growth = float(np.max(s_p / np.where(s_n > 0, s_n, np.inf)) - 1.0) if prop else None
        rows.append([t.name, ",".join(t.stations), *(fmt.number(v, 4) for v in t.xyz_m),
                     _sig_mm(t.cov_m2, sf) if prop else "\u2014", _sig_mm(t.cov_measurement_m2, sf),
                     "\u2014" if growth is None else f"+{100 * growth:.0f} %",
                     " / ".join(fmt.sigma_text(fmt.mm(a)) for a in axes),
                     "n/a" if t.chi2 is None else f"{t.chi2:.3g} / {t.dof}",
                     "yes" if t.converged else "NO"])
        classes.append("" if t.converged else "undetermined")
    html = ['<section id="targets"><h2>Targets</h2>',
            "<p>Coordinates in the world frame (x east, y north, z up). \u03c3 propagated: with the calibration's "
            "own uncertainty (its joint covariance carried through the stations and cameras); \u03c3 measurement only: "
            "the measurement noise alone, as if the calibration were exact. The share of the calibration is the "
            f"largest relative increase of a sigma. Semi-axes: of the {level} error ellipsoid (3-D), largest "
            "first" + ("" if prop else "; the intersection neglected the calibration's uncertainty, so only the "
                       "measurement-only sigmas exist (theograph intersect --calibration-uncertainty propagate gives both)")
            + ".</p>"]
    html.append('<div class="wide">')
    html.append(S._table(["target-epoch", "stations", "x [m]", "y [m]", "z [m]",
                          "\u03c3 x / y / z propagated [mm]", "\u03c3 x / y / z measurement only [mm]",
                          "calibration share", f"ellipsoid a / b / c [mm] ({level})", "\u03c7\u00b2 / dof",
                          "converged"], rows, cls="targets", row_classes=classes, num_cols=tuple(range(2, 10))))
    html.append("</div>")
    html.append("</section>")
    return "".join(html)


def _station_xyz(c: Content) -> list[tuple[str, np.ndarray]]:
    out = []
    for s in c.stations:
        if all(s.get(n) is not None for n in ("x", "y", "z")):
            out.append((s.name, np.array([s.get(n).value for n in ("x", "y", "z")])))
    return out


def ellipses(c: Content, o: S.Options, ix: Intersection) -> str:
    sf = S._sigma_factor(c, o)
    level = f"{o.confidence * 100:g} %"
    items = [(t.name, t.xyz_m, S._ellipse(t.cov_m2[:2, :2], c, o), "unknown")
             for t in sorted(ix.targets, key=lambda t: S._natural(t.name))]
    html = ['<section id="ellipses"><h2>Error ellipses and ellipsoids</h2>',
            svgplot.plan_view(items, _station_xyz(c), confidence=o.confidence,
                              title=f"Plan view: {len(ix.targets)} targets, {len(c.stations)} stations",
                              clip_id="ixplan", label_points=len(items) <= 80),
            f"<p>Each target's {level} error ellipsoid seen along the three axes (its shadows on the planes "
            "x-y, x-z and y-z, in mm around the estimate): "
            + ("solid with the calibration's uncertainty propagated, dashed measurement only (the calibration's "
               "uncertainty neglected)."
               if _propagated(ix) else "the measurement noise alone (the calibration's uncertainty neglected).")
            + "</p>"]
    k3 = _k3(o, sf)
    figs = []
    for j, t in enumerate(sorted(ix.targets, key=lambda t: S._natural(t.name))[:MAX_ELLIPSOIDS]):
        covs = []
        if _propagated(ix):
            covs.append(("propagated", t.cov_m2 * fmt.mm(1.0) ** 2, PROPAGATED_COLOR, ""))
        covs.append(("measurement only", t.cov_measurement_m2 * fmt.mm(1.0) ** 2, MEASUREMENT_COLOR,
                     "5,3" if _propagated(ix) else ""))
        figs.append(svgplot.ellipsoid_projections(covs, k=k3, title=f"{t.name} ({', '.join(t.stations)})",
                                                  clip_id=f"ixe{j}"))
    html.append('<div class="figs">' + "".join(f"<figure>{s}</figure>" for s in figs) + "</div>")
    if len(ix.targets) > MAX_ELLIPSOIDS:
        html.append(f"<p class=note>{len(ix.targets) - MAX_ELLIPSOIDS} more target-epochs are in the table and "
                    "the result file.</p>")
    html.append("</section>")
    return "".join(html)


def _target_epochs(c: Content, f) -> list[str]:
    """The target-epoch of each observation of family ``f``: the file's ``target_epoch`` list, else the
    label's last token."""
    entry = (c.data.get("residuals") or [])[f.index]
    te = entry.get("target_epoch") if isinstance(entry, dict) else None
    if isinstance(te, list) and len(te) == len(f):
        return [str(x) for x in te]
    return [lab.split()[-1] if lab.split() else "?" for lab in f.labels]


def residuals(c: Content, o: S.Options, ix: Intersection) -> str:
    """The plots of the calibration page's residual section, and per station a table of every residual."""
    plots = S.residuals(c, o)
    tables = []
    for f in c.families:
        te = _target_epochs(c, f)
        scale, unit = fmt.display_scale(f.unit)
        for s in S._station_keys(c, f):
            idx = [i for i, x in enumerate(f.stations) if x == s]
            rows = []
            for i in idx[:MAX_RESIDUAL_ROWS]:
                comp = [fmt.significant(float(v) * scale, 3) for v in f.raw[i]]
                ang = ("\u2014" if f.angular_arcsec is None else
                       fmt.significant(float(np.hypot(*f.angular_arcsec[i][:2])) if f.dim >= 2
                                       else float(abs(f.angular_arcsec[i][0])), 3) + fmt.ARCSEC)
                rows.append([te[i], f.labels[i], *comp, ang, fmt.significant(float(np.max(np.abs(f.whitened[i]))), 3)])
            names = ["\u0394u", "\u0394v"] if f.dim == 2 and f.unit == "px" else [f"v{k + 1}" for k in range(f.dim)]
            tables.append(f"<h3>Station {S.e(s)}: every residual ({S.e(f.name)})</h3>")
            tables.append(S._table(["target-epoch", "observation", *(f"{n} [{unit}]" for n in names), "angle",
                                    "max |v/\u03c3|"], rows, cls="ixresiduals",
                                   num_cols=tuple(range(2, 4 + f.dim))))
            if len(idx) > MAX_RESIDUAL_ROWS:
                tables.append(f"<p class=note>{len(idx) - MAX_RESIDUAL_ROWS} more residuals are in the result "
                              "file.</p>")
    return plots.replace("</section>", "".join(tables) + "</section>") if tables else plots


def body(c: Content, o: S.Options) -> list[str]:
    """The page's sections (HTML) for an intersection result ``c``."""
    ix = read_intersection(c)
    test = S.global_test(c, o)
    return [header(c, ix, test), S.contents(list(SECTIONS)), summary(c, o, ix, test), targets(c, o, ix),
            ellipses(c, o, ix), residuals(c, o, ix)]
