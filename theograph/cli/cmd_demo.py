"""``theograph demo --out DIR``: the embedded example end to end (see theograph/cli/demo.py)."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, emit_json, output_directory, progress_for, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo", help="run the embedded example end to end (simulate, calibrate, intersect, report)",
        formatter_class=HelpFormatter,
        description="Simulate field data of three theodolite-cameras around a target volume, calibrate every\n"
                    "station from surveyed control points, intersect eight targets with the calibrated\n"
                    "stations, write the results (JSON, CSV; HTML reports of the calibration and the\n"
                    "intersection and a rerun recording when installed)\n"
                    "and compare everything with the simulation's truth.  Takes a few seconds.",
        epilog="example:\n  theograph demo --out demo-out")
    p.add_argument("--out", type=Path, required=True,
                   help="output directory: new, empty, or an earlier demo's (whose demo files are replaced)")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty folder that holds no earlier demo output (its entries of the "
                        "demo's names are replaced, the rest kept)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--no-extras", action="store_true", help="skip the HTML reports and the 3-D recording")
    add_output_options(p)
    p.set_defaults(func=run)


def run(args):
    from theograph.cli.demo import check_demo_folder, format_demo, run_demo
    from theograph.errors import InputError

    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    # checked before anything is made: a folder the demo may not write into is left as it is
    output_directory(args.out, create=False)
    check_demo_folder(args.out, args.overwrite)
    result = run_demo(args.out, seed=args.seed, progress=progress_for(args), extras=not args.no_extras,
                      overwrite=args.overwrite)
    if args.json:
        emit_json(result.to_dict())
    else:
        say(args, format_demo(result))
    return 0
