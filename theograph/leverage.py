"""The diagonal blocks of the hat matrix, ``J_i Q J_i^T`` per observation, by eliminating the points.

The redundancy numbers, w-tests and MDBs of :mod:`theograph.statistics` need, for every observation ``i``,
the block ``h_i = J_i Q J_i^T`` of the whitened Jacobian ``J`` and the cofactor matrix ``Q = (J^T J)^-1``.
Asking GTSAM for the joint marginal of every observation's variables costs a Bayes-tree query each (most of
the time at 1e4 observations and more).  Where the points can be eliminated in numpy (each observation
touches at most one point: :mod:`theograph.schur`, whose point elimination the solve uses too), ``h_i``
follows from each point's 3x3 block and the dense cofactor of the instrument
(:meth:`theograph.schur.PointBlocks.hat_blocks`).  :func:`hat_blocks_by_points` returns None where that
shape does not hold (an observation touching two points, GTSAM factors, parameters the solve held, too
many instrument parameters for a dense Schur complement): the caller then asks GTSAM.
"""

from __future__ import annotations

import numpy as np

from theograph.schur import NotEliminable


def hat_blocks_by_points(result, evaluated) -> dict[int, np.ndarray] | None:
    """``{family index: (M, m, m) whitened hat blocks}`` for every family of ``evaluated`` (the problem of
    ``result`` evaluated with Jacobians at the solution), or None where the point elimination does not apply
    (see the module docstring)."""
    problem = result.problem
    if problem.has_gtsam_factors or (result.covariances is not None and result.covariances.held):
        return None
    blocks = problem.structure.point_blocks(evaluated)
    if blocks is None:
        return None
    Hpp, gp, Hpr, Hrr, gr = blocks.assemble(evaluated)
    try:
        Linv, T, _, S, _ = blocks.eliminate(Hpp, Hpr, Hrr, gp, gr)
        L = np.linalg.cholesky(0.5 * (S + S.T)) if blocks.n_r else np.zeros((0, 0))
    except (NotEliminable, np.linalg.LinAlgError):
        return None  # singular: the caller's path reports it in words
    L_inv = np.linalg.inv(L)
    return dict(enumerate(blocks.hat_blocks(evaluated, Linv, T, L_inv.T @ L_inv)))
