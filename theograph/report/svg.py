"""Inline SVG plots with equal axis scales: residual vectors, residuals in the image, error ellipses.

Line-type plots (the iteration log, histograms) come from :mod:`theograph.report.plotting`; these are the plots it
does not draw: scatter plots whose axes must share one scale (a residual vector's direction matters),
arrows at image positions, and a plan view with error ellipses.  Every function returns one ``<svg>``
element as text, to be placed inside HTML (no XML prolog); all text is escaped.

The plot frames of residual plots are stroked in :data:`FRAME_COLOR`; the report's browser test finds the
plot areas in a screenshot by that colour.
"""

from __future__ import annotations

import math
from html import escape

import numpy as np

from theograph.report.plotting import PALETTE, nice_ticks
from theograph.units import deg_from_rad, from_internal

FRAME_COLOR = "#334455"
POINT_COLOR = PALETTE[0]
FLAG_COLOR = PALETTE[1]
GRID = "#e6e6e6"
FONT = 'font-family="Helvetica, Arial, sans-serif"'


def _t(x: float) -> str:
    return f"{x:.2f}"


def _tick_text(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e5 or a < 1e-3:
        return f"{v:.0e}".replace("e-0", "e-").replace("e+0", "e").replace("e+", "e")
    return f"{v:.6g}".replace("-", "\u2212")


class _Map:
    """Data -> pixel map with one scale for both axes; ``y_down`` for image coordinates."""

    def __init__(self, xlim, ylim, box, y_down=False):
        (x0, x1), (y0, y1) = xlim, ylim
        bx, by, bw, bh = box
        self.scale = min(bw / max(x1 - x0, 1e-300), bh / max(y1 - y0, 1e-300))
        self.ox = bx + (bw - (x1 - x0) * self.scale) / 2 - x0 * self.scale
        w_used, h_used = (x1 - x0) * self.scale, (y1 - y0) * self.scale
        self.box = (bx + (bw - w_used) / 2, by + (bh - h_used) / 2, w_used, h_used)
        self.x0, self.x1, self.y0, self.y1, self.y_down = x0, x1, y0, y1, y_down
        top = self.box[1]
        self.oy = top - y0 * self.scale if y_down else top + y1 * self.scale

    def x(self, v):
        return self.ox + np.asarray(v, float) * self.scale

    def y(self, v):
        v = np.asarray(v, float)
        return self.oy + v * self.scale if self.y_down else self.oy - v * self.scale


def _open(width, height, title_attr: str, cls: str) -> list[str]:
    return [f'<svg xmlns="http://www.w3.org/2000/svg" class="{cls}" width="{width:.0f}" height="{height:.0f}" '
            f'viewBox="0 0 {width:.0f} {height:.0f}" role="img" aria-label="{escape(title_attr)}" {FONT}>',
            f'<rect width="{width:.0f}" height="{height:.0f}" fill="white"/>']


def _axes(m: _Map, xt, yt, xlabel, ylabel, clip_id) -> list[str]:
    bx, by, bw, bh = m.box
    out = [f'<clipPath id="{clip_id}"><rect x="{_t(bx)}" y="{_t(by)}" width="{_t(bw)}" height="{_t(bh)}"/>'
           '</clipPath>']
    for t in xt:
        u = float(m.x(t))
        if bx - 0.5 <= u <= bx + bw + 0.5:
            out.append(f'<line x1="{_t(u)}" y1="{_t(by)}" x2="{_t(u)}" y2="{_t(by + bh)}" stroke="{GRID}"/>')
            out.append(f'<text x="{_t(u)}" y="{_t(by + bh + 14)}" font-size="10" text-anchor="middle">'
                       f'{escape(_tick_text(t))}</text>')
    for t in yt:
        v = float(m.y(t))
        if by - 0.5 <= v <= by + bh + 0.5:
            out.append(f'<line x1="{_t(bx)}" y1="{_t(v)}" x2="{_t(bx + bw)}" y2="{_t(v)}" stroke="{GRID}"/>')
            out.append(f'<text x="{_t(bx - 5)}" y="{_t(v + 3.5)}" font-size="10" text-anchor="end">'
                       f'{escape(_tick_text(t))}</text>')
    if xlabel:
        out.append(f'<text x="{_t(bx + bw / 2)}" y="{_t(by + bh + 30)}" font-size="11" text-anchor="middle">'
                   f'{escape(xlabel)}</text>')
    if ylabel:
        cx, cy = bx - 40, by + bh / 2
        out.append(f'<text x="{_t(cx)}" y="{_t(cy)}" font-size="11" text-anchor="middle" '
                   f'transform="rotate(-90 {_t(cx)} {_t(cy)})">{escape(ylabel)}</text>')
    return out


def _frame(m: _Map, color: str = FRAME_COLOR) -> str:
    bx, by, bw, bh = m.box
    # Integer-aligned and crisp so that the frame colour survives anti-aliasing in a screenshot.
    x, y = math.floor(bx) + 0.5, math.floor(by) + 0.5
    return (f'<rect class="plot-frame" x="{x:.1f}" y="{y:.1f}" width="{round(bw):d}" height="{round(bh):d}" '
            f'fill="none" stroke="{color}" stroke-width="1" shape-rendering="crispEdges"/>')


def _title(text: str, width: float) -> str:
    return (f'<text x="{_t(width / 2)}" y="16" font-size="12" font-weight="bold" text-anchor="middle">'
            f'{escape(text)}</text>')


def residual_scatter(d: np.ndarray, flagged: np.ndarray, *, sigma: float | None, unit: str, title: str,
                     labels: tuple[str, str] = ("\u0394u", "\u0394v"), y_down: bool = False,
                     clip_id: str = "rs", size: float = 330.0, max_points: int = 4000) -> str:
    """Scatter of residual vectors ``d`` (n, 2) in display ``unit``; ``flagged`` (n,) drawn in red;
    circles at 1 and 3 ``sigma`` (the a-priori sigma of one component, display unit) when given.
    ``y_down``: the second component grows downwards (image v)."""
    d = np.asarray(d, float).reshape(-1, 2)
    flagged = np.asarray(flagged, bool).reshape(-1)
    ok = np.all(np.isfinite(d), axis=1)
    width, height = size, size + 22
    out = _open(width, height, title, "plot residual-scatter")
    out.append(_title(title, width))
    # The frame fits the unflagged residuals (and 3 sigma): one blunder must not shrink all the others
    # to a dot.  Flagged residuals outside are drawn on the frame's edge in their direction.
    base = ok & ~flagged if (ok & ~flagged).any() else ok
    r = float(np.max(np.abs(d[base]))) if base.any() else 1.0
    if sigma is not None and math.isfinite(sigma) and sigma > 0:
        r = max(r, 3.0 * sigma)
    r = r * 1.08 or 1.0
    outside = ok & (np.max(np.abs(d), axis=1) > r)
    if outside.any():
        d = d.copy()
        d[outside] *= (r * 0.97 / np.max(np.abs(d[outside]), axis=1))[:, None]
    ticks = nice_ticks(-r, r, 4)
    lim = max(r, float(np.max(np.abs(ticks))))
    m = _Map((-lim, lim), (-lim, lim), (52, 26, width - 64, height - 26 - 40), y_down=y_down)
    out += _axes(m, ticks, ticks, f"{labels[0]} [{unit}]",
                 f"{labels[1]} [{unit}]" + (" (down)" if y_down else ""), clip_id)
    cx, cy = float(m.x(0)), float(m.y(0))
    out.append(f'<g clip-path="url(#{clip_id})">')
    out.append(f'<line x1="{_t(m.box[0])}" y1="{_t(cy)}" x2="{_t(m.box[0] + m.box[2])}" y2="{_t(cy)}" '
               'stroke="#999"/>')
    out.append(f'<line x1="{_t(cx)}" y1="{_t(m.box[1])}" x2="{_t(cx)}" y2="{_t(m.box[1] + m.box[3])}" '
               'stroke="#999"/>')
    if sigma is not None and math.isfinite(sigma) and sigma > 0:
        for k, dash in ((1, "4,3"), (3, "2,3")):
            rr = k * sigma * m.scale
            out.append(f'<circle cx="{_t(cx)}" cy="{_t(cy)}" r="{_t(rr)}" fill="none" stroke="#777" '
                       f'stroke-dasharray="{dash}"/>')
            out.append(f'<text x="{_t(cx + rr * 0.72 + 3)}" y="{_t(cy - rr * 0.72 - 3)}" font-size="9" '
                       f'fill="#555">{k}\u03c3</text>')
    idx = np.flatnonzero(ok)
    shown = idx
    if idx.size > max_points:  # keep every flagged point, thin out the rest evenly
        rest = idx[~flagged[idx]]
        keep = rest[np.linspace(0, rest.size - 1, max(max_points - int(flagged[idx].sum()), 1)).astype(int)]
        shown = np.union1d(keep, idx[flagged[idx]])
    xs, ys = m.x(d[:, 0]), m.y(d[:, 1])
    for j in shown:
        if not flagged[j]:
            out.append(f'<circle cx="{_t(xs[j])}" cy="{_t(ys[j])}" r="2.2" fill="{POINT_COLOR}" '
                       'fill-opacity="0.65"/>')
    for j in shown:
        if flagged[j]:
            out.append(f'<circle cx="{_t(xs[j])}" cy="{_t(ys[j])}" r="3.2" fill="{FLAG_COLOR}"/>')
    out.append("</g>")
    out.append(_frame(m))
    note = f"n = {int(ok.sum())}" + (f", {shown.size} drawn" if shown.size < idx.size else "")
    if flagged.any():
        note += f", {int(flagged[ok].sum())} flagged (red)"
    if outside.any():
        note += f", {int(outside.sum())} beyond the frame (on its edge)"
    out.append(f'<text x="{_t(width - 6)}" y="{_t(height - 4)}" font-size="9" fill="#555" '
               f'text-anchor="end">{escape(note)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def residual_quiver(uv: np.ndarray, d: np.ndarray, flagged: np.ndarray, *, image_size: tuple[float, float],
                    title: str, clip_id: str = "rq", width: float = 360.0) -> str:
    """Residual vectors ``d`` (n, 2) px drawn as arrows at the observed pixels ``uv`` (n, 2) in an image
    of ``image_size`` (width, height) px, magnified so that the longest arrow is about a tenth of the
    image width; a scale arrow gives the magnification."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    d = np.asarray(d, float).reshape(-1, 2)
    flagged = np.asarray(flagged, bool).reshape(-1)
    W, H = float(image_size[0]), float(image_size[1])
    height = 26 + (width - 20) * H / W + 40
    out = _open(width, height, title, "plot residual-quiver")
    out.append(_title(title, width))
    m = _Map((0, W), (0, H), (10, 26, width - 20, height - 26 - 40), y_down=True)
    bx, by, bw, bh = m.box
    out.append(f'<rect x="{_t(bx)}" y="{_t(by)}" width="{_t(bw)}" height="{_t(bh)}" fill="#fafafa"/>')
    ok = np.all(np.isfinite(uv), axis=1) & np.all(np.isfinite(d), axis=1)
    base = ok & ~flagged if (ok & ~flagged).any() else ok
    # Magnified for the unflagged residuals; a blunder's arrow may run out of the frame (clipped).
    longest = float(np.max(np.hypot(d[base, 0], d[base, 1]))) if base.any() else 0.0
    ref = _nice_at_most(longest) if longest > 0 else 1.0
    mag = _nice_at_most(0.1 * W / ref) if longest > 0 else 1.0
    out.append(f'<g clip-path="url(#{clip_id})"><clipPath id="{clip_id}"><rect x="{_t(bx)}" y="{_t(by)}" '
               f'width="{_t(bw)}" height="{_t(bh)}"/></clipPath>')
    for j in np.flatnonzero(ok):
        x0, y0 = float(m.x(uv[j, 0])), float(m.y(uv[j, 1]))
        x1, y1 = float(m.x(uv[j, 0] + mag * d[j, 0])), float(m.y(uv[j, 1] + mag * d[j, 1]))
        col = FLAG_COLOR if flagged[j] else POINT_COLOR
        out.append(f'<circle cx="{_t(x0)}" cy="{_t(y0)}" r="1.5" fill="{col}"/>')
        out.append(_arrow(x0, y0, x1, y1, col))
    out.append("</g>")
    out.append(_frame(m))
    ax, ay = bx + 8, height - 12
    out.append(_arrow(ax, ay, ax + ref * mag * m.scale, ay, "#333"))
    out.append(f'<text x="{_t(ax + ref * mag * m.scale + 6)}" y="{_t(ay + 3.5)}" font-size="10">'
               f'{escape(_tick_text(ref))} px (arrows magnified \u00d7{escape(_tick_text(mag))}); '
               f'image {W:.0f} \u00d7 {H:.0f} px</text>')
    out.append("</svg>")
    return "\n".join(out)


def _arrow(x0, y0, x1, y1, color) -> str:
    dx, dy = x1 - x0, y1 - y0
    n = math.hypot(dx, dy)
    s = f'<line x1="{_t(x0)}" y1="{_t(y0)}" x2="{_t(x1)}" y2="{_t(y1)}" stroke="{color}" stroke-width="1.2"/>'
    if n < 3:
        return s
    ux, uy = dx / n, dy / n
    h = min(5.0, 0.4 * n)
    p1 = (x1 - h * ux + 0.5 * h * uy, y1 - h * uy - 0.5 * h * ux)
    p2 = (x1 - h * ux - 0.5 * h * uy, y1 - h * uy + 0.5 * h * ux)
    return s + (f'<polygon points="{_t(x1)},{_t(y1)} {_t(p1[0])},{_t(p1[1])} {_t(p2[0])},{_t(p2[1])}" '
                f'fill="{color}"/>')


def _nice_at_most(x: float) -> float:
    """The largest 1, 2 or 5 x 10^k not above ``x`` (x > 0)."""
    k = math.floor(math.log10(x))
    for mlt in (5.0, 2.0, 1.0):
        if mlt * 10.0**k <= x * (1 + 1e-9):
            return mlt * 10.0**k
    return 10.0**k


def axis_names(compass: bool = True) -> tuple[str, str, str]:
    """Names of the world frame's axes for people: with their compass directions where x, y are east and
    north (a geodetic frame), plain where they are only the network's (a free datum, a local frame)."""
    return ("x (east)", "y (north)", "z (up)") if compass else ("x", "y", "z")


def plan_view(points: list[tuple[str, np.ndarray, tuple[float, float, float] | None, str]],
              stations: list[tuple[str, np.ndarray]], *, confidence: float, title: str, clip_id: str = "pv",
              width: float | None = None, height: float = 600.0, label_points: bool = True,
              compass: bool = True) -> str:
    """Plan view (x right, y up, metres) of ``points`` (name, xyz (3,) m, horizontal error ellipse (a, b,
    azimuth of a) in m and rad clockwise from +y, or None; style 'unknown' | 'control' | 'fixed'), the
    ellipses magnified by a round factor so that the largest is visible, and ``stations`` (name, xyz (3,) m).
    ``confidence`` is the ellipses' level, for the legend.  ``width`` (px) follows the data's aspect ratio
    unless given.  ``compass``: the axes are labelled east and north (a frame whose x, y are; not a free
    network's)."""
    xy = [p[1][:2] for p in points] + [s[1][:2] for s in stations]
    if not xy:
        width = width or 400.0
        out = _open(width, 80, title, "plot plan-view")
        out.append(f'<text x="{_t(width / 2)}" y="40" text-anchor="middle">no points</text></svg>')
        return "\n".join(out)
    xy = np.array(xy, float)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1e-3))
    pad = 0.08 * span
    lo, hi = lo - pad, hi + pad
    if width is None:
        aspect = (hi[0] - lo[0]) / (hi[1] - lo[1])
        width = float(np.clip(84 + (height - 94) * aspect, 520.0, 1100.0))
    out = _open(width, height, title, "plot plan-view")
    out.append(_title(title, width))
    m = _Map((lo[0], hi[0]), (lo[1], hi[1]), (64, 28, width - 84, height - 28 - 66))
    bx, by, bw, bh = m.box
    step_ticks = nice_ticks(lo[0], hi[0], 6)
    xt = step_ticks
    yt = nice_ticks(lo[1], hi[1], max(2, int(6 * (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-9))))
    out += _axes(m, xt, yt, *(f"{a} [m]" for a in axis_names(compass)[:2]), clip_id)
    axes = [p[2] if p[2] is not None and all(math.isfinite(v) for v in p[2]) else None for p in points]
    largest = max((a for a in (x[0] for x in axes if x) if a > 0), default=0.0)
    mag = _nice_at_most(0.045 * span / largest) if largest > 0 else 1.0
    out.append(f'<g clip-path="url(#{clip_id})">')
    colors = {"unknown": POINT_COLOR, "control": PALETTE[2], "fixed": "#888"}
    for (name, xyz, _, style), ab in zip(points, axes):
        px, py = float(m.x(xyz[0])), float(m.y(xyz[1]))
        col = colors.get(style, POINT_COLOR)
        if ab is not None and ab[0] > 0:
            a, b, az = ab
            rot = float(deg_from_rad(az)) - 90.0  # SVG rotates clockwise on screen: from +x (east) towards south
            out.append(f'<ellipse cx="{_t(px)}" cy="{_t(py)}" rx="{_t(a * mag * m.scale)}" '
                       f'ry="{_t(b * mag * m.scale)}" transform="rotate({rot:.3f} {_t(px)} {_t(py)})" '
                       f'fill="{col}" fill-opacity="0.15" stroke="{col}" stroke-width="1.3"/>')
        if style == "unknown":
            out.append(f'<circle cx="{_t(px)}" cy="{_t(py)}" r="2.6" fill="{col}"/>')
        else:
            fill = "none" if style == "fixed" else col
            out.append(f'<rect x="{_t(px - 3)}" y="{_t(py - 3)}" width="6" height="6" fill="{fill}" '
                       f'stroke="{col}" stroke-width="1.2"/>')
        if label_points:
            out.append(f'<text x="{_t(px + 5)}" y="{_t(py - 5)}" font-size="9" fill="#333">{escape(name)}</text>')
    for name, xyz in stations:
        px, py = float(m.x(xyz[0])), float(m.y(xyz[1]))
        out.append(f'<polygon points="{_t(px)},{_t(py - 6)} {_t(px - 5.5)},{_t(py + 4)} {_t(px + 5.5)},{_t(py + 4)}" '
                   'fill="#222"/>')
        out.append(f'<text x="{_t(px + 7)}" y="{_t(py + 4)}" font-size="11" font-weight="bold">{escape(name)}</text>')
    out.append("</g>")
    out.append(_frame(m, "#333333"))
    # Legend and the ellipse scale: a bar of a round length at the magnification.
    ly = height - 24
    if largest > 0:
        bar_len = _nice_at_most(0.15 * bw / (mag * m.scale))  # a bar of about 15 % of the plot width
        blen = bar_len * mag * m.scale
        out.append(f'<line x1="{_t(bx)}" y1="{_t(ly)}" x2="{_t(bx + blen)}" y2="{_t(ly)}" stroke="#222" '
                   'stroke-width="2"/>')
        for xx in (bx, bx + blen):
            out.append(f'<line x1="{_t(xx)}" y1="{_t(ly - 4)}" x2="{_t(xx)}" y2="{_t(ly + 4)}" stroke="#222"/>')
        out.append(f'<text x="{_t(bx + blen + 6)}" y="{_t(ly + 4)}" font-size="10">'
                   f'{escape(_length_text(bar_len))} of ellipse; ellipses at {confidence * 100:g} % confidence, '
                   f'magnified \u00d7{escape(_tick_text(mag))}</text>')
    ly = height - 6
    present = {p[3] for p in points}
    items = [it for it, show in ((("#222", "station", "tri"), bool(stations)),
                                 ((POINT_COLOR, "unknown point", "dot"), "unknown" in present),
                                 ((PALETTE[2], "control point (prior)", "sq"), "control" in present),
                                 (("#888", "fixed point", "hollow"), "fixed" in present)) if show]
    x = bx + 4
    for col, text, shape in items:
        if shape == "tri":
            out.append(f'<polygon points="{_t(x)},{_t(ly - 9)} {_t(x - 4.5)},{_t(ly - 1)} {_t(x + 4.5)},{_t(ly - 1)}" '
                       'fill="#222"/>')
        elif shape == "dot":
            out.append(f'<circle cx="{_t(x)}" cy="{_t(ly - 4)}" r="2.6" fill="{col}"/>')
        else:
            out.append(f'<rect x="{_t(x - 3)}" y="{_t(ly - 7)}" width="6" height="6" '
                       f'fill="{"none" if shape == "hollow" else col}" stroke="{col}"/>')
        out.append(f'<text x="{_t(x + 8)}" y="{_t(ly - 0.5)}" font-size="10">{escape(text)}</text>')
        x += 8 + 6.2 * len(text) + 22
    out.append("</svg>")
    return "\n".join(out)


def _length_text(m: float) -> str:
    if m >= 1:
        return f"{_tick_text(m)} m"
    if m >= 1e-3:
        return f"{_tick_text(float(from_internal(m, 'mm')))} mm"
    return f"{_tick_text(float(from_internal(m, 'um')))} \u00b5m"


def _ellipse_path(m: _Map, cov2: np.ndarray, k: float, n: int = 72) -> str:
    """The SVG path of the ellipse ``x^T cov2^-1 x = k^2`` around the origin (``cov2`` (2, 2) in the
    plot's units squared)."""
    w, V = np.linalg.eigh(0.5 * (cov2 + cov2.T))
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    xy = (V * (k * np.sqrt(np.clip(w, 0.0, None)))) @ np.vstack([np.cos(t), np.sin(t)])
    px, py = m.x(xy[0]), m.y(xy[1])
    return "M" + " L".join(f"{_t(a)},{_t(b)}" for a, b in zip(px, py)) + " Z"


def ellipsoid_projections(cov_mm2: list[tuple[str, np.ndarray, str, str]], *, k: float, title: str,
                          clip_id: str, panel: float = 124.0) -> str:
    """A 3-D confidence ellipsoid seen along the three axes: panels x-y (plan), x-z and y-z.

    ``cov_mm2`` lists (label, covariance (3, 3) in mm^2 of the world frame x east, y north, z up, colour,
    dash pattern or ''); every ellipsoid is drawn around the origin (the estimate) as its three projections,
    whose outlines are the ellipses of the 2 x 2 marginal covariances scaled by ``k`` (sqrt of the
    chi-square quantile with 3 degrees of freedom at the confidence level: the shadow of the ellipsoid).
    All three panels share one scale, in mm, so the extents compare."""
    pairs = ((0, 1, "x (east)", "y (north)"), (0, 2, "x (east)", "z (up)"), (1, 2, "y (north)", "z (up)"))
    ext = max((k * math.sqrt(max(float(c[i, i]), 0.0)) for _, c, _, _ in cov_mm2 for i in range(3)
               if np.all(np.isfinite(c))), default=1.0)
    lim = 1.15 * (ext if ext > 0 else 1.0)
    ticks = nice_ticks(-lim, lim, 5)
    left, top, gap = 52.0, 26.0, 50.0
    width = left + 3 * panel + 2 * gap + 10
    height = top + panel + 62
    out = _open(width, height, title, "plot ellipsoid")
    out.append(_title(title, width))
    for j, (a, b, xl, yl) in enumerate(pairs):
        m = _Map((-lim, lim), (-lim, lim), (left + j * (panel + gap), top, panel, panel))
        out += _axes(m, ticks, ticks, f"{xl} [mm]", f"{yl} [mm]", f"{clip_id}{j}")
        out.append(f'<g clip-path="url(#{clip_id}{j})">')
        for _, c, col, dash in cov_mm2:
            if not np.all(np.isfinite(c)):
                continue
            d = f' stroke-dasharray="{dash}"' if dash else ""
            out.append(f'<path d="{_ellipse_path(m, c[np.ix_((a, b), (a, b))], k)}" fill="{col}" '
                       f'fill-opacity="0.08" stroke="{col}" stroke-width="1.4"{d}/>')
        out.append(f'<circle cx="{_t(float(m.x(0.0)))}" cy="{_t(float(m.y(0.0)))}" r="2" fill="#222"/></g>')
        out.append(_frame(m, "#333333"))
    x = left
    for label, _, col, dash in cov_mm2:
        d = f' stroke-dasharray="{dash}"' if dash else ""
        out.append(f'<line x1="{_t(x)}" y1="{_t(height - 8)}" x2="{_t(x + 22)}" y2="{_t(height - 8)}" '
                   f'stroke="{col}" stroke-width="1.6"{d}/>')
        out.append(f'<text x="{_t(x + 28)}" y="{_t(height - 4.5)}" font-size="10">{escape(label)}</text>')
        x += 40 + 6.0 * len(label)
    out.append("</svg>")
    return "\n".join(out)
