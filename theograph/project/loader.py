"""Loading a project file (TOML, schema ``theograph.project/1``) and its CSV files, with validation.

Everything is checked before anything is solved: keys and their types, parameter names, units, every cell
of every CSV file, and the cross-references between them (stations of observations exist and carry a
camera, point names do not clash with stations, pixels fall on the sensor).  The first problem raises a
:class:`~theograph.errors.FileFormatError` naming the file, the line and the field, with what was
expected (and, for a misspelt key, the key that was probably meant).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from theograph.errors import FileFormatError, InputError
from theograph.model import distortion as distortion_models
from theograph.model.parameters import (
    MOUNT_NAMES,
    camera_parameters,
    mount_parameters,
    split_theodolite_camera,
    theodolite_camera_parameters,
)
from theograph.project import observations as obs
from theograph.project._toml import TomlDocument, suggestion
from theograph.project.model import SCHEMA, CameraSpec, FrameSpec, Project, SolverSpec, StationSpec
from theograph.project.params import ANGLE_KEY_UNITS, LENGTH_KEY_UNITS, number, parameter_set

TOP_KEYS = ("schema", "name", "description", "frame", "cameras", "stations", "control", "points",
            "observations", "solver")
FRAME_KEYS = ("crs", "origin", "allow_ballpark", "description")
CAMERA_KEYS = ("distortion", "width_px", "height_px", "description")
STATION_KEYS = ("camera", "cameras", "description", "crs", "position")
MOUNT_KEYS = ("description",)
CONTROL_KEYS = ("file", "crs", "cov_units") + tuple(f"sigma_{u}" for u in LENGTH_KEY_UNITS)
POINTS_KEYS = ("file",)
SOLVER_KEYS = ("method", "max_iterations", "relative_tolerance", "on_deficiency")
OBS_TYPES = ("image", "sighting", "distance")
_COMMON_OBS = ("type", "file", "name", "role", "robust")
OBS_KEYS = {
    "image": _COMMON_OBS + ("sigma_px",) + tuple(f"sigma_{w}_{u}" for w in ("a", "e") for u in ANGLE_KEY_UNITS
                                                  if u != "dms"),
    "sighting": _COMMON_OBS + tuple(f"sigma_{w}_{u}" for w in ("hz", "v") for u in ANGLE_KEY_UNITS if u != "dms")
    + tuple(f"centring_sigma_{u}" for u in LENGTH_KEY_UNITS),
    "distance": _COMMON_OBS + tuple(f"sigma_{u}" for u in LENGTH_KEY_UNITS) + ("sigma_ppm",),
}
ROBUST_KERNELS = ("huber", "cauchy", "tukey")


# ----------------------------------------------------------------------------------- small checkers
def _check_keys(doc: TomlDocument, table: dict, allowed, path: tuple) -> None:
    for key in table:
        if key not in allowed:
            raise doc.error(f"unknown key {key!r}{suggestion(key, allowed)}", path + (key,))


def _table(doc: TomlDocument, parent: dict, key: str, path: tuple, required: bool = False) -> dict | None:
    value = parent.get(key)
    if value is None:
        if required:
            raise doc.error(f"missing table [{'.'.join(str(p) for p in path + (key,))}]", path + (key,))
        return None
    if not isinstance(value, dict):
        raise doc.error(f"expected a table, got {value!r}", path + (key,))
    return value


def _string(doc, table, key, path, default=None, choices=None) -> str | None:
    value = table.get(key, default)
    if value is None:
        return None
    if not isinstance(value, str):
        raise doc.error(f"expected text, got {value!r}", path + (key,))
    if choices is not None and value not in choices:
        hint = suggestion(value, choices)
        raise doc.error(f"expected one of {', '.join(repr(c) for c in choices)}, got {value!r}"
                        f"{hint if hint.startswith('; did') else ''}", path + (key,))
    return value


def _int(doc, table, key, path, default=None, minimum=1) -> int | None:
    value = table.get(key, default)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise doc.error(f"expected a whole number >= {minimum}, got {value!r}", path + (key,))
    return value


def _unit_value(doc, table, prefix: str, units, path, *, positive=False, what="value") -> float | None:
    """The one key ``<prefix>_<unit>`` present in ``table`` -> internal units (None when absent)."""
    found = [(f"{prefix}_{u}", u) for u in units if f"{prefix}_{u}" in table]
    if not found:
        return None
    if len(found) > 1:
        raise doc.error(f"{what} given twice: {', '.join(k for k, _ in found)}", path + (found[1][0],))
    key, unit = found[0]
    v = number(doc, table[key], path + (key,), unit)
    if positive and v <= 0:
        raise doc.error(f"expected a positive {what}, got {table[key]!r}", path + (key,))
    if v < 0:
        raise doc.error(f"expected a {what} >= 0, got {table[key]!r}", path + (key,))
    return v


def _file(doc: TomlDocument, table: dict, path: tuple, base: Path) -> Path:
    name = _string(doc, table, "file", path)
    if name is None:
        raise doc.error("missing key 'file' (a CSV file, relative to the project file)", path)
    p = Path(name)
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise doc.error(f"the file {str(p)!r} does not exist", path + ("file",))
    return p


def _robust(doc, table, path):
    value = table.get("robust")
    if value is None:
        return None
    if isinstance(value, str):
        kernel, k = value, None
    elif isinstance(value, dict):
        _check_keys(doc, value, ("kernel", "k"), path + ("robust",))
        kernel = _string(doc, value, "kernel", path + ("robust",))
        k = value.get("k")
        if k is not None and (isinstance(k, bool) or not isinstance(k, (int, float)) or k <= 0):
            raise doc.error(f"expected a positive number, got {k!r}", path + ("robust", "k"))
    else:
        raise doc.error(f"expected a kernel name or {{kernel = .., k = ..}}, got {value!r}", path + ("robust",))
    if kernel not in ROBUST_KERNELS:
        raise doc.error(f"unknown robust kernel {kernel!r}; expected one of {', '.join(ROBUST_KERNELS)}",
                        path + ("robust",))
    return (kernel, None if k is None else float(k))


# ----------------------------------------------------------------------------------- sections
def _frame(doc, data) -> FrameSpec | None:
    t = _table(doc, data, "frame", ())
    if t is None:
        return None
    path = ("frame",)
    _check_keys(doc, t, FRAME_KEYS, path)
    crs = _string(doc, t, "crs", path)
    if crs is None:
        raise doc.error("missing key 'crs' (e.g. \"EPSG:4326\")", path)
    origin = t.get("origin")
    if (not isinstance(origin, list) or len(origin) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)):
        raise doc.error(f"expected 3 numbers in the units of {crs!r} (longitude/easting first), got {origin!r}",
                        path + ("origin",))
    ballpark = t.get("allow_ballpark", False)
    if not isinstance(ballpark, bool):
        raise doc.error(f"expected true or false, got {ballpark!r}", path + ("allow_ballpark",))
    try:
        frame = local_frame(tuple(float(v) for v in origin), crs, ballpark)
    except InputError as exc:
        raise doc.error(str(exc), path + ("crs",)) from None
    return FrameSpec(crs, tuple(float(v) for v in origin), ballpark, frame)


_FRAMES: dict = {}


def local_frame(origin: tuple, crs: str, allow_ballpark: bool = False):
    """A :class:`theograph.geodesy.LocalFrame`, shared between loads of the same frame: it caches its
    pyproj transformers, which take a noticeable time to build."""
    from theograph.geodesy import LocalFrame

    key = (origin, crs, allow_ballpark)
    frame = _FRAMES.get(key)
    if frame is None:
        if len(_FRAMES) > 16:
            _FRAMES.clear()
        frame = _FRAMES[key] = LocalFrame(origin, crs, allow_ballpark=allow_ballpark)
    return frame


def _cameras(doc, data) -> dict[str, CameraSpec]:
    t = _table(doc, data, "cameras", ()) or {}
    out = {}
    for name, c in t.items():
        path = ("cameras", name)
        if not isinstance(c, dict):
            raise doc.error(f"expected a table [cameras.{name}], got {c!r}", path)
        distortion = _string(doc, c, "distortion", path, "brown", tuple(distortion_models.MODELS))
        base = camera_parameters(None, distortion)
        ps = parameter_set(doc, c, path, base, CAMERA_KEYS,
                           f" (the {distortion!r} distortion model has {', '.join(base.names[4:]) or 'no coefficients'})")
        if ps["focal_px"] <= 0:
            raise doc.error(f"camera {name!r} needs a positive 'focal_px', got {ps['focal_px']!r}", path + ("focal_px",))
        w, h = _int(doc, c, "width_px", path), _int(doc, c, "height_px", path)
        if w is not None and "cx_px" not in c:
            ps["cx_px"] = (w - 1) / 2.0
        if h is not None and "cy_px" not in c:
            ps["cy_px"] = (h - 1) / 2.0
        out[name] = CameraSpec(name, ps, distortion, w, h, _string(doc, c, "description", path, "") or "")
    return out


def _stations(doc, data, cameras, frame) -> dict:
    t = _table(doc, data, "stations", (), required=True)
    if not t:
        raise doc.error("no stations: add a table [stations.NAME]", ("stations",))
    out = {}
    for name, s in t.items():
        path = ("stations", name)
        if not isinstance(s, dict):
            raise doc.error(f"expected a table [stations.{name}], got {s!r}", path)
        if name in cameras:
            raise doc.error(f"the name {name!r} is used by a camera too; stations and cameras need distinct names",
                            path)
        if "/" in name:
            raise doc.error(f"a station name may not contain '/' (it names the mounts 'STATION/CAMERA'), got "
                            f"{name!r}", path)
        camera = _string(doc, s, "camera", path)
        if camera is not None and camera not in cameras:
            raise doc.error(f"unknown camera {camera!r}{suggestion(camera, cameras)}", path + ("camera",))
        several = _table(doc, s, "cameras", path)
        if camera is not None and several is not None:
            raise doc.error("give either camera = \"NAME\" (its mount in this table) or [stations."
                            f"{name}.cameras.NAME] tables (one per camera), not both", path + ("cameras",))
        # the station's own parameters, and (with one camera) that camera's mount, share the station table
        ps = parameter_set(doc, s, path, theodolite_camera_parameters(), STATION_KEYS)
        station, mount = split_theodolite_camera(ps)
        mounts = {}
        if camera is not None:
            mounts[camera] = mount
        else:
            given = [n for n in MOUNT_NAMES if any(k == n or k.startswith(n + "_") for k in s)
                     or n in _state_names(s)]
            if given:
                raise doc.error(f"{given[0]!r} is a camera mount parameter, but station {name!r} names no camera; "
                                f"add camera = \"...\" or give it in [stations.{name}.cameras.CAMERA]",
                                path + (given[0],))
            for cam_name, mt in (several or {}).items():
                mpath = path + ("cameras", cam_name)
                if cam_name not in cameras:
                    raise doc.error(f"unknown camera {cam_name!r}{suggestion(cam_name, cameras)}", mpath)
                if not isinstance(mt, dict):
                    raise doc.error(f"expected a table [stations.{name}.cameras.{cam_name}], got {mt!r}", mpath)
                mounts[cam_name] = parameter_set(doc, mt, mpath, mount_parameters(), MOUNT_KEYS)
        if "position" in s or "crs" in s:
            crs = _string(doc, s, "crs", path)
            pos = s.get("position")
            if crs is None or pos is None:
                raise doc.error("'position' and 'crs' come together (the station's rotation centre in that CRS)",
                                path + ("position" if pos is None else "crs",))
            if any(k in s for k in ("x_m", "y_m", "z_m")):
                raise doc.error("give either x_m/y_m/z_m or position + crs, not both", path + ("position",))
            if frame is None:
                raise doc.error("a position in a CRS needs a [frame] (crs and origin)", path + ("crs",))
            if (not isinstance(pos, list) or len(pos) != 3
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos)):
                raise doc.error(f"expected 3 numbers in the units of {crs!r}, got {pos!r}", path + ("position",))
            try:
                xyz = frame.frame.local_from_crs(np.array(pos, float), crs)
            except InputError as exc:
                raise doc.error(str(exc), path + ("crs",)) from None
            for k, v in zip("xyz", xyz):
                station[k] = float(v)
        out[name] = StationSpec(name, station, mounts, _string(doc, s, "description", path, "") or "")
    return out


def _state_names(table: dict) -> set[str]:
    out = set()
    for key in ("free", "fixed"):
        v = table.get(key, [])
        out.update([v] if isinstance(v, str) else [n for n in v if isinstance(n, str)] if isinstance(v, list) else [])
    if isinstance(table.get("prior"), dict):
        out.update(table["prior"])
    return out


def _control(doc, data, base, frame):
    t = _table(doc, data, "control", ())
    if t is None:
        return None
    path = ("control",)
    _check_keys(doc, t, CONTROL_KEYS, path)
    file = _file(doc, t, path, base)
    crs = _string(doc, t, "crs", path, "local")
    cov_units = _string(doc, t, "cov_units", path, "metric", ("metric", "native"))
    if crs != "local" and frame is None:
        raise doc.error(f"control coordinates in {crs!r} need a [frame] (crs and origin) to reach the local frame",
                        path + ("crs",))
    sigma = _unit_value(doc, t, "sigma", LENGTH_KEY_UNITS, path, what="sigma")
    return obs.read_control_file(file, crs=crs, frame=frame.frame if frame else None, sigma_m=sigma,
                                 cov_units=cov_units)


def _observations(doc, data, base):
    entries = data.get("observations", [])
    if not isinstance(entries, list):
        raise doc.error("expected [[observations]] entries (an array of tables)", ("observations",))
    out = []
    names = set()
    for i, e in enumerate(entries):
        path = ("observations", i)
        if not isinstance(e, dict):
            raise doc.error(f"expected a table, got {e!r}", path)
        kind = _string(doc, e, "type", path, None, OBS_TYPES)
        if kind is None:
            raise doc.error(f"missing key 'type' ({', '.join(OBS_TYPES)})", path)
        _check_keys(doc, e, OBS_KEYS[kind], path)
        file = _file(doc, e, path, base)
        name = _string(doc, e, "name", path, file.stem)
        if name in names:
            raise doc.error(f"two observation entries are named {name!r}; give each a distinct 'name'",
                            path + ("name",))
        names.add(name)
        role = _string(doc, e, "role", path, "calibration", obs.ROLES)
        robust = _robust(doc, e, path)
        angle_units = [u for u in ANGLE_KEY_UNITS if u != "dms"]
        if kind == "image":
            sig = e.get("sigma_px")
            if sig is not None:
                sig = number(doc, sig, path + ("sigma_px",), "px")
                if sig <= 0:
                    raise doc.error(f"expected a positive sigma, got {e['sigma_px']!r}", path + ("sigma_px",))
            sa = _unit_value(doc, e, "sigma_a", angle_units, path, positive=True, what="sigma")
            se = _unit_value(doc, e, "sigma_e", angle_units, path, positive=True, what="sigma")
            if (sa is None) != (se is None):
                raise doc.error("reading sigmas come in pairs: sigma_a_<unit> and sigma_e_<unit>",
                                path + ("sigma_a_arcsec" if sa is None else "sigma_e_arcsec",))
            out.append(obs.read_image_file(file, name=name, role=role, sigma_px=sig,
                                           reading_sigma_rad=None if sa is None else (sa, se), robust=robust))
        elif kind == "sighting":
            sa = _unit_value(doc, e, "sigma_hz", angle_units, path, positive=True, what="sigma")
            se = _unit_value(doc, e, "sigma_v", angle_units, path, positive=True, what="sigma")
            cs = _unit_value(doc, e, "centring_sigma", LENGTH_KEY_UNITS, path, what="sigma") or 0.0
            out.append(obs.read_sighting_file(file, name=name, role=role, sigma_hz_rad=sa, sigma_v_rad=se,
                                              centring_sigma_m=cs, robust=robust))
        else:
            s = _unit_value(doc, e, "sigma", LENGTH_KEY_UNITS, path, what="sigma")
            ppm = e.get("sigma_ppm", 0.0)
            if isinstance(ppm, bool) or not isinstance(ppm, (int, float)) or ppm < 0:
                raise doc.error(f"expected a number >= 0, got {ppm!r}", path + ("sigma_ppm",))
            out.append(obs.read_distance_file(file, name=name, role=role, sigma_m=s, sigma_ppm=float(ppm),
                                              robust=robust))
    return out


def _solver(doc, data) -> SolverSpec:
    t = _table(doc, data, "solver", ())
    if t is None:
        return SolverSpec()
    path = ("solver",)
    _check_keys(doc, t, SOLVER_KEYS, path)
    spec = SolverSpec()
    spec.method = _string(doc, t, "method", path, spec.method, ("lm", "gn"))
    spec.max_iterations = _int(doc, t, "max_iterations", path, spec.max_iterations)
    spec.on_deficiency = _string(doc, t, "on_deficiency", path, spec.on_deficiency, ("raise", "report"))
    tol = t.get("relative_tolerance", spec.relative_tolerance)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 < tol < 1:
        raise doc.error(f"expected a number between 0 and 1, got {tol!r}", path + ("relative_tolerance",))
    spec.relative_tolerance = float(tol)
    return spec


# ----------------------------------------------------------------------------------- cross-checks
def _cross_check(project: Project) -> None:
    reserved = {**{n: "station" for n in project.stations}, **{n: "camera" for n in project.cameras}}
    if project.control is not None:
        c = project.control
        for r, n in enumerate(c.names):
            if n in reserved:
                raise FileFormatError(f"point name {n!r} is also a {reserved[n]} name; rename one", path=c.path,
                                      line=c.lines[r], field="point")
    for o in project.observations:
        field_of = {"image": "station", "sighting": "station", "distance": "station"}[o.kind]
        for r, (s, p) in enumerate(zip(o.station, o.point)):
            st = project.stations.get(s)
            if st is None:
                raise FileFormatError(f"unknown station {s!r}{suggestion(s, project.stations)}", path=o.path,
                                      line=o.lines[r], field=field_of)
            if p in reserved:
                raise FileFormatError(f"point name {p!r} is also a {reserved[p]} name; rename one", path=o.path,
                                      line=o.lines[r], field="point")
            if o.kind == "image":
                cam = o.camera[r]
                if cam is None:
                    if not st.mounts:
                        raise FileFormatError(f"station {s!r} has images but no camera; add camera = \"...\" to "
                                              f"[stations.{s}] in the project file", path=o.path, line=o.lines[r],
                                              field="station")
                    if st.camera is None:
                        raise FileFormatError(f"station {s!r} carries the cameras {', '.join(st.cameras)}: name the "
                                              f"camera of each image in a 'camera' column", path=o.path,
                                              line=o.lines[r], field="camera")
                    o.camera[r] = st.camera
                elif cam not in st.mounts:
                    raise FileFormatError(f"station {s!r} carries no camera {cam!r} (it carries "
                                          f"{', '.join(st.cameras) or 'none'})", path=o.path, line=o.lines[r],
                                          field="camera")
        if o.kind == "image":
            _check_sensor(project, o)
            seen: dict[tuple, int] = {}
            for r, key in enumerate(zip(o.station, o.camera, o.image, o.point)):
                if key in seen:
                    raise FileFormatError(f"point {key[3]!r} is measured twice in image {key[2]!r} of station "
                                          f"{key[0]!r} (first on line {o.lines[seen[key]]})", path=o.path,
                                          line=o.lines[r], field="point")
                seen[key] = r
            _check_images_consistent(o)


def _check_sensor(project: Project, o) -> None:
    for r, s in enumerate(o.station):
        cam = project.cameras[o.camera[r]]
        for k, size, col in ((0, cam.width_px, "u_px"), (1, cam.height_px, "v_px")):
            if size is not None and not (-0.5 <= o.uv_px[r, k] <= size - 0.5):
                raise FileFormatError(f"{o.uv_px[r, k]!r} px is outside the sensor of camera {cam.name!r} "
                                      f"(0 .. {size - 1} px)", path=o.path, line=o.lines[r], field=col)


def _check_images_consistent(o) -> None:
    """All rows of one image were taken at one pointing: their readings must agree."""
    first: dict[tuple, int] = {}
    for r, key in enumerate(zip(o.station, o.image)):
        r0 = first.setdefault(key, r)
        if r0 != r and (abs(o.a_rad[r] - o.a_rad[r0]) > 1e-9 or abs(o.e_rad[r] - o.e_rad[r0]) > 1e-9):
            raise FileFormatError(f"image {key[1]!r} of station {key[0]!r} has other readings here than on line "
                                  f"{o.lines[r0]}; one image has one pointing", path=o.path, line=o.lines[r],
                                  field="a" if abs(o.a_rad[r] - o.a_rad[r0]) > 1e-9 else "e")


# ----------------------------------------------------------------------------------- entry point
def load_project(path) -> Project:
    """Read and validate a project file and every file it names.  Raises FileFormatError on the first
    problem; returns a :class:`~theograph.project.model.Project` in internal units."""
    path = Path(path)
    if path.is_dir():
        candidates = sorted(path.glob("*.toml"))
        if len(candidates) != 1:
            raise FileFormatError(f"is a directory with {len(candidates)} .toml files; name the project file",
                                  path=str(path))
        path = candidates[0]
    doc = TomlDocument(path)
    data = doc.data
    _check_keys(doc, data, TOP_KEYS, ())
    schema = data.get("schema")
    if schema != SCHEMA:
        raise doc.error(f"expected schema = {SCHEMA!r}, got {schema!r}", ("schema",))
    name = _string(doc, data, "name", (), path.stem)
    base = path.parent
    frame = _frame(doc, data)
    cameras = _cameras(doc, data)
    stations = _stations(doc, data, cameras, frame)
    control = _control(doc, data, base, frame)
    approx = None
    pts = _table(doc, data, "points", ())
    if pts is not None:
        _check_keys(doc, pts, POINTS_KEYS, ("points",))
        approx = obs.read_approximate_file(_file(doc, pts, ("points",), base))
    observations = _observations(doc, data, base)
    if not observations:
        raise doc.error("no observations: add [[observations]] entries (type and file)", ("observations",))
    project = Project(path, name, _string(doc, data, "description", (), "") or "", frame, cameras, stations,
                      control, approx, observations, _solver(doc, data))
    _cross_check(project)
    return project
