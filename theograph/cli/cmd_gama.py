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
                    "degrees of freedom and the datum.  With --compare, also the largest differences from\n"
                    "Gama's adjustment XML: coordinates, their sigmas and residuals (mm), angular residuals\n"
                    "and orientation shifts (cc), s0.  Sigmas are scaled as Gama scales them (a-priori or\n"
                    "a-posteriori, the file's sigma-act).",
        epilog="exit codes: 0 adjusted, 2 invalid file (the message names file, line and attribute) or points\n"
               "            the observations cannot locate (the message says what they are missing),\n"
               "            3 datum defect without constrained points, or no convergence\n"
               "examples:\n"
               "  theograph gama krumm/2D/Benning85.gkf\n"
               "  theograph gama local_3d.gkf --compare local_3d.xml --json")
    p.add_argument("network", type=Path, help="gama-local input file (.gkf)")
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
    labels = [(pid, ax) for pid, d in coords.items() for ax in d]
    sig = np.sqrt(np.maximum(np.diag(adj.covariance(labels)), 0.0)) if labels else np.zeros(0)
    out: dict = {}
    for (pid, ax), s in zip(labels, sig):
        out.setdefault(pid, {})[ax] = (coords[pid][ax], float(s))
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
    if not labels:
        return []
    sig = np.sqrt(np.maximum(np.diag(adj.covariance(labels)), 0.0))
    return [(frm, gon, float(s)) for (frm, gon), s in zip(ori, sig)]


def _tests(adj) -> dict | None:
    """Per observation row: residual, redundancy number, Baarda's w (a-priori sigma), Pope's tau (a-posteriori
    s0) and the MDB, in Gama's units (mm, cc); None without redundancy or where they cannot be computed."""
    import numpy as np

    from theograph.errors import TheographError
    from theograph.statistics import observation_statistics
    from theograph.units import cc_from_rad

    if adj.dof <= 0:
        return None
    try:
        st = observation_statistics(adj.result)
    except (TheographError, np.linalg.LinAlgError):
        return None

    def shown(value, unit):
        return float(cc_from_rad(value)) if unit == "rad" else float(value) * 1000.0 if unit == "m" else float(value)

    rows = [{"label": st.labels[i], "unit": {"rad": "cc", "m": "mm"}.get(st.unit[i], st.unit[i]),
             "residual": shown(st.residual[i], st.unit[i]), "redundancy": float(st.redundancy[i]),
             "w": float(st.w[i]), "tau": float(st.tau[i]), "mdb": shown(st.mdb[i], st.unit[i])}
            for i in range(len(st))]
    flagged = [r for r in rows if math.isfinite(r["w"]) and abs(r["w"]) > st.critical_w]
    return {"alpha": st.alpha, "critical_w": float(st.critical_w), "critical_tau": float(st.critical_tau),
            "flagged": len(flagged), "rows": rows}


def _fmt_number(v: float, digits: int) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "n/a"


def run(args):
    from theograph.gama import adjust, compare, read_gama_result, read_gkf
    from theograph.gama.compare import SIGMA0_RELATIVE

    progress = progress_for(args)
    progress(f"reading {args.network}")
    net = read_gkf(args.network)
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
        "ok": bool(res.converged), "network": str(args.network), "description": " ".join(net.description.split()),
        "axes_xy": net.axes_xy, "angles": net.angles, "converged": bool(res.converged), "reason": res.reason,
        "dof": adj.dof, "sigma_apriori": net.sigma_apr, "sigma0": adj.sigma0,
        "variance_factor": adj.variance_factor if adj.variance_factor == adj.variance_factor else None,
        "sigma_scale": scale, "datum": adj.gp.datum_text,
        "points": {pid: {ax: {"value_m": v, "sigma_mm": s} for ax, (v, s) in d.items()} for pid, d in coords.items()},
        "orientations": [{"point": frm, "value_gon": g, "sigma_cc": s} for frm, g, s in oris],
        "computed_starting_values": dict(adj.gp.starting_values),
    }
    tests = _tests(adj)
    if tests is not None:
        summary["observation_tests"] = tests
    cmp = None
    if ref is not None:
        cmp = compare(adj, ref, str(args.network))
        summary["comparison"] = {
            "gama_file": str(args.compare), "dof": {"theograph": cmp.dof[0], "gama": cmp.dof[1]},
            "sigma0": {"theograph": cmp.sigma0[0], "gama": cmp.sigma0[1]},
            "max_coordinate_mm": cmp.coordinates_mm, "max_sigma_mm": cmp.sigma_mm,
            "max_covariance_relative": cmp.covariance_rel, "max_residual_mm": cmp.residual_mm,
            "max_residual_cc": cmp.residual_cc, "max_orientation_cc": cmp.orientation_cc,
            "max_sigma0_relative": cmp.sigma0_rel, "agrees": cmp.ok(),
            "tolerance": {"mm": 0.01, "cc": 0.01, "sigma0_relative": SIGMA0_RELATIVE},
            "differences": list(cmp.differences), "notes": list(cmp.notes)}
    if args.json:
        emit_json(summary)
    else:
        say(args, f"GNU Gama network {args.network}" + (f": {summary['description'][:100]}" if summary["description"] else ""))
        say(args, f"  axes-xy {net.axes_xy}, angles {net.angles}; {len(coords)} adjusted point(s), {n_obs} "
                  f"observation rows")
        say(args, f"  {'converged' if res.converged else 'NOT converged'} ({res.reason}); dof = {adj.dof}, "
                  f"s0 = {adj.sigma0:.6g} (sigma-apr {net.sigma_apr:g}); sigmas {scale}")
        say(args, f"  datum: {adj.gp.datum_text}")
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
            say(args, "")
            say(args, f"  observation tests (alpha {tests['alpha']:g}): Baarda w with the a-priori sigmas (critical "
                      f"{tests['critical_w']:.2f}), Pope tau with s0 (critical {tests['critical_tau']:.2f}); "
                      f"{tests['flagged']} row(s) flagged by w; the largest:")
            say(args, f"  {'observation':<34} {'residual':>12} {'r %':>6} {'w':>7} {'tau':>7} {'MDB':>10}")
            worst = sorted(tests["rows"], key=lambda r: -abs(r["w"]) if math.isfinite(r["w"]) else 0.0)[:10]
            for r in worst:
                mark = "  <- check" if math.isfinite(r["w"]) and abs(r["w"]) > tests["critical_w"] else ""
                say(args, f"  {r['label'][:34]:<34} {r['residual']:>9.3f} {r['unit']:<2} {100 * r['redundancy']:>6.1f} "
                          f"{r['w']:>+7.2f} {r['tau']:>+7.2f} {r['mdb']:>7.2f} {r['unit']:<2}{mark}")
            if len(tests["rows"]) > 10:
                say(args, f"  ({len(tests['rows'])} rows in all; --json lists them)")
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
    if not res.converged:
        import sys

        sys.stderr.write(f"theograph: error: the adjustment did not converge ({res.reason})\n")
        return EXIT_UNSOLVED
    return 0
