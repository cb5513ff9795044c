"""Kind ``coded-image``: image files, measured by detecting their coded targets.

Each row names one image file; reading the entry finds the OpenCV ArUco markers (or the corners of a ChArUco
board) in every image (:mod:`theograph.targets.coded`) and makes one row per coded point found.  Images of a
free camera become free-image rows: their families, starting values and checks are those of the
``free-image`` kind (:mod:`theograph.kinds.free_image`), of which this kind is a front end.  A file with
``station`` and readings ``a``, ``e`` columns holds images of theodolite-cameras: its rows become those of the
``image`` kind (:mod:`theograph.kinds.image`), with its families and checks.  A coded target names itself, so the
points need no identification by hand: marker ``id``'s corners are points ``{prefix}{id}.0`` .. ``.3``, a
ChArUco board's corners ``{prefix}{id}``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

from theograph.errors import FileFormatError, InputError
from theograph.files.csvfile import Column
from theograph.files.entries import LENGTH_KEY_UNITS
from theograph.files.writer import write_csv
from theograph.kinds import _rows
from theograph.kinds.base import Option, degrees
from theograph.kinds.free_image import FreeImageKind, FreeImageObservations
from theograph.kinds.image import KIND as IMAGE
from theograph.kinds.image import ImageObservations
from theograph.units import to_internal

#: More images than this are searched with a progress bar.
BAR_FROM_IMAGES = 3


def free_image_observations(measured: dict, camera: str, sigma_px: float, name: str = "coded",
                            path: str = "coded targets"):
    """A ``free-image`` observation table of the coded points ``measured`` (image name ->
    :class:`theograph.targets.coded.CodedTargets`) of ``camera``, every pixel with sigma ``sigma_px``; images
    with no coded point are left out."""
    if not (np.isfinite(sigma_px) and sigma_px > 0):
        raise InputError(f"sigma_px must be positive, got {sigma_px!r}")
    image, point, uv = [], [], []
    for img, m in measured.items():
        image += [img] * len(m)
        point += list(m.names)
        uv.append(m.uv_px)
    if not image:
        raise InputError("no coded target was found in any image")
    uv = np.vstack(uv)
    return FreeImageObservations(path, name, "calibration", [0] * len(image), None, image, [camera] * len(image),
                                 point, uv, np.full(uv.shape, float(sigma_px)))


@dataclass(kw_only=True)
class CodedFiles:
    """How the rows were measured: ``files`` image name -> the image file (absolute path); ``dictionary``,
    ``prefix`` and ``board`` (a :class:`~theograph.targets.coded.Board` or None) as the detection used them."""

    files: dict[str, str] = field(default_factory=dict)
    dictionary: str = "DICT_4X4_50"
    prefix: str = ""
    board: object = None


@dataclass
class CodedImageObservations(FreeImageObservations, CodedFiles):
    """The free-image rows (:class:`FreeImageObservations`) of the coded points found in the files, each row on
    its image's line, and how they were found (:class:`CodedFiles`)."""

    kind: ClassVar[str] = "coded-image"


@dataclass
class CodedStationImageObservations(ImageObservations, CodedFiles):
    """The image-kind rows (:class:`~theograph.kinds.image.ImageObservations`) of the coded points found in
    the images of theodolite-cameras, and how they were found (:class:`CodedFiles`)."""

    kind: ClassVar[str] = "coded-image"


def board_from_table(value, fail) -> object:
    """A :class:`~theograph.targets.coded.Board` of the entry's ``board`` table (``squares = [columns, rows]``,
    ``square_<length>``, ``marker_<length>``) or a Board itself; ``fail(message, key)`` makes the error."""
    from theograph.targets.coded import Board

    if value is None or isinstance(value, Board):
        return value
    allowed = {"squares"} | {f"{b}_{u}" for b in ("square", "marker") for u in LENGTH_KEY_UNITS}
    for key in value:
        if key not in allowed:
            raise fail(f"unknown key {key!r}; a board has squares, square_<length>, marker_<length> "
                       "(e.g. square_mm)", key)
    sq = value.get("squares")
    if (not isinstance(sq, list) or len(sq) != 2
            or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 2 for n in sq)):
        raise fail(f"expected squares = [columns, rows], two whole numbers >= 2, got {sq!r}", "squares")
    lengths = {}
    for b in ("square", "marker"):
        keys = [f"{b}_{u}" for u in LENGTH_KEY_UNITS if f"{b}_{u}" in value]
        if len(keys) != 1:
            raise fail(f"expected one {b}_<length> key (e.g. {b}_mm), got {keys or 'none'}", f"{b}_mm")
        v = value[keys[0]]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise fail(f"expected a positive length, got {v!r}", keys[0])
        lengths[b] = float(to_internal(float(v), keys[0].rsplit("_", 1)[1]))
    if not lengths["marker"] < lengths["square"]:
        given = {b: next(f"{k} = {value[k]!r}" for k in value if k.startswith(b + "_")) for b in lengths}
        raise fail(f"a ChArUco marker must be smaller than its square; got {given['marker']}, {given['square']}",
                   given["marker"].split(" ")[0])
    return Board((sq[0], sq[1]), lengths["square"], lengths["marker"])


class CodedImageKind(FreeImageKind):
    name = "coded-image"
    title = ("image files measured by detecting their ArUco markers or ChArUco board corners: of a camera with its "
             "own pose, or with station and readings of a theodolite-camera")
    constrains = ("as free-image (each image's pose, the camera, the coded points) or, with a station, as image (the "
                  "station, mount, camera and points)")
    columns = (
        Column("image", "text", ("image", "photo"), True, "image name: its pose is a variable of this name"),
        Column("camera", "text", ("camera",), True, "the camera ([cameras.NAME]) whose intrinsics the image shares"),
        Column("file", "text", ("file", "path"), True, "the image file, relative to this CSV file"),
        Column("sigma", "px", ("sigma",), doc="pixel sigma of the image's coded points (both axes)"),
        Column("station", "text", ("station",), doc="a theodolite-camera's image: its station (with a, e)"),
        Column("a", "angle", ("a",), doc="the station's encoder azimuth reading A of the image"),
        Column("e", "angle", ("e",), doc="the encoder elevation reading E (face right: its supplement)"),
        Column("face", "text", ("face",), doc="left | right (checked against E)"),
    )
    options = (
        Option("sigma_px", "px", "pixel sigma where the file has none", positive=True),
        Option("dictionary", "text", "OpenCV's predefined ArUco dictionary (any cv2.aruco DICT_*)", "DICT_4X4_50"),
        Option("prefix", "text", "point names are {prefix}{id}.{corner} for markers, {prefix}{id} for board "
               "corners (default 'M', or 'C' with a board)"),
        Option("board", "table", "a ChArUco board {squares = [columns, rows], square_mm = ..., marker_mm = ...}: "
               "its chessboard corners are the points instead of the markers' corners"),
    )
    table_class = CodedImageObservations

    @staticmethod
    def _on_station(obs) -> bool:
        return isinstance(obs, ImageObservations)

    def read(self, source):
        from theograph.targets.coded import BOARD_PREFIX, MARKER_PREFIX, detect_in_files, detector, nothing_found

        t = source.table
        t.match(list(self.columns))
        names = t.unique_texts("image", "image")
        camera = t.texts("camera")
        station = None
        if t.has("station") or t.has("a") or t.has("e"):
            for slot, example in (("station", "station"), ("a", "a_deg"), ("e", "e_deg")):
                if not t.has(slot):
                    raise t.error(f"the image of a theodolite-camera needs station and readings a, e: add a column "
                                  f"{example!r}", column=example)
            station = t.texts("station")
            a, e = _rows.readings(t)
            face = _rows.faces(t, e, "elevation")
        elif t.has("face"):
            raise t.error("a face belongs to a station's image: add columns 'station', 'a_deg', 'e_deg'",
                          column=t.column_name("face"))
        files = t.texts("file")
        sigma = _rows.sigmas(t, "sigma", source.options["sigma_px"], "pixel sigma", "sigma_px")
        o = source.options
        board = board_from_table(o["board"], lambda msg, key: _board_error(source, msg, key))
        try:
            find = detector(o["dictionary"], o["prefix"], board)
        except InputError as exc:
            raise source.entry_error(str(exc), "dictionary" if "dictionary" in str(exc) else "board") from None
        base = Path(t.path).parent
        paths = [Path(file) if Path(file).is_absolute() else base / file for file in files]
        measured, _ = detect_in_files(
            names, paths, find, source.progress if len(t) > BAR_FROM_IMAGES else None,
            f"images of {source.name} searched for coded targets",
            unreadable=lambda r, exc: t.error(f"{files[r]!r}: {exc}", r, t.column_name("file")),
            empty=lambda r, found: t.error(nothing_found(repr(files[r]), o["dictionary"], board, found.markers), r,
                                           t.column_name("file")))
        image, cam, point, uv, sig, lines, where, row = [], [], [], [], [], [], {}, []
        for r, (name, path) in enumerate(zip(names, paths)):
            found = measured[name]
            where[name] = str(path.resolve())
            image += [name] * len(found)
            cam += [camera[r]] * len(found)
            point += list(found.names)
            uv.append(found.uv_px)
            sig += [sigma[r]] * len(found)
            lines += [t.lines[r]] * len(found)
            row += [r] * len(found)
        s = np.asarray(sig, float)
        prefix = o["prefix"] if o["prefix"] is not None else (BOARD_PREFIX if board else MARKER_PREFIX)
        how = dict(files=where, dictionary=o["dictionary"], prefix=prefix, board=board)
        if station is None:
            return CodedImageObservations(t.path, source.name, source.role, lines, source.robust, image, cam, point,
                                          np.vstack(uv), np.column_stack([s, s]), **how)
        row = np.asarray(row, int)
        return CodedStationImageObservations(t.path, source.name, source.role, lines, source.robust,
                                             [station[r] for r in row], image, point, a[row], e[row], np.vstack(uv),
                                             np.column_stack([s, s]), [face[r] for r in row], None, cam, **how)

    # a station's images are image-kind rows: that kind's references, checks, pointings and families
    def _kind_of_rows(self, obs):
        """The kind whose methods ``obs``'s rows take: the image kind for a station's images, else free-image."""
        return IMAGE if self._on_station(obs) else super()

    def references(self, obs):
        return self._kind_of_rows(obs).references(obs)

    def mounts(self, obs):
        return self._kind_of_rows(obs).mounts(obs)

    def check(self, obs, project):
        return self._kind_of_rows(obs).check(obs, project)

    def pointings(self, obs):
        return self._kind_of_rows(obs).pointings(obs)

    def free_images(self, obs):
        return None if self._on_station(obs) else super().free_images(obs)

    def prepare(self, obs, ctx):
        return self._kind_of_rows(obs).prepare(obs, ctx)

    def families(self, obs, ctx):
        return self._kind_of_rows(obs).families(obs, ctx)

    def write(self, obs, path, comment=None):
        header, rows = self.rows_for_writing(obs, Path(path).parent)
        return write_csv(path, header, rows, comment)

    def rows_for_writing(self, obs, folder="."):
        """One row per image; its file relative to ``folder`` (the new CSV file's, as the kind reads it)."""
        folder = os.path.abspath(folder)
        first = {}
        for r, i in enumerate(obs.image):
            first.setdefault(i, r)
        rows = [[i, obs.camera[r], os.path.relpath(obs.files[i], folder), float(obs.sigma_px[r, 0])]
                for i, r in first.items()]
        if not self._on_station(obs):
            return ["image", "camera", "file", "sigma_px"], rows
        at = list(first.values())
        for out, r, a, e in zip(rows, at, degrees(obs.a_rad[at]), degrees(obs.e_rad[at])):
            out += [obs.station[r], a, e, obs.face[r]]
        return ["image", "camera", "file", "sigma_px", "station", "a_deg", "e_deg", "face"], rows


def _board_error(source, message: str, key: str) -> FileFormatError:
    if source.doc is not None:
        return source.doc.error(message, source.key_path + (source.given.get("board", "board"), key))
    return FileFormatError(message, path=str(source.file), field=f"board.{key}")


KIND = CodedImageKind()
