"""Adjustment statistics a surveyor expects, computed from a :class:`~theograph.result.Result`.

All quantities use the whitened system of the solution: residual rows ``r = W (f(x) - l)`` with ``W``
the inverse Cholesky factor of each observation's covariance, Jacobian ``J`` (robust weights applied), and
parameter cofactor ``Q = (J^T J)^-1`` (in the problem's datum; inner constraints do not change anything
below because ``J G = 0`` for their null space).

- :func:`global_test`: variance factor ``v^T P v / dof``, two-sided chi-square test.
- :func:`observation_statistics`: per residual row the redundancy number ``r_i = (Q_vv P)_ii``, Baarda's
  w-test ``w_i = a_i^T r / sqrt(a_i^T R a_i)`` (``R = I - J Q J^T`` the whitened residual cofactor, ``a_i``
  the whitened unit bias of row i; ``w_i = v_i / (sigma_i sqrt(r_i))`` for uncorrelated rows), Pope's tau
  ``tau_i = w_i / s0`` with the a-posteriori ``s0``, the minimal detectable bias ``MDB_i = delta0 /
  sqrt(a_i^T R a_i)`` (``delta0`` from the test's alpha and power) and its bias-to-noise ratio on the
  parameters ``delta0 sqrt((1 - r_i) / r_i)``; standard deviations of the adjusted observations.
- :func:`mdb_effect`: the parameter shift ``Q J^T a_i MDB_i`` caused by an undetected bias of MDB size.
- :func:`confidence_ellipse` / :func:`point_confidence`: confidence ellipses and ellipsoids at a level.

Blocks of ``Q`` come from a dense inverse for small problems (``n <= dense_limit``) or from GTSAM's Bayes
tree (joint marginals of the variables each observation touches), so mid-size problems stay feasible.
Adjustments that re-solve with statistics in the loop (variance components, robust reweighting) are in
:mod:`theograph.reweighting`.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from theograph.blas import single_threaded
from theograph.distributions import chi2_cdf, chi2_quantile, f_quantile, normal_quantile, t_quantile
from theograph.errors import InputError, ObservabilityError
from theograph.factors.base import Linearized

SKIP_GROUPS = ("datum",)


# ----- global test -----------------------------------------------------------------------------------
@dataclass
class GlobalTest:
    """Two-sided chi-square test of ``v^T P v`` with ``dof`` degrees of freedom at level ``alpha``.

    ``lower``/``upper`` are the acceptance bounds of the variance factor; ``ratio_bounds`` of s0/sigma0
    (as GNU Gama prints them)."""

    vtpv: float
    dof: int
    variance_factor: float
    alpha: float
    lower: float
    upper: float
    passed: bool
    p_value: float

    @property
    def sigma0(self) -> float:
        return float(np.sqrt(self.variance_factor))

    @property
    def ratio_bounds(self) -> tuple[float, float]:
        return float(np.sqrt(self.lower)), float(np.sqrt(self.upper))

    def text(self) -> str:
        verdict = "passed" if self.passed else "FAILED"
        return (f"global test: s0^2 = {self.variance_factor:.4g} with {self.dof} dof, accepted in "
                f"[{self.lower:.4g}, {self.upper:.4g}] at alpha {self.alpha:g}: {verdict} (p = {self.p_value:.3g})")


def _data_residuals(result):
    return [r for r in result.residuals if r.group not in SKIP_GROUPS]


def global_test(result, alpha: float = 0.05) -> GlobalTest:
    """The global (chi-square) test of the a-posteriori variance factor."""
    dof = result.dof
    if dof <= 0:
        raise InputError(f"the global test needs redundancy; the adjustment has {dof} degrees of freedom")
    vtpv = sum(float(np.sum(r.weights[:, None] * r.whitened**2)) for r in result.residuals)
    lo, hi = global_bounds(dof, alpha)
    vf = vtpv / dof
    cdf = chi2_cdf(vtpv, dof)
    return GlobalTest(vtpv, dof, vf, alpha, float(lo), float(hi), bool(lo <= vf <= hi),
                      float(2 * min(cdf, 1 - cdf)))


def global_bounds(dof: int, alpha: float) -> tuple[float, float]:
    """The two-sided chi-square acceptance interval (lower, upper) of the variance factor at level ``alpha``."""
    return float(chi2_quantile(alpha / 2, dof) / dof), float(chi2_quantile(1 - alpha / 2, dof) / dof)


def global_test_text(statistics: dict, alpha: float = 0.05) -> str | None:
    """The global test in words: the variance factor against its two-sided chi-square bounds (None without
    redundancy)."""

    dof, vf = statistics.get("dof"), statistics.get("variance_factor")
    if not dof or vf is None:
        return None
    lo, hi = global_bounds(dof, alpha)
    if lo <= vf <= hi:
        return (f"global test: variance factor {vf:.3f} within [{lo:.3f}, {hi:.3f}] ({100 * (1 - alpha):g} %): "
                "the residuals agree with the a-priori sigmas")
    why = ("the residuals are larger than the sigmas say: blunders, or sigmas too small (see the w-tests "
           "below)" if vf > hi else "the residuals are smaller than the sigmas say: sigmas too large")
    return f"global test REJECTED: variance factor {vf:.4g} outside [{lo:.3f}, {hi:.3f}] ({100 * (1 - alpha):g} %): {why}"


# ----- covariance blocks -----------------------------------------------------------------------------
def _solved_columns(result, st) -> np.ndarray:
    """(n_est,) bool: the estimated columns of the snapshot that the solve did not hold (undetermined
    parameters held at their start values are estimated in the snapshot but were constants of the solve)."""
    keep = np.ones(st.n_estimated, bool)
    cov = result.covariances
    for key, (while_held, released) in (cov.held if cov is not None else {}).items():
        est = np.flatnonzero(released)
        keep[st.est_offset[key] + np.flatnonzero(~while_held[est])] = False
    return keep


class _Cofactors:
    """Blocks of Q = (J^T J)^-1 over the estimated parameters, dense or from a Bayes tree."""

    def __init__(self, result, evaluated, dense_limit: int):
        prob = result.problem
        self.problem = prob
        st = prob.structure
        self.st = st
        self.Q = None
        self.bt = None
        if st.n_estimated <= dense_limit and not prob.has_gtsam_factors:
            from theograph.datum import dense_jacobian

            keep = _solved_columns(result, st)
            A = dense_jacobian(prob, evaluated)[:, keep]
            with single_threaded():  # small dense matrices: BLAS's threads cost more than they save
                N = A.T @ A
                try:
                    L = np.linalg.cholesky(N)
                except np.linalg.LinAlgError:
                    raise ObservabilityError("the normal matrix is singular: give the network a datum") from None
                Linv = np.linalg.inv(L)
                # parameters the solve held (undetermined) were constants of it: zero cofactors
                self.Q = np.zeros((st.n_estimated, st.n_estimated))
                self.Q[np.ix_(keep, keep)] = Linv.T @ Linv
        else:
            self.bt = result.covariances  # answers in the problem's own (unscaled) units
            if self.bt is None:
                from theograph.covariances import Covariances

                self.bt = Covariances.from_system(prob, prob.linear_system(evaluated))
        self._cache = {}

    def cols(self, var_indices) -> np.ndarray:
        st = self.st
        return np.concatenate([st.est_offset[k] + np.arange(st.dims[k]) for k in var_indices])

    def block(self, var_indices: tuple) -> np.ndarray:
        Qs = self._cache.get(var_indices)
        if Qs is not None:
            return Qs
        if self.Q is not None:
            c = self.cols(var_indices)
            Qs = self.Q[np.ix_(c, c)]
        elif len(var_indices) == 1:
            Qs = self.bt.marginalCovariance(int(var_indices[0]))
        else:
            keys = gtsam.KeyVector()
            for k in var_indices:
                keys.append(int(k))
            jm = self.bt.jointMarginalCovariance(keys)
            Qs = np.block([[jm.at(int(a), int(b)) for b in var_indices] for a in var_indices])
        self._cache[var_indices] = Qs
        return Qs

    def solve(self, evaluated, family_index: int, obs: int, a: np.ndarray) -> np.ndarray:
        """``Q J^T a`` for the whitened rows of one observation: (n_est,)."""
        fam, lin, w = evaluated[family_index]
        if self.Q is not None:
            # J^T a = sum over the observation's rows; build it from the observation's own slots.
            g = np.zeros(self.st.n_estimated)
            for idx, J in lin.slots:
                k = int(np.asarray(idx)[obs])
                if k < 0 or self.st.dims[k] == 0:
                    continue
                v = self.problem.variables[k]
                Jk = J[obs][:, v.mask] * np.sqrt(w[obs])
                g[self.cols((k,))] += Jk.T @ a
            return self.Q @ g
        # Sparse: minimise |J x - b|^2 with b = a on this observation's rows, zero elsewhere.
        ev2 = []
        for f, (fm, ln, ww) in enumerate(evaluated):
            res = np.zeros_like(ln.residual)
            if f == family_index:
                res[obs] = -a / np.sqrt(ww[obs])
            ev2.append((fm, Linearized(res, ln.raw, ln.slots), ww))
        system = self.problem.linear_system(ev2)
        # the emitted graph has scaled columns: unscale its solution (key order = estimate order)
        return system.solve(0.0)


def _observation_groups(problem, lin):
    """Observations grouped by the tuple of (estimated) variables they touch: {tuple: [(obs, [(slot, k)])]}."""
    st = problem.structure
    M = lin.residual.shape[0]
    if not lin.slots:
        return {(): list(range(M))}
    K = np.stack([np.asarray(i) for i, _ in lin.slots], axis=1)
    K = np.where((K >= 0) & (st.dims[np.maximum(K, 0)] > 0), K, -1)
    groups: dict = {}
    codes, inv = np.unique(K, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    for c in range(codes.shape[0]):
        obs = np.flatnonzero(inv == c)
        groups[tuple(int(k) for k in codes[c])] = obs
    return groups


def hat_blocks(result, evaluated, cof: _Cofactors, fam_index: int) -> np.ndarray:
    """``J_i Q J_i^T`` (M, m, m) for every observation i of one evaluated family (whitened)."""
    prob = result.problem
    fam, lin, w = evaluated[fam_index]
    M, m = lin.residual.shape
    out = np.zeros((M, m, m))
    sw = np.sqrt(w)
    for slot_vars, obs in _observation_groups(prob, lin).items():
        present = [(s, k) for s, k in enumerate(slot_vars) if k >= 0]
        if not present:
            continue
        uniq = tuple(dict.fromkeys(k for _, k in present))
        Qs = cof.block(uniq)
        cols = {}
        c0 = 0
        for k in uniq:
            cols[k] = (c0, prob.variables[k].dim)
            c0 += prob.variables[k].dim
        Jg = np.zeros((obs.size, m, c0))
        for s, k in present:
            v = prob.variables[k]
            J = lin.slots[s][1]
            a, d = cols[k]
            Jg[:, :, a:a + d] += J[obs][:, :, v.mask]
        Jg *= sw[obs][:, None, None]
        out[obs] = Jg @ Qs @ np.swapaxes(Jg, 1, 2)
    return out


# ----- per-observation statistics ------------------------------------------------------------------
@dataclass
class ObservationStatistics:
    """Per residual row (concatenated over the families, datum rows excluded).

    ``residual`` raw (predicted - observed) in ``unit``; ``sigma`` a-priori standard deviation of the row;
    ``sigma_adjusted`` of the adjusted observation (a priori scale); ``redundancy`` r in [0, 1]; ``w``
    Baarda's normalised residual; ``tau`` Pope's; ``mdb`` minimal detectable bias (unit of the row);
    ``bnr`` bias-to-noise ratio of an MDB-size bias on the parameters; ``normalized`` the residual over its
    own a-priori standard deviation ``v_i / sigma_v_i`` (equal to ``w`` for uncorrelated rows; for correlated
    rows it is what GNU Gama prints as 'std-residual' with a-priori sigma).  ``family_index`` and ``obs``
    locate the row's observation for :func:`mdb_effect`; ``critical_w``/``critical_tau`` the test bounds.
    """

    labels: list
    family: list
    group: list
    unit: list
    residual: np.ndarray
    sigma: np.ndarray
    sigma_adjusted: np.ndarray
    redundancy: np.ndarray
    w: np.ndarray
    tau: np.ndarray
    mdb: np.ndarray
    bnr: np.ndarray
    normalized: np.ndarray
    family_index: np.ndarray
    obs: np.ndarray
    row_in_obs: np.ndarray
    alpha: float
    power: float
    delta0: float
    critical_w: float
    critical_tau: float
    dof: int
    s0: float

    def __len__(self):
        return self.residual.size

    def flagged(self, test: str = "w") -> np.ndarray:
        """Row indices whose test statistic exceeds its critical value, largest first."""
        stat = np.abs(self.w if test == "w" else self.tau)
        crit = self.critical_w if test == "w" else self.critical_tau
        idx = np.flatnonzero(stat > crit)
        return idx[np.argsort(-stat[idx])]

    def worst(self, test: str = "w") -> int:
        stat = np.abs(self.w if test == "w" else self.tau)
        return int(np.nanargmax(stat))

    def table(self, rows=None, limit: int = 20) -> str:
        rows = self.flagged() if rows is None else rows
        lines = [f"{'observation':32s} {'residual':>12s} {'r':>6s} {'w':>8s} {'tau':>8s} {'MDB':>12s} unit"]
        for i in list(rows)[:limit]:
            lines.append(f"{self.labels[i][:32]:32s} {self.residual[i]:12.5g} {self.redundancy[i]:6.3f} "
                         f"{self.w[i]:8.3f} {self.tau[i]:8.3f} {self.mdb[i]:12.5g} {self.unit[i]}")
        return "\n".join(lines)


def test_value_text(value: float, critical: float, decimals: int = 2, signed: bool = False) -> str:
    """A test statistic with ``decimals``, or with as many more as it takes not to print it as ``critical``
    (at ``decimals``): w = 3.2899 beside a critical 3.2905 would read as the bound yet is not flagged."""
    d = decimals
    if f"{abs(value):.{d}f}" == f"{critical:.{d}f}":
        d += 2  # two more: one more can still print as the bound rounded (3.290 beside 3.2905)
        while d < 8 and f"{abs(value):.{d}f}" == f"{critical:.{d}f}":
            d += 1
    return f"{value:+.{d}f}" if signed else f"{value:.{d}f}"


def tau_critical(alpha: float, dof: int) -> float:
    """Critical value of Pope's tau distribution (two-sided ``alpha``, ``dof`` degrees of freedom)."""
    if dof <= 1:
        return float("inf")
    t = t_quantile(1 - alpha / 2, dof - 1)
    return float(np.sqrt(dof * t * t / (dof - 1 + t * t)))


def delta0(alpha: float, power: float) -> float:
    """Non-centrality (lower bound) of Baarda's test: z(1 - alpha/2) + z(power)."""
    return float(normal_quantile(1 - alpha / 2) + normal_quantile(power))


def _row_info(fam):
    return fam.row_labels(), fam.row_units()


def observation_statistics(result, alpha: float = 0.001, power: float = 0.80, dense_limit: int = 3000,
                           include_priors: bool = True) -> ObservationStatistics:
    """Redundancy numbers, w- and tau-tests and reliability of every residual row of ``result``.

    ``alpha``: level of each single test (Baarda's alpha0), ``power``: 1 - beta0 for the MDB.
    """
    prob = result.problem
    robust = any(f.robust is not None for f in prob.families)
    evaluated = prob.evaluate(jacobians=True, robust=robust)
    from theograph.bordered import hat_blocks as bordered_hat_blocks
    from theograph.leverage import hat_blocks_by_points

    # by eliminating the points in numpy where the network allows it (one dense Schur complement, with a
    # free network's inner constraints as its border); else from the cofactor blocks of every observation's
    # variables
    by_points = bordered_hat_blocks(result, evaluated)
    if by_points is None:
        by_points = hat_blocks_by_points(result, evaluated)
    cof = _Cofactors(result, evaluated, dense_limit) if by_points is None else None
    d0 = delta0(alpha, power)
    dof = result.dof
    s0 = result.sigma0 if dof > 0 and result.variance_factor > 0 else float("nan")
    cols = {k: [] for k in ("labels", "family", "group", "unit")}
    arrays = {k: [] for k in ("residual", "sigma", "sigma_adjusted", "redundancy", "w", "tau", "mdb", "bnr",
                              "normalized", "family_index", "obs", "row_in_obs")}
    for fi, (fam, lin, w) in enumerate(evaluated):
        if fam.group in SKIP_GROUPS or (not include_priors and fam.is_prior) or lin.residual.size == 0:
            continue
        M, m = lin.residual.shape
        H = by_points[fi] if by_points is not None else hat_blocks(result, evaluated, cof, fi)  # whitened, weighted
        R = np.eye(m)[None] - H
        Wf = _whitening(fam, prob)  # (M, m, m) raw -> whitened
        sw = np.sqrt(w)
        Weff = Wf * sw[:, None, None]
        r_w = lin.residual * sw[:, None]
        # a_j = W e_j: columns of W
        A = Weff  # (M, m, m): column j is a_j
        aRa = np.einsum("mij,mik,mkj->mj", A, R, A)
        aHa = np.einsum("mij,mik,mkj->mj", A, H, A)
        aTr = np.einsum("mij,mi->mj", A, r_w)
        with np.errstate(divide="ignore", invalid="ignore"):
            wstat = aTr / np.sqrt(aRa)
            mdb = d0 / np.sqrt(aRa)
            bnr = d0 * np.sqrt(aHa / aRa)
            Winv = np.linalg.inv(Weff)
            red = np.einsum("mij,mjk,mki->mi", Winv, R, Weff)  # (W^-1 R W)_jj
            cov_raw = Winv @ np.swapaxes(Winv, 1, 2)
            cov_adj = Winv @ H @ np.swapaxes(Winv, 1, 2)
            cov_v = Winv @ R @ np.swapaxes(Winv, 1, 2)
            normalized = lin.raw / np.sqrt(np.diagonal(cov_v, axis1=1, axis2=2))
        rl, units = _row_info(fam)
        cols["labels"] += rl
        cols["family"] += [fam.name] * (M * m)
        cols["group"] += [fam.group] * (M * m)
        cols["unit"] += units
        arrays["residual"].append(lin.raw.reshape(-1))
        arrays["sigma"].append(np.sqrt(np.diagonal(cov_raw, axis1=1, axis2=2)).reshape(-1))
        arrays["sigma_adjusted"].append(np.sqrt(np.maximum(np.diagonal(cov_adj, axis1=1, axis2=2), 0)).reshape(-1))
        arrays["redundancy"].append(red.reshape(-1))
        arrays["w"].append(wstat.reshape(-1))
        arrays["tau"].append((wstat / s0).reshape(-1))
        arrays["mdb"].append(mdb.reshape(-1))
        arrays["bnr"].append(bnr.reshape(-1))
        arrays["normalized"].append(normalized.reshape(-1))
        arrays["family_index"].append(np.full(M * m, fi))
        arrays["obs"].append(np.repeat(np.arange(M), m))
        arrays["row_in_obs"].append(np.tile(np.arange(m), M))
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in arrays.items()}
    for k in ("family_index", "obs", "row_in_obs"):
        cat[k] = cat[k].astype(int)
    return ObservationStatistics(**cols, **cat, alpha=alpha, power=power, delta0=d0,
                                 critical_w=float(normal_quantile(1 - alpha / 2)),
                                 critical_tau=tau_critical(alpha, dof), dof=dof, s0=s0)


def _whitening(fam, problem) -> np.ndarray:
    """Per-observation whitening (M, m, m) of a family (raw -> whitened residual), robust weights aside."""
    return np.asarray(fam.whitening(problem), float)


def mdb_effect(result, stats: ObservationStatistics, row: int, dense_limit: int = 3000):
    """Parameter shift (labels, (n_est,) internal units) caused by an undetected bias of MDB size in ``row``.

    First order: ``dx = Q J^T a MDB``, i.e. the change of the solution if that observation were wrong by
    its MDB (with the sign that increases the observation)."""
    prob = result.problem
    robust = any(f.robust is not None for f in prob.families)
    evaluated = prob.evaluate(jacobians=True, robust=robust)
    from theograph.leverage import hat_blocks_by_points

    # by eliminating the points in numpy where the network allows it (one dense Schur complement); else
    # from the cofactor blocks of every observation's variables
    by_points = hat_blocks_by_points(result, evaluated)
    cof = _Cofactors(result, evaluated, dense_limit) if by_points is None else None
    fi, obs, j = int(stats.family_index[row]), int(stats.obs[row]), int(stats.row_in_obs[row])
    fam, lin, w = evaluated[fi]
    M, m = lin.residual.shape
    W = _whitening(fam, prob)[obs] * np.sqrt(w[obs])
    a = W[:, j]
    # An observation larger by b changes the residual (predicted - observed) by -b: rows -W e_j b.
    dx = -cof.solve(evaluated, fi, obs, -a) * stats.mdb[row]
    labels = []
    for v in prob.variables:
        labels += list(v.estimated_labels())
    return labels, dx


# ----- confidence regions ------------------------------------------------------------------------
@dataclass
class ConfidenceRegion:
    """Confidence ellipse (k = 2) or ellipsoid (k = 3) of a point: ``semi_axes`` (k,) descending, in the
    covariance's unit; ``axes`` (k, k) unit directions as columns; ``level``; ``scale`` the factor on the
    standard ellipse (sqrt of the chi-square or k F quantile); for 2-D also ``azimuth`` of the major axis
    (rad, clockwise from +y)."""

    center: np.ndarray
    semi_axes: np.ndarray
    axes: np.ndarray
    level: float
    scale: float

    @property
    def azimuth(self) -> float:
        a = self.axes[:, 0]
        return float(np.arctan2(a[0], a[1]) % np.pi)

    def contains(self, p, cov) -> np.ndarray:
        """Whether points (..., k) fall inside (using the region's covariance ``cov``)."""
        d = np.asarray(p, float) - self.center
        m = np.einsum("...i,ij,...j->...", d, np.linalg.inv(cov), d)
        return m <= self.scale**2


def confidence_ellipse(cov, level: float = 0.95, center=None, dof: int | None = None,
                       variance_factor: float = 1.0) -> ConfidenceRegion:
    """Confidence region of a k-dimensional estimate with covariance ``cov`` (k, k), k = 2 or 3.

    With ``dof`` None the covariance is taken as known (chi-square quantile); with ``dof`` the covariance is
    scaled by ``variance_factor`` (the a-posteriori s0^2) and the k F(k, dof) quantile is used.
    """
    cov = np.asarray(cov, float)
    k = cov.shape[0]
    if cov.shape != (k, k) or k not in (1, 2, 3):
        raise InputError(f"confidence regions need a 1x1, 2x2 or 3x3 covariance, got {cov.shape}")
    if not 0 < level < 1:
        raise InputError(f"confidence level must be in (0, 1), got {level!r}")
    if dof is None:
        q = chi2_quantile(level, k)
        c = cov
    else:
        if dof <= 0:
            raise InputError(f"dof must be positive, got {dof}")
        q = k * f_quantile(level, k, dof)
        c = cov * variance_factor
    ev, V = np.linalg.eigh(0.5 * (c + c.T))
    order = np.argsort(ev)[::-1]
    ev, V = np.maximum(ev[order], 0.0), V[:, order]
    center = np.zeros(k) if center is None else np.asarray(center, float)
    return ConfidenceRegion(center, np.sqrt(q * ev), V, level, float(np.sqrt(q)))


def point_confidence(result, point: str, components: str = "xyz", level: float = 0.95,
                     aposteriori: bool = False) -> ConfidenceRegion:
    """Confidence ellipse ('xy') or ellipsoid ('xyz') of a point variable of ``result``."""
    labels, c = result.covariance(point)
    idx = [labels.index(f"{point}.{ax}") for ax in components]
    cov = c[np.ix_(idx, idx)]
    center = result.problem.value(point)[["xyz".index(ax) for ax in components]]
    if aposteriori:
        return confidence_ellipse(cov, level, center, dof=result.dof, variance_factor=result.variance_factor)
    return confidence_ellipse(cov, level, center)
