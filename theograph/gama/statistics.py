"""The observation tests of a Gama adjustment, one row per Gama observation row, in Gama's terms.

:func:`theograph.statistics.observation_statistics` tests theograph's residual rows, which are in the world
frame (x east, y north) and in m / rad.  Each of them feeds exactly one Gama row (a direction, a distance,
one component of a vector or of observed coordinates, ...) through the signed, scaled permutation
:attr:`~theograph.gama.build.ObservationRows.to_gama`; here every row is labelled with its Gama observation
(kind, ends, component in Gama's axes, file line) and its residual, w, tau and MDB are given in Gama's
units (mm, cc) and sign (adjusted - observed in Gama's axes and angle sense).

Rows that the other observations hardly check (redundancy number below
:data:`theograph.results.MIN_REDUNDANCY`) are not tested: no blunder of a detectable size moves their w.
With few degrees of freedom Pope's tau cannot reject at all: ``|tau| <= sqrt(dof)`` always (``w^2`` is at
most ``v^T P v = dof s0^2``), and the critical value approaches that bound.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from theograph.gama.build import ANGULAR, GamaAdjustment, observation_label
from theograph.gama.text import kind_text

TAU_BOUND_SHARE = 0.99  # critical tau at or above this share of sqrt(dof): the tau test cannot reject


@dataclass
class RowTest:
    """One Gama observation row.  ``observation``: its ends (:func:`~theograph.gama.build.observation_label`);
    ``kind`` Gama's ('direction', 's-distance', 'z-angle', 'dh', 'vector', 'coordinates', ...) with
    ``component`` 'x'/'y'/'z' (Gama's axes) for vectors and coordinates; ``line`` in the file; ``unit`` 'mm'
    or 'cc' of ``residual`` (adjusted - observed) and ``mdb``; ``redundancy`` in [0, 1]; ``tested`` False
    below the minimum redundancy, and then ``w`` and ``tau`` are NaN; ``flagged_w``/``flagged_tau`` beyond
    their critical values."""

    observation: str
    kind: str
    component: str | None
    line: int
    unit: str
    residual: float
    redundancy: float
    tested: bool
    w: float
    tau: float
    mdb: float
    flagged_w: bool = False
    flagged_tau: bool = False

    @property
    def kind_text(self) -> str:
        return kind_text(self.kind, self.component)


@dataclass
class ObservationTests:
    """Baarda's w (a-priori sigmas) and Pope's tau (s0) of every row, in the file's order.  ``critical_tau``
    is infinite with fewer than 2 degrees of freedom; ``tau_max = sqrt(dof)`` bounds every ``|tau|``."""

    alpha: float
    critical_w: float
    critical_tau: float
    dof: int
    min_redundancy: float
    rows: list = field(default_factory=list)

    @property
    def tau_max(self) -> float:
        return math.sqrt(self.dof)

    @property
    def tau_can_reject(self) -> bool:
        return self.critical_tau < TAU_BOUND_SHARE * self.tau_max

    @property
    def not_tested(self) -> int:
        return sum(not r.tested for r in self.rows)

    def flagged(self, test: str = "w") -> list:
        return [r for r in self.rows if (r.flagged_w if test == "w" else r.flagged_tau)]

    def to_dict(self) -> dict:
        return {"alpha": self.alpha, "critical_w": self.critical_w, "critical_tau": self.critical_tau,
                "tau_max": self.tau_max, "tau_can_reject": self.tau_can_reject, "min_redundancy": self.min_redundancy,
                "flagged_w": len(self.flagged("w")), "flagged_tau": len(self.flagged("tau")),
                "not_tested": self.not_tested, "rows": [asdict(r) for r in self.rows]}


def _gama_rows(adj: GamaAdjustment) -> dict:
    """(index of the family, flattened residual row) -> (Gama observation, Gama component, factor world row ->
    Gama row in Gama units)."""
    index = {id(f): k for k, f in enumerate(adj.gp.problem.families)}  # the result's are copies, in order
    out = {}
    for orow in adj.gp.rows:
        o = orow.obs
        comps = list(o.value) if o.kind == "coordinates" else list("xyz") if o.kind == "vector" else [None]
        for gi, comp in enumerate(comps):
            (k,) = np.flatnonzero(orow.to_gama[gi])  # a signed, scaled permutation: one world row
            out[(index[id(orow.family)], int(orow.rows[k]))] = (o, comp, float(orow.to_gama[gi, k]))
    return out


def _clean_redundancy(r: float) -> float:
    """Rounding noise around 0 and 1 (e.g. -2.2e-16 for a row nothing else checks) is shown as 0 / 1."""
    return min(max(r, 0.0), 1.0) if -1e-6 < r < 1.0 + 1e-6 else r


def observation_tests(adj: GamaAdjustment, alpha: float = 0.001) -> ObservationTests | None:
    """The tests of every Gama observation row (see the module docstring); None without redundancy or where
    they cannot be computed."""
    from theograph.errors import TheographError
    from theograph.results import MIN_REDUNDANCY
    from theograph.statistics import observation_statistics

    if adj.dof <= 0:
        return None
    try:
        st = observation_statistics(adj.result, alpha=alpha)
    except (TheographError, np.linalg.LinAlgError):
        return None
    gama = _gama_rows(adj)
    first: dict = {}
    rows = []
    for i in range(len(st)):
        fi = int(st.family_index[i])
        flat = i - first.setdefault(fi, i)  # the statistics list each family's rows in flattened order
        o, comp, f = gama[(fi, flat)]
        red = _clean_redundancy(float(st.redundancy[i]))
        tested = bool(red >= MIN_REDUNDANCY and math.isfinite(st.w[i]))
        sign = math.copysign(1.0, f)  # Gama's axes and angle sense may reverse the world row
        w = sign * float(st.w[i]) if tested else math.nan
        tau = sign * float(st.tau[i]) if tested else math.nan
        rows.append(RowTest(observation_label(o), o.kind, comp, o.line, "cc" if o.kind in ANGULAR else "mm",
                            f * float(st.residual[i]), red, tested, w, tau, abs(f) * float(st.mdb[i]),
                            flagged_w=tested and abs(w) > st.critical_w,
                            flagged_tau=tested and abs(tau) > st.critical_tau))
    rows.sort(key=lambda r: (r.line, "xyz".find(r.component or "x")))  # the file's order
    return ObservationTests(alpha, float(st.critical_w), float(st.critical_tau), int(st.dof), MIN_REDUNDANCY, rows)
