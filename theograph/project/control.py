"""The ``[control]`` and ``[points]`` tables of a project: surveyed points that define the frame (fixed, or
under their surveyed covariance) and approximate coordinates of unknown points (starting values only)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError
from theograph.files.csvfile import Column, read_csv
from theograph.files.ranges import check_column, checked_values


@dataclass
class ControlPoints:
    """Surveyed points in the local frame: ``xyz_m`` (M, 3); ``cov_m2`` (M, 3, 3) (zeros where ``fixed``);
    ``fixed`` (M,) points held exactly; ``source_xyz`` (M, 3) as written in the file (``crs`` units)."""

    path: str
    names: list[str]
    xyz_m: np.ndarray
    cov_m2: np.ndarray
    fixed: np.ndarray
    lines: list[int]
    crs: str = "local"
    source_xyz: np.ndarray | None = None

    def __len__(self):
        return len(self.names)

    def index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}


@dataclass
class ApproximatePoints:
    """Approximate coordinates of tie points and targets (starting values only), local frame, m."""

    path: str
    names: list[str]
    xyz_m: np.ndarray
    lines: list[int] = field(default_factory=list)


_COV = (("xx", 0, 0), ("xy", 0, 1), ("xz", 0, 2), ("yy", 1, 1), ("yz", 1, 2), ("zz", 2, 2))


def read_control_file(path, *, crs: str = "local", frame=None, sigma_m: float | None = None,
                      cov_units: str = "metric") -> ControlPoints:
    """Columns: point, x_<length>, y_<length>, z_<length> (local frame) or x_crs, y_crs, z_crs (in the
    units of ``crs``, longitude/easting first); optional sigma_x_<length>, sigma_y_, sigma_z_ or the six
    cov_xx_<area> ... cov_zz_<area> (m2, mm2).  Rows without any sigma are fixed points."""
    t = read_csv(path)
    local = crs == "local"
    cols = [Column("point", "text", ("point",), True)]
    if local:
        cols += [Column(c, "length", (c,), True) for c in ("x", "y", "z")]
    else:
        cols += [Column(c, "number", (f"{c}_crs",), True) for c in ("x", "y", "z")]
    cols += [Column(f"sigma_{c}", "length", (f"sigma_{c}",)) for c in ("x", "y", "z")]
    cols += [Column(f"cov_{k}", "area", (f"cov_{k}",)) for k, _, _ in _COV]
    t.match(cols)
    has_sig = [t.has(f"sigma_{c}") for c in "xyz"]
    has_cov = [t.has(f"cov_{k}") for k, _, _ in _COV]
    if any(has_sig) and any(has_cov):
        raise t.error("give either sigma_x/y/z or the covariance columns cov_xx ... cov_zz, not both",
                      column="sigma_x_m" if has_sig[0] else "cov_xx_m2")
    if any(has_sig) and not all(has_sig):
        raise t.error("sigma_x, sigma_y and sigma_z come together", column="sigma_x_m")
    if any(has_cov) and not all(has_cov):
        missing = [f"cov_{k}_m2" for (k, _, _), h in zip(_COV, has_cov) if not h]
        raise t.error(f"the covariance needs all six columns; missing {', '.join(missing)}", column=missing[0])
    names = t.unique_texts("point", "point")
    xyz = np.column_stack([checked_values(t, c, "coordinate") for c in ("x", "y", "z")])
    _check_apart(t, names, xyz)
    m = len(t)
    cov = np.zeros((m, 3, 3))
    fixed = np.ones(m, bool)
    if any(has_sig):
        s = np.column_stack([t.values(f"sigma_{c}", required=False, default=sigma_m) for c in "xyz"])
        for k, c in enumerate("xyz"):
            check_column(t, f"sigma_{c}", s[:, k], "sigma_length", skip_zero=True)
        for r in range(m):
            given = np.isfinite(s[r])
            if given.any() and not given.all():
                raise t.error("give all three sigmas or none (a fixed point)", r,
                              t.column_name(f"sigma_{'xyz'[int(np.argmin(given))]}"))
            if given.all():
                if np.any(s[r] < 0):
                    raise t.error(f"sigmas must be >= 0, got {s[r].tolist()}", r, t.column_name("sigma_x"))
                fixed[r] = bool(np.all(s[r] == 0))
                cov[r] = np.diag(s[r] ** 2)
                if not fixed[r] and np.any(s[r] == 0):
                    raise t.error("a sigma of 0 fixes a coordinate; fix the point (all sigmas 0) or give "
                                  "positive sigmas", r, t.column_name("sigma_x"))
    elif any(has_cov):
        vals = {k: t.values(f"cov_{k}", required=False) for k, _, _ in _COV}
        for r in range(m):
            given = [np.isfinite(vals[k][r]) for k, _, _ in _COV]
            if any(given) and not all(given):
                raise t.error("give all six covariance cells or none (a fixed point)", r,
                              t.column_name(f"cov_{_COV[given.index(False)][0]}"))
            if all(given):
                for k, i, j in _COV:
                    cov[r, i, j] = cov[r, j, i] = vals[k][r]
                fixed[r] = not np.any(cov[r])
                if not fixed[r] and np.min(np.linalg.eigvalsh(cov[r])) <= 0:
                    raise t.error(f"the covariance {cov[r].tolist()} m^2 is not positive definite", r,
                                  t.column_name("cov_xx"))
    elif sigma_m is not None:
        cov[:] = np.eye(3) * sigma_m**2
        fixed[:] = sigma_m == 0
    source = xyz.copy()
    if not local:
        try:
            xyz = frame.local_from_crs(source, crs)
            free = ~fixed
            if np.any(free):
                cov[free] = frame.cov_local_from_crs(source[free], cov[free], crs, cov_units=cov_units)
        except InputError as exc:
            raise t.error(f"cannot transform the coordinates from {crs!r} into the local frame: {exc}") from None
    return ControlPoints(t.path, names, xyz, cov, fixed, t.lines, crs, source)


def _check_apart(t, names: list[str], xyz: np.ndarray) -> None:
    """Distinct control points at identical coordinates (M, 3) are one mark copied under two names: their
    sightings cannot be told apart, and a network of such points is singular."""
    first: dict[tuple, int] = {}
    for r, p in enumerate(map(tuple, xyz)):
        r0 = first.setdefault(p, r)
        if r0 != r:
            raise t.error(f"points {names[r0]!r} (line {t.lines[r0]}) and {names[r]!r} have the same coordinates "
                          f"{list(map(float, p))}: two marks cannot stand at one place (a copied row?)", r,
                          t.column_name("x"))


def read_approximate_file(path) -> ApproximatePoints:
    """Columns: point, x_<length>, y_<length>, z_<length> (local frame)."""
    t = read_csv(path)
    t.match([Column("point", "text", ("point",), True)] + [Column(c, "length", (c,), True) for c in "xyz"])
    xyz = np.column_stack([checked_values(t, c, "coordinate") for c in "xyz"])
    return ApproximatePoints(t.path, t.unique_texts("point", "point"), xyz, t.lines)
