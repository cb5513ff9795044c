"""The points eliminated in numpy beside a few dense rows over every variable (a free network's inner constraints).

A factor family that couples every variable in a handful of rows (:class:`theograph.datum.InnerConstraints`:
``k <= 7`` rows ``V^T`` over every datum point and image; beside it the few rows of the scale bars, each
between two points) breaks the arrow shape :mod:`theograph.schur`
eliminates, but only by a rank-``k`` term: ``H = A + V V^T`` with ``A`` the arrow-shaped normal equations of
the other families (singular by the datum defect, but with positive definite 3x3 point blocks).  With
auxiliary unknowns ``z = V^T x`` the system is the bordered one

    [ A    V ] [x]   [b]
    [ V^T -I ] [z] = [0],

still arrow-shaped: the points couple to the instrument columns and to the ``k`` columns ``z``, so they are
eliminated block by block exactly as before (``T_p -> [T_p, Y_p]``, ``Y_p = L_p^-1 V_p``).  The reduced
system over ``(x_r, z)`` is ``[S_A E; E^T -K]`` with ``E = V_r - sum_p T_p^T Y_p`` and ``K = I + sum_p Y_p^T
Y_p``; eliminating ``z`` leaves ``S = S_A + E K^-1 E^T`` (positive definite: the Schur complement of the
positive definite ``H``), solved by one dense Cholesky.  The ``(x, x)`` block of the bordered matrix's inverse
is ``H^-1``, so :class:`~theograph.schur.BlockCovariance` over the ``n_r + k`` reduced columns gives the
covariances of every point and instrument parameter without a dense inverse of ``H``, and
:func:`hat_blocks` the whitened hat blocks ``J_i H^-1 J_i^T`` of every observation from them.  The results are
those of the dense path (same matrix, another elimination order).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from theograph.blas import single_threaded
from theograph.schur import BlockCovariance, NotEliminable, cholesky

MAX_ROWS = 64  # rows of the border families (see border_families) up to which they are a border
MAX_ELEMENTS = 30_000_000  # of the points' (n_p, 3, n_r + k) cross covariances in hat_blocks
_ELEMENTS = 4_000_000  # of a dense (points, 3, n_r + k) block made at once
_ROWS = 65536  # observations at once in hat_blocks


@contextlib.contextmanager
def dense_path():
    """Within: no family is a border, so a free network takes the dense path (for comparisons)."""
    global MAX_ROWS
    kept, MAX_ROWS = MAX_ROWS, 0
    try:
        yield
    finally:
        MAX_ROWS = kept


@dataclass
class Border:
    """The dense rows of the border families (:func:`border_families`): ``V`` (n_est, k) whitened, weighted
    Jacobian columns (unscaled, the problem's units) and ``r`` (k,) their whitened residuals."""

    V: np.ndarray
    r: np.ndarray


def _touches_two_points(st, lin) -> bool:
    """Whether an observation of the evaluated family ``lin`` touches two estimated points."""
    count = np.zeros(lin.residual.shape[0], int)
    for idx, J in lin.slots:
        if J is None:
            continue
        idx = np.asarray(idx, int)
        k = np.where(idx >= 0, idx, 0)
        count += (idx >= 0) & (st.dims[k] > 0) & st.is_point[k]
    return bool(np.any(count > 1))


def border_families(problem, evaluated) -> list:
    """The families of ``evaluated`` that are a border: those that couple every variable, and beside them
    the small ones with observations between two points (scale bars); empty where there is no coupling family
    or the border would have more than :data:`MAX_ROWS` rows."""
    if not any(getattr(f, "couples_all", False) for f, _, _ in evaluated):
        return []
    st = problem.structure
    out = [f for f, lin, _ in evaluated if getattr(f, "couples_all", False)
           or (lin.residual.size <= MAX_ROWS and _touches_two_points(st, lin))]
    rows = sum(lin.residual.size for f, lin, _ in evaluated if f in out)
    return out if rows <= MAX_ROWS else []


def without_border(problem, evaluated) -> list:
    """``evaluated`` without the border families (:func:`border_families`): what the point blocks are made of."""
    families = border_families(problem, evaluated)
    return [e for e in evaluated if e[0] not in families] if families else evaluated


def split(problem, evaluated):
    """``(evaluated without the border families, Border)`` (:func:`border_families`), or ``(evaluated,
    None)`` where there is no border."""
    families = border_families(problem, evaluated)
    if not families:
        return evaluated, None
    from theograph.datum import dense_jacobian

    border = [e for e in evaluated if e[0] in families]
    V = dense_jacobian(problem, border).T
    r = np.concatenate([(lin.residual * np.sqrt(w)[:, None]).ravel() for _, lin, w in border])
    return [e for e in evaluated if e[0] not in families], Border(V, r)


@dataclass
class Bordered:
    """What eliminating the border adds to a point elimination (scaled columns): ``Y`` (n_p, 3, k) =
    ``L_p^-1 V_p``, ``E`` (n_r, k), the Cholesky factor of ``K`` (k, k) and ``Y^T y`` (k,)."""

    Y: np.ndarray
    E: np.ndarray
    K: tuple
    rz: np.ndarray

    def z(self, x_r: np.ndarray) -> np.ndarray:
        """The auxiliary unknowns (k,) of the instrument's solution ``x_r`` (n_r,)."""
        import scipy.linalg

        return scipy.linalg.cho_solve(self.K, self.E.T @ x_r + self.rz)

    def y(self, y: np.ndarray, x_r: np.ndarray) -> np.ndarray:
        """The points' right-hand sides (n_p, 3) with the border's unknowns moved over, for
        :meth:`theograph.schur.PointBlocks.back_substitute`."""
        return y - self.Y @ self.z(x_r)


def eliminate(pb, elimination, Vp: np.ndarray, Vr: np.ndarray):
    """The point elimination ``(L^-1, T, y, S_A, rhs_A)`` of :meth:`theograph.schur.PointBlocks.eliminate`
    with the border ``Vp`` (n_p, 3, k), ``Vr`` (n_r, k) (scaled columns) eliminated too: ``(L^-1, T, y, S,
    rhs, Bordered)`` with ``S = S_A + E K^-1 E^T`` (n_r, n_r)."""
    import scipy.linalg  # here, not at the top: a graph without points never needs it

    Linv, T, y, S, rhs = elimination
    k = Vr.shape[1]
    with single_threaded():
        Y = Linv @ Vp
        E = np.zeros((pb.n_r + 1) * k)
        if pb.U:
            # a bincount sums each column's entries in the order np.add.at does, several times faster
            at = (pb.cols.ravel()[:, None] * k + np.arange(k)).ravel()
            E = np.bincount(at, np.einsum("pau,pak->puk", T, Y).ravel(), E.size)
        E = Vr - E.reshape(-1, k)[:-1]
        K = np.eye(k) + np.einsum("pak,pal->kl", Y, Y)
        try:
            Kc = scipy.linalg.cho_factor(K)
        except np.linalg.LinAlgError:
            raise NotEliminable("the border's block is not positive definite") from None
        rz = np.einsum("pak,pa->k", Y, y)
        KE = scipy.linalg.cho_solve(Kc, E.T)
        S = S + E @ KE
        rhs = rhs - E @ scipy.linalg.cho_solve(Kc, rz)
    return Linv, T, y, 0.5 * (S + S.T), rhs, Bordered(Y, E, Kc, rz)


class _Augmented:
    """A :class:`~theograph.schur.PointBlocks` seen with the ``k`` border columns after the instrument's:
    what :class:`~theograph.schur.BlockCovariance` reads of it."""

    def __init__(self, pb, k: int):
        self.n_r = pb.n_r + k
        self.U = pb.U + k
        self.pnum, self.rest_off = pb.pnum, pb.rest_off
        cols = np.where(pb.cols < pb.n_r, pb.cols, self.n_r)  # the padding moves to the new dummy column
        self.cols = np.hstack([cols, np.broadcast_to(pb.n_r + np.arange(k), (pb.n_p, k))])


class BorderedCovariance(BlockCovariance):
    """:class:`~theograph.schur.BlockCovariance` over the instrument's and the border's columns.  Every point
    is coupled to every border column, so each point's row of ``T'`` is scattered into a dense row of the
    ``n_r + k`` reduced columns and multiplied with ``C`` at once (a matrix product per chunk of points rather
    than a gather of each point's (U, U) block of ``C``)."""

    def point_rows(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For the points numbered ``q`` (c,): their covariances with every reduced column (c, 3, n_r + k + 1;
        the last, the dummy column, zero) and their marginal covariances (c, 3, 3), scaled columns."""
        n_a = self.C.shape[0]
        D = np.zeros((q.size, 3, n_a))
        # a point's columns are distinct but for the padding, whose entries of T' are zero
        D[np.arange(q.size)[:, None, None], np.arange(3)[:, None], self.blocks.cols[q][:, None, :]] = self.T[q]
        DC = (D.reshape(-1, n_a) @ self.C).reshape(q.size, 3, n_a)
        Li = self.Linv[q]
        # x_p = L^-T (y - T' x_r): C_pr = -L^-T T' C and C_pp = L^-T (I + T' C T'^T) L^-1
        X = -np.einsum("pba,pbr->par", Li, DC)
        inner = np.einsum("par,pbr->pab", DC, D) + np.eye(3)
        return X, np.einsum("pca,pcd,pdb->pab", Li, inner, Li)

    def _chunks(self, p: np.ndarray):
        step = max(1, _ELEMENTS // (3 * self.C.shape[0]))
        for a in range(0, p.size, step):
            yield a, p[a:a + step]

    def points(self, p: np.ndarray) -> np.ndarray:
        out = np.empty((p.size, 3, 3))
        with single_threaded():
            for a, q in self._chunks(p):
                out[a:a + q.size] = self.point_rows(q)[1]
        return out


def covariance(pb, elimination, dims) -> BorderedCovariance:
    """The covariances (scaled columns) of ``H = A + V V^T`` from the undamped :func:`eliminate`:
    :class:`~theograph.schur.BlockCovariance` over the instrument and the border's columns."""
    import scipy.linalg

    Linv, T, _, S, _, bd = elimination
    n_r, k = pb.n_r, bd.E.shape[1]
    with single_threaded():
        C_rr = scipy.linalg.cho_solve((cholesky(S), False), np.eye(n_r)) if n_r else np.zeros((0, 0))
        KE = scipy.linalg.cho_solve(bd.K, bd.E.T)  # (k, n_r)
        C_rz = C_rr @ KE.T
        C_zz = KE @ C_rz - scipy.linalg.cho_solve(bd.K, np.eye(k))
    C = np.block([[C_rr, C_rz], [C_rz.T, C_zz]])
    return BorderedCovariance(_Augmented(pb, k), Linv, np.concatenate([T, bd.Y], axis=2), C, dims)


def _column_maps(st, bc: BlockCovariance, scale: np.ndarray):
    """Per variable (n_vars, P_max): the reduced column of each component (the padding column where it is
    not an instrument column) and its column scale."""
    vs = st.problem.variables
    pad = bc.blocks.n_r
    pmax = max((v.size for v in vs), default=0)
    colmap = np.full((len(vs), pmax), pad)
    smap = np.zeros((len(vs), pmax))
    for k in np.flatnonzero(bc.blocks.rest_off >= 0):
        e = np.flatnonzero(vs[k].mask)
        colmap[k, e] = bc.blocks.rest_off[k] + np.arange(e.size)
        smap[k, e] = scale[st.est_offset[k] + np.arange(e.size)]
    return colmap, smap


def _rows(lin, w, rows, dims, pnum, colmap, smap, pscale, pad):
    """For the observations ``rows`` of one family: point (K,) (-1: none), scaled whitened point Jacobian
    (K, m, 3), reduced instrument columns (K, W; ``pad``: none) and their scaled whitened Jacobian (K, m, W); None where an
    observation touches two points."""
    K = rows.size
    m = lin.residual.shape[1]
    point = np.full(K, -1)
    Jp = np.zeros((K, m, 3))
    cols, Js = [], []
    for idx, J in lin.slots:
        if J is None:
            continue
        idx = np.asarray(idx, int)[rows]
        k = np.where(idx >= 0, idx, 0)
        active = (idx >= 0) & (dims[k] > 0)
        P = J.shape[2]
        isp = active & (pnum[k] >= 0)
        if isp.any():
            if P != 3 or np.any(point[isp] >= 0):
                return None
            point[isp] = pnum[k[isp]]
            Jp[isp] = J[rows[isp]] * pscale[point[isp]][:, None, :]
        rest = active & ~isp
        if rest.any():
            c = np.where(rest[:, None], colmap[k, :P], pad)
            cols.append(c)
            Js.append(J[rows] * (smap[k, :P] * rest[:, None])[:, None, :])
    sw = np.sqrt(w[rows])[:, None, None]
    R = np.hstack(cols) if cols else np.zeros((K, 0), int)
    Jr = np.concatenate(Js, axis=2) * sw if Js else np.zeros((K, m, 0))
    return point, Jp * sw, R, Jr


def hat_blocks(result, evaluated) -> dict[int, np.ndarray] | None:
    """``{family index: (M, m, m) whitened hat blocks J_i H^-1 J_i^T}`` of the families of ``evaluated`` (at
    the solution of ``result``) that do not couple every variable, where a border family is present and the
    points can be eliminated; else None (the caller's general path)."""
    problem = result.problem
    if not any(getattr(f, "couples_all", False) for f in problem.families) or (
            result.covariances is not None and result.covariances.held):
        return None
    cov = result.covariances
    if cov is not None and isinstance(cov.blocks, BorderedCovariance) and not any(
            f.robust is not None or f.reweighted for f in problem.families):
        # the solve's covariances are of the same linearisation, at the solution (with weights that do not
        # depend on the residuals)
        bc, scale, st = cov.blocks, cov.scale, problem.structure
    else:
        system = problem.linear_system(evaluated)
        if system.blocks is None or system.border is None:
            return None
        try:
            bc = system.block_covariance()
        except NotEliminable:
            return None
        scale, st = system.scale, system.structure
    aug = bc.blocks
    n_p = int(np.count_nonzero(aug.pnum >= 0))
    n_a = aug.n_r + 1  # reduced columns with the dummy
    if n_p * 3 * n_a > MAX_ELEMENTS:
        return None
    colmap, smap = _column_maps(st, bc, scale)
    point_est = st.components(np.flatnonzero(aug.pnum >= 0)).reshape(n_p, 3)
    pscale = scale[point_est]
    with single_threaded():
        # each point's covariance with every reduced column, and its own
        X = np.empty((n_p, 3, n_a))
        Cpp = np.empty((n_p, 3, 3))
        for a, q in bc._chunks(np.arange(n_p)):
            X[a:a + q.size], Cpp[a:a + q.size] = bc.point_rows(q)
        X = X.reshape(n_p * 3, n_a)
        out = {}
        border = border_families(problem, evaluated)
        for fi, (fam, lin, w) in enumerate(evaluated):
            if getattr(fam, "couples_all", False):
                continue
            if fam in border:
                out[fi] = _joint_hat_blocks(bc, st, scale, lin, w)
                continue
            M, m = lin.residual.shape
            h = np.zeros((M, m, m))
            for a in range(0, M, _ROWS):
                rows = np.arange(a, min(a + _ROWS, M))
                parts = _rows(lin, w, rows, st.dims, aug.pnum, colmap, smap, pscale, aug.n_r)
                if parts is None:
                    return None
                point, Jp, R, Jr = parts
                Crr = bc.C[R[:, :, None], R[:, None, :]]
                hk = Jr @ Crr @ np.swapaxes(Jr, 1, 2)
                on = np.flatnonzero(point >= 0)
                if on.size:
                    p = point[on]
                    Jpo = Jp[on]
                    hk[on] += Jpo @ Cpp[p] @ np.swapaxes(Jpo, 1, 2)
                    Xg = X[(3 * p[:, None] + np.arange(3))[:, :, None], R[on][:, None, :]]  # (K, 3, W)
                    cross = Jpo @ Xg @ np.swapaxes(Jr[on], 1, 2)
                    hk[on] += cross + np.swapaxes(cross, 1, 2)
                h[rows] = hk
            out[fi] = h
    return out


def _joint_hat_blocks(bc: BorderedCovariance, st, scale: np.ndarray, lin, w) -> np.ndarray:
    """The hat blocks (M, m, m) of a small family, observation by observation from the joint covariance of
    the variables each touches (``bc`` in the columns scaled by ``scale`` (n_est,))."""
    M, m = lin.residual.shape
    sw = np.sqrt(w)
    vs = st.problem.variables
    h = np.zeros((M, m, m))
    for i in range(M):
        keys, parts = [], []
        for idx, J in lin.slots:
            k = int(np.asarray(idx)[i])
            if J is None or k < 0 or st.dims[k] == 0:
                continue
            if k not in keys:
                keys.append(k)
            parts.append((k, J[i][:, vs[k].mask] * sw[i]))
        if not keys:
            continue
        d = st.dims[keys]
        at = dict(zip(keys, np.cumsum(d) - d))
        Jg = np.zeros((m, int(d.sum())))
        for k, Jk in parts:
            o = st.est_offset[k]
            Jg[:, at[k]:at[k] + Jk.shape[1]] += Jk * scale[o:o + Jk.shape[1]]
        h[i] = Jg @ bc.joint(keys) @ Jg.T
    return h
