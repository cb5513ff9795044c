"""``theograph simulate SCENARIO --out DIR``: simulated field data as a project (TOML + CSV files)."""

from __future__ import annotations

from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, command, emit_json, output_directory, progress_for, say

MARK = "# Simulated by theograph"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="write a simulated project (TOML + CSV) from a scenario",
        formatter_class=HelpFormatter,
        description="Simulate field data from a scenario (a shipped one by name, or a scenario .toml file)\n"
                    "and write it as a project: project.toml, the observation CSV files, and truth.json.",
        epilog="examples:\n  theograph simulate --list\n  theograph simulate demo --out sim\n"
               "  theograph calibrate sim/project.toml")
    p.add_argument("scenario", nargs="?", help="shipped scenario name or path to a scenario .toml")
    p.add_argument("--out", type=Path, help="directory to write the project into (created)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios and exit")
    add_output_options(p)
    p.set_defaults(func=run)


def simulated(project: Path) -> bool:
    """True when the file ``project`` is a project.toml that 'theograph simulate' wrote."""
    from theograph.errors import TheographError
    from theograph.files.reading import read_input_bytes

    try:
        # through the input checks: a FIFO or device named project.toml is refused, never read
        return read_input_bytes(project)[:200].decode("utf-8", "replace").startswith(MARK)
    except (TheographError, OSError):
        return False


def check_writable(directory: Path) -> None:
    """Refuse to overwrite a project.toml that theograph did not simulate."""
    from theograph.errors import InputError

    existing = directory / "project.toml"
    if (existing.exists() or existing.is_symlink()) and not simulated(existing):
        raise InputError(f"{existing} exists and was not written by 'theograph simulate'; "
                         "choose another --out directory")


def run(args):
    from theograph.errors import InputError
    from theograph.project.scenario import load_scenario, shipped_scenarios, simulate

    if args.list:
        names = shipped_scenarios()
        if args.json:
            emit_json({"ok": True, "scenarios": {n: load_scenario(n).description for n in names}})
        else:
            for n in names:
                say(args, f"{n:<12} {load_scenario(n).description}")
        return 0
    if args.scenario is None:
        raise InputError("name a scenario (theograph simulate --list shows the shipped ones)")
    if args.out is None:
        raise InputError("give the output directory with --out DIR")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    progress = progress_for(args)
    sc = load_scenario(args.scenario)
    output_directory(args.out)
    check_writable(args.out)
    sim = simulate(sc, args.out, seed=args.seed, progress=progress)
    if args.json:
        emit_json({"ok": True, "scenario": sc.name, "seed": sim.truth["seed"], "project": str(sim.project),
                   "files": [str(f) for f in sim.files], "counts": sim.counts})
        return 0
    say(args, f"scenario {sc.name!r} (seed {sim.truth['seed']}): {sc.description}")
    say(args, "  " + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in sim.counts.items() if v))
    for f in sim.files:
        say(args, f"  wrote {f}")
    say(args, "next: " + command("theograph", "calibrate", sim.project))
    return 0
