"""Direction-uncertainty maps: how well a calibration knows the world direction measured at a pixel.

A theodolite-camera measures a *direction*: the ray through pixel ``uv`` of the image taken at encoder
readings (A, E).  That direction depends on the calibration (station orientation and levelling, axis and
encoder errors, the camera's mount on the telescope, its intrinsics and lens), whose estimates carry a joint
covariance.  To first order the direction's error is ``delta = G dtheta`` with ``G`` its Jacobian over the
calibration parameters, so its covariance is ``G Sigma_cal G^T`` (2 x 2, on the sphere) — the propagation
:class:`theograph.intersection.CalibrationCovariance` does for intersections.  The encoder readings are
taken as given: the maps hold the calibration's share of a measured direction's error only (add the
reading and pixel noise of the measurement itself to get a single measurement's).

The direction at a pixel is the inverse of the model's projection of a direction
(:func:`theograph.model.directions.project_direction`, which ignores where the camera is, as a direction
must): Newton's method finds the unit ``d`` whose image is ``uv``; its Jacobian follows by implicit
differentiation of ``uv(d, theta) = uv``: ``d delta / d theta = -(d uv / d delta)^-1 d uv / d theta``, from
the model's analytic Jacobians.

Components on the sphere are angles (rad inside, arc seconds at the edges) along two tangent directions at
``d``: *horizontal* (towards increasing world azimuth, clockwise from north) and *up* (towards the zenith).
An error ellipse is given by its semi-axes (1 sigma, ``major`` >= ``minor``) and the ``orientation`` of
its major axis from the horizontal towards up.  A horizontal angle at elevation ``el`` is the horizontal
component over ``cos(el)``.

:func:`maps_section` makes the result file's ``direction_uncertainty`` section (schema :data:`SCHEMA`,
described in docs/direction-uncertainty.md) from a calibration and its covariance, which
:mod:`theograph.project.direction_maps` obtains from a result file or a solve): for every camera on its station, the ellipses over an image
grid at one pointing and over a grid of pointings (azimuth x elevation readings) at chosen pixels, in both
faces (face right reads A + 180 deg, 180 deg - E).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError
from theograph.intersection import CalibrationCovariance, IntersectionStation
from theograph.model.directions import project_direction
from theograph.model.instrument import camera_pose
from theograph.model.parameters import INTRINSIC_INDEX, N_INTRINSICS, N_MOUNT, N_STATION, mount_name
from theograph.rotations import E_X, E_Z, cross
from theograph.units import arcsec_from_rad, deg_from_rad, rad_from_deg

SCHEMA = "theograph.direction_uncertainty/1"
FACES = ("left", "right")
DIGITS = 4  # decimals of the arc seconds and degrees written to the result file


@dataclass(frozen=True)
class MapSettings:
    """The grids of the maps.  ``pointing_deg``: the face-left readings (A, E) of the image map;
    ``image_grid``: (columns, rows) of pixels spanning the image, corners included; ``azimuth_deg``,
    ``elevation_deg``: the face-left readings of the pointing map; ``pixels``: (name, (u, v) px) of the
    pointing map, None for the principal point and the four corner pixels."""

    pointing_deg: tuple[float, float] = (0.0, 0.0)
    image_grid: tuple[int, int] = (9, 7)
    azimuth_deg: tuple[float, ...] = tuple(float(a) for a in range(0, 360, 45))
    elevation_deg: tuple[float, ...] = (-40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0)
    pixels: tuple | None = None

    def __post_init__(self):
        nu, nv = self.image_grid
        if int(nu) < 2 or int(nv) < 2:
            raise InputError(f"the image grid needs at least 2 x 2 pixels, got {self.image_grid!r}")
        if not self.azimuth_deg or not self.elevation_deg:
            raise InputError("the pointing map needs at least one azimuth and one elevation")


def face_readings(a_rad, e_rad, face: str):
    """Raw readings (N,) rad of the pointing whose face-left readings are ``a_rad``, ``e_rad`` (N,)."""
    if face == "left":
        return np.asarray(a_rad, float), np.asarray(e_rad, float)
    if face == "right":
        return np.asarray(a_rad, float) + np.pi, np.pi - np.asarray(e_rad, float)
    raise InputError(f"face must be 'left' or 'right', got {face!r}")


def tangent_basis(d_world: np.ndarray) -> np.ndarray:
    """Unit tangent directions (N, 3, 2) at unit directions ``d_world`` (N, 3): column 0 horizontal
    (towards increasing azimuth, clockwise from north: ``d x e_z``), column 1 up (``t_h x d``).  At the
    zenith or nadir the horizontal one is ``e_x`` (east)."""
    d = np.asarray(d_world, float)
    h = cross(d, np.broadcast_to(E_Z, d.shape))
    n = np.linalg.norm(h, axis=-1, keepdims=True)
    h = np.where(n > 1e-9, h / np.where(n > 0, n, 1.0), np.broadcast_to(E_X, d.shape))
    up = cross(h, d)
    return np.stack([h, up], axis=-1)


def _rows(st: IntersectionStation, n: int):
    return (np.broadcast_to(st.station, (n, N_STATION)), np.broadcast_to(st.mount, (n, N_MOUNT)),
            np.broadcast_to(st.camera, (n, st.camera.size)))


def pixel_directions(st: IntersectionStation, a_read, e_read, uv_px, iterations: int = 8,
                     tol_px: float = 1e-10) -> np.ndarray:
    """Unit world directions (N, 3) of the rays through the pixels ``uv_px`` (N, 2) of images taken at the
    raw readings ``a_read``, ``e_read`` (N,) rad by the camera station ``st`` (the exact inverse of
    :func:`~theograph.model.directions.project_direction`, by Newton's method from the undistorted
    pinhole ray)."""
    from theograph.starting.station import undistort

    if not st.is_camera:
        raise InputError(f"station {st.name!r} has no camera: its directions are its readings")
    uv = np.asarray(uv_px, float).reshape(-1, 2)
    n = uv.shape[0]
    a = np.broadcast_to(np.asarray(a_read, float), (n,))
    e = np.broadcast_to(np.asarray(e_read, float), (n,))
    S, M, C = _rows(st, n)
    c = st.camera
    f, asp = c[INTRINSIC_INDEX["focal_px"]], c[INTRINSIC_INDEX["aspect"]]
    xd = np.column_stack([(uv[:, 0] - c[INTRINSIC_INDEX["cx_px"]]) / f,
                          (uv[:, 1] - c[INTRINSIC_INDEX["cy_px"]]) / (f * asp)])
    xn = undistort(xd, c[N_INTRINSICS:], st.distortion)
    R_wc, _ = camera_pose(S, M, a, e)
    d = np.einsum("nij,nj->ni", R_wc, np.column_stack([xn, np.ones(n)]))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    for _ in range(iterations):
        pr = project_direction(S, M, C, a, e, d, st.distortion, jacobians=True, check_depth=False)
        r = uv - pr.uv
        if np.max(np.abs(r)) < tol_px:
            break
        B = tangent_basis(d)
        step = np.linalg.solve(pr.d_point @ B, r[:, :, None])[:, :, 0]
        d = d + np.einsum("nij,nj->ni", B, step)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d


@dataclass
class DirectionJacobian:
    """Directions at pixels and their derivatives: ``d_world`` (N, 3) unit world directions, ``basis``
    (N, 3, 2) the tangent directions (horizontal, up) of :func:`tangent_basis`, ``G`` (N, 2, P) the
    derivative of the direction's (horizontal, up) angles (rad) over the calibration parameters
    ``labels`` (P,) (internal units; :meth:`IntersectionStation.labels` order: station, mount, camera)."""

    d_world: np.ndarray
    basis: np.ndarray
    G: np.ndarray
    labels: list


def direction_jacobian(st: IntersectionStation, a_read, e_read, uv_px) -> DirectionJacobian:
    """The directions at ``uv_px`` (N, 2) px for raw readings ``a_read``, ``e_read`` (N,) rad and their
    Jacobian over the station's, mount's and camera's parameters (readings held as given)."""
    d = pixel_directions(st, a_read, e_read, uv_px)
    n = d.shape[0]
    S, M, C = _rows(st, n)
    a = np.broadcast_to(np.asarray(a_read, float), (n,))
    e = np.broadcast_to(np.asarray(e_read, float), (n,))
    pr = project_direction(S, M, C, a, e, d, st.distortion, jacobians=True, check_depth=False)
    B = tangent_basis(d)
    J_theta = np.concatenate([pr.d_station, pr.d_mount, pr.d_camera], axis=2)
    G = -np.linalg.solve(pr.d_point @ B, J_theta)
    return DirectionJacobian(d, B, G, st.labels())


def direction_covariance(jac: DirectionJacobian, covariance: CalibrationCovariance) -> np.ndarray:
    """Covariance (N, 2, 2) rad^2 of the (horizontal, up) angles of the directions, propagated from the
    calibration ``covariance`` (parameters it does not list are taken as exact)."""
    return covariance.propagate(jac.G, jac.labels)


def ellipses(cov2: np.ndarray):
    """(major, minor, orientation) (N,) of 2 x 2 covariances (N, 2, 2) rad^2 on the sphere: the 1-sigma
    semi-axes (rad) and the angle (rad, in (-pi/2, pi/2]) of the major axis from the horizontal towards up."""
    c = np.asarray(cov2, float)
    a, b, d = c[:, 0, 0], 0.5 * (c[:, 0, 1] + c[:, 1, 0]), c[:, 1, 1]
    mean, half = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
    major = np.sqrt(np.maximum(mean + half, 0.0))
    minor = np.sqrt(np.maximum(mean - half, 0.0))
    theta = 0.5 * np.arctan2(2.0 * b, a - d)
    theta = np.where(theta <= -np.pi / 2 + 1e-15, theta + np.pi, theta)
    return major, minor, theta


def default_pixels(st: IntersectionStation, image_size_px) -> list[tuple[str, tuple[float, float]]]:
    """The principal point and the four corner pixels (centres of the corner pixels) of an image of
    ``image_size_px`` (width, height)."""
    w, h = float(image_size_px[0]), float(image_size_px[1])
    c = st.camera
    return [("principal point", (float(c[INTRINSIC_INDEX["cx_px"]]), float(c[INTRINSIC_INDEX["cy_px"]]))),
            ("top left", (0.0, 0.0)), ("top right", (w - 1.0, 0.0)), ("bottom left", (0.0, h - 1.0)),
            ("bottom right", (w - 1.0, h - 1.0))]


def image_grid(image_size_px, grid=(9, 7)) -> tuple[np.ndarray, np.ndarray]:
    """Pixel columns u (nu,) and rows v (nv,) px spanning an image of ``image_size_px`` (width, height)."""
    return (np.linspace(0.0, float(image_size_px[0]) - 1.0, int(grid[0])),
            np.linspace(0.0, float(image_size_px[1]) - 1.0, int(grid[1])))


def _ellipse_entry(cov2: np.ndarray, shape) -> dict:
    major, minor, theta = ellipses(cov2)
    return {"major_arcsec": np.round(arcsec_from_rad(major), DIGITS).reshape(shape).tolist(),
            "minor_arcsec": np.round(arcsec_from_rad(minor), DIGITS).reshape(shape).tolist(),
            "orientation_deg": np.round(deg_from_rad(theta), DIGITS - 2).reshape(shape).tolist()}


def grid_maps(st: IntersectionStation, image_size_px, settings: MapSettings, entry) -> tuple[dict, dict]:
    """The two grids of a map of station ``st``'s camera, each a JSON-ready dictionary of its axes and, per face,
    ``entry(a_rad, e_rad, uv_px, shape)`` (readings (N,), pixels (N, 2), the grid's shape) evaluated on it:
    ``image`` (``u_px``, ``v_px``, ``pointing_deg``; shape (nv, nu)) and ``pointings`` (``azimuth_deg``,
    ``elevation_deg``, ``pixels``; shape (pixel, elevation, azimuth))."""
    u, v = image_grid(image_size_px, settings.image_grid)
    uu, vv = np.meshgrid(u, v)
    uv_img = np.column_stack([uu.ravel(), vv.ravel()])
    a0, e0 = (rad_from_deg(x) for x in settings.pointing_deg)
    pixels = list(settings.pixels) if settings.pixels is not None else default_pixels(st, image_size_px)
    az, el = rad_from_deg(np.asarray(settings.azimuth_deg, float)), rad_from_deg(np.asarray(settings.elevation_deg, float))
    P, nE, nA = len(pixels), el.size, az.size
    uv_pt = np.repeat(np.array([p[1] for p in pixels], float), nE * nA, axis=0)
    ee, aa = np.meshgrid(el, az, indexing="ij")
    a_pt, e_pt = np.tile(aa.ravel(), P), np.tile(ee.ravel(), P)
    image = {"pointing_deg": [float(x) for x in settings.pointing_deg], "u_px": np.round(u, 3).tolist(),
             "v_px": np.round(v, 3).tolist()}
    pointings = {"azimuth_deg": [float(x) for x in settings.azimuth_deg],
                 "elevation_deg": [float(x) for x in settings.elevation_deg],
                 "pixels": [{"name": name, "uv_px": [float(p[0]), float(p[1])]} for name, p in pixels]}
    for face in FACES:
        a, e = face_readings(np.full(uv_img.shape[0], a0), np.full(uv_img.shape[0], e0), face)
        image[face] = entry(a, e, uv_img, (v.size, u.size))
        a, e = face_readings(a_pt, e_pt, face)
        pointings[face] = entry(a, e, uv_pt, (P, nE, nA))
    return image, pointings


def camera_maps(st: IntersectionStation, image_size_px, covariance: CalibrationCovariance,
                settings: MapSettings = MapSettings()) -> dict:
    """The maps of one camera station as a JSON-ready dictionary (see the module docstring):
    ``image`` (the grid's ``u_px``, ``v_px``, the ``pointing_deg`` and per face ellipses (nv, nu)) and
    ``pointings`` (``azimuth_deg``, ``elevation_deg``, ``pixels`` and per face ellipses
    (pixel, elevation, azimuth))."""
    def entry(a, e, uv, shape):
        return _ellipse_entry(direction_covariance(direction_jacobian(st, a, e, uv), covariance), shape)

    image, pointings = grid_maps(st, image_size_px, settings, entry)
    return {"station": st.name, "camera": st.camera_name, "distortion": st.distortion,
            "image_size_px": [float(image_size_px[0]), float(image_size_px[1])], "image": image,
            "pointings": pointings}


def camera_stations(cal) -> list[IntersectionStation]:
    """One :class:`IntersectionStation` per camera mount of a calibration
    (:class:`theograph.project.intersection.CalibrationSource`), in the file's mount order."""
    out = []
    for m, mount in cal.mounts.items():
        st, _, cam = m.partition("/")
        if st in cal.stations and cam in cal.cameras:
            vec, dist = cal.cameras[cam]
            out.append(IntersectionStation(st, cal.stations[st], vec, dist, cam, mount))
    return out


def image_size_of(st: IntersectionStation, image_size_px: dict | None) -> tuple[tuple[float, float], bool]:
    """((width, height) px of the camera's images, whether assumed): from ``image_size_px`` (camera name
    -> (width, height)), else twice the principal point."""
    wh = (image_size_px or {}).get(st.camera_name)
    if wh and wh[0] and wh[1]:
        return (float(wh[0]), float(wh[1])), False
    c = st.camera
    return (2.0 * float(c[INTRINSIC_INDEX["cx_px"]]) + 1.0, 2.0 * float(c[INTRINSIC_INDEX["cy_px"]]) + 1.0), True


def _mapped_stations(cal) -> list[IntersectionStation]:
    stations = camera_stations(cal)
    if not stations:
        raise InputError(f"the calibration {cal.source} has no camera on a station: no direction maps")
    return stations


def map_variables(cal) -> list[str]:
    """The variables whose covariance the maps of ``cal`` (a
    :class:`theograph.project.intersection.CalibrationSource`) need: each camera's station, mount and camera.
    Raises InputError when the calibration has no camera on a station."""
    return list(dict.fromkeys(n for st in _mapped_stations(cal) for n in (st.name, st.mount_name, st.camera_name)))


def maps_section(cal, cov: CalibrationCovariance, how: str, image_size_px: dict | None = None,
                 settings: MapSettings = MapSettings()) -> dict:
    """The ``direction_uncertainty`` section of a result file for ``cal`` (a
    :class:`theograph.project.intersection.CalibrationSource`) with ``cov`` the covariance of its
    :func:`map_variables` and ``how`` the words saying where it came from
    (:func:`theograph.project.direction_maps.direction_maps` gets both from any form of calibration).
    ``image_size_px``: camera name -> (width, height) (else twice the principal point, noted)."""
    notes, cameras = [], {}
    for st in _mapped_stations(cal):
        size, assumed = image_size_of(st, image_size_px)
        if assumed:
            notes.append(f"camera {st.camera_name}: image size not given, assumed {size[0]:.0f} x {size[1]:.0f} px "
                         "(twice the principal point)")
        cameras[mount_name(st.name, st.camera_name)] = camera_maps(st, size, cov, settings)
    vf = (cal.data.get("statistics") or {}).get("variance_factor")
    return {"schema": SCHEMA,
            "what": "1-sigma error ellipse on the sphere of the world direction measured at a pixel, from the "
                    "calibration's covariance alone (encoder readings and pixel as given)",
            "units": {"major": "arcsec", "minor": "arcsec", "orientation": "deg from the horizontal towards up",
                      "pointing": "deg, face-left readings (face right: A + 180, 180 - E)"},
            "layout": {"image": "[v][u]", "pointings": "[pixel][elevation][azimuth]"},
            "covariance": how,
            "covariance_scale": "a priori (multiply by sigma0 for a-posteriori values)",
            "sigma0": None if vf is None else float(np.sqrt(vf)),
            "cameras": cameras, "notes": notes}
