"""The dense Cholesky factor of a small positive definite matrix and its inverse, in numpy.

For the reduced systems of the graphs GTSAM solves (a geodetic network's orientations and stations, after
the points: tens to hundreds of parameters), where importing ``scipy.linalg`` would cost a fresh process more
than the whole adjustment (scipy 1.17 builds its array-API namespace on import, and with it numpy.testing,
f2py and numpy.ma).  ``np.linalg.cholesky`` is LAPACK's ``potrf``; the triangular inverse is made by halves
with matrix products (twice the flops of LAPACK's ``trtri``, in BLAS 3), and ``||H^-1||_1`` estimated by Hager's
method as LAPACK's ``pocon`` does (Higham, "FORTRAN codes for estimating the one-norm of a real or complex
matrix", 1988).  The point-block path (:mod:`theograph.schur`) keeps scipy's LAPACK, and where it has loaded
scipy the inverse is LAPACK's ``potrf`` and ``trtri`` (a third of the time at 120 parameters).
"""

from __future__ import annotations

import sys

import numpy as np

_DIRECT = 64  # below this size the triangular inverse is numpy's inverse of the whole block


def cholesky_inverse(H: np.ndarray) -> np.ndarray | None:
    """``L^-1`` (n, n), lower triangular, of the Cholesky factor ``H = L L^T`` of the symmetric ``H`` (n, n);
    None where ``H`` is not positive definite.  ``H^-1 = L^-T L^-1``."""
    linalg = sys.modules.get("scipy.linalg")  # only where it is loaded already: importing it costs more
    if linalg is not None:
        L, info = linalg.lapack.dpotrf(H, lower=1, clean=1)
        if info != 0:
            return None
        L_inv, info = linalg.lapack.dtrtri(L, lower=1)
        return L_inv if info == 0 else None
    try:
        L = np.linalg.cholesky(H)
    except np.linalg.LinAlgError:
        return None
    return _lower_inverse(L)


def _lower_inverse(L: np.ndarray) -> np.ndarray:
    n = L.shape[0]
    if n <= _DIRECT:
        return np.tril(np.linalg.inv(L))
    k = n // 2
    out = np.zeros_like(L)
    A_inv = out[:k, :k] = _lower_inverse(L[:k, :k])
    B_inv = out[k:, k:] = _lower_inverse(L[k:, k:])
    out[k:, :k] = -(B_inv @ (L[k:, :k] @ A_inv))
    return out


def rcond(H: np.ndarray, L_inv: np.ndarray) -> float:
    """An estimate of the reciprocal condition number ``1 / (||H||_1 ||H^-1||_1)`` of the symmetric positive
    definite ``H`` (n, n) from ``L_inv`` (:func:`cholesky_inverse`); the estimate of ``||H^-1||_1`` is a lower
    bound, usually within a factor of 3, so the result is at least the true reciprocal condition number."""
    n = H.shape[0]
    if n == 0:
        return 1.0
    norm = float(np.max(np.sum(np.abs(H), axis=0)))

    def h_inv(v):
        return L_inv.T @ (L_inv @ v)

    x = np.full(n, 1.0 / n)
    estimate = 0.0
    for _ in range(5):  # Hager's iteration: a local maximum of ||H^-1 x||_1 over ||x||_1 = 1
        y = h_inv(x)
        estimate = float(np.sum(np.abs(y)))
        z = h_inv(np.where(y >= 0.0, 1.0, -1.0))  # H^-1 is symmetric: the gradient is H^-1 sign(y)
        j = int(np.argmax(np.abs(z)))
        if abs(z[j]) <= z @ x:
            break
        x = np.zeros(n)
        x[j] = 1.0
    # Higham's extra vector (alternating signs, growing) guards against the iteration's worst cases
    alt = (-1.0) ** np.arange(n) * (1.0 + np.arange(n) / max(n - 1, 1))
    estimate = max(estimate, 2.0 * float(np.sum(np.abs(h_inv(alt)))) / (3.0 * n))
    return 1.0 / (norm * estimate) if estimate > 0.0 and norm > 0.0 else 0.0
