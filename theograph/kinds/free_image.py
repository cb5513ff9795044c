"""Kind ``free-image``: pixel measurements of points in images taken by a camera with its own 6-DoF pose.

A hand-held or tripod camera is on no station: each image has its own pose (a variable named after the
image, :data:`~theograph.model.free_camera.POSE_PARAMETERS`), and all images of one camera share its
intrinsics and lens model (the project's ``[cameras.NAME]``, the same camera variables theodolite-cameras
use).  Free images and theodolite-camera images of the same points go into one graph.  The poses start
from the images alone (:mod:`theograph.starting.bundle`): no approximate coordinates are needed; a project's
``[poses]`` may give some or all of them (starting values, held, or under a prior), the others then start
outward from those.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.free_camera import FreeCameraImages
from theograph.files.csvfile import Column
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Ref, ResidualSpec


@dataclass
class FreeImageObservations(Observations):
    """``image``, ``camera``, ``point`` (M,) names; ``uv_px`` (M, 2); ``sigma_px`` (M, 2)."""

    kind: ClassVar[str] = "free-image"
    image: list[str]
    camera: list[str]
    point: list[str]
    uv_px: np.ndarray
    sigma_px: np.ndarray

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {i} {p}" for r, (i, p) in enumerate(zip(self.image, self.point))]


class FreeImageKind(ObservationKind):
    name = "free-image"
    title = "pixel positions (u right, v down) of points in images of a camera with its own pose (no station)"
    constrains = "each image's pose (position and rotation), the camera's intrinsics and lens, and the points"
    columns = (
        Column("image", "text", ("image", "photo"), True, "image name: its pose is a variable of this name, started from the images or given in [poses]"),
        Column("camera", "text", ("camera",), True, "the camera ([cameras.NAME]) whose intrinsics the image shares"),
        Column("point", "text", ("point", "target"), True, "the point imaged (a coded target's ID)"),
        Column("u", "px", ("u",), True, "pixel column (OpenCV: 0 is the centre of the left pixel)"),
        Column("v", "px", ("v",), True, "pixel row (0 is the centre of the top pixel)"),
        Column("sigma", "px", ("sigma",), doc="pixel sigma (both axes)"),
        Column("sigma_u", "px", ("sigma_u",), doc="pixel sigma in u (with sigma_v_px)"),
        Column("sigma_v", "px", ("sigma_v",), doc="pixel sigma in v"),
    )
    options = (Option("sigma_px", "px", "pixel sigma where the file has none", positive=True),)
    residuals = ResidualSpec("image", "px", ("u", "v"), "reprojected minus measured pixel")
    roles = ("calibration",)
    table_class = FreeImageObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        return FreeImageObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("image"),
                                     t.texts("camera"), t.texts("point"), _rows.pixels(t, "u", "v"),
                                     _rows.pixel_sigmas(t, source.options["sigma_px"]))

    def references(self, obs):
        return [Ref("camera", "camera", obs.camera, "camera"), Ref("point", "point", obs.point, "point")]

    def check(self, obs, project):
        _rows.check_sensor(obs, project)
        _rows.check_unique(obs, list(zip(obs.image, obs.point)),
                           lambda k: f"point {k[1]!r} is measured twice in image {k[0]!r}")
        first: dict[str, int] = {}
        for r, (i, c) in enumerate(zip(obs.image, obs.camera)):
            r0 = first.setdefault(i, r)
            if obs.camera[r0] != c:
                raise obs.error(f"image {i!r} is of camera {obs.camera[r0]!r} on line {obs.lines[r0]}; one image "
                                "has one camera", r, "camera")
            if i in project.stations or i in project.cameras:
                raise obs.error(f"image {i!r} has the name of a {'station' if i in project.stations else 'camera'};"
                                " an image's pose is a variable of its name", r, "image")

    def free_images(self, obs):
        return obs

    def families(self, obs, ctx):
        # the images' pose variables are the builder's: it starts them from the images of every free-image
        # table at once (theograph.project.build)
        # one family per lens model: a family evaluates one model at a time
        camera = np.asarray(obs.camera)
        of_camera = {c: ctx.problem[c].distortion for c in dict.fromkeys(obs.camera)}
        model = np.array([of_camera[c] for c in obs.camera])
        image, point, labels = np.asarray(obs.image), np.asarray(obs.point), np.asarray(obs.labels())
        out = []
        for m in dict.fromkeys(of_camera.values()):
            rows = np.flatnonzero(model == m)
            out.append(FreeCameraImages(image[rows].tolist(), camera[rows].tolist(), point[rows].tolist(),
                                        obs.uv_px[rows], obs.sigma_px[rows],
                                        name=obs.name if len(out) == 0 else f"{obs.name} ({m})",
                                        robust=ctx.robust(obs), labels=labels[rows].tolist()))
        return out

    def rows_for_writing(self, obs):
        header = ["image", "camera", "point", "u_px", "v_px", "sigma_u_px", "sigma_v_px"]
        cols = [obs.image, obs.camera, obs.point, obs.uv_px[:, 0], obs.uv_px[:, 1], obs.sigma_px[:, 0],
                obs.sigma_px[:, 1]]
        return header, [list(r) for r in zip(*cols)]


KIND = FreeImageKind()
