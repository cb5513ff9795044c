"""``theograph calibrate PROJECT``: load and validate a project, solve it, print and write the result."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import (
    EXIT_UNSOLVED,
    HelpFormatter,
    add_output_options,
    command,
    default_output,
    emit_json,
    output_directory,
    progress_for,
    say,
)

RESULT_NAME = "calibration.json"
NOT_CONVERGED_NAME = "calibration.not-converged.json"  # the last iterate of a solve that did not converge
BYTES_PER_OBSERVATION = 2048  # calibration.json and residuals.csv with test values take about 1 kB a row


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate", help="calibrate the stations of a project (validate, solve, write the result)",
        formatter_class=HelpFormatter,
        description="Load and validate a project file and its observation files, adjust every station,\n"
                    "camera and point in one solve, print the estimates with sigmas and the observability\n"
                    "report, and write calibration.json (schema theograph.result/2) with CSV tables; a solve\n"
                    "that does not converge writes its last iterate to calibration.not-converged.json instead\n"
                    "(never over an earlier calibration.json) and exits with code 3.",
        epilog="exit codes: 0 solved (a solution whose global test rejects sigma0 or that looks implausible\n"
               "              is printed with a warning), 2 invalid input (the message names file, line and\n"
               "              field), 3 the data cannot determine the unknowns, no convergence, or with\n"
               "              --strict a solution the warnings doubt (it is written all the same)\n"
               "example:\n  theograph calibrate sim/project.toml --out sim/results")
    p.add_argument("project", type=Path, help="project file (.toml, schema theograph.project/1)")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: 'results' next to the project file; for a project shipped "
                        "with theograph, '<project name>-results' in the working directory)")
    p.add_argument("--check", action="store_true",
                   help="only load and validate the project and compute its starting values; solve nothing")
    p.add_argument("--hold-undetermined", action="store_true",
                   help="solve even when the data cannot determine some parameters, holding those at their "
                        "starting values (they are reported); default: stop with exit code 3")
    p.add_argument("--strict", action="store_true",
                   help="exit with code 3 when the global test rejects sigma0 or the solution looks implausible "
                        "(default: exit 0 with a warning)")
    p.add_argument("--show-fixed", action="store_true", help="also print the fixed parameters")
    p.add_argument("--statistics", choices=("auto", "always", "never"), default="auto",
                   help="redundancy numbers, Baarda's w-tests and MDBs per observation in the result and the "
                        "output ('auto': up to 250000 residual rows, where they take seconds)")
    p.add_argument("--truth", type=Path, default=None, metavar="TRUTH.json",
                   help="a simulation's truth (truth.json of 'theograph simulate'): print every estimate's "
                        "error over its sigma")
    add_output_options(p)
    p.set_defaults(func=run)


def run(args):
    from theograph.project import load_project
    from theograph.project.run import (
        add_statistics,
        doubts,
        format_correlations,
        format_estimates,
        format_points,
        format_robust,
        format_starting,
        format_statistics,
        format_tests,
        save,
        solve_project,
        summary,
        warnings_about_start,
    )
    from theograph.project.tables import write_tables

    progress = progress_for(args)
    progress(f"loading {args.project}")
    project = load_project(args.project, progress)
    truth = None
    if args.truth is not None:
        from theograph.project.truth import read_truth

        truth = read_truth(args.truth)
    n_obs = {o.name: len(o) for o in project.observations}
    progress(f"project {project.name!r}: {len(project.stations)} station(s), {len(project.cameras)} camera(s), "
             + ", ".join(f"{k} ({v})" for k, v in n_obs.items()))
    if args.check:
        from theograph.project import build_problem

        if project.observations_for("calibration"):
            # the starting values too: a point nothing locates is found here, before any solve
            built = build_problem(project, "calibration")
            for note in built.starts.notes:
                progress("starting values: " + note.text())
        if args.json:
            emit_json({"ok": True, "project": project.summary()})
        else:
            say(args, f"{args.project}: valid ({sum(n_obs.values())} observations in {len(n_obs)} file(s))")
        return 0
    # the folder is checked before the solve: one that cannot take the result is reported at once
    out = output_directory(args.out if args.out is not None else
                           default_output(project.directory, "results", f"{project.name}-results", progress),
                           create=False, estimate=BYTES_PER_OBSERVATION * sum(n_obs.values()))
    solved = solve_project(project, "calibration", progress=progress,
                           on_deficiency="report" if args.hold_undetermined else None)
    add_statistics(solved, args.statistics, progress)
    data = solved.data
    converged = data["solver"]["converged"]
    if converged:
        from theograph.files.output import staged

        frame = project.frame.frame if project.frame else None
        # the result and its tables as one: all of them replace the folder's earlier ones, or none
        before = {f.name for f in out.iterdir()} if out.is_dir() else set()
        with staged(out) as stage:
            save(solved, stage / RESULT_NAME)
            written = write_tables(solved.data, stage, frame, project.frame.crs if project.frame else None)
        path, tables = out / RESULT_NAME, [out / t.name for t in written]
        replaced = [f for f in (path, *tables) if f.name in before]
        progress(f"wrote {path} and {len(tables)} CSV tables")
    else:
        # the last iterate is no result: beside an earlier calibration.json, never over it, and no tables
        replaced = [out / NOT_CONVERGED_NAME] if (out / NOT_CONVERGED_NAME).exists() else []
        path = save(solved, out / NOT_CONVERGED_NAME)
        tables = []
        progress(f"wrote the last iterate to {path}")
    errors = None
    if truth is not None:
        from theograph.project.truth import truth_errors

        errors = truth_errors(data, truth)
    if args.json:
        s = summary(data, path)
        s["tables"] = [str(t) for t in tables]
        s["replaced"] = [str(f) for f in replaced]
        s["doubts"] = doubts(data)
        if not converged or (s["doubts"] and args.strict):
            # what the exit code says (3), for scripts that read the summary
            s["ok"], s["exit_code"] = False, EXIT_UNSOLVED
        if errors is not None:
            s["truth"] = {"file": str(args.truth), "max_ratio": max((e.ratio for e in errors), default=None),
                          "errors": [{"label": e.label, "unit": e.unit, "error": e.error, "sigma": e.sigma,
                                      "ratio": e.ratio} for e in errors]}
        emit_json(s)
    else:
        say(args, format_statistics(data))
        say(args, "")
        if format_starting(data):
            say(args, format_starting(data))
            say(args, "")
        if data.get("robust"):
            say(args, format_robust(data))
            say(args, "")
        say(args, format_estimates(data, show_fixed=args.show_fixed))
        say(args, "")
        unknown = [n for n, p in data["points"].items() if p.get("kind") == "unknown"]
        if unknown:
            say(args, f"Unknown points ({len(unknown)}), local frame:")
            say(args, format_points(data, unknown))
            say(args, "")
        say(args, "Observability: " + (solved.result.observability.text() if solved.result.observability else "n/a"))
        say(args, "")
        for text in (format_tests(data), format_correlations(data)):
            if text:
                say(args, text)
                say(args, "")
        if errors is not None:
            from theograph.project.truth import format_truth

            say(args, format_truth(errors, str(args.truth)))
            say(args, "")
        def was(f):  # a re-run into the same folder says what it replaced
            return " (replaced the earlier one)" if f in replaced else ""

        say(args, f"result: {path}{was(path)}")
        for t in tables:
            say(args, f"table:  {t}{was(t)}")
        if converged:  # the last iterate of a failed solve is no calibration to go on with
            say(args, "next: " + command("theograph", "report", path))
            say(args, "      " + command("theograph", "view", path))
        if converged and project.observations_for("intersection"):
            # the targets of this project, with the calibration just made
            say(args, "      " + command("theograph", "intersect", args.project, "--calibration", path, "--out",
                                            out / "intersection"))
    import sys

    if not converged:
        # what the build found suspicious may be why
        for why in data.get("warnings", []) + warnings_about_start(data):
            sys.stderr.write(f"theograph: warning: {why}\n")
        sys.stderr.write(f"theograph: error: the solver did not converge ({data['solver']['reason']}); "
                         f"the last iterate is in {path}: check the units in the column names (a_deg, a_gon ...), "
                         "the starting values (leave them out for calibrate to compute), and the largest residuals "
                         "of the iterate ('theograph report' reads it)\n")
        return EXIT_UNSOLVED
    reasons = doubts(data)
    for why in warnings_about_start(data):
        if why not in reasons:  # the solve reached a plausible solution all the same: no doubt for --strict
            sys.stderr.write(f"theograph: warning: about the start: {why}\n")
    for why in reasons:
        sys.stderr.write(f"theograph: warning: {why}\n")
    if reasons and args.strict:
        sys.stderr.write(f"theograph: error: --strict: the solution in {path} is doubtful (the warnings above)\n")
        return EXIT_UNSOLVED
    return 0
