"""``theograph experiment two-pole``: the three studies of document 002, section 4.1 (figures 5-7).

    theograph experiment two-pole --study {noise,tx,near-distance,all} --trials N --workers W --out DIR
        [--levels L] [--seed S] [--model {rigid,face_signed}] [--sighting-sigma-arcsec X]
        [--no-trials-csv] [--scheduler ADDRESS] [--json]

writes, per study, ``DIR/two_pole_<study>.csv`` (one row per level: mean |error| and RMS of the linear
method as printed, the rigid-eq-5 linear variant, the document's LM, the rigorous graph from the images and
with telescope sightings; reported sigmas and sigma/RMS for the rigorous runs), ``two_pole_<study>_trials.csv``
(every trial), ``two_pole_<study>.svg`` (the figure) and ``two_pole_<study>_sigma.svg`` (Monte-Carlo check of
the reported sigmas); prints the mean |error| at the last level.  Registered by
``theograph.cli.cmd_experiment`` (which discovers ``experiment_*.py`` modules).
"""

from __future__ import annotations

import json
import sys

from theograph.cli.cmd_experiment import add_study_options, dask_client, json_safe
from theograph.errors import InputError

NAME = "two-pole"
HELP = "document 002 section 4.1 studies: linear, document LM and rigorous graph (CSV + SVG per study)"


def register(subparsers):
    """Add the ``two-pole`` parser to an argparse subparsers object; returns the parser."""
    from theograph.documents.doc002.studies import STUDY_NAMES

    p = subparsers.add_parser(NAME, help=HELP, description=__doc__.split("\n\n")[0])
    p.add_argument("--study", choices=[*STUDY_NAMES, "all"], default="all",
                   help="which study to run (default: all three)")
    p.add_argument("--trials", type=int, default=200, help="Monte-Carlo trials per level (default 200, as the "
                                                           "document)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all CPUs; 1 = in this process)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--levels", type=int, default=None,
                   help="run only this many levels per study, spread over the document's range (both ends "
                        "included; for quick runs)")
    p.add_argument("--model", choices=["rigid", "face_signed"], default="rigid",
                   help="reading of eq (5) the data are simulated with (default rigid, the physical one; "
                        "face_signed reproduces the document's figures, see docs/method-002.md)")
    p.add_argument("--sighting-sigma-arcsec", type=float, default=2.0,
                   help="noise of the telescope sightings of the rigorous+sightings run (default 2 arcsec)")
    add_study_options(p, trials_csv=True)
    p.set_defaults(func=run, handler=run)
    return p



def run(args) -> int:
    """Run the studies named by ``args`` (an argparse Namespace from :func:`register`'s parser)."""
    from theograph.documents.doc002.experiment import (
        KEYS,
        METHODS,
        STUDY_NAMES,
        TrialPayload,
        headline,
        run_all,
        sigma_check,
    )

    if args.trials < 1:
        raise InputError(f"--trials must be >= 1, got {args.trials}")
    if args.workers is not None and args.workers < 0:
        raise InputError(f"--workers must be >= 0, got {args.workers}")
    if args.levels is not None and args.levels < 2:
        raise InputError(f"--levels must be >= 2, got {args.levels}")
    if not args.sighting_sigma_arcsec > 0:
        raise InputError(f"--sighting-sigma-arcsec must be > 0, got {args.sighting_sigma_arcsec}")
    client = dask_client(args.scheduler)
    studies = list(STUDY_NAMES) if args.study == "all" else [args.study]

    def progress(name, done, total):
        if getattr(args, "quiet", False):
            return
        if done == total or done % max(1, total // 20) == 0:
            print(f"{name}: {done}/{total} trials", file=sys.stderr, flush=True)

    payload = TrialPayload("noise", model=args.model, sighting_sigma_arcsec=args.sighting_sigma_arcsec)
    try:
        results = run_all(args.out, studies=studies, trials=args.trials, workers=args.workers, client=client,
                          seed=args.seed, n_levels=args.levels, payload=payload,
                          write_trials=not args.no_trials_csv, progress=progress)
    finally:
        if client is not None:
            client.close()
    summary = {"out": str(args.out), "trials": args.trials, "seed": args.seed, "model": args.model, "studies": {}}
    for name, res in results.items():
        summary["studies"][name] = {"csv": f"{args.out}/two_pole_{name}.csv", "svg": f"{args.out}/two_pole_{name}.svg",
                                    "levels": list(res.levels), "mean_abs_error_last_level": headline(res),
                                    "sigma_over_rms": sigma_check(res)}
    if getattr(args, "json", False):
        print(json.dumps(json_safe(summary), indent=2))
        return 0
    for name, s in summary["studies"].items():
        h = s["mean_abs_error_last_level"]
        print(f"{name}: -> {s['csv']}, {s['svg']}")
        print(f"  mean |error| at {h['level']:g} (t in mm, angles in pixel angles):")
        print("  " + f"{'method':<9}" + "".join(f"{k:>11}" for k in KEYS))
        for m in METHODS:
            print("  " + f"{m:<9}" + "".join(f"{h[m][k]:>11.3g}" for k in KEYS))
    return 0
