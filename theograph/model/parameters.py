"""Named instrument parameters and their states (free, fixed, or under a prior).

A theodolite-camera has three parameter vectors:

- the *station* vector (:data:`STATION_PARAMETERS`): where the rotation centre is, how the instrument is
  oriented and levelled, its axis errors and its encoder errors;
- the *mount* vector (:data:`MOUNT_PARAMETERS`): how one camera sits on the telescope (rotation and
  projection-centre offset), one per camera a station carries;
- the *camera* vector (:func:`camera_specs`): the intrinsics in OpenCV's convention followed by the
  coefficients of its distortion model (:mod:`theograph.model.distortion`).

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
    ParameterSpec("tilt_x", "rad", "levelling: rotation of the vertical axis about the station x axis (small for a levelled instrument, any angle for a head mounted on its side)", False),
    ParameterSpec("tilt_y", "rad", "levelling: rotation of the vertical axis about the station y axis (pi for a head mounted upside down)", False),
    ParameterSpec("index_error", "rad", "vertical index error, added to the elevation reading", False),
    ParameterSpec("trunnion_tilt", "rad", "tilt of the trunnion (horizontal) axis; positive: right end low (face left)", False),
    ParameterSpec("collimation", "rad", "telescope line of sight to the right of the trunnion normal (face left)", False),
    ParameterSpec("scale_a", "1", "azimuth encoder scale error (fraction: 0.01 = 1 %)", False),
    ParameterSpec("ecc_a_cos", "rad", "azimuth circle eccentricity, cos(A) term of the once-per-revolution error", False),
    ParameterSpec("ecc_a_sin", "rad", "azimuth circle eccentricity, sin(A) term", False),
    ParameterSpec("scale_e", "1", "elevation encoder scale error (fraction)", False),
    ParameterSpec("ecc_e_cos", "rad", "elevation circle eccentricity, cos(E) term", False),
    ParameterSpec("ecc_e_sin", "rad", "elevation circle eccentricity, sin(E) term", False),
)

MOUNT_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("mount_pitch", "rad", "camera mount rotation about the telescope x (trunnion) axis", True),
    ParameterSpec("mount_yaw", "rad", "camera mount rotation about the telescope y (down) axis", True),
    ParameterSpec("mount_roll", "rad", "camera mount rotation about the line of sight", True),
    ParameterSpec("ecc_x", "m", "projection centre offset from the rotation centre along telescope x (right)", False),
    ParameterSpec("ecc_y", "m", "projection centre offset along telescope y (down)", False),
    ParameterSpec("ecc_z", "m", "projection centre offset along the line of sight", False),
)

INTRINSIC_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("focal_px", "px", "focal length fx in pixels", True),
    ParameterSpec("aspect", "1", "fy / fx (1 for square pixels: one focal length)", False),
    ParameterSpec("cx_px", "px", "principal point u", False),
    ParameterSpec("cy_px", "px", "principal point v", False),
)
N_INTRINSICS = len(INTRINSIC_PARAMETERS)
INTRINSIC_INDEX = {p.name: i for i, p in enumerate(INTRINSIC_PARAMETERS)}

_CAMERA_SPECS: dict[str, tuple[ParameterSpec, ...]] = {}


def camera_specs(distortion: str = "brown") -> tuple[ParameterSpec, ...]:
    """The camera parameter specs of a distortion model: the intrinsics, then the model's coefficients
    (one tuple per model, the same object at every call)."""
    hit = _CAMERA_SPECS.get(distortion)
    if hit is None:
        from theograph.model.distortion import get

        model = get(distortion)
        hit = _CAMERA_SPECS[distortion] = INTRINSIC_PARAMETERS + tuple(
            ParameterSpec(c.name, "1", f"{c.description} ({distortion})", False) for c in model.coefficients)
    return hit


def camera_index(distortion: str = "brown") -> dict[str, int]:
    """Positions of the parameters in a camera vector of ``distortion``."""
    return {p.name: i for i, p in enumerate(camera_specs(distortion))}


def camera_size(distortion: str = "brown") -> int:
    return len(camera_specs(distortion))


def distortion_of(specs) -> str:
    """The distortion model whose camera specs are ``specs``."""
    from theograph.model.distortion import MODELS

    for name in MODELS:
        if camera_specs(name) == tuple(specs):
            return name
    raise InputError(f"no distortion model has the camera parameters {[s.name for s in specs]}")


CAMERA_PARAMETERS = camera_specs("brown")  # the default model's
STATION_NAMES = tuple(p.name for p in STATION_PARAMETERS)
MOUNT_NAMES = tuple(p.name for p in MOUNT_PARAMETERS)
CAMERA_NAMES = tuple(p.name for p in CAMERA_PARAMETERS)
STATION_INDEX = {n: i for i, n in enumerate(STATION_NAMES)}
MOUNT_INDEX = {n: i for i, n in enumerate(MOUNT_NAMES)}
CAMERA_INDEX = {n: i for i, n in enumerate(CAMERA_NAMES)}
N_STATION = len(STATION_NAMES)
N_MOUNT = len(MOUNT_NAMES)
N_CAMERA = len(CAMERA_NAMES)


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
# one instance of each stateless state, shared by every parameter set's default states (they are frozen)
_FREE, _FIXED = Free(), Fixed()


def _spec_tables(specs: tuple) -> tuple:
    """(specs, names, {name: position}, {name: default state}) of a spec tuple, made once per tuple (a
    station's fix/free calls look names up thousands of times while a network is built)."""
    hit = _NAMES.get(id(specs))
    if hit is None:  # an entry holds its tuple, so its id is not reused while it is cached
        if len(_NAMES) > 256:  # spec tuples of a user's own: keep the cache small
            _NAMES.clear()
        names = tuple(sp.name for sp in specs)
        hit = _NAMES[id(specs)] = (specs, names, {n: i for i, n in enumerate(names)},
                                   {sp.name: _FREE if sp.default_free else _FIXED for sp in specs})
    return hit


def _names_of(specs: tuple) -> tuple[tuple[str, ...], dict[str, int]]:
    """The names of a spec tuple and their positions (cached, see :func:`_spec_tables`)."""
    hit = _spec_tables(specs)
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
        self.specs = specs = tuple(self.specs)  # immutable: its names are cached by identity
        self.values = np.array(self.values, dtype=float).reshape(-1)
        if self.values.shape != (len(specs),):
            raise InputError(f"expected {len(specs)} parameter values, got shape {self.values.shape}")
        if not np.isfinite(self.values).all():
            bad = [s.name for s, v in zip(specs, self.values) if not np.isfinite(v)]
            raise InputError(f"non-finite parameter values: {bad}")
        _, names, index, defaults = _spec_tables(specs)
        states = self.states
        if not states:
            states.update(defaults)  # the defaults in the specs' order, as setdefault would add them
            return
        for name in states:
            if name not in index:
                raise InputError(f"unknown parameter {name!r}; known: {', '.join(names)}")
        for name, state in defaults.items():
            states.setdefault(name, state)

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

    def _set_states(self, names, state: State) -> ParameterSet:
        # set_state for each name, the names' table looked up once
        index, states = _names_of(self.specs)[1], self.states
        for n in names:
            if n not in index:
                self.index(n)  # raises, naming it
            states[n] = state
        return self

    def free(self, *names: str) -> ParameterSet:
        return self._set_states(names, _FREE)

    def fix(self, *names: str) -> ParameterSet:
        return self._set_states(names, _FIXED)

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
        # a copy of a valid set is valid: no need to check it again (snapshots copy thousands)
        out = object.__new__(ParameterSet)
        out.specs, out.values, out.states = self.specs, self.values.copy(), dict(self.states)
        return out


def _vector(specs, index: dict, values: dict | None, what: str, factory: str) -> np.ndarray:
    vec = np.zeros(len(specs))
    for name, v in (values or {}).items():
        if name not in index:
            hint = ""
            if name in MOUNT_INDEX and factory != "mount_parameters":
                hint = f" ({name!r} is a mount parameter: mount_parameters)"
            elif name in STATION_INDEX and factory != "station_parameters":
                hint = f" ({name!r} is a station parameter: station_parameters)"
            raise InputError(f"unknown {what} parameter {name!r}{hint}; known: {', '.join(index)}")
        vec[index[name]] = v
    return vec


def station_parameters(values: dict[str, float] | None = None, **states: State) -> ParameterSet:
    """A station :class:`ParameterSet` with zeros except ``values`` (internal units) and default states."""
    return ParameterSet(STATION_PARAMETERS, _vector(STATION_PARAMETERS, STATION_INDEX, values, "station",
                                                    "station_parameters"), dict(states))


def mount_parameters(values: dict[str, float] | None = None, **states: State) -> ParameterSet:
    """A camera mount :class:`ParameterSet` (how a camera sits on its station's telescope)."""
    return ParameterSet(MOUNT_PARAMETERS, _vector(MOUNT_PARAMETERS, MOUNT_INDEX, values, "mount",
                                                  "mount_parameters"), dict(states))


def camera_parameters(values: dict[str, float] | None = None, distortion: str = "brown",
                      **states: State) -> ParameterSet:
    """A camera :class:`ParameterSet` of ``distortion``'s parameters; aspect defaults to 1, everything else
    to 0 except ``values``."""
    specs = camera_specs(distortion)
    index = {p.name: i for i, p in enumerate(specs)}
    vec = _vector(specs, index, None, "camera", "camera_parameters")
    vec[INTRINSIC_INDEX["aspect"]] = 1.0
    for name, v in (values or {}).items():
        if name not in index:
            raise InputError(f"unknown camera parameter {name!r} for the {distortion!r} distortion model; "
                             f"known: {', '.join(index)}")
        vec[index[name]] = v
    return ParameterSet(specs, vec, dict(states))


# A theodolite-camera with one camera, as one vector: its station's parameters, then its camera's mount.
# (Project files write a one-camera station this way, and the reference documents model one.)
THEODOLITE_CAMERA_PARAMETERS = STATION_PARAMETERS + MOUNT_PARAMETERS
THEODOLITE_CAMERA_NAMES = STATION_NAMES + MOUNT_NAMES
THEODOLITE_CAMERA_INDEX = {n: i for i, n in enumerate(THEODOLITE_CAMERA_NAMES)}


def theodolite_camera_parameters(values: dict[str, float] | None = None, **states: State) -> ParameterSet:
    """A station and its one camera's mount as one :class:`ParameterSet` (21 parameters); see
    :func:`split_theodolite_camera`."""
    return ParameterSet(THEODOLITE_CAMERA_PARAMETERS,
                        _vector(THEODOLITE_CAMERA_PARAMETERS, THEODOLITE_CAMERA_INDEX, values, "theodolite-camera",
                                "theodolite_camera_parameters"), dict(states))


def split_theodolite_camera(ps: ParameterSet) -> tuple[ParameterSet, ParameterSet]:
    """(station, mount) parameter sets of a :func:`theodolite_camera_parameters` set (values and states)."""
    if tuple(ps.specs) != THEODOLITE_CAMERA_PARAMETERS:
        raise InputError(f"expected station and mount parameters, got {list(ps.names)}")
    n = N_STATION
    st = ParameterSet(STATION_PARAMETERS, ps.values[:n].copy(),
                      {k: v for k, v in ps.states.items() if k in STATION_INDEX})
    mt = ParameterSet(MOUNT_PARAMETERS, ps.values[n:].copy(), {k: v for k, v in ps.states.items() if k in MOUNT_INDEX})
    return st, mt


def join_theodolite_camera(station: ParameterSet, mount: ParameterSet) -> ParameterSet:
    """Inverse of :func:`split_theodolite_camera`."""
    return ParameterSet(THEODOLITE_CAMERA_PARAMETERS, np.concatenate([station.values, mount.values]),
                        {**station.states, **mount.states})


def mount_name(station: str, camera: str) -> str:
    """The name of the mount variable of ``camera`` on ``station``: ``'S1/C1'``."""
    return f"{station}/{camera}"


def split_station_values(values: dict[str, float]) -> tuple[dict[str, float], dict[str, float]]:
    """Split a dict of station and mount parameter values into the two."""
    st = {k: v for k, v in values.items() if k not in MOUNT_INDEX}
    mt = {k: v for k, v in values.items() if k in MOUNT_INDEX}
    return st, mt


def parameter_values(ps, names, what: str) -> np.ndarray:
    """The values (n,) of a :class:`ParameterSet` with parameters ``names`` or of an (n,) array; InputError
    naming ``what`` for anything else."""
    if isinstance(ps, ParameterSet):
        if ps.names != names:
            raise InputError(f"expected {what} parameters, got {list(ps.names)}")
        return ps.values
    v = np.asarray(ps, float).reshape(-1)
    if v.shape != (len(names),):
        raise InputError(f"expected {len(names)} {what} parameter values, got shape {v.shape}")
    return v
