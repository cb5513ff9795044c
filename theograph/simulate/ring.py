"""A synthetic multi-station network: theodolite-cameras on a ring around a cloud of points.

Used by the factor benchmark (against GTSAM's built-in projection factor) and by tests.  Every
observation is its own image: the head is pointed so that the point lands at a random pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.model import camera_parameters, mount_parameters, project, readings_for_pixel, station_parameters
from theograph.model.parameters import N_MOUNT, N_STATION


@dataclass
class RingNetwork:
    """Truth and observations.  ``stations`` (S, 15), ``mounts`` (S, 6) the camera's mount on each station,
    ``camera`` (9,) Brown model, ``points`` (P, 3) m, per observation ``station`` (M,), ``point`` (M,)
    indices, readings ``a``, ``e`` (M,) rad, pixels ``uv`` (M, 2) with noise ``sigma_px``, and ``uv_true``
    (M, 2)."""

    stations: np.ndarray
    mounts: np.ndarray
    camera: np.ndarray
    points: np.ndarray
    station: np.ndarray
    point: np.ndarray
    a: np.ndarray
    e: np.ndarray
    uv_true: np.ndarray
    uv: np.ndarray
    sigma_px: float
    width: int
    height: int


def ring_network(n_observations: int, n_stations: int = 20, observations_per_point: int = 10,
                 radius_m: float = 60.0, sigma_px: float = 0.5, seed: int = 0) -> RingNetwork:
    rng = np.random.default_rng(seed)
    width, height = 1280, 1024
    n_points = max(1, n_observations // observations_per_point)
    stations = np.zeros((n_stations, N_STATION))
    mounts = np.zeros((n_stations, N_MOUNT))
    ang = np.linspace(0, 2 * np.pi, n_stations, endpoint=False)
    for s in range(n_stations):
        stations[s] = station_parameters({
            "x": radius_m * np.sin(ang[s]), "y": radius_m * np.cos(ang[s]), "z": 1.5 + rng.normal(0, 0.1),
            "orientation": rng.uniform(-np.pi, np.pi), "tilt_x": rng.normal(0, 3e-4),
            "tilt_y": rng.normal(0, 3e-4)}).values
        mounts[s] = mount_parameters({
            "mount_pitch": rng.normal(0, 0.01), "mount_yaw": rng.normal(0, 0.01), "mount_roll": rng.normal(0, 0.01),
            "ecc_x": rng.normal(0, 0.05), "ecc_y": rng.normal(0, 0.05), "ecc_z": rng.normal(0, 0.05)}).values
    camera = camera_parameters({"focal_px": 2500.0, "cx_px": 640.0, "cy_px": 512.0, "k1": -0.08, "k2": 0.02,
                                "p1": 1e-4, "p2": -2e-4}).values
    points = rng.uniform([-10, -10, 0], [10, 10, 15], (n_points, 3))
    point = np.resize(np.arange(n_points), n_observations)
    rng.shuffle(point)
    station = rng.integers(0, n_stations, n_observations)
    target = rng.uniform([100, 100], [width - 100, height - 100], (n_observations, 2))
    st, mt = stations[station], mounts[station]
    cam = np.broadcast_to(camera, (n_observations, camera.size))
    a, e = readings_for_pixel(st, mt, cam, points[point], target)
    uv_true = project(st, mt, cam, a, e, points[point], jacobians=False).uv
    uv = uv_true + rng.normal(0, sigma_px, uv_true.shape)
    return RingNetwork(stations, mounts, camera, points, station, point, a, e, uv_true, uv, sigma_px, width,
                       height)
