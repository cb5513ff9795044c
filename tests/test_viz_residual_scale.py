"""``theograph view``'s residual magnification is told in words that fit the cameras: one image width, or the
median of several cameras' widths named as such."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_report_close_range import free_result
from theograph.viz import layers
from theograph.viz.geometry import residual_scale
from theograph.viz.scene import scene_from


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return scene_from(free_result(tmp_path_factory.mktemp("free") / "project"))


def test_one_camera_gives_its_image_width(scene):
    assert set(scene.free_images.camera) == {"K1"} and scene.cameras["K1"].width_px == 4000
    assert "drawn as about 3 % of the 4000 px image width, rounded down" in layers.style_for(scene).residual_scale_why


def test_cameras_of_several_widths_give_the_median_of_their_widths(scene):
    """Two cameras 6000 and 4000 px wide: the arrows are scaled to 3 % of 5000 px, which is neither camera's
    width, and the words say it is the median."""
    fi = scene.free_images
    second = np.isin(fi.image, sorted(set(fi.image))[::2])
    cameras = {"K1": dataclasses.replace(scene.cameras["K1"], width_px=6000.0),
               "K2": dataclasses.replace(scene.cameras["K1"], name="K2", width_px=4000.0)}
    two = dataclasses.replace(scene, cameras=cameras,
                              free_images=dataclasses.replace(fi, camera=np.where(second, "K2", fi.camera)))
    style = layers.style_for(two)
    assert style.residual_scale == residual_scale(fi.residual_px[~fi.flagged], 5000.0)
    why = style.residual_scale_why
    assert "of 5000 px, the median of the image widths of the 2 cameras (4000 to 6000 px)" in why, why
    assert "the 5000 px image width" not in why
