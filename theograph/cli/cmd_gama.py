"""``theograph gama FILE.gkf [--compare FILE.xml]``: adjust a GNU Gama (gama-local) network with theograph
and, optionally, compare with Gama's own result (see theograph/gama and docs/network.md)."""

from __future__ import annotations

import math
from pathlib import Path

from theograph.cli import EXIT_UNSOLVED, HelpFormatter, add_output_options, emit_json, progress_for, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "gama", help="adjust a GNU Gama (.gkf) network; compare with Gama's result",
        formatter_class=HelpFormatter,
        description="Read a gama-local input network (.gkf XML: points with fix/adj, directions, angles,\n"
                    "distances, zenith angles, height differences, vectors, coordinate clusters), adjust it\n"
                    "on theograph's factor graph and print the adjusted coordinates with their standard\n"
                    "deviations in Gama's axes and units (m, mm, gon, cc), the orientation shifts, s0, the\n"
                    "degrees of freedom, the global chi-square test of the variance factor (at the file's\n"
                    "conf-pr) and the datum; then per observation (line, ends and kind) its residual,\n"
                    "redundancy number, Baarda's w and Pope's tau with a mark where they exceed their critical\n"
                    "values, and the MDB (rows the others hardly check are not tested).  With --compare, also\n"
                    "the largest differences from Gama's adjustment XML: coordinates, their sigmas and\n"
                    "residuals (mm), angular residuals and orientation shifts (cc), s0.  Sigmas are scaled as\n"
                    "Gama scales them (a-priori or a-posteriori, the file's sigma-act).",
        epilog="exit codes: 0 adjusted, 2 invalid file (the message names file, line and attribute) or points\n"
               "            the observations cannot locate (the message says what they are missing),\n"
               "            3 datum defect without constrained points, no convergence, or (--compare) the\n"
               "            adjustment differs from Gama's result\n"
               "examples:\n"
               "  theograph gama demo                  (a small network shipped with theograph, simulated)\n"
               "  theograph gama demo --json\n"
               "  theograph gama krumm/2D/Benning85.gkf\n"
               "  theograph gama local_3d.gkf --compare local_3d.xml --json")
    p.add_argument("network", type=Path,
                   help="gama-local input file (.gkf), or the name of a shipped network: demo")
    p.add_argument("--compare", type=Path, default=None, metavar="FILE.xml",
                   help="Gama's adjustment result (gama-local-adjustment XML) to compare with")
    p.add_argument("--gama-covariance", action="store_true",
                   help="read vector and coordinate covariances of right-handed axes-xy as gama-local does "
                        "(y reflected in the matrix, see docs/network.md) instead of rigorously")
    p.add_argument("--ignore-approximate", action="store_true",
                   help="compute the starting values of all adjusted coordinates from the observations, "
                        "ignoring the approximate coordinates in the file (fixed and constrained ones stay)")
    add_output_options(p)
    p.set_defaults(func=run)


def _coordinates(adj) -> dict:
    """Point id -> {axis: (value m, sigma mm)} in Gama's axes, sigmas scaled like Gama's."""
    import numpy as np

    coords = adj.coordinates()
    out: dict = {}
    for pid, d in coords.items():  # each point's own covariance block: only its diagonal is printed
        labels = [(pid, ax) for ax in d]
        sig = np.sqrt(np.maximum(np.diag(adj.covariance(labels)), 0.0))
        out[pid] = {ax: (d[ax], float(s)) for (_, ax), s in zip(labels, sig)}
    return out


def _orientations(adj) -> list[tuple[str, float, float]]:
    """(stand point, orientation shift gon, sigma cc) per direction set."""
    import numpy as np

    ori = adj.orientations()
    count: dict = {}
    labels = []
    for frm, _ in ori:
        k = count.get(frm, 0)
        count[frm] = k + 1
        labels.append((frm, "orientation", k))
    sig = [float(np.sqrt(max(adj.covariance([lab])[0, 0], 0.0))) for lab in labels]
    return [(frm, gon, s) for (frm, gon), s in zip(ori, sig)]


def _fmt_number(v: float, digits: int) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "n/a"


def _global_test(adj) -> dict | None:
    """The chi-square test of the variance factor at the file's conf-pr, with Gama's ratio s0 / sigma-apr and
    its bounds; None without redundancy."""
    from theograph.statistics import global_test, global_test_text

    if adj.dof <= 0:
        return None
    gt = global_test(adj.result, alpha=1.0 - adj.network.conf_pr)
    verdict = "passed" if gt.passed else "too large" if gt.variance_factor > gt.upper else "too small"
    return {"dof": gt.dof, "alpha": gt.alpha, "variance_factor": gt.variance_factor, "lower": gt.lower,
            "upper": gt.upper, "ratio": gt.sigma0, "ratio_bounds": list(gt.ratio_bounds), "passed": gt.passed,
            "verdict": verdict, "p_value": gt.p_value,
            "text": global_test_text({"dof": gt.dof, "variance_factor": gt.variance_factor}, alpha=gt.alpha)}


def _say_tests(args, tests, show: int = 10) -> None:
    """The observation-test table: the largest tested w first, then the rows not tested."""
    say(args, "")
    say(args, f"  observation tests (alpha {tests.alpha:g}): Baarda w with the a-priori sigmas (critical "
              f"{tests.critical_w:.2f}), Pope tau with s0 (critical {_fmt_number(tests.critical_tau, 2)}); "
              f"{len(tests.flagged('w'))} row(s) flagged by w, {len(tests.flagged('tau'))} by tau"
              + (f"; {tests.not_tested} row(s) not tested (redundancy below {tests.min_redundancy:g}: the other "
                 "observations hardly check them)" if tests.not_tested else ""))
    if not tests.tau_can_reject:
        say(args, f"  the tau test cannot reject here: with {tests.dof} degree(s) of freedom |tau| is at most "
                  f"sqrt({tests.dof}) = {tests.tau_max:.2f} and "
                  + (f"its critical value is {tests.critical_tau:.2f}" if math.isfinite(tests.critical_tau)
                     else "no critical value exists"))
    tested = sorted((r for r in tests.rows if r.tested), key=lambda r: -abs(r.w))
    untested = [r for r in tests.rows if not r.tested]
    say(args, f"  {'line':>5} {'observation':<18} {'kind':<17} {'residual':>12} {'r %':>6} {'w':>7} {'tau':>7} "
              f"{'MDB':>11}")
    for r in tested[:show] + untested[:show]:
        stats = f"{r.w:>+7.2f} {r.tau:>+7.2f}" if r.tested else f"{'not tested':>15}"
        mark = [t for t, hit in (("w", r.flagged_w), ("tau", r.flagged_tau)) if hit]
        say(args, f"  {r.line:>5} {r.observation[:18]:<18} {r.kind_text:<17} {r.residual:>9.3f} {r.unit:<2} "
                  f"{100 * r.redundancy:>6.1f} {stats} {r.mdb if math.isfinite(r.mdb) else '-':>8.4} {r.unit:<2}"
                  + (f"  <- {', '.join(mark)}" if mark else ""))
    if len(tested) > show or len(untested) > show:
        say(args, f"  ({len(tests.rows)} rows in all; --json lists them)")


def run(args):
    import textwrap

    from theograph.gama import adjust, compare, read_gama_result, read_gkf
    from theograph.gama.build import covariance_convention_matters
    from theograph.gama.compare import SIGMA0_RELATIVE
    from theograph.gama.gkf import network_path
    from theograph.gama.statistics import observation_tests
    from theograph.gama.text import approximate_text

    progress = progress_for(args)
    path = network_path(args.network)
    progress(f"reading {path}")
    net = read_gkf(path)
    ref = None
    if args.compare is not None:
        progress(f"reading {args.compare}")
        ref = read_gama_result(args.compare)
    n_obs = sum(o.n_rows for o in net.observations)
    progress(f"{len(net.points)} points, {n_obs} observation rows ({', '.join(sorted(net.kinds()))}); adjusting")
    adj = adjust(net, covariance_as_gama=args.gama_covariance, ignore_approximate=args.ignore_approximate)
    res = adj.result
    coords = _coordinates(adj)
    oris = _orientations(adj)
    scale = "a posteriori" if net.sigma_act != "apriori" else "a priori"
    summary = {
        "ok": bool(res.converged), "network": str(path), "description": " ".join(net.description.split()),
        "axes_xy": net.axes_xy, "angles": net.angles, "converged": bool(res.converged), "reason": res.reason,
        "dof": adj.dof, "sigma_apriori": net.sigma_apr, "sigma0": adj.sigma0,
        "variance_factor": adj.variance_factor if adj.variance_factor == adj.variance_factor else None,
        "sigma_scale": scale, "datum": adj.gp.datum_text,
        "points": {pid: {ax: {"value_m": v, "sigma_mm": s} for ax, (v, s) in d.items()} for pid, d in coords.items()},
        "orientations": [{"point": frm, "value_gon": g, "sigma_cc": s} for frm, g, s in oris],
        "computed_starting_values": dict(adj.gp.starting_values),
    }
    ignored = adj.gp.ignored
    if ignored is not None:
        summary["ignore_approximate"] = {
            "ignored_coordinates": [f"{pid}.{ax}" for pid, ax in ignored.dropped],
            "ignored_orientations": list(ignored.orientations),
            "kept_constrained": [f"{pid}.{ax}" for pid, ax in ignored.constrained], "text": approximate_text(ignored)}
    gtest = _global_test(adj)
    if gtest is not None:
        summary["global_test"] = gtest
    tests = observation_tests(adj)
    if tests is not None and args.json:  # every row as a dict: for the JSON summary only
        summary["observation_tests"] = tests.to_dict()
    cmp, hints = None, []
    if ref is not None:
        cmp = compare(adj, ref, str(path))
        if not cmp.ok() and not adj.gp.covariance_as_gama and covariance_convention_matters(net):
            hints.append(f"gama-local reads the vector and coordinate covariances of a right-handed axes-xy "
                         f"('{net.axes_xy}') with y reflected (their xy and yz correlations change sign); "
                         "--gama-covariance reads them that way: try it to see whether that explains the difference")
        if not cmp.ok():  # the exit code (3) in the summary too, for scripts
            summary["ok"], summary["exit_code"] = False, EXIT_UNSOLVED
        summary["comparison"] = {
            "gama_file": str(args.compare), "dof": {"theograph": cmp.dof[0], "gama": cmp.dof[1]},
            "sigma0": {"theograph": cmp.sigma0[0], "gama": cmp.sigma0[1]},
            "max_coordinate_mm": cmp.coordinates_mm, "max_sigma_mm": cmp.sigma_mm,
            "max_covariance_relative": cmp.covariance_rel, "max_residual_mm": cmp.residual_mm,
            "max_residual_cc": cmp.residual_cc, "max_orientation_cc": cmp.orientation_cc,
            "max_sigma0_relative": cmp.sigma0_rel, "agrees": cmp.ok(),
            "tolerance": {"mm": 0.01, "cc": 0.01, "sigma0_relative": SIGMA0_RELATIVE},
            "differences": list(cmp.differences), "notes": list(cmp.notes), "hints": hints}
    if args.json:
        emit_json(summary)
    else:
        desc = textwrap.shorten(summary["description"], 100, placeholder=" ...")
        say(args, f"GNU Gama network {path}" + (f": {desc}" if desc else ""))
        say(args, f"  axes-xy {net.axes_xy}, angles {net.angles}; {len(coords)} adjusted point(s), {n_obs} "
                  f"observation rows")
        say(args, f"  {'converged' if res.converged else 'NOT converged'} ({res.reason}); dof = {adj.dof}, "
                  f"s0 = {adj.sigma0:.6g} (sigma-apr {net.sigma_apr:g}); sigmas {scale}")
        if gtest is not None:
            lo, hi = gtest["ratio_bounds"]
            say(args, f"  {gtest['text']}")
            say(args, f"    (as Gama prints it: s0 / sigma-apr = {gtest['ratio']:.3f}, accepted in [{lo:.3f}, {hi:.3f}])")
        say(args, f"  datum: {adj.gp.datum_text}")
        if ignored is not None:
            say(args, f"  --ignore-approximate: {approximate_text(ignored)}")
        if adj.gp.starting_values:
            computed = list(adj.gp.starting_values.items())
            say(args, f"  starting values computed for {len(computed)} point(s):")
            for pid, how in computed[:20]:
                say(args, f"    {pid}: {how}")
            if len(computed) > 20:
                say(args, f"    ... and {len(computed) - 20} more (--json lists them all)")
        say(args, "")
        say(args, f"  {'point':<12} {'x_m':>15} {'y_m':>15} {'z_m':>13}   {'sigma x/y/z mm':>22}")
        for pid, d in coords.items():
            vals = [_fmt_number(d[ax][0], 5) if ax in d else "-" for ax in "xyz"]
            sig = "/".join(_fmt_number(d[ax][1], 2) if ax in d else "-" for ax in "xyz")
            say(args, f"  {pid:<12} {vals[0]:>15} {vals[1]:>15} {vals[2]:>13}   {sig:>22}")
        if oris:
            say(args, "")
            say(args, f"  {'orientation':<12} {'shift_gon':>15} {'sigma_cc':>10}")
            for frm, g, s in oris:
                say(args, f"  {frm:<12} {g:>15.6f} {s:>10.2f}")
        if tests is not None:
            _say_tests(args, tests)
        if cmp is not None:
            say(args, "")
            say(args, f"Compared with {args.compare} (theograph - Gama, largest absolute differences):")
            say(args, f"  dof {cmp.dof[0]} / {cmp.dof[1]}, s0 {cmp.sigma0[0]:.8g} / {cmp.sigma0[1]:.8g}")
            say(args, f"  coordinates {cmp.coordinates_mm:.2e} mm, sigmas {cmp.sigma_mm:.2e} mm, "
                      f"residuals {cmp.residual_mm:.2e} mm and {cmp.residual_cc:.2e} cc, orientation shifts "
                      f"{cmp.orientation_cc:.2e} cc")
            for d in cmp.differences:
                say(args, f"  difference: {d}")
            for n in cmp.notes:
                say(args, f"  note: {n}")
            tol = f"0.01 mm / 0.01 cc / s0 {SIGMA0_RELATIVE:g} relative"
            say(args, "  " + (f"agrees within {tol}" if cmp.ok() else
                              f"DIFFERS by more than {tol} (or in dof, points, orientations, observations)"))
            for h in hints:
                say(args, f"  hint: {h}")
    if not res.converged:
        import sys

        sys.stderr.write(f"theograph: error: the adjustment did not converge ({res.reason})\n")
        return EXIT_UNSOLVED
    if cmp is not None and not cmp.ok():
        import sys

        sys.stderr.write(f"theograph: error: the adjustment differs from Gama's result {args.compare} "
                         "(the differences above)\n")
        return EXIT_UNSOLVED
    return 0
