"""A generic Monte-Carlo runner: many independent, seeded trials on a local process pool or a Dask cluster.

A *trial* is a picklable :class:`Trial` (level, trial number, seed, payload); a *trial function* is a
module-level function ``fn(trial) -> dict`` (it must be importable by name in the worker processes).
Every trial's seed is derived from the study's base seed, the level's *value* and the trial's number alone,
so a study gives the same numbers whatever the number of workers, the executor, the order in which the
trials finish (``test_results_do_not_depend_on_the_executor``) or the other levels run beside it (a level
of 0.3 px draws the same noise in ``--levels 0.3,`` as in ``--levels 0,0.3,1``).

:class:`Levels` is what an experiment's ``--levels`` says: a count of levels spread over the study's own
range, or explicit values, each in the study's unit or with a unit of its own (``5mm``, ``1cm``).

Executors, chosen by :func:`run_trials`:

- ``workers=1`` (or 0): in this process, one after the other (debugging, small runs);
- ``workers=N`` (default: the number of CPUs): a local :class:`concurrent.futures.ProcessPoolExecutor`
  with the ``spawn`` start method by default (a forked child inherits the parent's thread pools, e.g.
  GTSAM's, in an undefined state).  As always with ``spawn``, a script that calls this must keep its
  top-level code under ``if __name__ == "__main__":``;
- ``client=``: a ``dask.distributed.Client`` (anything with ``map`` and ``gather``) for studies too large
  for one machine (``pip install "theograph[distributed]"``), or any :class:`concurrent.futures.Executor`.

A method that fails inside a trial does not end the study: :func:`attempt` runs it and returns the
failure's reason instead, which the trial records in its row (a ``<method>_failure`` field, '' when it
succeeded); :func:`failure_counts` counts them per level for the summary, :func:`failure_note` says them.
"""

from __future__ import annotations

import csv
import multiprocessing
import os
import re
import struct
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from theograph.errors import InputError, TheographError
from theograph.units import ANGLE_UNITS, LENGTH_UNITS, from_internal, to_internal


@dataclass(frozen=True)
class Trial:
    """One Monte-Carlo trial: ``level`` (the swept value) at position ``level_index``, trial number
    ``trial`` at that level, its own ``seed`` (int, for ``numpy.random.default_rng``) and a picklable
    ``payload`` (settings the trial function needs)."""

    level_index: int
    level: float
    trial: int
    seed: int
    payload: Any = None


def _level_key(level: float) -> int:
    """An integer naming a level's value: its IEEE-754 bits after rounding to 12 significant digits (so that
    30 mm reached as 3 cm gives the key of 30 mm) and with -0.0 read as 0.0."""
    value = float(f"{float(level):.12g}") + 0.0
    return int.from_bytes(struct.pack("<d", value), "little")


def trial_seed(base_seed: int, level: float, trial: int) -> int:
    """The seed of trial ``trial`` at the level of value ``level`` of a study seeded ``base_seed`` (an int
    in [0, 2**63)), from numpy's SeedSequence: independent streams, reproducible from the three numbers and
    independent of the other levels of the study."""
    if base_seed < 0 or trial < 0:
        raise InputError(f"seeds and trial numbers must be >= 0, got {base_seed}, {trial}")
    if not np.isfinite(level):
        raise InputError(f"a level must be finite, got {level!r}")
    ss = np.random.SeedSequence(int(base_seed), spawn_key=(_level_key(level), int(trial)))
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def plan_trials(levels: Sequence[float], trials: int, *, seed: int = 0, payload: Any = None) -> list[Trial]:
    """``trials`` trials at each of ``levels``, level-major, with seeds from :func:`trial_seed`.
    ``payload`` is one object for all trials or a sequence with one per level."""
    if trials < 1:
        raise InputError(f"need at least one trial per level, got {trials}")
    levels = [float(x) for x in levels]
    if not levels:
        raise InputError("no levels to run")
    per_level = (list(payload) if isinstance(payload, (list, tuple)) else [payload] * len(levels))
    if len(per_level) != len(levels):
        raise InputError(f"payload: {len(per_level)} entries for {len(levels)} levels")
    return [Trial(i, lv, t, trial_seed(seed, lv, t), per_level[i]) for i, lv in enumerate(levels)
            for t in range(trials)]


# ----- levels --------------------------------------------------------------------------------------------

_LEVEL_RE = re.compile(r"^\s*(?P<value>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(?P<unit>[a-zA-Z]*)\s*$")
_COUNT_RE = re.compile(r"^\s*\d+\s*$")


def spread_levels(levels: Sequence[float], count: int) -> tuple[float, ...]:
    """``count`` of ``levels``, evenly spread over them, both ends included (fewer if there are fewer)."""
    if count < 2:
        raise InputError(f"a count of levels must be >= 2, got {count}")
    idx = np.unique(np.round(np.linspace(0, len(levels) - 1, count)).astype(int))
    return tuple(float(levels[i]) for i in idx)


@dataclass(frozen=True)
class Levels:
    """The levels an experiment runs: ``count`` levels spread over the study's own range (both ends
    included), or explicit ``values``, pairs (value, unit) where the unit is None for the study's unit."""

    count: int | None = None
    values: tuple[tuple[float, str | None], ...] = ()

    def resolve(self, default: Sequence[float], unit: str, study: str) -> tuple[float, ...]:
        """The levels in ``unit`` (the study's) for study ``study`` whose own levels are ``default``."""
        if self.count is not None:
            return spread_levels(default, self.count)
        if not self.values:
            return tuple(float(x) for x in default)
        out = []
        for value, given in self.values:
            if given is None or given == unit:
                out.append(float(value))
                continue
            same_kind = ((given in ANGLE_UNITS and unit in ANGLE_UNITS)
                         or (given in LENGTH_UNITS and unit in LENGTH_UNITS))
            if not same_kind:
                raise InputError(f"--levels {value:g}{given}: the {study} levels are in {unit}; give them in "
                                 f"{unit} or a unit convertible to it")
            out.append(float(f"{float(from_internal(to_internal(value, given), unit)):.12g}"))
        return tuple(out)


def parse_levels(text: str) -> Levels:
    """``--levels``: a whole number N (N levels spread over the study's range, N >= 2) or comma-separated
    values, each optionally with a unit: ``0.1,0.3,1``, ``5mm,1cm``, ``0.3,`` (one level)."""
    text = str(text).strip()
    if _COUNT_RE.match(text):
        n = int(text)
        if n < 2:
            raise InputError(f"--levels {text}: a count of levels must be >= 2 (one level: give its value, "
                             f"e.g. '--levels 0.3,')")
        return Levels(count=n)
    parts = [t for t in text.split(",") if t.strip()]
    if not parts:
        raise InputError(f"--levels {text!r}: give a count (e.g. 5) or values (e.g. 0.1,0.3,1)")
    values = []
    units = set(ANGLE_UNITS) | set(LENGTH_UNITS) | {"px"}
    for part in parts:
        m = _LEVEL_RE.match(part)
        if m is None:
            raise InputError(f"--levels: cannot read {part.strip()!r} as a number with an optional unit "
                             f"(e.g. 0.3, 20mm, 5arcsec)")
        unit = m.group("unit") or None
        if unit is not None and unit not in units:
            raise InputError(f"--levels: unknown unit {unit!r} in {part.strip()!r}; expected one of "
                             f"{', '.join(sorted(units))}")
        values.append((float(m.group("value")), unit))
    return Levels(values=tuple(values))


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_trials(fn: Callable[[Trial], Any], trials: Sequence[Trial], *, workers: int | None = None,
               client=None, chunksize: int | None = None,
               progress: Callable[[int, int], None] | None = None, start_method: str = "spawn") -> list:
    """Run ``fn`` on every trial; returns the results in the order of ``trials``.

    ``workers``: processes of the local pool (None: all CPUs; 1 or 0: in this process).  ``client``: a Dask
    distributed Client or a concurrent.futures Executor to use instead (``workers`` is then ignored).
    ``progress(done, total)`` is called as trials finish (in this process).  ``start_method``: of the
    local pool ('spawn', 'forkserver' or 'fork', see :mod:`multiprocessing`).  An exception raised by a trial
    propagates (trial functions catch the failures they expect and report them in their result)."""
    trials = list(trials)
    total = len(trials)
    if total == 0:
        return []
    if client is not None:
        return _run_on_client(fn, trials, client, progress)
    workers = _default_workers() if workers is None else int(workers)
    if workers < 0:
        raise InputError(f"workers must be >= 0, got {workers}")
    if workers <= 1 or total == 1:
        out = []
        for i, t in enumerate(trials):
            out.append(fn(t))
            if progress is not None:
                progress(i + 1, total)
        return out
    chunk = chunksize or max(1, total // (8 * workers))
    try:
        ctx = multiprocessing.get_context(start_method)
    except ValueError:
        raise InputError(f"unknown start method {start_method!r}; expected one of "
                         f"{multiprocessing.get_all_start_methods()}") from None
    with ProcessPoolExecutor(max_workers=min(workers, total), mp_context=ctx) as pool:
        out = []
        for i, r in enumerate(pool.map(fn, trials, chunksize=chunk)):
            out.append(r)
            if progress is not None:
                progress(i + 1, total)
        return out


def _run_on_client(fn, trials, client, progress):
    total = len(trials)
    if isinstance(client, Executor):
        futures = [client.submit(fn, t) for t in trials]
        out = []
        for i, f in enumerate(futures):
            out.append(f.result())
            if progress is not None:
                progress(i + 1, total)
        return out
    if not (hasattr(client, "map") and hasattr(client, "gather")):
        raise InputError(f"client must be a dask.distributed Client or a concurrent.futures Executor, got "
                         f"{type(client).__name__}")
    # pure=False: two trials with equal arguments must still both run (they never are equal here, but a
    # user's payload might hash alike).
    futures = client.map(fn, trials, pure=False)
    if progress is None:
        return client.gather(futures)
    out = []
    for i, f in enumerate(futures):
        out.append(f.result())
        progress(i + 1, total)
    return out


def group_by_level(trials: Sequence[Trial], results: Sequence) -> list[list]:
    """Results grouped per level (list indexed by level_index), trials in order."""
    if len(trials) != len(results):
        raise InputError(f"{len(trials)} trials but {len(results)} results")
    n = max(t.level_index for t in trials) + 1
    out: list[list] = [[] for _ in range(n)]
    for t, r in zip(trials, results):
        out[t.level_index].append(r)
    return out


#: What :func:`attempt` records as a method's failure: the project's errors, and what GTSAM (whose Python
#: wrapper raises plain RuntimeError) and numpy's linear algebra raise.  Programming errors propagate.
TRIAL_FAILURES = (TheographError, RuntimeError, np.linalg.LinAlgError)


def failure_reason(exc: BaseException) -> str:
    """A failure in a trial's row: the exception's class and the first line of its message."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def attempt(fn: Callable, *args, **kwargs) -> tuple[Any, str]:
    """``(fn(*args, **kwargs), '')``, or ``(None, reason)`` where it raises one of :data:`TRIAL_FAILURES`
    (not NotImplementedError or RecursionError, which are RuntimeErrors but mistakes in the code)."""
    try:
        return fn(*args, **kwargs), ""
    except (NotImplementedError, RecursionError):
        raise
    except TRIAL_FAILURES as exc:
        return None, failure_reason(exc)


def not_converged(reason: str) -> str:
    """The failure of a method that ran but did not converge."""
    return f"not converged: {reason}"


def failure_counts(trials: Sequence[dict], method: str) -> dict:
    """``{method}_failed`` (trials whose ``{method}_failure`` is not empty) and ``{method}_errors`` (of
    those, the ones that raised an error rather than not converging), for a level's summary row."""
    reasons = [t.get(f"{method}_failure", "") for t in trials]
    failed = [r for r in reasons if r]
    return {f"{method}_failed": len(failed),
            f"{method}_errors": sum(1 for r in failed if not r.startswith(not_converged("")))}


def failure_note(trials: Sequence[dict], method: str) -> str:
    """What a summary says of ``method``'s failures in ``trials`` (one level's trial rows): ``'3 of 3 trials
    failed: <the commonest reason>'`` (``'; also <k> other reasons'`` when they differ), '' when none failed."""
    from collections import Counter

    reasons = Counter(r for r in (t.get(f"{method}_failure", "") for t in trials) if r)
    if not reasons:
        return ""
    (top, _), others = reasons.most_common(1)[0], len(reasons) - 1
    return (f"{sum(reasons.values())} of {len(trials)} trials failed: {top}"
            + (f"; also {others} other reason{'s' if others > 1 else ''}" if others else ""))


def example_trial(trial: Trial) -> dict:
    """A tiny trial function (the mean of ``level``-scaled normal draws), for tests and as a template."""
    rng = np.random.default_rng(trial.seed)
    x = trial.level * rng.standard_normal(int(trial.payload or 16))
    return {"level": trial.level, "trial": trial.trial, "seed": trial.seed, "mean": float(x.mean()),
            "pid": os.getpid()}


def write_rows_csv(rows: list[dict], path) -> Path:
    """Write result rows as CSV, floats to 6 significant digits, atomically (a temporary file renamed into
    place, so nothing half-written is ever left).  The columns are every key of any row, in the order they
    first appear (a failed trial's row may have keys the others lack, or lack some); a row without a
    column leaves it empty."""
    import io

    from theograph.files.output import write_text_atomic

    fieldnames = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fieldnames)
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return write_text_atomic(path, buf.getvalue())
