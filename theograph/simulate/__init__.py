"""Synthetic scenarios (exact truth plus seeded noise) for testing and Monte-Carlo studies."""

from __future__ import annotations


def module_main(argv, prog: str, description: str, make) -> int:
    """The command line of a module run as ``python -m theograph.simulate.<name> OUT_DIR``: argparse's usage
    for ``--help`` (exit code 0) and a one-line error for a bad argument or a folder it cannot write (exit
    code 2, as the ``theograph`` command's), else ``make(out_dir, progress)``, which writes the project and
    returns its project file (a :class:`pathlib.Path`); prints that and the next command.  ``argv``: the
    arguments (None: ``sys.argv[1:]``)."""
    import sys
    from pathlib import Path

    from theograph.arguments import ArgumentParser, HelpFormatter, add_output_options, command, progress_for
    from theograph.errors import TheographError

    parser = ArgumentParser(prog=prog, description=description, formatter_class=HelpFormatter)
    parser.add_argument("out_dir", metavar="OUT_DIR", type=Path, help="directory to write the project into "
                        "(created)")
    add_output_options(parser, json_output=False)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2, its message already printed)
        return exc.code if isinstance(exc.code, int) else 0
    try:
        project = make(args.out_dir, progress_for(args))
    except TheographError as exc:
        sys.stderr.write(f"theograph: error: {' '.join(str(exc).split())}\n")
        return 2
    sys.stdout.write(f"wrote {project.parent}\nnext: "
                     f"{command('theograph', 'calibrate', project, '--truth', project.parent / 'truth.json')}\n")
    return 0
