"""``theograph detect-targets IMAGE... --camera NAME [--board 7x5 --square-mm 40 --marker-mm 30] [--out
free_images.csv]``: the ArUco markers (or ChArUco board corners) found in image files, as a free-image CSV file
(theograph.targets.coded, docs/targets.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, command, emit_json, progress_for, say

# theograph.targets.coded's BOARD_SIGMA_PX and MARKER_SIGMA_PX, stated here so that building the parser imports
# no numpy (tests/test_coded_image.py checks that they agree)
SIGMA_HELP = ("pixel sigma written for every point (default 0.06 for ChArUco corners, 0.08 for marker corners: the "
              "scatter of these detections in rendered images, theograph.simulate.coded_images, docs/targets.md; a "
              "real lens and sensor may scatter more: sigma0 after calibrate tells)")

COMMENT_WIDTH = 106  # the written project's comment lines, "# " included


def _no_scale(board) -> str:
    """Why a network without control has no scale (a board's corners can be its control)."""
    given = "a board's corners as control, control points" if board is not None else "control points"
    return f"Without {given} or scale bars this network has no scale"


def _squares(text: str) -> tuple[int, int]:
    cols, _, rows = text.lower().partition("x")
    try:
        out = (int(cols), int(rows))
    except ValueError:
        out = (0, 0)
    if min(out) < 2:
        raise argparse.ArgumentTypeError(f"expected COLUMNSxROWS such as 7x5 (each >= 2), got {text!r}")
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "detect-targets", help="find ArUco markers or ChArUco corners in image files: a free-image CSV file",
        formatter_class=HelpFormatter,
        description="Detect OpenCV ArUco markers (or the chessboard corners of a ChArUco board, with --board) in\n"
                    "each image file, refined to sub-pixel, and write them as the rows of a free-image CSV file\n"
                    "(image, camera, point, u_px, v_px, sigma_px).  Each image is named by its file name without\n"
                    "the extension; a marker's corners are the points {prefix}{id}.0 .. {prefix}{id}.3, a\n"
                    "board's corners {prefix}{id}.  With --board and --control the board's corners are also\n"
                    "written, in the board's own frame (x along its columns, y along its rows, z 0), as a\n"
                    "control-point file: they give a network its datum and scale.  A project can instead name\n"
                    "the image files themselves in a coded-image entry (docs/project-format.md).",
        epilog="exit codes: 0 written, 2 an image that cannot be read, no coded target in any image, a file that\n"
               "would be replaced (without --overwrite) or a bad option\n"
               "examples:\n  theograph detect-targets photos/*.png --camera K1\n"
               "  theograph detect-targets photos/*.png --camera K1 --board 7x5 --square-mm 40 --marker-mm 30 "
               "--control board.csv")
    p.add_argument("images", nargs="+", type=Path, metavar="IMAGE", help="image files (any format OpenCV reads)")
    p.add_argument("--camera", required=True, help="the camera ([cameras.NAME]) that took the images")
    p.add_argument("--dictionary", default="DICT_4X4_50", help="OpenCV's ArUco dictionary (default DICT_4X4_50)")
    p.add_argument("--board", type=_squares, default=None, metavar="COLSxROWS",
                   help="a ChArUco board of this many squares (with --square-mm and --marker-mm)")
    p.add_argument("--square-mm", type=float, default=None, help="the board's square side in mm")
    p.add_argument("--marker-mm", type=float, default=None, help="the board's marker side in mm")
    p.add_argument("--prefix", default=None, help="point-name prefix (default M for markers, C for board corners)")
    p.add_argument("--sigma-px", type=float, default=None,
                   help=SIGMA_HELP)
    p.add_argument("--out", type=Path, default=Path("free_images.csv"),
                   help="the free-image CSV file to write (default free_images.csv)")
    p.add_argument("--control", type=Path, default=None, metavar="CSV",
                   help="with --board: also write the board's corners as a control-point file")
    p.add_argument("--project", type=Path, default=None, metavar="TOML",
                   help="also write a project file that calibrates the images (needs --focal-px)")
    p.add_argument("--focal-px", type=float, default=None,
                   help="with --project: the camera's focal length in px, its starting value (the lens's focal "
                        "length over the pixel pitch; the principal point starts at the centre)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace files of the names to write that exist (else they are refused)")
    add_output_options(p)
    p.set_defaults(func=run)


def _board(args):
    from theograph.errors import InputError
    from theograph.targets.coded import Board
    from theograph.units import m_from_mm

    lengths = {"--square-mm": args.square_mm, "--marker-mm": args.marker_mm}
    if args.board is None:
        if any(v is not None for v in lengths.values()) or args.control is not None:
            raise InputError("--square-mm, --marker-mm and --control belong to a ChArUco board: give --board too")
        return None
    missing = [k for k, v in lengths.items() if v is None]
    if missing:
        raise InputError(f"--board {args.board[0]}x{args.board[1]} needs the board's sizes: give "
                         f"{' and '.join(missing)} (e.g. --square-mm 40 --marker-mm 30)")
    for k, v in lengths.items():
        if not v > 0:
            raise InputError(f"{k} must be a positive length in mm, got {v:.15g}")
    if not args.marker_mm < args.square_mm:
        raise InputError(f"a ChArUco marker must be smaller than its square; got --marker-mm {args.marker_mm:.15g}, "
                         f"--square-mm {args.square_mm:.15g}")
    return Board(args.board, float(m_from_mm(args.square_mm)), float(m_from_mm(args.marker_mm)))


def _check_focal(args) -> None:
    from theograph.errors import InputError

    if args.project is not None and args.focal_px is None:
        raise InputError("--project needs --focal-px: the free images' starting values are computed from the "
                         "camera's focal length in px (the lens's focal length over the pixel pitch, e.g. 8 mm / "
                         "3.45 um = 2319 px)")
    if args.project is None and args.focal_px is not None:
        raise InputError("--focal-px is the starting focal length of the project --project writes: give --project "
                         "too")
    if args.focal_px is not None and not args.focal_px > 0:
        raise InputError(f"--focal-px must be positive, got {args.focal_px:.15g}")


def run(args) -> int:
    from contextlib import ExitStack

    from theograph import kinds
    from theograph.errors import InputError
    from theograph.files.output import check_replacing, check_target, replacing
    from theograph.files.writer import write_csv
    from theograph.kinds.coded_image import free_image_observations
    from theograph.targets.coded import (
        BOARD_SIGMA_PX,
        MARKER_SIGMA_PX,
        board_points,
        detect_in_files,
        detector,
        nothing_found,
    )

    progress = progress_for(args)
    board = _board(args)
    find = detector(args.dictionary, args.prefix, board)
    default_sigma = args.sigma_px is None
    if default_sigma:
        args.sigma_px = BOARD_SIGMA_PX if board is not None else MARKER_SIGMA_PX
    if not args.sigma_px > 0:
        raise InputError(f"--sigma-px must be positive, got {args.sigma_px:.15g}")
    _check_focal(args)
    names = [p.stem for p in args.images]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InputError(f"two image files have the name {twice[0]!r} (images are named by their file names)")
    targets = [t for t in (args.out, args.control, args.project) if t is not None]
    for target, option in ((args.out, "--out"), (args.control, "--control"), (args.project, "--project")):
        if target is not None:
            check_target(target, option)
    replaced = check_replacing(targets, args.overwrite, "detect-targets")
    measured, size = detect_in_files(names, args.images, find, progress)
    if not any(len(m) for m in measured.values()):
        files = {n: p.name for n, p in zip(names, args.images)}
        most = max(measured, key=lambda n: measured[n].markers)
        if board is not None and measured[most].markers:
            others = sum(m.markers > 0 for m in measured.values()) - 1
            where = files[most] + (f" (and markers in {others} other image(s))" if others else "")
            raise InputError(nothing_found(where, args.dictionary, board, measured[most].markers))
        shown = ", ".join(list(files.values())[:5]) + (f" and {len(files) - 5} more" if len(files) > 5 else "")
        raise InputError(nothing_found(shown, args.dictionary, board, 0))
    obs = free_image_observations(measured, args.camera, args.sigma_px, name=args.out.stem, path=str(args.out))
    what = "ChArUco corners" if board is not None else "marker corners"
    folder = (args.project if args.project is not None else args.out).resolve().parent
    lines = _entries(args, folder, board)
    by_folder: dict[Path, list[str]] = {}
    for t in targets:
        by_folder.setdefault(t.absolute().parent, []).append(t.name)
    with ExitStack() as stack:  # the files are written as one: a failure leaves every folder as it was
        for f, entries in by_folder.items():
            stack.enter_context(replacing(f, entries))
        kinds.get("free-image").write(obs, args.out, f"{what} ({args.dictionary}) found by theograph detect-targets")
        if args.control is not None:
            pts = board_points(board, args.dictionary, args.prefix)
            write_csv(args.control, ["point", "x_m", "y_m", "z_m"], [[n, *map(float, x)] for n, x in pts.items()],
                      "ChArUco board corners in the board's frame (x along its columns, y along its rows)")
        if args.project is not None:
            _write_project(args, size, lines)
    counts = {n: len(m) for n, m in measured.items()}
    if args.json:
        emit_json({"ok": True, "file": str(args.out), "control": None if args.control is None else str(args.control),
                   "project": None if args.project is None else str(args.project), "points_per_image": counts,
                   "rows": len(obs), "sigma_px": args.sigma_px, "replaced": [str(p) for p in replaced]})
        return 0
    width = max(len(n) for n in counts)
    for n, k in counts.items():
        none = (f"{measured[n].markers} marker(s) but no board corner" if board is not None and measured[n].markers
                else "no coded target")
        say(args, f"  {n:{width}s}  {k:4d} {what}" + (f"  ({none}: left out)" if k == 0 else ""))
    say(args, f"wrote {args.out}: {len(obs)} rows of {sum(k > 0 for k in counts.values())} image(s), sigma "
              f"{args.sigma_px:g} px"
              + (f"; the board's corners to {args.control}" if args.control is not None else "")
              + (f"; the project {args.project}" if args.project is not None else ""))
    if replaced:
        say(args, f"replaced the earlier {', '.join(map(str, replaced))} (--overwrite)")
    sigma_note = (f"      sigma {args.sigma_px:g} px is the default, a typical scatter of these detections: calibrate's "
                  "global test tells\n      whether it fits these images; if it rejects, run this again with "
                  f"--sigma-px set to sigma0 x {args.sigma_px:g}" if default_sigma else "")
    if args.project is not None:
        if args.control is None:
            say(args, f"WARNING: {_no_scale(board)}: its lengths are in an arbitrary unit, not metres ({args.project} "
                      "says how to give it one)")
        say(args, "next: " + command("theograph", "calibrate", args.project))
        if sigma_note:
            say(args, sigma_note)
        return 0
    say(args, f"next: a project file in {folder} with these lines and camera {args.camera!r} ([cameras.{args.camera}] "
              "with its intrinsics), then theograph calibrate on it; or run again with --project project.toml "
              "--focal-px F to have it written")
    if sigma_note:
        say(args, sigma_note)
    say(args, "\n".join(f"  {ln}" for ln in lines))
    return 0


def _entries(args, folder: Path, board) -> list[str]:
    """The project-file lines that use the written files, from ``folder`` (the project file's); without
    control, comments (lines of at most COMMENT_WIDTH characters) that say the network has no scale and how to
    give it one."""
    import os
    import textwrap

    def rel(p: Path) -> str:
        return Path(os.path.relpath(p.resolve(), folder)).as_posix()

    if args.control is not None:
        head = ["[control]", f'file = "{rel(args.control)}"', "sigma_mm = 0.1"]
    else:
        if board is not None:
            how = ("run again with --control board.csv (the board's corners as control points: datum and scale), "
                   "or add a scale bar: two board corners whose distance is known (a multiple of the square size "
                   "along a row or column)")
        else:
            how = "add a scale bar: two points whose distance is known, e.g. two corners of one marker"
        text = (f"{_no_scale(board)}: its lengths (x_m, sigmas in mm) are in the arbitrary unit of its starting values, not "
                f"metres, and calibrate warns.  To give it one, {how}, in scale_bars.csv (columns from,to,length_mm,"
                "sigma_mm) with the entry")
        head = ["[datum]", 'type = "free"', *textwrap.wrap(text, COMMENT_WIDTH, initial_indent="# ",
                                                            subsequent_indent="# ", break_on_hyphens=False),
                "#   [[observations]]",
                '#   type = "scale-bar"',
                '#   file = "scale_bars.csv"',
                '# or control points: [control] file = "control.csv" (point,x_m,y_m,z_m; docs/targets.md).']
    return [*head, "", "[[observations]]", 'type = "free-image"', f'file = "{rel(args.out)}"']


def _write_project(args, size, lines: list[str]) -> None:
    from theograph.files.writer import TomlWriter, write_text_atomic

    w = TomlWriter()
    w.comment("Written by theograph detect-targets: the camera starts at --focal-px with the principal point at the\n"
              "image centre; its focal length is estimated and its other intrinsics are held: to estimate them too\n"
              'list them in free, e.g. free = ["focal_px", "cx_px", "cy_px", "k1"].')
    w.set("schema", "theograph.project/1")
    w.set("name", args.project.stem)
    w.table("cameras", args.camera)
    w.set("distortion", "brown")
    w.set("width_px", int(size[0]))
    w.set("height_px", int(size[1]))
    w.set("focal_px", float(args.focal_px))
    w.set("cx_px", (size[0] - 1) / 2.0)
    w.set("cy_px", (size[1] - 1) / 2.0)
    w.set("free", ["focal_px"])
    w.blank()
    w.lines += lines
    write_text_atomic(args.project, w.text())
