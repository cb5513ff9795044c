"""Reading helpers shared by the kinds whose rows are pointings of a station (images, sightings, poles)."""

from __future__ import annotations

import math

import numpy as np

from theograph.files.csvfile import CsvTable
from theograph.files.ranges import check_column, checked_values, sigma_quantity
from theograph.units import deg_from_rad

FACES = {"left": "left", "l": "left", "i": "left", "1": "left", "fl": "left",
         "right": "right", "r": "right", "ii": "right", "2": "right", "fr": "right"}


def faces(table: CsvTable, e_rad: np.ndarray, what: str) -> list[str]:
    """Face of each row from the 'face' column (checked against the elevation reading) or the reading."""
    from_reading = ["left" if math.cos(e) >= 0 else "right" for e in e_rad]
    if not table.has("face"):
        return from_reading
    cells = table.cells("face")
    out = []
    for r, (guess, e) in enumerate(zip(from_reading, e_rad)):
        text = cells[r]
        if text == "":
            out.append(guess)
            continue
        face = FACES.get(text.lower())
        if face is None:
            raise table.error(f"expected 'left' or 'right' (or L/R, I/II), got {text!r}", r, "face")
        if face != guess:
            raise table.error(
                f"face {text!r} does not match the {what} reading {float(deg_from_rad(e)):.4f} deg (face left has the "
                f"elevation in (-90, 90) deg, face right its supplement); check the column units", r, "face")
        out.append(face)
    return out


def sigmas(table: CsvTable, slot: str, default: float | None, what: str, file_key: str) -> np.ndarray:
    """A sigma column (N,) in internal units, its empty cells (or a missing column) taking the entry's
    ``default``; an error naming ``file_key`` when neither gives one."""
    if table.has(slot):
        v = table.values(slot, required=default is None, default=default, positive=True)
        check_column(table, slot, v, sigma_quantity(table.matched[slot].unit))
        return v
    if default is None:
        raise table.error(f"no {what}: add a column {file_key!r} or a default in the project file",
                          column=file_key)
    return np.full(len(table), float(default))


def readings(table: CsvTable, a: str = "a", e: str = "e") -> tuple[np.ndarray, np.ndarray]:
    """The encoder readings A, E (N,) rad of columns ``a`` and ``e``, inside their plausible ranges."""
    return checked_values(table, a, "reading"), checked_values(table, e, "elevation_reading")


def pixels(table: CsvTable, *slots: str, required: bool = True) -> np.ndarray:
    """(N, len(slots)) px of the pixel columns ``slots`` (NaN for empty cells when not ``required``), inside
    the plausible range of a pixel coordinate."""
    return np.column_stack([checked_values(table, s, "pixel", required=required) for s in slots])


def check_pixel_sigma_columns(table: CsvTable) -> None:
    """'sigma_px' or the pair 'sigma_u_px', 'sigma_v_px', not both, not half the pair."""
    if table.has("sigma") and (table.has("sigma_u") or table.has("sigma_v")):
        raise table.error("give either 'sigma_px' or 'sigma_u_px' and 'sigma_v_px', not both", column="sigma_px")
    if table.has("sigma_u") != table.has("sigma_v"):
        raise table.error("'sigma_u_px' and 'sigma_v_px' come together", column="sigma_u_px")


def pixel_sigmas(table: CsvTable, default: float | None) -> np.ndarray:
    """(N, 2) px from 'sigma_px' or the pair 'sigma_u_px', 'sigma_v_px' (or the entry's ``sigma_px``)."""
    check_pixel_sigma_columns(table)
    if table.has("sigma_u"):
        return np.column_stack([sigmas(table, "sigma_u", default, "pixel sigma", "sigma_u_px"),
                                sigmas(table, "sigma_v", default, "pixel sigma", "sigma_v_px")])
    s = sigmas(table, "sigma", default, "pixel sigma", "sigma_px")
    return np.column_stack([s, s])


def resolve_cameras(obs, project, rows=None, *, column: str = "camera") -> None:
    """Fill in the camera of each row (``obs.camera``, None where the file names none; ``rows``, default
    all) from its station when the station carries one camera, and check that the station carries the named
    one."""
    for r in range(len(obs)) if rows is None else rows:
        s, cam = obs.station[r], obs.camera[r]
        st = project.stations[s]
        if cam is None:
            if not st.mounts:
                raise obs.error(f"station {s!r} has images but no camera; add camera = \"...\" to "
                                f"[stations.{s}] in the project file", int(r), "station")
            if st.camera is None:
                raise obs.error(f"station {s!r} carries the cameras {', '.join(st.cameras)}: name the camera of "
                                "each image in a 'camera' column", int(r), column)
            obs.camera[r] = st.camera
        elif cam not in st.mounts:
            raise obs.error(f"station {s!r} carries no camera {cam!r} (it carries {', '.join(st.cameras) or 'none'})",
                            int(r), column)


def check_sensor(obs, project, rows=None) -> None:
    """Pixels on the sensor of each row's camera (where the project gives its size)."""
    for r in range(len(obs)) if rows is None else rows:
        cam = project.cameras[obs.camera[r]]
        for k, size, col in ((0, cam.width_px, "u"), (1, cam.height_px, "v")):
            if size is not None and not (-0.5 <= obs.uv_px[r, k] <= size - 0.5):
                raise obs.error(f"{float(obs.uv_px[r, k]):g} px is outside the sensor of camera {cam.name!r} "
                                f"(0 .. {size - 1} px)", r, col)


def check_one_pointing(obs, keys, what: str = "image") -> None:
    """All rows with the same key (station, camera, image) were taken at one pointing: readings agree."""
    first: dict[tuple, int] = {}
    for r, key in enumerate(keys):
        r0 = first.setdefault(key, r)
        da, de = abs(obs.a_rad[r] - obs.a_rad[r0]), abs(obs.e_rad[r] - obs.e_rad[r0])
        if r0 != r and (da > 1e-9 or de > 1e-9):
            raise obs.error(f"{what} {key[-1]!r} of station {key[0]!r} has other readings here than on line "
                            f"{obs.lines[r0]}; one {what} has one pointing", r, "a" if da > 1e-9 else "e")


def check_unique(obs, keys, describe) -> None:
    seen: dict[tuple, int] = {}
    for r, key in enumerate(keys):
        if key in seen:
            raise obs.error(f"{describe(key)} (first on line {obs.lines[seen[key]]})", r, "point")
        seen[key] = r


# ----------------------------------------------------------------------------- values with sigmas
def value_sigmas(table: CsvTable, default: float | None, quantity: str, slot: str = "sigma") -> np.ndarray:
    """A kind's one sigma column (N,) in internal units, empty cells and a missing column taking the entry's
    ``default``; without either an error naming the column to add."""
    unit = "arcsec" if quantity == "angle" else "m"
    return sigmas(table, slot, default, "standard deviation", f"{slot}_{unit}")


_AXES = ("x", "y", "z")


def covariance_columns(components=_AXES, what: str = "coordinate"):
    """Columns sigma_<c>_<length> per component, sigma_<length> for all, cov_<cc>_<length>2 (upper triangle)."""
    from theograph.files.csvfile import Column

    cols = [Column(f"sigma_{c}", "length", (f"sigma_{c}",), doc=f"sigma of {what} {c}") for c in components]
    cols.append(Column("sigma", "length", ("sigma",), doc=f"sigma of every {what} component"))
    for i, a in enumerate(components):
        for b in components[i:]:
            cols.append(Column(f"cov_{a}{b}", "area", (f"cov_{a}{b}",), doc=f"covariance {a}{b} (instead of sigmas)"))
    return cols


def covariances(table: CsvTable, components, default_sigma: float | None) -> np.ndarray:
    """(N, k, k) covariances m^2 of the ``components`` from the columns of :func:`covariance_columns` (or
    the entry's sigma); every row's must be positive definite."""
    k = len(components)
    n = len(table)
    sig_cols = [f"sigma_{c}" for c in components]
    pairs = [(i, j) for i in range(k) for j in range(i, k)]
    cov_cols = [f"cov_{components[i]}{components[j]}" for i, j in pairs]
    has_sig = [table.has(c) for c in sig_cols]
    has_cov = [table.has(c) for c in cov_cols]
    if sum([any(has_sig), any(has_cov), table.has("sigma")]) > 1:
        raise table.error("give one of: sigma_<length>, the per-axis sigma_x/y/z, or the covariance columns "
                          "cov_xx ... (not several)", column=table.column_name(
                              next(c for c, h in zip(sig_cols + cov_cols, has_sig + has_cov) if h)))
    cov = np.zeros((n, k, k))
    if any(has_sig):
        if not all(has_sig):
            missing = [f"{c}_m" for c, h in zip(sig_cols, has_sig) if not h]
            raise table.error(f"the per-axis sigmas come together; missing {', '.join(missing)}", column=missing[0])
        s = np.column_stack([checked_values(table, c, "sigma_length", positive=True) for c in sig_cols])
        cov[:, np.arange(k), np.arange(k)] = s**2
        return cov
    if any(has_cov):
        if not all(has_cov):
            missing = [f"{c}_m2" for c, h in zip(cov_cols, has_cov) if not h]
            raise table.error(f"the covariance needs all {len(cov_cols)} columns; missing {', '.join(missing)}",
                              column=missing[0])
        for (i, j), c in zip(pairs, cov_cols):
            cov[:, i, j] = cov[:, j, i] = table.values(c)
        for r in range(n):
            if np.min(np.linalg.eigvalsh(cov[r])) <= 0:
                raise table.error(f"the covariance {cov[r].tolist()} m^2 is not positive definite", r,
                                  table.column_name(cov_cols[0]))
        return cov
    s = value_sigmas(table, default_sigma, "length")
    cov[:, np.arange(k), np.arange(k)] = (s**2)[:, None]
    return cov


def covariance_rows(cov: np.ndarray, components=_AXES) -> tuple[list[str], list[list[float]]]:
    """Header and per-row values (m, m^2) that :func:`covariances` reads back: sigmas when every covariance is
    diagonal, else the upper triangle."""
    k = len(components)
    off = cov - cov * np.eye(k)
    if not np.any(off):
        return [f"sigma_{c}_m" for c in components], np.sqrt(cov[:, np.arange(k), np.arange(k)]).tolist()
    head, cols = [], []
    for i in range(k):
        for j in range(i, k):
            head.append(f"cov_{components[i]}{components[j]}_m2")
            cols.append(cov[:, i, j])
    return head, np.column_stack(cols).tolist()
