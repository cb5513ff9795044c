"""The in-memory project: what a project file describes, validated and in internal units."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from theograph.kinds.base import Observations
from theograph.model.parameters import ParameterSet
from theograph.project.control import ApproximatePoints, ControlPoints, GivenPoses

SCHEMA = "theograph.project/1"

@dataclass
class FrameSpec:
    """The world frame: a local east-north-up frame at ``origin`` (in ``crs`` units), or None for purely
    local coordinates.  ``frame`` is the :class:`theograph.geodesy.LocalFrame`."""

    crs: str
    origin: tuple[float, float, float]
    allow_ballpark: bool = False
    frame: object = None


@dataclass
class CameraSpec:
    name: str
    params: ParameterSet
    distortion: str = "brown"
    width_px: int | None = None
    height_px: int | None = None
    description: str = ""
    given: frozenset = frozenset()  # the parameters whose values its table gives (the others start at defaults)


@dataclass
class StationSpec:
    """A station: its own parameters and, per camera it carries, that camera's mount parameters; ``stated``
    the parameters whose state the project file gives (the others have their default state)."""

    name: str
    params: ParameterSet
    mounts: dict[str, ParameterSet] = field(default_factory=dict)
    description: str = ""
    stated: frozenset = frozenset()  # the parameters its table names in free, fixed or prior
    given: frozenset = frozenset()  # the parameters (station and mounts) whose values its tables give
    # (+1 or -1, +1 or -1): the azimuth reading counts clockwise (+1) or counterclockwise seen from above the
    # head, the elevation reading up (+1) or down; readings are multiplied by them when read
    senses: tuple = (1.0, 1.0)
    senses_stated: bool = False  # azimuth_counts or elevation_counts is in its table
    @property
    def cameras(self) -> list[str]:
        return list(self.mounts)

    @property
    def camera(self) -> str | None:
        """The station's camera when it carries exactly one (images then need not name it)."""
        return next(iter(self.mounts)) if len(self.mounts) == 1 else None


def held_as_a_place(params: ParameterSet, stated) -> ParameterSet:
    """A station's parameters where the observations use it only as a place (distances, direction sets,
    baselines start or end at its rotation centre): nothing observes its circles or axes, so every parameter
    but the position that its table leaves in the default state (not in ``stated``) is held (a copy)."""
    ps = params.copy()
    return ps.fix(*[n for n in ps.estimated_names() if n not in ("x", "y", "z") and n not in stated])


@dataclass
class SolverSpec:
    method: str = "lm"
    max_iterations: int = 100
    relative_tolerance: float = 1e-10
    on_deficiency: str = "raise"


@dataclass
class DatumSpec:
    """How a calibration's network is fixed (``[datum]``): ``kind`` 'given' (by control points, fixed points
    or fixed stations, as the project states them) or 'free' (inner constraints, minimum norm of the
    corrections, on ``points``, default every estimated point); ``scale`` 'auto' (part of the datum where the
    data leave it free), 'free' (it must be: an error where scale bars or distances fix it) or 'observed' (it
    must not be: an error where nothing observes it).  ``where``: locates the table for errors."""

    kind: str = "given"
    points: tuple[str, ...] | None = None
    scale: str = "auto"
    where: object = None  # (TomlDocument, key path) of the [datum] table


@dataclass
class Project:
    """A validated project.  ``observations`` in file order; ``control`` may be None."""

    path: Path
    name: str
    description: str = ""
    frame: FrameSpec | None = None
    cameras: dict[str, CameraSpec] = field(default_factory=dict)
    stations: dict[str, StationSpec] = field(default_factory=dict)
    control: ControlPoints | None = None
    approximate: ApproximatePoints | None = None
    observations: list[Observations] = field(default_factory=list)
    solver: SolverSpec = field(default_factory=SolverSpec)
    datum: DatumSpec = field(default_factory=DatumSpec)
    poses: GivenPoses | None = None  # [poses]: exterior orientations of free images

    @property
    def directory(self) -> Path:
        return self.path.parent

    def observations_for(self, role: str) -> list[Observations]:
        return [o for o in self.observations if o.role == role]

    def _relative(self, path) -> str:
        """A file the project names, relative to the project file's directory where it lies below it."""
        try:
            return Path(path).resolve().relative_to(self.directory.resolve()).as_posix()
        except ValueError:
            return str(path)

    def summary(self) -> dict:
        """The project section of a result file."""
        out = {"schema": SCHEMA, "name": self.name, "file": str(self.path.resolve()), "description": self.description,
               "stations": {n: {"cameras": s.cameras} for n, s in self.stations.items()},
               "cameras": {n: {"distortion": c.distortion, "width_px": c.width_px, "height_px": c.height_px}
                           for n, c in self.cameras.items()},
               "observations": [{"type": o.kind, "file": self._relative(o.path), "name": o.name, "role": o.role,
                                 "count": len(o)} for o in self.observations]}
        if self.control is not None:
            out["control"] = {"file": self._relative(self.control.path), "crs": self.control.crs,
                              "count": len(self.control)}
        if self.poses is not None:
            out["poses"] = {"file": self._relative(self.poses.path), "count": len(self.poses)}
        if self.frame is not None:
            out["frame"] = {"crs": self.frame.crs, "origin": list(self.frame.origin)}
        else:
            out["frame"] = {"crs": "local"}
        return out
