"""Distortion (lens) models by name: each maps normalised image coordinates to distorted ones, with
analytic Jacobians, and has its own coefficient vector.

A camera's parameter vector is its four intrinsics (``focal_px``, ``aspect``, ``cx_px``, ``cy_px``;
:data:`theograph.model.parameters.INTRINSIC_PARAMETERS`) followed by its model's coefficients:

========================  ==================================================  ===============================
model                     coefficients                                        equal to
========================  ==================================================  ===============================
``pinhole``               none                                                ``cv2.projectPoints`` (no dist.)
``brown``                 k1, k2, p1, p2, k3                                  ``cv2.projectPoints``
``rational``              k1, k2, p1, p2, k3, k4, k5, k6                      ``cv2.projectPoints``
``fisheye``               k1, k2, k3, k4                                      ``cv2.fisheye.projectPoints``
``image_radial``          k1 (document 000's k)                               document 000 eq (24)
``photogrammetric``       a1, a2, a3, b1, b2, c1, c2 (A1-A3, B1-B2, C1-C2)    ``brown`` where c1 = c2 = 0
========================  ==================================================  ===============================

Every model's ``distort(xn, coef, jacobians, coef_jacobian)`` takes ``xn`` (N, 2) normalised undistorted
coordinates (x/z, y/z in the camera frame) and ``coef`` (N, K) and returns ``xd`` (N, 2), ``J_xn``
(N, 2, 2) and ``J_coef`` (N, 2, K) (None when not asked for).  docs/extending.md shows how to add one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError


@dataclass(frozen=True)
class Coefficient:
    name: str
    description: str


@dataclass(frozen=True)
class DistortionModel:
    """A named distortion model: its coefficients (in camera-vector order after the intrinsics), the
    function that applies it, and the OpenCV function it equals (None for models OpenCV does not have)."""

    name: str
    description: str
    coefficients: tuple[Coefficient, ...]
    distort: Callable
    opencv: str | None = None  # 'projectPoints' or 'fisheye.projectPoints'

    @property
    def coefficient_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coefficients)

    @property
    def size(self) -> int:
        return len(self.coefficients)


MODELS: dict[str, DistortionModel] = {}


def register(model: DistortionModel) -> DistortionModel:
    """Make ``model`` known by its name (camera tables, project files and result files name it)."""
    if model.name in MODELS and MODELS[model.name] is not model:
        raise InputError(f"a distortion model named {model.name!r} is registered already")
    MODELS[model.name] = model
    return model


def get(name: str) -> DistortionModel:
    try:
        return MODELS[name]
    except KeyError:
        raise InputError(f"unknown distortion model {name!r}; expected one of {', '.join(MODELS)}") from None


def radial_scale_jacobian(xn: np.ndarray, scale: np.ndarray, dscale_dr2: np.ndarray) -> np.ndarray:
    """``d(scale(r^2) xn) / d xn`` (N, 2, 2) = ``scale I + 2 dscale/dr^2 xn xn^T``: the part every radially
    symmetric model shares."""
    # built component-major (2, 2, N) and returned as its (N, 2, 2) view: the N-long rows are contiguous,
    # where (N, 2, 2) entry by entry strides through memory (several times slower)
    xy = np.moveaxis(xn, -1, 0)  # (2, N) view
    s2xy = (2.0 * dscale_dr2) * xy
    J = np.multiply(s2xy[:, None], xy[None], out=np.empty((2, 2) + xn.shape[:-1]))  # (2 dscale/dr^2 u_i) u_j
    J[0, 0] += scale
    J[1, 1] += scale
    return J.transpose(*range(2, J.ndim), 0, 1)


from theograph.model.distortion import brown, fisheye, image_radial, photogrammetric, pinhole, rational  # noqa: E402

for _module in (pinhole, brown, rational, fisheye, image_radial, photogrammetric):
    register(_module.MODEL)
