"""Named instrument parameters and their states (free, fixed, or under a prior).

A theodolite-camera has two parameter vectors:

- the *station* vector (:data:`STATION_PARAMETERS`): where the rotation centre is, how the instrument is
  oriented and levelled, its axis errors, its encoder errors, and how the camera is mounted on the telescope;
- the *camera* vector (:data:`CAMERA_PARAMETERS`): the intrinsics in OpenCV's convention.

Values are in radians, metres, pixels or plain numbers (``unit`` says which); each has a default state.
See docs/conventions.md for the exact meaning and sign of every parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.errors import InputError


@dataclass(frozen=True)
class ParameterSpec:
    name: str
    unit: str  # 'rad', 'm', 'px' or '1'
    description: str
    default_free: bool


STATION_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("x", "m", "world x (east) of the rotation centre, p_world_station[0]", True),
    ParameterSpec("y", "m", "world y (north) of the rotation centre, p_world_station[1]", True),
    ParameterSpec("z", "m", "world z (up) of the rotation centre, p_world_station[2]", True),
    ParameterSpec("orientation", "rad", "world azimuth (clockwise from +y/north) of the horizontal circle zero", True),
    ParameterSpec("tilt_x", "rad", "levelling error: rotation of the vertical axis about the station x axis", False),
    ParameterSpec("tilt_y", "rad", "levelling error: rotation of the vertical axis about the station y axis", False),
    ParameterSpec("index_error", "rad", "vertical index error, added to the elevation reading", False),
    ParameterSpec("trunnion_tilt", "rad", "tilt of the trunnion (horizontal) axis; positive: right end low (face left)", False),
    ParameterSpec("collimation", "rad", "telescope line of sight to the right of the trunnion normal (face left)", False),
    ParameterSpec("scale_a", "1", "azimuth encoder scale error (fraction: 0.01 = 1 %)", False),
    ParameterSpec("ecc_a_cos", "rad", "azimuth circle eccentricity, cos(A) term of the once-per-revolution error", False),
    ParameterSpec("ecc_a_sin", "rad", "azimuth circle eccentricity, sin(A) term", False),
    ParameterSpec("scale_e", "1", "elevation encoder scale error (fraction)", False),
    ParameterSpec("ecc_e_cos", "rad", "elevation circle eccentricity, cos(E) term", False),
    ParameterSpec("ecc_e_sin", "rad", "elevation circle eccentricity, sin(E) term", False),
    ParameterSpec("mount_pitch", "rad", "camera mount rotation about the telescope x (trunnion) axis", True),
    ParameterSpec("mount_yaw", "rad", "camera mount rotation about the telescope y (down) axis", True),
    ParameterSpec("mount_roll", "rad", "camera mount rotation about the line of sight", True),
    ParameterSpec("ecc_x", "m", "projection centre offset from the rotation centre along telescope x (right)", False),
    ParameterSpec("ecc_y", "m", "projection centre offset along telescope y (down)", False),
    ParameterSpec("ecc_z", "m", "projection centre offset along the line of sight", False),
)

CAMERA_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("focal_px", "px", "focal length fx in pixels", True),
    ParameterSpec("aspect", "1", "fy / fx (1 for square pixels: one focal length)", False),
    ParameterSpec("cx_px", "px", "principal point u", False),
    ParameterSpec("cy_px", "px", "principal point v", False),
    ParameterSpec("k1", "1", "radial distortion k1 (Brown/OpenCV), or k of document 000 eq (24)", False),
    ParameterSpec("k2", "1", "radial distortion k2 (Brown/OpenCV)", False),
    ParameterSpec("p1", "1", "tangential distortion p1 (Brown/OpenCV)", False),
    ParameterSpec("p2", "1", "tangential distortion p2 (Brown/OpenCV)", False),
    ParameterSpec("k3", "1", "radial distortion k3 (Brown/OpenCV)", False),
)

STATION_NAMES = tuple(p.name for p in STATION_PARAMETERS)
CAMERA_NAMES = tuple(p.name for p in CAMERA_PARAMETERS)
STATION_INDEX = {n: i for i, n in enumerate(STATION_NAMES)}
CAMERA_INDEX = {n: i for i, n in enumerate(CAMERA_NAMES)}
N_STATION = len(STATION_NAMES)
N_CAMERA = len(CAMERA_NAMES)

DISTORTION_MODELS = ("brown", "image_radial")
# Parameters each distortion model uses; the others have no effect and are fixed at zero.
DISTORTION_USES = {
    "brown": ("k1", "k2", "p1", "p2", "k3"),
    "image_radial": ("k1",),
}


@dataclass(frozen=True)
class Free:
    """The parameter is estimated with no prior information."""


@dataclass(frozen=True)
class Fixed:
    """The parameter is held at its value."""


@dataclass(frozen=True)
class Prior:
    """The parameter is estimated under a Gaussian prior N(value, sigma^2), in internal units."""

    value: float
    sigma: float

    def __post_init__(self):
        if not np.isfinite(self.value) or not np.isfinite(self.sigma) or self.sigma <= 0:
            raise InputError(f"a prior needs a finite value and a positive sigma, got value={self.value!r}, "
                             f"sigma={self.sigma!r}")


State = Free | Fixed | Prior

_NAMES: dict[int, tuple] = {}


def _names_of(specs: tuple) -> tuple[tuple[str, ...], dict[str, int]]:
    """The names of a spec tuple and their positions, made once per tuple (a station's fix/free calls look
    names up thousands of times while a network is built)."""
    hit = _NAMES.get(id(specs))
    if hit is None:  # an entry holds its tuple, so its id is not reused while it is cached
        if len(_NAMES) > 256:  # spec tuples of a user's own: keep the cache small
            _NAMES.clear()
        names = tuple(sp.name for sp in specs)
        hit = _NAMES[id(specs)] = (specs, names, {n: i for i, n in enumerate(names)})
    return hit[1], hit[2]


@dataclass
class ParameterSet:
    """Values and states of one named parameter vector (a station's or a camera's).

    ``values``: shape (P,), internal units; ``states``: one :data:`State` per name.
    """

    specs: tuple[ParameterSpec, ...]
    values: np.ndarray
    states: dict[str, State] = field(default_factory=dict)

    def __post_init__(self):
        self.specs = tuple(self.specs)  # immutable: its names are cached by identity
        self.values = np.array(self.values, dtype=float).reshape(-1)
        if self.values.shape != (len(self.specs),):
            raise InputError(f"expected {len(self.specs)} parameter values, got shape {self.values.shape}")
        if not np.all(np.isfinite(self.values)):
            bad = [s.name for s, v in zip(self.specs, self.values) if not np.isfinite(v)]
            raise InputError(f"non-finite parameter values: {bad}")
        names = self.names
        for name in self.states:
            if name not in names:
                raise InputError(f"unknown parameter {name!r}; known: {', '.join(names)}")
        for spec in self.specs:
            self.states.setdefault(spec.name, Free() if spec.default_free else Fixed())

    @property
    def names(self) -> tuple[str, ...]:
        return _names_of(self.specs)[0]

    def index(self, name: str) -> int:
        try:
            return _names_of(self.specs)[1][name]
        except KeyError:
            raise InputError(f"unknown parameter {name!r}; known: {', '.join(self.names)}") from None

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.index(name)])

    def __setitem__(self, name: str, value: float) -> None:
        if not np.isfinite(value):
            raise InputError(f"parameter {name!r} must be finite, got {value!r}")
        self.values[self.index(name)] = float(value)

    def set_state(self, name: str, state: State) -> None:
        self.index(name)
        self.states[name] = state

    def free(self, *names: str) -> ParameterSet:
        for n in names:
            self.set_state(n, Free())
        return self

    def fix(self, *names: str) -> ParameterSet:
        for n in names:
            self.set_state(n, Fixed())
        return self

    def prior(self, name: str, value: float | None = None, sigma: float = 1.0) -> ParameterSet:
        self.set_state(name, Prior(self[name] if value is None else float(value), float(sigma)))
        return self

    @property
    def estimated_mask(self) -> np.ndarray:
        """Boolean mask (P,) of parameters that are variables of the adjustment (free or under a prior)."""
        return np.array([not isinstance(self.states[n], Fixed) for n in self.names])

    def estimated_names(self) -> tuple[str, ...]:
        return tuple(n for n, m in zip(self.names, self.estimated_mask) if m)

    def copy(self) -> ParameterSet:
        return ParameterSet(self.specs, self.values.copy(), dict(self.states))


def station_parameters(values: dict[str, float] | None = None, **states: State) -> ParameterSet:
    """A station :class:`ParameterSet` with zeros except ``values`` (internal units) and default states."""
    vec = np.zeros(N_STATION)
    for name, v in (values or {}).items():
        if name not in STATION_INDEX:
            raise InputError(f"unknown station parameter {name!r}; known: {', '.join(STATION_NAMES)}")
        vec[STATION_INDEX[name]] = v
    return ParameterSet(STATION_PARAMETERS, vec, dict(states))


def camera_parameters(values: dict[str, float] | None = None, distortion: str = "brown",
                      **states: State) -> ParameterSet:
    """A camera :class:`ParameterSet`; aspect defaults to 1, everything else to 0 except ``values``."""
    if distortion not in DISTORTION_MODELS:
        raise InputError(f"unknown distortion model {distortion!r}; expected one of {DISTORTION_MODELS}")
    vec = np.zeros(N_CAMERA)
    vec[CAMERA_INDEX["aspect"]] = 1.0
    for name, v in (values or {}).items():
        if name not in CAMERA_INDEX:
            raise InputError(f"unknown camera parameter {name!r}; known: {', '.join(CAMERA_NAMES)}")
        vec[CAMERA_INDEX[name]] = v
    return ParameterSet(CAMERA_PARAMETERS, vec, dict(states))
