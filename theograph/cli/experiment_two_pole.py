"""``theograph experiment two-pole``: the three studies of document 002, section 4.1 (figures 5-7).

    theograph experiment two-pole --study {noise,tx,near-distance,all} --trials N --workers W --out DIR
        [--levels N|V1,V2,...] [--seed S] [--model {rigid,face_signed}] [--sighting-sigma-arcsec X]
        [--no-trials-csv] [--scheduler ADDRESS] [--json] [-q]

writes, per study, ``DIR/two_pole_<study>.csv`` (one row per level: mean |error| and RMS of the linear
method as printed, the rigid-eq-5 linear variant, the document's LM, the rigorous graph from the images and
with telescope sightings; reported sigmas and sigma/RMS for the rigorous runs), ``two_pole_<study>_trials.csv``
(every trial), ``two_pole_<study>.svg`` (the figure) and ``two_pole_<study>_sigma.svg`` (Monte-Carlo check of
the reported sigmas); prints the mean |error| at the last level and what the method codes mean.  Registered by
``theograph.cli.cmd_experiment`` (which discovers ``experiment_*.py`` modules).
"""

from __future__ import annotations

import math

from theograph.cli.cmd_experiment import add_experiment_options, check_experiment_options, dask_client, level_text
from theograph.errors import InputError

NAME = "two-pole"
HELP = "document 002 section 4.1 studies: linear, document LM and rigorous graph (CSV + SVG per study)"


def register(subparsers):
    """Add the ``two-pole`` parser to an argparse subparsers object; returns the parser."""
    from theograph.documents.doc002.studies import STUDY_NAMES

    p = subparsers.add_parser(NAME, help=HELP, description=__doc__.split("\n\n")[0])
    p.add_argument("--study", choices=[*STUDY_NAMES, "all"], default="all",
                   help="which study to run (default: all three)")
    add_experiment_options(p, trials=200, units="noise in px (image noise sigma), tx in m (t_x), "
                                                "near-distance in m (the near pole's distance L1)")
    p.add_argument("--model", choices=["rigid", "face_signed"], default="rigid",
                   help="reading of eq (5) the data are simulated with (default rigid, the physical one; "
                        "face_signed reproduces the document's figures, see docs/method-002.md)")
    p.add_argument("--sighting-sigma-arcsec", type=float, default=2.0,
                   help="noise of the telescope sightings of the rigorous+sightings run (default 2 arcsec)")
    p.set_defaults(func=run, handler=run)
    return p



def method_legend() -> list[str]:
    """What the method codes of the summary table mean, one line each."""
    from theograph.documents.doc002.experiment import METHOD_LEGEND

    return [f"  {m:<9}{text}" for m, text in METHOD_LEGEND.items()]


def run(args) -> int:
    """Run the studies named by ``args`` (an argparse Namespace from :func:`register`'s parser)."""
    from theograph.cli import emit_json, progress_for
    from theograph.documents.doc002.experiment import (
        KEYS,
        METHOD_LEGEND,
        METHODS,
        STUDY_NAMES,
        STUDY_UNITS,
        TrialPayload,
        failures,
        headline,
        run_all,
        sigma_check,
        written_files,
    )

    check_experiment_options(args)
    if not args.sighting_sigma_arcsec > 0:
        raise InputError(f"--sighting-sigma-arcsec must be > 0, got {args.sighting_sigma_arcsec}")
    client = dask_client(args.scheduler)
    studies = list(STUDY_NAMES) if args.study == "all" else [args.study]
    payload = TrialPayload("noise", model=args.model, sighting_sigma_arcsec=args.sighting_sigma_arcsec)
    try:
        results = run_all(args.out, studies=studies, trials=args.trials, workers=args.workers, client=client,
                          seed=args.seed, levels=args.levels, payload=payload,
                          write_trials=not args.no_trials_csv, progress=progress_for(args))
    finally:
        if client is not None:
            client.close()
    summary = {"out": str(args.out), "trials": args.trials, "seed": args.seed, "model": args.model,
               "methods": dict(METHOD_LEGEND), "studies": {}}
    for name, res in results.items():
        files = [str(f) for f in written_files(name, args.out, write_trials=not args.no_trials_csv)]
        summary["studies"][name] = {"csv": f"{args.out}/two_pole_{name}.csv", "svg": f"{args.out}/two_pole_{name}.svg",
                                    "files": files, "unit": STUDY_UNITS[name], "levels": list(res.levels),
                                    "mean_abs_error_last_level": headline(res), "failures_last_level": failures(res),
                                    "sigma_over_rms": sigma_check(res)}
    if getattr(args, "json", False):
        emit_json({"ok": True, **summary})
        return 0
    for name, s in summary["studies"].items():
        h = s["mean_abs_error_last_level"]
        print(f"{name}: -> {', '.join(s['files'])}")
        print(f"  mean |error| at {level_text(h['level'], s['unit'])} (t in mm, angles in pixel angles; "
              f"-: every trial failed):")
        print("  " + f"{'method':<9}" + "".join(f"{k:>11}" for k in KEYS))
        for m in METHODS:
            print("  " + f"{m:<9}" + "".join(f"{h[m][k]:>11.3g}" if math.isfinite(h[m][k]) else f"{'-':>11}"
                                             for k in KEYS))
        for m, note in s["failures_last_level"].items():
            if note:
                print(f"  {m}: {note}")
    print("methods:")
    for line in method_legend():
        print(line)
    return 0
