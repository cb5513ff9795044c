"""``theograph kinds [KIND ...]``: the observation kinds a project file can hold, with their CSV columns
(units in the column names), entry keys and what each constrains."""

from __future__ import annotations

from theograph.cli import HelpFormatter, add_output_options, emit_json, say


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "kinds", help="list the observation kinds of project files (columns, units, what they constrain)",
        formatter_class=HelpFormatter,
        description="Print every observation kind a project's [[observations]] entry may name with type = ...:\n"
                    "its CSV columns with their units, the keys of the entry, what its residuals are and\n"
                    "what it constrains.  docs/project-format.md has worked examples.",
        epilog="examples:\n  theograph kinds\n  theograph kinds direction gnss-vector\n  theograph kinds --json")
    p.add_argument("kinds", nargs="*", metavar="KIND", help="only these kinds (default: all)")
    add_output_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from theograph import kinds
    from theograph.kinds.base import spelled

    chosen = [kinds.get(k) for k in args.kinds] if args.kinds else list(kinds.KINDS.values())
    if args.json:
        emit_json({"ok": True, "kinds": [{
            "name": k.name, "aliases": list(k.aliases), "title": k.title, "constrains": k.constrains,
            "columns": [{"name": spelled(c), "required": c.required, "doc": c.doc} for c in k.columns]
            if k.reads_csv else None,
            "options": [{"key": o.spelled(), "doc": o.doc, "default": o.default} for o in k.options],
            "residuals": None if k.residuals is None else {"group": k.residuals.group, "unit": k.residuals.unit,
                                                           "shown_unit": k.residuals.shown_unit,
                                                           "components": list(k.residuals.components),
                                                           "what": k.residuals.what}} for k in chosen]})
        return 0
    # the notation first: every kind's columns below are written in it
    say(args, units_line() + "\n")
    say(args, "\n\n".join(k.describe() for k in chosen))
    return 0


def units_line() -> str:
    from theograph.units import ANGLE_UNITS, LENGTH_UNITS

    return (f"Units in column and key names: <angle> is one of {', '.join(ANGLE_UNITS)}, or dms (text such as "
            f"12°30'15.2\"); <length> one of {', '.join(LENGTH_UNITS)}; covariances <length>2 (m2, mm2).\n"
            "Each kind's residuals are in the unit named below (arcsec for angles), as residuals.csv, calibrate's\n"
            "output and the report give them; the result file keeps radians.")
