"""Coded targets: OpenCV ArUco markers and ChArUco boards measured in an image, each point with its ID.

A coded target names itself, so its measurements need no manual point identification: an ArUco marker
``id`` gives its four corners as points ``{prefix}{id}.0`` .. ``{prefix}{id}.3`` (OpenCV's order: the
marker's top-left, top-right, bottom-right, bottom-left corner in its own frame), a ChArUco board its
chessboard corners as ``{prefix}{id}`` (OpenCV's corner IDs).  Corners are refined to sub-pixel
(``cv2.CORNER_REFINE_SUBPIX`` for markers; ChArUco's own refinement).  Pixels follow the package's
convention, which is OpenCV's (the centre of the top-left pixel is (0, 0)).

:func:`theograph.kinds.coded_image.free_image_observations` turns the measurements of several images into
the rows of a ``free-image`` observation table, which the kind writes as its CSV file;
the ``coded-image`` kind (:mod:`theograph.kinds.coded_image`) and ``theograph detect-targets`` measure image
files with :func:`detect_in_files` (:func:`read_image` and :func:`detector`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError

DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_250", "DICT_5X5_250", "DICT_6X6_250", "DICT_7X7_1000",
                "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_36h11")


@dataclass(frozen=True)
class CodedTargets:
    """The coded points of one image: ``names`` (N,) point names, ``uv_px`` (N, 2) px; ``markers`` the ArUco
    markers found (for a board also those from which no chessboard corner could be interpolated: markers
    without corners point at a board stated wrongly)."""

    names: list[str]
    uv_px: np.ndarray
    markers: int = 0

    def __len__(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class Board:
    """A ChArUco board: ``squares`` (columns, rows) of chessboard squares of side ``square_m`` m, each white
    square holding a marker of side ``marker_m`` m."""

    squares: tuple[int, int]
    square_m: float
    marker_m: float


#: The default point-name prefix of ArUco marker corners and of ChArUco board corners.
MARKER_PREFIX = "M"
BOARD_PREFIX = "C"

#: Pixel sigmas of ChArUco corners and of ArUco marker corners as this module detects them: sigma0 of bundles
#: (stated sigma 1 px) of eight rendered scenes of :mod:`theograph.simulate.coded_images` (seeds 0-7, five
#: 640 x 480 images each, blur 0.5 px, read noise 2 grey levels) was 0.031-0.096 (median 0.064) for board
#: corners, 0.074-0.098 (median 0.083) for marker corners (docs/targets.md).  Real lenses and sensors may
#: scatter more: sigma0 after calibrate tells.
BOARD_SIGMA_PX = 0.06
MARKER_SIGMA_PX = 0.08


def dictionary(name: str):
    """OpenCV's predefined ArUco dictionary ``name`` (one of :data:`DICTIONARIES`, or any ``cv2.aruco.DICT_*``)."""
    import cv2

    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if code is None:
        raise InputError(f"unknown ArUco dictionary {name!r}; e.g. {', '.join(DICTIONARIES)}")
    return cv2.aruco.getPredefinedDictionary(code)


def _pixels(uv) -> np.ndarray:
    """OpenCV's float32 pixel coordinates (any shape holding pairs) as (N, 2) float64, each the shortest decimal
    of its float32 value (306.3616 rather than 306.3616027832031: the float32 value again when rounded back)."""
    return np.asarray(uv, np.float32).reshape(-1, 2).astype(str).astype(float)


def _grey(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = img.mean(axis=2)
    if img.ndim != 2 or img.size == 0:
        raise InputError(f"expected a grey (H, W) or colour (H, W, C) image, got shape {np.shape(image)}")
    if img.dtype != np.uint8:
        top = float(img.max()) if img.size else 1.0
        img = np.clip(np.round(img * (255.0 / top if top > 0 else 1.0)), 0, 255).astype(np.uint8)
    return img


def detect_markers(image, dictionary_name: str = "DICT_4X4_50", prefix: str = "M") -> CodedTargets:
    """The corners of every ArUco marker of ``dictionary_name`` in ``image`` (H, W) or (H, W, C), each as a
    point ``{prefix}{id}.{k}`` (module docstring); a marker ID seen twice is left out (it names no one point)."""
    import cv2

    det = cv2.aruco.ArucoDetector(dictionary(dictionary_name), _subpixel_parameters())
    corners, ids, _ = det.detectMarkers(_grey(image))
    if ids is None:
        return CodedTargets([], np.zeros((0, 2)))
    ids = ids.reshape(-1)
    found = len(ids)
    unique, counts = np.unique(ids, return_counts=True)
    once = set(unique[counts == 1].tolist())
    names, uv = [], []
    for c, i in sorted(zip(corners, ids), key=lambda x: int(x[1])):
        if int(i) in once:
            names += [f"{prefix}{int(i)}.{k}" for k in range(4)]
            uv.append(_pixels(c))
    return CodedTargets(names, np.vstack(uv) if uv else np.zeros((0, 2)), found)


def _subpixel_parameters():
    import cv2

    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    p.cornerRefinementWinSize = 5
    p.cornerRefinementMinAccuracy = 0.005
    return p


def charuco_board(squares: tuple[int, int], square_m: float, marker_m: float,
                  dictionary_name: str = "DICT_4X4_50"):
    """OpenCV's ChArUco board of ``squares`` (columns, rows) squares of ``square_m`` with markers of ``marker_m``."""
    import cv2

    if not (0 < marker_m < square_m):
        raise InputError(f"a ChArUco marker must be smaller than its square; got marker {marker_m!r} m, "
                         f"square {square_m!r} m")
    d = dictionary(dictionary_name)
    cols, rows = (int(s) for s in squares)
    if cols * rows // 2 > d.bytesList.shape[0]:
        raise InputError(f"a {cols}x{rows} ChArUco board has {cols * rows // 2} markers, more than the "
                         f"{d.bytesList.shape[0]} of {dictionary_name}: check its squares (columns x rows) or the "
                         "dictionary")
    return cv2.aruco.CharucoBoard((cols, rows), float(square_m), float(marker_m), d)


def detect_charuco(image, board, prefix: str = "C") -> CodedTargets:
    """The chessboard corners of ChArUco ``board`` (:func:`charuco_board`) found in ``image``, each as a point
    ``{prefix}{id}``."""
    import cv2

    det = cv2.aruco.CharucoDetector(board)
    det.setDetectorParameters(_subpixel_parameters())
    corners, ids, _, marker_ids = det.detectBoard(_grey(image))
    markers = 0 if marker_ids is None else len(marker_ids)
    if ids is None or corners is None or len(ids) == 0:
        return CodedTargets([], np.zeros((0, 2)), markers)
    return CodedTargets([f"{prefix}{int(i)}" for i in ids.reshape(-1)], _pixels(corners), markers)


def charuco_points(board, prefix: str = "C") -> dict[str, np.ndarray]:
    """The corners of OpenCV's ChArUco ``board`` in its own frame: name -> (3,) m (x along the columns, y along
    the rows, z 0), as OpenCV states them (float32 values; :func:`board_points` computes them in float64)."""
    return {f"{prefix}{i}": np.asarray(p, float) for i, p in enumerate(board.getChessboardCorners())}


def detector(dictionary_name: str = "DICT_4X4_50", prefix: str | None = None,
             board: Board | None = None) -> Callable[[np.ndarray], CodedTargets]:
    """A function ``image -> CodedTargets``: the ChArUco corners of ``board`` when one is given (prefix
    :data:`BOARD_PREFIX` by default), else the ArUco markers' corners (prefix :data:`MARKER_PREFIX`).  The
    dictionary and board are checked here, once."""
    dictionary(dictionary_name)
    if board is None:
        p = MARKER_PREFIX if prefix is None else prefix
        return lambda image: detect_markers(image, dictionary_name, p)
    b = charuco_board(board.squares, board.square_m, board.marker_m, dictionary_name)
    p = BOARD_PREFIX if prefix is None else prefix
    return lambda image: detect_charuco(image, b, p)


def board_points(board: Board, dictionary_name: str = "DICT_4X4_50", prefix: str | None = None) -> dict[str, np.ndarray]:
    """The chessboard corners of ``board`` in its own frame by their point names: name -> (3,) m (x along the
    columns, y along the rows, z 0), in float64 from the square side (OpenCV's corner order: corner ``i`` is
    inner column ``i % (columns - 1)``, inner row ``i // (columns - 1)``, each one square from the edge)."""
    charuco_board(board.squares, board.square_m, board.marker_m, dictionary_name)  # checked as detection checks it
    p = BOARD_PREFIX if prefix is None else prefix
    inner = board.squares[0] - 1
    n = inner * (board.squares[1] - 1)
    return {f"{p}{i}": np.array([(i % inner + 1) * board.square_m, (i // inner + 1) * board.square_m, 0.0])
            for i in range(n)}


def nothing_found(where: str, dictionary_name: str, board: Board | None, markers: int) -> str:
    """Why no coded point was found in the image(s) ``where`` (e.g. ``'IMG1.png'``), in words: ``markers``
    ArUco markers of ``dictionary_name`` were found but no chessboard corner of ``board`` (a board stated
    wrongly: its squares, sizes or dictionary), or nothing at all (another dictionary, or no target in view)."""
    from theograph.units import mm_from_m

    if board is None:
        return (f"no ArUco marker of {dictionary_name} found in {where}: check the dictionary (the markers' "
                "bits, e.g. DICT_5X5_250) and that the markers are in view and in focus")
    cols, rows = board.squares
    if markers == 0:
        return (f"no ArUco marker of {dictionary_name} (and so no ChArUco corner) found in {where}: check the "
                "dictionary and that the board is in view and in focus")
    swapped = f": is it {rows}x{cols}?" if cols != rows else ""
    return (f"{markers} marker(s) of {dictionary_name} found in {where} but no ChArUco corner of a {cols}x{rows} "
            f"board ({mm_from_m(board.square_m):g} mm squares, {mm_from_m(board.marker_m):g} mm markers): check "
            f"its squares (columns x rows{swapped}), its square and marker sizes and the dictionary")


def read_image(path) -> np.ndarray:
    """The grey image (H, W) uint8 of the file ``path`` (any format OpenCV reads; colour is averaged, a 16-bit
    image scaled to its maximum); InputError naming the file when it is missing or not an image."""
    import cv2

    from theograph.files.reading import input_problem

    problem = input_problem(path)
    if problem is not None:
        raise InputError(f"image file {str(path)!r}: {problem}")
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
    if img is None or img.size == 0:
        raise InputError(f"image file {str(path)!r}: OpenCV cannot read it as an image")
    return _grey(img)


def detect_in_files(names, paths, find: Callable[[np.ndarray], CodedTargets], progress=None,
                    label: str = "images searched for coded targets", *, unreadable=None, empty=None):
    """The coded targets ``find`` (:func:`detector`) finds in the image files ``paths`` (K,) of the images
    ``names`` (K,) (distinct), read by :func:`read_image` with a bar ``label`` on ``progress``
    (:func:`theograph.progress.counting`, each step naming its image and count): ({image name:
    :class:`CodedTargets`} in file order, the first image's size (width, height) px).

    ``unreadable(k, exc)``: the exception to raise for file ``k`` that cannot be read instead of
    :func:`read_image`'s InputError ``exc``; ``empty(k, found)``: the exception to raise at once for file ``k``
    where nothing was found (None: the image is kept, with no point)."""
    from theograph.progress import counting

    measured, size = {}, None
    with counting(progress, len(paths), label) as bar:
        for k, (name, path) in enumerate(zip(names, paths)):
            try:
                image = read_image(path)
            except InputError as exc:
                if unreadable is None:
                    raise
                raise unreadable(k, exc) from None
            size = size or image.shape[::-1]
            found = measured[name] = find(image)
            if empty is not None and not len(found):
                raise empty(k, found)
            bar.advance(detail=f"{name}: {len(found)} points")
    return measured, size
