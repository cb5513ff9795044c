"""``theograph experiment collimator``: document 001's precision angle method, PAGM and the rigorous
collimator graph on the same simulated benches.

    theograph experiment collimator --study {offset,field-angle,table1,all} --trials N --out DIR
        [--workers W] [--groups G] [--seed S] [--x0-mm X] [--no-trials-csv] [--scheduler ADDRESS] [--json]

writes, per study, ``DIR/collimator_<study>.csv`` (one row per level, method and parameter x0 / f: bias,
Monte-Carlo scatter, RMS, median reported sigma, scatter / sigma, the linearised model's theoretical error),
``DIR/collimator_<study>_trials.csv`` (every trial) and ``DIR/collimator_<study>.svg`` (offset and
field-angle); prints the RMS errors at the largest level.  Registered by ``theograph.cli.cmd_experiment``.
"""

from __future__ import annotations

import json
import math
import sys

from theograph.cli.cmd_experiment import add_study_options, dask_client, json_safe
from theograph.errors import InputError

NAME = "collimator"
HELP = "document 001: precision angle method, PAGM and rigorous graph vs principal-point offset and field angle"


def register(subparsers):
    """Add the ``collimator`` parser to an argparse subparsers object; returns the parser."""
    from theograph.documents.doc001.studies import STUDY_NAMES

    p = subparsers.add_parser(NAME, help=HELP, description=__doc__.split("\n\n")[0])
    p.add_argument("--study", choices=[*STUDY_NAMES, "all"], default="all", help="which study (default: all)")
    p.add_argument("--trials", type=int, default=200, help="Monte-Carlo benches per level (default 200)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: all CPUs; 1 = in this process)")
    p.add_argument("--groups", type=int, default=4, help="PAGM groups per bench (default 4, as Table 1)")
    p.add_argument("--x0-mm", type=float, default=None,
                   help="principal point offset from the CCD centre for the field-angle and table1 studies "
                        "(default 0.5 and 0.1 mm)")
    add_study_options(p, trials_csv=True)
    p.set_defaults(func=run, handler=run)
    return p



def headline(result) -> dict:
    """{method: {parameter: {rms_um, bias_um, reported_sigma_um}}} at the study's last level."""
    from theograph.documents.doc001.experiment import METHODS, STUDY_LEVEL_UNIT

    key = STUDY_LEVEL_UNIT[result.study]
    last = result.levels[-1]
    out = {"level": last, "level_name": key}
    for m in METHODS:
        out[m] = {}
        for r in result.rows:
            if r["method"] == m and r[key] == last:
                out[m][r["parameter"]] = {k: r[k] for k in ("rms_um", "bias_um", "scatter_um", "reported_sigma_um",
                                                            "theory_um")}
    return out


def run(args) -> int:
    """Run the studies named by ``args`` (an argparse Namespace from :func:`register`'s parser)."""
    from theograph.documents.doc001.experiment import (
        METHOD_TITLES,
        METHODS,
        STUDY_NAMES,
        run_all,
    )

    if args.trials < 2:
        raise InputError(f"--trials must be >= 2, got {args.trials}")
    if args.workers is not None and args.workers < 0:
        raise InputError(f"--workers must be >= 0, got {args.workers}")
    if args.groups < 2:
        raise InputError(f"--groups must be >= 2, got {args.groups}")
    client = dask_client(args.scheduler)
    studies = list(STUDY_NAMES) if args.study == "all" else [args.study]

    def progress(name, done, total):
        if getattr(args, "quiet", False):
            return
        if done == total or done % max(1, total // 20) == 0:
            print(f"{name}: {done}/{total} trials", file=sys.stderr, flush=True)

    try:
        results = run_all(args.out, studies=studies, trials=args.trials, n_groups=args.groups,
                          workers=args.workers, client=client, seed=args.seed, x0_mm=args.x0_mm,
                          write_trials=not args.no_trials_csv, progress=progress)
    finally:
        if client is not None:
            client.close()
    summary = {"out": str(args.out), "trials": args.trials, "groups": args.groups, "seed": args.seed,
               "studies": {}}
    for name, res in results.items():
        entry = {"csv": f"{args.out}/collimator_{name}.csv", "levels": list(res.levels), "last_level": headline(res)}
        if len(res.levels) > 1:
            entry["svg"] = f"{args.out}/collimator_{name}.svg"
        summary["studies"][name] = entry
    if getattr(args, "json", False):
        print(json.dumps(json_safe(summary), indent=2))
        return 0
    for name, s in summary["studies"].items():
        h = s["last_level"]
        print(f"{name}: -> {s['csv']}" + (f", {s['svg']}" if "svg" in s else ""))
        print(f"  at {h['level_name']} = {h['level']:g}: RMS error [um] (bias, median reported sigma)")
        for m in METHODS:
            cells = []
            for par in ("x0", "f"):
                c = h[m].get(par, {})
                cells.append(f"{par} {c.get('rms_um', math.nan):9.3f} ({c.get('bias_um', math.nan):+8.3f}, "
                             f"{c.get('reported_sigma_um', math.nan):7.3f})")
            print(f"  {METHOD_TITLES[m]:<42} " + "   ".join(cells))
    return 0
