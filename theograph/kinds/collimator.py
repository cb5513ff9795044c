"""Kind ``collimator``: document 001's star images at turntable angles (a camera calibrated in the lab).

Yuan Guoqin et al., "Laboratory calibration method of interior orientation elements" (patent CN102494698B,
2014): a collimator shows a star at infinity; the camera on the turntable is turned to angles
A, E and the star's image centroid (u, v) is measured.  The star is a fixed direction in the world frame
(``star_azimuth``, ``star_elevation``; default north, level), so the rows need no points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.collimator import CollimatorFactors
from theograph.files.csvfile import Column
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Ref, ResidualSpec, arcsec, degrees


@dataclass
class CollimatorObservations(Observations):
    """``station`` (the turntable), ``camera`` (M,); ``image`` (M,) names; ``a_rad``, ``e_rad`` (M,) turntable
    angles; ``uv_px`` (M, 2) star centroids; ``sigma_px`` (M, 2); ``reading_sigma_rad`` (M, 2) turntable
    angle noise or None; ``star_world`` (3,) unit direction to the star, world frame."""

    kind: ClassVar[str] = "collimator"
    station: list[str]
    image: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    sigma_px: np.ndarray
    camera: list[str | None]
    star_world: np.ndarray
    reading_sigma_rad: np.ndarray | None = None

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {s} {i}" for r, (s, i) in enumerate(zip(self.station, self.image))]


def star_direction(azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    """Unit vector (3,) world frame of the azimuth (clockwise from +y, north) and elevation."""
    ce = np.cos(elevation_rad)
    return np.array([np.sin(azimuth_rad) * ce, np.cos(azimuth_rad) * ce, np.sin(elevation_rad)])


class CollimatorKind(ObservationKind):
    name = "collimator"
    title = "star images (u, v) of a collimator at turntable angles A, E (a laboratory calibration)"
    constrains = ("the camera's principal distance, principal point and distortion; the turntable's zeros and "
                  "the camera's rotation on it (not its position: the star is at infinity)")
    columns = (
        Column("station", "text", ("station", "turntable"), True, "the turntable (a station)"),
        Column("camera", "text", ("camera",), doc="the camera (where the turntable carries several)"),
        Column("image", "text", ("image",), doc="image name (default: the line number)"),
        Column("a", "angle", ("a",), True, "turntable azimuth angle A"),
        Column("e", "angle", ("e",), True, "turntable elevation angle E"),
        Column("u", "px", ("u",), True, "star centroid column"),
        Column("v", "px", ("v",), True, "star centroid row"),
        Column("sigma", "px", ("sigma",), doc="centroid sigma"),
        Column("sigma_u", "px", ("sigma_u",), doc="centroid sigma in u"),
        Column("sigma_v", "px", ("sigma_v",), doc="centroid sigma in v"),
    )
    options = (
        Option("sigma_px", "px", "centroid sigma where the file has none", positive=True),
        Option("sigma_a", "angle", "turntable angle noise of A (with sigma_e_<angle>), propagated into the pixels",
               positive=True),
        Option("sigma_e", "angle", "turntable angle noise of E", positive=True),
        Option("star_azimuth", "angle", "world azimuth of the star (clockwise from north)", default=0.0),
        Option("star_elevation", "angle", "world elevation of the star", default=0.0),
    )
    residuals = ResidualSpec("collimator", "px", ("u", "v"), "predicted minus measured star centroid")
    table_class = CollimatorObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        if (opt["sigma_a"] is None) != (opt["sigma_e"] is None):
            raise source.entry_error("turntable angle sigmas come in pairs: sigma_a_<unit> and sigma_e_<unit>",
                                     "sigma_a" if opt["sigma_a"] is not None else "sigma_e")
        uv = _rows.pixels(t, "u", "v")
        rs = None if opt["sigma_a"] is None else np.tile([opt["sigma_a"], opt["sigma_e"]], (len(t), 1))
        images = t.texts("image") if t.has("image") else [f"line{ln}" for ln in t.lines]
        camera = [c or None for c in t.texts("camera", required=False)] if t.has("camera") else [None] * len(t)
        star = star_direction(opt["star_azimuth"] or 0.0, opt["star_elevation"] or 0.0)
        return CollimatorObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("station"),
                                      images, *_rows.readings(t), uv, _rows.pixel_sigmas(t, opt["sigma_px"]),
                                      camera, star, rs)

    def references(self, obs):
        return [Ref("station", "station", obs.station, "station")]

    def check(self, obs, project):
        _rows.resolve_cameras(obs, project)
        _rows.check_sensor(obs, project)

    def mounts(self, obs):
        return list(zip(obs.station, obs.camera))

    def families(self, obs, ctx):
        return [CollimatorFactors(obs.station, list(obs.camera), obs.a_rad, obs.e_rad, obs.uv_px, obs.sigma_px,
                                  direction_world=obs.star_world, reading_sigma_rad=obs.reading_sigma_rad,
                                  name=obs.name, robust=ctx.robust(obs), labels=obs.labels())]

    def rows_for_writing(self, obs):
        header = ["station", "camera", "image", "a_deg", "e_deg", "u_px", "v_px", "sigma_u_px", "sigma_v_px"]
        cols = [obs.station, obs.camera, obs.image, degrees(obs.a_rad), degrees(obs.e_rad), obs.uv_px[:, 0],
                obs.uv_px[:, 1], obs.sigma_px[:, 0], obs.sigma_px[:, 1]]
        return header, [list(r) for r in zip(*cols)]


KIND = CollimatorKind()
__all__ = ["KIND", "CollimatorObservations", "arcsec", "star_direction"]
