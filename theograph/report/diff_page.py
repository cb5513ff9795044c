"""The HTML page of ``theograph diff``: two calibrations of one instrument compared
(:mod:`theograph.calibration_diff`), self-contained like the report (inline CSS and SVG, no scripts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from theograph.report.maps import grid_svg
from theograph.report.page import CSS
from theograph.report.sections import _kv, _table, e


def _num(x, digits: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _camera(name: str, mp: dict) -> str:
    out = [f"<h3>Camera {e(mp['camera'])} on station {e(mp['station'])}</h3>", '<div class="figs">']
    img, pts = mp["image"], mp["pointings"]
    a_deg, e_deg = img["pointing_deg"]
    for face in ("left", "right"):
        for key, what, unit in (("difference_arcsec", "direction difference", "arcsec"),
                                ("ratio", "difference / its sigma", "ratio")):
            values = np.asarray(img[face][key], float)
            out.append("<figure>" + grid_svg(
                values, [f"{u:.0f}" for u in img["u_px"]], [f"{v:.0f}" for v in img["v_px"]],
                title=f"{what} over the image, face {face} (A {a_deg:g}\u00b0, E {e_deg:g}\u00b0)",
                xlabel="u [px]", ylabel="v [px]", unit=unit) + "</figure>")
    el = [f"{x:g}\u00b0" for x in pts["elevation_deg"]][::-1]
    az = [f"{x:g}\u00b0" for x in pts["azimuth_deg"]]
    for face in ("left", "right"):
        for key, what, unit in (("difference_arcsec", "direction difference", "arcsec"),
                                ("ratio", "difference / its sigma", "ratio")):
            values = np.asarray(pts[face][key], float)[0][::-1]
            out.append("<figure>" + grid_svg(
                values, az, el, title=f"{what} at the {pts['pixels'][0]['name']}, face {face}",
                xlabel="azimuth reading A", ylabel="elevation reading E", unit=unit) + "</figure>")
    out.append("</div>")
    return "\n".join(out)


def render_diff_html(doc: dict) -> str:
    """The page of a :meth:`theograph.calibration_diff.CalibrationDiff.to_dict` document."""
    a, b = Path(doc["a"]).name, Path(doc["b"]).name
    if a == b:  # calibration.json of two folders: name the folders too
        a, b = (str(Path(*Path(doc[k]).parts[-2:])) for k in ("a", "b"))
    title = f"Calibration difference: {a} vs {b}"
    t = doc["chi2_test"]
    if t["chi2"] is None:
        verdict = '<p class="warnbox">No chi-square test (see the notes).</p>'
    elif t["consistent_at_5_percent"]:
        verdict = ('<p class="good">Consistent: the differences are what the two calibrations\' uncertainties '
                   f'explain (chi2 = {t["chi2"]:.2f} on {t["dof"]} degrees of freedom, p = {t["p_value"]:.3g}).</p>')
    else:
        verdict = ('<p class="badbox">Not consistent: the calibrations differ by more than their uncertainties '
                   f'(chi2 = {t["chi2"]:.2f} on {t["dof"]} degrees of freedom, p = {t["p_value"]:.3g}).</p>')
    rows = []
    for p in sorted(doc["parameters"], key=lambda p: -(p["ratio"] if p["ratio"] is not None else -1.0)):
        u, su = (f" {p[k]}" if p.get(k) else "" for k in ("unit", "sigma_unit"))
        rows.append([p["label"], _num(p["difference"], 4 if not u else 2) + u,
                     (_num(p["sigma_difference"], 4 if not su else 2) + su) if p["sigma_difference"] is not None
                     else "n/a", _num(p["ratio"], 2)])
    body = [f"<header><h1>{e(title)}</h1><p class=\"subtitle\">b \u2212 a for the parameters both calibrations "
            "estimate, and the difference of the world direction measured at a pixel. See docs/direction-uncertainty.md.</p>"
            "</header>",
            _kv([("a", e(doc["a"])), ("b", e(doc["b"])), ("covariances", e(t["covariance"]))]), verdict,
            "<h2>Parameters</h2>",
            _table(["parameter", "b \u2212 a", "sigma of the difference", "|b \u2212 a| / sigma"], rows,
                   num_cols=(1, 2, 3))]
    if doc.get("maps"):
        body.append("<h2>Direction difference</h2>")
        body.append('<p class="note">The angle between the directions the two calibrations give for the same '
                    'pixel and readings (arc seconds), and its ratio to the sigma of that difference '
                    '(sqrt(d<sup>T</sup> C<sup>\u22121</sup> d), C the two calibrations\' direction covariances '
                    'added): about 1 or below, the difference is what their uncertainties explain.</p>')
        for name, mp in doc["maps"].items():
            body.append(_camera(name, mp))
    for n in doc.get("notes") or []:
        body.append(f'<p class="note">Note: {e(n)}</p>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{e(title)}</title><style>{CSS}</style></head><body><main>"
            + "\n".join(body) + "</main></body></html>\n")
