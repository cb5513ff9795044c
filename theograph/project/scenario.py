"""Simulated field data: a scenario file (the truth and an observation plan) -> a project on disk.

A scenario (TOML, schema ``theograph.scenario/1``, shipped ones in ``theograph/data/scenarios/``) gives the
true stations and cameras with the same keys as a project file (their ``free``/``fixed``/``prior`` states
become the project's), the true control points, tie points and targets, the noise, and per station what
is observed: images of points at several places in the frame in both faces, telescope sightings, slope
distances, and images of targets for an intersection.  :func:`simulate` draws the measurements with a
seeded generator, scatters the starting values of the estimated parameters about the truth, and writes a
project (``project.toml`` and CSV files) plus ``truth.json`` for checking the result.
"""

from __future__ import annotations

import importlib.resources
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph import kinds
from theograph.errors import GeometryError, InputError
from theograph.files.output import prepare_folder
from theograph.files.params import parameter_set, stated_parameters
from theograph.files.ranges import check_camera_size, check_value, sigma_quantity
from theograph.files.reading import check_input
from theograph.files.toml import TomlDocument, suggestion
from theograph.files.writer import TomlWriter, parameter_lines, write_csv, write_text_atomic
from theograph.kinds.image import ImageObservations
from theograph.kinds.sighting import Sightings
from theograph.kinds.slope_distance import SlopeDistanceObservations
from theograph.model import distortion as distortion_models
from theograph.model import project as project_pixels
from theograph.model import readings_for_pixel, readings_for_sighting
from theograph.model.parameters import (
    ParameterSet,
    camera_parameters,
    split_theodolite_camera,
    theodolite_camera_parameters,
)
from theograph.project.loader import check_origin, local_frame
from theograph.project.model import SCHEMA as PROJECT_SCHEMA
from theograph.project.model import held_as_a_place
from theograph.units import rad_from_arcsec, rad_from_deg, to_internal, wrap_two_pi

SCHEMA = "theograph.scenario/1"
TOP_KEYS = ("schema", "name", "description", "seed", "frame", "noise", "start", "cameras", "stations", "control",
            "tie", "targets", "observations", "solver")
PAIR_KEYS = ("type", "name", "from", "to")
NOISE_DEFAULTS = {"sigma_px": 0.3, "sigma_reading_arcsec": 0.0, "sigma_hz_arcsec": 1.0, "sigma_v_arcsec": 1.0,
                  "sigma_dist_m": 0.002, "control_sigma_m": 0.002, "pixel_step_px": 0.0}
# given = false: the project leaves out the starting values calibrate computes itself (positions,
# orientations, levelling, mount rotations, focal lengths) and the stations' encoder senses
START_DEFAULTS = {"position_m": 0.05, "orientation_deg": 0.5, "mount_deg": 0.3, "angle_arcsec": 30.0,
                  "focal_fraction": 0.02, "given": True}
COMPUTED = ("x", "y", "z", "orientation", "tilt_x", "tilt_y", "mount_pitch", "mount_yaw", "mount_roll", "focal_px")
SENSE_KEYS = {"azimuth_counts": ("clockwise", "counterclockwise"), "elevation_counts": ("up", "down")}
STATION_PLAN_KEYS = ("camera", "description", "images", "faces", "placements", "sightings", "distances",
                     "target_faces") + tuple(SENSE_KEYS)
CAMERA_KEYS = ("distortion", "width_px", "height_px", "description")
# Where in the frame a point is placed, as fractions of width and height: centre, then corners and edges.
PLACEMENTS = ((0.5, 0.5), (0.12, 0.12), (0.88, 0.12), (0.12, 0.88), (0.88, 0.88), (0.5, 0.12), (0.5, 0.88),
              (0.12, 0.5), (0.88, 0.5))


@dataclass
class CameraTruth:
    params: ParameterSet
    distortion: str
    width_px: int
    height_px: int


@dataclass
class StationTruth:
    params: ParameterSet
    camera: str | None
    images: list[str]
    faces: list[str]
    placements: int
    sightings: list[str]
    distances: list[str]
    target_faces: list[str]
    senses: dict = field(default_factory=dict)  # azimuth_counts / elevation_counts as the scenario gives them


@dataclass
class Scenario:
    path: str
    name: str
    description: str
    seed: int
    frame: dict | None
    noise: dict
    start: dict
    cameras: dict[str, CameraTruth]
    stations: dict[str, StationTruth]
    control: dict[str, np.ndarray]
    control_crs: str
    tie: dict[str, np.ndarray]
    targets: dict[str, np.ndarray]
    seen_by: dict[str, list[str]]
    solver: dict = field(default_factory=dict)
    pairs: list[PairPlan] = field(default_factory=list)


@dataclass
class PairPlan:
    """A scenario's ``[[observations]]`` entry: a kind observed from each place of ``frm`` to each other place
    of ``to`` with noise ``sigma`` (the kind's unit, internal)."""

    kind: object
    name: str
    frm: list[str]
    to: list[str]
    sigma: float


def scenario_directory() -> Path:
    return Path(str(importlib.resources.files("theograph") / "data" / "scenarios"))


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with theograph (``theograph simulate NAME``)."""
    return sorted(p.stem for p in scenario_directory().glob("*.toml"))


def scenario_path(name_or_path) -> Path:
    """A scenario file: a path to a .toml file, else the shipped scenario of that name (a directory or file
    of the same name in the working directory does not hide it)."""
    p = Path(name_or_path)
    shipped = scenario_directory() / f"{name_or_path}.toml"
    if p.suffix != ".toml" and not p.is_file() and shipped.is_file():
        return shipped
    if p.suffix == ".toml" or p.exists() or p.is_symlink():
        check_input(p)
        return p
    names = shipped_scenarios()
    hint = suggestion(str(name_or_path), names)
    hint = hint if "did you mean" in hint else ""  # the list of shipped ones follows anyway
    raise InputError(f"no shipped scenario {str(name_or_path)!r}{hint} (shipped: {', '.join(names)}; or give a "
                     "path to a scenario .toml file)")


# ----------------------------------------------------------------------------------- reading
def _points(doc, table, path) -> dict[str, np.ndarray]:
    pts = table.get("points", {})
    if not isinstance(pts, dict):
        raise doc.error("expected points = {NAME = [x_m, y_m, z_m], ...}", path + ("points",))
    out = {}
    for n, v in pts.items():
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise doc.error(f"expected [x_m, y_m, z_m], got {v!r}", path + ("points", n))
        out[n] = np.array(v, float)
        for k, x in enumerate(out[n]):
            check_value(doc, x, path + ("points", n, k), "coordinate", "m")
    return out


def _check_apart(doc, points: dict[str, np.ndarray], path: tuple) -> None:
    """Distinct control points at one place make sightings that no adjustment can tell apart: refused
    with both names (as in a project's control file)."""
    first: dict[tuple, str] = {}
    for n, p in points.items():
        other = first.setdefault(tuple(p), n)
        if other != n:
            raise doc.error(f"control points {other!r} and {n!r} have the same coordinates {p.tolist()}: two marks "
                            "cannot stand at one place", path + (n,))


def _names(doc, value, path, groups: dict[str, list[str]]) -> list[str]:
    """A plan entry: a group name ('control', 'tie', 'all', 'none') or a list of point names."""
    if isinstance(value, str):
        if value not in groups:
            raise doc.error(f"expected a list of points or one of {', '.join(groups)}, got {value!r}", path)
        return list(groups[value])
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise doc.error(f"expected a list of point names, got {value!r}", path)
    known = groups["all"]
    for v in value:
        if v not in known:
            raise doc.error(f"unknown point {v!r}{suggestion(v, known)}", path)
    return value


def _faces(doc, value, path) -> list[str]:
    if not isinstance(value, list) or not value or any(v not in ("left", "right") for v in value):
        raise doc.error(f"expected a list of 'left' and/or 'right', got {value!r}", path)
    return value


def _numbers(doc, table, defaults, path) -> dict:
    out = dict(defaults)
    for k, v in (table or {}).items():
        if k not in defaults:
            raise doc.error(f"unknown key {k!r}{suggestion(k, defaults)}", path + (k,))
        if isinstance(defaults[k], bool):
            if not isinstance(v, bool):
                raise doc.error(f"expected true or false, got {v!r}", path + (k,))
            out[k] = v
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise doc.error(f"expected a finite number >= 0, got {v!r}", path + (k,))
        if "sigma" in k and v != 0:
            unit = k.rsplit("_", 1)[1]
            check_value(doc, float(to_internal(v, unit)) if unit != "px" else float(v), path + (k,),
                        sigma_quantity(unit), unit)
        out[k] = float(v)
    return out


def load_scenario(name_or_path) -> Scenario:
    file_path = scenario_path(name_or_path)
    doc = TomlDocument(file_path)
    d = doc.data
    for k in d:
        if k not in TOP_KEYS:
            raise doc.error(f"unknown key {k!r}{suggestion(k, TOP_KEYS)}", (k,))
    if d.get("schema") != SCHEMA:
        raise doc.error(f"expected schema = {SCHEMA!r}, got {d.get('schema')!r}", ("schema",))
    for table, allowed in (("control", ("points", "crs")), ("tie", ("points",)), ("targets", ("points", "seen_by")),
                           ("frame", ("crs", "origin", "allow_ballpark"))):
        for k in d.get(table, {}):
            if k not in allowed:
                raise doc.error(f"unknown key {k!r}{suggestion(k, allowed)}", (table, k))
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise doc.error(f"expected a whole number >= 0, got {seed!r}", ("seed",))
    control_t = d.get("control", {})
    control = _points(doc, control_t, ("control",))
    _check_apart(doc, control, ("control", "points"))
    control_crs = control_t.get("crs", "local")
    tie = _points(doc, d.get("tie", {}), ("tie",))
    targets_t = d.get("targets", {})
    targets = _points(doc, targets_t, ("targets",))
    groups = {"control": list(control), "tie": list(tie), "all": list(control) + list(tie), "none": []}
    cameras = {}
    for name, c in d.get("cameras", {}).items():
        path = ("cameras", name)
        distortion = c.get("distortion", "brown")
        if distortion not in distortion_models.MODELS:
            raise doc.error(f"expected one of {', '.join(distortion_models.MODELS)}, got {distortion!r}",
                            path + ("distortion",))
        ps = parameter_set(doc, c, path, camera_parameters(None, distortion), CAMERA_KEYS)
        w, h = c.get("width_px"), c.get("height_px")
        if not isinstance(w, int) or not isinstance(h, int):
            raise doc.error("a simulated camera needs width_px and height_px", path)
        check_camera_size(doc, path, ps["focal_px"], w, h)
        cameras[name] = CameraTruth(ps, distortion, w, h)
    stations = {}
    for name, s in d.get("stations", {}).items():
        path = ("stations", name)
        camera = s.get("camera")
        if camera is not None and camera not in cameras:
            raise doc.error(f"unknown camera {camera!r}{suggestion(str(camera), cameras)}", path + ("camera",))
        ps = parameter_set(doc, s, path, theodolite_camera_parameters(), STATION_PLAN_KEYS)
        images = _names(doc, s.get("images", "control" if camera else "none"), path + ("images",), groups)
        if images and camera is None:
            raise doc.error("images need a camera", path + ("images",))
        placements = s.get("placements", 5)
        if not isinstance(placements, int) or not 1 <= placements <= len(PLACEMENTS):
            raise doc.error(f"expected 1 .. {len(PLACEMENTS)}, got {placements!r}", path + ("placements",))
        sightings = _names(doc, s.get("sightings", "none"), path + ("sightings",), groups)
        if camera is None and not sightings:  # only a place: held as a project holds it
            ps = held_as_a_place(ps, stated_parameters(s))
        senses = {}
        for key, choices in SENSE_KEYS.items():
            if key in s:
                if s[key] not in choices:
                    raise doc.error(f"expected one of {', '.join(map(repr, choices))}, got {s[key]!r}", path + (key,))
                senses[key] = s[key]
        stations[name] = StationTruth(ps, camera, images, _faces(doc, s.get("faces", ["left", "right"]),
                                                                 path + ("faces",)), placements,
                                      sightings,
                                      _names(doc, s.get("distances", "none"), path + ("distances",), groups),
                                      _faces(doc, s.get("target_faces", ["left"]), path + ("target_faces",)),
                                      senses)
    if not stations:
        raise doc.error("no stations", ("stations",))
    seen_by = {}
    for t, lst in targets_t.get("seen_by", {}).items():
        if t not in targets:
            raise doc.error(f"unknown target {t!r}{suggestion(t, targets)}", ("targets", "seen_by", t))
        for s in lst:
            if s not in stations or stations[s].camera is None:
                raise doc.error(f"{s!r} is not a station with a camera", ("targets", "seen_by", t))
        seen_by[t] = list(lst)
    frame = d.get("frame")
    origin = frame.get("origin") if isinstance(frame, dict) else None
    if isinstance(origin, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin):
        check_origin(doc, frame.get("crs"), origin, ("frame", "origin"))
    if control_crs != "local" and frame is None:
        raise doc.error("control coordinates in a CRS need a [frame]", ("control", "crs"))
    groups["stations"] = list(stations)
    return Scenario(str(file_path), d.get("name", file_path.stem), d.get("description", ""), seed, frame,
                    _numbers(doc, d.get("noise"), NOISE_DEFAULTS, ("noise",)),
                    _numbers(doc, d.get("start"), START_DEFAULTS, ("start",)), cameras, stations, control,
                    control_crs, tie, targets, seen_by, d.get("solver", {}), _pair_plans(doc, d, groups))


def _pair_plans(doc, d, groups) -> list[PairPlan]:
    """The ``[[observations]]`` entries: ``type`` (a kind simulated from pairs of places), ``from`` and ``to``
    (lists of names or the groups 'stations', 'control', 'tie', 'all'), ``sigma_<unit>``, ``name``."""
    from theograph import kinds
    from theograph.files.entries import ANGLE_KEY_UNITS, LENGTH_KEY_UNITS, unit_value

    entries = d.get("observations", [])
    if not isinstance(entries, list):
        raise doc.error("expected [[observations]] entries", ("observations",))
    out, names = [], set()
    places = dict(groups)
    places["all"] = groups["stations"] + groups["all"]
    for i, e in enumerate(entries):
        path = ("observations", i)
        if not isinstance(e, dict):
            raise doc.error(f"expected a table, got {e!r}", path)
        try:
            kind = kinds.get(str(e.get("type")))
        except InputError as exc:
            raise doc.error(str(exc), path + ("type",)) from None
        if not kind.simulated_from_pairs:
            simulated = [k.name for k in kinds.KINDS.values() if k.simulated_from_pairs]
            raise doc.error(f"kind {kind.name!r} is not simulated from pairs of places (these are: "
                            f"{', '.join(simulated)})", path + ("type",))
        sigma_opt = next(o for o in kind.options if o.name == "sigma")
        units = tuple(u for u in ANGLE_KEY_UNITS if u != "dms") if sigma_opt.quantity == "angle" else LENGTH_KEY_UNITS
        allowed = PAIR_KEYS + tuple(f"sigma_{u}" for u in units)
        for k in e:
            if k not in allowed:
                raise doc.error(f"unknown key {k!r}{suggestion(k, allowed)}", path + (k,))
        sigma = unit_value(doc, e, "sigma", units, path, positive=True, what="sigma")
        if sigma is None:
            raise doc.error(f"missing the noise sigma_{units[0]} = ...", path)
        key = next(k for k in e if k.startswith("sigma_"))
        check_value(doc, sigma, path + (key,), sigma_quantity(key[len("sigma_"):]), key[len("sigma_"):])
        name = e.get("name", kind.name.replace("-", "_") + "s")
        if not isinstance(name, str) or name in names:
            raise doc.error(f"expected a distinct name, got {name!r}", path + ("name",))
        names.add(name)
        frm = _names(doc, e.get("from", "stations"), path + ("from",), places)
        to = _names(doc, e.get("to", "control"), path + ("to",), places)
        out.append(PairPlan(kind, name, frm, to, sigma))
    return out


# ----------------------------------------------------------------------------------- simulating
@dataclass
class SimulatedProject:
    """Where :func:`simulate` wrote the project, and the truth (internal units)."""

    directory: Path
    project: Path
    truth: dict
    files: list[Path]
    counts: dict


def _image_rows(rng, sc: Scenario, name: str, st: StationTruth, points: list[str], faces, placements,
                jitter_px: float, centre_spread: float, counter: list[int], all_points: dict):
    cam = sc.cameras[st.camera]
    rows = []
    if not points:
        return rows
    station, mount = split_theodolite_camera(st.params)
    S1, M1 = station.values, mount.values
    C1 = cam.params.values
    wh = np.array([cam.width_px, cam.height_px], float)
    plan = []
    for p in points:
        for f in faces:
            for k in range(placements):
                frac = np.array(PLACEMENTS[k]) if centre_spread == 0 else 0.5 + rng.uniform(-centre_spread,
                                                                                            centre_spread, 2)
                plan.append((p, f, np.clip(frac * wh + rng.normal(0, jitter_px, 2), 5, wh - 6)))
    n = len(plan)
    S = np.repeat(S1[None], n, 0)
    M = np.repeat(M1[None], n, 0)
    C = np.repeat(C1[None], n, 0)
    P = np.stack([all_points[p] for p, _, _ in plan])
    target = np.stack([t for _, _, t in plan])
    right = np.array([f == "right" for _, f, _ in plan])
    a, e = readings_for_pixel(S, M, C, P, target, cam.distortion)
    if np.any(right):
        a0, e0 = a[right] + math.pi, math.pi - e[right]
        a[right], e[right] = readings_for_pixel(S[right], M[right], C[right], P[right], target[right],
                                                cam.distortion, a0=a0, e0=e0)
    try:
        uv = project_pixels(S, M, C, a, e, P, cam.distortion, jacobians=False).uv
    except GeometryError as exc:
        raise InputError(f"scenario station {name!r}: a planned image cannot see its point ({exc})") from None
    # an image that the instrument cannot take in its planned face (the target beyond the zenith) is dropped
    in_face = np.where(right, np.abs(e - math.pi) < math.pi / 2, np.abs(e) < math.pi / 2)
    ok = np.all(np.abs(uv - target) < 1e-6, axis=1) & in_face
    sig = sc.noise["sigma_px"]
    uv_obs = uv + rng.normal(0, sig, uv.shape)
    step = sc.noise["pixel_step_px"]
    if step > 0:  # pixels clicked or detected on a grid: the quantisation adds step^2 / 12 of variance
        uv_obs = np.round(uv_obs / step) * step
        sig = math.sqrt(sig * sig + step * step / 12.0)
    ra = rad_from_arcsec(sc.noise["sigma_reading_arcsec"])
    # the head's own readings: negated where it counts its pan counterclockwise or its tilt down
    sa = -1.0 if st.senses.get("azimuth_counts") == "counterclockwise" else 1.0
    se = -1.0 if st.senses.get("elevation_counts") == "down" else 1.0
    a_obs = sa * (a + (rng.normal(0, ra, n) if ra > 0 else 0.0))
    e_obs = se * (e + (rng.normal(0, ra, n) if ra > 0 else 0.0))
    for i, (p, f, _) in enumerate(plan):
        if not ok[i]:
            continue
        counter[0] += 1
        # a head with an encoder scale error counts from its zero: its readings stay signed (unwrapped)
        reading = a_obs[i] if st.params["scale_a"] != 0.0 else wrap_two_pi(a_obs[i])
        rows.append((name, f"{name}-{counter[0]:04d}", p, float(reading), float(e_obs[i]),
                     float(uv_obs[i, 0]), float(uv_obs[i, 1]), sig, f))
    return rows


def _perturb(rng, ps: ParameterSet, start: dict, camera: CameraTruth | None = None) -> ParameterSet:
    """Starting values: the truth, with the estimated parameters scattered by ``start``'s sigmas."""
    out = ps.copy()
    for n in ps.estimated_names():
        if n in ("x", "y", "z"):
            out[n] = ps[n] + rng.normal(0, start["position_m"])
        elif n == "orientation":
            out[n] = ps[n] + rng.normal(0, rad_from_deg(start["orientation_deg"]))
        elif n.startswith("mount_"):
            out[n] = ps[n] + rng.normal(0, rad_from_deg(start["mount_deg"]))
        elif n == "focal_px":
            out[n] = ps[n] * (1 + rng.normal(0, start["focal_fraction"]))
        elif n in ("cx_px", "cy_px") and camera is not None:
            out[n] = ((camera.width_px if n == "cx_px" else camera.height_px) - 1) / 2.0
        elif n in ("k1", "k2", "k3", "p1", "p2", "scale_a", "scale_e"):
            out[n] = 0.0
        elif n.startswith("ecc_") and n[4] in "xyz":
            out[n] = 0.0
        elif ps.specs[ps.index(n)].unit == "rad":
            out[n] = ps[n] + rng.normal(0, rad_from_arcsec(start["angle_arcsec"]))
    return out


def _omitted(sc: Scenario) -> tuple:
    """The parameters whose values the written project leaves out (calibrate computes them)."""
    return () if sc.start["given"] else COMPUTED


def _truth_problem(sc: Scenario):
    """The scenario's truth as a problem (stations and points), for kinds that predict their values."""
    from theograph.graph import Problem

    prob = Problem()
    for name, st in sc.stations.items():
        prob.add_station(name, split_theodolite_camera(st.params)[0])
    for grp in (sc.control, sc.tie, sc.targets):
        for n, v in grp.items():
            prob.add_point(n, v)
    return prob


def _common(rows) -> tuple:
    return ("", "", "calibration", list(range(1, len(rows) + 1)), None)


def _images(rows: list[tuple], sc: Scenario) -> ImageObservations:
    st, img, pt, a, e, u, v, sig, face = zip(*rows)
    return ImageObservations(*_common(rows), list(st), list(img), list(pt), np.array(a), np.array(e),
                             np.column_stack([u, v]), np.column_stack([sig, sig]), list(face), None,
                             [sc.stations[s].camera for s in st])


def _sightings(rows: list[tuple], sc: Scenario) -> Sightings:
    st, pt, a, e, sa, se, face = zip(*rows)
    return Sightings(*_common(rows), list(st), list(pt), np.array(a), np.array(e), np.array(sa), np.array(se),
                     list(face))


def _distances(rows: list[tuple], sc: Scenario) -> SlopeDistanceObservations:
    st, pt, d, sig = zip(*rows)
    n = len(rows)
    return SlopeDistanceObservations(*_common(rows), list(st), list(pt), np.array(d), np.array(sig), np.zeros(n),
                                     np.zeros(n))


def simulate(scenario: Scenario | str, out_dir, seed: int | None = None, progress=None) -> SimulatedProject:
    """Draw the scenario's observations and write a project into ``out_dir`` (created)."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    seed = sc.seed if seed is None else int(seed)
    rng = np.random.default_rng(seed)
    out = Path(out_dir)
    prepare_folder(out)
    all_points = {**sc.control, **sc.tie, **sc.targets}
    files: list[Path] = []
    counts: dict[str, int] = {}
    frame = None
    if sc.frame is not None:
        frame = local_frame(tuple(float(v) for v in sc.frame["origin"]), sc.frame["crs"],
                            sc.frame.get("allow_ballpark", False))

    # images, sightings, distances
    counter = [0]
    image_rows, target_rows, sighting_rows, distance_rows = [], [], [], []
    for name, st in sc.stations.items():
        if progress:
            progress(f"simulating station {name}")
        if st.camera:
            image_rows += _image_rows(rng, sc, name, st, st.images, st.faces, st.placements, 5.0, 0.0, counter,
                                      all_points)
            mine = [t for t, lst in sc.seen_by.items() if name in lst]
            target_rows += _image_rows(rng, sc, name, st, mine, st.target_faces, 1, 0.0, 0.3, counter, all_points)
        if st.sightings:
            plan = [(p, f) for p in st.sightings for f in st.faces]
            n = len(plan)
            S = np.repeat(split_theodolite_camera(st.params)[0].values[None], n, 0)
            P = np.stack([all_points[p] for p, _ in plan])
            right = np.array([f == "right" for _, f in plan])
            a, e = readings_for_sighting(S, P, right)
            sh, sv = rad_from_arcsec(sc.noise["sigma_hz_arcsec"]), rad_from_arcsec(sc.noise["sigma_v_arcsec"])
            a = a + rng.normal(0, sh, n)
            e = e + rng.normal(0, sv, n)
            for i, (p, f) in enumerate(plan):
                sighting_rows.append((name, p, float(wrap_two_pi(a[i])), float(e[i]), sh, sv, f))
        for p in st.distances:
            xyz = st.params.values[[0, 1, 2]]
            dist = float(np.linalg.norm(all_points[p] - xyz)) + rng.normal(0, sc.noise["sigma_dist_m"])
            distance_rows.append((name, p, dist, sc.noise["sigma_dist_m"]))

    # control points: surveyed with noise, written in their CRS
    cs = sc.noise["control_sigma_m"]
    cnames = list(sc.control)
    if cnames:
        truth_c = np.stack([sc.control[n] for n in cnames])
        measured = truth_c + rng.normal(0, cs, truth_c.shape) if cs > 0 else truth_c
        if sc.control_crs == "local":
            header = ["point", "x_m", "y_m", "z_m"]
            coords = measured
        else:
            header = ["point", "x_crs", "y_crs", "z_crs"]
            coords = frame.crs_from_local(measured, sc.control_crs)
        header += ["sigma_x_m", "sigma_y_m", "sigma_z_m"]
        rows = [[n, *map(float, c), cs, cs, cs] for n, c in zip(cnames, coords)]
        files.append(write_csv(out / "control.csv", header, rows,
                               f"Control points of scenario {sc.name!r}, crs = {sc.control_crs}"))
    entries = []
    for table, file, role, rows, what in (
            (_images, "images.csv", "calibration", image_rows, "Image measurements for the calibration"),
            (_sightings, "sightings.csv", "calibration", sighting_rows, "Telescope sightings (zenith angles)"),
            (_distances, "distances.csv", "calibration", distance_rows, "Slope distances from the rotation centre"),
            (_images, "targets.csv", "intersection", target_rows,
             "Images of the targets, to be intersected with the calibrated stations")):
        if rows:
            obs = table(rows, sc)
            k = kinds.kind_of(obs)
            files.append(k.write(obs, out / file, what))
            reading = sc.noise["sigma_reading_arcsec"]
            entries.append((k, file, role, {"sigma_a_arcsec": reading, "sigma_e_arcsec": reading}
                            if table is _images and reading > 0 else {}))
    vectors = {}
    if sc.pairs:
        truth_problem = _truth_problem(sc)
        for plan in sc.pairs:
            pairs = [(a, b) for a in plan.frm for b in plan.to if a != b]
            obs = plan.kind.simulate([a for a, _ in pairs], [b for _, b in pairs], plan.sigma, truth_problem, rng,
                                     plan.name)
            files.append(plan.kind.write(obs, out / f"{plan.name}.csv", f"{plan.kind.title} (simulated)"))
            entries.append((plan.kind, f"{plan.name}.csv", "calibration", {}))
        vectors = {v.name: {"values": truth_problem.value(v).tolist(), "labels": list(v.labels)}
                   for v in truth_problem.variables if v.kind == "vector"}
    counts = {"images": len(image_rows), "sightings": len(sighting_rows), "distances": len(distance_rows),
              "target_images": len(target_rows), "control_points": len(cnames), "tie_points": len(sc.tie),
              "targets": len(sc.targets)}

    # project file
    w = TomlWriter()
    w.comment(f"Simulated by theograph from scenario {sc.name!r} with seed {seed}.\n"
              + ("Starting values are the truth scattered by the scenario's [start] sigmas; truth.json has the truth."
                 if sc.start["given"] else
                 "The positions, orientations, levelling, mount rotations, focal lengths and encoder senses are left "
                 "out:\ncalibrate computes them; truth.json has the truth."))
    w.set("schema", PROJECT_SCHEMA)
    w.set("name", sc.name)
    if sc.description:
        w.set("description", sc.description)
    if sc.frame is not None:
        w.table("frame")
        w.set("crs", sc.frame["crs"])
        w.set("origin", [float(v) for v in sc.frame["origin"]])
    for name, cam in sc.cameras.items():
        w.table("cameras", name)
        w.set("distortion", cam.distortion)
        w.set("width_px", cam.width_px)
        w.set("height_px", cam.height_px)
        parameter_lines(w, _perturb(rng, cam.params, sc.start, cam), omit=_omitted(sc))
    for name, st in sc.stations.items():
        w.table("stations", name)
        start = _perturb(rng, st.params, sc.start)
        if st.camera:
            w.set("camera", st.camera)
        else:  # a station without a camera has no mount: its table holds the station's own parameters
            start = split_theodolite_camera(start)[0]
        if sc.start["given"]:
            for key, value in st.senses.items():
                w.set(key, value)
        parameter_lines(w, start, omit=_omitted(sc))
    if cnames:
        w.table("control")
        w.set("file", "control.csv")
        if sc.control_crs != "local":
            w.set("crs", sc.control_crs)
    for kind, file, role, options in entries:
        w.array_table("observations")
        w.set("type", kind.name)
        w.set("file", file)
        if role != "calibration":
            w.set("role", role)
        for key, value in options.items():
            w.set(key, value)
    if sc.solver:
        w.table("solver")
        for k, v in sc.solver.items():
            w.set(k, v)
    project_path = write_text_atomic(out / "project.toml", w.text())
    files.insert(0, project_path)

    truth = {"schema": "theograph.truth/1", "scenario": sc.name, "seed": seed,
             "stations": {n: {"camera": s.camera, "parameters": dict(zip(st.names, st.values.tolist()))}
                          for n, s in sc.stations.items() for st in [split_theodolite_camera(s.params)[0]]},
             "mounts": {f"{n}/{s.camera}": {"station": n, "camera": s.camera,
                                            "parameters": dict(zip(mt.names, mt.values.tolist()))}
                        for n, s in sc.stations.items() if s.camera
                        for mt in [split_theodolite_camera(s.params)[1]]},
             "cameras": {n: {"distortion": c.distortion,
                             "parameters": dict(zip(c.params.names, c.params.values.tolist()))}
                         for n, c in sc.cameras.items()},
             "points": {n: {"xyz_m": v.tolist(), "kind": k} for k, grp in (("control", sc.control), ("tie", sc.tie),
                                                                          ("target", sc.targets))
                        for n, v in grp.items()},
             "vectors": vectors}
    truth_path = write_text_atomic(out / "truth.json", json.dumps(truth, indent=1) + "\n")
    files.append(truth_path)
    return SimulatedProject(out, project_path, truth, files, counts)

