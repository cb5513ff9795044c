"""One BLAS thread for small dense linear algebra.

The dense matrices of an adjustment's reduced system are small (tens to a few thousand parameters).  On
them OpenBLAS's threads cost more than they save: a threaded LAPACK call was ~100x slower than a
single-threaded one on a 120 x 120 Cholesky here, from thread contention.
"""

from __future__ import annotations

import contextlib

from threadpoolctl import ThreadpoolController

_BLAS = None  # the process's BLAS libraries (threadpoolctl's controllers), found once
_DEPTH = 0  # single_threaded contexts open: an inner one has nothing to do


@contextlib.contextmanager
def single_threaded():
    """Context manager: BLAS on one thread inside it (the process's setting is restored on exit).  Nested
    inside another, it costs nothing (threadpoolctl's own limit costs ~0.1 ms a call, several per
    iteration of a small adjustment)."""
    global _BLAS, _DEPTH
    if _DEPTH:
        yield
        return
    if _BLAS is None:
        # one scan of the loaded libraries for the process: it is slow
        _BLAS = [lib for lib in ThreadpoolController().lib_controllers if lib.user_api == "blas"]
    before = [lib.get_num_threads() for lib in _BLAS]
    for lib, n in zip(_BLAS, before):
        if n != 1:
            lib.set_num_threads(1)
    _DEPTH += 1
    try:
        yield
    finally:
        _DEPTH -= 1
        for lib, n in zip(_BLAS, before):
            if n != 1:
                lib.set_num_threads(n)
