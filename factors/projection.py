"""Theodolite-camera projection factors: the pixel of a 3-D point in an image taken at encoder readings.

One family holds any number of image observations of any number of stations and cameras (of one
distortion model); it is evaluated in one batched call of :func:`theograph.model.project`.  The point of
each observation is a variable or (when the point variable is fixed) a surveyed constant.  Encoder readings
are either constants, optionally with their noise propagated into the pixel covariance
(``reading_sigma_rad``), or variables of the adjustment (``readings=`` names of reading variables, which
then need a :class:`~theograph.factors.priors.ReadingPriors`).
"""

from __future__ import annotations

from theograph.factors.base import image_measurements
from theograph.factors.pixels import PixelFamily, default_mounts

from theograph.errors import InputError
from theograph.model import project


class ProjectionFactors(PixelFamily):
    """Image observations ``uv_px`` (M, 2) of points at readings ``a_rad``, ``e_rad`` (M,).

    ``station``, ``camera``: one name or M names; ``mount``: the camera's mount on the station (default
    ``'STATION/CAMERA'``, :func:`~theograph.model.parameters.mount_name`); ``point``: M point-variable
    names; ``sigma_px``: scalar, (M,), (M, 2) or covariances (M, 2, 2).  ``reading_sigma_rad``: scalar or
    (M, 2) encoder noise, propagated through the model when readings are constants.  ``readings``: M
    reading-variable names (errors in variables) instead of constants.
    """

    roles = (("station", "station"), ("mount", "mount"), ("camera", "camera"), ("point", "point"),
             ("readings", "readings"))

    def __init__(self, station, camera, point, a_rad, e_rad, uv_px, sigma_px=0.5, *, mount=None, readings=None,
                 reading_sigma_rad=None, name: str = "images", group: str = "image", robust=None,
                 labels=None):
        self.uv, self.a, self.e = image_measurements(name, uv_px, a_rad, e_rad, "image observations")
        m = self.uv.shape[0]
        if reading_sigma_rad is not None and readings is not None:
            raise InputError(f"{name}: give either reading variables or reading_sigma_rad, not both")
        self._pixels(name, self.uv, sigma_px, reading_sigma_rad)
        self.sigma_px = sigma_px
        mount = default_mounts(station, camera, m) if mount is None else mount
        self._bind(name, group, robust, labels, station=station, mount=mount, camera=camera, point=point,
                   readings=readings)

    def predict(self, problem, jacobians: bool = True, estimated_only: bool = False):
        """The model's projection; ``estimated_only``: Jacobian columns only for what the problem estimates
        (zero elsewhere) and reading Jacobians only where they are used."""
        _, _, _, pt_i, rd_i = self.indices(problem)
        distortion, rows = self._instrument(problem, estimated_only)
        if estimated_only:
            rows["reading_jacobian"] = rd_i is not None
        pts = problem.gather(pt_i, 3)
        if rd_i is not None:
            rd = problem.gather(rd_i, 2)
            a, e = rd[:, 0], rd[:, 1]
        else:
            a, e = self.a, self.e
        return project(a_read=a, e_read=e, p_world=pts, distortion=distortion, jacobians=jacobians, **rows)

    def observation_record(self, problem) -> dict:
        import numpy as np

        rd = self.role_names(problem, "readings")
        a, e = self.a, self.e
        if rd is not None:
            vals = np.array([problem.value(r) for r in rd])
            a, e = vals[:, 0], vals[:, 1]
        return {"name": self.name, "kind": self.kind or "image",
                "station": self.role_names(problem, "station"), "mount": self.role_names(problem, "mount"),
                "camera": self.role_names(problem, "camera"), "point": self.role_names(problem, "point"),
                "readings": rd, "a_rad": np.asarray(a).tolist(), "e_rad": np.asarray(e).tolist(),
                "uv_px": self.uv.tolist(), "labels": list(self.labels())}
