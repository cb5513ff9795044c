"""Kind ``image``: pixel measurements of points in camera images taken at encoder readings."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from theograph.factors.priors import ReadingPriors
from theograph.factors.projection import ProjectionFactors
from theograph.files.csvfile import Column
from theograph.kinds import _rows
from theograph.kinds.base import ObservationKind, Observations, Option, Pointings, Ref, ResidualSpec, arcsec, degrees


@dataclass
class ImageObservations(Observations):
    """``station``, ``image``, ``point``, ``face`` (M,) names; ``camera`` (M,) each row's camera (from the
    file's ``camera`` column, else the station's one camera, filled in by the loader); ``a_rad``, ``e_rad``
    (M,) raw encoder readings; ``uv_px`` (M, 2); ``sigma_px`` (M, 2); ``reading_sigma_rad`` (M, 2) encoder
    noise (A, E) or None."""

    kind: ClassVar[str] = "image"
    station: list[str]
    image: list[str]
    point: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_px: np.ndarray
    sigma_px: np.ndarray
    face: list[str]
    reading_sigma_rad: np.ndarray | None = None
    camera: list[str | None] = field(default_factory=list)

    def labels(self) -> list[str]:
        return [f"{self.row_label(r)} {s} {i} {p}" for r, (s, i, p) in
                enumerate(zip(self.station, self.image, self.point))]


class ImageKind(ObservationKind):
    name = "image"
    title = "pixel positions (u right, v down) of points in images taken at encoder readings A, E"
    constrains = ("the stations' orientation and axis errors, the camera mounts and intrinsics, and the points "
                  "(with two or more stations)")
    columns = (
        Column("station", "text", ("station",), True, "the station that took the image"),
        Column("camera", "text", ("camera",), doc="the camera (needed where the station carries several)"),
        Column("image", "text", ("image",), True, "image name; all rows of one image share one pointing"),
        Column("point", "text", ("point",), True, "the point imaged"),
        Column("a", "angle", ("a",), True, "encoder azimuth reading A"),
        Column("e", "angle", ("e",), True, "encoder elevation reading E (face right: its supplement)"),
        Column("u", "px", ("u",), True, "pixel column (OpenCV: 0 is the centre of the left pixel)"),
        Column("v", "px", ("v",), True, "pixel row (0 is the centre of the top pixel)"),
        Column("sigma", "px", ("sigma",), doc="pixel sigma (both axes)"),
        Column("sigma_u", "px", ("sigma_u",), doc="pixel sigma in u (with sigma_v_px)"),
        Column("sigma_v", "px", ("sigma_v",), doc="pixel sigma in v"),
        Column("sigma_a", "angle", ("sigma_a",), doc="encoder noise of A (one error per image)"),
        Column("sigma_e", "angle", ("sigma_e",), doc="encoder noise of E"),
        Column("face", "text", ("face",), doc="left | right (checked against E)"),
    )
    options = (
        Option("sigma_px", "px", "pixel sigma where the file has none", positive=True),
        Option("sigma_a", "angle", "encoder noise of A (with sigma_e_<angle>): each image's readings become "
               "unknowns observed once", positive=True),
        Option("sigma_e", "angle", "encoder noise of E", positive=True),
    )
    residuals = ResidualSpec("image", "px", ("u", "v"), "reprojected minus measured pixel")
    table_class = ImageObservations

    def read(self, source):
        t = source.table
        t.match(list(self.columns))
        opt = source.options
        if (opt["sigma_a"] is None) != (opt["sigma_e"] is None):
            raise source.entry_error("reading sigmas come in pairs: sigma_a_<unit> and sigma_e_<unit>",
                                     "sigma_a" if opt["sigma_a"] is not None else "sigma_e")
        a, e = _rows.readings(t)
        uv = _rows.pixels(t, "u", "v")
        sig = _rows.pixel_sigmas(t, opt["sigma_px"])
        rs = None
        if t.has("sigma_a") or t.has("sigma_e") or opt["sigma_a"] is not None:
            rs = np.column_stack([
                _rows.sigmas(t, "sigma_a", opt["sigma_a"], "azimuth reading sigma", "sigma_a_arcsec"),
                _rows.sigmas(t, "sigma_e", opt["sigma_e"], "elevation reading sigma", "sigma_e_arcsec")])
        camera = [c or None for c in t.texts("camera", required=False)] if t.has("camera") else [None] * len(t)
        return ImageObservations(t.path, source.name, source.role, t.lines, source.robust, t.texts("station"),
                                 t.texts("image"), t.texts("point"), a, e, uv, sig, _rows.faces(t, e, "elevation"),
                                 rs, camera)

    def references(self, obs):
        return [Ref("station", "station", obs.station, "station"), Ref("point", "point", obs.point, "point")]

    def check(self, obs, project):
        _rows.resolve_cameras(obs, project)
        _rows.check_sensor(obs, project)
        _rows.check_unique(obs, list(zip(obs.station, obs.camera, obs.image, obs.point)),
                           lambda k: f"point {k[3]!r} is measured twice in image {k[2]!r} of station {k[0]!r}")
        _rows.check_one_pointing(obs, list(zip(obs.station, obs.camera, obs.image)))

    def mounts(self, obs):
        return list(zip(obs.station, obs.camera))

    def pointings(self, obs):
        m = len(obs)
        rs = obs.reading_sigma_rad if obs.reading_sigma_rad is not None else np.zeros((m, 2))
        return Pointings(np.arange(m), list(obs.station), list(obs.camera), list(obs.point), list(obs.image),
                         obs.a_rad, obs.e_rad, obs.uv_px, obs.sigma_px, rs, obs.labels())

    def _readings(self, obs) -> tuple[list[str], dict[str, int]]:
        """The reading variable of each row (one per image) and, per variable, the first row of its image."""
        per_row = [f"{obs.name}:{s}/{c}/{i}" for s, c, i in zip(obs.station, obs.camera, obs.image)]
        first: dict[str, int] = {}
        for row, name in enumerate(per_row):
            first.setdefault(name, row)
        return per_row, first

    def prepare(self, obs, ctx):
        if obs.reading_sigma_rad is None:
            return
        # Encoder noise is one error per image, shared by all points of that image: the readings of each
        # image are a variable, observed once (errors in variables), not noise added to every point.
        for name, row in self._readings(obs)[1].items():
            ctx.problem.add_readings(name, obs.a_rad[row], obs.e_rad[row])

    def families(self, obs, ctx):
        cams = list(obs.camera)
        if obs.reading_sigma_rad is None:
            return [ProjectionFactors(obs.station, cams, obs.point, obs.a_rad, obs.e_rad, obs.uv_px, obs.sigma_px,
                                      name=obs.name, robust=ctx.robust(obs), labels=obs.labels())]
        per_row, first = self._readings(obs)
        rows = np.array(list(first.values()), int)
        priors = ReadingPriors(list(first), obs.a_rad[rows], obs.e_rad[rows], obs.reading_sigma_rad[rows],
                               name=f"{obs.name} encoder readings")
        return [priors, ProjectionFactors(obs.station, cams, obs.point, obs.a_rad, obs.e_rad, obs.uv_px,
                                          obs.sigma_px, readings=per_row, name=obs.name, robust=ctx.robust(obs),
                                          labels=obs.labels())]

    def rows_for_writing(self, obs):
        header = ["station", "camera", "image", "point", "a_deg", "e_deg", "u_px", "v_px", "sigma_u_px",
                  "sigma_v_px", "face"]
        cols = [obs.station, obs.camera, obs.image, obs.point, degrees(obs.a_rad), degrees(obs.e_rad),
                obs.uv_px[:, 0], obs.uv_px[:, 1], obs.sigma_px[:, 0], obs.sigma_px[:, 1], obs.face]
        if obs.reading_sigma_rad is not None:
            header += ["sigma_a_arcsec", "sigma_e_arcsec"]
            cols += [arcsec(obs.reading_sigma_rad[:, 0]), arcsec(obs.reading_sigma_rad[:, 1])]
        return header, [list(r) for r in zip(*cols)]


KIND = ImageKind()
