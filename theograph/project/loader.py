"""Loading a project file (TOML, schema ``theograph.project/1``) and its CSV files, with validation.

Everything is checked before anything is solved: keys and their types, parameter names, units, every cell
of every CSV file, and the cross-references between them (stations of observations exist and carry a
camera, point names do not clash with stations, pixels fall on the sensor).  The first problem raises a
:class:`~theograph.errors.FileFormatError` naming the file, the line and the field, with what was
expected (and, for a misspelt key, the key that was probably meant).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from theograph import kinds
from theograph.errors import FileFormatError, InputError
from theograph.files.csvfile import read_csv
from theograph.files.entries import (
    LENGTH_KEY_UNITS,
    check_keys,
    integer,
    number,
    robust,
    string,
    table,
    unit_value,
)
from theograph.files.entries import file as file_path
from theograph.files.params import given_values, parameter_set, stated_parameters
from theograph.files.ranges import check_camera_size, check_value, refusal, sigma_quantity
from theograph.files.toml import TomlDocument, suggestion
from theograph.model import distortion as distortion_models
from theograph.model.parameters import (
    MOUNT_NAMES,
    camera_parameters,
    mount_parameters,
    split_theodolite_camera,
    theodolite_camera_parameters,
)
from theograph.project.control import POSE_STATES, read_approximate_file, read_control_file, read_poses_file
from theograph.project.model import SCHEMA, CameraSpec, DatumSpec, FrameSpec, Project, SolverSpec, StationSpec
from theograph.units import to_internal

TOP_KEYS = ("schema", "name", "description", "frame", "cameras", "stations", "control", "points", "poses",
            "observations", "solver", "datum")
FRAME_KEYS = ("crs", "origin", "allow_ballpark", "description")
CAMERA_KEYS = ("distortion", "width_px", "height_px", "description")
STATION_KEYS = ("camera", "cameras", "description", "crs", "position", "azimuth_counts", "elevation_counts")
SENSES = {"azimuth_counts": ("clockwise", "counterclockwise"), "elevation_counts": ("up", "down")}
MOUNT_KEYS = ("description",)
CONTROL_KEYS = ("file", "crs", "cov_units") + tuple(f"sigma_{u}" for u in LENGTH_KEY_UNITS)
POINTS_KEYS = ("file",)
POSES_KEYS = ("file", "state")
SOLVER_KEYS = ("method", "max_iterations", "relative_tolerance", "on_deficiency")
DATUM_KEYS = ("type", "points", "scale")


# ----------------------------------------------------------------------------------- sections
def _frame(doc, data) -> FrameSpec | None:
    t = table(doc, data, "frame", ())
    if t is None:
        return None
    path = ("frame",)
    check_keys(doc, t, FRAME_KEYS, path)
    crs = string(doc, t, "crs", path)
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
    check_origin(doc, crs, origin, path + ("origin",))
    try:
        frame = local_frame(tuple(float(v) for v in origin), crs, ballpark)
    except InputError as exc:
        raise doc.error(str(exc), path + ("crs",)) from None
    return FrameSpec(crs, tuple(float(v) for v in origin), ballpark, frame)


def check_origin(doc, crs: str, origin: list, path: tuple) -> None:
    """A geographic origin's longitude and latitude (deg) inside their ranges: a latitude beyond the pole
    would be folded back silently by the projection."""
    from theograph.geodesy.crs import as_crs, horizontal_is_geographic

    for k, value in enumerate(origin):
        if not math.isfinite(value):
            raise doc.error(f"expected a finite number, got {value!r}", path + (k,))
    try:
        if not horizontal_is_geographic(as_crs(crs)):
            return
    except InputError:
        return  # an unknown CRS: local_frame names it
    for k, (value, quantity) in enumerate(zip(origin, ("longitude", "latitude"))):
        why = refusal(float(to_internal(float(value), "deg")), quantity, "deg")
        if why is not None:
            raise doc.error(f"{why}: origin = {origin!r} in {crs!r} has the longitude first", path + (k,))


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
    t = table(doc, data, "cameras", ()) or {}
    out = {}
    for name, c in t.items():
        path = ("cameras", name)
        if not isinstance(c, dict):
            raise doc.error(f"expected a table [cameras.{name}], got {c!r}", path)
        distortion = string(doc, c, "distortion", path, "brown", tuple(distortion_models.MODELS))
        base = camera_parameters(None, distortion)
        ps = parameter_set(doc, c, path, base, CAMERA_KEYS,
                           f" (the {distortion!r} distortion model has {', '.join(base.names[4:]) or 'no coefficients'})")
        given = frozenset(given_values(c, base.specs))
        if ps["focal_px"] <= 0 and ("focal_px" in given or "focal_px" not in ps.estimated_names()):
            raise doc.error(f"camera {name!r} needs a positive 'focal_px', got {ps['focal_px']!r}", path + ("focal_px",))
        w, h = integer(doc, c, "width_px", path), integer(doc, c, "height_px", path)
        check_camera_size(doc, path, ps["focal_px"] if "focal_px" in given else None, w, h)
        if w is not None and "cx_px" not in c:
            ps["cx_px"] = (w - 1) / 2.0
        if h is not None and "cy_px" not in c:
            ps["cy_px"] = (h - 1) / 2.0
        out[name] = CameraSpec(name, ps, distortion, w, h, string(doc, c, "description", path, "") or "", given)
    return out


def _stations(doc, data, cameras, frame) -> dict:
    t = table(doc, data, "stations", ())
    if t is None and "cameras" in data:
        return {}  # a close-range project: only free cameras (free-image observations)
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
        camera = string(doc, s, "camera", path)
        if camera is not None and camera not in cameras:
            raise doc.error(f"unknown camera {camera!r}{suggestion(camera, cameras)}", path + ("camera",))
        several = table(doc, s, "cameras", path)
        if camera is not None and several is not None:
            raise doc.error("give either camera = \"NAME\" (its mount in this table) or [stations."
                            f"{name}.cameras.NAME] tables (one per camera), not both", path + ("cameras",))
        # the station's own parameters, and (with one camera) that camera's mount, share the station table
        base = theodolite_camera_parameters()
        ps = parameter_set(doc, s, path, base, STATION_KEYS)
        valued = given_values(s, base.specs)
        station, mount = split_theodolite_camera(ps)
        mounts = {}
        if camera is not None:
            mounts[camera] = mount
        else:
            stated = stated_parameters(s)
            given = [n for n in MOUNT_NAMES if any(k == n or k.startswith(n + "_") for k in s) or n in stated]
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
                valued |= given_values(mt, mounts[cam_name].specs)
        if "position" in s or "crs" in s:
            crs = string(doc, s, "crs", path)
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
            valued |= {"x", "y", "z"}
        senses = tuple(1.0 if string(doc, s, key, path, choices[0], choices) == choices[0] else -1.0
                       for key, choices in SENSES.items())
        out[name] = StationSpec(name, station, mounts, string(doc, s, "description", path, "") or "",
                                frozenset(stated_parameters(s)), frozenset(valued), senses,
                                any(key in s for key in SENSES))
    return out


def _control(doc, data, base, frame):
    t = table(doc, data, "control", ())
    if t is None:
        return None
    path = ("control",)
    check_keys(doc, t, CONTROL_KEYS, path)
    file = file_path(doc, t, path, base)
    crs = string(doc, t, "crs", path, "local")
    cov_units = string(doc, t, "cov_units", path, "metric", ("metric", "native"))
    if crs != "local" and frame is None:
        raise doc.error(f"control coordinates in {crs!r} need a [frame] (crs and origin) to reach the local frame",
                        path + ("crs",))
    sigma = unit_value(doc, t, "sigma", LENGTH_KEY_UNITS, path, what="sigma")
    return read_control_file(file, crs=crs, frame=frame.frame if frame else None, sigma_m=sigma,
                                 cov_units=cov_units)


def _observations(doc, data, base, frame, progress=None):
    entries = data.get("observations", [])
    if not isinstance(entries, list):
        raise doc.error("expected [[observations]] entries (an array of tables)", ("observations",))
    out = []
    names = set()
    for i, e in enumerate(entries):
        path = ("observations", i)
        if not isinstance(e, dict):
            raise doc.error(f"expected a table, got {e!r}", path)
        type_name = string(doc, e, "type", path)
        if type_name is None:
            raise doc.error(f"missing key 'type' (one of {', '.join(kinds.KINDS)}; 'theograph kinds' lists them)",
                            path)
        try:
            kind = kinds.get(type_name)
        except InputError as exc:
            raise doc.error(str(exc), path + ("type",)) from None
        check_keys(doc, e, kinds.COMMON_KEYS + kind.option_keys(), path)
        file = file_path(doc, e, path, base)
        name = string(doc, e, "name", path, file.stem)
        if name in names:
            raise doc.error(f"two observation entries are named {name!r}; give each a distinct 'name'",
                            path + ("name",))
        names.add(name)
        role = string(doc, e, "role", path, "calibration", kind.roles)
        options, given = _options(doc, e, path, kind)
        source = kinds.Source(read_csv(file) if kind.reads_csv else None, options, name, role,
                              robust(doc, e, path), file, given, doc, path, frame, progress)
        obs = kind.read(source)
        if source.table is not None:
            obs.attach_header(source.table)
        obs.attach_entry(doc, path)
        out.append(obs)
    return out


def _options(doc, entry: dict, path: tuple, kind) -> tuple[dict, dict]:
    """The entry's options in internal units (option name -> value, its default when not given) and the key
    each was given by."""
    values, given = {}, {}
    for o in kind.options:
        keys = [k for k in o.keys() if k in entry]
        if len(keys) > 1:
            raise doc.error(f"{o.name} given twice: {', '.join(keys)}", path + (keys[1],))
        if not keys:
            values[o.name] = o.default
            continue
        key = keys[0]
        given[o.name] = key
        where = path + (key,)
        v = entry[key]
        if o.quantity in ("angle", "length", "px", "ppm", "number"):
            unit = key[len(o.name) + 1:] if o.quantity in ("angle", "length") else ("px" if o.quantity == "px" else "")
            x = number(doc, v, where, unit)
            if o.positive and not x > 0:
                raise doc.error(f"expected a positive {o.name.replace('_', ' ')}, got {v!r}", where)
            if not o.positive and x < 0 and ("sigma" in o.name or o.quantity in ("px", "ppm")):
                raise doc.error(f"expected a {o.name.replace('_', ' ')} >= 0, got {v!r}", where)
            if o.name.startswith("sigma") and o.quantity != "ppm" and x != 0:
                check_value(doc, x, where, sigma_quantity(unit), unit)
            values[o.name] = x
        elif o.quantity == "text":
            values[o.name] = string(doc, entry, key, path, None, o.choices or None)
        elif o.quantity == "bool":
            if not isinstance(v, bool):
                raise doc.error(f"expected true or false, got {v!r}", where)
            values[o.name] = v
        elif o.quantity == "table":
            if not isinstance(v, dict):
                raise doc.error(f"expected a table ({{NAME = \"OTHER\", ...}}), got {v!r}", where)
            values[o.name] = dict(v)
        elif o.quantity == "list":
            items = [v] if isinstance(v, str) else v
            if not isinstance(items, list) or not all(isinstance(x, str) for x in items):
                raise doc.error(f"expected a list of names, got {v!r}", where)
            values[o.name] = list(items)
        else:  # pragma: no cover - a kind declared an option quantity the loader does not know
            raise TypeError(f"option {o.name!r} of kind {kind.name!r}: unknown quantity {o.quantity!r}")
    return values, given


def _solver(doc, data) -> SolverSpec:
    t = table(doc, data, "solver", ())
    if t is None:
        return SolverSpec()
    path = ("solver",)
    check_keys(doc, t, SOLVER_KEYS, path)
    spec = SolverSpec()
    spec.method = string(doc, t, "method", path, spec.method, ("lm", "gn"))
    spec.max_iterations = integer(doc, t, "max_iterations", path, spec.max_iterations)
    spec.on_deficiency = string(doc, t, "on_deficiency", path, spec.on_deficiency, ("raise", "report"))
    tol = t.get("relative_tolerance", spec.relative_tolerance)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 < tol < 1:
        raise doc.error(f"expected a number between 0 and 1, got {tol!r}", path + ("relative_tolerance",))
    spec.relative_tolerance = float(tol)
    return spec


def _datum(doc, data) -> DatumSpec:
    t = table(doc, data, "datum", ())
    if t is None:
        return DatumSpec()
    path = ("datum",)
    check_keys(doc, t, DATUM_KEYS, path)
    kind = string(doc, t, "type", path, "given", ("given", "free"))
    points = t.get("points")
    if points is not None:
        if not isinstance(points, list) or not points or not all(isinstance(p, str) for p in points):
            raise doc.error(f"expected a list of point names, got {points!r}", path + ("points",))
        if kind != "free":
            raise doc.error("datum points are the points of a free network's inner constraints: add type = \"free\"",
                            path + ("points",))
    scale = string(doc, t, "scale", path, "auto", ("auto", "free", "observed"))
    return DatumSpec(kind, tuple(points) if points is not None else None, scale, (doc, path))


def _check_datum(project: Project) -> None:
    """Datum points must be points the observations name (not stations or cameras)."""
    spec = project.datum
    if spec.points is None:
        return
    from theograph import kinds

    named = {n for o in project.observations for ref in kinds.kind_of(o).references(o)
             if ref.what in ("point", "place") for n in ref.names} - set(project.stations)
    doc, path = spec.where
    for i, p in enumerate(spec.points):
        if p not in named:
            raise doc.error(f"datum point {p!r} is no point of the observations{suggestion(p, sorted(named))}",
                            path + ("points", i))


# ----------------------------------------------------------------------------------- cross-checks
def _cross_check(project: Project) -> None:
    reserved = {**{n: "station" for n in project.stations}, **{n: "camera" for n in project.cameras}}
    if project.control is not None:
        c = project.control
        for r, n in enumerate(c.names):
            if n in reserved:
                raise FileFormatError(f"point name {n!r} is also a {reserved[n]} name; rename one", path=c.path,
                                      line=c.lines[r], field="point")
    observed: set[str] = set()
    for o in project.observations:
        kind = kinds.kind_of(o)
        for ref in kind.references(o):
            observed.update(ref.names)
            for r, n in enumerate(ref.names):
                if ref.what == "station":
                    if n not in project.stations:
                        raise o.error(f"unknown station {n!r}{suggestion(n, project.stations)}", r, ref.column)
                elif ref.what == "variable":
                    continue  # a station, mount or camera: the kind checks
                elif ref.what == "camera":
                    if n not in project.cameras:
                        raise o.error(f"unknown camera {n!r}{suggestion(n, project.cameras)}", r, ref.column)
                elif n in project.cameras or (ref.what == "point" and n in project.stations):
                    raise o.error(f"point name {n!r} is also a {reserved[n]} name; rename one", r, ref.column)
        kind.check(o, project)
    _check_approximate(project, observed, reserved)
    _check_poses(project)


def _check_poses(project: Project) -> None:
    """``[poses]`` rows give exterior orientations of free images: an image no free-image row names (a
    misspelt image, or one of a station) is an error."""
    given = project.poses
    if given is None:
        return
    images = {i for f in kinds.free_image_tables(project.observations) for i in f.image}
    for r, n in enumerate(given.images):
        if n not in images:
            import difflib

            close = difflib.get_close_matches(n, sorted(images), n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            what = (f"{n!r} is a station, not a free image; a station's pose goes in its [stations] table"
                    if n in project.stations else f"no free-image observation has the image {n!r}{hint}")
            raise FileFormatError(what, path=given.path, line=given.lines[r], field="image")


def _poses(doc, data, base):
    t = table(doc, data, "poses", ())
    if t is None:
        return None
    check_keys(doc, t, POSES_KEYS, ("poses",))
    # a prior needs its sigmas, which only the file's rows give
    state = string(doc, t, "state", ("poses",), "free", choices=POSE_STATES[:2])
    return read_poses_file(file_path(doc, t, ("poses",), base), state)


def _check_approximate(project: Project, observed: set[str], reserved: dict) -> None:
    """``[points]`` rows give starting values of unknown points: a station's or camera's name, or a name no
    observation uses (a misspelt point), is an error."""
    a = project.approximate
    if a is None:
        return
    for r, n in enumerate(a.names):
        if n in reserved:
            raise FileFormatError(f"{n!r} is a {reserved[n]}, not a point; a station's position goes in its "
                                  "[stations] table", path=a.path, line=a.lines[r], field="point")
        if n not in observed:
            import difflib

            close = difflib.get_close_matches(n, sorted(observed), n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise FileFormatError(f"no observation names the point {n!r}{hint}", path=a.path, line=a.lines[r],
                                  field="point")


# ----------------------------------------------------------------------------------- entry point
def load_project(path, progress=None) -> Project:
    """Read and validate a project file and every file it names.  Raises FileFormatError on the first
    problem; returns a :class:`~theograph.project.model.Project` in internal units.  ``progress``
    (:mod:`theograph.progress`) shows long reading (images searched for coded targets)."""
    path = Path(path)
    if path.is_dir():
        candidates = sorted(path.glob("*.toml"))
        if len(candidates) != 1:
            raise FileFormatError(f"is a directory with {len(candidates)} .toml files; name the project file",
                                  path=str(path))
        path = candidates[0]
    doc = TomlDocument(path)
    data = doc.data
    if str(data.get("format", "")).startswith("theograph.two-pole/"):
        raise doc.error("this is the retired interim two-pole format; a two-pole calibration is an ordinary project "
                        "with 'pole' observations (theograph/data/two_pole/project.toml is document 002's field "
                        "data in it; docs/experiment-002.md section 6 shows the layout)", ("format",))
    check_keys(doc, data, TOP_KEYS, ())
    schema = data.get("schema")
    if schema != SCHEMA:
        raise doc.error(f"expected schema = {SCHEMA!r}, got {schema!r}", ("schema",))
    name = string(doc, data, "name", (), path.stem)
    base = path.parent
    frame = _frame(doc, data)
    cameras = _cameras(doc, data)
    stations = _stations(doc, data, cameras, frame)
    control = _control(doc, data, base, frame)
    approx = None
    pts = table(doc, data, "points", ())
    if pts is not None:
        check_keys(doc, pts, POINTS_KEYS, ("points",))
        approx = read_approximate_file(file_path(doc, pts, ("points",), base))
    poses = _poses(doc, data, base)
    observations = _observations(doc, data, base, frame, progress)
    if not observations:
        raise doc.error("no observations: add [[observations]] entries (type and file)", ("observations",))
    project = Project(path, name, string(doc, data, "description", (), "") or "", frame, cameras, stations,
                      control, approx, observations, _solver(doc, data), _datum(doc, data), poses)
    _cross_check(project)
    _check_datum(project)
    return with_reading_senses(project)


def with_reading_senses(project: Project, senses: dict | None = None) -> Project:
    """The project with every reading of a station multiplied by its senses (``senses``: station ->
    (azimuth, elevation) signs, default each station's own), so that inside the azimuth counts clockwise
    and the elevation up whatever the head does (a copy; the project is not changed)."""
    import dataclasses

    senses = senses or {n: s.senses for n, s in project.stations.items()}
    if all(v == (1.0, 1.0) for v in senses.values()):
        return project
    observations = [o.with_reading_signs(senses) for o in project.observations]
    stations = {n: dataclasses.replace(s, senses=senses.get(n, s.senses)) for n, s in project.stations.items()}
    return dataclasses.replace(project, observations=observations, stations=stations)
