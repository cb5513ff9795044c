"""No distortion: the ideal pinhole."""

from __future__ import annotations

import numpy as np

from theograph.model import distortion as _d


def distort(xn: np.ndarray, coef: np.ndarray, jacobians: bool = True, coef_jacobian: bool = True):
    if not jacobians:
        return xn.copy(), None, None
    J_xn = np.broadcast_to(np.eye(2), xn.shape[:-1] + (2, 2)).copy()
    return xn.copy(), J_xn, (np.zeros(xn.shape[:-1] + (2, 0)) if coef_jacobian else None)


MODEL = _d.DistortionModel("pinhole", "no distortion", (), distort, "projectPoints")
