"""``theograph export-aicon RESULT.json|PROJECT.toml --out DIR``: a project's free images and scale bars, with a
calibration's estimates, as AICON-style flat files (theograph.files.aicon, docs/close-range.md)."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, emit_json, output_directory, progress_for, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export-aicon", help="a result's (or project's) free images and scale bars as AICON-style flat files",
        formatter_class=HelpFormatter,
        description="Write the free-image measurements and scale bars of a project as AICON-style flat files\n"
                    "NAME.ior, NAME.eor, NAME.obc, NAME.phc, NAME.scale.  From a result file: its project's\n"
                    "observations with the estimated cameras, image poses, points (with sigmas) and the\n"
                    "residuals; from a project file: its starting values (images 'not oriented', object\n"
                    "points only where the project gives coordinates).  Observations of other kinds have no\n"
                    "place in these files and are listed as left out.  Cameras must use the 'photogrammetric'\n"
                    "or 'brown' lens model; the flat files state them in mm, so each needs its pixel size.",
        epilog="exit codes: 0 written, 2 an invalid input or a camera the files cannot state\n"
               "example:\n  theograph export-aicon results/calibration.json --out aicon/ --pixel-um 3.45")
    p.add_argument("input", type=Path, help="result file (.json) or project file (.toml)")
    p.add_argument("--out", type=Path, required=True, help="folder to write the flat files into")
    p.add_argument("--pixel-um", action="append", default=[], metavar="[CAMERA=]SIZE",
                   help="pixel width in micrometres, for every camera or one (repeatable)")
    p.add_argument("--name", default=None, help="base name of the files (default: the project's name)")
    add_output_options(p)
    p.set_defaults(func=run)


def _pixel_sizes(items) -> dict[str, float]:
    from theograph.errors import InputError
    from theograph.units import m_from_um, mm_from_m

    out = {}
    for item in items:
        cam, _, value = item.rpartition("=")
        try:
            size = float(value)
        except ValueError:
            size = float("nan")
        if not size > 0:
            raise InputError(f"--pixel-um {item!r}: expected [CAMERA=]SIZE with a positive size in micrometres")
        out[cam or "*"] = float(mm_from_m(m_from_um(size)))
    return out


def run(args):
    from theograph.files.aicon import export_flat_files
    from theograph.project import load_project

    progress = progress_for(args)
    output_directory(args.out, create=False)
    pixel_mm = _pixel_sizes(args.pixel_um)
    result = None
    if args.input.suffix.lower() == ".toml":
        project = load_project(args.input)
    else:
        from theograph.results import read_result

        result = read_result(args.input)
        project = load_project(Path(result["project"]["file"]))
    files, notes = export_flat_files(project, args.out, pixel_mm, result, args.name)
    for n in notes:
        progress("note: " + n)
    if args.json:
        emit_json({"ok": True, "files": [str(f) for f in files], "notes": notes})
    else:
        for f in files:
            say(args, f"wrote {f}")
    return 0
