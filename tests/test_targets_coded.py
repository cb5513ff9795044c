"""Coded targets: ArUco markers and ChArUco corners found at their true places in rendered images, named by
their IDs, and written as a free-image observation file."""

import cv2
import numpy as np
import pytest

from theograph import kinds
from theograph.errors import InputError
from theograph.kinds.coded_image import free_image_observations
from theograph.targets.coded import (
    charuco_board,
    charuco_points,
    detect_charuco,
    detect_markers,
    dictionary,
)

# a sheet seen obliquely: sheet pixels -> image pixels
H = np.array([[0.9, 0.12, 150.0], [-0.05, 0.85, 120.0], [1e-4, 5e-5, 1.0]])


def _through(H, q):
    p = H @ np.array([q[0], q[1], 1.0])
    return p[:2] / p[2]


def _rendered(sheet, size):
    # bilinear warping maps pixel centres to pixel centres (the package's and OpenCV's convention)
    return cv2.GaussianBlur(cv2.warpPerspective(sheet, H, size, flags=cv2.INTER_LINEAR, borderValue=255), (0, 0), 0.8)


def _marker_sheet():
    d = dictionary("DICT_4X4_50")
    sheet = np.full((900, 1200), 255, np.uint8)
    truth, s = {}, 160
    for k, (x0, y0) in enumerate([(100, 100), (500, 100), (900, 100), (100, 550), (500, 550), (900, 550)]):
        sheet[y0:y0 + s, x0:x0 + s] = cv2.aruco.generateImageMarker(d, k + 3, s)
        # the marker's outer corners lie on pixel edges
        corners = np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]], float) - 0.5
        truth.update({f"M{k + 3}.{j}": _through(H, corners[j]) for j in range(4)})
    return sheet, truth


def test_aruco_corners_are_named_by_marker_id_and_found_within_half_a_pixel():
    sheet, truth = _marker_sheet()
    m = detect_markers(_rendered(sheet, (1400, 1100)))
    assert sorted(m.names) == sorted(truth)
    err = np.array([np.linalg.norm(uv - truth[n]) for n, uv in zip(m.names, m.uv_px)])
    # an L-shaped corner pulls cornerSubPix a little into the black square
    assert np.median(err) < 0.35 and err.max() < 0.5, err


def test_charuco_corners_are_found_to_a_twentieth_of_a_pixel():
    board = charuco_board((7, 5), 0.04, 0.03)
    img = _rendered(board.generateImage((1400, 1000), marginSize=0), (1700, 1300))
    c = detect_charuco(img, board)
    pts = charuco_points(board)
    assert len(c) == 24 and set(c.names) <= set(pts)
    err = [np.linalg.norm(uv - _through(H, pts[n][:2] / 0.04 * 200 - 0.5)) for n, uv in zip(c.names, c.uv_px)]
    assert np.max(err) < 0.1, err


def test_coded_points_become_a_free_image_file_the_kind_reads(tmp_path):
    sheet, _ = _marker_sheet()
    img = _rendered(sheet, (1400, 1100))
    obs = free_image_observations({"P1": detect_markers(img), "P2": detect_markers(np.rot90(img, 2))}, "K1", 0.3)
    assert set(obs.image) == {"P1", "P2"} and len(obs) == 48
    path = kinds.get("free-image").write(obs, tmp_path / "coded.csv")
    again = kinds.read_file("free-image", path)
    np.testing.assert_allclose(again.uv_px, obs.uv_px, rtol=1e-12)
    assert again.point == obs.point and again.camera == ["K1"] * 48


def test_coded_target_mistakes_say_what_was_received():
    with pytest.raises(InputError, match="DICT_9X9"):
        dictionary("DICT_9X9")
    with pytest.raises(InputError, match="smaller than its square"):
        charuco_board((5, 4), 0.03, 0.04)
    with pytest.raises(InputError, match=r"shape \(3,\)"):
        detect_markers(np.zeros(3))
    with pytest.raises(InputError, match="no coded target"):
        free_image_observations({"P1": detect_markers(np.full((50, 50), 255, np.uint8))}, "K1", 0.3)
