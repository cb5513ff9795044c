"""Starting values of a project's stations and cameras that its file does not give.

A station table may leave out its position (``x_m``, ``y_m``, ``z_m``), its ``orientation`` and its
levelling, and a camera table its ``focal_px``: :func:`starting_values` computes them from the lines of
sight (images and telescope sightings) of the station to control points (and points with approximate
coordinates in ``[points]``), with :func:`theograph.starting.station.station_hypotheses`.  It also finds the
encoder senses of a station whose table does not state them (``azimuth_counts``, ``elevation_counts``).
What it computed, and how, is in :attr:`Starts.notes` (the result file and the report carry them); the
other hypotheses, worse fits, are kept as whole alternative projects (:attr:`Starts.alternatives`) for a
restart when a solve ends implausibly.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from theograph import kinds
from theograph.errors import GeometryError, InputError
from theograph.model import station_angles
from theograph.model.parameters import Free
from theograph.project.loader import with_reading_senses
from theograph.project.model import Project
from theograph.results import parameters_text
from theograph.starting.station import SENSES, CameraStart, Lines, StationHypothesis, station_hypotheses
from theograph.units import angle_text, deg_from_rad, rad_from_deg

POSE = ("x", "y", "z", "orientation")
_KEYS = {"x": "x_m", "y": "y_m", "z": "z_m", "orientation": "orientation_deg"}
_SENSE_WORDS = (("azimuth_counts", "clockwise", "counterclockwise"), ("elevation_counts", "up", "down"))
LEVELLING = ("tilt_x", "tilt_y")
_LEVEL_RAD = float(rad_from_deg(0.5))  # a fitted tilt beyond this is no levelled instrument
_ALTERNATIVES = 3


@dataclass(frozen=True)
class StartNote:
    """How the starting values of ``parameters`` of ``variable`` (a station or camera) were found."""

    variable: str
    parameters: tuple
    how: str
    computed: bool = True  # False: the file does not give them and they could not be computed (zero)
    given: bool = False  # True: a file the project names gives them (not computed)

    def text(self) -> str:
        return f"{self.variable}: {parameters_text(self.parameters)}: {self.how}"

    def to_dict(self) -> dict:
        return {"variable": self.variable, "parameters": list(self.parameters), "how": self.how,
                "computed": self.computed and not self.given, "given": self.given}


@dataclass
class Starts:
    """The project with its starting values filled in, the notes on how, and alternative projects from
    the other hypotheses (best first)."""

    project: Project
    notes: list[StartNote] = field(default_factory=list)
    alternatives: list[Project] = field(default_factory=list)
    hypothesis: int = 0  # which hypothesis per station this is (0: the best)
    gave: bool = False  # the file gave starting values that the alternatives replace


def _known_points(project: Project) -> dict[str, np.ndarray]:
    out = {}
    if project.approximate is not None:
        out.update({n: np.asarray(x, float) for n, x in zip(project.approximate.names, project.approximate.xyz_m)})
    if project.control is not None:
        out.update({n: np.asarray(x, float) for n, x in zip(project.control.names, project.control.xyz_m)})
    return out


def _lines(pointings: list, station: str, known: dict) -> Lines:
    """The lines of sight of ``station`` to the points of ``known`` (name -> (3,) m), over all pointings."""
    parts = []
    for pt in pointings:
        sel = np.flatnonzero((np.asarray(pt.station) == station) & np.isin(np.asarray(pt.point), list(known)))
        if sel.size:
            parts.append((pt, sel))
    return Lines([pt.camera[i] for pt, sel in parts for i in sel],
                 np.concatenate([pt.a_rad[sel] for pt, sel in parts]) if parts else np.zeros(0),
                 np.concatenate([pt.e_rad[sel] for pt, sel in parts]) if parts else np.zeros(0),
                 np.concatenate([pt.uv_px[sel] for pt, sel in parts]) if parts else np.zeros((0, 2)),
                 np.array([known[pt.point[i]] for pt, sel in parts for i in sel]).reshape(-1, 3))


def _free(params, name: str) -> bool:
    return isinstance(params.states[name], Free)


def _needs(project: Project, station: str, lines: Lines) -> tuple[list[str], list[str]]:
    """(pose parameters, cameras' focal lengths) to compute: free, and without a value in the file (a held
    parameter without a value is zero, as the file format says)."""
    spec = project.stations[station]
    pose = [n for n in POSE if n not in spec.given and _free(spec.params, n)]
    focal = sorted({c for c in lines.camera if c is not None and "focal_px" not in project.cameras[c].given})
    return pose, focal


def _camera_starts(project: Project, cameras, focal: dict) -> dict:
    out = {}
    for c in cameras:
        cs = project.cameras[c]
        v = cs.params.values.copy()
        known = "focal_px" in cs.given or c in focal
        if c in focal:
            v[0] = focal[c]
        width = cs.width_px if cs.width_px is not None else 2.0 * v[2] + 1.0
        out[c] = CameraStart(v, cs.distortion, known, float(width))
    return out


def _rms_text(rms_rad: float) -> str:
    """A resection's RMS misfit (rad) in the one angle format (``7.6"``, ``2.3 deg``)."""
    return angle_text(rms_rad, significant=2, decimals_deg=2)


def _describe(h: StationHypothesis, lines: Lines, others: list[StationHypothesis]) -> str:
    n_points = len(np.unique(np.round(lines.point_xyz_m, 6), axis=0))
    nxt = f"; the next hypothesis fits {_rms_text(others[0].rms_rad)}" if others else ""
    out = h.resection.outliers
    left = f"; {out} line(s) of sight left out as far off the fit (a misidentified point?)" if out else ""
    return (f"resection of {len(lines)} line(s) of sight to {n_points} known point(s), fit "
            f"{_rms_text(h.rms_rad)} RMS (eccentricity and lens distortion neglected){left}{nxt}")


def _apply(project: Project, station: str, h: StationHypothesis, pose: list[str], focal_cams: list[str],
           lines: Lines, rest: list[StationHypothesis], notes: list[StartNote] | None,
           override: bool = False) -> Project:
    """The project with station ``station`` started from hypothesis ``h`` (notes appended to ``notes``):
    ``pose`` and ``focal_cams`` name what is set; ``override``: also where the file gives a value (an
    alternative start, after the file's own values failed)."""
    spec = project.stations[station]
    params = spec.params.copy()
    orientation, tilt_x, tilt_y = station_angles(h.resection.R_world_sensor)
    found = dict(zip(("x", "y", "z"), h.resection.p_world_sensor.tolist()))
    found["orientation"] = orientation
    for n in pose:
        params[n] = found[n]
    level, freed = [], []
    if pose and (override or not set(LEVELLING) & spec.given) and (
            max(abs(tilt_x), abs(tilt_y)) > _LEVEL_RAD or bool(set(LEVELLING) & set(params.estimated_names()))):
        for n, v in zip(LEVELLING, (tilt_x, tilt_y)):
            params[n] = v
            level.append(n)
            if n not in params.estimated_names() and n not in spec.stated:
                params.set_state(n, Free())
                freed.append(n)
    stations = dict(project.stations)
    stations[station] = dataclasses.replace(spec, params=params)
    cameras = dict(project.cameras)
    for c in focal_cams:
        if c in h.focal_px and (override or "focal_px" not in cameras[c].given):
            cs = cameras[c]
            ps = cs.params.copy()
            ps["focal_px"] = float(h.focal_px[c])
            cameras[c] = dataclasses.replace(cs, params=ps, given=cs.given | {"focal_px"})
            if notes is not None:
                fov = deg_from_rad(2.0 * np.arctan(_camera_starts(project, [c], {})[c].width_px / 2.0
                                                   / h.focal_px[c]))
                notes.append(StartNote(c, ("focal_px",), f"{h.focal_px[c]:.1f} px (field of view {fov:.1f} deg), "
                                                         f"scanned in the resection of station {station}"))
    out = dataclasses.replace(project, stations=stations, cameras=cameras)
    if not spec.senses_stated and h.senses != (1.0, 1.0):
        out = with_reading_senses(out, {station: h.senses})
    if notes is not None:
        if pose:
            notes.append(StartNote(station, tuple(pose), _describe(h, lines, rest)))
        if level:
            why = (f"; freed: the vertical axis is not along the world's z (state {', '.join(freed)} in "
                   f"[stations.{station}] to decide)" if freed else "")
            notes.append(StartNote(station, tuple(level), f"{deg_from_rad(tilt_x):.2f}, {deg_from_rad(tilt_y):.2f} "
                                                          f"deg from the resection{why}"))
        if not spec.senses_stated and h.senses != (1.0, 1.0):
            notes.append(StartNote(station, ("senses",), (
                f"the readings fit only with {_sense_keys(h.senses, changed_only=True)} (detected; put it in "
                f"[stations.{station}] to state it)")))
    return out


def _sense_keys(senses, changed_only: bool = False) -> str:
    """The station keys that state ``senses`` (+1/-1 each), or only those that differ from the default."""
    return " and ".join(f'{key} = "{plus if s > 0 else minus}"' for (key, plus, minus), s in zip(_SENSE_WORDS, senses)
                        if not changed_only or s < 0)


def _check_stated_senses(station: str, spec, hyps: list[StationHypothesis]) -> list[StationHypothesis]:
    """The hypotheses under the stated senses (the readings are already read with them); InputError when the
    readings fit far better another way: the stated senses are wrong."""
    stated = [h for h in hyps if h.senses == (1.0, 1.0)]
    best = hyps[0]
    if best.senses != (1.0, 1.0) and (not stated or (
            stated[0].resection.score > 3.0 * best.resection.score
            and stated[0].resection.score > rad_from_deg(2.0))):
        actual = tuple(a * b for a, b in zip(spec.senses, best.senses))
        fit = f" (fit {_rms_text(stated[0].rms_rad)} RMS)" if stated else ""
        raise InputError(f"station {station!r}: the readings do not fit with {_sense_keys(spec.senses)} as the "
                         f"project states{fit}; they fit with {_sense_keys(actual)} "
                         f"({_rms_text(best.rms_rad)}): correct [stations.{station}], or leave the keys "
                         "out for calibrate to detect them")
    return stated or hyps


def starting_values(project: Project, role: str = "calibration") -> Starts:
    """Fill in the starting values the project leaves out (see the module docstring).  Raises InputError for
    a station or camera whose values are missing and cannot be computed (no lines of sight to 4 known
    points), naming what to give."""
    pointings = [pt for o in project.observations_for(role) if (pt := kinds.kind_of(o).pointings(o)) is not None]
    pointed = {s for pt in pointings for s in pt.station}
    used_cameras = {c for pt in pointings for c in pt.camera if c is not None}
    known = _known_points(project)
    work: list[tuple] = []
    pending: list[StartNote] = []  # values neither given nor computable
    focal_pending: set[str] = set()
    for s, spec in project.stations.items():
        if s not in pointed:
            continue
        lines = _lines(pointings, s, known)
        pose, focal = _needs(project, s, lines)
        focal = [c for c in focal if c not in focal_pending]
        try:
            cams = _camera_starts(project, {c for c in lines.camera if c is not None}, {})
            # stated senses are tried too: readings that fit only another way mean the statement is wrong
            hyps = station_hypotheses(spec.params.values, {c: m.values for c, m in spec.mounts.items()}, cams,
                                      lines, list(SENSES))
        except GeometryError as exc:
            what = [f"focal_px in [cameras.{c}]" for c in focal] + (
                [f"{', '.join(_KEYS[n] for n in pose)} (and tilt_x, tilt_y, azimuth_counts, elevation_counts "
                 f"where they matter) in [stations.{s}]"] if pose else [])
            if focal:
                raise InputError(f"station {s!r} cannot compute its starting values from its {len(lines)} line(s) "
                                 f"of sight to known points ({exc}): add known points, or give "
                                 f"{' and '.join(what)}") from None
            if pose:
                pending.append(StartNote(s, tuple(pose), f"not in the file and not computable ({exc}): they start "
                                                         f"at zero; give {what[0]}", computed=False))
            continue
        if spec.senses_stated:
            hyps = _check_stated_senses(s, spec, hyps)
        focal_pending.update(focal)
        every_pose = [n for n in POSE if _free(spec.params, n)]
        every_focal = sorted({c for c in lines.camera if c is not None and _free(project.cameras[c].params,
                                                                                   "focal_px")})
        work.append((s, pose, focal, lines, hyps, every_pose, every_focal))
    for c in sorted(used_cameras - focal_pending):
        if "focal_px" not in project.cameras[c].given:
            raise InputError(f"camera {c!r} has no focal_px, and no station carrying it has lines of sight to "
                             f"known points to compute one from; give focal_px in [cameras.{c}]")
    notes: list[StartNote] = list(pending)
    best = project
    for s, pose, focal, lines, hyps, _, _ in work:
        if pose or focal:
            best = _apply(best, s, hyps[0], pose, focal, lines, hyps[1:], notes)
    # Alternatives for a restart: every free pose and focal length from the computed hypotheses, the file's
    # values too (they may be what put the solve in the wrong basin); the best hypothesis first where the
    # file gave values, then the next ones.
    gave = any(set(ep) - set(p) or set(ef) - set(f) for _, p, f, _, _, ep, ef in work)
    alternatives = []
    for k in range(0 if gave else 1, _ALTERNATIVES + 1):
        if k and not any(len(w[4]) > k for w in work):
            break
        alt = project
        for s, _, _, lines, hyps, every_pose, every_focal in work:
            alt = _apply(alt, s, hyps[min(k, len(hyps) - 1)], every_pose, every_focal, lines, [], None, True)
        alternatives.append(alt)
    return Starts(best, notes, alternatives, gave=gave)
