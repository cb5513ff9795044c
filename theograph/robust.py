"""Robust kernels for iteratively re-weighted least squares, per observation group, with a residual scale.

Each kernel acts on the norm ``s`` of an observation's whitened residual (in a-priori sigma units) divided
by the kernel's ``scale``: with ``u = s / scale``, the cost is ``scale**2 rho0(u)`` (``s**2 / 2`` near zero,
like least squares) and the weight ``rho'(s) / s = w0(u)`` scales the observation's rows.  The threshold
``k`` is therefore in units of the scale.

The scale comes from the data by default (``scaling = "estimated"``): per observation group (a family's
``group``) it is the median of the residual norms over the median of the norm of an m-dimensional standard
normal vector (:func:`norm_median`: 0.6745 for m = 1, the 1.4826 MAD factor; sqrt(2 ln 2) = 1.1774 for the
Rayleigh-distributed norm of an isotropic 2-D pixel residual), times ``sqrt(n / (n - u))`` for the average
redundancy (least-squares residuals are smaller than the errors).  The solver re-estimates it after every
accepted step of its robust phase (:func:`rescale`).  Below :data:`MIN_SCALE_OBSERVATIONS` observations
the median is too uncertain to replace the a-priori sigmas, and the a-priori scale (1) is used, as it is
with ``scaling = "a-priori"``.  :func:`robust_groups` says per group which scale was used, its value, and
how many observations were down-weighted, with a warning when more than :data:`WARN_FRACTION` were.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from theograph.errors import InputError

ESTIMATED, A_PRIORI = "estimated", "a-priori"
SCALINGS = (ESTIMATED, A_PRIORI)
#: An observation counts as down-weighted when its weight is below this.
DOWNWEIGHTED = 0.5
#: More than this share of a group's observations down-weighted is warned about.
WARN_FRACTION = 0.10
#: Fewest observations of a group for which the scale is estimated: the median's relative standard error
#: is about 1.17 / sqrt(n) for 1-D residuals (0.72 / sqrt(n) for 2-D norms), 26 % (16 %) at 20.
MIN_SCALE_OBSERVATIONS = 20
#: Floor of an estimated scale (a-priori sigma units): residuals of exact data are all equally good.
MIN_SCALE = 1e-6
#: A re-estimated scale that moved by less than this (relative) has settled.
SCALE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class RobustKernel:
    """A kernel with threshold ``k`` (in units of ``scale``); ``scaling`` 'estimated' (the scale from the
    data, see the module docstring) or 'a-priori' (scale 1: the a-priori sigmas); ``scale`` the residual
    scale in a-priori sigma units, set by the solver."""

    k: float
    scaling: str = ESTIMATED
    scale: float = 1.0
    name = ""

    def __post_init__(self):
        if not (np.isfinite(self.k) and self.k > 0):
            raise InputError(f"robust kernel threshold must be positive, got {self.k!r}")
        if self.scaling not in SCALINGS:
            raise InputError(f"robust scaling must be one of {', '.join(SCALINGS)}, got {self.scaling!r}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise InputError(f"robust scale must be positive, got {self.scale!r}")

    def rho(self, s: np.ndarray) -> np.ndarray:
        return self.scale**2 * self._rho(np.abs(s) / self.scale)

    def weight(self, s: np.ndarray) -> np.ndarray:
        return self._weight(np.abs(s) / self.scale)

    def with_scale(self, scale: float) -> RobustKernel:
        return dataclasses.replace(self, scale=float(scale))

    def _rho(self, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _weight(self, u: np.ndarray) -> np.ndarray:
        raise NotImplementedError


@dataclass(frozen=True)
class Huber(RobustKernel):
    k: float = 1.345
    name = "huber"

    def _rho(self, u):
        return np.where(u <= self.k, 0.5 * u * u, self.k * u - 0.5 * self.k**2)

    def _weight(self, u):
        return np.where(u <= self.k, 1.0, self.k / np.maximum(u, 1e-300))


@dataclass(frozen=True)
class Cauchy(RobustKernel):
    k: float = 2.3849
    name = "cauchy"

    def _rho(self, u):
        return 0.5 * self.k**2 * np.log1p((u / self.k) ** 2)

    def _weight(self, u):
        return 1.0 / (1.0 + (u / self.k) ** 2)


@dataclass(frozen=True)
class Tukey(RobustKernel):
    k: float = 4.6851
    name = "tukey"

    def _rho(self, u):
        v = np.minimum((u / self.k) ** 2, 1.0)
        return self.k**2 / 6.0 * (1.0 - (1.0 - v) ** 3)

    def _weight(self, u):
        v = (u / self.k) ** 2
        return np.where(v < 1.0, (1.0 - v) ** 2, 0.0)


KERNELS = {"huber": Huber, "cauchy": Cauchy, "tukey": Tukey}


def kernel(name: str, k: float | None = None, scaling: str | None = None) -> RobustKernel:
    """A kernel by name ('huber', 'cauchy', 'tukey'), with its usual 95 %-efficiency threshold by default;
    ``scaling`` 'estimated' (default) or 'a-priori'."""
    try:
        cls = KERNELS[name.lower()]
    except KeyError:
        raise InputError(f"unknown robust kernel {name!r}; expected one of {sorted(KERNELS)}") from None
    kw = {} if scaling is None else {"scaling": scaling}
    return cls(**kw) if k is None else cls(float(k), **kw)


# ----- the scale ------------------------------------------------------------------------------------
@lru_cache(maxsize=16)
def norm_median(m: int) -> float:
    """Median of the norm of an ``m``-dimensional standard normal vector, sqrt of chi-square's median:
    0.67449 for m = 1 (its inverse is the MAD factor 1.4826), sqrt(2 ln 2) = 1.17741 for m = 2 (the
    Rayleigh distribution of an isotropic 2-D residual's norm)."""
    from theograph.distributions import chi2_quantile

    return float(np.sqrt(chi2_quantile(0.5, int(m))))


def _robust_groups(evaluated) -> dict[tuple[str, str], list[int]]:
    """Indices into ``evaluated`` of the robust families, by (group, scaling): the families of one group
    that ask for the estimated scale share it."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, (fam, _, _) in enumerate(evaluated):
        if fam.robust is not None:
            groups.setdefault((fam.group, fam.robust.scaling), []).append(i)
    return groups


def _group_scale(evaluated, idx, dof_factor: float) -> tuple[float, str]:
    """(scale, note) of one group: the estimate, or 1 with a note saying why the a-priori scale is used."""
    if evaluated[idx[0]][0].robust.scaling == A_PRIORI:
        return 1.0, ""
    norms = [np.linalg.norm(evaluated[i][1].residual, axis=1) / norm_median(evaluated[i][1].residual.shape[1])
             for i in idx]
    u = np.concatenate(norms)
    if u.size < MIN_SCALE_OBSERVATIONS:
        return 1.0, (f"{u.size} observations, fewer than {MIN_SCALE_OBSERVATIONS}: too few to estimate the "
                     f"scale, the a-priori sigmas are used")
    if not np.isfinite(dof_factor):
        return 1.0, "no redundancy: the scale cannot be estimated, the a-priori sigmas are used"
    return max(float(np.median(u)) * dof_factor, MIN_SCALE), ""


def _dof_factor(n_rows: int, n_unknowns: int) -> float:
    """sqrt(n / (n - u)) over all residual rows: the least-squares residuals' average shrinkage."""
    r = n_rows - n_unknowns
    return float(np.sqrt(n_rows / r)) if r > 0 else float("inf")


def reset_scales(problem) -> None:
    """Every robust kernel of ``problem`` back at the a-priori scale (1), as a solve starts."""
    for fam in problem.families:
        if fam.robust is not None and fam.robust.scale != 1.0:
            fam.robust = fam.robust.with_scale(1.0)


def rescale(evaluated, n_rows: int, n_unknowns: int) -> tuple[list, float]:
    """Re-estimate every robust group's scale from the residuals of ``evaluated`` (an evaluation of a
    problem's families at the current values, with ``n_rows`` residual rows in all for ``n_unknowns``),
    put it on the families' kernels, and return the evaluation with the new weights and the largest
    relative change of a scale."""
    groups = _robust_groups(evaluated)
    if not groups:
        return evaluated, 0.0
    dof = _dof_factor(n_rows, n_unknowns)
    out = list(evaluated)
    moved = 0.0
    for idx in groups.values():
        scale, _ = _group_scale(evaluated, idx, dof)
        for i in idx:
            fam, lin, _ = evaluated[i]
            moved = max(moved, abs(scale / fam.robust.scale - 1.0))
            fam.robust = fam.robust.with_scale(scale)
            out[i] = (fam, lin, fam.robust.weight(np.linalg.norm(lin.residual, axis=1)))
    return out, moved


# ----- what the result says ---------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustGroup:
    """How the robust kernel treated one observation group at the solution.

    ``kernel`` the kernels' names with their thresholds (in units of the scale); ``scaling`` the scale that
    was used, 'estimated' (from the residuals) or 'a-priori'; ``scale`` its value in a-priori sigma units
    (the estimated noise over the a-priori sigma); ``n_observations``; ``n_downweighted`` those with a
    weight below :data:`DOWNWEIGHTED`; ``note`` why the a-priori scale was used where the estimate was asked
    for ('' otherwise)."""

    group: str
    kernel: str
    scaling: str
    scale: float
    n_observations: int
    n_downweighted: int
    note: str = ""

    @property
    def fraction(self) -> float:
        return self.n_downweighted / self.n_observations if self.n_observations else 0.0

    @property
    def warning(self) -> str:
        """Words when more than :data:`WARN_FRACTION` of the group is down-weighted ('' otherwise)."""
        if self.fraction <= WARN_FRACTION:
            return ""
        return (f"robust group {self.group!r}: {self.n_downweighted} of {self.n_observations} observations "
                f"({100 * self.fraction:.0f} %) are down-weighted (weight < {DOWNWEIGHTED:g}), more than "
                f"{100 * WARN_FRACTION:.0f} %: that many are rarely blunders. The model may not fit the data "
                f"(a parameter held that should be free, a wrong lens or encoder model), and the kernel may be "
                f"rejecting the observations that show it; compare with the least-squares residuals before "
                f"trusting this solution.")

    def text(self) -> str:
        how = (f"scale {self.scale:.4g} x the a-priori sigmas, estimated from the residuals"
               if self.scaling == ESTIMATED else "scale of the a-priori sigmas")
        line = (f"{self.group}: {self.kernel}, {how}; {self.n_downweighted} of {self.n_observations} "
                f"observations down-weighted (weight < {DOWNWEIGHTED:g})")
        return line + (f" ({self.note})" if self.note else "")

    def to_dict(self) -> dict:
        return {"group": self.group, "kernel": self.kernel, "scaling": self.scaling, "scale": self.scale,
                "n_observations": self.n_observations, "n_downweighted": self.n_downweighted,
                "downweighted_below": DOWNWEIGHTED, "note": self.note, "text": self.text(), "warning": self.warning}


def robust_groups(evaluated, n_rows: int, n_unknowns: int) -> tuple[RobustGroup, ...]:
    """Per robust group of ``evaluated`` (the solution's evaluation, robust weights included, ``n_rows``
    residual rows for ``n_unknowns``): the scale its kernels use and how many observations they
    down-weighted."""
    groups = _robust_groups(evaluated)
    if not groups:
        return ()
    dof = _dof_factor(n_rows, n_unknowns)
    out = []
    for (g, _), idx in groups.items():
        kern = [evaluated[i][0].robust for i in idx]
        w = np.concatenate([evaluated[i][2] for i in idx])
        _, note = _group_scale(evaluated, idx, dof)
        scaling = ESTIMATED if kern[0].scaling == ESTIMATED and not note else A_PRIORI
        names = ", ".join(dict.fromkeys(f"{q.name} (k = {q.k:g})" for q in kern))
        out.append(RobustGroup(g, names, scaling, float(kern[0].scale), int(w.size),
                               int(np.count_nonzero(w < DOWNWEIGHTED)), note))
    return tuple(out)
