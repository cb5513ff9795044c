"""``theograph import-aicon DIR --out PROJECT_DIR`` and ``theograph export-aicon RESULT.json|PROJECT.toml --out
DIR``: AICON-style flat files (.ior, .eor, .obc, .phc, .scale) into a project folder, and a project's free images
and scale bars, with a calibration's estimates, back into them (theograph.files.aicon, docs/close-range.md)."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, command, emit_json, output_directory, progress_for, say


def register(subparsers) -> None:
    _register_import(subparsers)
    _register_export(subparsers)


def _paths(p, positional: str, positional_help: str, out_help: str, name_help: str) -> None:
    p.add_argument(positional, type=Path, help=positional_help)
    p.add_argument("--out", type=Path, required=True, help=out_help)
    p.add_argument("--name", default=None, help=name_help)


def _register_import(subparsers) -> None:
    p = subparsers.add_parser(
        "import-aicon", help="AICON-style flat files (.ior .eor .obc .phc .scale) into a project folder",
        formatter_class=HelpFormatter,
        description="Read the AICON-style flat files of one close-range project from a folder: interior\n"
                    "orientations (.ior), exterior orientations (.eor), photo coordinates (.phc), object\n"
                    "coordinates (.obc, optional) and scale bars (.scale, optional), and write a theograph\n"
                    "project: each camera in the 'photogrammetric' lens model, the photo coordinates as\n"
                    "free-image pixels, the exterior orientations of the oriented images (status 2 or 3) as\n"
                    "the free images' starting poses ([poses], poses.csv), new points as approximate\n"
                    "coordinates, the other object points as control, the scale bars; a free network when\n"
                    "no point is control.  Inactive images, points, measurements and bars are left out.  The\n"
                    "layout is described, with what is not verified against AICON's own files, in\n"
                    "docs/close-range.md.",
        epilog="exit codes: 0 written, 2 a missing or invalid file (the message names file, line and field), or\n"
               "files in --out it would replace (without --overwrite)\n"
               "example:\n  theograph import-aicon aicon/ --out project/ && theograph calibrate project/project.toml")
    _paths(p, "folder", "folder holding the flat files", "project folder to write (project.toml and CSV files)",
           "project name (default: the folder's name)")
    p.add_argument("--free", default=None, metavar="P1,P2,...",
                   help="camera parameters to estimate (default focal_px,cx_px,cy_px,a1,a2,b1,b2)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the files of the names to write that exist in --out (else they are refused)")
    add_output_options(p)
    p.set_defaults(func=run_import)


def run_import(args):
    from theograph.files.aicon import DEFAULT_FREE, read_flat_files, write_project

    progress = progress_for(args)
    output_directory(args.out, create=False)
    ff = read_flat_files(args.folder)
    progress(f"read {', '.join(str(p) for p in ff.paths.values())}")
    free = DEFAULT_FREE if args.free is None else tuple(s.strip() for s in args.free.split(",") if s.strip())
    name = args.name or args.folder.resolve().name
    project, replaced = write_project(ff, args.out, name, free, overwrite=args.overwrite)
    images = {p.image for p in ff.photos}
    summary = {"project": str(project), "cameras": len({ff.images[p.image].camera for p in ff.photos}),
               "images": len(images), "oriented": sum(ff.images[i].oriented for i in images),
               "measurements": len(ff.photos),
               "points": len({p.point for p in ff.photos}), "scale_bars": len(ff.bars)}
    if args.json:
        emit_json({"ok": True, **summary, "replaced": [str(p) for p in replaced]})
    else:
        say(args, f"wrote {project}: {summary['cameras']} camera(s), {summary['images']} image(s) "
                  f"({summary['oriented']} with their exterior orientation as the starting pose), "
                  f"{summary['measurements']} measurements of {summary['points']} points, "
                  f"{summary['scale_bars']} scale bar(s)")
        if replaced:
            say(args, f"replaced the earlier {', '.join(p.name for p in replaced)} in {args.out} (--overwrite)")
        say(args, "next: " + command("theograph", "calibrate", project))
    return 0


def _register_export(subparsers) -> None:
    p = subparsers.add_parser(
        "export-aicon", help="a result's (or project's) free images and scale bars as AICON-style flat files",
        formatter_class=HelpFormatter,
        description="Write the free-image measurements and scale bars of a project as AICON-style flat files\n"
                    "NAME.ior, NAME.eor, NAME.obc, NAME.phc, NAME.scale.  From a result file: its project's\n"
                    "observations with the estimated cameras, image poses, points (with sigmas) and the\n"
                    "residuals; from a project file: its starting values (images 'pre-oriented' where its\n"
                    "[poses] gives them, else 'not oriented'; object points only where the project gives\n"
                    "coordinates).  Observations of other kinds have no\n"
                    "place in these files and are listed as left out.  Cameras must use the 'photogrammetric'\n"
                    "or 'brown' lens model; the flat files state them in mm, so each needs its pixel size.",
        epilog="exit codes: 0 written, 2 an invalid input or a camera the files cannot state\n"
               "example:\n  theograph export-aicon results/calibration.json --out aicon/ --pixel-um 3.45")
    _paths(p, "input", "result file (.json) or project file (.toml)", "folder to write the flat files into",
           "base name of the files (default: the project's name)")
    p.add_argument("--pixel-um", action="append", default=[], metavar="[CAMERA=]SIZE",
                   help="pixel width in micrometres, for every camera or one (repeatable)")
    add_output_options(p)
    p.set_defaults(func=run_export)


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


def run_export(args):
    from theograph.files.aicon import export_flat_files
    from theograph.project import load_project

    output_directory(args.out, create=False)
    pixel_mm = _pixel_sizes(args.pixel_um)
    result = None
    if args.input.suffix.lower() == ".toml":
        project = load_project(args.input)
    else:
        from theograph.results import read_result

        result = read_result(args.input)
        project = load_project(Path(result["project"]["file"]))
    from theograph import kinds

    free = [o for o in project.observations if kinds.kind_of(o).free_images(o) is not None]
    files, notes = export_flat_files(project, args.out, pixel_mm, result, args.name, free)
    if args.json:
        emit_json({"ok": True, "files": [str(f) for f in files], "notes": notes})
    else:  # on stdout, not as progress: what is left out is part of the result, -q or not
        for f in files:
            say(args, f"wrote {f}")
        for n in notes:
            say(args, "note: " + n)
    return 0
