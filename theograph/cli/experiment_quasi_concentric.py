"""``theograph experiment quasi-concentric``: the sweeps of document 000, section 5.1.

    theograph experiment quasi-concentric --sweep {object-noise,image-noise,centre-noise,encoder-noise,
        focal-error,eccentricity,all} --trials N --out DIR [--levels N|V1,V2,...] [--seed S] [--workers W]
        [--no-trials-csv] [--scheduler ADDRESS] [--json] [-q]

writes ``DIR/<sweep>.csv`` (one row per level), ``DIR/<sweep>_trials.csv`` (every trial) and
``DIR/<sweep>.svg`` for each sweep run, and prints the
ratios of the document's to the rigorous model's RMS errors and of RMS error to reported sigma at the
largest level.  ``all`` is the document's five sweeps; ``eccentricity`` (not in the document) is run only
when named.  Registered by ``theograph.cli.cmd_experiment`` (discovers ``experiment_*.py`` modules).
"""

from __future__ import annotations

from theograph.cli.cmd_experiment import add_experiment_options, check_experiment_options, dask_client, level_text

NAME = "quasi-concentric"
HELP = "document 000 section 5.1 sweeps: document LM vs rigorous model (CSV + SVG per sweep)"


def register(subparsers):
    """Add the ``quasi-concentric`` parser to an argparse subparsers object; returns the parser."""
    from theograph.documents.doc000.sweeps import SWEEPS

    p = subparsers.add_parser(NAME, help=HELP, description=__doc__.split("\n\n")[0])
    p.add_argument("--sweep", choices=[*SWEEPS, "all"], default="all",
                   help="which sweep to run; 'all' = the document's five (default)")
    units = ", ".join(f"{s.name} in {s.unit}" for s in SWEEPS.values())
    add_experiment_options(p, trials=100, units=units)
    p.set_defaults(func=run, handler=run)
    return p


def run(args) -> int:
    """Run the sweeps named by ``args`` (an argparse Namespace from :func:`register`'s parser)."""
    from theograph.cli import emit_json, progress_for
    from theograph.documents.doc000.experiment import (
        DOCUMENT_SWEEPS,
        ERROR_KEYS,
        SWEEPS,
        ratios,
        run_all,
        start_independence_note,
        written_files,
    )

    check_experiment_options(args)
    sweeps = list(DOCUMENT_SWEEPS) if args.sweep == "all" else [args.sweep]
    client = dask_client(args.scheduler)
    try:
        results = run_all(args.out, sweeps=sweeps, trials=args.trials, workers=args.workers, client=client,
                          seed=args.seed, levels=args.levels, write_trials=not args.no_trials_csv,
                          progress=progress_for(args))
    finally:
        if client is not None:
            client.close()
    note = start_independence_note(results)
    summary = {"out": str(args.out), "trials": args.trials, "seed": args.seed, "sweeps": {}, "notes": []}
    for name, res in results.items():
        files = [str(f) for f in written_files(name, args.out, write_trials=not args.no_trials_csv)]
        summary["sweeps"][name] = {"csv": f"{args.out}/{name}.csv", "svg": f"{args.out}/{name}.svg",
                                   "files": files, "unit": SWEEPS[name].unit, "levels": list(res.sweep.levels),
                                   "ratios": ratios(res)}
    if note:
        summary["notes"].append(note)
    if getattr(args, "json", False):
        emit_json({"ok": True, **summary})
        return 0
    for name, s in summary["sweeps"].items():
        print(f"{name}: {level_text(s['levels'][-1], s['unit'])} (largest level) -> {', '.join(s['files'])}")
        print(f"  {'parameter':<14} {'doc/rig RMS':>11} {'doc RMS/sigma':>13} {'rig RMS/sigma':>13}")
        for k in ERROR_KEYS:
            r = s["ratios"][k]
            print(f"  {k:<14} {r['rms_ratio_last']:>11.2f} {r['doc_calibration_last']:>13.2f} "
                  f"{r['rig_calibration_last']:>13.2f}")
    print("doc/rig RMS: the document's RMS error over the rigorous model's (> 1: the rigorous model is better); "
          "RMS/sigma: RMS error over the reported sigma (1: the sigmas are right)")
    for n in summary["notes"]:
        print(n)
    return 0
