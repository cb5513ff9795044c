"""One theodolite-camera observing surveyed control points: the foundation's simulation scenario.

Each control point is imaged several times with the head pointed so that the point lands at different places
in the frame (centre and towards the corners), face left and optionally face right.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.model import (
    ParameterSet,
    camera_parameters,
    mount_parameters,
    project,
    readings_for_pixel,
    station_parameters,
)
from theograph.model.parameters import split_station_values


@dataclass
class SingleStationScenario:
    """Truth and observations.  ``points`` (P, 3) m world; per image: ``point`` (M,) index, readings
    ``a``, ``e`` (M,) rad, pixels ``uv`` (M, 2) with noise ``sigma_px``; ``face`` (M,) 'left'/'right'."""

    station: ParameterSet
    mount: ParameterSet
    camera: ParameterSet
    points: np.ndarray
    point: np.ndarray
    a: np.ndarray
    e: np.ndarray
    uv: np.ndarray
    uv_true: np.ndarray
    sigma_px: float
    face: np.ndarray
    width: int = 1280
    height: int = 1024
    distortion: str = "brown"
    point_names: list[str] = field(default_factory=list)


DEFAULT_TRUTH = {"x": 1.20, "y": -0.80, "z": 1.55, "orientation": 0.35, "mount_pitch": 0.012,
                 "mount_yaw": -0.018, "mount_roll": 0.007}
DEFAULT_CAMERA = {"focal_px": 6000.0, "cx_px": 652.0, "cy_px": 498.0, "k1": 0.15}


def single_station(seed: int = 0, sigma_px: float = 0.3, face_right: bool = False, n_points: int = 9,
                   station: dict | None = None, camera: dict | None = None, distance_m: float = 100.0,
                   placements: int = 5, width: int = 1280, height: int = 1024) -> SingleStationScenario:
    rng = np.random.default_rng(seed)
    st_values, mount_values = split_station_values({**DEFAULT_TRUTH, **(station or {})})
    st = station_parameters(st_values)
    mt = mount_parameters(mount_values)
    cam = camera_parameters({**DEFAULT_CAMERA, **(camera or {})})
    side = int(np.ceil(np.sqrt(n_points)))
    grid = np.array([(x, z) for x in np.linspace(-30, 30, side) for z in np.linspace(-20, 40, side)])[:n_points]
    points = np.column_stack([grid[:, 0], np.full(len(grid), distance_m), grid[:, 1]]) + rng.normal(0, 2.0, (len(grid), 3))
    corners = np.array([[0.5, 0.5], [0.15, 0.15], [0.85, 0.15], [0.15, 0.85], [0.85, 0.85], [0.5, 0.15],
                        [0.5, 0.85], [0.15, 0.5], [0.85, 0.5]])[:placements] * [width, height]
    faces = ["left", "right"] if face_right else ["left"]
    idx, targets, face = [], [], []
    for j in range(len(points)):
        for f in faces:
            for c in corners:
                idx.append(j)
                targets.append(c + rng.normal(0, 5.0, 2))
                face.append(f)
    idx = np.array(idx)
    targets = np.array(targets)
    face = np.array(face)
    n = len(idx)
    S = np.repeat(st.values[None], n, 0)
    M = np.repeat(mt.values[None], n, 0)
    C = np.repeat(cam.values[None], n, 0)
    a0, e0 = readings_for_pixel(S, M, C, points[idx], targets)
    right = face == "right"
    if np.any(right):
        a_r, e_r = readings_for_pixel(S[right], M[right], C[right], points[idx[right]], targets[right],
                                      a0=a0[right] + np.pi, e0=np.pi - e0[right])
        a0[right], e0[right] = a_r, e_r
    uv_true = project(S, M, C, a0, e0, points[idx], jacobians=False).uv
    uv = uv_true + rng.normal(0, sigma_px, uv_true.shape)
    return SingleStationScenario(st, mt, cam, points, idx, a0, e0, uv, uv_true, sigma_px, face, width, height,
                                 point_names=[f"CP{j + 1}" for j in range(len(points))])
