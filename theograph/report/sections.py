"""The sections of the HTML report, each a function ``(content, options) -> HTML text``.

Every piece of text that comes from a result file goes through :func:`e` (``html.escape``), names and
labels included, so a file cannot inject markup into the page.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from html import escape as _escape
from itertools import zip_longest
from types import SimpleNamespace

import numpy as np

from theograph.distributions import chi2_cdf, chi2_quantile, normal_quantile, t_quantile
from theograph.report import fmt
from theograph.report import svg as svgplot
from theograph.report.content import Content, Family, Variable, image_sizes
from theograph.report.plotting import Axes, Series, figure_svg, line_plot
from theograph.results import (
    MIN_REDUNDANCY,
    determined_sentence,
    gimbal_note,
    inflated_words,
    parameters_text,
    pose_sigmas,
)
from theograph.statistics import test_value_text
from theograph.units import arcsec_from_rad, deg_from_rad

try:  # the statistics module needs gtsam; without it the report computes the two formulas itself
    from theograph import statistics as _statistics
except Exception:  # pragma: no cover
    _statistics = None


def e(x) -> str:
    """Text for HTML (element content and attribute values)."""
    return _escape(str(x), quote=True)


@dataclass
class Options:
    """``confidence``: level of the error ellipses; ``aposteriori``: scale sigmas and ellipses by the
    a-posteriori variance factor (default: a-priori, as stored); ``alpha``: level of each single outlier
    test (Baarda's alpha0 = 0.001: critical |w| = 3.29); ``max_blunders``: rows of the blunder list;
    ``max_images``: images drawn one by one; ``max_image_rows``: rows of the table of images."""

    confidence: float = 0.95
    aposteriori: bool = False
    alpha: float = 0.001
    global_alpha: float = 0.05
    max_blunders: int = 25
    max_images: int = 12
    max_image_rows: int = 100
    max_point_rows: int = 300

    @property
    def critical(self) -> float:
        return float(normal_quantile(1.0 - self.alpha / 2.0))


def _sigma_factor(c: Content, o: Options) -> float:
    vf = c.statistics.get("variance_factor")
    return math.sqrt(vf) if o.aposteriori and vf is not None and vf > 0 else 1.0


def _table(header: list[str], rows: list[list[str]], cls: str = "", raw: bool = False,
           row_classes: list[str] | None = None, num_cols: tuple[int, ...] = ()) -> str:
    """An HTML table; cells are escaped unless ``raw``; ``num_cols`` are right-aligned numbers."""
    out = [f'<table class="{e(cls)}">', "<thead><tr>"]
    out += [f'<th{" class=num" if i in num_cols else ""}>{h if raw else e(h)}</th>' for i, h in enumerate(header)]
    out.append("</tr></thead><tbody>")
    for k, r in enumerate(rows):
        rc = f' class="{e(row_classes[k])}"' if row_classes and row_classes[k] else ""
        cells = [f'<td{" class=num" if i in num_cols else ""}>{x if raw else e(x)}</td>' for i, x in enumerate(r)]
        out.append(f"<tr{rc}>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _kv(rows: list[tuple[str, str]]) -> str:
    """A two-column key/value table; values are HTML (escape them before)."""
    return ('<table class="kv"><tbody>' + "".join(f"<tr><th>{e(k)}</th><td>{v}</td></tr>" for k, v in rows)
            + "</tbody></table>")


def _inline_svg(svg_text: str, prefix: str) -> str:
    """An SVG document from theograph.report.plotting as an inline element with document-unique ids."""
    s = svg_text
    if s.startswith("<?xml"):
        s = s.split("\n", 1)[1]
    # theograph.report.plotting numbers its clip paths from 0 in every figure; ids must be unique in a page.
    return s.replace('id="clip', f'id="{prefix}clip').replace("url(#clip", f"url(#{prefix}clip")


# ----------------------------------------------------------------------------------- header and summary
_ROLE_TITLES = {"calibration": "Calibration", "intersection": "Intersection"}


def page_title(c: Content) -> str:
    """What the page is: 'Calibration of <project>', 'Intersection of <project>' or, for a result of another
    role (a network adjustment), 'Adjustment of <project>'."""
    role = "intersection" if isinstance(c.data.get("intersection"), dict) else c.project.get("role")
    return f"{_ROLE_TITLES.get(role, 'Adjustment')} of {c.name}"


def header(c: Content, o: Options, test) -> str:
    s0 = c.statistics.get("sigma0")
    conv = c.solver.get("converged")
    chips = []
    if conv is not None:
        chips.append(("ok" if conv else "bad", "converged" if conv else "NOT converged"))
    if s0 is not None:
        chips.append(("info", f"\u03c3\u2080 = {s0:.3f}"))
    if test is not None:
        chips.append(("ok" if test.passed else "warn", "global test passed" if test.passed else "global test failed"))
    obs = c.observability
    if obs is not None:
        n = sum(1 for f in obs.get("findings", []) if f.get("kind") in ("unobserved", "undetermined", "point"))
        chips.append(("ok", "all parameters determined") if obs.get("ok") and not n else
                     ("bad", f"{n} observability finding{'s' if n != 1 else ''}") if n else
                     ("warn", f"{len(obs.get('findings', []))} weak direction(s)"))
    desc = c.project.get("description")
    role = c.project.get("role")
    sub = " \u00b7 ".join(x for x in (e(desc) if desc else "", f"role: {e(role)}" if role else "") if x)
    return (f'<header><h1>{e(page_title(c))}</h1>'
            + (f'<p class="subtitle">{sub}</p>' if sub else "")
            + '<p class="chips">' + "".join(f'<span class="chip {k}">{e(t)}</span>' for k, t in chips) + "</p>"
            + "</header>")


def contents(items: list[tuple[str, str]]) -> str:
    return ('<nav><b>Contents</b> ' + " \u00b7 ".join(f'<a href="#{e(i)}">{e(t)}</a>' for i, t in items)
            + "</nav>")


def _datum_text(p: dict) -> str:
    frame = p.get("frame")
    if not isinstance(frame, dict):
        return "not recorded in the result file (world frame: right-handed, z up)"
    crs = frame.get("crs")
    if crs in (None, "local"):
        return "local frame, no geodetic datum (x east, y north, z up)"
    origin = frame.get("origin")
    o = ""
    if isinstance(origin, list) and len(origin) == 3:
        o = " at origin (" + ", ".join(f"{float(v):.10g}" for v in origin) + ")"
    return f"local east-north-up frame{o} in {crs}"


def _compass(c: Content) -> bool:
    """Whether the world frame's x and y are east and north for people: a geodetic frame (a CRS) and a datum
    that is not free (a free network's axes are where its inner constraints put them)."""
    frame = c.project.get("frame")
    crs = frame.get("crs") if isinstance(frame, dict) else None
    return crs not in (None, "local") and (c.data.get("datum") or {}).get("type") != "free"


def summary(c: Content, o: Options) -> str:
    p = c.project
    d = c.data
    rows = [("Project", e(c.name))]
    for key, label in (("description", "Description"), ("file", "Project file"), ("role", "Role")):
        if p.get(key):
            rows.append((label, e(p[key])))
    rows.append(("Datum / frame", e(_datum_text(p))))
    ctrl = p.get("control")
    if isinstance(ctrl, dict):
        rows.append(("Control points", e(f"{ctrl.get('count', '?')} in {ctrl.get('file', '?')} "
                                         f"(coordinates: {ctrl.get('crs', 'local')})")))
    rows.append(("Result file", e(str(c.path))))
    if d.get("created"):
        rows.append(("Created", e(d["created"])))
    if d.get("theograph_version"):
        rows.append(("theograph version", e(d["theograph_version"])))
    kinds = {}
    for pt in c.points:
        k = "fixed" if pt.fixed else (pt.kind or "estimated")
        kinds[k] = kinds.get(k, 0) + 1
    st = c.statistics
    poses = c.data.get("poses") or {}
    # a close-range result of free images alone has no station to count
    counts = ([("Stations", e(len(c.stations)))] if c.stations or not poses else []) + [("Cameras", e(len(c.cameras)))]
    if poses:
        counts.append(("Free images", e(len(poses))))
    counts.append(("Points", e(f"{len(c.points)}" + (" (" + ", ".join(f"{v} {k}" for k, v in kinds.items()) + ")"
                                                     if kinds else ""))))
    for f in c.families:
        counts.append((f"Observations: {f.name}", e(f"{len(f)} ({len(f) * f.dim} residual rows, {_units_text(f)})")))
    if st.get("n_parameters") is not None:
        counts.append(("Unknowns", e(int(st["n_parameters"]))))
    if st.get("dof") is not None:
        counts.append(("Degrees of freedom", e(int(st["dof"]))))
    html = ['<section id="summary"><h2>Project summary</h2><div class="cols">', _kv(rows), _kv(counts), "</div>"]
    if c.stations:
        html.append("<h3>Stations</h3>")
        trs = []
        for s in c.stations:
            xyz = [s.get(n) for n in ("x", "y", "z")]
            ori = s.get("orientation")
            est = [q for q in s.parameters if q.estimated]
            und = [q.name for q in s.parameters if q.undetermined]
            trs.append([s.name, ", ".join(s.cameras) or "\u2014",
                        *(fmt.value_text(q.name, q.value, q.sigma, q.unit) if q else "\u2014" for q in xyz),
                        fmt.value_text("orientation", ori.value, ori.sigma, ori.unit) if ori else "\u2014",
                        str(len(est)), ", ".join(und) if und else "none"])
        html.append(_table(["station", "cameras", *svgplot.axis_names(_compass(c)), "orientation",
                            "estimated parameters", "undetermined"], trs, num_cols=(2, 3, 4, 5, 6)))
    if c.cameras:
        html.append("<h3>Cameras</h3>")
        pc = p.get("cameras") if isinstance(p.get("cameras"), dict) else {}
        trs = []
        for cam in c.cameras:
            info = pc.get(cam.name, {}) if isinstance(pc.get(cam.name, {}), dict) else {}
            size = (f"{info['width_px']} \u00d7 {info['height_px']} px" if info.get("width_px") and
                    info.get("height_px") else "not recorded")
            f_ = cam.get("focal_px")
            trs.append([cam.name, cam.distortion or "\u2014", size,
                        fmt.value_text("focal_px", f_.value, f_.sigma, f_.unit) if f_ else "\u2014",
                        str(sum(q.estimated for q in cam.parameters))])
        html.append(_table(["camera", "distortion model", "image size", "focal length", "estimated parameters"],
                           trs, num_cols=(3, 4)))
    html.append("</section>")
    return "".join(html)


# ----------------------------------------------------------------------------------- statistics
def global_test(c: Content, o: Options):
    """The chi-square test of the variance factor (theograph.statistics.global_test on the stored
    residuals), or None without degrees of freedom."""
    dof = c.statistics.get("dof")
    if dof is None or dof <= 0:
        return None
    dof = int(dof)
    if c.families:
        ns = SimpleNamespace(dof=dof, residuals=[SimpleNamespace(weights=f.weights, whitened=f.whitened)
                                                 for f in c.families])
    else:
        vf = c.statistics.get("variance_factor")
        if vf is None:
            return None
        ns = SimpleNamespace(dof=dof, residuals=[SimpleNamespace(weights=np.ones(1),
                                                                 whitened=np.array([[math.sqrt(vf * dof)]]))])
    if _statistics is not None:
        return _statistics.global_test(ns, alpha=o.global_alpha)
    vtpv = sum(float(np.sum(r.weights[:, None] * r.whitened**2)) for r in ns.residuals)
    lo = chi2_quantile(o.global_alpha / 2, dof) / dof
    hi = chi2_quantile(1 - o.global_alpha / 2, dof) / dof
    cdf = chi2_cdf(vtpv, dof)
    return SimpleNamespace(vtpv=vtpv, dof=dof, variance_factor=vtpv / dof, alpha=o.global_alpha, lower=lo,
                           upper=hi, passed=bool(lo <= vtpv / dof <= hi), p_value=float(2 * min(cdf, 1 - cdf)))


def global_test_sentence(t) -> str:
    vf = t.variance_factor
    base = (f"The variance factor {vf:.4g} (\u03c3\u2080 = {math.sqrt(vf):.4g}) is "
            f"{'inside' if t.passed else 'outside'} [{t.lower:.4g}, {t.upper:.4g}], the "
            f"{(1 - t.alpha) * 100:g} % acceptance interval of a two-sided \u03c7\u00b2 test with {t.dof} "
            f"degrees of freedom (p = {t.p_value:.3g})")
    if t.passed:
        return base + ": the residuals agree with the a-priori standard deviations."
    if vf > t.upper:
        return (base + ": the residuals are larger than the a-priori standard deviations allow \u2014 the "
                "sigmas are too optimistic, the model lacks a parameter, or there are blunders (see the "
                "blunder list).")
    return base + ": the residuals are smaller than expected \u2014 the a-priori sigmas are pessimistic."


def statistics(c: Content, o: Options, test) -> str:
    st, so = c.statistics, c.solver
    rows = []
    if so:
        conv = so.get("converged")
        rows.append(("Solver", e(("converged" if conv else "NOT converged") + (f" ({so['reason']})"
                                                                                if so.get("reason") else ""))))
        rows.append(("Iterations", e(len(so.get("iterations", [])))))
        if so.get("seconds") is not None:
            rows.append(("Time", e(f"{so['seconds']:.3g} s")))
    for key, label in (("n_rows", "Residual rows (observations)"), ("n_parameters", "Unknowns"),
                       ("dof", "Degrees of freedom")):
        if st.get(key) is not None:
            rows.append((label, e(int(st[key]))))
    if st.get("cost_initial") is not None and st.get("cost") is not None:
        rows.append(("Cost \u00bd\u03a3w\u00b2", e(f"{fmt.significant(st['cost_initial'], 4)} at the start, "
                                                   f"{fmt.significant(st['cost'], 6)} at the solution")))
    if st.get("variance_factor") is not None:
        rows.append(("Variance factor s\u2080\u00b2", e(f"{st['variance_factor']:.4f}")))
    if st.get("sigma0") is not None:
        rows.append(("\u03c3\u2080 (a posteriori, unit weight)", e(f"{st['sigma0']:.4f}")))
    if test is not None:
        rows.append(("Global test (\u03c7\u00b2)", e(f"{'passed' if test.passed else 'FAILED'}: "
                                                       f"{test.variance_factor:.4g} "
                                                       f"{'in' if test.passed else 'outside'} "
                                                       f"[{test.lower:.4g}, {test.upper:.4g}]")))
    html = ['<section id="statistics"><h2>Statistics</h2>', _kv(rows)]
    if test is not None:
        html.append(f'<p class="{"good" if test.passed else "warnbox"}">{e(global_test_sentence(test))}</p>')
    elif st.get("dof") is not None:
        html.append("<p>No degrees of freedom: the data fit exactly and cannot be tested.</p>")
    down = sum(int(np.sum(f.weights < 0.999)) for f in c.families)
    if down:
        html.append(f"<p>Robust kernels down-weighted {down} observation(s); the test uses the weighted "
                    "residuals.</p>")
    html.append(_robust_groups(c))
    sf = _sigma_factor(c, o)
    scaling = (f"a posteriori (scaled by \u03c3\u2080 = {sf:.3f})" if sf != 1.0 else
               "a priori (not scaled by the variance factor)")
    html.append(f'<p class="note">Standard deviations and ellipses in this report are {scaling}.</p>')
    if c.families:
        html.append("<h3>Residuals by observation family</h3>")
        trs = []
        for f in c.families:
            ang = _rms(f.angular_arcsec) if f.angular_arcsec is not None else None
            nw = np.abs(f.normalised)
            trs.append([f.name, f.kind or "\u2014", f.group, str(len(f)), str(len(f) * f.dim), _units_text(f),
                        _rms_text(f, slice(None)),
                        f"{fmt.significant(ang, 3)}{fmt.ARCSEC}" if ang is not None else "\u2014",
                        fmt.significant(_rms(f.whitened), 3),
                        fmt.significant(float(np.max(nw[np.isfinite(nw)])) if np.isfinite(nw).any() else None, 3),
                        str(int(np.sum(_flags(f, slice(None), o.critical)))),
                        str(int(np.sum(~f.tested))) if f.redundancy is not None else "\u2014",
                        str(int(np.sum(f.weights < 0.999)))])
        html.append(_table(["family", "kind", "group", "observations", "rows", "unit", "RMS residual (per row)", "RMS angle",
                            "RMS v/\u03c3", _test_name(c) + " max", f"> {o.critical:.2f}", "not tested",
                            "down-weighted"], trs, num_cols=tuple(range(3, 13))))
        if any(f.redundancy is not None and not f.tested.all() for f in c.families):
            html.append(f'<p class="note">Rows not tested: those with a redundancy number below '
                        f"{_min_redundancy(c):g}, which the other observations hardly check; they have no test "
                        "value (see the blunder list).</p>")
    html.append("</section>")
    return "".join(html)


def _robust_groups(c: Content) -> str:
    """The robust settings per observation group (the result's ``robust`` section, as calibrate prints it):
    kernel, the scale it used (estimated from the residuals, in a-priori sigma units, or the a-priori one),
    observations and those down-weighted, with the warning where too many were ('' without robust kernels)."""
    groups = [g for g in (c.data.get("robust") or []) if isinstance(g, dict)]
    if not groups:
        return ""
    rows = []
    for g in groups:
        scale = g.get("scale")
        scale = scale if isinstance(scale, (int, float)) and math.isfinite(scale) else None
        estimated = g.get("scaling") == "estimated"
        rows.append([str(g.get("group", "?")), str(g.get("kernel", "?")),
                     fmt.significant(scale, 4) if scale is not None else "n/a",
                     "estimated from the residuals" if estimated else "a priori (the a-priori sigmas)",
                     str(g.get("n_observations", "?")), str(g.get("n_downweighted", "?")), str(g.get("note") or "")])
    below = next((g["downweighted_below"] for g in groups if isinstance(g.get("downweighted_below"), (int, float))),
                 0.5)
    html = ["<h3>Robust estimation</h3>",
            "<p>Per observation group: the kernel (thresholds in units of the scale), the scale it used in "
            "units of the a-priori sigmas (the estimated noise over the a-priori sigma) and how many "
            f"observations it down-weighted (weight below {below:g}).</p>",
            _table(["group", "kernel", "scale (× a-priori σ)", "scale from", "observations",
                    "down-weighted", "note"], rows, cls="robust", num_cols=(2, 4, 5))]
    html += [f'<p class="warnbox">{e(g["warning"])}</p>' for g in groups if g.get("warning")]
    return "".join(html)


def _row_max(a) -> np.ndarray:
    """Largest finite |value| per row of (M, m); NaN where a row has none (no all-NaN warnings)."""
    a = np.abs(np.asarray(a, float).reshape(len(a), -1))
    fin = np.isfinite(a)
    return np.where(fin.any(axis=1), np.max(np.where(fin, a, -1.0), axis=1), np.nan)


def _flags(f: Family, mask, critical: float) -> np.ndarray:
    """(k,) observations of ``f[mask]`` whose largest test value exceeds ``critical``."""
    with np.errstate(invalid="ignore"):
        return _row_max(f.normalised[mask]) > critical


def _rms(a) -> float:
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def _amount(x: float, unit: str) -> str:
    """A residual-sized ``x`` (internal ``unit``) in its display unit with the unit's name: '0.31 px',
    '12.4 arcsec', '0.83 mm'; a bare number for unitless and unknown ('internal') units."""
    scale, label = fmt.display_scale(unit)
    return f"{fmt.significant(x * scale, 3)} {label}".rstrip()


def _unit_names(units) -> list[str]:
    """The distinct internal units of residual rows in order of appearance ('1': 'unitless')."""
    return ["unitless" if u == "1" else str(u) for u in dict.fromkeys(np.asarray(units, dtype=object).ravel())]


def _units_text(f: Family) -> str:
    """The unit the family's residuals are shown in (rad as arcsec, m as mm: :func:`fmt.display_scale`), or
    those of its rows ('mm, arcsec') where they differ (parameter priors)."""
    names = _unit_names(f.row_units)
    if "internal" in names:
        return "internal (each parameter's own)"
    shown = list(dict.fromkeys(fmt.display_scale(u)[1] or u for u in (names or [f.unit])))
    return ", ".join(shown)


def _rms_text(f: Family, mask) -> str:
    """The RMS residual of ``f[mask]`` per unit of its rows, each in its display unit: '0.0871 px';
    '0.83 mm (x, y, z), 17.2 arcsec (omega, phi, kappa)' for rows of different units, named by component or
    counted; unitless rows and rows of unknown unit say so."""
    raw, units = f.raw[mask], f.row_units[mask]
    groups = list(dict.fromkeys(units.ravel()))
    if not groups:
        return "n/a"
    parts = []
    for u in groups:
        sel = units == u
        words = []
        if len(groups) > 1:
            cols = [k for k in range(f.dim) if sel[:, k].all()]
            if f.components is not None and cols and sel.sum() == len(cols) * sel.shape[0]:
                words.append(", ".join(f.components[k] for k in cols))
            else:
                n = int(sel.sum())
                words.append(f"{n} row{'s' if n != 1 else ''}")
        words += {"1": ["unitless"], "internal": ["internal units"]}.get(u, [])
        parts.append(_amount(_rms(raw[sel]), u) + (f" ({', '.join(words)})" if words else ""))
    return ", ".join(parts)


def _residual_text(f: Family, j: int) -> str:
    """Observation ``j``'s residual in display units: '(0.31, −0.12) px', or each row with its own unit
    where they differ."""
    units = list(f.row_units[j])
    if len(set(units)) == 1:
        scale, label = fmt.display_scale(units[0])
        label = "(internal units)" if units[0] == "internal" else label
        return _vec(fmt.significant(x * scale, 3) for x in f.raw[j]) + (f" {label}" if label else "")
    return _vec(_amount(x, u) for x, u in zip(f.raw[j], units))


def _min_redundancy(c: Content) -> float:
    return next((f.min_redundancy for f in c.families if f.redundancy is not None), MIN_REDUNDANCY)


def _untested_why(c: Content, whom: str = "them") -> str:
    """Why a row is not tested, in words."""
    return f"redundancy below {_min_redundancy(c):g}: the other observations hardly check {whom}"


def _test_name(c: Content) -> str:
    return "|w|" if any(f.w_test is not None or f.redundancy is not None for f in c.families) else "|v/\u03c3|"


# ----------------------------------------------------------------------------------- observability
_NUMBER = r"[+\-](?:\d+(?:\.\d*)?(?:e[+\-]?\d+)?|inf|nan)"


def _direction(f: dict) -> tuple[list[str], list[float], list[str]] | None:
    """(parameters, coefficients, units) of a finding, None where they do not match."""
    names, coef, units = f.get("parameters"), f.get("coefficients"), f.get("units")
    if not (isinstance(names, list) and isinstance(coef, list) and isinstance(units, list)) or not names:
        return None
    if not len(names) == len(coef) == len(units) or not all(isinstance(x, (int, float)) for x in coef):
        return None
    return [str(n) for n in names], [float(x) for x in coef], [str(u) for u in units]


def finding_message(f: dict) -> str:
    """A finding's message with its shift in the units of the parameter tables.

    The observability analysis writes the direction it cannot see in arcseconds and millimetres as plain
    text ('+1" in S1.index_error', 'sigma 2.5"'); its stored ``coefficients`` and ``units`` give the same
    direction in the page's typography (degrees from 1\u00b0 on, :func:`fmt.shift_terms`), which replaces
    those terms.  A message whose terms are not found keeps its text and gets the converted shift appended."""
    msg = f["message"]
    d = _direction(f)
    if d is None or not any(u in ("rad", "m") for u in d[2]):
        return msg
    names, coef, units = d
    if len(names) == 1:
        sigma = f.get("sigma")
        if isinstance(sigma, (int, float)):
            msg = re.sub(r"\(sigma [0-9.e+\-]+(?: (?:rad|m|mm|px)|\")?\)",
                         lambda m: f"(sigma {fmt.amount(sigma, units[0])})", msg)
        return msg
    terms = fmt.shift_terms(coef, units)
    out = msg
    for t, n in zip(terms, names):
        out, found = re.subn(rf"{_NUMBER}(?: (?:rad|m|mm|px)|\")? in {re.escape(n)}(?=[,)])",
                             lambda m, t=t, n=n: f"{t} in {n}", out, count=1)
        if not found:
            shift = ", ".join(f"{t} in {n}" for t, n in zip(terms, names))
            return f"{msg} (The shift in the units of the tables: {shift}.)"
    return out


def _finding_sigma(f: dict) -> str | None:
    """The sigma along a finding's direction in the display unit of its largest component (the component
    that the stored direction scales to 1), with that component named when there are several."""
    sigma, d = f.get("sigma"), _direction(f)
    if not isinstance(sigma, (int, float)) or isinstance(sigma, bool):
        return None
    if d is None:
        return fmt.significant(sigma, 3)
    names, coef, units = d
    k = int(np.argmax(np.abs(coef)))
    return fmt.amount(sigma, units[k]) + (f" in {names[k]}" if len(names) > 1 else "")


def observability(c: Content, o: Options) -> str:
    obs = c.observability
    html = ['<section id="observability"><h2>Observability</h2>']
    if obs is None:
        html.append("<p>The result file holds no observability analysis.</p></section>")
        return "".join(html)
    findings = obs.get("findings", [])
    labels = obs.get("labels", []) or []
    if not findings:
        if labels:
            html.append(f'<p class="good">{e(determined_sentence(labels, obs.get("condition")))}</p>')
        else:
            html.append('<p class="good">No station or camera parameter was estimated, so no instrument '
                        "parameter can be undetermined; every point was fixed by its observations.</p>")
    else:
        severe = [f for f in findings if f.get("kind") in ("unobserved", "undetermined", "point")]
        html.append(f'<p class="{"badbox" if severe else "warnbox"}">'
                    + (f"The data do not determine everything: {len(severe)} finding(s) below."
                       if severe else "Everything is determined, but some directions are weak:")
                    + "</p><ul class=findings>")
        for f in findings:
            extra = ""
            sigma = _finding_sigma(f)
            if sigma:
                extra = f' <span class="note">(\u03c3 along it: {e(sigma)})</span>'
            html.append(f'<li><span class="kind {e(f.get("kind", ""))}">{e(f.get("kind", "finding"))}</span> '
                        f'{e(finding_message(f))}{extra}</li>')
        html.append("</ul>")
    inflated = inflated_words([(r["parameter"], r["inflation"]) for r in obs.get("inflated") or []],
                              c.data.get("poses") or {})
    if inflated:
        html.append(f"<p>Determined, but only weakly separated from others: the variance of these parameters is "
                    f"inflated {e(fmt.significant(obs.get('inflation_limit', 100.0), 3))} times or more by their "
                    "correlations (the correlations are in the parameter tables' correlation matrix).</p>")
        html.append(_table(["parameter", "variance inflation"],
                           [[lab, fmt.significant(v, 3)] for lab, v in inflated[:30]]))
    und = [f"{v.name}.{p.name}" for v in c.stations + c.mounts + c.cameras for p in v.parameters
           if p.undetermined]
    if und:
        html.append(f"<p>Marked undetermined in the tables below: {e(', '.join(und))}. Their values are not "
                    "determined one by one: the adjustment held the undetermined direction at its starting "
                    "value, and their sigmas are not defined.</p>")
    html.append("</section>")
    return "".join(html)


# ----------------------------------------------------------------------------------- parameters
def starting(c: Content, o: Options) -> str:
    """How the starting values the project file did not give were found, each note beside the solution (the
    final estimates) of the parameters it names, since the result file does not store the starting values
    themselves; and any restart."""
    sv = c.data.get("starting_values") or {}
    notes, restarts = sv.get("notes") or [], sv.get("restarts") or []
    html = ['<section id="starting"><h2>Starting values</h2>']
    if not notes and not restarts:
        html.append("<p>The project file gives every starting value; none was computed.</p></section>")
        return "".join(html)
    if notes:
        sf = _sigma_factor(c, o)
        variables = {v.name: v for v in c.stations + c.mounts + c.cameras}
        html.append("<p>How calibrate found each starting value the project file left out (and which free images' "
                    "poses a file the project names gave). The result file does "
                    "not store the starting values themselves: where a note gives them, they are in its text. "
                    "The last column is the <b>solution</b>, the final estimate of the same parameters in the "
                    "units of the parameter tables, for comparison; it is not the starting value.</p>")
        rows = []
        for n in notes:
            v = variables.get(n["variable"])
            found = [q for q in (v.get(name) for name in n["parameters"]) if q is not None] if v else []
            rows.append([e(n["variable"]), e(parameters_text(n["parameters"])), e(n["how"]),
                         "<br>".join(e(_solution_text(q, sf)) for q in found) or "\u2014"])
        html.append(_table(["variable", "parameters", "how the starting value was found", "solution (final estimate)"],
                           rows, cls="starting", raw=True))
    if restarts:
        rows = [[str(r["hypothesis"]) + (" (kept)" if r.get("kept") else ""),
                 fmt.significant(r["cost"], 6) if "cost" in r else "failed",
                 "; ".join(r.get("implausible") or []) or r.get("error", "plausible")]
                for r in restarts if "hypothesis" in r]
        html.append("<p>The first solve ended implausibly or failed; it was restarted from the other starting "
                    "hypotheses and the best kept.</p>")
        html.append(_table(["hypothesis", "cost", "outcome"], rows))
        html += [f"<p class=warnbox>{e(r['note'])}</p>" for r in restarts if "note" in r]
    html.append("</section>")
    return "".join(html)


def _solution_text(p, sf: float) -> str:
    """'name = estimate \u00b1 sigma' of a parameter, formatted as in its parameter table."""
    if p.undetermined or not p.estimated:
        why = "undetermined" if p.undetermined else "fixed"
        return f"{p.name} = {fmt.value_text(p.name, p.value, None, p.unit)} ({why})"
    sig = None if p.sigma is None else p.sigma * sf
    text = f"{p.name} = {fmt.value_text(p.name, p.value, sig, p.unit)}"
    return text if sig is None else f"{text} \u00b1 {fmt.sigma_with_unit(sig, p.unit)}"


def _state_text(p) -> str:
    if p.state == "prior":
        if p.prior_value is not None:
            return (f"prior {fmt.value_text(p.name, p.prior_value, p.prior_sigma, p.unit)} \u00b1 "
                    f"{fmt.sigma_with_unit(p.prior_sigma, p.unit)}")
        return "prior"
    return p.state


def _param_table(v: Variable, sf: float) -> str:
    est = [p for p in v.parameters if p.estimated]
    fixed = [p for p in v.parameters if not p.estimated]
    rows, classes = [], []
    for p in est:
        sig = None if p.sigma is None else p.sigma * sf
        state = e(_state_text(p))
        if p.undetermined:
            state += ' <span class="badge bad">undetermined</span>'
        rows.append([f'<span title="{e(p.description)}">{e(p.name)}</span>',
                     e(fmt.value_text(p.name, p.value, sig, p.unit)),
                     "undetermined" if p.undetermined else e(fmt.sigma_with_unit(sig, p.unit)), state,
                     f'<span class="desc">{e(p.description)}</span>'])
        classes.append("undetermined" if p.undetermined else "")
    html = [_table(["parameter", "estimate", "\u03c3", "state", "meaning"], rows, cls="params", raw=True,
                   row_classes=classes, num_cols=(1, 2))] if rows else ["<p>No parameter of "
                                                                        f"{e(v.name)} was estimated.</p>"]
    if fixed:
        html.append('<p class="fixed">Held fixed: ' + ", ".join(
            f"{e(p.name)} = {e(fmt.value_text(p.name, p.value, None, p.unit))}" for p in fixed) + "</p>")
    if v.correlation is not None and len(v.corr_labels) > 1:
        r = v.correlation
        pairs = []
        n = len(v.corr_labels)
        for i in range(n):
            for j in range(i + 1, n):
                if np.isfinite(r[i, j]) and abs(r[i, j]) >= 0.9:
                    pairs.append((abs(r[i, j]), i, j))
        pairs.sort(reverse=True)
        if pairs:
            short = [lab.split(".", 1)[-1] for lab in v.corr_labels]
            html.append('<p class="corr">Strong correlations (|\u03c1| \u2265 0.9): ' + ", ".join(
                f"{e(short[i])} \u2013 {e(short[j])} " + f"{r[i, j]:+.3f}".replace("-", fmt.MINUS)
                for _, i, j in pairs[:12]) + "</p>")
    return "".join(html)


def parameters(c: Content, o: Options) -> str:
    sf = _sigma_factor(c, o)
    html = ['<section id="parameters"><h2>Parameters</h2>',
            '<p class="note">Angles: large values in degrees (with D\u00b0M\u2032S\u2033), small ones and all '
            "sigmas in arcseconds; lengths in metres with sigmas in millimetres. Hover a name for its meaning; "
            "signs follow docs/conventions.md.</p>"]
    for v in c.stations:
        cam = f" (camera{'s' if len(v.cameras) > 1 else ''} {e(', '.join(v.cameras))})" if v.cameras else ""
        html.append(f'<h3 id="station-{e(v.name)}">Station {e(v.name)}{cam}</h3>')
        html.append(_param_table(v, sf))
        for m in (m for m in c.mounts if m.station == v.name):
            html.append(f'<h4 id="mount-{e(m.name)}">Mount of camera {e(m.camera)} on station {e(v.name)}</h4>')
            html.append(_param_table(m, sf))
    for v in c.cameras:
        dist = f" ({e(v.distortion)} distortion)" if v.distortion else ""
        html.append(f'<h3 id="camera-{e(v.name)}">Camera {e(v.name)}{dist}</h3>')
        html.append(_param_table(v, sf))
    poses = c.data.get("poses") or {}
    if poses:
        html.append(f'<h3 id="free-images">Free images ({len(poses)})</h3>')
        html.append('<p class="note">Each image\'s projection centre and its rotation as photogrammetry\'s omega, phi, '
                    "kappa (docs/conventions.md, \"Free cameras\"); sigmas of the centre in millimetres and of the "
                    "angles in arcseconds.</p>")
        rows = []
        for name, entry in poses.items():
            par = entry["parameters"]
            held, sig_m, sig_rad = pose_sigmas(entry)
            sig = sig_m + sig_rad
            rows.append([e(name)] + [f"{par[k]['value']:.4f}" for k in ("x", "y", "z")]
                        + (["held"] * 3 if held else [fmt.sigma_text(None if x is None else fmt.mm(x * sf)) for x in sig[:3]])
                        + [f"{a:.5f}" for a in entry["omega_phi_kappa_deg"]]
                        + (["held"] * 3 if held else [fmt.sigma_text(None if x is None else float(arcsec_from_rad(x * sf)))
                                                      for x in sig[3:]]))
        html.append(_table(["image", "x m", "y m", "z m", "\u03c3x mm", "\u03c3y mm", "\u03c3z mm", "omega \u00b0",
                            "phi \u00b0", "kappa \u00b0", "\u03c3omega \u2033", "\u03c3phi \u2033",
                            "\u03c3kappa \u2033"], rows,
                           raw=True))
        note = gimbal_note(poses)
        if note:
            html.append(f'<p class="note">{e(note)}</p>')
    if not c.stations and not c.cameras:
        html.append("<p>The result file holds no stations or cameras.</p>")
    html.append("</section>")
    return "".join(html)


# ----------------------------------------------------------------------------------- points
def _ellipse(cov2: np.ndarray, c: Content, o: Options):
    """(a, b, azimuth) of the horizontal confidence ellipse (m, m, rad) or None."""
    if cov2 is None or not np.all(np.isfinite(cov2)):
        return None
    vf = c.statistics.get("variance_factor")
    dof = c.statistics.get("dof")
    if _statistics is not None:
        if o.aposteriori and dof and dof > 0 and vf:
            r = _statistics.confidence_ellipse(cov2, o.confidence, dof=int(dof), variance_factor=vf)
        else:
            r = _statistics.confidence_ellipse(cov2, o.confidence)
        return float(r.semi_axes[0]), float(r.semi_axes[1]), r.azimuth
    k = math.sqrt(chi2_quantile(o.confidence, 2)) * _sigma_factor(c, o)  # pragma: no cover
    w, V = np.linalg.eigh(0.5 * (cov2 + cov2.T))
    w = np.clip(w, 0, None)
    return k * math.sqrt(w[1]), k * math.sqrt(w[0]), math.atan2(V[0, 1], V[1, 1]) % math.pi


def points(c: Content, o: Options) -> str:
    html = ['<section id="points"><h2>Points and error ellipses</h2>']
    if not c.points:
        html.append("<p>The result file holds no points.</p></section>")
        return "".join(html)
    sf = _sigma_factor(c, o)
    k1 = float(normal_quantile(0.5 + o.confidence / 2))
    if o.aposteriori and c.statistics.get("dof"):
        k1 = float(t_quantile(0.5 + o.confidence / 2, int(c.statistics["dof"]))) * sf
    items, rows = [], []
    for pt in sorted(c.points, key=lambda p: _natural(p.name)):
        style = "fixed" if pt.fixed else ("control" if pt.kind == "control" else "unknown")
        ell = _ellipse(pt.cov_m2[:2, :2], c, o) if pt.cov_m2 is not None else None
        items.append((pt.name, pt.xyz_m, ell, style))
        sig = np.sqrt(np.clip(np.diag(pt.cov_m2), 0, None)) * sf if pt.cov_m2 is not None else None
        sig_t = ["\u2014"] * 3 if sig is None else [fmt.sigma_text(fmt.mm(s)) for s in sig]
        rows.append([pt.name, {"fixed": "fixed", "control": "control (prior)", "unknown": "estimated"}[style],
                     *(fmt.number(x, 4) for x in pt.xyz_m), *sig_t,
                     fmt.sigma_text(fmt.mm(ell[0])) if ell else "\u2014",
                     fmt.sigma_text(fmt.mm(ell[1])) if ell else "\u2014",
                     f"{float(deg_from_rad(ell[2])):.1f}{fmt.DEG}" if ell else "\u2014",
                     fmt.sigma_text(fmt.mm(k1 * sig[2])) if sig is not None else "\u2014"])
    stations = []
    for s in c.stations:
        if all(s.get(n) is not None for n in ("x", "y", "z")):
            stations.append((s.name, np.array([s.get(n).value for n in ("x", "y", "z")])))
    with_ell = sum(1 for it in items if it[2] is not None)
    html.append(svgplot.plan_view(items, stations, confidence=o.confidence,
                                  title=f"Plan view: {len(c.points)} points"
                                        + (f", {len(stations)} stations" if stations else ""),
                                  clip_id="planclip", label_points=len(items) <= 80, compass=_compass(c)))
    level = f"{o.confidence * 100:g} %"
    direction = "azimuth of a" if _compass(c) else "direction of a"
    if with_ell:
        html.append(f"<p>{with_ell} of {len(c.points)} points have a covariance; their horizontal {level} "
                    "confidence ellipses are drawn magnified (the bar gives the scale). The table gives the "
                    f"semi-axes a \u2265 b, the {direction} (clockwise from "
                    f"{'north' if _compass(c) else 'the y axis'}) and the {level} half-interval of the height.</p>")
    else:
        html.append(f"<p>None of the {len(c.points)} points has a covariance in the result file (fixed points, "
                    "or covariances not computed), so no error ellipses are drawn.</p>")
    shown = rows[:o.max_point_rows]
    html.append(_table(["point", "kind", "x [m]", "y [m]", "z [m]", "\u03c3x [mm]", "\u03c3y [mm]", "\u03c3z [mm]",
                        "a [mm]", "b [mm]", direction, "\u00b1z [mm]"], shown, cls="points",
                       num_cols=tuple(range(2, 12))))
    if len(rows) > len(shown):
        html.append(f"<p class=note>{len(rows) - len(shown)} more points are in the result file.</p>")
    html.append("</section>")
    return "".join(html)


def _natural(name: str):
    """'T10' after 'T9'."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", name) if t]


# ----------------------------------------------------------------------------------- residuals
def _component_sigma(f: Family, mask) -> float | None:
    """The typical a-priori sigma of one residual component (internal unit): median |raw / whitened|."""
    raw, wh = f.raw[mask], f.whitened[mask]
    ok = np.isfinite(raw) & np.isfinite(wh) & (np.abs(wh) > 1e-12)
    if not ok.any():
        return None
    return float(np.median(np.abs(raw[ok] / wh[ok])))


def _histogram(values: np.ndarray, title: str, prefix: str, xlabel: str) -> str:
    """Density histogram (step outline) of normalised residuals with the N(0, 1) density over it."""
    v = values[np.isfinite(values)]
    lim = 5.0
    width = 0.25 if v.size >= 400 else 0.5 if v.size >= 60 else 1.0
    edges = np.arange(-lim, lim + width / 2, width)
    counts, _ = np.histogram(np.clip(v, -lim + 1e-9, lim - 1e-9), edges)
    dens = counts / max(v.size, 1) / width
    sx = np.concatenate([[edges[0]], np.repeat(edges, 2)[1:-1], [edges[-1]]])
    sy = np.concatenate([[0.0], np.repeat(dens, 2), [0.0]])
    g = np.linspace(-lim, lim, 161)
    pdf = np.exp(-0.5 * g**2) / math.sqrt(2 * math.pi)
    out = int(np.sum(np.abs(v) >= lim))
    label = f"observed (n = {v.size}" + (f", {out} beyond \u00b1{lim:g}, in the end bins" if out else "") + ")"
    top = max(0.4, float(dens.max()) if dens.size else 0.0) * 1.3  # headroom: the legend sits top left
    ax = Axes([Series(sx, sy, label, marker=False, width=1.6),
               Series(g, pdf, "N(0, 1)", dash="5,3", marker=False, color="#555")],
              title=title, xlabel=xlabel, ylabel="density", xlim=(-lim, lim), ylim=(0.0, top))
    return _inline_svg(figure_svg([ax], ncols=1, panel_width=380, panel_height=352, shared_legend=False),
                       prefix)


def _station_keys(c: Content, f: Family) -> list[str | None]:
    """The family's stations in the result's station order; None (unassigned) last."""
    present = set(f.stations)
    order = [s.name for s in c.stations if s.name in present]
    order += sorted(k for k in present if k is not None and k not in order)
    return order + ([None] if None in present else [])


def _groups(c: Content, f: Family) -> list[tuple[str, str | None, np.ndarray]]:
    """The family's observations as the residual section shows them, (by, key, mask (M,) bool): per station
    (``by`` 'station'), the pixel observations of free images per camera (``by`` 'camera': one image size,
    one lens), and the rest of the family as one (``by`` 'family', key None)."""
    out = []
    for s in _station_keys(c, f):
        mask = np.array([x == s for x in f.stations])
        if s is not None:
            out.append(("station", s, mask))
        elif f.unit == "px" and f.cameras is not None and all(f.cameras[j] is not None for j in np.flatnonzero(mask)):
            for cam in dict.fromkeys(f.cameras[j] for j in np.flatnonzero(mask)):
                out.append(("camera", cam, mask & np.array([x == cam for x in f.cameras])))
        else:
            out.append(("family", None, mask))
    return out


def residuals_title(c: Content) -> str:
    """'Residuals per station', '... per station and camera' (free images too), '... per camera' (free images
    alone) or '... per observation family' (neither)."""
    by = {b for f in c.families for b, _, _ in _groups(c, f)}
    words = [w for w in ("station", "camera") if w in by]
    return "Residuals per " + (" and ".join(words) if words else "observation family")


def _camera_of(c: Content, f: Family, idx: np.ndarray) -> str | None:
    """The one camera of the observations ``idx`` of ``f`` (their own, or their station's), None if not one."""
    if f.cameras is not None:
        cams = {f.cameras[j] for j in idx}
    else:
        cams = {cam for s in {f.stations[j] for j in idx} for st in c.stations if st.name == s for cam in st.cameras}
    if len(cams) == 1:
        return next(iter(cams))
    return c.cameras[0].name if len(c.cameras) == 1 and not cams else None


def _image_size(c: Content, f: Family, mask) -> tuple[float, float]:
    """(width, height) px of the camera of the observations ``f[mask]``: from the result file, else at least
    twice the principal point and the extent of the observed pixels."""
    cam = _camera_of(c, f, np.flatnonzero(mask))
    sizes = image_sizes(c.data)
    if cam in sizes:
        return sizes[cam]
    uv = f.uv_px[mask]
    w, h = float(np.nanmax(uv[:, 0])) * 1.02, float(np.nanmax(uv[:, 1])) * 1.02
    var = next((v for v in c.cameras if v.name == cam), None)
    if var is not None and var.get("cx_px") is not None and var.get("cy_px") is not None:
        w, h = max(w, 2.0 * var.get("cx_px").value), max(h, 2.0 * var.get("cy_px").value)
    return w, h


def _family_figures(c: Content, o: Options, f: Family, mask: np.ndarray, what: str, prefix: str) -> str:
    """Scatter (2-component families in px or rad), residuals in the image (with uv_px), histogram."""
    figs = []
    flagged = _flags(f, mask, o.critical)
    scale, unit = fmt.display_scale(f.unit)
    if f.dim == 2 and f.unit in ("px", "rad"):
        sig = _component_sigma(f, mask)
        labels = ("\u0394u", "\u0394v") if f.unit == "px" else ("right", "up")
        figs.append(svgplot.residual_scatter(f.raw[mask] * scale, flagged, sigma=None if sig is None else sig * scale,
                                             unit=unit, title=f"Residual vectors: {what}", labels=labels,
                                             y_down=f.unit == "px", clip_id=f"{prefix}s"))
        if f.uv_px is not None and f.unit == "px":
            figs.append(svgplot.residual_quiver(f.uv_px[mask], f.raw[mask], flagged, image_size=_image_size(c, f, mask),
                                                title=f"In the image: {what}", clip_id=f"{prefix}q"))
    figs.append(_histogram(f.normalised[mask].reshape(-1), f"Normalised residuals: {what}", prefix,
                           "w-test value" if (f.w_test is not None or f.redundancy is not None) else
                           "normalised residual v/\u03c3"))
    return '<div class="figs">' + "".join(f'<figure>{s}</figure>' for s in figs) + "</div>"


def _stats_line(f: Family, mask, o: Options) -> str:
    n = int(mask.sum())
    parts = [f"{n} observations", f"RMS residual {_rms_text(f, mask)}"]
    if f.angular_arcsec is not None:
        parts.append(f"RMS angle {fmt.significant(_rms(f.angular_arcsec[mask]), 3)}{fmt.ARCSEC}")
    parts.append(f"RMS v/\u03c3 {fmt.significant(_rms(f.whitened[mask]), 3)}")
    nflag = int(np.sum(_flags(f, mask, o.critical)))
    parts.append(f"{nflag} above {o.critical:.2f}")
    return "<p class=stats>" + e(" \u00b7 ".join(parts)) + "</p>"


_WHOSE = {"station": "station's", "camera": "free camera's", "family": "family's"}


def residuals(c: Content, o: Options) -> str:
    html = [f'<section id="residuals"><h2>{e(residuals_title(c))}</h2>']
    if not c.families:
        html.append("<p>The result file holds no residuals.</p></section>")
        return "".join(html)
    groups = [(f, g) for f in c.families for g in _groups(c, f)]
    whose = [w for b, w in _WHOSE.items() if any(g[0] == b for _, g in groups)]
    html.append("<p>Residuals are predicted minus observed. Each " + " and each ".join(whose[:2])
                + " residual vectors are plotted from the origin (pixel residuals with v pointing down, as in the "
                "image) with circles at 1 and 3 a-priori sigmas; red marks observations whose test value exceeds "
                f"{o.critical:.2f}. The histograms compare the normalised residuals with the standard normal "
                "density.</p>")
    for k, (f, (by, key, mask)) in enumerate(groups):
        if not mask.any():
            continue
        what = f"{key} \u00b7 {f.name}" if key is not None else f.name
        if by == "station":
            title = f"Station {key}: {f.name}"
        elif by == "camera":
            title = f"Camera {key}: {f.name}"
        else:
            title = f"{f.name} ({f.group})" if f.group and f.group not in f.name else f.name
        html.append(f'<h3 id="res-{k}">{e(title)}</h3>')
        html.append(_stats_line(f, mask, o))
        html.append(_family_figures(c, o, f, mask, what, f"f{k}"))
    html.append("</section>")
    return "".join(html)


@dataclass
class _Image:
    """The observations ``idx`` of one image in family ``f`` (station None for a free image)."""

    f: Family
    station: str | None
    name: str
    idx: np.ndarray
    camera: str | None
    rms: float  # px, per coordinate
    largest: float  # px, the longest residual vector
    test_max: float
    flagged: int


def _images(c: Content, o: Options) -> list[_Image]:
    """Every image of the pixel families (images, free images, pole images, collimator stars), the one with the
    largest RMS residual first."""
    groups = {}
    for f in c.families:
        if f.unit != "px":
            continue
        for j, (s, img) in enumerate(zip(f.stations, f.images)):
            if img is not None:
                groups.setdefault((f.index, s, img), []).append(j)
    fam_by_index = {f.index: f for f in c.families}
    out = []
    for (fi, s, img), idx in groups.items():
        f = fam_by_index[fi]
        idx = np.array(idx)
        nw = _row_max(f.normalised[idx])
        length = np.linalg.norm(f.raw[idx], axis=1)
        out.append(_Image(f, s, img, idx, _camera_of(c, f, idx), _rms(f.raw[idx]),
                          float(np.nanmax(length)) if np.isfinite(length).any() else float("nan"),
                          float(np.nanmax(nw)) if np.isfinite(nw).any() else float("nan"),
                          int(np.sum(_flags(f, idx, o.critical)))))
    out.sort(key=lambda t: -t.rms if np.isfinite(t.rms) else 0.0)
    return out


def images(c: Content, o: Options) -> str:
    html = ['<section id="images"><h2>Residuals per image</h2>']
    if not any(f.unit == "px" for f in c.families):
        html.append("<p>There are no image observations.</p></section>")
        return "".join(html)
    imgs = _images(c, o)
    if not imgs:
        html.append("<p>The result file does not say which image each observation belongs to (no 'images' "
                    "list in its residuals, no observation record naming them and no image in the observation "
                    f"labels); the plots of '{e(residuals_title(c))}' above show every image observation.</p>"
                    "</section>")
        return "".join(html)
    counts = [t.idx.size for t in imgs]
    if max(counts) == 1:
        html.append(f"<p>Each of the {len(imgs)} images holds a single observation (one target per "
                    f"pointing), so a plot per image would show one arrow; the plots of '{e(residuals_title(c))}' "
                    "above show them together, and the blunder list names the images of the largest residuals.</p>"
                    "</section>")
        return "".join(html)
    free = sum(t.station is None for t in imgs)
    kinds = (f" ({len(imgs) - free} of theodolite-cameras, {free} free)" if 0 < free < len(imgs) else
             " (free)" if free else "")
    shown = imgs[:o.max_image_rows]
    listed = ("the table lists them all" if len(shown) == len(imgs) else
              f"the table lists the {len(shown)} with the largest")
    # the families take turns: a theodolite-camera's larger pixels would otherwise leave no free image drawn
    ranked = {}
    for t in imgs:
        ranked.setdefault(t.f.index, []).append(t)
    drawn = [t for turn in zip_longest(*ranked.values()) for t in turn if t is not None][:o.max_images]
    turns = " (taking turns among the families)" if len(ranked) > 1 else ""
    html.append(f"<p>{len(imgs)} images{kinds} with {min(counts)} to {max(counts)} observations each. The "
                f"{len(drawn)} images with the largest RMS residual (per coordinate, in pixels){turns} are drawn "
                f"below; {listed}. The largest residual is the longest residual vector of the image; the last "
                f"column counts its observations above {o.critical:.2f}.</p>")
    stations = free < len(imgs)
    header = (["station"] if stations else []) + ["image", "camera", "family", "observations", "RMS residual",
                                                  "largest residual", _test_name(c) + " max",
                                                  f"> {o.critical:.2f}"]
    trs = [([t.station or "\u2014"] if stations else [])
           + [t.name, t.camera or "\u2014", t.f.name, str(t.idx.size), _amount(t.rms, "px"),
              _amount(t.largest, "px"), test_value_text(t.test_max, o.critical) if abs(t.test_max - o.critical) < 0.01
              else fmt.significant(t.test_max, 3), str(t.flagged)] for t in shown]
    first = 4 if stations else 3
    html.append(_table(header, trs, cls="images", num_cols=tuple(range(first, first + 5)),
                       row_classes=["suspect" if t.flagged else "" for t in shown]))
    html.append('<div class="figs">')
    for n, t in enumerate(drawn):
        f = t.f
        mask = np.zeros(len(f), bool)
        mask[t.idx] = True
        flagged = _flags(f, mask, o.critical)
        scale, unit = fmt.display_scale(f.unit)
        sig = _component_sigma(f, mask)
        what = f"{t.station} image {t.name}" if t.station else f"image {t.name}"
        if f.uv_px is not None:
            plot = svgplot.residual_quiver(f.uv_px[mask], f.raw[mask], flagged, image_size=_image_size(c, f, mask),
                                           title=what, clip_id=f"im{n}", width=330)
        else:
            plot = svgplot.residual_scatter(f.raw[mask] * scale, flagged, sigma=None if sig is None else sig * scale,
                                            unit=unit, title=what, y_down=True, clip_id=f"im{n}", size=250)
        html.append(f"<figure>{plot}</figure>")
    html.append("</div></section>")
    return "".join(html)


# ----------------------------------------------------------------------------------- blunders
def _vec(items) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else "(" + ", ".join(items) + ")"


def _blunder_cells(f: Family, j: int) -> list[str]:
    """Residual, angle, test value and redundancy cells of observation ``j`` of ``f`` ('not tested' for
    the components without a test value because their redundancy is too small)."""
    res = _residual_text(f, j)
    ang = (_vec(fmt.significant(x, 3) for x in f.angular_arcsec[j]) + fmt.ARCSEC
           if f.angular_arcsec is not None else "\u2014")
    norm = (_vec(fmt.number(x, 2) if ok else "not tested" for x, ok in zip(f.normalised[j], f.tested[j]))
            if f.tested[j].any() else "not tested")
    # two significant digits for small ones: 0.0047 and 0.012 are on either side of a minimum of 0.01
    red = (_vec(fmt.number(x, 2) if abs(x) >= 0.1 else fmt.significant(x, 2) for x in f.redundancy[j])
           if f.redundancy is not None else "\u2014")
    return [res, ang, norm, red]


def blunders(c: Content, o: Options, named: int = 5) -> str:
    """The observations ranked by their largest test value, and those with no row tested (``named`` of
    them named in the text)."""
    html = ['<section id="blunders"><h2>Blunder list</h2>']
    if not c.families:
        html.append("<p>The result file holds no residuals.</p></section>")
        return "".join(html)
    has_w = any(f.w_test is not None or f.redundancy is not None for f in c.families)
    entries, untested = [], []
    total = n_rows = n_untested = partly = 0
    for f in c.families:
        worst = _row_max(f.normalised)  # NaN where no row of the observation is tested
        total += len(f)
        n_rows += f.raw.size
        n_untested += int(np.sum(~f.tested))
        partly += int(np.sum(f.tested.any(axis=1) & ~f.tested.all(axis=1)))
        for j in np.flatnonzero(np.isfinite(worst)):
            entries.append((float(worst[j]), f, int(j)))
        untested += [(f, int(j)) for j in np.flatnonzero(~f.tested.any(axis=1))]
    entries.sort(key=lambda t: -t[0])
    n_over = sum(1 for t in entries if t[0] > o.critical)
    name = "Baarda's w-test" if has_w else "the normalised residual v/\u03c3"
    html.append(f"<p>{n_over} of {total} observations exceed {o.critical:.2f} in {e(name)} (two-sided, "
                f"\u03b1 = {o.alpha * 100:g} % per test). The {min(o.max_blunders, len(entries))} largest are "
                "listed.")
    if not has_w:
        html.append(" The result file holds no redundancy numbers, so the test uses v/\u03c3, which is smaller "
                    "than the w-test value v/\u03c3\u1d65 (the residual's own sigma is smaller than the "
                    "observation's); a marginal blunder may therefore stay below the bound.")
    html.append("</p>")
    if n_untested:
        first = ", ".join(f.labels[j] for f, j in untested[:named])
        more = f" and {len(untested) - named} more" if len(untested) > named else ""
        html.append(f"<p>{n_untested} of {n_rows} residual rows are not tested ({e(_untested_why(c))}): no "
                    "blunder of a detectable size moves their w, so they have no test value and are not ranked. "
                    + (f"No row of {len(untested)} observation(s) is tested: {e(first)}{e(more)} (listed after "
                       "the ranking). " if untested else "")
                    + (f"{partly} ranked observation(s) have rows not tested, marked in the w column."
                       if partly else "") + "</p>")
    # a result of free images alone has no station column (a free image's label names its image)
    stations = any(s is not None for f in c.families for s in f.stations)

    def where(f, j):
        return [f.stations[j] or "\u2014"] if stations else []

    rows, classes = [], []
    for rank, (t, f, j) in enumerate(entries[:o.max_blunders], 1):
        verdict = []
        if t > o.critical:
            verdict.append("suspect")
        if f.weights[j] < 0.999:
            verdict.append(f"down-weighted to {f.weights[j]:.2f}")
        verdict = ", ".join(verdict) or "ok"
        if not f.tested[j].all():
            verdict += f"; not tested where marked (redundancy below {_min_redundancy(c):g})"
        rows.append([str(rank), f.labels[j], f.name, *where(f, j), *_blunder_cells(f, j), verdict])
        classes.append("suspect" if t > o.critical else "")
    header = ["#", "observation", "family", *(["station"] if stations else []), "residual", "angle",
              "w" if has_w else "v/\u03c3", "redundancy", "verdict"]
    cols = tuple(k + stations for k in (3, 4, 5, 6))
    html.append(_table(header, rows, cls="blunders", row_classes=classes, num_cols=(0, *cols)))
    if untested:
        shown = untested[:o.max_blunders]
        which = (f"The {len(shown)} observations" if len(shown) == len(untested) else
                 f"The first {len(shown)} of the {len(untested)} observations")
        html.append(f"<h3>Not tested</h3><p>{which} with no row tested, in the order of the result file.</p>")
        html.append(_table(header, [["\u2014", f.labels[j], f.name, *where(f, j), *_blunder_cells(f, j),
                                     f"not tested ({_untested_why(c, 'it')})"] for f, j in shown],
                           cls="untested", num_cols=cols))
    html.append("</section>")
    return "".join(html)


# ----------------------------------------------------------------------------------- iterations
def iterations(c: Content, o: Options) -> str:
    its = c.solver.get("iterations", [])
    html = ['<section id="iterations"><h2>Iteration log</h2>']
    if not its:
        html.append("<p>The result file holds no iteration log.</p></section>")
        return "".join(html)
    x = [0.0] + [float(it.get("iteration", k + 1)) for k, it in enumerate(its)]
    c0 = c.statistics.get("cost_initial")
    y = [c0 if c0 is not None else math.nan] + [float(it["cost"]) for it in its]
    acc = [bool(it.get("accepted", True)) for it in its]
    series = [Series(np.array(x), np.array(y), "cost", marker=True)]
    yy = np.array(y)
    if not all(acc):
        rej = np.array([False] + [not a for a in acc])
        series.append(Series(np.array(x)[rej], yy[rej], "rejected step", color="#d62728", marker=True, width=0.0))
    log = bool(np.all(yy[np.isfinite(yy)] > 0))
    plot = line_plot(series, title="Cost per iteration", xlabel="iteration", ylabel="cost \u00bd\u03a3w\u00b2",
                     log_y=log, legend=len(series) > 1)
    html.append(f'<div class="figs"><figure>{_inline_svg(plot, "iter")}</figure>')
    rows = [[str(int(xx)) if k else "start", fmt.significant(yv, 8),
             fmt.significant(it.get("lambda"), 3) if it and it.get("lambda") is not None else "\u2014",
             fmt.significant(it.get("step"), 3) if it and it.get("step") is not None else "\u2014",
             ("yes" if it.get("accepted", True) else "no") if it else "\u2014"]
            for k, (xx, yv, it) in enumerate(zip(x, y, [None] + its))]
    html.append('<div class="iters">' + _table(["iteration", "cost", "\u03bb (damping)", "step norm",
                                                  "accepted"], rows, num_cols=(0, 1, 2, 3)) + "</div></div>")
    html.append("</section>")
    return "".join(html)
