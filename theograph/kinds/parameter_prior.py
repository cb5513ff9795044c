"""Kind ``parameter-prior``: parameters estimated by an earlier adjustment, as a prior with their covariance.

The entry's ``file`` is a result file (``theograph calibrate --out``), e.g. a laboratory calibration of a
camera with a collimator.  ``map`` names, for each variable of this project that takes the prior, the
variable of the result it comes from (``map = {C1 = "C1"}``; a mount is ``"STATION/CAMERA"``); without it,
every camera of the result that this project has by the same name.  ``parameters`` restricts the prior to
some parameters (default: all the result estimated).  The covariance is the result's joint covariance of
these parameters (correlations between variables included) where the file holds it, else its blocks per
variable; ``scaled = true`` multiplies it by the result's variance factor, ``inflate`` multiplies the sigmas
(a lens that may have moved between lab and field).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.errors import FileFormatError, InputError
from theograph.factors.priors import JointParameterPrior
from theograph.kinds.base import ObservationKind, Observations, Option, Ref, ResidualSpec


@dataclass
class ParameterPriorObservations(Observations):
    """``entries`` (k,) (variable, parameter) pairs in this project's names; ``mean`` (k,) internal units;
    ``cov`` (k, k); ``source`` the result file; ``joint``: whether the covariance has the cross terms."""

    kind: ClassVar[str] = "parameter-prior"
    entries: list[tuple[str, str]]
    mean: np.ndarray
    cov: np.ndarray
    joint: bool = True

    def __len__(self) -> int:
        return 1

    def labels(self) -> list[str]:
        return [self.name]

    @property
    def variables(self) -> list[str]:
        return list(dict.fromkeys(v for v, _ in self.entries))


class ParameterPriorKind(ObservationKind):
    name = "parameter-prior"
    aliases = ("prior",)
    title = "parameters of an earlier result file (a lab calibration) as a prior with their full covariance"
    constrains = "the named stations', mounts' and cameras' parameters, as well as the earlier result knew them"
    reads_csv = False
    options = (
        Option("map", "table", "this project's variable -> the result's variable (default: cameras by name)"),
        Option("parameters", "list", "the parameters to carry over (default: all the result estimated)"),
        Option("scaled", "bool", "multiply the covariance by the result's variance factor", default=False),
        Option("inflate", "number", "multiply the sigmas by this factor", default=1.0, positive=True),
    )
    residuals = ResidualSpec("priors", "internal", ("",), "estimated minus prior parameter, one row per parameter")
    roles = ("calibration",)
    table_class = ParameterPriorObservations

    def read(self, source):
        from theograph.results import load_calibration

        path = str(source.file)
        try:
            cal = load_calibration(source.file)
        except FileFormatError:
            raise
        except (OSError, ValueError, KeyError) as exc:
            raise FileFormatError(f"cannot read the result file: {exc}", path=path) from None
        opt = source.options
        mapping = opt["map"]
        if mapping is None:
            mapping = {c: c for c in cal.cameras}
        for k, v in mapping.items():
            if not isinstance(v, str):
                raise source.entry_error(f"map: expected the result's variable name for {k!r}, got {v!r}", "map")
        params = _estimated(cal)
        if opt["parameters"] is not None:
            from theograph.files.toml import suggestion

            known = sorted({n for names in params.values() for n in names})
            for n in opt["parameters"]:
                if n not in known:
                    raise source.entry_error(f"parameters: the result estimated no parameter {n!r}"
                                             f"{suggestion(n, known)}", "parameters")
        entries, labels = [], []
        for mine, theirs in mapping.items():
            if theirs not in params:
                raise source.entry_error(f"map: the result {path} has no estimated variable {theirs!r} (it has "
                                         f"{', '.join(params) or 'none'})", "map")
            names = params[theirs]
            if opt["parameters"] is not None:
                missing = [n for n in opt["parameters"] if n not in names and _known(cal, theirs, n)]
                if missing and len(mapping) == 1:
                    raise source.entry_error(f"the result did not estimate {', '.join(missing)} of {theirs!r} (it "
                                             f"estimated {', '.join(names)})", "parameters")
                names = [n for n in names if n in opt["parameters"]]
            entries += [(mine, n) for n in names]
            labels += [f"{theirs}.{n}" for n in names]
        if not entries:
            raise source.entry_error("no parameters to carry over", "parameters" if opt["parameters"] else "map")
        mean = np.array([_value(cal, lab) for lab in labels])
        cov, joint = _covariance(cal, labels)
        bad = [lab for lab, var in zip(labels, np.diag(cov)) if not (np.isfinite(var) and var > 0)]
        if bad:
            raise FileFormatError(f"the result did not determine {', '.join(bad)}; it cannot be a prior for them",
                                  path=path)
        if opt["scaled"]:
            if cal.variance_factor is None:
                raise source.entry_error(f"scaled = true, but {path} has no variance factor", "scaled")
            cov = cov * cal.variance_factor
        cov = cov * float(opt["inflate"] or 1.0) ** 2
        return ParameterPriorObservations(path, source.name, source.role, [0], source.robust, entries, mean, cov,
                                          joint)

    def references(self, obs):
        return [Ref("variable", "variable", obs.variables, "map")]

    def check(self, obs, project):
        sets = {**{n: s.params for n, s in project.stations.items()}, **{n: c.params for n, c in project.cameras.items()},
                **{f"{s}/{c}": m for s, st in project.stations.items() for c, m in st.mounts.items()}}
        for v in obs.variables:
            if v not in sets:
                from theograph.files.toml import suggestion

                raise obs.entry_error(f"map: {v!r} is no station, mount or camera of this project{suggestion(v, sets)} "
                            "(map = {PROJECT_NAME = \"RESULT_NAME\"})", "map")
        for v, n in obs.entries:
            ps = sets[v]
            if n not in ps.names or not ps.estimated_mask[ps.index(n)]:
                raise obs.entry_error(f"the prior is on {v}.{n}, which this project holds fixed; free it (free = "
                            f"[..., \"{n}\"] in its table) or leave it out of 'parameters'", "parameters")

    def families(self, obs, ctx):
        missing = [v for v in obs.variables if v not in ctx.problem.by_name]
        if missing:
            raise InputError(f"the prior {obs.name!r} is on {', '.join(missing)}, which no observation of this "
                             "project uses")
        return [JointParameterPrior(obs.entries, obs.mean, obs.cov, name=obs.name)]


def _estimated(cal) -> dict[str, list[str]]:
    """Variable -> names of its parameters with a covariance in the result."""
    out = {}
    for var, (labels, _) in cal.covariance.items():
        out[var] = [lab.rpartition(".")[2] for lab in labels]
    return out


def _known(cal, var, name) -> bool:
    for table in (cal.cameras, cal.stations):
        if var in table:
            return name in table[var].names
    return var in cal.mounts and name in cal.mounts[var][2].names


def _value(cal, label: str) -> float:
    var, _, name = label.rpartition(".")
    if var in cal.cameras:
        return float(cal.cameras[var][name])
    if var in cal.stations:
        return float(cal.stations[var][name])
    return float(cal.mounts[var][2][name])


def _covariance(cal, labels) -> tuple[np.ndarray, bool]:
    if cal.joint_covariance is not None:
        jl, jm = cal.joint_covariance
        pos = {lab: i for i, lab in enumerate(jl)}
        if all(lab in pos for lab in labels):
            idx = [pos[lab] for lab in labels]
            return jm[np.ix_(idx, idx)], True
    k = len(labels)
    cov = np.zeros((k, k))
    for var, (vl, vm) in cal.covariance.items():
        pos = {lab: i for i, lab in enumerate(vl)}
        rows = [(r, pos[lab]) for r, lab in enumerate(labels) if lab in pos]
        for r, i in rows:
            for s, j in rows:
                cov[r, s] = vm[i, j]
    return cov, False


KIND = ParameterPriorKind()
