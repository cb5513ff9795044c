"""Threads over independent chunks of rows, for the batched numpy work of an adjustment.

The factor evaluation works on chunks of observations that fit in the cache (see
:func:`theograph.model.instrument.project`); the chunks are independent, and numpy releases the GIL in
its loops over them, so a pool of threads can run them on several cores.  Each chunk is computed exactly
as on one thread and the results are combined in chunk order, so the result does not depend on the number
of threads.  One thread (no pool) is the default: ``with threads(2): ...`` uses two.
"""

from __future__ import annotations

import contextlib
from concurrent.futures import ThreadPoolExecutor

_WORKERS = 1
_POOL: ThreadPoolExecutor | None = None


@contextlib.contextmanager
def threads(n: int):
    """Context manager: chunked work inside it runs on ``n`` (>= 1) threads."""
    global _WORKERS, _POOL
    n = max(1, int(n))
    previous, pool = _WORKERS, _POOL
    _WORKERS = n
    _POOL = ThreadPoolExecutor(n) if n > 1 else None
    try:
        yield
    finally:
        if _POOL is not None:
            _POOL.shutdown()
        _WORKERS, _POOL = previous, pool


def map_chunks(function, items) -> list:
    """``[function(item) for item in items]``, on the threads of :func:`threads` (in the items' order)."""
    items = list(items)
    if _POOL is None or len(items) < 2:
        return [function(item) for item in items]
    return list(_POOL.map(function, items))
