"""The direction-uncertainty maps of a calibration given in any form: a result file, a solved project or a
Result.  The maps themselves (:mod:`theograph.direction_uncertainty`) take the calibration and its
covariance; this module gets both as the intersection does (:mod:`theograph.project.intersection`)."""

from __future__ import annotations

from theograph.direction_uncertainty import MapSettings, map_variables, maps_section
from theograph.project.intersection import calibration_covariance, calibration_source


def direction_maps(calibration, image_size_px: dict | None = None, settings: MapSettings = MapSettings(),
                   covariance: str = "joint") -> dict:
    """The ``direction_uncertainty`` section of a result file for ``calibration`` (a result file path, a
    :class:`theograph.project.run.Solved`, a Result or a CalibrationSource; the covariance as
    :func:`theograph.project.intersection.calibration_covariance` gets it, ``'joint'`` or ``'blocks'``).
    ``image_size_px``: camera name -> (width, height) (else twice the principal point, noted).  Raises
    InputError when the calibration holds no covariance of its cameras' parameters."""
    cal = calibration_source(calibration)
    cov, how = calibration_covariance(cal, map_variables(cal), covariance)
    return maps_section(cal, cov, how, image_size_px, settings)
