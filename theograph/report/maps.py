"""The report's direction-uncertainty maps: the ``direction_uncertainty`` section of a result file
(:mod:`theograph.direction_uncertainty`) drawn as SVG grids of cells (a colour and the number per cell,
with the error ellipse's shape and orientation drawn in it) and a line plot over the elevation.

:func:`grid_svg` draws any value over a grid (the image's pixels, or azimuth x elevation); ``theograph
diff`` draws its difference maps with it too.
"""

from __future__ import annotations

import math
from html import escape

import numpy as np

from theograph.report.plotting import PALETTE, Axes, Series, figure_svg
from theograph.report.svg import _open, _t, _title

LOW, HIGH = (255, 255, 255), (214, 96, 39)  # cell colours from the smallest to the largest value
GRID_FRAME = "#667788"  # not the residual plots' frame colour, which the report's browser test counts


def _colour(f: float) -> str:
    f = min(max(f, 0.0), 1.0)
    r, g, b = (round(lo + f * (hi - lo)) for lo, hi in zip(LOW, HIGH))
    return f"#{r:02x}{g:02x}{b:02x}"


def _number(v: float) -> str:
    if not math.isfinite(v):
        return "\u2013"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.1f}" if abs(v) >= 1 else f"{v:.2f}"


def grid_svg(values, x_labels, y_labels, *, title: str, xlabel: str, ylabel: str, unit: str,
             ellipses=None, vmax: float | None = None, cell: float = 44.0) -> str:
    """One ``<svg>`` of ``values`` (ny, nx) as coloured cells with their numbers, rows top to bottom in
    the order of ``y_labels`` (ny,) and columns of ``x_labels`` (nx,) (text).  ``ellipses``: (major, minor,
    orientation_deg) arrays (ny, nx) drawn as ellipses in the cells (scaled so that the largest major
    axis fills a cell; the orientation from the horizontal towards up); ``vmax``: the value of the
    strongest colour (default the largest)."""
    v = np.asarray(values, float)
    ny, nx = v.shape
    left, top, right, bottom = 58.0, 28.0, 12.0, 54.0
    width, height = left + nx * cell + right, top + ny * cell + bottom
    out = _open(width, height, title, "plot sigma-grid")
    out.append(_title(title, width))
    finite = v[np.isfinite(v)]
    hi = float(vmax) if vmax is not None else (float(finite.max()) if finite.size else 1.0)
    lo = float(finite.min()) if finite.size and vmax is None else 0.0
    span = hi - lo if hi > lo else 1.0
    scale = None
    if ellipses is not None:
        major = np.asarray(ellipses[0], float)
        big = float(np.nanmax(major)) if np.isfinite(major).any() else 0.0
        scale = 0.34 * cell / big if big > 0 else None
    for i in range(ny):
        for j in range(nx):
            x, y = left + j * cell, top + i * cell
            val = float(v[i, j])
            fill = _colour((val - lo) / span) if math.isfinite(val) else "#eeeeee"
            out.append(f'<rect x="{_t(x)}" y="{_t(y)}" width="{_t(cell)}" height="{_t(cell)}" fill="{fill}" '
                       'stroke="#ffffff" stroke-width="1"/>')
            if scale is not None and math.isfinite(val):
                a = float(ellipses[0][i][j]) * scale
                b = max(float(ellipses[1][i][j]) * scale, 0.4)
                rot = -float(ellipses[2][i][j])  # up is towards the top of the page
                out.append(f'<ellipse cx="{_t(x + cell / 2)}" cy="{_t(y + cell * 0.4)}" rx="{_t(a)}" ry="{_t(b)}" '
                           f'transform="rotate({_t(rot)} {_t(x + cell / 2)} {_t(y + cell * 0.4)})" fill="none" '
                           'stroke="#555" stroke-width="0.8" opacity="0.7"/>')
            out.append(f'<text x="{_t(x + cell / 2)}" y="{_t(y + cell - 4)}" font-size="10" '
                       f'text-anchor="middle">{escape(_number(val))}</text>')
    out.append(f'<rect x="{_t(left)}" y="{_t(top)}" width="{_t(nx * cell)}" '
               f'height="{_t(ny * cell)}" fill="none" stroke="{GRID_FRAME}" stroke-width="1"/>')
    step_x = max(1, math.ceil(nx * 30 / (nx * cell)))
    for j, lab in enumerate(x_labels):
        if j % step_x == 0:
            out.append(f'<text x="{_t(left + (j + 0.5) * cell)}" y="{_t(top + ny * cell + 13)}" font-size="9" '
                       f'text-anchor="middle">{escape(str(lab))}</text>')
    for i, lab in enumerate(y_labels):
        out.append(f'<text x="{_t(left - 4)}" y="{_t(top + (i + 0.5) * cell + 3)}" font-size="9" '
                   f'text-anchor="end">{escape(str(lab))}</text>')
    out.append(f'<text x="{_t(left + nx * cell / 2)}" y="{_t(top + ny * cell + 28)}" font-size="11" '
               f'text-anchor="middle">{escape(xlabel)}</text>')
    cx, cy = 14.0, top + ny * cell / 2
    out.append(f'<text x="{_t(cx)}" y="{_t(cy)}" font-size="11" text-anchor="middle" '
               f'transform="rotate(-90 {_t(cx)} {_t(cy)})">{escape(ylabel)}</text>')
    out.append(f'<text x="{_t(width - 6)}" y="{_t(height - 6)}" font-size="9" fill="#555" text-anchor="end">'
               f'{escape(f"cells: {unit}, colour 0 .. {_number(hi)}" if vmax is not None else f"cells: {unit}")}'
               f'{escape("; ellipses: shape and orientation (up = up)" if scale is not None else "")}</text>')
    out.append("</svg>")
    return "\n".join(out)


def _deg_labels(values) -> list[str]:
    return [f"{float(x):g}\u00b0" for x in values]


def _ellipse_arrays(entry: dict, factor: float):
    return (factor * np.asarray(entry["major_arcsec"], float), factor * np.asarray(entry["minor_arcsec"], float),
            np.asarray(entry["orientation_deg"], float))


def camera_figures(cam: dict, factor: float = 1.0, prefix: str = "du") -> list[str]:
    """SVG elements of one camera's maps: the image grid in both faces, azimuth x elevation at the
    principal point in both faces, and the largest major axis over the azimuths against the elevation per
    pixel and face (a line plot)."""
    from theograph.report.sections import _inline_svg

    img, pts = cam["image"], cam["pointings"]
    figs = []
    faces = [f for f in ("left", "right") if f in img]
    top = max(float(np.nanmax(_ellipse_arrays(img[f], factor)[0])) for f in faces)
    a_deg, e_deg = img["pointing_deg"]
    for face in faces:
        maj, mi, th = _ellipse_arrays(img[face], factor)
        figs.append(grid_svg(maj, [f"{u:.0f}" for u in img["u_px"]], [f"{v:.0f}" for v in img["v_px"]],
                             title=f"over the image, face {face} (A {a_deg:g}\u00b0, E {e_deg:g}\u00b0)",
                             xlabel="u [px]", ylabel="v [px]", unit="major axis, arcsec", ellipses=(maj, mi, th),
                             vmax=top))
    pfaces = [f for f in ("left", "right") if f in pts]
    el = np.asarray(pts["elevation_deg"], float)
    top = max(float(np.nanmax(_ellipse_arrays(pts[f], factor)[0][0])) for f in pfaces)
    for face in pfaces:
        maj, mi, th = (x[0][::-1] for x in _ellipse_arrays(pts[face], factor))  # pixel 0, highest row on top
        figs.append(grid_svg(maj, _deg_labels(pts["azimuth_deg"]), _deg_labels(el[::-1]),
                             title=f"over the pointings at the {pts['pixels'][0]['name']}, face {face}",
                             xlabel="azimuth reading A", ylabel="elevation reading E", unit="major axis, arcsec",
                             ellipses=(maj, mi, th), vmax=top))
    series = []
    for k, px in enumerate(pts["pixels"]):
        for face, dash in zip(pfaces, (None, "5,3")):
            worst = np.nanmax(_ellipse_arrays(pts[face], factor)[0][k], axis=1)
            series.append(Series(el, worst, f"{px['name']}, face {face}", color=PALETTE[k % len(PALETTE)],
                                 dash=dash))
    ax = Axes(series, title="largest over the azimuths", xlabel="elevation reading E [deg]",
              ylabel="major axis [arcsec]")
    figs.append(_inline_svg(figure_svg([ax], ncols=1, panel_width=460, panel_height=300), f"{prefix}line"))
    return figs


def section(c, o) -> str:
    """The report section of the result's direction-uncertainty maps ('' when it has none)."""
    from theograph.report.sections import _sigma_factor, e

    du = c.data.get("direction_uncertainty")
    if not isinstance(du, dict) or not isinstance(du.get("cameras"), dict) or not du["cameras"]:
        return ""
    factor = _sigma_factor(c, o)
    scale = "a posteriori (times sigma0)" if factor != 1.0 else "a priori"
    out = ['<section id="direction-maps"><h2>Direction uncertainty</h2>',
           '<p class="note">The 1-sigma error ellipse, on the sphere, of the world direction that a pixel measures, '
           f'from the calibration\'s uncertainty alone ({e(scale)}; {e(du.get("covariance", ""))}): the encoder '
           'readings and the pixel are taken as exact, so a single measurement adds its own reading and pixel noise. '
           'Cells hold the major semi-axis in arc seconds; the ellipse in a cell shows its shape and orientation '
           '(up in the cell is up on the sphere). Calibration errors are common to every measurement: unlike '
           'noise, they do not average out over repeated measurements. See docs/direction-uncertainty.md.</p>']
    for n in du.get("notes") or []:
        out.append(f'<p class="note">{e(n)}</p>')
    for k, (name, cam) in enumerate(du["cameras"].items()):
        try:
            figs = camera_figures(cam, factor, prefix=f"du{k}")
        except (KeyError, TypeError, ValueError, IndexError):
            out.append(f'<p class="warnbox">camera {e(name)}: malformed direction_uncertainty entry</p>')
            continue
        out.append(f"<h3>Camera {e(cam.get('camera', name))} on station {e(cam.get('station', ''))}</h3>")
        out.append('<div class="figs">' + "".join(f"<figure>{f}</figure>" for f in figs) + "</div>")
    out.append("</section>")
    return "\n".join(out)
