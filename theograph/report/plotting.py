"""Small dependency-free SVG line plots (matplotlib is not a dependency of theograph).

A figure is a grid of :class:`Axes` panels, each holding :class:`Series` (x, y, label, colour, dash).
Axes have ticks at "nice" values (1, 2, 5 x 10^k, or decades on a log axis), a title, axis labels and a
legend (inside each panel, or one shared legend under the figure).  NaN values break a line; on a log
axis non-positive values are left out.  The output is a standalone SVG 1.1 document (text), valid XML.

    svg = figure_svg([Axes([Series(x, y, "RMS")], title="f", xlabel="noise [px]", log_y=True)], ncols=1)
    save_svg(svg, "plot.svg")
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from theograph.errors import InputError

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
           "#bcbd22", "#17becf")


@dataclass(eq=False)
class Series:
    """One line: ``x``, ``y`` (n,) values in data units; ``label`` for the legend; ``color`` (CSS colour,
    default from :data:`PALETTE`); ``dash`` an SVG stroke-dasharray such as ``"5,3"`` (None: solid);
    ``marker``: draw a dot at every point; ``width`` in px."""

    x: np.ndarray
    y: np.ndarray
    label: str = ""
    color: str | None = None
    dash: str | None = None
    marker: bool = True
    width: float = 1.5

    def __post_init__(self):
        self.x = np.asarray(self.x, float).reshape(-1)
        self.y = np.asarray(self.y, float).reshape(-1)
        if self.x.shape != self.y.shape:
            raise InputError(f"series {self.label!r}: x has {self.x.size} values, y has {self.y.size}")


@dataclass(eq=False)
class Axes:
    """One panel.  ``xlim``/``ylim``: (lo, hi) in data units (default: from the data, with a margin on
    linear axes and y starting at 0 when all data are >= 0); ``legend``: draw a legend inside the panel."""

    series: list[Series] = field(default_factory=list)
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    log_x: bool = False
    log_y: bool = False
    xlim: tuple[float, float] | None = None
    ylim: tuple[float, float] | None = None
    legend: bool = True


# ----- ticks ------------------------------------------------------------------------------------------------

def nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    """About ``n`` tick values at multiples of 1, 2 or 5 x 10^k covering [lo, hi]."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise InputError(f"tick range must be finite, got ({lo}, {hi})")
    if hi < lo:
        lo, hi = hi, lo
    if hi == lo:
        d = abs(lo) * 0.1 or 1.0
        lo, hi = lo - d, hi + d
    raw = (hi - lo) / max(n, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 5.0, 10.0) if m * mag >= raw * (1 - 1e-9))
    start = math.ceil(lo / step - 1e-9) * step
    ticks = np.arange(start, hi + step * 1e-6, step)
    return np.where(np.abs(ticks) < step * 1e-9, 0.0, ticks)


def log_ticks(lo: float, hi: float) -> np.ndarray:
    """Decades 10^k within [lo, hi] (lo > 0); with 2 and 5 x 10^k added when there are fewer than 3."""
    if lo <= 0 or hi <= 0:
        raise InputError(f"a log axis needs positive limits, got ({lo}, {hi})")
    if hi < lo:
        lo, hi = hi, lo
    k0, k1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    dec = [10.0**k for k in range(k0, k1 + 1) if lo * (1 - 1e-9) <= 10.0**k <= hi * (1 + 1e-9)]
    if len(dec) >= 3:
        return np.array(dec)
    more = [m * 10.0**k for k in range(k0, k1 + 1) for m in (1.0, 2.0, 5.0)]
    return np.array([t for t in more if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)])


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e5 or a < 1e-3:
        m, e = f"{v:.0e}".split("e")
        return f"{m}e{int(e)}"
    return f"{v:.6g}"


# ----- rendering ----------------------------------------------------------------------------------------

def _limits(values, log: bool, given, pad_zero: bool):
    if given is not None:
        lo, hi = float(given[0]), float(given[1])
    else:
        v = values[np.isfinite(values)]
        if log:
            v = v[v > 0]
        if v.size == 0:
            return (1.0, 10.0) if log else (0.0, 1.0)
        lo, hi = float(v.min()), float(v.max())
        if log:
            lo, hi = 10.0 ** math.floor(math.log10(lo)), 10.0 ** math.ceil(math.log10(hi))
            if lo == hi:
                lo, hi = lo / 10.0, hi * 10.0
        else:
            if pad_zero and lo >= 0:
                lo = 0.0
            if hi == lo:
                d = abs(hi) * 0.1 or 1.0
                lo, hi = lo - d, hi + d
            t = nice_ticks(lo, hi)
            lo, hi = min(lo, float(t[0])), max(hi, float(t[-1]))
    if log and (lo <= 0 or hi <= 0):
        raise InputError(f"a log axis needs positive limits, got ({lo}, {hi})")
    return lo, hi


class _Map:
    def __init__(self, lo, hi, a, b, log):
        self.log = log
        self.lo, self.hi = (math.log10(lo), math.log10(hi)) if log else (lo, hi)
        self.a, self.b = a, b

    def __call__(self, v):
        v = np.asarray(v, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.log10(v) if self.log else v
        span = self.hi - self.lo or 1.0
        return self.a + (t - self.lo) / span * (self.b - self.a)


def _panel(ax: Axes, x0: float, y0: float, w: float, h: float, clip_id: str) -> list[str]:
    """SVG elements of one panel whose outer box is (x0, y0, w, h) px."""
    ml, mr, mt, mb = 62.0, 12.0, 26.0, 44.0
    px0, px1 = x0 + ml, x0 + w - mr
    py0, py1 = y0 + mt, y0 + h - mb
    xs = np.concatenate([s.x for s in ax.series]) if ax.series else np.zeros(0)
    ys = np.concatenate([s.y for s in ax.series]) if ax.series else np.zeros(0)
    xlo, xhi = _limits(xs, ax.log_x, ax.xlim, pad_zero=False)
    ylo, yhi = _limits(ys, ax.log_y, ax.ylim, pad_zero=True)
    X = _Map(xlo, xhi, px0, px1, ax.log_x)
    Y = _Map(ylo, yhi, py1, py0, ax.log_y)
    out = ['<g class="axes">',
           f'<rect x="{px0:.2f}" y="{py0:.2f}" width="{px1 - px0:.2f}" height="{py1 - py0:.2f}" '
           'fill="white" stroke="#333" stroke-width="1"/>',
           f'<clipPath id="{clip_id}"><rect x="{px0:.2f}" y="{py0:.2f}" width="{px1 - px0:.2f}" '
           f'height="{py1 - py0:.2f}"/></clipPath>']
    xt = log_ticks(xlo, xhi) if ax.log_x else nice_ticks(xlo, xhi)
    yt = log_ticks(ylo, yhi) if ax.log_y else nice_ticks(ylo, yhi)
    for t in xt:
        if not (min(xlo, xhi) - 1e-12 <= t <= max(xlo, xhi) + 1e-12):
            continue
        u = float(X(t))
        out.append(f'<line x1="{u:.2f}" y1="{py0:.2f}" x2="{u:.2f}" y2="{py1:.2f}" stroke="#e5e5e5"/>')
        out.append(f'<line x1="{u:.2f}" y1="{py1:.2f}" x2="{u:.2f}" y2="{py1 + 4:.2f}" stroke="#333"/>')
        out.append(f'<text x="{u:.2f}" y="{py1 + 15:.2f}" font-size="10" text-anchor="middle">'
                   f'{escape(_fmt(t))}</text>')
    for t in yt:
        if not (min(ylo, yhi) - 1e-12 <= t <= max(ylo, yhi) + 1e-12):
            continue
        v = float(Y(t))
        out.append(f'<line x1="{px0:.2f}" y1="{v:.2f}" x2="{px1:.2f}" y2="{v:.2f}" stroke="#e5e5e5"/>')
        out.append(f'<line x1="{px0 - 4:.2f}" y1="{v:.2f}" x2="{px0:.2f}" y2="{v:.2f}" stroke="#333"/>')
        out.append(f'<text x="{px0 - 6:.2f}" y="{v + 3.5:.2f}" font-size="10" text-anchor="end">'
                   f'{escape(_fmt(t))}</text>')
    out.append(f'<rect x="{px0:.2f}" y="{py0:.2f}" width="{px1 - px0:.2f}" height="{py1 - py0:.2f}" '
               'fill="none" stroke="#333" stroke-width="1"/>')
    for i, s in enumerate(ax.series):
        color = s.color or PALETTE[i % len(PALETTE)]
        ok = np.isfinite(s.x) & np.isfinite(s.y)
        if ax.log_x:
            ok &= s.x > 0
        if ax.log_y:
            ok &= s.y > 0
        u, v = X(s.x), Y(s.y)
        # A gap (NaN or a non-positive value on a log axis) breaks the line.
        runs, cur = [], []
        for j in range(s.x.size):
            if ok[j]:
                cur.append(f"{u[j]:.2f},{v[j]:.2f}")
            elif cur:
                runs.append(cur)
                cur = []
        if cur:
            runs.append(cur)
        dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
        label = quoteattr(s.label)
        out.append(f'<g class="series" data-label={label} clip-path="url(#{clip_id})">')
        for run in runs:
            out.append(f'<polyline fill="none" stroke="{color}" stroke-width="{s.width}"{dash} '
                       f'points="{" ".join(run)}"/>')
        if s.marker:
            for j in np.flatnonzero(ok):
                out.append(f'<circle cx="{u[j]:.2f}" cy="{v[j]:.2f}" r="1.8" fill="{color}"/>')
        out.append("</g>")
    if ax.title:
        out.append(f'<text x="{(px0 + px1) / 2:.2f}" y="{y0 + 16:.2f}" font-size="12" font-weight="bold" '
                   f'text-anchor="middle">{escape(ax.title)}</text>')
    if ax.xlabel:
        out.append(f'<text x="{(px0 + px1) / 2:.2f}" y="{py1 + 32:.2f}" font-size="11" '
                   f'text-anchor="middle">{escape(ax.xlabel)}</text>')
    if ax.ylabel:
        cy = (py0 + py1) / 2
        out.append(f'<text x="{x0 + 14:.2f}" y="{cy:.2f}" font-size="11" text-anchor="middle" '
                   f'transform="rotate(-90 {x0 + 14:.2f} {cy:.2f})">{escape(ax.ylabel)}</text>')
    if ax.legend and any(s.label for s in ax.series):
        out += _legend([s for s in ax.series if s.label], ax.series, px0 + 8, py0 + 8, columns=1)
    out.append("</g>")
    return out


def _legend(items, all_series, x, y, columns: int, col_width: float = 190.0, background: bool = True):
    rows = math.ceil(len(items) / columns)
    out = ['<g class="legend">']
    if background:
        out.append(f'<rect x="{x - 4:.2f}" y="{y - 4:.2f}" width="{columns * col_width:.2f}" '
                   f'height="{rows * 14 + 6:.2f}" fill="white" fill-opacity="0.85" stroke="#bbb"/>')
    for i, s in enumerate(items):
        r, c = i % rows, i // rows
        lx, ly = x + c * col_width, y + r * 14 + 6
        color = s.color or PALETTE[all_series.index(s) % len(PALETTE)]
        dash = f' stroke-dasharray="{s.dash}"' if s.dash else ""
        out.append(f'<line x1="{lx:.2f}" y1="{ly:.2f}" x2="{lx + 22:.2f}" y2="{ly:.2f}" stroke="{color}" '
                   f'stroke-width="{s.width}"{dash}/>')
        out.append(f'<text x="{lx + 27:.2f}" y="{ly + 3.5:.2f}" font-size="10">{escape(s.label)}</text>')
    out.append("</g>")
    return out


def figure_svg(panels: list[Axes], *, ncols: int = 2, panel_width: float = 360.0, panel_height: float = 260.0,
               title: str | None = None, shared_legend: bool = True) -> str:
    """SVG text of a grid of panels (row-major, ``ncols`` per row).  ``shared_legend``: one legend under
    the grid with the labels of the first panel's series (panel legends are then not drawn); otherwise
    every panel draws its own (when its ``legend`` is set)."""
    if not panels:
        raise InputError("a figure needs at least one panel")
    if ncols < 1:
        raise InputError(f"ncols must be >= 1, got {ncols}")
    ncols = min(ncols, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    top = 30.0 if title else 0.0
    legend_items = [s for s in panels[0].series if s.label] if shared_legend else []
    leg_cols = max(1, min(len(legend_items), int(ncols * panel_width // 200)))
    leg_h = (math.ceil(len(legend_items) / leg_cols) * 14 + 16) if legend_items else 0.0
    W, H = ncols * panel_width, top + nrows * panel_height + leg_h
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           f'<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{W:.0f}" height="{H:.0f}" '
           f'viewBox="0 0 {W:.0f} {H:.0f}" font-family="Helvetica, Arial, sans-serif">',
           f'<rect width="{W:.0f}" height="{H:.0f}" fill="white"/>']
    if title:
        out.append(f'<text x="{W / 2:.2f}" y="20" font-size="14" font-weight="bold" text-anchor="middle">'
                   f'{escape(title)}</text>')
    for i, ax in enumerate(panels):
        r, c = divmod(i, ncols)
        keep = ax.legend
        if shared_legend:
            ax.legend = False
        try:
            out += _panel(ax, c * panel_width, top + r * panel_height, panel_width, panel_height, f"clip{i}")
        finally:
            ax.legend = keep
    if legend_items:
        out += _legend(legend_items, panels[0].series, 16.0, top + nrows * panel_height + 6, leg_cols,
                       col_width=(W - 32) / leg_cols, background=False)
    out.append("</svg>")
    return "\n".join(out) + "\n"


def line_plot(series: list[Series], **axes_options) -> str:
    """SVG text of a single panel with its own legend; ``axes_options`` as for :class:`Axes`."""
    return figure_svg([Axes(list(series), **axes_options)], ncols=1, shared_legend=False, panel_width=520,
                      panel_height=360)


def save_svg(svg: str, path) -> Path:
    """Write SVG text to ``path`` (directories created, atomically)."""
    from theograph.files.output import write_text_atomic

    return write_text_atomic(path, svg)
