"""CSV tables of a result: parameter estimates, point coordinates with covariances, residuals.

The tables are made from a result *dictionary* (schema ``theograph.result/2``: from
:func:`theograph.results.result_to_dict` or :func:`theograph.results.read_result`), so they can be written
right after a solve or later from a saved result file.  The JSON file stays the complete record; these are
for spreadsheets and quick looks.

- ``estimates.csv``: one row per station/camera parameter: value and sigma in internal units (``unit``)
  and in a unit for people (``display_unit``: deg for the orientation, arcsec for other angles, mm for
  lengths' sigmas);
- ``points.csv``: coordinates (m, local frame), sigmas and covariance entries; with a frame and a CRS
  also the coordinates in that CRS;
- ``poses.csv`` (with free images): one row per free image: its camera, projection centre, omega, phi, kappa
  and their sigmas, in the columns ``[poses]`` reads (docs/project-format.md 3.8);
- ``residuals.csv``: one row per observation: raw residual components (px, arcsec, m), whitened ones,
  the norm of the whitened residual, the robust weight.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from theograph.files.writer import write_csv
from theograph.units import arcsec_from_rad, deg_from_rad, mm_from_m

ESTIMATE_COLUMNS = ["variable", "kind", "parameter", "state", "unit", "value", "sigma", "display_unit",
                    "display_value", "display_sigma"]


def _display(name: str, unit: str, value: float, sigma):
    if unit == "rad":
        if name == "orientation":  # an azimuth: shown in [0, 360)
            return "deg", float(deg_from_rad(value)) % 360.0, None if sigma is None else float(deg_from_rad(sigma))
        return "arcsec", float(arcsec_from_rad(value)), None if sigma is None else float(arcsec_from_rad(sigma))
    if unit == "m":
        return "m", value, sigma
    return unit, value, sigma


def estimate_rows(result: dict) -> list[list]:
    rows = []
    for kind, section in (("station", "stations"), ("mount", "mounts"), ("camera", "cameras")):
        for var, entry in result.get(section, {}).items():
            for name, p in entry.get("parameters", {}).items():
                sigma = p.get("sigma")
                if p.get("state") == "fixed":
                    sigma = 0.0
                du, dv, ds = _display(name, p["unit"], p["value"], sigma)
                rows.append([var, kind, name, p.get("state", ""), p["unit"], p["value"], sigma, du, dv, ds])
    for var, name, unit, value, sigma in vector_estimates(result):
        du, dv, ds = _display(name, unit, value, sigma)
        rows.append([var, "vector", name, "free", unit, value, sigma, du, dv, ds])
    return rows


def vector_estimates(result: dict) -> list[tuple]:
    """(variable, component, unit, value, sigma or None) of the result's vector variables (a direction set's
    orientation is ``ori:STATION:SET``, component ``orientation``, rad)."""
    out = []
    cov = result.get("covariance") or {}
    for var, entry in (result.get("vectors") or {}).items():
        if entry.get("kind") != "vector":
            continue
        block = cov.get(var) or {}
        labels = list(block.get("labels") or [])
        units = entry.get("units") or [""] * len(entry["labels"])
        for label, unit, value in zip(entry["labels"], units, entry["values"]):
            sigma = None
            if label in labels:
                i = labels.index(label)
                var_i = block["matrix"][i][i]
                sigma = None if var_i is None else float(var_i) ** 0.5
            out.append((var, label.rpartition(".")[2], unit or "", float(value), sigma))
    return out


def write_estimates_csv(result: dict, path) -> Path:
    return write_csv(path, ESTIMATE_COLUMNS, estimate_rows(result),
                     "Parameter estimates: value and a-priori sigma (scale by sigma0 for a-posteriori); "
                     "undetermined sigmas are empty")


def write_points_csv(result: dict, path, frame=None, crs: str | None = None) -> Path:
    """Points of ``result``; with a :class:`theograph.geodesy.LocalFrame` and a ``crs`` also
    ``x_crs, y_crs, z_crs`` (CRS units, longitude/easting first) and metric sigmas along the CRS axes."""
    header = ["point", "fixed", "x_m", "y_m", "z_m", "sigma_x_m", "sigma_y_m", "sigma_z_m",
              "cov_xy_m2", "cov_xz_m2", "cov_yz_m2"]
    names = list(result.get("points", {}))
    xyz = np.array([result["points"][n]["xyz_m"] for n in names], float).reshape(-1, 3)
    covs = np.array([result["points"][n].get("cov_m2") or np.zeros((3, 3)) for n in names], float).reshape(-1, 3, 3)
    covs = np.where(np.isfinite(covs), covs, np.nan)
    extra = None
    if frame is not None and crs is not None and names:
        header += ["x_crs", "y_crs", "z_crs", "sigma_x_crs_m", "sigma_y_crs_m", "sigma_z_crs_m"]
        c_crs = frame.crs_from_local(xyz, crs)
        ok = np.all(np.isfinite(covs.reshape(len(names), -1)), axis=1)
        cov_crs = np.full_like(covs, np.nan)
        if np.any(ok):
            cov_crs[ok] = frame.cov_crs_from_local(xyz[ok], covs[ok], crs, cov_units="metric")
        extra = (c_crs, cov_crs)
    rows = []
    for i, n in enumerate(names):
        p = result["points"][n]
        c = covs[i]
        has_cov = p.get("cov_m2") is not None
        row = [n, "true" if p.get("fixed") else "false", *map(float, xyz[i])]
        row += ([_f(math.sqrt(c[k, k]) if c[k, k] >= 0 else math.nan) for k in range(3)] if has_cov else [None] * 3)
        row += [_f(c[0, 1]), _f(c[0, 2]), _f(c[1, 2])] if has_cov else [None] * 3
        if extra is not None:
            row += list(map(float, extra[0][i]))
            cc = extra[1][i]
            row += [_f(math.sqrt(cc[k, k])) if has_cov and np.isfinite(cc[k, k]) else None for k in range(3)]
        rows.append(row)
    note = ("Points in the local frame (m), a-priori sigmas and covariances (scale by sigma0^2 for a-posteriori)"
            + (f"; *_crs in {crs}" if extra is not None else ""))
    return write_csv(path, header, rows, note)


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None


POSE_COLUMNS = ["image", "camera", "state", "x_m", "y_m", "z_m", "omega_deg", "phi_deg", "kappa_deg",
                "sigma_x_mm", "sigma_y_mm", "sigma_z_mm", "sigma_omega_arcsec", "sigma_phi_arcsec", "sigma_kappa_arcsec"]


def pose_rows(result: dict) -> list[list]:
    """Rows of :data:`POSE_COLUMNS` of the result's free images: a held pose has the state ``fixed`` and no
    sigmas; a sigma the result does not have (undetermined, no covariance) is empty."""
    rows = []
    for image, entry in (result.get("poses") or {}).items():
        par = entry["parameters"]
        angles = entry.get("omega_phi_kappa") or {}
        fixed = all(p.get("state") == "fixed" for p in par.values())
        sig = [None if fixed or par[k].get("sigma") is None else float(mm_from_m(par[k]["sigma"]))
               for k in ("x", "y", "z")]
        sig += [None if fixed or (angles.get(k) or {}).get("sigma") is None
                else float(arcsec_from_rad(angles[k]["sigma"])) for k in ("omega", "phi", "kappa")]
        rows.append([image, entry.get("camera", ""), "fixed" if fixed else "",
                     *(float(par[k]["value"]) for k in ("x", "y", "z")), *map(float, entry["omega_phi_kappa_deg"]),
                     *sig])
    return rows


def write_poses_csv(result: dict, path) -> Path:
    return write_csv(path, POSE_COLUMNS, pose_rows(result),
                     "Free images' poses: projection centre (local frame) and omega, phi, kappa of R_world_photo "
                     "(docs/conventions.md), a-priori sigmas (scale by sigma0 for a-posteriori).\n"
                     "As a project's [poses] table the rows with sigmas are priors (only for new observations: "
                     "with the same images they count twice); without the sigma_ columns they are starting values")


RESIDUAL_COLUMNS = ["family", "group", "observation", "unit", "r1", "r2", "r3", "w1", "w2", "w3", "w_norm",
                    "weight", "redundancy1", "redundancy2", "redundancy3", "w_test1", "w_test2", "w_test3",
                    "mdb1", "mdb2", "mdb3"]
_TESTS = ("redundancy", "w_test", "mdb")  # per component, where calibrate computed them (else empty)


def _three(a, i) -> list:
    """Row ``i`` of an (M, m) array as 3 cells (None beyond m, and for NaN)."""
    vals = [None if v is None or not math.isfinite(float(v)) else float(v) for v in list(a[i])[:3]]
    return vals + [None] * (3 - len(vals))


def _residual_unit(unit: str) -> tuple[str, float]:
    """The unit residuals are written in, and the factor from ``unit``: rad as arcsec, the rest as they are."""
    return ("arcsec", float(arcsec_from_rad(1.0))) if unit == "rad" else (unit, 1.0)


def residual_rows(result: dict) -> list[list]:
    """Rows of :data:`RESIDUAL_COLUMNS`: one per observation of up to three components of one unit; an
    observation of more components, or of a family whose components have units of their own ('internal':
    parameter priors), has one row per component, labelled ``observation.component``."""
    rows = []
    for fam in result.get("residuals", []):
        M = len(fam["labels"])
        raw = np.asarray(fam["raw"], float).reshape(M, -1)
        wh = np.asarray(fam["whitened"], float).reshape(M, -1)
        m = raw.shape[1]
        tests = {}
        for k in _TESTS:
            v = fam.get(k)
            tests[k] = (np.asarray([[np.nan if x is None else x for x in (row if isinstance(row, list) else [row])]
                                    for row in v], float).reshape(M, -1) if v is not None else None)
        norm = np.linalg.norm(wh, axis=1)
        units = fam.get("row_units")
        if units is None and m <= 3:
            unit, scale = _residual_unit(fam["unit"])
            for i, lab in enumerate(fam["labels"]):
                extra = []
                for k in _TESTS:
                    t = tests[k]
                    extra += [None] * 3 if t is None else _three(t * scale if k == "mdb" else t, i)
                rows.append([fam["family"], fam["group"], lab, unit, *_three(raw * scale, i), *_three(wh, i),
                             float(norm[i]), float(fam["weights"][i]), *extra])
            continue
        comps = fam.get("components") or [str(c + 1) for c in range(m)]
        units = units or [fam["unit"]] * (M * m)
        for i, lab in enumerate(fam["labels"]):
            for c in range(m):
                unit, scale = _residual_unit(units[i * m + c])
                extra = []
                for k in _TESTS:
                    t = tests[k]
                    v = None if t is None or not math.isfinite(t[i, c]) else float(t[i, c] * (scale if k == "mdb" else 1.0))
                    extra += [v, None, None]
                cells = [None if not math.isfinite(x) else float(x) for x in (raw[i, c] * scale, wh[i, c])]
                name = f"{lab}.{comps[c]}" if m > 1 else lab
                rows.append([fam["family"], fam["group"], name, unit, cells[0], None, None, cells[1], None, None,
                             float(norm[i]), float(fam["weights"][i]), *extra])
    return rows


def write_residuals_csv(result: dict, path) -> Path:
    return write_csv(path, RESIDUAL_COLUMNS, residual_rows(result),
                     "Residuals (predicted - observed): r* in 'unit', w* whitened (dimensionless); redundancy*, "
                     "w_test* (Baarda, a-priori sigma) and mdb* (in 'unit') where calibrate computed them")


def write_tables(result: dict, directory, frame=None, crs: str | None = None, prefix: str = "",
                 which=("estimates", "points", "poses", "residuals")) -> list[Path]:
    """Tables into ``directory``: ``{prefix}estimates.csv``, ``{prefix}points.csv``, ``{prefix}poses.csv``,
    ``{prefix}residuals.csv`` (those in ``which`` that the result has)."""
    d = Path(directory)
    out = []
    if "estimates" in which and (result.get("stations") or result.get("mounts") or result.get("cameras")):
        out.append(write_estimates_csv(result, d / f"{prefix}estimates.csv"))
    if "points" in which and result.get("points"):
        out.append(write_points_csv(result, d / f"{prefix}points.csv", frame, crs))
    if "poses" in which and result.get("poses"):
        out.append(write_poses_csv(result, d / f"{prefix}poses.csv"))
    if "residuals" in which:
        out.append(write_residuals_csv(result, d / f"{prefix}residuals.csv"))
    return out
