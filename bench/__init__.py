"""Benchmarks, each with the targets it checks.

Installed as ``theograph.bench``: ``python -m theograph.bench.<name>`` runs one from any folder
(``factors``, ``intersection``, ``startup``, ``targets``); in the repository ``python -m bench.<name>`` runs the
checkout's.  A benchmark prints its table and its verdict and exits with status 1 when it misses a target
(0 when it meets them all), so that scripts can tell.
"""

from __future__ import annotations

#: The exit status of a benchmark that missed a target.
EXIT_MISSED = 1


def verdict(missed: list[str], met: str, unchecked: list[str] = ()) -> int:
    """Print which targets were ``missed`` (and which rows could not be checked, ``unchecked``), or ``met``
    when none was missed; returns the exit status (:data:`EXIT_MISSED` when any was missed, else 0)."""
    if unchecked:
        print("targets not checked:")
        for m in unchecked:
            print("  " + m)
    if missed:
        print("targets missed:")
        for m in missed:
            print("  " + m)
        return EXIT_MISSED
    print(met)
    return 0
