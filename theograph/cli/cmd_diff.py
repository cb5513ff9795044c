"""``theograph diff A.json B.json``: two calibrations of one instrument compared (theograph.calibration_diff)."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, emit_json, output_directory, progress_for, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "diff", help="compare two calibrations of the same instrument (parameters, chi-square, direction maps)",
        formatter_class=HelpFormatter,
        description="Compare two calibration result files of the same instrument (before and after transport,\n"
                    "laboratory and field): each common parameter's difference b - a against the sigma of the\n"
                    "difference, a chi-square test of all common parameters (degrees of freedom, p-value), and\n"
                    "the difference of the world direction measured at a pixel over the image and over a grid\n"
                    "of pointings, in arc seconds, with its ratio to the sigma of the difference.  Angles are\n"
                    "shown in arc seconds, lengths in mm, pixels in px.  See docs/direction-uncertainty.md.",
        epilog="exit codes: 0 compared (whatever the test says), 2 a missing or invalid result file, or two\n"
               "              files with no estimated parameter in common\n"
               "example:\n  theograph diff lab/calibration.json field/calibration.json --html diff.html")
    p.add_argument("a", type=Path, help="the first calibration (result file)")
    p.add_argument("b", type=Path, help="the second calibration (result file); differences are b - a")
    p.add_argument("--html", type=Path, default=None, metavar="FILE", help="also write the comparison as an HTML page")
    p.add_argument("--pointing", type=float, nargs=2, default=(0.0, 0.0), metavar=("A_DEG", "E_DEG"),
                   help="face-left readings (deg) of the map over the image (default 0 0)")
    add_output_options(p)
    p.set_defaults(func=run)


def run(args):
    from theograph.calibration_diff import diff_calibrations, format_diff
    from theograph.direction_uncertainty import MapSettings
    from theograph.errors import InputError

    progress = progress_for(args)
    if args.html is not None:  # checked before the work: a folder that cannot take the page is said at once
        if args.html.is_dir():
            from theograph.errors import OutputError

            raise OutputError(f"--html {args.html} is a directory; give a file name", path=args.html)
        output_directory(args.html.parent, "--html", create=False)
    a_deg, e_deg = args.pointing
    if not (-360.0 <= a_deg <= 360.0 and -90.0 <= e_deg <= 90.0):
        raise InputError(f"--pointing: the azimuth must be within +-360 deg and the elevation within +-90 deg, "
                         f"got {a_deg:g} {e_deg:g}")
    progress(f"comparing {args.a} and {args.b}")
    d = diff_calibrations(args.a, args.b, MapSettings(pointing_deg=tuple(args.pointing)))
    doc = d.to_dict()
    page = None
    if args.html is not None:
        from theograph.files.output import write_text_atomic
        from theograph.report.diff_page import render_diff_html

        page = write_text_atomic(args.html, render_diff_html(doc))
        progress(f"wrote {page}")
    if args.json:
        emit_json({"ok": True, **doc, **({"html": str(page)} if page else {})})
    else:
        say(args, format_diff(d))
        if page:
            say(args, f"page: {page}")
    return 0
