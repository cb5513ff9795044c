"""Kind ``pole``: document 002's field observations of pole tops, camera images and telescope readings.

Liu Yaodeng, Lü Yaowen et al., "Projection centre and triple difference detection method of T-type
photoelectric theodolite" (2024), section 4.2: the instrument points at
each surveyed pole top, face left and face right, and either takes an image (the pole top's pixel position
at the readings) or reads the circles with the telescope's crosshair on it.  One file holds both: rows with
``u``/``v`` are images (one pole top per image), rows without are telescope readings.  The pole tops are
points (give their surveyed coordinates and sigmas in ``[control]``).  ``raster = "mirrored"`` reads pixels
of the document's mirrored raster (``u`` counted from the right), converted about the camera's principal
point, which must then be fixed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from theograph.factors.projection import ProjectionFactors
from theograph.factors.sighting import SightingFactors
from theograph.files.csvfile import Column
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Pointings, Ref, ResidualSpec, arcsec, degrees


@dataclass
class PoleObservations(Observations):
    """``station``, ``point`` (the pole), ``face`` (M,); ``camera`` (M,) the camera of image rows (None for
    telescope rows, and until the loader fills in a station's one camera); ``a_rad``, ``e_rad`` (M,) raw
    readings; ``uv_px`` (M, 2) OpenCV pixels, NaN for telescope rows; ``sigma_px`` (M, 2) (image rows);
    ``sigma_read_rad`` (M, 2) reading sigmas (telescope rows); ``image`` (M,) bool."""

    kind: ClassVar[str] = "pole"
    station: list[str]
    point: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    sigma_px: np.ndarray
    sigma_read_rad: np.ndarray
    face: list[str]
    image: np.ndarray
    camera: list[str | None]
    raster: str = "opencv"

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {s} {p} {f} {'image' if im else 'telescope'}" for r, (s, p, f, im) in
                enumerate(zip(self.station, self.point, self.face, self.image))]


class PoleKind(ObservationKind):
    name = "pole"
    title = "document 002's pole tops, imaged (u, v) or read with the telescope, in both faces"
    constrains = ("the station's orientation and index error, the camera mount (collimation, roll) and "
                  "eccentricity, from two surveyed poles")
    columns = (
        Column("station", "text", ("station",), True, "the station"),
        Column("camera", "text", ("camera",), doc="the camera of image rows (where the station carries several)"),
        Column("point", "text", ("pole", "point"), True, "the pole (a point with surveyed coordinates)"),
        Column("a", "angle", ("a",), True, "encoder azimuth reading A"),
        Column("e", "angle", ("e",), True, "encoder elevation reading E"),
        Column("u", "px", ("u",), doc="pixel column of the pole top; empty for a telescope reading"),
        Column("v", "px", ("v",), doc="pixel row of the pole top"),
        Column("sigma", "px", ("sigma",), doc="pixel sigma"),
        Column("sigma_u", "px", ("sigma_u",), doc="pixel sigma in u"),
        Column("sigma_v", "px", ("sigma_v",), doc="pixel sigma in v"),
        Column("sigma_a", "angle", ("sigma_a",), doc="reading sigma of A (telescope rows)"),
        Column("sigma_e", "angle", ("sigma_e",), doc="reading sigma of E (telescope rows)"),
        Column("face", "text", ("face",), doc="left | right (checked against E)"),
    )
    options = (
        Option("sigma_px", "px", "pixel sigma where the file has none", positive=True),
        Option("sigma_a", "angle", "telescope reading sigma of A where the file has none", positive=True),
        Option("sigma_e", "angle", "telescope reading sigma of E where the file has none", positive=True),
        Option("raster", "text", "pixel convention: OpenCV, or the document's raster mirrored about the "
               "principal point", default="opencv", choices=("opencv", "mirrored")),
    )
    residuals = ResidualSpec("pole", "px | rad", ("u", "v"),
                             "image rows: reprojected minus measured pixel; telescope rows: angular offset (hz, v)")
    table_class = PoleObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        m = len(t)
        a, e = _rows.readings(t)
        if t.has("u") != t.has("v"):
            raise t.error("'u_px' and 'v_px' come together", column="u_px" if not t.has("u") else "v_px")
        u, v = _rows.pixels(t, "u", "v", required=False).T if t.has("u") else (np.full(m, np.nan),) * 2
        image = np.isfinite(u)
        for r in np.flatnonzero(image != np.isfinite(v)):
            raise t.error("give both u_px and v_px (an image) or neither (a telescope reading)", int(r),
                          t.column_name("u" if not image[r] else "v"))
        uv = np.column_stack([u, v])
        sig_px = np.zeros((m, 2))
        sig_read = np.zeros((m, 2))
        img_rows, tel_rows = np.flatnonzero(image), np.flatnonzero(~image)
        _rows.check_pixel_sigma_columns(t)
        if t.has("sigma_u"):
            sig_px[:] = np.column_stack([_column(t, "sigma_u", opt["sigma_px"]), _column(t, "sigma_v", opt["sigma_px"])])
        else:
            sig_px[:] = _column(t, "sigma", opt["sigma_px"])[:, None]
        sig_read[:] = np.column_stack([_column(t, "sigma_a", opt["sigma_a"]), _column(t, "sigma_e", opt["sigma_e"])])
        _require(t, sig_px, img_rows, "pixel sigma", "sigma_px")
        _require(t, sig_read, tel_rows, "telescope reading sigma", "sigma_a_arcsec")
        sig_px[tel_rows] = 0.0
        sig_read[img_rows] = 0.0
        camera = [c or None for c in t.texts("camera", required=False)] if t.has("camera") else [None] * m
        for r in tel_rows:
            if camera[r] is not None:
                raise t.error("a telescope reading (no u, v) names no camera", int(r), "camera")
        return PoleObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("station"),
                                t.texts("point"), a, e, uv, sig_px, sig_read, _rows.faces(t, e, "elevation"), image,
                                camera, opt["raster"] or "opencv")

    def references(self, obs):
        return [Ref("station", "station", obs.station, "station"), Ref("point", "point", obs.point, "point")]

    def _images(self, obs):
        return np.flatnonzero(obs.image)

    def check(self, obs, project):
        rows = self._images(obs)
        if not rows.size:
            return
        _rows.resolve_cameras(obs, project, rows)
        if obs.raster == "mirrored":
            for r in rows:
                cam = project.cameras[obs.camera[r]]
                if cam.params.estimated_mask[cam.params.index("cx_px")]:
                    raise obs.error(f"raster = \"mirrored\" mirrors u about camera {cam.name!r}'s principal point, "
                                    "which must then be fixed (fixed = [\"cx_px\"])", int(r), "u")
                obs.uv_px[r, 0] = 2.0 * cam.params["cx_px"] - obs.uv_px[r, 0]
            obs.raster = "opencv"
        _rows.check_sensor(obs, project, rows)

    def mounts(self, obs):
        return [(obs.station[r], obs.camera[r]) for r in self._images(obs)]

    def pointings(self, obs):
        rows = np.arange(len(obs))
        return Pointings(rows, list(obs.station), list(obs.camera), list(obs.point),
                         [f"{obs.name}#{r}" if im else None for r, im in enumerate(obs.image)], obs.a_rad, obs.e_rad,
                         obs.uv_px, obs.sigma_px, obs.sigma_read_rad, obs.labels())

    def families(self, obs, ctx):
        out = []
        labels = obs.labels()
        img, tel = np.flatnonzero(obs.image), np.flatnonzero(~obs.image)
        if img.size:
            out.append(ProjectionFactors([obs.station[r] for r in img], [obs.camera[r] for r in img],
                                         [obs.point[r] for r in img], obs.a_rad[img], obs.e_rad[img], obs.uv_px[img],
                                         obs.sigma_px[img], name=f"{obs.name} images", group="pole images",
                                         robust=ctx.robust(obs), labels=[labels[r] for r in img]))
        if tel.size:
            out.append(SightingFactors([obs.station[r] for r in tel], [obs.point[r] for r in tel], obs.a_rad[tel],
                                       obs.e_rad[tel], obs.sigma_read_rad[tel, 0], obs.sigma_read_rad[tel, 1],
                                       name=f"{obs.name} readings", group="pole readings", robust=ctx.robust(obs),
                                       labels=[labels[r] for r in tel]))
        return out

    def rows_for_writing(self, obs):
        header = ["station", "camera", "pole", "a_deg", "e_deg", "u_px", "v_px", "sigma_u_px", "sigma_v_px",
                  "sigma_a_arcsec", "sigma_e_arcsec", "face"]
        rows = []
        a_deg, e_deg = degrees(obs.a_rad), degrees(obs.e_rad)
        for r in range(len(obs)):
            im = bool(obs.image[r])
            rows.append([obs.station[r], obs.camera[r] or "", obs.point[r], a_deg[r], e_deg[r]]
                        + ([float(obs.uv_px[r, 0]), float(obs.uv_px[r, 1]), float(obs.sigma_px[r, 0]),
                            float(obs.sigma_px[r, 1]), None, None] if im else
                           [None, None, None, None] + arcsec(obs.sigma_read_rad[r]))
                        + [obs.face[r]])
        return header, rows


def _column(t, slot, default) -> np.ndarray:
    """A sigma column (N,) with empty cells (or no column) taking ``default`` (NaN when None)."""
    if not t.has(slot):
        return np.full(len(t), np.nan if default is None else default)
    v = _rows.checked_values(t, slot, _rows.sigma_quantity(t.matched[slot].unit), required=False, positive=True)
    return np.where(np.isfinite(v), v, np.nan if default is None else default)


def _require(t, sig, rows, what, column):
    for r in rows:
        if not (np.all(np.isfinite(sig[r])) and np.all(sig[r] > 0)):
            raise t.error(f"no {what} for this row: fill the cell or give a default in the project file", int(r),
                          column)


KIND = PoleKind()
