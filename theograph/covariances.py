"""Covariances of a solve: the numpy elimination of the points at the solution (:mod:`theograph.schur`),
or GTSAM's Bayes tree of the linear system, or a dense inverse (a small system without point blocks, or one
GTSAM refuses), answering marginal and joint covariance queries in the problem's own units, with parameters
the solve held reported as undetermined."""

from __future__ import annotations

import gtsam
import numpy as np

from theograph.dense import cholesky_inverse
from theograph.errors import IndeterminateError, InputError


class Covariances:
    """GTSAM's Bayes tree of the (column-scaled) linear system at a solution, answering marginal and joint
    covariance queries in the problem's own units.

    It keeps only what its answers need (the tree, the column scale, the variables' offsets and sizes in
    the estimate vector), not the problem.  ``marginalCovariance(key)`` and
    ``jointMarginalCovariance(keys).at(a, b)`` mirror GTSAM's Bayes-tree methods, so code written against a
    ``gtsam.GaussianBayesTree`` works unchanged.  ``correction`` (n_est, n_est), when given, is subtracted
    from every answer (a datum's covariance correction, e.g. inner constraints)."""

    DENSE_LIMIT = 3000  # unknowns up to which a refused elimination falls back to a dense inverse
    SMALL = 1000  # unknowns up to which a graph without point blocks gets a dense inverse at once

    def __init__(self, tree, scale: np.ndarray, est_offset: np.ndarray, dims: np.ndarray,
                 held: dict[int, tuple[np.ndarray, np.ndarray]] | None = None, correction: np.ndarray | None = None,
                 problem=None, dense: np.ndarray | None = None, blocks=None):
        self.tree = tree
        self.blocks = blocks  # a theograph.schur.BlockCovariance (scaled columns), where the points were
        # eliminated in numpy
        self.dense = dense  # (n_est, n_est) covariance in scaled columns, where GTSAM's tree is not used
        self.scale = np.array(scale, float)
        self.est_offset = np.array(est_offset, int)
        self.dims = np.array(dims, int)
        # key -> (mask while parameters were held, mask after release)
        self.held = dict(held or {})
        self.correction = correction
        self._problem = problem  # names variables in error messages

    @classmethod
    def from_system(cls, problem, system) -> Covariances:
        """Eliminate the undamped linear system ``system`` of ``problem``: the points in numpy where they are
        3x3 blocks, else densely up to :attr:`SMALL` unknowns, else GTSAM's multifrontal elimination (the
        structure's ordering)."""
        from theograph.graph import gtsam_errors
        from theograph.schur import NotEliminable

        st = problem.structure
        if system.blocks is not None:
            # (with a free network's inner constraints as a border beside the points: theograph.bordered)
            try:
                blocks = system.block_covariance()
            except NotEliminable:
                pass  # GTSAM's elimination decides
            else:
                return cls(None, system.scale, st.est_offset, st.dims, problem=problem, blocks=blocks)
        if st.n_estimated <= cls.DENSE_LIMIT and any(getattr(f, "couples_all", False) for f in problem.families):
            # a factor over (nearly) every variable, such as a free network's inner constraints, makes the
            # Bayes tree one dense clique, whose per-variable marginals GTSAM recomputes at every query
            return cls(None, system.scale, st.est_offset, st.dims, problem=problem,
                       dense=_dense_covariance(problem, system))
        if system.blocks is None and st.n_estimated <= cls.SMALL:
            # GTSAM answers each marginal from the Bayes tree anew; one dense inverse answers them all, in a
            # seventh of the time at 146 unknowns (98 variables: bench.startup's network)
            try:
                return cls(None, system.scale, st.est_offset, st.dims, problem=problem,
                           dense=_dense_covariance(problem, system))
            except IndeterminateError:
                pass  # GTSAM's elimination names what is indeterminate
        try:
            with gtsam_errors(problem, "computing the covariances"):
                tree = system.emitted(0.0).eliminateMultifrontal(st.ordering)
        except IndeterminateError:
            # GTSAM tests its pivots against an absolute threshold; a small problem whose information is
            # well conditioned once scaled to unit diagonal (pixels beside radians, a near-constraint) may
            # still be refused.  Such problems are small: invert the scaled information densely.
            if st.n_estimated > cls.DENSE_LIMIT:
                raise
            return cls(None, system.scale, st.est_offset, st.dims, problem=problem,
                       dense=_dense_covariance(problem, system))
        return cls(tree, system.scale, st.est_offset, st.dims, problem=problem)

    def with_held(self, held: dict[int, tuple[np.ndarray, np.ndarray]], problem=None) -> Covariances:
        """A copy for a solve that held parameters: ``held`` key -> (mask while held, mask after release)."""
        return Covariances(self.tree, self.scale, self.est_offset, self.dims, held, self.correction,
                           problem if problem is not None else self._problem, self.dense, self.blocks)

    def corrected(self, correction: np.ndarray) -> Covariances:
        """A copy whose answers have ``correction`` (n_est, n_est) subtracted (on top of any earlier one)."""
        if self.held:
            raise InputError("a datum correction of a solve that held undetermined parameters is not supported")
        c = np.asarray(correction, float) if self.correction is None else self.correction + correction
        return Covariances(self.tree, self.scale, self.est_offset, self.dims, self.held, c, self._problem,
                           self.dense, self.blocks)

    def _scale(self, key: int) -> np.ndarray:
        o = self.est_offset[key]
        return self.scale[o:o + self.dims[key]]

    def _cols(self, key: int) -> np.ndarray:
        return self.est_offset[key] + np.arange(self.dims[key])

    def _released(self, key: int):
        """For a variable that held parameters: (positions of the solved components among the released
        ones, number of released components); None otherwise."""
        held = self.held.get(key)
        if held is None:
            return None
        est = np.flatnonzero(held[1])
        return np.searchsorted(est, np.flatnonzero(held[0])), est.size

    def _gtsam(self, what: str):
        from theograph.graph import gtsam_errors

        if self._problem is None:
            return _no_translation()
        return gtsam_errors(self._problem, what)

    def marginal(self, key: int) -> np.ndarray:
        """Marginal covariance over the variable's estimated components under the minimal constraint
        that held undetermined combinations: the held components have zero rows and columns (they were
        fixed), so the covariance of any determined combination comes out right."""
        key = int(key)
        if self.dense is not None:
            cols = self._cols(key)
            c = self.dense[np.ix_(cols, cols)]
        elif self.blocks is not None:
            c = self.blocks.marginal(key)
        else:
            with self._gtsam("computing a marginal covariance"):
                c = self.tree.marginalCovariance(key)
        return self._finish(key, c)

    def marginals(self, keys) -> list[np.ndarray]:
        """:meth:`marginal` of every variable of ``keys`` (the points' all at once where they were
        eliminated in numpy)."""
        keys = [int(k) for k in keys]
        if self.blocks is None:
            return [self.marginal(k) for k in keys]
        p = self.blocks.pnum[keys] if keys else np.zeros(0, int)
        at = np.flatnonzero(p >= 0)
        points = self.blocks.points(p[at])
        out = [None] * len(keys)
        for i, c in zip(at.tolist(), points):
            out[i] = self._finish(keys[i], c)
        for i in np.flatnonzero(p < 0).tolist():
            out[i] = self._finish(keys[i], self.blocks.marginal(keys[i]))
        return out

    def _finish(self, key: int, c: np.ndarray) -> np.ndarray:
        """A variable's marginal in scaled columns, in the problem's units, corrected and with held
        components."""
        s = self._scale(key)
        c = c * s[:, None] * s[None, :]
        if self.correction is not None:
            cols = self._cols(key)
            c = c - self.correction[np.ix_(cols, cols)]
        held = self.held.get(key)
        return c if held is None else expand_held(held[1], held[0], c, fill=0.0)

    marginalCovariance = marginal

    def joint(self, keys) -> np.ndarray:
        jm = self.jointMarginalCovariance(keys)
        return np.block([[jm.at(a, b) for b in keys] for a in keys])

    def jointMarginalCovariance(self, keys) -> _JointMarginal:
        kv = gtsam.KeyVector()
        for k in keys:
            kv.append(int(k))
        if self.dense is not None:
            return _JointMarginal(self, _DenseJoint(self))
        if self.blocks is not None:
            return _JointMarginal(self, _BlockJoint(self, keys))
        with self._gtsam("computing a joint covariance"):
            return _JointMarginal(self, self.tree.jointMarginalCovariance(kv))


def _dense_covariance(problem, system) -> np.ndarray:
    """The covariance (n_est, n_est) in the system's scaled columns, from its dense information matrix
    scaled to unit diagonal before inversion; raises :class:`IndeterminateError` where that is singular."""
    st = problem.structure
    order = gtsam.Ordering()
    for k in np.flatnonzero(st.dims > 0):
        order.push_back(int(k))
    H, _ = system.emitted(0.0).hessian(order)
    d = np.sqrt(np.diag(H))
    if not np.all(d > 0):
        bad = st.estimated_labels(np.flatnonzero(st.dims > 0))[0][int(np.flatnonzero(~(d > 0))[0])]
        raise IndeterminateError(f"the linear system is indeterminate: no observation depends on {bad}",
                                 bad.rpartition(".")[0])
    L_inv = cholesky_inverse(H / d[:, None] / d[None, :])
    if L_inv is None:
        raise IndeterminateError("the linear system is indeterminate: its information matrix is singular even "
                                 "when scaled to unit diagonal")
    return (L_inv.T @ L_inv) / d[:, None] / d[None, :]


class _DenseJoint:
    def __init__(self, cov: Covariances):
        self._cov = cov

    def at(self, a: int, b: int) -> np.ndarray:
        return self._cov.dense[np.ix_(self._cov._cols(a), self._cov._cols(b))]


class _BlockJoint:
    def __init__(self, cov: Covariances, keys):
        self._keys = [int(k) for k in keys]
        d = cov.dims[self._keys]
        self._at = dict(zip(self._keys, np.cumsum(d) - d))
        self._dims = cov.dims
        self._joint = cov.blocks.joint(self._keys)

    def at(self, a: int, b: int) -> np.ndarray:
        oa, ob = self._at[a], self._at[b]
        return self._joint[oa:oa + self._dims[a], ob:ob + self._dims[b]]


class _no_translation:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


class _JointMarginal:
    def __init__(self, cov: Covariances, jm):
        self._cov, self._jm = cov, jm

    def at(self, a: int, b: int) -> np.ndarray:
        """The block of variables ``a`` and ``b``; components held while solving have zero rows and
        columns (the covariance under the minimal constraint, as :meth:`Covariances.marginal`)."""
        a, b = int(a), int(b)
        c = self._jm.at(a, b) * self._cov._scale(a)[:, None] * self._cov._scale(b)[None, :]
        if self._cov.correction is not None:
            c = c - self._cov.correction[np.ix_(self._cov._cols(a), self._cov._cols(b))]
        rows, cols = (self._cov._released(k) for k in (a, b))
        if rows is None and cols is None:
            return c
        out = np.zeros((c.shape[0] if rows is None else rows[1], c.shape[1] if cols is None else cols[1]))
        out[np.ix_(np.arange(c.shape[0]) if rows is None else rows[0],
                   np.arange(c.shape[1]) if cols is None else cols[0])] = c
        return out


def expand_held(mask: np.ndarray, held_mask: np.ndarray, cov: np.ndarray, fill: float = np.nan) -> np.ndarray:
    """A covariance over the components a variable estimated while some were held (``held_mask`` (P,)),
    expanded to the components it estimates (``mask`` (P,)); the held rows and columns get ``fill`` (NaN:
    undetermined; 0: the covariance under the minimal constraint, in which they are fixed)."""
    est = np.flatnonzero(mask)
    pos = np.searchsorted(est, np.flatnonzero(held_mask))
    out = np.full((est.size, est.size), fill)
    out[np.ix_(pos, pos)] = cov
    return out
