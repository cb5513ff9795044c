"""Test values that a result file lacks, added from the solve that made it.

A result file (``theograph.result/2``) stores residuals but not redundancy numbers or Baarda's w-test
values.  :func:`enrich_result_dict` computes them from the :class:`~theograph.solver.SolveResult` with
:func:`theograph.statistics.observation_statistics` and stores them in each residual entry as
``redundancy`` (M, m), ``w_test`` (M, m) and ``mdb`` (M, m) (minimal detectable bias, the row's unit);
the report shows them.
"""

from __future__ import annotations

import math

import numpy as np


def _clean(a: np.ndarray) -> list:
    return [[None if not math.isfinite(x) else float(x) for x in row] for row in np.asarray(a, float)]


def enrich_result_dict(data: dict, result, alpha: float = 0.001, power: float = 0.80) -> dict:
    """Add ``redundancy``, ``w_test`` and ``mdb`` to the residual entries of ``data`` (the dictionary of
    :func:`theograph.results.result_to_dict` for ``result``); returns ``data``.
    Leaves the test values out when the statistics cannot be computed (e.g. no degrees of freedom)."""
    from theograph.errors import TheographError
    from theograph.statistics import observation_statistics

    entries = data.get("residuals", [])
    if result.dof <= 0:
        return data
    try:
        st = observation_statistics(result, alpha=alpha, power=power)
    except (TheographError, np.linalg.LinAlgError):
        return data
    rows: dict[str, list[int]] = {}
    for i, name in enumerate(st.family):
        rows.setdefault(name, []).append(i)
    for entry in entries:
        idx = rows.get(entry.get("family"))
        if not idx:
            continue
        idx = np.array(idx)
        M = len(entry["labels"])
        m = len(entry["raw"][0]) if M and isinstance(entry["raw"][0], list) else 1
        obs, comp = st.obs[idx], st.row_in_obs[idx]
        if obs.max(initial=-1) >= M or comp.max(initial=-1) >= m:
            continue  # two families of one name: the rows cannot be told apart
        for key, values in (("redundancy", st.redundancy), ("w_test", st.w), ("mdb", st.mdb)):
            a = np.full((M, m), np.nan)
            a[obs, comp] = values[idx]
            entry[key] = _clean(a)
    return data
