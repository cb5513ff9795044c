"""``theograph view RESULT``: write a rerun recording (.rrd) of a result, optionally open a viewer on it."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, command, default_output, emit_json, progress_for, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "view", help="3-D and image visualisation of a result as a rerun recording",
        formatter_class=HelpFormatter,
        description="Write a rerun recording of a result file: the world frame (ENU, m) with every station\n"
                    "and its axes, the camera frustum of every image at its encoder pose, rays to the\n"
                    "targets, control and tie points with confidence ellipsoids, observed vs reprojected\n"
                    "points and magnified residuals per image and per sensor, and the solver's convergence.\n"
                    "No viewer is needed to write it; open it with 'rerun FILE.rrd' or --spawn.\n"
                    "The observations come from the project file the result names (or --project).",
        epilog="examples:\n"
               "  theograph view demo-out/calibration.json --intersection demo-out/intersection.json\n"
               "  theograph view results/calibration.json --rrd calib.rrd --confidence 0.99 --spawn")
    p.add_argument("result", type=Path, help="result file (schema theograph.result/2)")
    p.add_argument("--rrd", type=Path, default=None, help="recording to write (default: RESULT with suffix .rrd; for a result "
                        "shipped with theograph, its name with .rrd in the working directory)")
    p.add_argument("--spawn", action="store_true", help="open the rerun viewer on the recording afterwards")
    p.add_argument("--confidence", type=float, default=0.95,
                   help="probability of the covariance ellipsoids, chi-square with 3 dof (default 0.95)")
    p.add_argument("--intersection", type=Path, default=None,
                   help="an intersection result made with this calibration, drawn into the same world")
    p.add_argument("--project", type=Path, default=None,
                   help="project file whose observations to draw (default: the one the result names)")
    p.add_argument("--scaled", action="store_true",
                   help="scale the covariances by the a-posteriori variance factor (default: a priori)")
    p.add_argument("--residual-scale", type=float, default=None,
                   help="magnification of the pixel residual arrows (default: chosen from the residuals)")
    p.add_argument("--max-images", type=int, default=400, help="at most this many frusta (default 400)")
    p.add_argument("--ellipsoid-scale", type=float, default=1.0,
                   help="magnify the drawn confidence ellipsoids (default 1: true size)")
    add_output_options(p)
    p.set_defaults(func=run)


def _problem(project_path: Path, result_path: Path, calibration_path: Path | None):
    """The Problem of ``project_path`` for the role of ``result_path`` (its observations only)."""
    from theograph.project import build_problem, load_project
    from theograph.results import load_calibration, read_result

    role = (read_result(result_path).get("project") or {}).get("role", "calibration")
    calibration = load_calibration(calibration_path or result_path) if role == "intersection" else None
    return build_problem(load_project(project_path), role, calibration).problem


def run(args):
    from theograph.errors import InputError, TheographError
    from theograph.files.output import check_target

    if not 0.0 < args.confidence < 1.0:
        raise InputError(f"--confidence must lie strictly between 0 and 1, got {args.confidence}")
    if args.residual_scale is not None and not args.residual_scale > 0:
        raise InputError(f"--residual-scale must be positive, got {args.residual_scale}")
    if not args.ellipsoid_scale > 0:
        raise InputError(f"--ellipsoid-scale must be positive, got {args.ellipsoid_scale}")
    if args.max_images < 0:
        raise InputError(f"--max-images must be >= 0, got {args.max_images}")
    progress = progress_for(args)
    rrd = args.rrd
    if rrd is None:
        rrd = default_output(args.result.parent, args.result.with_suffix(".rrd").name,
                             args.result.with_suffix(".rrd").name, progress)
    if rrd.suffix != ".rrd":
        raise InputError(f"--rrd must name a .rrd file, got {str(rrd)!r}")
    progress("loading the 3-D recording modules (rerun)")
    try:
        from theograph.viz import layers
        from theograph.viz.recording import spawn_viewer, write_scene
        from theograph.viz.scene import merge, scene_from
    except ImportError as exc:
        raise TheographError(f"theograph view needs the rerun-sdk package ({exc}); pip install 'rerun-sdk>=0.41,<0.42'")

    # checked before the scene is built; a recording takes about 20 times its result file
    check_target(rrd, "--rrd", estimate=20 * args.result.stat().st_size if args.result.is_file() else 0)
    progress(f"reading {args.result}")
    problem = _problem(args.project, args.result, None) if args.project else None
    scene = scene_from(args.result, problem, scaled_covariance=args.scaled)
    if args.intersection is not None:
        progress(f"reading {args.intersection}")
        ix_problem = _problem(args.project, args.intersection, args.result) if args.project else None
        scene = merge(scene, scene_from(args.intersection, ix_problem, scaled_covariance=args.scaled))
    style = layers.style_for(scene, args.confidence, args.residual_scale, args.max_images, args.ellipsoid_scale)
    progress(f"writing {rrd}")
    write_scene(scene, style, rrd, progress)
    im = scene.images
    n_free = len(dict.fromkeys(scene.free_images.image)) if scene.free_images is not None else 0
    info = {"ok": True, "rrd": str(rrd), "stations": len(scene.stations), "points": len(scene.points),
            "images": im.n_images if im is not None else 0, "observations": len(im) if im is not None else 0,
            # free images each have a frustum of their own (never capped by --max-images)
            "free_images": n_free,
            "free_observations": len(scene.free_images) if scene.free_images is not None else 0,
            # the w-test's count as calibrate prints it (one rule: theograph.results.w_test_flags)
            "flagged": _w_test_flagged(scene),
            "flagged_observations": sum(int(t.flagged.sum()) for t in (im, scene.free_images, scene.sightings,
                                                                         scene.links) if t is not None),
            "frusta": int(min(im.n_images, style.max_images)) if im is not None else 0,
            "confidence": args.confidence, "ellipsoid_k": style.k, "ellipsoid_scale": style.ellipsoid_scale,
            "residual_scale": style.residual_scale,
            "notes": list(scene.notes)}
    if args.json:
        emit_json(info)
    else:
        say(args, f"recording: {rrd}")
        say(args, f"  {info['stations']} station(s), {info['points']} point(s), {_images_text(info)}, "
                  + ("no w-tests in the result" if info["flagged"] is None else
                                                    f"{info['flagged']} residual row(s) flagged by the w-test")
                  + f", {info['flagged_observations']} observation(s) drawn red")
        say(args, f"  ellipsoids at {100 * args.confidence:g} % (k = {style.k:.3f}), residual arrows "
                  f"x {style.residual_scale:g} ({style.residual_scale_why})")
        for n in scene.notes:
            say(args, f"  note: {n}")
        if not args.spawn:
            say(args, "open it with:  " + command("rerun", rrd))
    if args.spawn:
        progress("starting the rerun viewer")
        spawn_viewer(rrd)
    return 0


def _images_text(info: dict) -> str:
    """The images a recording shows, theodolite-camera ones (with their frusta, which --max-images caps) and
    free ones apart: '24 theodolite-camera image(s) (24 frusta) and 20 free image(s)'."""
    parts = []
    if info["images"] or not info["free_images"]:
        parts.append(f"{info['images']} theodolite-camera image(s) ({info['frusta']} frusta)")
    if info["free_images"]:
        parts.append(f"{info['free_images']} free image(s)")
    return " and ".join(parts)


def _w_test_flagged(scene) -> int | None:
    """The residual rows the w-test flags over the scene's solves (calibrate's count); None without tests."""
    counts = [s.w_test_flagged for s in scene.solves if s.w_test_flagged is not None]
    return sum(counts) if counts else None
