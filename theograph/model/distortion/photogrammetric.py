"""Close-range photogrammetry's lens model: radial A1-A3, decentring B1-B2, affinity and shear C1-C2.

Close-range software states a camera on its sensor in millimetres: principal distance ``c``, principal point
``x0, y0`` from the sensor's centre, image coordinates x right and y *up*, and corrections

``dx = x (A1 r^2 + A2 r^4 + A3 r^6) + B1 (r^2 + 2 x^2) + 2 B2 x y + C1 x + C2 y``
``dy = y (A1 r^2 + A2 r^4 + A3 r^6) + 2 B1 x y + B2 (r^2 + 2 y^2)``

(r in mm).  Here the model acts, like every lens model of the package, on normalised coordinates
``xn = x / c``, ``yn = -y / c`` (OpenCV's y down), forward (ideal -> imaged, ``xd = xn + d(xn)``), with the
dimensionless coefficients

``a1 = A1 c^2, a2 = A2 c^4, a3 = A3 c^6, b1 = B1 c, b2 = -B2 c, c1 = C1, c2 = -C2``

so that ``xd = xn (1 + a1 r^2 + a2 r^4 + a3 r^6) + b1 (r^2 + 2 xn^2) + 2 b2 xn yn + c1 xn + c2 yn`` and
``yd = yn (1 + ...) + 2 b1 xn yn + b2 (r^2 + 2 yn^2)``.  :func:`camera_from_sensor` and
:func:`sensor_from_camera` convert a camera between the two with the pixel pitch; both are exact.

OpenCV's Brown model (``brown``: k1, k2, p1, p2, k3) is this model with ``c1 = c2 = 0``: ``k1, k2, k3 = a1, a2,
a3``, ``p1 = b2``, ``p2 = b1`` exactly (:func:`brown_from_photogrammetric`, :func:`photogrammetric_from_brown`).
Affinity and shear are not exact in OpenCV's pixel models: ``c1`` scales x without scaling the distortion
terms (a change of ``fx`` would), and our intrinsics have no skew (``cv2`` K's does, scaling everything too), so
the conversion refuses them unless asked for the first-order approximation (``c1`` as a change of ``fx``,
``c2`` dropped).
Software that *subtracts* the corrections evaluated at the imaged point (the inverse direction) differs from
the forward form at second order in the distortion (a few 0.01 px at 10 px of distortion): the inverse of such
a polynomial is no polynomial of the same form, so that conversion is not exact either.
"""

from __future__ import annotations

import numpy as np

from theograph.model import distortion as _d
from theograph.model.distortion.brown import tangential, tangential_coefficient_jacobian

COEFFICIENTS = ("a1", "a2", "a3", "b1", "b2", "c1", "c2")


def distort(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True):
    """``coef`` (N, 7) = (a1, a2, a3, b1, b2, c1, c2), see the module docstring."""
    coef = np.broadcast_to(coef, xn.shape[:-1] + (7,))
    a1, a2, a3, b1, b2, c1, c2 = (coef[..., i] for i in range(7))
    x, y = xn[..., 0], xn[..., 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (a1 + r2 * (a2 + r2 * a3))
    # the decentring terms are OpenCV's tangential ones with p1 = b2, p2 = b1
    t, Jt = tangential(x, y, r2, b2, b1, jacobians)
    xd = xn * radial[..., None] + t
    xd[..., 0] += c1 * x + c2 * y
    if not jacobians:
        return xd, None, None
    dradial = a1 + r2 * (2.0 * a2 + 3.0 * a3 * r2)
    J_xn = _d.radial_scale_jacobian(xn, radial, dradial)
    J_xn += Jt  # (in place: no third (N, 2, 2) array)
    J_xn[..., 0, 0] += c1
    J_xn[..., 0, 1] += c2
    if not coef_jacobian:
        return xd, J_xn, None
    J_coef = np.zeros(xn.shape[:-1] + (2, 7))
    r4 = r2 * r2
    J_coef[..., :, 0] = xn * r2[..., None]
    J_coef[..., :, 1] = xn * r4[..., None]
    J_coef[..., :, 2] = xn * (r4 * r2)[..., None]
    Jp = tangential_coefficient_jacobian(x, y, r2)  # columns (p1, p2) = (b2, b1)
    J_coef[..., :, 3] = Jp[..., :, 1]
    J_coef[..., :, 4] = Jp[..., :, 0]
    J_coef[..., 0, 5] = x
    J_coef[..., 0, 6] = y
    return xd, J_xn, J_coef


MODEL = _d.DistortionModel(
    "photogrammetric", "close-range photogrammetry's radial A1-A3, decentring B1-B2, affinity and shear C1-C2 "
    "(normalised: a1 = A1 c^2 ..., see theograph/model/distortion/photogrammetric.py)",
    (_d.Coefficient("a1", "radial, r^2 term (A1 c^2)"), _d.Coefficient("a2", "radial, r^4 term (A2 c^4)"),
     _d.Coefficient("a3", "radial, r^6 term (A3 c^6)"), _d.Coefficient("b1", "decentring B1 c"),
     _d.Coefficient("b2", "decentring -B2 c (image y down)"), _d.Coefficient("c1", "affinity C1 (x scale)"),
     _d.Coefficient("c2", "shear -C2 (image y down)")),
    distort)
