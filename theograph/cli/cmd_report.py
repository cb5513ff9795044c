"""``theograph report RESULT --out DIR``: the self-contained HTML report of a result file."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import (
    HelpFormatter,
    add_output_options,
    default_output,
    emit_json,
    output_directory,
    progress_for,
    say,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="write the HTML report of a result file (parameters, statistics, residual plots)",
        formatter_class=HelpFormatter,
        description="Write one self-contained HTML page per result file (schema theograph.result/2):\n"
                    "project summary, parameter tables with sigmas and units, statistics and the global\n"
                    "test, observability findings, residual plots per station and per image, error\n"
                    "ellipses of points, the blunder list and the iteration log.  An intersection result\n"
                    "(theograph intersect) gets its own page: per target the coordinates, sigmas with the\n"
                    "calibration's uncertainty neglected and propagated, error ellipses and ellipsoids, and\n"
                    "the residuals per station.  The page needs no network and no scripts; open it in any\n"
                    "browser.  See docs/report.md.",
        epilog="exit codes: 0 written, 2 missing or invalid result file (the message names file and field)\n"
               "examples:\n"
               "  theograph report results/calibration.json --out results/report\n"
               "  theograph report calibration.json intersection.json --out report --confidence 0.99")
    p.add_argument("result", nargs="+", type=Path, help="result file(s) written by calibrate/intersect/demo")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: 'report' next to the first result file; for a result shipped "
                        "with theograph, '<name>-report' in the working directory); "
                        "the page is named after the result file: calibration.json -> calibration.html")
    p.add_argument("--confidence", type=float, default=0.95,
                   help="confidence level of the point error ellipses (default 0.95)")
    p.add_argument("--aposteriori", action="store_true",
                   help="scale sigmas and ellipses by the a-posteriori variance factor (default: a priori)")
    p.add_argument("--alpha", type=float, default=0.001,
                   help="level of each outlier test in the blunder list (default 0.001: |w| > 3.29)")
    p.add_argument("--blunders", type=int, default=25, help="rows of the blunder list (default 25)")
    add_output_options(p)
    p.set_defaults(func=run)


def run(args):
    from theograph.files.output import write_text_atomic
    from theograph.report import Options
    from theograph.report.page import prepare_directory, render_report, report_path

    progress = progress_for(args)
    options = Options(confidence=args.confidence, aposteriori=args.aposteriori, alpha=args.alpha,
                      max_blunders=args.blunders)
    first = args.result[0]
    out = output_directory(args.out if args.out is not None else
                           default_output(first.parent, "report", f"{first.stem}-report", progress), create=False,
                           estimate=sum(r.stat().st_size for r in args.result if r.is_file()))
    stems = [r.stem for r in args.result]
    if len(set(stems)) != len(stems):
        from theograph.errors import InputError

        raise InputError(f"two result files would write the same page: {', '.join(map(str, args.result))}")
    # Render every page before writing any: an invalid second file leaves nothing written.
    pages = []
    for path in args.result:
        progress(f"reading {path}")
        content, html = render_report(path, options)
        pages.append((path, content, html))
    prepare_directory(out)
    written = []
    for path, content, html in pages:
        target = write_text_atomic(report_path(out, content, path), html)
        progress(f"wrote {target}")
        written.append({"result": str(path), "report": str(target), "bytes": len(html.encode("utf-8")),
                        "converged": content.solver.get("converged"), "sigma0": content.statistics.get("sigma0")})
    if args.json:
        emit_json({"ok": True, "reports": written})
    else:
        for w in written:
            say(args, f"report: {w['report']}")
    return 0
