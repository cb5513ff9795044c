"""Two calibrations of one instrument compared: ``theograph diff A.json B.json``.

Two calibrations of the same instrument (before and after transport, in the laboratory and in the field)
differ by their errors and by what changed.  For the parameters both estimate (same station, mount or
camera variable, same name) this module gives

- each parameter's difference ``b - a`` against the sigma of the difference, ``sqrt(sigma_a^2 +
  sigma_b^2)`` (two independent solves: their covariances add);
- a chi-square test of the whole set: ``D^T (Sigma_a + Sigma_b)^-1 D`` on as many degrees of freedom as
  the summed covariance has rank, with its p-value: a small p-value says the two calibrations differ by
  more than their uncertainties explain;
- for every camera on a station in both, the difference of the world direction measured at a pixel
  (arc seconds, on the sphere) over the image at one pointing and over a grid of pointings at chosen
  pixels, in both faces (:mod:`theograph.direction_uncertainty`), with the sigma of that difference and
  their ratio ``sqrt(delta^T C^-1 delta)`` (C the two calibrations' direction covariances added): where the
  ratio is about 1 or less the difference is what the calibrations' uncertainty explains.

Covariances come as :func:`theograph.project.intersection.calibration_covariance` gets them (the file's
joint covariance, or the per-variable blocks, which is noted).  Differences are in internal units inside;
the text, JSON and HTML show angles in arc seconds, lengths in millimetres and pixels in pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from theograph.direction_uncertainty import (
    FACES,
    MapSettings,
    camera_stations,
    direction_covariance,
    direction_jacobian,
    grid_maps,
    image_size_of,
)
from theograph.errors import FileFormatError, InputError
from theograph.model.parameters import mount_name
from theograph.units import arcsec_from_rad, from_internal, wrap_pi

SCHEMA = "theograph.diff/1"
SECTIONS = (("stations", "station"), ("mounts", "mount"), ("cameras", "camera"))
DISPLAY_UNIT = {"rad": "arcsec", "m": "mm", "px": "px"}  # internal unit -> the unit shown
RANK_TOLERANCE = 1e-10  # eigenvalues of the correlation-scaled covariance below this times the largest: rank lost


LARGE_ANGLE_DEG = 1.0  # differences of angles from here on are shown in degrees


def display(value, unit: str, large: bool = True):
    """(value in the display unit, its name) of an internal ``value`` in ``unit``; with ``large`` an angle
    of a degree or more is shown in degrees."""
    shown = DISPLAY_UNIT.get(unit)
    if shown is None or value is None:
        return value, "" if unit == "1" else unit
    if unit == "rad" and large and abs(float(from_internal(value, "deg"))) >= LARGE_ANGLE_DEG:
        shown = "deg"
    return float(from_internal(value, shown)), shown


@dataclass
class ParameterDifference:
    """One common parameter: values ``a``, ``b``, their sigmas (None when a file has none), the difference
    ``b - a`` (angles wrapped to (-pi, pi]) and its sigma, internal ``unit``."""

    label: str
    unit: str
    a: float
    b: float
    sigma_a: float | None
    sigma_b: float | None

    @property
    def difference(self) -> float:
        d = self.b - self.a
        return float(wrap_pi(d)) if self.unit == "rad" else d

    @property
    def sigma(self) -> float | None:
        if self.sigma_a is None or self.sigma_b is None:
            return None
        return math.hypot(self.sigma_a, self.sigma_b)

    @property
    def ratio(self) -> float | None:
        s = self.sigma
        return abs(self.difference) / s if s else None

    def to_dict(self) -> dict:
        d, unit = display(self.difference, self.unit)
        s, sunit = display(self.sigma, self.unit, large=False)
        return {"label": self.label, "unit": unit, "a": self.a, "b": self.b, "internal_unit": self.unit,
                "difference": d, "sigma_difference": s,
                "sigma_unit": sunit, "ratio": self.ratio}


@dataclass
class CalibrationDiff:
    """What :func:`diff_calibrations` found (see the module docstring); ``maps`` is JSON-ready."""

    a: str
    b: str
    parameters: list[ParameterDifference]
    chi2: float | None
    dof: int
    p_value: float | None
    covariance: str
    maps: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def consistent(self) -> bool | None:
        """Whether the chi-square test accepts the two calibrations as equal at the 5 % level."""
        return None if self.p_value is None else self.p_value >= 0.05

    def to_dict(self) -> dict:
        return {"schema": SCHEMA, "a": self.a, "b": self.b,
                "parameters": [p.to_dict() for p in self.parameters],
                "chi2_test": {"chi2": self.chi2, "dof": self.dof, "p_value": self.p_value,
                              "consistent_at_5_percent": self.consistent, "covariance": self.covariance},
                "maps": self.maps, "notes": list(self.notes)}


def _entries(data: dict, source: str) -> dict:
    """label -> (value, sigma or None, unit, state) of every station, mount and camera parameter."""
    out = {}
    for section, _ in SECTIONS:
        for var, entry in (data.get(section) or {}).items():
            params = entry.get("parameters") if isinstance(entry, dict) else None
            if not isinstance(params, dict):
                raise FileFormatError("expected an object with 'parameters'", path=source, field=f"{section}.{var}")
            for name, p in params.items():
                try:
                    value = float(p["value"])
                except (KeyError, TypeError, ValueError):
                    raise FileFormatError("needs a numeric 'value'", path=source,
                                          field=f"{section}.{var}.parameters.{name}") from None
                s = p.get("sigma")
                out[f"{var}.{name}"] = (value, None if s is None or p.get("undetermined") else float(s),
                                        str(p.get("unit", "")), p.get("state", "free"))
    return out


def _covariance(cal, labels: list[str], notes: list[str], which: str):
    """(matrix (n, n) over ``labels``, how it was obtained); NaN rows where the covariance lacks a label."""
    from theograph.errors import TheographError
    from theograph.project.intersection import calibration_covariance

    names = list(dict.fromkeys(lab.rpartition(".")[0] for lab in labels))
    try:
        cov, how = calibration_covariance(cal, names, "joint")
    except TheographError as exc:
        cov, how = calibration_covariance(cal, names, "blocks")
        notes.append(f"{which}: no joint covariance ({exc}); its per-variable blocks are used, cross-covariances "
                     "between its stations, mounts and cameras taken as zero")
    pos = {lab: i for i, lab in enumerate(cov.labels)}
    idx = [pos.get(lab, -1) for lab in labels]
    M = np.full((len(labels), len(labels)), np.nan)
    have = np.array([i >= 0 for i in idx], bool)
    k = np.array([i for i in idx if i >= 0], int)
    M[np.ix_(have, have)] = cov.matrix[np.ix_(k, k)]
    return M, how, cov


def chi_square(d: np.ndarray, C: np.ndarray) -> tuple[float, int, bool]:
    """(d^T C^+ d, rank of C, whether C is singular) for a difference ``d`` (n,) and its covariance ``C``
    (n, n), computed on the correlation-scaled matrix (parameters of different units and sizes)."""
    s = np.sqrt(np.diag(C))
    z = d / s
    R = C / s[:, None] / s[None, :]
    w, V = np.linalg.eigh(0.5 * (R + R.T))
    keep = w > RANK_TOLERANCE * max(float(w.max()), 1e-300)
    y = V[:, keep].T @ z
    return float(np.sum(y * y / w[keep])), int(keep.sum()), bool(not keep.all())


def diff_calibrations(path_a, path_b, settings: MapSettings = MapSettings()) -> CalibrationDiff:
    """Compare the calibration result files ``path_a`` and ``path_b`` (see the module docstring).  Raises
    FileFormatError/InputError for a file that is missing or no result, and InputError when the two share
    no estimated parameter (not the same instrument)."""
    from scipy.special import gammaincc  # the chi-square survival function; scipy.stats takes seconds to import

    from theograph.project.intersection import calibration_source

    cal_a, cal_b = calibration_source(path_a), calibration_source(path_b)
    for path, cal in ((path_a, cal_a), (path_b, cal_b)):
        if isinstance(cal.data.get("intersection"), dict):
            raise InputError(f"{path} is an intersection result (written by theograph intersect or demo), not a "
                             "calibration: diff compares two calibration results (calibration.json)")
    ea, eb = _entries(cal_a.data, str(path_a)), _entries(cal_b.data, str(path_b))
    common = [lab for lab in ea if lab in eb and ea[lab][3] != "fixed" and eb[lab][3] != "fixed"]
    if not common:
        raise InputError(f"{path_a} and {path_b} have no estimated parameter in common (stations "
                         f"{', '.join(cal_a.stations) or 'none'} against {', '.join(cal_b.stations) or 'none'}, cameras "
                         f"{', '.join(cal_a.cameras) or 'none'} against {', '.join(cal_b.cameras) or 'none'}): "
                         "are they calibrations of the same instrument?")
    notes: list[str] = []
    one = [lab for lab in ea if lab in eb and lab not in common and (ea[lab][3] == "fixed") != (eb[lab][3] == "fixed")]
    if one:
        notes.append(f"{len(one)} parameter(s) estimated in one calibration and fixed in the other are not compared: "
                     f"{', '.join(one[:8])}{' ...' if len(one) > 8 else ''}")
    for lab in common:
        if ea[lab][2] != eb[lab][2]:
            raise InputError(f"{lab} is in {ea[lab][2]!r} in {path_a} but in {eb[lab][2]!r} in {path_b}")
    params = [ParameterDifference(lab, ea[lab][2], ea[lab][0], eb[lab][0], ea[lab][1], eb[lab][1]) for lab in common]
    Ca, how_a, cov_a = _covariance(cal_a, common, notes, str(path_a))
    Cb, how_b, cov_b = _covariance(cal_b, common, notes, str(path_b))
    C = Ca + Cb
    ok = np.isfinite(np.diag(C)) & (np.diag(C) > 0)
    missing = [lab for lab, k in zip(common, ok) if not k]
    if missing:
        notes.append(f"{len(missing)} common parameter(s) without a covariance in one of the files, left out of the "
                     f"chi-square test: {', '.join(missing[:8])}{' ...' if len(missing) > 8 else ''}")
    chi2, dof, p = None, 0, None
    if ok.any():
        sel = np.flatnonzero(ok)
        sub = C[np.ix_(sel, sel)]
        if np.all(np.isfinite(sub)):
            chi2, dof, singular = chi_square(np.array([params[i].difference for i in sel]), sub)
            p = float(gammaincc(0.5 * dof, 0.5 * chi2)) if dof else None
            if singular:
                notes.append(f"the summed covariance of the {sel.size} parameters is singular (rank {dof}): the test "
                             f"uses its pseudo-inverse on {dof} degrees of freedom")
        else:
            notes.append("the covariances lack cross terms between some common parameters: no chi-square test")
    else:
        notes.append("no common parameter has a covariance in both files: no chi-square test")
    how = f"a: {how_a}; b: {how_b}"
    maps = _direction_maps(cal_a, cal_b, cov_a, cov_b, settings, notes)
    return CalibrationDiff(str(path_a), str(path_b), params, chi2, dof, p, how, maps, notes)


def _image_sizes(data: dict) -> dict:
    cams = (data.get("project") or {}).get("cameras") or {}
    return {n: (c.get("width_px"), c.get("height_px")) for n, c in cams.items() if isinstance(c, dict)}


def _difference_entry(st_a, st_b, cov_a, cov_b, a, e, uv, shape) -> dict:
    """Direction difference b - a (arcsec: horizontal, up, total), the 1-sigma major axis of its
    covariance and the ratio sqrt(delta^T C^-1 delta) at readings a, e (N,) and pixels uv (N, 2)."""
    from theograph.direction_uncertainty import ellipses

    ja, jb = direction_jacobian(st_a, a, e, uv), direction_jacobian(st_b, a, e, uv)
    delta = np.einsum("nij,ni->nj", ja.basis, jb.d_world - ja.d_world)
    total = np.arccos(np.clip(np.sum(ja.d_world * jb.d_world, axis=1), -1.0, 1.0))
    C = direction_covariance(ja, cov_a) + direction_covariance(jb, cov_b)
    major, _, _ = ellipses(C)
    det = C[:, 0, 0] * C[:, 1, 1] - C[:, 0, 1] * C[:, 1, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        m2 = (C[:, 1, 1] * delta[:, 0] ** 2 - 2 * C[:, 0, 1] * delta[:, 0] * delta[:, 1]
              + C[:, 0, 0] * delta[:, 1] ** 2) / det
        ratio = np.where(det > 0, np.sqrt(np.maximum(m2, 0.0)), np.nan)

    def arr(x, digits=4):  # NaN (a singular covariance) -> null
        x = np.round(np.asarray(x, float), digits).reshape(shape)
        return np.where(np.isfinite(x), x, None).tolist()

    return {"difference_arcsec": arr(arcsec_from_rad(total)), "horizontal_arcsec": arr(arcsec_from_rad(delta[:, 0])),
            "up_arcsec": arr(arcsec_from_rad(delta[:, 1])), "sigma_major_arcsec": arr(arcsec_from_rad(major)),
            "ratio": arr(ratio, 3)}


def _direction_maps(cal_a, cal_b, cov_a, cov_b, settings: MapSettings, notes: list[str]) -> dict:
    """The direction-difference maps of every camera mount in both calibrations (JSON-ready)."""
    sa = {mount_name(s.name, s.camera_name): s for s in camera_stations(cal_a)}
    sb = {mount_name(s.name, s.camera_name): s for s in camera_stations(cal_b)}
    only = sorted(set(sa) ^ set(sb))
    if only:
        notes.append(f"camera mounts in one calibration only (no direction map): {', '.join(only)}")
    out = {}
    sizes = {**_image_sizes(cal_b.data), **_image_sizes(cal_a.data)}
    for m in [m for m in sa if m in sb]:
        st_a, st_b = sa[m], sb[m]
        if st_a.distortion != st_b.distortion:
            notes.append(f"{m}: the lens models differ ({st_a.distortion} and {st_b.distortion}); compared all the same "
                         "through the directions")
        size, assumed = image_size_of(st_a, sizes)
        if assumed:
            notes.append(f"camera {st_a.camera_name}: image size not given, assumed {size[0]:.0f} x {size[1]:.0f} px")
        image, pointings = grid_maps(st_a, size, settings, partial(_difference_entry, st_a, st_b, cov_a, cov_b))
        out[m] = {"station": st_a.name, "camera": st_a.camera_name, "image_size_px": list(size), "image": image,
                  "pointings": pointings}
    return out


def _fmt(x, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}f}"


def format_diff(d: CalibrationDiff, show: int = 60) -> str:
    """The comparison as text: the chi-square test, the parameters (largest ratio first, at most ``show``)
    and per camera the largest direction difference and ratio."""
    lines = [f"Calibration difference b - a:  a = {d.a}", f"                              b = {d.b}"]
    if d.chi2 is not None:
        verdict = ("consistent: the differences are what the two calibrations' uncertainties explain"
                   if d.consistent else "NOT consistent: the calibrations differ by more than their uncertainties")
        lines.append(f"chi-square test of {d.dof} common parameters: chi2 = {d.chi2:.2f}, p = {d.p_value:.3g} "
                     f"({verdict}, 5 % level)")
    lines.append(f"covariances: {d.covariance}")
    lines.append("")
    lines.append(f"  {'parameter':<28} {'difference':>16} {'sigma diff':>16} {'|diff|/sigma':>12}")
    order = sorted(d.parameters, key=lambda p: -(p.ratio if p.ratio is not None else -1.0))
    for p in order[:show]:
        dv, unit = display(p.difference, p.unit)
        sv, sunit = display(p.sigma, p.unit, large=False)
        u, su = (f" {x}" if x else "" for x in (unit, sunit))
        lines.append(f"  {p.label:<28} {_fmt(dv, 4 if not unit else 2) + u:>16} "
                     f"{(_fmt(sv, 4 if not unit else 2) + su) if sv is not None else 'n/a':>16} {_fmt(p.ratio, 2):>12}")
    if len(order) > show:
        lines.append(f"  ... {len(order) - show} more (--json lists all)")
    if d.maps:
        lines.append("")
        lines.append("Direction difference at a pixel (arcsec) and its ratio to the sigma of the difference:")
        for m, mp in d.maps.items():
            for what, sec in (("over the image", mp["image"]), ("over the pointings", mp["pointings"])):
                parts = []
                for face in FACES:
                    diff = np.asarray(sec[face]["difference_arcsec"], float)
                    ratio = np.asarray(sec[face]["ratio"], float)
                    parts.append(f"face {face}: up to {np.nanmax(diff):.2f}\" (ratio up to {np.nanmax(ratio):.2f})")
                lines.append(f"  {m} {what}: " + "; ".join(parts))
    for n in d.notes:
        lines.append(f"Note: {n}")
    return "\n".join(lines)
