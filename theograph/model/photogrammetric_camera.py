"""Conversions of a ``photogrammetric`` camera (:mod:`theograph.model.distortion.photogrammetric`): to and
from the statement on the sensor in mm that close-range software uses, and to and from OpenCV's Brown model
where that is exact.  Apart from the lens model itself, so that the model's parameter sets can be built
here without the lens model importing them."""

from __future__ import annotations

from theograph.errors import InputError
from theograph.model.distortion.photogrammetric import COEFFICIENTS


def camera_from_sensor(c_mm: float, x0_mm: float, y0_mm: float, pixel_mm: float, width_px: int, height_px: int,
                       A1=0.0, A2=0.0, A3=0.0, B1=0.0, B2=0.0, C1=0.0, C2=0.0, pixel_y_mm: float | None = None):
    """A ``photogrammetric`` camera :class:`~theograph.model.parameters.ParameterSet` of a camera stated on its
    sensor: principal distance ``c_mm``, principal point ``x0_mm, y0_mm`` from the sensor's centre (y up), pixels
    of ``pixel_mm`` (``pixel_y_mm`` high where not square: aspect ``pixel_mm / pixel_y_mm``), the sensor
    ``width_px`` x ``height_px``, and the corrections in mm units."""
    from theograph.model.parameters import camera_parameters

    pixel_y_mm = pixel_mm if pixel_y_mm is None else pixel_y_mm
    if not (pixel_mm > 0 and pixel_y_mm > 0 and c_mm > 0 and width_px > 0 and height_px > 0):
        raise InputError(f"expected a positive principal distance, pixel size and sensor size, got c_mm={c_mm!r}, "
                         f"pixel_mm={pixel_mm!r}, pixel_y_mm={pixel_y_mm!r}, {width_px!r} x {height_px!r} px")
    c = float(c_mm)
    values = {"focal_px": c / pixel_mm, "aspect": pixel_mm / pixel_y_mm,
              "cx_px": (width_px - 1) / 2.0 + x0_mm / pixel_mm,
              "cy_px": (height_px - 1) / 2.0 - y0_mm / pixel_y_mm,
              "a1": A1 * c**2, "a2": A2 * c**4, "a3": A3 * c**6, "b1": B1 * c, "b2": -B2 * c, "c1": C1, "c2": -C2}
    return camera_parameters(values, "photogrammetric")


def sensor_from_camera(camera, pixel_mm: float, width_px: int, height_px: int,
                       non_square: bool = False) -> dict[str, float]:
    """Inverse of :func:`camera_from_sensor`: ``c_mm, x0_mm, y0_mm, A1 .. C2`` of a ``photogrammetric`` camera
    with pixels ``pixel_mm`` wide, square (aspect 1) unless ``non_square``: then ``pixel_y_mm`` too (``pixel_mm /
    aspect``)."""
    v = dict(zip(camera.names, camera.values))
    if tuple(camera.names[4:]) != COEFFICIENTS:
        raise InputError(f"expected a 'photogrammetric' camera, got the parameters {list(camera.names)}")
    if abs(v["aspect"] - 1.0) > 1e-12 and not non_square:
        raise InputError(f"the sensor statement has square pixels; this camera has aspect {v['aspect']!r}")
    c = v["focal_px"] * pixel_mm
    pixel_y_mm = pixel_mm / v["aspect"] if non_square else pixel_mm
    return {"c_mm": c, "x0_mm": (v["cx_px"] - (width_px - 1) / 2.0) * pixel_mm,
            "y0_mm": ((height_px - 1) / 2.0 - v["cy_px"]) * pixel_y_mm,
            **({"pixel_y_mm": pixel_y_mm} if non_square else {}),
            "A1": v["a1"] / c**2, "A2": v["a2"] / c**4, "A3": v["a3"] / c**6, "B1": v["b1"] / c, "B2": -v["b2"] / c,
            "C1": v["c1"], "C2": -v["c2"]}


def brown_from_photogrammetric(camera, approximate: bool = False):
    """The ``brown`` camera equal to a ``photogrammetric`` one: exact when ``c1 = c2 = 0``; otherwise an
    InputError, unless ``approximate`` (``c1`` folded into ``fx``, ``c2`` dropped: first order only)."""
    from theograph.model.parameters import camera_parameters

    v = dict(zip(camera.names, camera.values))
    if (v["c1"] or v["c2"]) and not approximate:
        raise InputError(f"affinity c1 = {v['c1']!r} and shear c2 = {v['c2']!r} have no exact equivalent in OpenCV's "
                         "pixel models (module docstring); pass approximate=True for the first-order one")
    # c1 scales x: fx (1 + c1) with fy = fx aspect unchanged (zero when not approximating: checked above)
    s = 1.0 + v["c1"]
    return camera_parameters({"focal_px": v["focal_px"] * s, "aspect": v["aspect"] / s, "cx_px": v["cx_px"],
                              "cy_px": v["cy_px"], "k1": v["a1"],
                              "k2": v["a2"], "k3": v["a3"], "p1": v["b2"], "p2": v["b1"]}, "brown")


def photogrammetric_from_brown(camera):
    """The ``photogrammetric`` camera equal to a ``brown`` one (exact)."""
    from theograph.model.parameters import camera_parameters

    v = dict(zip(camera.names, camera.values))
    return camera_parameters({"focal_px": v["focal_px"], "aspect": v["aspect"], "cx_px": v["cx_px"],
                              "cy_px": v["cy_px"], "a1": v["k1"], "a2": v["k2"], "a3": v["k3"], "b1": v["p2"],
                              "b2": v["p1"]}, "photogrammetric")
