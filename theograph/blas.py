"""One BLAS thread for small dense linear algebra.

The dense matrices of an adjustment's reduced system are small (tens to a few thousand parameters).  On
them OpenBLAS's threads cost more than they save: a threaded LAPACK call was ~100x slower than a
single-threaded one on a 120 x 120 Cholesky here, from thread contention.
"""

from __future__ import annotations

from threadpoolctl import ThreadpoolController

_CONTROLLER = None


def single_threaded():
    """Context manager: BLAS on one thread inside it (the process's setting is restored on exit)."""
    global _CONTROLLER
    if _CONTROLLER is None:
        # one controller for the process: creating it scans the loaded libraries, which is slow
        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1, user_api="blas")
