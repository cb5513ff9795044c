"""``theograph experiment quasi-concentric``: the sweeps of document 000, section 5.1.

    theograph experiment quasi-concentric --sweep {object-noise,image-noise,centre-noise,encoder-noise,
        focal-error,eccentricity,all} --trials N --workers W --out DIR [--levels L] [--seed S]
        [--scheduler ADDRESS] [--json] [-q]

writes ``DIR/<sweep>.csv`` (one row per level) and ``DIR/<sweep>.svg`` for each sweep run, and prints the
ratios of the document's to the rigorous model's RMS errors and of RMS error to reported sigma at the
largest level.  ``all`` is the document's five sweeps; ``eccentricity`` (not in the document) is run only
when named.  Registered by ``theograph.cli.cmd_experiment`` (discovers ``experiment_*.py`` modules).
"""

from __future__ import annotations

import sys

from theograph.cli.cmd_experiment import add_study_options, dask_client
from theograph.errors import InputError

NAME = "quasi-concentric"
HELP = "document 000 section 5.1 sweeps: document LM vs rigorous model (CSV + SVG per sweep)"


def register(subparsers):
    """Add the ``quasi-concentric`` parser to an argparse subparsers object; returns the parser."""
    from theograph.documents.doc000.sweeps import SWEEPS

    p = subparsers.add_parser(NAME, help=HELP, description=__doc__.split("\n\n")[0])
    p.add_argument("--sweep", choices=[*SWEEPS, "all"], default="all",
                   help="which sweep to run; 'all' = the document's five (default)")
    p.add_argument("--trials", type=int, default=100, help="Monte-Carlo trials per level (default 100)")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all CPUs; 1 = in this process)")
    p.add_argument("--out", required=True, help="output directory for <sweep>.csv and <sweep>.svg")
    p.add_argument("--levels", type=int, default=None,
                   help="run only this many levels per sweep, spread over the document's range (both ends "
                        "included; for quick runs)")
    from theograph.cli import add_output_options

    add_output_options(p)
    add_study_options(p, trials_csv=False)
    p.set_defaults(func=run, handler=run)
    return p



def run(args) -> int:
    """Run the sweeps named by ``args`` (an argparse Namespace from :func:`register`'s parser)."""
    from theograph.documents.doc000.experiment import DOCUMENT_SWEEPS, ERROR_KEYS, ratios, run_all

    if args.trials < 1:
        raise InputError(f"--trials must be >= 1, got {args.trials}")
    if args.workers is not None and args.workers < 0:
        raise InputError(f"--workers must be >= 0, got {args.workers}")
    if args.levels is not None and args.levels < 2:
        raise InputError(f"--levels must be >= 2, got {args.levels}")
    sweeps = list(DOCUMENT_SWEEPS) if args.sweep == "all" else [args.sweep]
    client = dask_client(args.scheduler)

    def progress(name, done, total):
        if getattr(args, "quiet", False):
            return
        if done == total or done % max(1, total // 20) == 0:
            print(f"{name}: {done}/{total} trials", file=sys.stderr, flush=True)

    try:
        results = run_all(args.out, sweeps=sweeps, trials=args.trials, workers=args.workers, client=client,
                          seed=args.seed, levels_per_sweep=args.levels, progress=progress)
    finally:
        if client is not None:
            client.close()
    summary = {"out": str(args.out), "trials": args.trials, "seed": args.seed, "sweeps": {}}
    for name, res in results.items():
        summary["sweeps"][name] = {"csv": f"{args.out}/{name}.csv", "svg": f"{args.out}/{name}.svg",
                                   "levels": list(res.sweep.levels), "ratios": ratios(res)}
    if getattr(args, "json", False):
        from theograph.cli import emit_json

        emit_json({"ok": True, **summary})
        return 0
    for name, s in summary["sweeps"].items():
        print(f"{name}: at {s['levels'][-1]:g} -> {s['csv']}, {s['svg']}")
        print(f"  {'parameter':<14} {'doc/rig RMS':>11} {'doc RMS/sigma':>13} {'rig RMS/sigma':>13}")
        for k in ERROR_KEYS:
            r = s["ratios"][k]
            print(f"  {k:<14} {r['rms_ratio_last']:>11.2f} {r['doc_calibration_last']:>13.2f} "
                  f"{r['rig_calibration_last']:>13.2f}")
    return 0
