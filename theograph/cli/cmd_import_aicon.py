"""``theograph import-aicon DIR --out PROJECT_DIR``: AICON-style flat files (.ior, .eor, .obc, .phc, .scale) into
a project folder (theograph.files.aicon, docs/close-range.md)."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, emit_json, output_directory, progress_for, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import-aicon", help="AICON-style flat files (.ior .eor .obc .phc .scale) into a project folder",
        formatter_class=HelpFormatter,
        description="Read the AICON-style flat files of one close-range project from a folder: interior\n"
                    "orientations (.ior), exterior orientations (.eor), photo coordinates (.phc), object\n"
                    "coordinates (.obc, optional) and scale bars (.scale, optional), and write a theograph\n"
                    "project: each camera in the 'photogrammetric' lens model, the photo coordinates as\n"
                    "free-image pixels, new points as approximate coordinates, the other object points as\n"
                    "control, the scale bars; a free network when no point is control.  Inactive images,\n"
                    "points, measurements and bars are left out.  The layout is described, with what is not\n"
                    "verified against AICON's own files, in docs/close-range.md.",
        epilog="exit codes: 0 written, 2 a missing or invalid file (the message names file, line and field)\n"
               "example:\n  theograph import-aicon aicon/ --out project/ && theograph calibrate project/project.toml")
    p.add_argument("folder", type=Path, help="folder holding the flat files")
    p.add_argument("--out", type=Path, required=True, help="project folder to write (project.toml and CSV files)")
    p.add_argument("--name", default=None, help="project name (default: the folder's name)")
    p.add_argument("--free", default=None, metavar="P1,P2,...",
                   help="camera parameters to estimate (default focal_px,cx_px,cy_px,a1,a2,b1,b2)")
    add_output_options(p)
    p.set_defaults(func=run)


def run(args):
    from theograph.files.aicon import DEFAULT_FREE, read_flat_files, write_project

    progress = progress_for(args)
    output_directory(args.out, create=False)
    ff = read_flat_files(args.folder)
    free = DEFAULT_FREE if args.free is None else tuple(s.strip() for s in args.free.split(",") if s.strip())
    name = args.name or args.folder.resolve().name
    project = write_project(ff, args.out, name, free)
    summary = {"project": str(project), "cameras": len({ff.images[p.image].camera for p in ff.photos}),
               "images": len({p.image for p in ff.photos}), "measurements": len(ff.photos),
               "points": len({p.point for p in ff.photos}), "scale_bars": len(ff.bars)}
    progress(f"read {', '.join(str(p) for p in ff.paths.values())}")
    if args.json:
        emit_json({"ok": True, **summary})
    else:
        say(args, f"wrote {project}: {summary['cameras']} camera(s), {summary['images']} image(s), "
                  f"{summary['measurements']} measurements of {summary['points']} points, "
                  f"{summary['scale_bars']} scale bar(s)")
        say(args, f"next: theograph calibrate {project}")
    return 0
