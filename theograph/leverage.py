"""The diagonal blocks of the hat matrix, ``J_i Q J_i^T`` per observation, by eliminating the points.

The redundancy numbers, w-tests and MDBs of :mod:`theograph.statistics` need, for every observation ``i``,
the block ``h_i = J_i Q J_i^T`` of the whitened Jacobian ``J`` and the cofactor matrix ``Q = (J^T J)^-1``.
Asking GTSAM for the joint marginal of every observation's variables costs a Bayes-tree query each (most of
the time at 1e4 observations and more).  In a photogrammetric network each observation touches at most one
point, and the points only through their own observations, so ``H = J^T J`` is arrow-shaped: 3x3 blocks
``H_pp`` on the points' diagonal, the instrument parameters ``r`` (stations, mounts, cameras, orientation
unknowns) dense.  With the Schur complement ``S = H_rr - sum_p H_rp H_pp^-1 H_pr``,

    h_i = J_p P_p J_p^T + G_i S^-1 G_i^T,    P_p = H_pp^-1,    G_i = J_r,i - J_p,i P_p H_pr(p),

which numpy evaluates for all observations at once.  :func:`hat_blocks_by_points` returns None where the
shape does not hold (an observation touching two points, GTSAM factors, parameters the solve held, too many
instrument parameters for a dense ``S``): the caller then asks GTSAM.
"""

from __future__ import annotations

import numpy as np

MAX_REST = 3000  # instrument parameters beyond this: S would be too large to invert densely
_CHUNK = 4_000_000  # elements of a dense (observations, rows, n_rest) block built at once


def _layout(problem):
    """(point index (n_vars,) or -1, rest column offset (n_vars,) or -1, number of points, n_rest), or None
    when a point variable is partly estimated."""
    st = problem.structure
    n = len(problem.variables)
    pidx = np.full(n, -1)
    roff = np.full(n, -1)
    n_p = n_r = 0
    for k, v in enumerate(problem.variables):
        d = int(st.dims[k])
        if d == 0:
            continue
        if v.kind == "point":
            if d != 3:
                return None
            pidx[k] = n_p
            n_p += 1
        else:
            roff[k] = n_r
            n_r += d
    return pidx, roff, n_p, n_r


def _family_parts(problem, lin, w, pidx, roff, n_r, rows):
    """For the observations ``rows`` of one evaluated family: the point of each (K,) (-1: none), its
    whitened, weighted point Jacobian (K, m, 3) and instrument Jacobian (K, m, n_r); None when an
    observation touches two points."""
    K = rows.size
    m = lin.residual.shape[1]
    point = np.full(K, -1)
    Jp = np.zeros((K, m, 3))
    Jr = np.zeros((K, m, n_r))
    sw = np.sqrt(w[rows])
    for idx, J in lin.slots:
        idx = np.asarray(idx)[rows]
        # points, all at once: each is fully estimated (3 columns, see _layout), so its Jacobian is the slot's
        on = np.flatnonzero(idx >= 0)
        p = np.full(K, -1)
        p[on] = pidx[idx[on]]
        at = np.flatnonzero(p >= 0)
        if at.size:
            if J.shape[2] != 3 or np.any(point[at] >= 0):
                return None
            point[at] = p[at]
            Jp[at] = J[rows[at]] * sw[at, None, None]
        # the instrument variables: few, each with its own estimated columns
        for k in np.unique(idx[on][p[on] < 0]):
            if roff[k] < 0:
                continue
            sel = np.flatnonzero(idx == k)
            v = problem.variables[int(k)]
            Jk = J[rows[sel]][:, :, v.mask] * sw[sel, None, None]
            Jr[sel, :, roff[k]:roff[k] + Jk.shape[2]] += Jk
    return point, Jp, Jr


def _chunks(M: int, m: int, n_r: int):
    step = max(1, _CHUNK // max(1, m * max(n_r, 1)))
    for a in range(0, M, step):
        yield np.arange(a, min(a + step, M))


def hat_blocks_by_points(result, evaluated) -> dict[int, np.ndarray] | None:
    """``{family index: (M, m, m) whitened hat blocks}`` for every family of ``evaluated`` (the problem of
    ``result`` evaluated with Jacobians at the solution), or None where the point elimination does not apply
    (see the module docstring)."""
    problem = result.problem
    if problem.has_gtsam_factors or (result.covariances is not None and result.covariances.held):
        return None
    layout = _layout(problem)
    if layout is None:
        return None
    pidx, roff, n_p, n_r = layout
    if n_r > MAX_REST or n_p == 0:
        return None
    Hpp = np.zeros((n_p, 3, 3))
    Hpr = np.zeros((n_p, 3, n_r))
    Hrr = np.zeros((n_r, n_r))
    for _, lin, w in evaluated:
        M, m = lin.residual.shape
        for rows in _chunks(M, m, n_r):
            parts = _family_parts(problem, lin, w, pidx, roff, n_r, rows)
            if parts is None:
                return None
            point, Jp, Jr = parts
            flat = Jr.reshape(rows.size * m, n_r)
            Hrr += flat.T @ flat
            has = point >= 0
            if np.any(has):
                np.add.at(Hpp, point[has], np.einsum("kmi,kmj->kij", Jp[has], Jp[has]))
                np.add.at(Hpr, point[has], np.einsum("kmi,kmr->kir", Jp[has], Jr[has]))
    try:
        np.linalg.cholesky(Hpp)
        B = np.linalg.solve(Hpp, Hpr)  # P_p H_pr(p): (n_p, 3, n_r)
        S = Hrr - np.einsum("pir,pis->rs", Hpr, B)
        L = np.linalg.cholesky(0.5 * (S + S.T)) if n_r else np.zeros((0, 0))
    except np.linalg.LinAlgError:
        return None  # singular: the caller's path reports it in words
    Linv = np.linalg.inv(L)
    P = np.linalg.inv(Hpp)
    out = {}
    for fi, (_, lin, w) in enumerate(evaluated):
        M, m = lin.residual.shape
        h = np.zeros((M, m, m))
        for rows in _chunks(M, m, n_r):
            point, Jp, Jr = _family_parts(problem, lin, w, pidx, roff, n_r, rows)
            has = point >= 0
            G = Jr
            if np.any(has):
                G[has] -= np.einsum("kmi,kir->kmr", Jp[has], B[point[has]])
                h[rows[has]] = np.einsum("kmi,kij,knj->kmn", Jp[has], P[point[has]], Jp[has])
            # G S^-1 G^T = (G L^-T)(G L^-T)^T with S = L L^T
            GL = (G.reshape(rows.size * m, n_r) @ Linv.T).reshape(rows.size, m, n_r)
            h[rows] += np.einsum("kmr,knr->kmn", GL, GL)
        out[fi] = h
    return out
