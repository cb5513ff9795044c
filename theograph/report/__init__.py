"""The HTML report of an adjustment: ``theograph report RESULT --out DIR``.

One self-contained HTML file per result (inline CSS and SVG, no scripts, no external assets): the project
summary, parameter tables with sigmas and units, the statistics with the global test, the observability
findings in words, residual plots per station and per image, error ellipses of points, the blunder list
and the iteration log.  See docs/report.md.

    from theograph.report import write_report
    path = write_report("results/calibration.json", "results/report")   # -> results/report/calibration.html
"""

from theograph.report.content import Content, content_from_dict, load_content
from theograph.report.page import render_html, render_report, write_report, write_text_atomic
from theograph.report.sections import Options

__all__ = ["Content", "Options", "content_from_dict", "load_content", "render_html",
           "render_report", "write_report", "write_text_atomic"]
