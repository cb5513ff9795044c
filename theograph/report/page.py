"""The report page: one self-contained HTML file (inline CSS and SVG, no scripts, no external assets).

A calibration (or any adjustment) result gets the sections of :mod:`theograph.report.sections`; an
intersection result (with an ``intersection`` section) its own page (:mod:`theograph.report.intersection`).

:func:`render_html` turns checked :class:`~theograph.report.content.Content` into the page text;
:func:`write_report` reads a result file (or takes a result dictionary or a solve), renders it completely
in memory and only then writes it atomically (temporary file in the target directory + ``os.replace``), so
an error never leaves a half-written report behind.
"""

from __future__ import annotations

import os
from pathlib import Path

from theograph.errors import InputError
from theograph.files.output import prepare_folder, write_text_atomic
from theograph.report import intersection
from theograph.report import maps as direction_maps
from theograph.report import sections as S
from theograph.report.content import Content, content_from_dict, load_content

CSS = """
:root { --ink: #1d232b; --muted: #5b6570; --rule: #d8dde3; --soft: #f4f6f8; --ok: #1b7a3a; --warn: #9a6400;
        --bad: #b3261e; --link: #1f5fa8; }
* { box-sizing: border-box; }
body { margin: 0; color: var(--ink); background: #fff; font: 14px/1.45 system-ui, -apple-system, "Segoe UI",
       Helvetica, Arial, sans-serif; }
main { max-width: 1200px; margin: 0 auto; padding: 18px 28px 60px; }
header h1 { font-size: 26px; margin: 6px 0 2px; }
.subtitle { color: var(--muted); margin: 0 0 8px; }
h2 { font-size: 20px; margin: 34px 0 10px; padding-bottom: 4px; border-bottom: 2px solid var(--rule); }
h3 { font-size: 16px; margin: 22px 0 6px; }
nav { background: var(--soft); border: 1px solid var(--rule); border-radius: 6px; padding: 8px 12px;
      margin: 12px 0 4px; }
nav a { color: var(--link); text-decoration: none; }
.chips { margin: 8px 0; }
.chip { display: inline-block; padding: 2px 10px; margin: 0 6px 4px 0; border-radius: 12px; font-size: 13px;
        font-weight: 600; border: 1px solid; }
.chip.ok { color: var(--ok); border-color: #9fd3ae; background: #eef8f1; }
.chip.warn { color: var(--warn); border-color: #e6c98f; background: #fdf6e7; }
.chip.bad { color: var(--bad); border-color: #eba9a4; background: #fdeeed; }
.chip.info { color: var(--ink); border-color: var(--rule); background: var(--soft); }
table { border-collapse: collapse; margin: 6px 0 10px; font-size: 13px; }
th, td { padding: 4px 9px; border-bottom: 1px solid var(--rule); text-align: left; vertical-align: top; }
thead th { background: var(--soft); border-bottom: 1px solid #b9c1ca; font-weight: 600; }
td.num, th.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
table.kv th { font-weight: 600; color: var(--muted); white-space: nowrap; background: none; }
table.kv { min-width: 380px; }
.cols { display: flex; flex-wrap: wrap; gap: 10px 36px; align-items: flex-start; }
tr.undetermined td { background: #fdeeed; }
tr.suspect td { background: #fff3e0; }
table.starting td:last-child { white-space: nowrap; }
table.untested td { color: var(--muted); }
.badge { font-size: 11px; font-weight: 700; padding: 1px 6px; border-radius: 8px; text-transform: uppercase; }
.badge.bad { color: #fff; background: var(--bad); }
.desc { color: var(--muted); font-size: 12px; }
p.fixed, p.corr, p.note, p.stats { color: var(--muted); font-size: 13px; margin: 4px 0 8px; }
p.good, p.warnbox, p.badbox { padding: 8px 12px; border-radius: 6px; border-left: 4px solid; }
p.good { background: #eef8f1; border-color: var(--ok); }
p.warnbox { background: #fdf6e7; border-color: var(--warn); }
p.badbox { background: #fdeeed; border-color: var(--bad); font-weight: 600; }
ul.findings li { margin: 4px 0 8px; }
.kind { font-size: 11px; font-weight: 700; text-transform: uppercase; padding: 1px 6px; border-radius: 8px;
        background: #eee; color: var(--ink); }
.kind.undetermined, .kind.unobserved, .kind.point { background: var(--bad); color: #fff; }
.kind.weak, .kind.prior-only { background: #e6c98f; }
.figs { display: flex; flex-wrap: wrap; gap: 14px; align-items: flex-start; }
figure { margin: 0; border: 1px solid var(--rule); border-radius: 4px; padding: 4px; background: #fff; }
svg { max-width: 100%; height: auto; display: block; }
.wide { overflow-x: auto; }
.iters { max-height: 420px; overflow: auto; }
footer { margin-top: 40px; color: var(--muted); font-size: 12px; border-top: 1px solid var(--rule);
         padding-top: 8px; }
@media print { nav { display: none; } h2 { break-before: auto; } figure { break-inside: avoid; } }
"""

SECTIONS = (("summary", "Summary"), ("starting", "Starting values"), ("statistics", "Statistics"),
            ("observability", "Observability"),
            ("parameters", "Parameters"), ("points", "Points"), ("residuals", "Residuals per station"),
            ("images", "Per image"), ("blunders", "Blunder list"), ("direction-maps", "Direction uncertainty"),
            ("iterations", "Iteration log"))


def render_html(content: Content, options: S.Options | None = None) -> str:
    """The complete report page for ``content`` as text."""
    o = options or S.Options()
    if not 0.0 < o.confidence < 1.0:
        raise InputError(f"the confidence level must be between 0 and 1 (exclusive), got {o.confidence!r}")
    if not 0.0 < o.alpha < 1.0:
        raise InputError(f"the test level alpha must be between 0 and 1, got {o.alpha!r}")
    if o.max_blunders < 0:
        raise InputError(f"the number of listed blunders must be >= 0, got {o.max_blunders}")
    if intersection.is_intersection(content.data):
        body = intersection.body(content, o)
    else:
        test = S.global_test(content, o)
        maps = direction_maps.section(content, o)
        titles = {"residuals": S.residuals_title(content)}
        listed = [(i, titles.get(i, t)) for i, t in SECTIONS if i != "direction-maps" or maps]
        body = [S.header(content, o, test), S.contents(listed), S.summary(content, o),
                S.starting(content, o), S.statistics(content, o, test), S.observability(content, o),
                S.parameters(content, o), S.points(content, o), S.residuals(content, o), S.images(content, o),
                S.blunders(content, o), maps, S.iterations(content, o)]
    version = content.data.get("theograph_version", "")
    foot = (f"<footer>Written by theograph {S.e(version)} from {S.e(str(content.path))} "
            f"(schema {S.e(content.data.get('schema', ''))}). Frames, units and signs: docs/conventions.md; "
            "this page: docs/report.md.</footer>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{S.e(S.page_title(content))}</title><style>{CSS}</style></head><body><main>"
            + "\n".join(body) + foot + "</main></body></html>\n")


def _content(result, source, project) -> Content:
    if isinstance(result, (str, os.PathLike)):
        return load_content(result)
    if isinstance(result, dict):
        return content_from_dict(result, source or "(result in memory)")
    from theograph.result import Result

    if isinstance(result, Result):
        from theograph.results import add_test_values, result_to_dict

        data = add_test_values(result_to_dict(result, project or {"name": "unnamed project"}), result)
        return content_from_dict(data, source or "(solve in memory)")
    raise InputError(f"a report needs a result file, a result dictionary or a Result; got "
                     f"{type(result).__name__}")


def _options(options: S.Options | None, option_values: dict) -> S.Options:
    if options is not None:
        if option_values:
            raise InputError(f"give either options or option values, not both: {sorted(option_values)}")
        return options
    try:
        return S.Options(**option_values)
    except TypeError as exc:
        raise InputError(f"unknown report option: {exc}") from None


def render_report(result, options: S.Options | None = None, source: str | None = None,
                  project: dict | None = None, **option_values) -> tuple[Content, str]:
    """(content, page text) of ``result`` (a result-file path, a result dictionary or a SolveResult),
    all in memory; raises FileFormatError (naming the file and field) for a malformed result.
    ``source`` names a dictionary or solve in messages; ``project`` is the project section written for a
    SolveResult (e.g. ``{"name": ...}``); a SolveResult also gets w-tests and redundancy numbers."""
    o = _options(options, option_values)
    content = _content(result, source, project)
    return content, render_html(content, o)


def report_path(out_dir, content: Content, result, name: str | None = None) -> Path:
    stem = name or (content.path.stem if isinstance(result, (str, os.PathLike)) else "report")
    return Path(out_dir) / f"{stem}.html"


def prepare_directory(out_dir) -> Path:
    return prepare_folder(out_dir, "the output directory")


def write_report(result, out_dir, *, name: str | None = None, options: S.Options | None = None,
                 source: str | None = None, project: dict | None = None, **option_values) -> Path:
    """Write the HTML report of ``result`` (a result-file path, a result dictionary, or a SolveResult)
    into directory ``out_dir`` (created) as ``<name>.html`` (default: the result file's stem, or 'report');
    returns the path.  ``option_values`` set :class:`~theograph.report.sections.Options` fields
    (``confidence=0.95``, ``aposteriori=False``, ``alpha=0.001``, ``max_blunders=25``, ...)."""
    content, html = render_report(result, options, source, project, **option_values)
    # Everything that can fail on the input has happened; only now is the file system touched.
    prepare_directory(out_dir)
    return write_text_atomic(report_path(out_dir, content, result, name), html)
