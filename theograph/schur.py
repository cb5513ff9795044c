"""The points eliminated in numpy: each point's 3x3 information block, Schur complement onto the instrument.

In a photogrammetric network every observation touches at most one point (images, sightings, distances
from a station, control priors), and each point only through its own observations.  The normal equations
``H x = b`` (whitened, column-scaled) are then arrow-shaped: 3x3 blocks ``H_pp`` on the points' diagonal,
the instrument parameters ``r`` (stations, mounts, cameras, readings, vectors; ``n_r`` columns) dense, and
``H_pr`` coupling each point to the few instrument columns its observations touch.  With
``H_pp = L_p L_p^T`` and ``T_p = L_p^-1 H_pr(p)`` (3, U),

    S = H_rr - sum_p T_p^T T_p,          S x_r = b_r - sum_p T_p^T L_p^-1 b_p,
    x_p = L_p^-T (L_p^-1 b_p - T_p x_r),

and the covariances follow from ``C_rr = S^-1``: ``C_pp = L_p^-T (I + T_p C_rr T_p^T) L_p^-1``,
``C_pr = -L_p^-T T_p C_rr`` and ``C_pq = L_p^-T T_p C_rr T_q^T L_q^-1`` for two points.  Everything is
evaluated for all points at once (numpy, per chunk), the instrument part densely (LAPACK), so the cost per
observation does not grow with the problem.

:func:`point_blocks` returns None where the shape does not hold (an observation touching two points, a
point partly estimated, GTSAM factors, more instrument columns than :data:`MAX_REST`); the
:class:`~theograph.graph.LinearSystem` then uses GTSAM's elimination, as it also does where a block is not
positive definite or ``S`` is conditioned worse than :data:`RCOND_MIN` (:class:`NotEliminable`).
"""

from __future__ import annotations

import functools

import numpy as np

from theograph.blas import single_threaded

MAX_REST = 3000  # instrument columns beyond this: S would be too large to factorise densely
RCOND_MIN = 1e-8  # below, a Cholesky factor of S keeps fewer digits than GTSAM's QR of the Jacobian factors
_ROWS = 65536  # observations assembled at once (bounds the (rows, W, W) temporaries)
MAX_GROUPS = 64  # sets of instrument columns per chunk of rows up to which H_rr is made by matrix products
_ELEMENTS = 4_000_000  # elements of a dense (3 * points, columns) block built at once


def _unique(a: np.ndarray) -> np.ndarray:
    """The sorted distinct values of the integers ``a`` (n,), by a sort (numpy's hashing unique is several
    times slower on a million integers)."""
    a = np.sort(a)
    return a[np.concatenate([[True], a[1:] != a[:-1]])] if a.size else a


def _positions(codes: np.ndarray, q: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Where each ``q[at]`` is among the sorted distinct ``codes`` (n,), all of which it must be: (M, d),
    defined where ``at``.  ``q`` (M, d): a row's codes rise by one along a variable's columns, so only the
    first code of every such run is searched; the others, consecutive integers all among the distinct
    sorted codes, are at the places after it (a binary search per code of millions of scattered codes was
    most of a large layout's time)."""
    follows = np.zeros(q.shape, bool)
    follows[:, 1:] = at[:, 1:] & at[:, :-1] & (q[:, 1:] == q[:, :-1] + 1)
    head = at & ~follows
    heads = q[head]
    order = np.argsort(heads)  # sorted queries search the codes in one sweep of the cache
    found = np.empty(heads.size, np.intp)
    found[order] = np.searchsorted(codes, heads[order])
    idx = np.zeros(q.shape, np.intp)
    idx[head] = found
    for j in range(1, q.shape[1]):
        idx[:, j] = np.where(follows[:, j], idx[:, j - 1] + 1, idx[:, j])
    return idx


def _column_groups(rcol: np.ndarray, n_r: int):
    """Per chunk of :data:`_ROWS` rows, where there are at most :data:`MAX_GROUPS` sets of instrument
    columns in every chunk (else None): the rows touching the same columns (one station's images) stacked,
    zero-padded, in pieces of ``L`` rows, ``(the position (K,) of every row among the pieces' rows, pieces,
    L, where each entry of a piece's Gram matrix of [J_r | r] (W + 1, W + 1) goes in the flat accumulator
    of H_rr ((n_r + 1)^2), g_r (n_r + 1) and one unused slot)``.  All sets then add to ``H_rr`` and ``g_r`` by
    one stacked matrix product and one scatter instead of a scatter per row.  Sets larger than the
    average are cut into several pieces, so that the padding at most doubles the rows."""
    M, W = rcol.shape
    if not W:
        return None
    R = n_r + 1
    out = []
    for a in range(0, M, _ROWS):
        rc = rcol[a:a + _ROWS]
        K = rc.shape[0]
        order = np.lexsort(rc.T[::-1])
        srt = rc[order]
        starts = np.flatnonzero(np.concatenate([[True], np.any(srt[1:] != srt[:-1], axis=1)]))
        if starts.size > MAX_GROUPS:
            return None
        sizes = np.diff(np.append(starts, K))
        L = -(-K // starts.size)  # the average set, rounded up
        n_pieces = -(-sizes // L)
        first_piece = np.cumsum(n_pieces) - n_pieces
        group = np.repeat(np.arange(starts.size), sizes)
        rank = np.arange(K) - starts[group]
        dest = np.empty(K, np.intp)
        dest[order] = (first_piece[group] + rank // L) * L + rank % L
        v = np.concatenate([srt[starts], np.full((starts.size, 1), -1)], axis=1)  # -1: the residual's column
        vi, vj = v[:, :, None], v[:, None, :]
        flat = np.where(vi < 0, R * R + R, np.where(vj < 0, R * R + vi, vi * R + vj))  # (sets, W + 1, W + 1)
        out.append((dest, int(n_pieces.sum()), L, np.repeat(flat, n_pieces, axis=0).ravel().astype(np.intp, copy=False)))
    return out


def _one_blas_thread(method):
    """Run ``method`` with BLAS on one thread: its products are many small or thin ones, on which
    OpenBLAS's threads cost far more than they save (a (3 n_p, n_r) Gram product took 30x the CPU time
    threaded, on a shared 2-core machine)."""

    @functools.wraps(method)
    def run(*args, **kwargs):
        with single_threaded():
            return method(*args, **kwargs)

    return run


class NotEliminable(Exception):
    """The points cannot be eliminated in numpy here (a block not positive definite, S ill conditioned):
    the caller eliminates with GTSAM instead, which also names what is indeterminate."""


class PointBlocks:
    """Where every whitened Jacobian entry goes in the point blocks (fixed for a structure and the shapes
    of an evaluation).

    ``point_est`` (n_p, 3) and ``rest_est`` (n_r,): positions in the estimate vector of the points' and
    the instrument's columns; ``cols`` (n_p, U): the instrument columns each point is coupled to, padded
    with the dummy column ``n_r``.  Per family: the point of every row (M,) (-1: none), the slots that hold
    points, and per instrument slot the Jacobian columns to take and the instrument column they fill."""

    def __init__(self, st, evaluated, pnum, rest_off, n_r):
        vs = st.problem.variables
        dims = st.dims
        self.n_p = int(np.count_nonzero(pnum >= 0))
        self.n_r = n_r
        self.pnum, self.rest_off = pnum, rest_off  # per variable: point number, first instrument column
        self._chunk_cols = None
        self.point_est = st.components(np.flatnonzero(pnum >= 0)).reshape(self.n_p, 3)
        self.rest_est = st.components(np.flatnonzero(rest_off >= 0))
        mask_id = {}
        var_mask = np.full(len(vs), -1)
        for k in np.flatnonzero(rest_off >= 0):
            var_mask[k] = mask_id.setdefault(vs[k].mask.tobytes(), len(mask_id))
        masks = {i: np.flatnonzero(np.frombuffer(b, bool)) for b, i in mask_id.items()}
        self.families = []
        for _, lin, _ in evaluated:
            M = lin.residual.shape[0]
            pt = np.full(M, -1)
            pslots, rslots = [], []
            for s, (idx, J) in enumerate(lin.slots):
                idx = np.asarray(idx, int)
                k = np.where(idx >= 0, idx, 0)
                active = (idx >= 0) & (dims[k] > 0)
                if J is None:
                    continue  # the family knows no column of this slot is estimated
                prow = active & (pnum[k] >= 0)
                if prow.any():
                    if J.shape[2] != 3 or np.any(pt[prow] >= 0):
                        raise NotEliminable("an observation touches two points")
                    pt[prow] = pnum[k[prow]]
                    pslots.append((s, None if prow.all() else np.flatnonzero(prow)))
                rrow = active & (rest_off[k] >= 0)
                if not rrow.any():
                    continue
                dmax = int(dims[k[rrow]].max())
                ids = np.flatnonzero(np.bincount(var_mask[k[rrow]], minlength=len(masks)))
                if ids.size == 1 and rrow.all() and masks[int(ids[0])].size == dmax:
                    rslots.append((s, masks[int(ids[0])], None, rest_off[k][:, None] + np.arange(dmax)))
                    continue
                gather = np.zeros((M, dmax), int)
                valid = np.zeros((M, dmax), bool)
                rcol = np.full((M, dmax), n_r)
                for i in ids:
                    cols = masks[int(i)]
                    sel = rrow & (var_mask[k] == i)
                    gather[sel, :cols.size] = cols
                    valid[sel, :cols.size] = True
                    rcol[sel, :cols.size] = rest_off[k[sel]][:, None] + np.arange(cols.size)
                rslots.append((s, gather, valid, rcol))
            rcol = np.hstack([r[-1] for r in rslots]) if rslots else np.zeros((M, 0), int)
            self.families.append([pt, pslots, rslots, rcol])
        # the instrument columns each point is coupled to, and where each row's columns go among them
        codes = [(f[0][:, None] * (n_r + 1) + f[3])[(f[0] >= 0)[:, None] & (f[3] < n_r)] for f in self.families]
        pairs = _unique(np.concatenate(codes)) if codes else np.zeros(0, int)
        p_of, c_of = pairs // (n_r + 1), pairs % (n_r + 1)
        first = np.searchsorted(p_of, np.arange(self.n_p))
        rank = np.arange(pairs.size) - first[p_of]
        self.U = int(rank.max()) + 1 if pairs.size else 0
        self.cols = np.full((self.n_p, self.U), n_r)
        self.cols[p_of, rank] = c_of
        for f in self.families:
            pt, rcol = f[0], f[3]
            at = (pt >= 0)[:, None] & (rcol < n_r)
            pos = np.full(rcol.shape, self.U)  # U: the padding position, dropped after the scatter
            if at.any():
                pos = np.where(at, rank[_positions(pairs, pt[:, None] * (n_r + 1) + rcol, at)], self.U)
            f.append(pos)
            f.append(_column_groups(rcol, n_r))
            f.append(self._point_scatter(pt, pos) if f[1] else None)
        self._chunk_columns()  # part of the layout: every elimination needs it

    def _point_scatter(self, pt, pos) -> list:
        """Per chunk of :data:`_ROWS` rows of a family: its rows with a point (None: all) and where every
        entry of their products ``J_p^T [J_p | J_r | r]`` (K, 3, 3 + W + 1) goes in the points' flat
        accumulator (n_p, 3, 3 + (U + 1) + 1) of ``H_pp``, ``H_pr`` (with the padding column) and ``g_p``."""
        U = self.U
        C = U + 5
        out = []
        for a in range(0, pt.size, _ROWS):
            p, ps = pt[a:a + _ROWS], pos[a:a + _ROWS]
            sel = None if np.all(p >= 0) else np.flatnonzero(p >= 0)
            if sel is not None:
                p, ps = p[sel], ps[sel]
            col = np.concatenate([np.broadcast_to(np.arange(3), (p.size, 3)), 3 + ps, np.full((p.size, 1), U + 4)],
                                 axis=1)
            # np.intp: bincount casts any other integer type first, at twice the cost of the scatter
            out.append((sel, ((p[:, None, None] * 3 + np.arange(3)[:, None]) * C + col[:, None, :]).astype(np.intp, copy=False).ravel()))
        return out

    # ----- one linearisation ---------------------------------------------------------------------
    def rows(self, fam, lin, w, rows: slice):
        """The whitened, weighted rows ``rows`` of one evaluated family (``fam`` its entry of
        :attr:`families`): residuals (K, m), instrument Jacobian (K, m, W) in the columns ``rcol[rows]``
        (None without instrument columns) and point Jacobian (K, m, 3) (None without points; zero on rows
        without a point)."""
        pt, pslots, rslots, rcol = fam[:4]
        a, b = rows.start, rows.stop
        m = lin.residual.shape[1]
        weighted = not np.all(w == 1.0)
        r = lin.residual[rows]
        sw = np.sqrt(w[rows])[:, None] if weighted else None
        if weighted:
            r = r * sw
        W = rcol.shape[1]
        Jr = None
        if W:
            Jr = np.empty((b - a, m, W))
            o = 0
            for s, gather, valid, rc in rslots:
                J = lin.slots[s][1][rows]
                d = rc.shape[1]
                if valid is None:
                    Jr[:, :, o:o + d] = J[:, :, gather]
                else:
                    Jr[:, :, o:o + d] = np.take_along_axis(J, gather[rows, None, :], axis=2) * valid[rows, None, :]
                o += d
            if weighted:
                Jr *= sw[:, :, None]
        if not pslots:
            return r, Jr, None
        Jp = np.zeros((b - a, m, 3))
        for s, prow in pslots:
            J = lin.slots[s][1]
            if prow is None:
                Jp = J[rows]
            else:
                sel = prow[(prow >= a) & (prow < b)]
                Jp[sel - a] = J[sel]
        if weighted:
            Jp = Jp * sw[:, :, None]
        return r, Jr, Jp

    @_one_blas_thread
    def assemble(self, evaluated):
        """The unscaled normal equations of ``evaluated`` in blocks: ``H_pp`` (n_p, 3, 3), ``g_p`` (n_p, 3),
        ``H_pr`` (n_p, 3, U), ``H_rr`` (n_r, n_r), ``g_r`` (n_r,), with ``g = J^T r`` of the whitened,
        weighted rows."""
        n_p, n_r, U = self.n_p, self.n_r, self.U
        R = n_r + 1
        C = U + 5  # per point row: H_pp (3), H_pr with the padding column (U + 1), g_p (1)
        Hp = np.zeros(n_p * 3 * C)
        # the points' products are scattered in batches at least as long as Hp: a scatter's output (all of
        # Hp) made per chunk of rows was most of the assembly of a large problem (bincount's output is dense)
        pending, n_pending = [], 0

        def scatter_pending():
            Hp[:] += np.bincount(np.concatenate([a for a, _ in pending]), np.concatenate([v for _, v in pending]),
                                 Hp.size)
            pending.clear()

        Hr = np.zeros(R * R + R + 1)  # H_rr, g_r and an unused slot
        Hrr, gr = Hr[:R * R], Hr[R * R:R * R + R]
        for fam, (_, lin, w) in zip(self.families, evaluated):
            rcol, groups, scatter = fam[3], fam[5], fam[6]
            M, m = lin.residual.shape
            W = rcol.shape[1]
            for c, a in enumerate(range(0, M, _ROWS)):
                b = min(a + _ROWS, M)
                rows = slice(a, b)
                r, Jr, Jp = self.rows(fam, lin, w, rows)
                if W:
                    if groups is not None:
                        dest, pieces, L, at = groups[c]
                        stack = np.zeros((pieces * L, m, W + 1))
                        stack[dest, :, :W] = Jr
                        stack[dest, :, W] = r
                        stack = stack.reshape(pieces, L * m, W + 1)
                        Hr += np.bincount(at, (np.swapaxes(stack, 1, 2) @ stack).ravel(), Hr.size)
                    else:
                        rc = rcol[rows]
                        Hrr += np.bincount((rc[:, :, None] * R + rc[:, None, :]).ravel(),
                                           np.einsum("kmv,kmw->kvw", Jr, Jr).ravel(), R * R)
                        gr += np.bincount(rc.ravel(), np.einsum("kmw,km->kw", Jr, r).ravel(), R)
                if Jp is None:
                    continue
                on, at = scatter[c]
                if on is not None:
                    Jp, r = Jp[on], r[on]
                    if W:
                        Jr = Jr[on]
                # one product per row for H_pp, H_pr and g_p (one small matmul costs about as much as one
                # of the three), scattered at once
                P = np.swapaxes(Jp, 1, 2) @ np.concatenate([Jp, Jr, r[:, :, None]] if W else [Jp, r[:, :, None]], axis=2)
                pending.append((at, P.ravel()))
                n_pending += at.size
                if n_pending >= Hp.size:
                    scatter_pending()
                    n_pending = 0
        if pending:
            scatter_pending()
        Hp = Hp.reshape(n_p, 3, C)
        return (Hp[:, :, :3].copy(), Hp[:, :, U + 4].copy(), Hp[:, :, 3:3 + U].copy(),
                Hrr.reshape(R, R)[:n_r, :n_r], gr[:n_r])

    def _chunk_columns(self) -> list:
        """Chunks of points for the Schur complement's product, made once: (points (slice), where each
        entry of their ``T`` goes in the chunk's dense (c, 3, u + 1) block (flat), the chunk's instrument
        columns (u,)).  Points
        coupled to few columns (a chunk of neighbours) make a small dense product."""
        if self._chunk_cols is None:
            self._chunk_cols = []
            step = max(1, _ELEMENTS // max(1, 3 * self.n_r))
            for a in range(0, self.n_p, step):
                sl = slice(a, min(a + step, self.n_p))
                u = _unique(self.cols[sl].ravel())
                uk = u[u < self.n_r]
                inv = np.searchsorted(uk, self.cols[sl])  # padding -> uk.size
                c = sl.stop - sl.start
                at = ((np.arange(c)[:, None, None] * 3 + np.arange(3)[:, None]) * (uk.size + 1) + inv[:, None, :]).ravel()
                self._chunk_cols.append((sl, at.astype(np.intp), uk))  # intp: other types are cast at every use
        return self._chunk_cols

    @_one_blas_thread
    def eliminate(self, Hpp, Hpr, Hrr, bp, br):
        """Eliminate the points from ``[H_pp H_pr; H_rp H_rr] x = b`` (scaled, damped as wanted):
        ``(L_p^-1 (n_p, 3, 3), T_p (n_p, 3, U), L_p^-1 b_p (n_p, 3), S (n_r, n_r), S's right-hand side
        (n_r,))``.  Raises :class:`NotEliminable` where a point's block is not positive definite."""
        Linv = inverse_cholesky_3x3(Hpp)
        T = Linv @ Hpr
        y = np.einsum("pab,pb->pa", Linv, bp)
        S = Hrr.copy()
        rhs = br.copy()
        n_r = self.n_r
        if self.U:
            for sl, at, uk in self._chunk_columns():
                D = np.zeros((sl.stop - sl.start) * 3 * (uk.size + 1))  # the last column: the padding's
                D[at] = T[sl].ravel()
                D = D.reshape(-1, uk.size + 1)[:, :-1]
                if uk.size == n_r:  # every column (uk is sorted): no gather and scatter of S
                    S -= D.T @ D
                    rhs -= D.T @ y[sl].ravel()
                else:
                    S[np.ix_(uk, uk)] -= D.T @ D
                    rhs[uk] -= D.T @ y[sl].ravel()
        return Linv, T, y, S, rhs

    @_one_blas_thread
    def hat_blocks(self, evaluated, Linv, T, C_rr) -> list[np.ndarray]:
        """Per family of ``evaluated``, the diagonal blocks (M, m, m) of the hat matrix ``J (J^T J)^-1 J^T``
        of its whitened, weighted rows, from :meth:`eliminate`'s ``L_p^-1`` and ``T_p`` of the undamped
        system and ``C_rr = S^-1`` (n_r, n_r).  With ``K_i = J_p,i L_p^-T`` and ``G_i = J_r,i - K_i T_p``
        (over the point's columns; a row without a point: ``G_i = J_r,i``),
        ``h_i = K_i K_i^T + G_i C_rr G_i^T``."""
        U = self.U
        C = np.zeros((self.n_r + 1, self.n_r + 1))  # the padding column's covariance is 0
        C[:-1, :-1] = C_rr
        out = []
        for fam, (_, lin, w) in zip(self.families, evaluated):
            pt, rcol, pos = fam[0], fam[3], fam[4]
            M, m = lin.residual.shape
            W = rcol.shape[1]
            h = np.zeros((M, m, m))
            step = max(1, _ELEMENTS // max(1, m * (U + 1) * (U + 1)))
            for a in range(0, M, step):
                rows = slice(a, min(a + step, M))
                _, Jr, Jp = self.rows(fam, lin, w, rows)
                p = pt[rows]
                on = np.flatnonzero(p >= 0) if Jp is not None else np.zeros(0, int)
                off = np.flatnonzero(p < 0) if Jp is not None else np.arange(rows.stop - a)
                if on.size:
                    q = p[on]
                    K = Jp[on] @ np.swapaxes(Linv[q], 1, 2)
                    hb = K @ np.swapaxes(K, 1, 2)
                    G = np.zeros((on.size, m, U + 1))
                    if W:
                        k = np.arange(on.size)
                        for j in range(W):
                            G[k, :, pos[rows][on, j]] += Jr[on, :, j]
                    G = G[:, :, :U] - K @ T[q]
                    cols = self.cols[q]
                    hb += np.einsum("kmu,kuv,knv->kmn", G, C[cols[:, :, None], cols[:, None, :]], G, optimize=True)
                    h[a + on] = hb
                if off.size and W:
                    G, cols = Jr[off], rcol[rows][off]
                    h[a + off] = np.einsum("kmu,kuv,knv->kmn", G, C[cols[:, :, None], cols[:, None, :]], G,
                                           optimize=True)
            out.append(h)
        return out

    def back_substitute(self, Linv, T, y, x_r):
        """The points' part of the solution (n_p, 3) from the instrument's ``x_r`` (n_r,)."""
        xg = np.append(x_r, 0.0)[self.cols]
        return np.einsum("pba,pb->pa", Linv, y - np.einsum("pau,pu->pa", T, xg))


def inverse_cholesky_3x3(H: np.ndarray) -> np.ndarray:
    """``L^-1`` (n, 3, 3) with ``H = L L^T`` (lower ``L``) for a stack of symmetric 3x3 blocks ``H`` (n, 3, 3),
    of which the lower triangle is read; written out, as numpy's batched LAPACK calls cost more in calls
    than in arithmetic on 3x3 blocks.  Raises :class:`NotEliminable` where a block is not positive
    definite (a pivot not positive, or NaN, as LAPACK's Cholesky tests it)."""
    a, b, c = H[:, 0, 0], H[:, 1, 0], H[:, 2, 0]
    d, e, f = H[:, 1, 1], H[:, 2, 1], H[:, 2, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        l11 = np.sqrt(a)
        l21, l31 = b / l11, c / l11
        p2 = d - l21 * l21
        l22 = np.sqrt(p2)
        l32 = (e - l31 * l21) / l22
        p3 = f - l31 * l31 - l32 * l32
    if not (np.all(a > 0.0) and np.all(p2 > 0.0) and np.all(p3 > 0.0)):
        raise NotEliminable("a point's information block is not positive definite")
    out = np.zeros(H.shape)
    m11, m22, m33 = 1.0 / l11, 1.0 / l22, 1.0 / np.sqrt(p3)
    m21 = -l21 * m11 * m22
    out[:, 0, 0], out[:, 1, 1], out[:, 2, 2] = m11, m22, m33
    out[:, 1, 0] = m21
    out[:, 2, 1] = -l32 * m22 * m33
    out[:, 2, 0] = -(l31 * m11 + l32 * m21) * m33
    return out


def cholesky(S: np.ndarray):
    """The upper Cholesky factor of ``S`` (n, n) for :func:`scipy.linalg.cho_solve`; raises
    :class:`NotEliminable` where ``S`` is not positive definite or conditioned worse than
    :data:`RCOND_MIN`."""
    import scipy.linalg  # here, not at the top: a network without point blocks never loads scipy

    with single_threaded():
        c, info = scipy.linalg.lapack.dpotrf(S, lower=0, clean=1)
        if info != 0:
            raise NotEliminable("the reduced system is not positive definite")
        rcond, info = scipy.linalg.lapack.dpocon(c, float(np.max(np.sum(np.abs(S), axis=0), initial=0.0)))
        if info != 0 or rcond < RCOND_MIN:
            raise NotEliminable(f"the reduced system is ill conditioned (rcond {rcond:.3g})")
    return c


def point_blocks(st, evaluated) -> PointBlocks | None:
    """The point-block layout of ``st`` (a problem's structure) for ``evaluated``, or None where the points
    cannot be eliminated in numpy (see the module docstring)."""
    problem = st.problem
    if problem.has_gtsam_factors:
        return None
    dims = st.dims
    pts = st.is_point & (dims > 0)
    if not pts.any() or np.any(dims[pts] != 3):
        return None
    rest = ~st.is_point & (dims > 0)
    n_r = int(dims[rest].sum())
    if n_r > MAX_REST:
        return None
    pnum = np.full(dims.size, -1)
    pnum[pts] = np.arange(int(pts.sum()))
    rest_off = np.full(dims.size, -1)
    rest_off[rest] = np.cumsum(dims[rest]) - dims[rest]
    try:
        return PointBlocks(st, evaluated, pnum, rest_off, n_r)
    except NotEliminable:
        return None


class BlockCovariance:
    """Covariances (scaled columns) of a system whose points were eliminated in numpy: ``C_rr`` (n_r, n_r)
    dense and, per point, ``L_p^-1`` and ``T_p`` (see the module docstring)."""

    def __init__(self, blocks: PointBlocks, Linv, T, C_rr, dims):
        self.blocks = blocks
        self.Linv, self.T = Linv, T
        self.C = np.zeros((blocks.n_r + 1, blocks.n_r + 1))  # the dummy column's covariance is 0
        self.C[:-1, :-1] = C_rr
        self.pnum = blocks.pnum
        self.dims = dims

    def _rest_cols(self, key: int) -> np.ndarray:
        return self.blocks.rest_off[key] + np.arange(self.dims[key])

    @_one_blas_thread
    def points(self, p: np.ndarray) -> np.ndarray:
        """Marginal covariances (len(p), 3, 3) of the points numbered ``p``."""
        out = np.empty((p.size, 3, 3))
        U = self.blocks.U
        step = max(1, _ELEMENTS // max(1, U * U))
        for a in range(0, p.size, step):
            q = p[a:a + step]
            cols = self.blocks.cols[q]
            Cg = self.C[cols[:, :, None], cols[:, None, :]]
            T = self.T[q]
            inner = np.einsum("pau,puv,pbv->pab", T, Cg, T, optimize=True) + np.eye(3)
            out[a:a + step] = np.einsum("pca,pcd,pdb->pab", self.Linv[q], inner, self.Linv[q], optimize=True)
        return out

    def marginal(self, key: int) -> np.ndarray:
        p = self.pnum[key]
        if p >= 0:
            return self.points(np.array([p]))[0]
        c = self._rest_cols(key)
        return self.C[np.ix_(c, c)]

    @_one_blas_thread
    def joint(self, keys) -> np.ndarray:
        """The joint covariance over the estimated components of ``keys``, in that order."""
        n_r = self.blocks.n_r
        rows, own = [], []
        for k in keys:
            p = self.pnum[int(k)]
            if p >= 0:
                A = np.zeros((3, n_r + 1))
                # x_p = L^-T (y - T x_r): its dependence on x_r is -L^-T T
                np.add.at(A.T, self.blocks.cols[p], -(self.Linv[p].T @ self.T[p]).T)
                rows.append(A)
                own.append((p, 3))
            else:
                c = self._rest_cols(int(k))
                A = np.zeros((c.size, n_r + 1))
                A[np.arange(c.size), c] = 1.0
                rows.append(A)
                own.append((-1, c.size))
        A = np.vstack(rows) if rows else np.zeros((0, n_r + 1))
        out = A @ self.C @ A.T
        o = 0
        for p, d in own:
            if p >= 0:
                out[o:o + 3, o:o + 3] += self.Linv[p].T @ self.Linv[p]
            o += d
        return out
