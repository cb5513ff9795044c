"""Which parameters the data determine, and which only in combination.

The analysis works on the linearised, whitened system of a problem (GTSAM's Gaussian factor graph):

1. each point's 3x3 information block tells whether the point is fixed by its rays (and control priors);
2. points are eliminated (Schur complement, by GTSAM), and the remaining information matrix H of the
   instrument parameters is scaled to unit diagonal, ``Hs = D^-1/2 H D^-1/2``, so that its eigenvalues do not
   depend on units; an eigenvalue near zero is a direction in parameter space that no residual notices.
3. the null (and nearly null) directions are rotated into a sparse basis (reduced row echelon form), so
   each one names a few parameters, and reported in words.

The same analysis without the *parameter* priors tells which parameters are held only by their prior.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from theograph.blas import single_threaded
from theograph.dense import cholesky_inverse
from theograph.model.parameters import Prior
from theograph.results import determined_sentence, inflated_words
from theograph.units import quantity_text

NULL_TOL = 1e-10  # eigenvalue of the unit-diagonal information: exactly undetermined below this
WEAK_TOL = 1e-7  # nearly undetermined (variance inflation > 1e7) below this
INFLATION_LIMIT = 100.0  # a parameter whose variance its correlations inflate this much is listed as weak
COMPONENT_TOL = 0.03  # components of a unit direction smaller than this are not named
PRIOR_DOMINATED = 10.0  # a parameter whose data-only sigma is this many times its sigma with priors

_UNIT_WORDS = {"rad": "rad", "m": "m", "px": "px", "1": "", "": ""}


@dataclass
class Finding:
    """One thing the data cannot (or can hardly) determine.

    ``kind``: 'unobserved' (nothing depends on it), 'undetermined' (a combination with no information),
    'weak' (almost none), 'prior-only' (determined only because of its prior), 'point' (a point's own rays
    do not fix it).  ``parameters`` with ``coefficients`` (physical units, largest magnitude 1) describe the
    direction that the data cannot see; ``sigma`` is the standard deviation along it where finite.
    """

    kind: str
    parameters: list[str]
    coefficients: list[float]
    units: list[str]
    message: str
    eigenvalue: float = 0.0
    sigma: float | None = None


@dataclass
class ObservabilityReport:
    labels: list[str]
    _eigenvalues: np.ndarray | None  # None: computed from ``information`` when first asked for
    findings: list[Finding] = field(default_factory=list)
    sigmas: np.ndarray | None = None  # a-priori sigma of each parameter from this information (inf: none)
    information: np.ndarray | None = field(default=None, repr=False)  # unit-diagonal, when kept
    # (n,) variance inflation of each parameter: its variance over what it would be were it uncorrelated
    # with the others, diag(Hs^-1) of the unit-diagonal information (1: independent; inf: undetermined)
    inflation: np.ndarray | None = None
    poses: tuple[str, ...] = ()  # names of the free images' poses among the labels' variables

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues (ascending) of the unit-diagonal information matrix of the determined parameters."""
        if self._eigenvalues is None:
            import scipy.linalg

            with single_threaded():
                self._eigenvalues = scipy.linalg.eigh(self.information, eigvals_only=True, driver="evd")
        return self._eigenvalues

    @property
    def ok(self) -> bool:
        """True when nothing is undetermined (weak or prior-only findings do not count)."""
        return not any(f.kind in ("unobserved", "undetermined", "point") for f in self.findings)

    @property
    def condition(self) -> float:
        ev = self.eigenvalues
        return float(ev.max() / ev.min()) if ev.size and ev.min() > 0 else float("inf")

    def undetermined_parameters(self) -> set[str]:
        out = set()
        for f in self.findings:
            if f.kind in ("unobserved", "undetermined", "point"):
                out.update(f.parameters)
        return out

    def inflated(self, limit: float = INFLATION_LIMIT) -> list[tuple[str, float, float]]:
        """(label, variance inflation, sigma) of the determined parameters whose inflation is ``limit`` or
        more, largest first: determined, but only through their correlation with others."""
        if self.inflation is None:
            return []
        sig = self.sigmas if self.sigmas is not None else np.full(len(self.labels), np.nan)
        rows = [(lab, float(v), float(s)) for lab, v, s in zip(self.labels, self.inflation, sig)
                if np.isfinite(v) and v >= limit]
        return sorted(rows, key=lambda r: -r[1])

    def text(self) -> str:
        if not self.findings:
            lines = [determined_sentence(self.labels, self.condition)]
        else:
            lines = [f.message for f in self.findings]
        weak = inflated_words(self.inflated(), self.poses)
        if weak:
            shown = ", ".join(f"{lab} {v:.3g}" for lab, v in weak[:8]) + (", ..." if len(weak) > 8 else "")
            lines.append(f"Variance inflated {INFLATION_LIMIT:g} times or more by correlations (the data separate "
                         f"these only weakly from others): {shown}.")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        cond = self.condition
        return {"ok": self.ok, "condition": cond if np.isfinite(cond) else None, "labels": list(self.labels),
                "eigenvalues": self.eigenvalues.tolist(),
                "findings": [dict(kind=f.kind, parameters=f.parameters, coefficients=f.coefficients,
                                  units=f.units, message=f.message, eigenvalue=float(f.eigenvalue),
                                  sigma=f.sigma if f.sigma is None or np.isfinite(f.sigma) else None)
                             for f in self.findings],
                "inflation_limit": INFLATION_LIMIT,
                "inflated": [{"parameter": lab, "inflation": v, "sigma": sg if np.isfinite(sg) else None}
                             for lab, v, sg in self.inflated()]}


def _sparse_basis(V: np.ndarray) -> np.ndarray:
    """Reduced row echelon form of the row space of V^T (columns of V span a subspace): (k, n)."""
    B = V.T.copy()
    k, n = B.shape
    used = []
    for r in range(k):
        cand = np.abs(B[r]).copy()
        cand[used] = 0.0
        p = int(np.argmax(cand))
        used.append(p)
        B[r] /= B[r, p]
        for q in range(k):
            if q != r:
                B[q] -= B[q, p] * B[r]
    B[np.abs(B) < 1e-12] = 0.0
    return B


def _display_direction(coef, units) -> list[str]:
    """A direction (coefficients in the parameters' internal ``units``) in the units people read: angles
    in arcseconds, lengths in millimetres, scaled so that its largest component (the one the stored
    direction scales to 1) is one such unit (a direction has no size of its own), as the report does:
    ``['+1"', '-1"']``."""
    from theograph.units import arcsec_from_rad

    scale = {"rad": float(arcsec_from_rad(1.0)), "m": 1000.0}
    words = {"rad": "\"", "m": " mm"}
    d = np.array([c * scale.get(u, 1.0) for c, u in zip(coef, units)], float)
    k = int(np.argmax(np.abs(np.asarray(coef, float))))
    d = d / abs(d[k]) if d[k] else d
    return [f"{v:+.3g}{words.get(u, (' ' + _UNIT_WORDS.get(u, u)) if _UNIT_WORDS.get(u, u) else '')}"
            for v, u in zip(d, units)]


def _describe(kind, names, units, coef, eigenvalue, sigma) -> str:
    shown = dict(zip(names, _display_direction(coef, units)))

    def term(c, n, u):
        return f"{shown[n]} in {n}"

    if len(names) == 1:
        n = names[0]
        if kind == "unobserved":
            return f"{n} is not determined: no observation depends on it. Fix it or give it a prior."
        if kind == "undetermined":
            return f"{n} is not determined by the data. Fix it or give it a prior."
        if kind == "prior-only":
            return f"{n} is determined only by its prior, not by the data."
        return f"{n} is only weakly determined by the data (sigma {_quantity(sigma, units[0])})."
    shift = ", ".join(term(c, n, u) for c, n, u in zip(coef, names, units))
    listed = ", ".join(names)
    if len(names) == 2 and units[0] == units[1]:
        a, b = coef
        combo = (f"{names[0]} {'+' if a * b < 0 else '-'} {abs(a / b):.3g}·{names[1]}" if abs(abs(a / b) - 1) > 1e-3
                 else f"{names[0]} {'+' if a * b < 0 else '-'} {names[1]}")
        only = f" Only {combo} is determined."
    else:
        only = " Only combinations that this shift leaves unchanged are determined."
    if kind == "undetermined":
        return (f"The data cannot separate {listed}: changing them together by ({shift}) leaves every "
                f"residual unchanged.{only} Fix one of them, give one a prior, or add observations that "
                f"separate them.")
    if kind == "prior-only":
        return (f"{listed} are separated only by their priors, not by the data: the data cannot see a change "
                f"of ({shift}).")
    return (f"{listed} are nearly inseparable: a change of ({shift}) is hardly seen by the data "
            f"(scaled eigenvalue {eigenvalue:.2g}).")


def analyse_information(H: np.ndarray, labels, units, *, kind_null="undetermined",
                        null_tol=NULL_TOL, weak_tol=WEAK_TOL, scale=None) -> ObservabilityReport:
    """Analyse a dense information matrix ``H`` (n, n) of the parameters ``labels`` (n) in ``units`` (n).

    ``scale`` (n,): ``H`` is in scaled columns, the parameters are ``scale * scaled`` (None: ``H`` is in the
    parameters' own units).  The analysis itself is of the unit-diagonal matrix, the same for both."""
    labels = list(labels)
    findings = []
    d = np.diag(H).copy()
    zero = d <= 1e-300 * max(1.0, float(np.max(np.abs(d), initial=0.0)))
    for i in np.flatnonzero(zero):
        findings.append(Finding("unobserved", [labels[i]], [1.0], [units[i]],
                                _describe("unobserved", [labels[i]], [units[i]], [1.0], 0.0, None)))
    keep = np.flatnonzero(~zero)
    if keep.size == 0:
        return ObservabilityReport(labels, np.zeros(0), findings)
    s_unit = 1.0 / np.sqrt(d[keep])
    Hk = H if keep.size == d.size else H[np.ix_(keep, keep)]
    Hs = Hk * s_unit[:, None] * s_unit[None, :]
    s = s_unit if scale is None else s_unit * np.asarray(scale, float)[keep]  # unit diagonal -> own units
    Hs = 0.5 * (Hs + Hs.T)
    with single_threaded():
        # Most problems are well determined: the Cholesky factor Hs = L L^T gives the sigmas,
        # diag(Hs^-1) = column norms^2 of L^-1, and proves it, since
        # lambda_min(Hs) = 1 / |L^-1|_2^2 >= 1 / |L^-1|_F^2 = 1 / trace(Hs^-1).  Only otherwise are the
        # eigenvectors computed, to describe the null or weak directions.
        L_inv = cholesky_inverse(Hs)
        if L_inv is not None:
            var = np.einsum("ij,ij->j", L_inv, L_inv)
            if 1.0 / np.sum(var) >= weak_tol:
                sigmas = np.full(len(labels), np.inf)
                sigmas[keep] = np.sqrt(var) * s
                inflation = np.full(len(labels), np.inf)
                inflation[keep] = var
                return ObservabilityReport(labels, None, findings, sigmas, information=Hs, inflation=inflation)
        import scipy.linalg  # here, not at the top: a well-determined problem does not need it

        # Divide and conquer ('evd'): the same decomposition, ~1.6x faster than the default here.
        ev, V = scipy.linalg.eigh(Hs, driver="evd")
    for tol_kind, sel in ((kind_null, ev < null_tol), ("weak", (ev >= null_tol) & (ev < weak_tol))):
        if not np.any(sel):
            continue
        B = _sparse_basis(V[:, sel])
        for row, lam in zip(B, ev[sel]):
            phys = row * s  # back to physical units
            unit_dir = row / np.linalg.norm(row)
            idx = np.flatnonzero(np.abs(unit_dir) > COMPONENT_TOL)
            coef = phys[idx] / np.max(np.abs(phys[idx]))
            names = [labels[keep[i]] for i in idx]
            us = [units[keep[i]] for i in idx]
            sigma = None
            if tol_kind == "weak":
                sigma = float(np.max(np.abs(phys[idx])) / np.linalg.norm(row) / np.sqrt(lam))
            findings.append(Finding(tol_kind, names, [float(c) for c in coef], us,
                                    _describe(tol_kind, names, us, coef, float(lam), sigma), float(lam), sigma))
    sigmas = np.full(len(labels), np.inf)
    ok = ev >= null_tol
    # diag(H^-1) from the eigen-decomposition of the unit-diagonal matrix, over the determined directions
    var = np.sum(V[:, ok] ** 2 / ev[ok], axis=1)
    sigmas[keep] = np.sqrt(var) * s if np.all(ok) else np.inf
    inflation = np.full(len(labels), np.inf)
    # a parameter that a null direction moves is undetermined: no finite inflation
    touched = np.any(np.abs(V[:, ~ok]) > COMPONENT_TOL, axis=1) if not np.all(ok) else np.zeros(keep.size, bool)
    inflation[keep] = np.where(touched, np.inf, var)
    return ObservabilityReport(labels, ev, findings, sigmas, inflation=inflation)


def point_information(problem, evaluated) -> tuple[np.ndarray, np.ndarray]:
    """The estimated point variables' keys (P,) and their 3x3 information blocks (P, 3, 3) from the
    evaluated families."""
    n = len(problem.variables)
    dims = problem.structure.dims
    is_point = problem.structure.is_point & (dims == 3)
    acc = np.zeros((n, 3, 3))
    for fam, lin, w in evaluated:
        for var_idx, J in lin.slots:
            if J is None or J.shape[2] != 3:
                continue
            var_idx = np.asarray(var_idx)
            ok = (var_idx >= 0)
            ok[ok] = is_point[var_idx[ok]]
            if not np.any(ok):
                continue
            Jw, ww = (J, w) if ok.all() else (J[ok], w[ok])
            JtJ = (np.swapaxes(Jw, 1, 2) @ Jw) * ww[:, None, None]
            at = (var_idx[ok][:, None] * 9 + np.arange(9)).ravel()  # one bincount: much faster than np.add.at
            acc += np.bincount(at, weights=JtJ.ravel(), minlength=9 * n).reshape(n, 3, 3)
    linear = problem.linearized_gtsam_factors()
    for i in range(linear.size() if linear is not None else 0):
        f = linear.at(i)
        info = f.information()
        o = 0
        for k in f.keys():
            d = int(dims[k])
            if is_point[k]:
                acc[k] += info[o:o + d, o:o + d]
            o += d
    keys = np.flatnonzero(is_point)
    return keys, acc[keys]


def unfixed_points(blocks: np.ndarray) -> np.ndarray:
    """Which of the point information blocks (P, 3, 3) leave a direction undetermined (P,) bool:
    ``lambda_min < NULL_TOL lambda_max``.  With eigenvalues ``l1 <= l2 <= l3``, ``l1 >= det / tr^2`` and
    ``l3 <= tr``: ``det >= NULL_TOL tr^3`` proves a point fixed without an eigen-decomposition, which is
    computed only for the others."""
    b = blocks
    tr = b[:, 0, 0] + b[:, 1, 1] + b[:, 2, 2]
    det = (b[:, 0, 0] * (b[:, 1, 1] * b[:, 2, 2] - b[:, 1, 2] * b[:, 2, 1])
           - b[:, 0, 1] * (b[:, 1, 0] * b[:, 2, 2] - b[:, 1, 2] * b[:, 2, 0])
           + b[:, 0, 2] * (b[:, 1, 0] * b[:, 2, 1] - b[:, 1, 1] * b[:, 2, 0]))
    out = ~((tr > 0) & (det >= NULL_TOL * tr**3))
    if out.any():
        evs = np.linalg.eigvalsh(b[out])
        out[out] = (evs[:, -1] <= 0) | (evs[:, 0] < NULL_TOL * evs[:, -1])
    return out


def analyse(problem, evaluated, *, exclude_parameter_priors: bool = False, dense_limit: int = 4000,
            system=None) -> ObservabilityReport:
    """Observability of ``problem`` linearised as ``evaluated`` (from :meth:`Problem.evaluate`).

    ``system``: the :class:`~theograph.graph.LinearSystem` of ``evaluated`` if the caller has one (it is
    reused; only valid with ``exclude_parameter_priors=False``)."""
    st = problem.structure
    fams = [(f, l, w) for f, l, w in evaluated if not (exclude_parameter_priors and f.name == "parameter priors")]
    findings = []
    if system is None or exclude_parameter_priors:
        system = problem.linear_system(fams)
    # 1. points (their blocks are the system's where it eliminates them in numpy)
    bad_points = []
    keys, blocks = system.point_information() if system.blocks is not None else point_information(problem, fams)
    for i in np.flatnonzero(unfixed_points(blocks)):
        v = problem.variables[keys[i]]
        bad_points.append(int(keys[i]))
        findings.append(Finding("point", [v.name], [1.0], ["m"],
                                f"Point {v.name} is not fixed by its observations: it needs rays from "
                                f"at least two directions (or a control prior)."))
    # 2. eliminate points, analyse the rest densely
    active = st.dims > 0
    point_keys = np.flatnonzero(st.is_point & active).tolist()
    rest_keys = np.flatnonzero(~st.is_point & active).tolist()

    # the system is column-scaled (the elimination is better conditioned): physical = scale * scaled
    def unscale(H, keys):
        s = system.scale[st.components(keys)]
        return H / s[:, None] / s[None, :]

    labels, units = st.estimated_labels(rest_keys)
    if not rest_keys:
        return ObservabilityReport([], np.zeros(0), findings)
    if len(labels) > dense_limit:
        findings.append(Finding("weak", [], [], [], f"observability not analysed: {len(labels)} parameters "
                                f"exceed the dense limit {dense_limit}"))
        return ObservabilityReport(labels, np.zeros(0), findings)
    rest_order = gtsam.Ordering()
    for k in rest_keys:
        rest_order.push_back(k)
    bad = set(bad_points)
    good_points = [k for k in point_keys if k not in bad]
    if good_points and not bad_points:
        # kept by the system: the solver's first (Gauss-Newton) step solves them and back-substitutes
        H, _ = system.reduced_normal_equations(rest_order)
        scale = system.scale[st.components(rest_keys)]  # analysed in the system's columns
    else:
        # With unfixed points a Schur complement does not exist; analyse everything together.
        full_order = gtsam.Ordering()
        for k in good_points + bad_points:
            full_order.push_back(k)
        for k in rest_keys:
            full_order.push_back(k)
        Hall, _ = system.emitted(0.0).hessian(full_order)
        Hall = unscale(Hall, good_points + bad_points + rest_keys)
        npt = 3 * len(good_points + bad_points)
        Hpp = Hall[:npt, :npt]
        Hpr = Hall[:npt, npt:]
        H = Hall[npt:, npt:] - Hpr.T @ np.linalg.pinv(Hpp, rcond=1e-12) @ Hpr
        scale = None
    rep = analyse_information(H, labels, units, scale=scale)
    rep.findings = findings + rep.findings
    rep.poses = tuple(problem.variables[k].name for k in rest_keys if problem.variables[k].kind == "pose")
    return rep


def _quantity(value: float, unit: str) -> str:
    """A sigma in the unit people read: arc seconds for angles, millimetres for lengths."""
    return quantity_text(value, unit)


def analyse_with_priors(problem, evaluated, system=None) -> ObservabilityReport:
    """Full analysis, plus 'prior-only' findings for parameters that only their priors determine."""
    rep = analyse(problem, evaluated, system=system)
    has_param_priors = any(f.name == "parameter priors" and len(f) for f, _, _ in evaluated)
    if not has_param_priors or not rep.ok:
        return rep
    data = analyse(problem, evaluated, exclude_parameter_priors=True)
    with_prior = {v.labels[i] for v in problem.variables if v.params is not None
                  for i, n in enumerate(v.params.names) if v.mask[i] and isinstance(v.params.states[n], Prior)}
    for f in data.findings:
        if f.kind in ("undetermined", "unobserved"):
            f.kind = "prior-only"
            f.message = _describe("prior-only", f.parameters, f.units, f.coefficients, f.eigenvalue, None)
            rep.findings.append(f)
    if data.ok and data.sigmas is not None and rep.sigmas is not None:
        # determined by the data, but so poorly that the prior does the work
        for lab, unit, s_data, s_all in zip(rep.labels, _units_of(problem, rep.labels), data.sigmas, rep.sigmas):
            if np.isfinite(s_data) and s_data > PRIOR_DOMINATED * s_all:
                own = lab in with_prior
                whose = "its prior" if own else f"the priors on {', '.join(sorted(with_prior)[:3])}" + (
                    ", ..." if len(with_prior) > 3 else "")
                rep.findings.append(Finding(
                    "prior-dominated", [lab], [1.0], [unit],
                    f"{lab} is determined mainly by {whose}: without {'it' if own else 'them'} the data give a "
                    f"sigma of {_quantity(s_data, unit)}, {s_data / s_all:.0f} times the {_quantity(s_all, unit)} "
                    f"with {'it' if own else 'them'}.", 0.0, float(s_data)))
    return rep


def _units_of(problem, labels) -> list[str]:
    out = []
    for lab in labels:
        name, _, _ = lab.rpartition(".")
        v = problem.by_name[name]
        out.append(v.units[v.labels.index(lab)])
    return out


# ----- estimable functions of the instrument parameters -------------------------------------------------
def information_matrix(problem, evaluated=None, *, exclude_parameter_priors: bool = False):
    """Information matrix (n, n) of the estimated instrument parameters (every variable but the points; the
    points eliminated, a Schur complement by GTSAM), with their labels and units: ``(H, labels, units)``.
    With :func:`scaled_null_space` and :func:`estimable` it answers whether a *function* of parameters is
    determined when the parameters themselves are not (document 002's h + c_y)."""
    evaluated = evaluated if evaluated is not None else problem.evaluate(jacobians=True, robust=False)
    if exclude_parameter_priors:
        evaluated = [e for e in evaluated if e[0].name != "parameter priors"]
    gfg = problem.linear_graph(evaluated)
    seen = {int(k) for _, lin, _ in evaluated for idx, J in lin.slots if J is not None for k in np.asarray(idx)}
    rest = [v for v in problem.variables if v.kind != "point" and v.dim > 0]
    # a variable no factor touches (the mount without images) has no row or column in GTSAM's Hessian: its
    # information is zero
    in_graph = [v for v in rest if v.key in seen]
    points = [v for v in problem.variables if v.kind == "point" and v.dim > 0]
    order = gtsam.Ordering()
    for v in in_graph:
        order.push_back(v.key)
    if points:
        po = gtsam.Ordering()
        for v in points:
            po.push_back(v.key)
        from theograph.graph import gtsam_errors

        with gtsam_errors(problem, "eliminating the points for the information matrix"):
            _, remaining = gfg.eliminatePartialMultifrontal(po)
        H_seen, _ = remaining.hessian(order)
    else:
        H_seen, _ = gfg.hessian(order)
    labels, units, pos = [], [], []
    for v in rest:
        if v.key in seen:
            pos += list(range(len(labels), len(labels) + v.dim))
        labels += list(v.estimated_labels())
        units += [u for u, m in zip(v.units, v.mask) if m]
    H = np.zeros((len(labels), len(labels)))
    H[np.ix_(pos, pos)] = H_seen
    return H, labels, units


def scaled_null_space(H):
    """Null space on the unit-diagonal scale: (scales s (n,), null vectors (n, k) of ``s H s``, eigenvalues).

    A parameter nothing depends on has a zero diagonal; its scale is 1, its row zero, so it is a null
    vector too."""
    d = np.diag(H).copy()
    s = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    Hs = H * s[:, None] * s[None, :]
    ev, V = np.linalg.eigh(0.5 * (Hs + Hs.T))
    return s, V[:, ev < NULL_TOL], ev


def estimable(rows, s, V0, tol=1e-6) -> np.ndarray:
    """(R,) bool: linear functions ``rows`` (R, n) of the parameters are estimable (orthogonal to the null
    space) -- judged on the unit-diagonal scale."""
    if V0.shape[1] == 0:
        return np.ones(rows.shape[0], bool)
    rs = rows * s[None, :]
    norm = np.linalg.norm(rs, axis=1)
    proj = np.linalg.norm(rs @ V0, axis=1)
    return (norm > 0) & (proj <= tol * np.maximum(norm, 1e-300))
