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


def gtsam_levenberg_marquardt(graph, values, n_points: int, n_poses: int):
    """GTSAM's C++ Levenberg-Marquardt on a benchmark's graph, points ``L(j)`` eliminated before poses
    ``X(i)`` (the ordering theograph uses: ~20 % faster than GTSAM's default COLAMD on these problems, the
    choice a careful GTSAM user makes), tolerances 1e-10 relative and 1e-12 absolute.  Returns (optimizer,
    result, ordering, CPU seconds of the optimisation alone)."""
    import time

    import gtsam

    ordering = gtsam.Ordering()
    for j in range(n_points):
        ordering.push_back(gtsam.symbol_shorthand.L(j))
    for i in range(n_poses):
        ordering.push_back(gtsam.symbol_shorthand.X(i))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    params.setMaxIterations(100)
    params.setOrdering(ordering)
    t = time.process_time()
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = opt.optimize()
    return opt, result, ordering, time.process_time() - t
