"""The photogrammetric lens model (A1-A3, B1-B2, C1-C2 in mm on the sensor): its sensor statement converts
exactly both ways, it equals OpenCV's Brown model where it has no affinity or shear, and refuses to pretend
otherwise where it has."""

import cv2
import numpy as np
import pytest

from theograph.errors import InputError
from theograph.model import camera_parameters
from theograph.model.distortion import get
from theograph.model.free_camera import pose_from_opencv, project_free
from theograph.model.photogrammetric_camera import (
    brown_from_photogrammetric,
    camera_from_sensor,
    photogrammetric_from_brown,
    sensor_from_camera,
)

# a 24 x 36 mm camera of 6 um pixels with a 24 mm lens, as close-range software states it
SENSOR = dict(c_mm=24.1, x0_mm=0.12, y0_mm=-0.08, pixel_mm=0.006, width_px=6000, height_px=4000,
              A1=-2.1e-4, A2=3.5e-7, A3=-4e-10, B1=1.2e-5, B2=-8e-6, C1=5e-5, C2=-3e-5)


def test_the_sensor_statement_converts_exactly_both_ways():
    cam = camera_from_sensor(**SENSOR)
    assert cam["focal_px"] == pytest.approx(24.1 / 0.006) and cam["cx_px"] == pytest.approx(2999.5 + 20.0)
    assert cam["cy_px"] == pytest.approx(1999.5 + 0.08 / 0.006)  # y up on the sensor, v down in the image
    back = sensor_from_camera(cam, 0.006, 6000, 4000)
    for k, v in SENSOR.items():
        if k in back:
            assert back[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k


def test_the_model_is_the_stated_corrections_in_millimetres():
    cam = camera_from_sensor(**SENSOR)
    x_mm, y_mm = np.array([8.0, -5.0, 14.0]), np.array([6.0, 9.0, -10.0])
    c = SENSOR["c_mm"]
    xd, _, _ = get("photogrammetric").distort(np.column_stack([x_mm / c, -y_mm / c]), cam.values[None, 4:], False)
    r2 = x_mm**2 + y_mm**2
    s = SENSOR
    radial = s["A1"] * r2 + s["A2"] * r2**2 + s["A3"] * r2**3
    dx = x_mm * radial + s["B1"] * (r2 + 2 * x_mm**2) + 2 * s["B2"] * x_mm * y_mm + s["C1"] * x_mm + s["C2"] * y_mm
    dy = y_mm * radial + 2 * s["B1"] * x_mm * y_mm + s["B2"] * (r2 + 2 * y_mm**2)
    np.testing.assert_allclose(xd[:, 0] * c, x_mm + dx, rtol=0, atol=1e-12)
    np.testing.assert_allclose(-xd[:, 1] * c, y_mm + dy, rtol=0, atol=1e-12)


def test_without_affinity_and_shear_it_is_opencvs_brown_model_exactly():
    sensor = {**SENSOR, "C1": 0.0, "C2": 0.0}
    cam = camera_from_sensor(**sensor)
    brown = brown_from_photogrammetric(cam)
    rng = np.random.default_rng(3)
    X = rng.normal(size=(30, 3)) + [0, 0, 0]
    rvec, tvec = np.array([0.1, -0.2, 0.05]), np.array([0.0, 0.0, 6.0])
    pose = np.repeat(pose_from_opencv(rvec, tvec)[None], 30, 0)
    uv = project_free(pose, np.repeat(cam.values[None], 30, 0), X, "photogrammetric").uv
    K = np.array([[brown["focal_px"], 0, brown["cx_px"]], [0, brown["focal_px"], brown["cy_px"]], [0, 0, 1]])
    ref = cv2.projectPoints(X, rvec, tvec, K, brown.values[4:])[0][:, 0]
    np.testing.assert_allclose(uv, ref, atol=1e-8)
    np.testing.assert_allclose(photogrammetric_from_brown(brown).values, cam.values, rtol=1e-15)


def test_affinity_and_shear_are_refused_unless_approximated():
    cam = camera_from_sensor(**SENSOR)
    with pytest.raises(InputError, match="no exact equivalent"):
        brown_from_photogrammetric(cam)
    approx = brown_from_photogrammetric(cam, approximate=True)
    # first order: fx carries the affinity, fy is unchanged
    assert approx["focal_px"] * approx["aspect"] == pytest.approx(cam["focal_px"])
    with pytest.raises(InputError, match="pixel size"):
        camera_from_sensor(**{**SENSOR, "pixel_mm": 0.0})
    with pytest.raises(InputError, match="photogrammetric"):
        sensor_from_camera(camera_parameters({"focal_px": 1000.0}), 0.006, 100, 100)
