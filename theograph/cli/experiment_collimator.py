"""``theograph experiment collimator``: document 001's precision angle method, PAGM and the rigorous
collimator graph on the same simulated benches.

    theograph experiment collimator --study {offset,field-angle,table1,all} --trials N --out DIR
        [--levels N|V1,V2,...] [--groups G] [--x0-mm X] [--focal-mm F] [--half-field-deg A] [--positions P]
        [--image-noise-um S] [--encoder-noise-arcsec S] [--seed S] [--workers W] [--no-trials-csv]
        [--scheduler ADDRESS] [--json] [-q]

writes, per study, ``DIR/collimator_<study>.csv`` (one row per level, method and parameter x0 / f: bias,
Monte-Carlo scatter, RMS, median reported sigma, scatter / sigma, the linearised model's theoretical error),
``DIR/collimator_<study>_trials.csv`` (every trial) and ``DIR/collimator_<study>.svg`` (offset and
field-angle); prints the RMS errors at the largest level.  Registered by ``theograph.cli.cmd_experiment``.
"""

from __future__ import annotations

import math

from theograph.cli.cmd_experiment import add_experiment_options, check_experiment_options, dask_client, level_text
from theograph.errors import InputError

NAME = "collimator"
HELP = "document 001: precision angle method, PAGM and rigorous graph vs principal-point offset and field angle"


def register(subparsers):
    """Add the ``collimator`` parser to an argparse subparsers object; returns the parser."""
    from theograph.documents.doc001.studies import STUDY_NAMES

    p = subparsers.add_parser(NAME, help=HELP, description=__doc__.split("\n\n")[0])
    p.add_argument("--study", choices=[*STUDY_NAMES, "all"], default="all", help="which study (default: all)")
    add_experiment_options(p, trials=200, units="offset in mm (the principal point's x0), field-angle in deg "
                                                "(the half field); table1 keeps its one level")
    p.add_argument("--groups", type=int, default=4, help="PAGM groups per bench (default 4, as Table 1)")
    p.add_argument("--x0-mm", type=float, default=None,
                   help="principal point offset from the CCD centre for the field-angle and table1 studies "
                        "(default 0.5 and 0.1 mm)")
    bench = p.add_argument_group("bench", "the simulated bench (default: 50 mm, +-20 deg, 30 positions, 0.5 um, "
                                          "1 arcsec; Table 1's set-up for table1)")
    bench.add_argument("--focal-mm", type=float, default=None, help="principal distance f [mm]")
    bench.add_argument("--half-field-deg", type=float, default=None,
                       help="half field: each group turns over +-this angle [deg] (the field-angle study "
                            "sweeps it)")
    bench.add_argument("--positions", type=int, default=None, help="turntable positions per group")
    bench.add_argument("--image-noise-um", type=float, default=None, help="star centroid noise sigma [um]")
    bench.add_argument("--encoder-noise-arcsec", type=float, default=None,
                       help="turntable encoder noise sigma [arcsec]")
    p.set_defaults(func=run, handler=run)
    return p


def bench_settings(args) -> dict:
    """The bench options given, as :func:`theograph.documents.doc001.experiment.study_scenarios` takes them
    (internal units); InputError for values no bench can have."""
    from theograph.units import rad_from_arcsec, rad_from_deg, to_internal

    out = {}
    if args.focal_mm is not None:
        if not args.focal_mm > 0:
            raise InputError(f"--focal-mm must be > 0, got {args.focal_mm}")
        out["principal_distance_m"] = float(to_internal(args.focal_mm, "mm"))
    if args.half_field_deg is not None:
        if not 0 < args.half_field_deg < 90:
            raise InputError(f"--half-field-deg must be between 0 and 90, got {args.half_field_deg}")
        out["half_field_rad"] = float(rad_from_deg(args.half_field_deg))
    if args.positions is not None:
        if args.positions < 3:
            raise InputError(f"--positions must be >= 3, got {args.positions}")
        out["n_points"] = int(args.positions)
    if args.image_noise_um is not None:
        if not args.image_noise_um > 0:
            raise InputError(f"--image-noise-um must be > 0, got {args.image_noise_um}")
        out["sigma_x_m"] = float(to_internal(args.image_noise_um, "um"))
    if args.encoder_noise_arcsec is not None:
        if not args.encoder_noise_arcsec >= 0:
            raise InputError(f"--encoder-noise-arcsec must be >= 0, got {args.encoder_noise_arcsec}")
        out["sigma_alpha_rad"] = float(rad_from_arcsec(args.encoder_noise_arcsec))
    return out


def headline(result) -> dict:
    """{method: {parameter: {rms_um, bias_um, reported_sigma_um}, "failed": count, "failures": note}} at the
    study's last level (the note as :func:`theograph.experiments.runner.failure_note` says it, '' for none)."""
    from theograph.documents.doc001.experiment import METHODS, STUDY_LEVEL_UNIT
    from theograph.experiments.runner import failure_counts, failure_note

    key = STUDY_LEVEL_UNIT[result.study]
    last = result.levels[-1]
    name, unit = key.rsplit("_", 1)
    out = {"level": last, "level_name": name, "level_unit": unit}
    trials = [t for t in result.trials if t["level"] == last]
    for m in METHODS:
        out[m] = {"failed": failure_counts(trials, m)[f"{m}_failed"], "failures": failure_note(trials, m)}
        for r in result.rows:
            if r["method"] == m and r[key] == last:
                out[m][r["parameter"]] = {k: r[k] for k in ("rms_um", "bias_um", "scatter_um", "reported_sigma_um",
                                                            "theory_um")}
    return out


def failed_before_last_level(result) -> dict:
    """{level: {method: trials failed}} of the levels before the last (which :func:`headline` covers) where
    any method failed."""
    from theograph.documents.doc001.experiment import METHODS, STUDY_LEVEL_UNIT

    key = STUDY_LEVEL_UNIT[result.study]
    out = {}
    for level in result.levels[:-1]:
        rows = {r["method"]: r["n_failed"] for r in result.rows if r[key] == level and r["parameter"] == "x0"}
        failed = {m: rows[m] for m in METHODS if rows.get(m)}
        if failed:
            out[level] = failed
    return out


def run(args) -> int:
    """Run the studies named by ``args`` (an argparse Namespace from :func:`register`'s parser)."""
    from theograph.cli import emit_json, progress_for
    from theograph.documents.doc001.experiment import METHOD_TITLES, METHODS, STUDY_NAMES, run_all, written_files

    check_experiment_options(args, min_trials=2)
    if args.groups < 2:
        raise InputError(f"--groups must be >= 2, got {args.groups}")
    studies = list(STUDY_NAMES) if args.study == "all" else [args.study]
    bench = bench_settings(args)
    if "half_field_rad" in bench and "field-angle" in studies:
        raise InputError("--half-field-deg is what the field-angle study sweeps (give its values with --levels); "
                         "with a fixed field choose --study offset or --study table1")
    client = dask_client(args.scheduler)
    try:
        results = run_all(args.out, studies=studies, trials=args.trials, n_groups=args.groups,
                          workers=args.workers, client=client, seed=args.seed, x0_mm=args.x0_mm,
                          levels=args.levels, bench=bench, write_trials=not args.no_trials_csv,
                          progress=progress_for(args))
    finally:
        if client is not None:
            client.close()
    summary = {"out": str(args.out), "trials": args.trials, "groups": args.groups, "seed": args.seed,
               "bench": bench, "methods": dict(METHOD_TITLES), "studies": {}}
    for name, res in results.items():
        entry = {"csv": f"{args.out}/collimator_{name}.csv", "levels": list(res.levels), "last_level": headline(res),
                 "failed_before_last_level": failed_before_last_level(res),
                 "files": [str(f) for f in written_files(name, res, args.out, write_trials=not args.no_trials_csv)]}
        if len(res.levels) > 1:
            entry["svg"] = f"{args.out}/collimator_{name}.svg"
        summary["studies"][name] = entry
    if getattr(args, "json", False):
        emit_json({"ok": True, **summary})
        return 0
    for name, s in summary["studies"].items():
        h = s["last_level"]
        print(f"{name}: -> {', '.join(s['files'])}")
        print(f"  at {h['level_name']} = {level_text(h['level'], h['level_unit'])}: RMS error [um] "
              f"(bias, median reported sigma)")
        for m in METHODS:
            cells = []
            for par in ("x0", "f"):
                c = h[m].get(par, {})
                cells.append(f"{par} {_cell(c.get('rms_um'), '9.3f')} ({_cell(c.get('bias_um'), '+8.3f')}, "
                             f"{_cell(c.get('reported_sigma_um'), '7.3f')})")
            print(f"  {METHOD_TITLES[m]:<42} " + "   ".join(cells))
            if h[m]["failures"]:
                print(f"  {'':<42} {h[m]['failures']}")
        for level, failed in s["failed_before_last_level"].items():
            print(f"  at {level_text(level, h['level_unit'])}, trials failed: "
                  + ", ".join(f"{METHOD_TITLES[m]} {n}" for m, n in failed.items())
                  + f" of {args.trials}" + ("" if args.no_trials_csv else
                                            " (why: the <method>_failure columns of the trials CSV)"))
    print("-: no value (every trial failed, or the method reports no sigma, as eq 3 pooled)")
    return 0


def _cell(value, spec: str) -> str:
    """A number of the summary table, or '-' in its width where there is none (NaN or missing)."""
    width = int("".join(ch for ch in spec.split(".")[0] if ch.isdigit()))
    if value is None or not math.isfinite(value):
        return f"{'-':>{width}}"
    return format(value, spec)
