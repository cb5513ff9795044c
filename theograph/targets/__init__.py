"""Sub-pixel image measurement of the targets the methods observe (numpy + OpenCV).

Pixel convention (OpenCV) everywhere: the centre of the top-left pixel is (u, v) = (0, 0), u to the
right (column), v down (row); pixel (i, j) covers [i - 1/2, i + 1/2] x [j - 1/2, j + 1/2].  A region of
interest is ``roi = (u_min, v_min, width, height)`` (like ``cv2.Rect``); results are in full-image px.

- Collimator star spot: :func:`centroid_spot`, :func:`fit_gaussian_spot` (pixel-integrated Gaussian),
  Cramer-Rao bound :func:`spot_centre_crb`.
- Circular markers: :func:`measure_disc_marker`, :func:`measure_ring_marker`.
- Checkerboard / black-white block corners: :func:`measure_checker_corner`.
- Pole tops: :func:`measure_pole_top`.
- Coded targets (ArUco markers, ChArUco corners) named by their IDs: :mod:`theograph.targets.coded`.
- Synthetic images with known truth: :mod:`theograph.targets.render`.

Every measurement returns a dataclass with ``centre_px`` (2,), ``covariance_px2`` (2, 2) or None,
``method`` and ``quality`` (:class:`QualityFlags`), and raises :class:`theograph.errors.InputError`
(quoting the image shape and ROI) for an empty/outside ROI, saturated target pixels or no target found.
"""

from theograph.targets.corner import measure_checker_corner
from theograph.targets.crb import spot_centre_crb, spot_fisher_information
from theograph.targets.marker import measure_disc_marker, measure_ring_marker
from theograph.targets.pole import measure_pole_top
from theograph.targets.render import (
                                      add_noise,
                                      render_checker_corner,
                                      render_disc,
                                      render_gaussian_spot,
                                      render_pole,
                                      render_ring,
)
from theograph.targets.results import (
                                      CornerMeasurement,
                                      Ellipse,
                                      MarkerMeasurement,
                                      PoleTopMeasurement,
                                      QualityFlags,
                                      SpotMeasurement,
                                      TargetMeasurement,
)
from theograph.targets.spot import centroid_spot, fit_gaussian_spot

__all__ = [
    "CornerMeasurement", "Ellipse", "MarkerMeasurement", "PoleTopMeasurement", "QualityFlags",
    "SpotMeasurement", "TargetMeasurement",
    "add_noise", "centroid_spot", "fit_gaussian_spot", "measure_checker_corner", "measure_disc_marker",
    "measure_pole_top", "measure_ring_marker", "render_checker_corner", "render_disc",
    "render_gaussian_spot", "render_pole", "render_ring", "spot_centre_crb", "spot_fisher_information",
]
