"""Rendered images of a ChArUco board seen by a free camera at known poses, written as a project with a
``coded-image`` entry (:mod:`theograph.kinds.coded_image`) and its truth.

The board lies in the world plane z = 0 in its own frame (x along its columns, y along its rows; its printed
side faces -z, so the cameras stand below the plane and look up at it).  A plane seen by a pinhole camera is a
homography of the printed sheet: each image is the sheet warped into a ``supersample`` times finer grid,
blurred there by a Gaussian of ``blur_sigma_px`` (image pixels) and averaged back to pixels (pixel-area
integration), then photon and read noise are added (:func:`theograph.targets.render.add_noise`).  Only the
pinhole model (no lens distortion, square pixels) is rendered.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.errors import InputError
from theograph.model.free_camera import pose_matrices, pose_vector
from theograph.simulate.close_range import look_at
from theograph.targets.coded import BOARD_SIGMA_PX, Board

#: The default board: 7 x 5 squares of 40 mm with 30 mm markers (17 markers, 24 chessboard corners).
BOARD = Board((7, 5), 0.04, 0.03)


@dataclass
class CodedScene:
    """Images of a ChArUco board: ``images`` name -> (H, W) uint8; ``poses`` name -> (6,) pose vector
    (:mod:`theograph.model.free_camera`); ``points`` corner name -> (3,) m in the world (the board's frame);
    ``camera`` the pinhole intrinsics (``focal_px``, ``cx_px``, ``cy_px``); ``size_px`` (width, height)."""

    images: dict[str, np.ndarray]
    poses: dict[str, np.ndarray]
    points: dict[str, np.ndarray]
    camera: dict[str, float]
    size_px: tuple[int, int]
    board: Board
    dictionary: str
    prefix: str = "C"
    notes: list[str] = field(default_factory=list)


def homography_sheet_to_image(m_per_px: float, pose, camera: dict[str, float], supersample: int = 1,
                              R_world_sheet=None, p_world_sheet=None) -> np.ndarray:
    """The (3, 3) homography from sheet pixels to the image pixels of a pinhole camera at ``pose`` (6,), in a
    grid ``supersample`` times finer than the image's.  Sheet pixel (0, 0) is centred on the sheet point
    (m_per_px / 2, m_per_px / 2); the sheet's frame (x along its columns, y along its rows, z 0 on it) is
    placed in the world by ``R_world_sheet`` (3, 3) and ``p_world_sheet`` (3,) m (default: the world frame)."""
    R_world_camera, p_world_camera = pose_matrices(np.asarray(pose, float))
    R_camera_world = R_world_camera.T
    R_ws = np.eye(3) if R_world_sheet is None else np.asarray(R_world_sheet, float)
    p_ws = np.zeros(3) if p_world_sheet is None else np.asarray(p_world_sheet, float)
    s = float(supersample)
    K = np.array([[s * camera["focal_px"], 0.0, s * (camera["cx_px"] + 0.5) - 0.5],
                  [0.0, s * camera["focal_px"], s * (camera["cy_px"] + 0.5) - 0.5], [0.0, 0.0, 1.0]])
    # p_camera = R_camera_world (R_world_sheet (x, y, 0) + p_world_sheet - p_world_camera)
    R_cs = R_camera_world @ R_ws
    E = np.column_stack([R_cs[:, 0], R_cs[:, 1], R_camera_world @ (p_ws - p_world_camera)])
    sheet_to_plane = np.array([[m_per_px, 0.0, 0.5 * m_per_px], [0.0, m_per_px, 0.5 * m_per_px], [0.0, 0.0, 1.0]])
    return K @ E @ sheet_to_plane


def render_sheet(sheet: np.ndarray, m_per_px: float, pose, camera: dict[str, float], size_px: tuple[int, int], *,
                 R_world_sheet=None, p_world_sheet=None, supersample: int = 3, blur_sigma_px: float = 0.5,
                 paper: float = 255.0) -> np.ndarray:
    """The image (H, W) float64 of the printed ``sheet`` (Hs, Ws) grey, placed in the world by
    ``R_world_sheet``, ``p_world_sheet`` (:func:`homography_sheet_to_image`; its printed side faces its -z),
    seen by a pinhole camera at ``pose``; ``size_px`` (width, height); the surround is ``paper``."""
    import cv2

    w, h = (int(v) for v in size_px)
    H = homography_sheet_to_image(m_per_px, pose, camera, supersample, R_world_sheet, p_world_sheet)
    fine = cv2.warpPerspective(np.asarray(sheet, np.float32), H, (w * supersample, h * supersample),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=float(paper))
    if blur_sigma_px > 0:
        fine = cv2.GaussianBlur(fine, (0, 0), blur_sigma_px * supersample)
    return cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA).astype(float)


def board_sheet(board: Board, dictionary: str = "DICT_4X4_50", px_per_square: int = 60) -> tuple[np.ndarray, float]:
    """The printed ChArUco ``board`` (Hs, Ws) uint8 without margin, and its m per sheet pixel."""
    from theograph.targets.coded import charuco_board

    cols, rows = board.squares
    sheet = charuco_board(board.squares, board.square_m, board.marker_m, dictionary).generateImage(
        (cols * px_per_square, rows * px_per_square), marginSize=0)
    return sheet, board.square_m / px_per_square


def charuco_scene(seed: int = 0, n_images: int = 5, *, board: Board = BOARD, dictionary: str = "DICT_4X4_50",
                  size_px: tuple[int, int] = (640, 480), focal_px: float = 700.0, distance_m: float = 0.5,
                  tilt_deg: tuple[float, float] = (20.0, 40.0), px_per_square: int = 60,
                  read_noise: float = 2.0) -> CodedScene:
    """``n_images`` images of ``board`` from cameras ``distance_m`` from its centre, tilted ``tilt_deg`` (range)
    from its normal at azimuths spread around it and rolled at random; every board corner is in view."""
    from theograph.model.free_camera import project_free
    from theograph.model.parameters import camera_parameters
    from theograph.targets.coded import board_points
    from theograph.targets.render import add_noise
    from theograph.units import rad_from_deg

    if n_images < 2:
        raise InputError(f"a bundle needs at least 2 images, got n_images = {n_images!r}")
    rng = np.random.default_rng(seed)
    cols, rows = board.squares
    sheet, m_per_px = board_sheet(board, dictionary, px_per_square)
    w, h = size_px
    camera = {"focal_px": float(focal_px), "cx_px": (w - 1) / 2.0, "cy_px": (h - 1) / 2.0}
    cam = camera_parameters(dict(camera), "pinhole")
    points = board_points(board, dictionary)
    xyz = np.array(list(points.values()))
    centre = np.array([cols * board.square_m / 2, rows * board.square_m / 2, 0.0])
    images, poses = {}, {}
    for k in range(n_images):
        azimuth = 2 * np.pi * (k + rng.uniform(-0.2, 0.2)) / n_images
        tilt = float(rad_from_deg(rng.uniform(*tilt_deg)))
        p_world_camera = centre + distance_m * np.array([np.sin(tilt) * np.cos(azimuth),
                                                         np.sin(tilt) * np.sin(azimuth), -np.cos(tilt)])
        pose = pose_vector(look_at(p_world_camera, centre + rng.normal(0, 0.01, 3), rng.uniform(-0.5, 0.5)),
                           p_world_camera)
        uv = project_free(np.repeat(pose[None], len(xyz), 0), np.repeat(cam.values[None], len(xyz), 0), xyz,
                          "pinhole", jacobians=False).uv
        if not np.all((uv > 10) & (uv < np.array([w, h]) - 10)):
            raise InputError(f"image {k + 1}: board corners leave the {w} x {h} px frame; move the cameras back "
                             f"(distance_m = {distance_m!r}) or widen the view (focal_px = {focal_px!r})")
        name = f"IMG{k + 1}"
        img = render_sheet(sheet, m_per_px, pose, camera, size_px)
        images[name] = np.clip(np.round(add_noise(img, rng, read_noise=read_noise)), 0, 255).astype(np.uint8)
        poses[name] = pose
    return CodedScene(images, poses, points, camera, (int(w), int(h)), board, dictionary)


def write_coded_project(scene: CodedScene, out_dir, *, control: tuple[str, ...] = (), control_sigma_m: float = 1e-4,
                        sigma_px: float = BOARD_SIGMA_PX, free: tuple[str, ...] = (), focal_start_px: float | None = None,
                        name: str = "coded_targets") -> Path:
    """Write ``scene`` as a project into ``out_dir``: the images (``images/IMGk.png``), ``coded_images.csv``
    (a ``coded-image`` entry with the board, its points at ``sigma_px``: by default the measured scatter of
    board corners), ``control.csv`` (the board corners ``control`` at their board
    coordinates with ``control_sigma_m``: they give the network its datum and scale), ``project.toml`` (camera
    K1, pinhole, ``free`` its estimated intrinsics, starting at the truth or at ``focal_start_px``) and
    ``truth.json``.  Returns the project file."""
    import json

    import cv2

    from theograph.files.output import prepare_folder, write_atomic
    from theograph.files.writer import TomlWriter, write_csv, write_text_atomic
    from theograph.units import mm_from_m

    unknown = [p for p in control if p not in scene.points]
    if unknown:
        raise InputError(f"control points {unknown} are not corners of the board ({', '.join(scene.points)})")
    if len(control) < 3:
        raise InputError(f"the board needs at least 3 control corners for a datum, got {list(control)}")
    out = prepare_folder(out_dir)
    for n, img in scene.images.items():
        ok, png = cv2.imencode(".png", img)
        write_atomic(out / "images" / f"{n}.png", png.tobytes())
    write_csv(out / "coded_images.csv", ["image", "camera", "file"],
              [[n, "K1", f"images/{n}.png"] for n in scene.images], "Images of a ChArUco board")
    write_csv(out / "control.csv", ["point", "x_m", "y_m", "z_m", "sigma_x_m", "sigma_y_m", "sigma_z_m"],
              [[p, *scene.points[p].tolist(), control_sigma_m, control_sigma_m, control_sigma_m] for p in control],
              "Board corners at their coordinates in the board's frame")
    w = TomlWriter()
    w.comment("Simulated by theograph.simulate.coded_images; truth.json has the truth.")
    w.set("schema", "theograph.project/1")
    w.set("name", name)
    w.table("cameras", "K1")
    w.set("distortion", "pinhole")
    w.set("width_px", scene.size_px[0])
    w.set("height_px", scene.size_px[1])
    for k, v in {**scene.camera, **({} if focal_start_px is None else {"focal_px": float(focal_start_px)})}.items():
        w.set(k, v)
    w.set("free", list(free))
    w.table("control")
    w.set("file", "control.csv")
    w.array_table("observations")
    w.set("type", "coded-image")
    w.set("file", "coded_images.csv")
    w.set("dictionary", scene.dictionary)
    w.set("sigma_px", sigma_px)
    b = scene.board
    w.set("board", {"squares": list(b.squares), "square_mm": float(mm_from_m(b.square_m)),
                    "marker_mm": float(mm_from_m(b.marker_m))})
    project = write_text_atomic(out / "project.toml", w.text())
    truth = {"schema": "theograph.truth/1", "scenario": name,
             "cameras": {"K1": {"distortion": "pinhole", "parameters": dict(scene.camera)}},
             "poses": {n: {"parameters": dict(zip(("x", "y", "z", "rx", "ry", "rz"), p.tolist()))}
                       for n, p in scene.poses.items()},
             "points": {n: {"xyz_m": x.tolist(), "kind": "target"} for n, x in scene.points.items()}}
    write_text_atomic(out / "truth.json", json.dumps(truth, indent=1) + "\n")
    return project
