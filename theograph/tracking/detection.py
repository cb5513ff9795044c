"""Finding and measuring the tracked target in a frame.

A detector is a callable ``detector(image) -> list[Detection]`` (empty when the target is not in the frame).
The built-in ones (:func:`make_detector`):

* ``'spot'`` -- a bright spot (a lamp, a flare, a sunlit target against the sky): the brightest point of the
  lightly smoothed frame, then :func:`theograph.targets.centroid_spot` or
  :func:`~theograph.targets.fit_gaussian_spot` in a window around it (centre and 2x2 covariance);
* ``'disc'`` / ``'ring'`` -- a circular marker: :func:`theograph.targets.measure_disc_marker` /
  :func:`~theograph.targets.measure_ring_marker` in a window around the darkest (``polarity='dark'``) or
  brightest point;
* ``'aruco'`` -- OpenCV ArUco markers of a dictionary (``cv2.aruco``), each reported with its ID; the centre
  is the intersection of the marker's diagonals (the image of the square's centre under perspective), its
  covariance ``corner_sigma_px^2 / 4`` I (four corners of independent noise).

A user's detector is any callable of that signature (:class:`Detection` or ``(target, uv_px, cov_px2)``
tuples; :func:`as_detections` converts).  The tracker follows one target: ``target`` names which detection
('spot' for a spot or a marker, the ArUco ID as text for markers).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from theograph.errors import ConvergenceError, InputError

DETECTORS = ("spot", "disc", "ring", "aruco")


@dataclass(frozen=True)
class Detection:
    """One target measured in a frame: ``target`` its name (an ArUco marker's ID as text), ``uv_px`` (2,)
    full-frame px (OpenCV convention), ``cov_px2`` (2, 2) px^2, ``method``."""

    target: str
    uv_px: np.ndarray
    cov_px2: np.ndarray
    method: str = ""


def as_detections(found) -> list[Detection]:
    """A user detector's answer as :class:`Detection` objects (InputError quoting what was received)."""
    out = []
    for d in found or ():
        if isinstance(d, Detection):
            out.append(d)
            continue
        try:
            target, uv, cov = d
            uv = np.asarray(uv, float).reshape(2)
            cov = np.asarray(cov, float).reshape(2, 2)
        except (TypeError, ValueError):
            raise InputError(f"a detector must return Detection objects or (target, uv_px (2,), cov_px2 (2, 2)) "
                             f"tuples, got {d!r}") from None
        if not (np.all(np.isfinite(uv)) and np.all(np.isfinite(cov)) and np.linalg.det(cov) > 0):
            raise InputError(f"a detection needs finite pixels and a positive-definite covariance, got "
                             f"uv={uv.tolist()}, cov={cov.tolist()}")
        out.append(Detection(str(target), uv, cov, "user"))
    return out


def _window(image: np.ndarray, centre, half: int):
    h, w = image.shape[:2]
    u0 = int(min(max(round(centre[0]) - half, 0), max(w - 2 * half - 1, 0)))
    v0 = int(min(max(round(centre[1]) - half, 0), max(h - 2 * half - 1, 0)))
    return (u0, v0, min(2 * half + 1, w - u0), min(2 * half + 1, h - v0))


def _extreme(image: np.ndarray, bright: bool):
    import cv2

    g = cv2.GaussianBlur(np.asarray(image, np.float32), (0, 0), 1.0)
    lo, hi, lo_at, hi_at = cv2.minMaxLoc(g)
    return (hi_at if bright else lo_at), g


def detect_spot(image, *, method: str = "fit", half_px: int = 7, min_snr: float = 8.0, noise_sigma=None,
                gain_e_per_dn: float | None = None, read_noise_dn: float = 0.0) -> list[Detection]:
    """The brightest spot of ``image`` (module docstring); [] when none rises ``min_snr`` above the noise.
    ``method``: 'fit' (:func:`theograph.targets.fit_gaussian_spot`) or 'centroid'
    (:func:`theograph.targets.centroid_spot`, several times faster).  Their covariances assume one noise
    level for every pixel; a bright spot's own photon noise makes that optimistic (2-3x in variance for a
    spot of 8 times the sky).  Give the sensor's ``gain_e_per_dn`` (and ``read_noise_dn``) and the fit weights
    every pixel by its own variance ``read_noise^2 + DN / gain`` (+ 1/12 for integer frames) and its
    covariance is honest."""
    from theograph.targets import centroid_spot, fit_gaussian_spot

    if method not in ("centroid", "fit"):
        raise InputError(f"the spot method must be 'centroid' or 'fit', got {method!r}")
    if gain_e_per_dn is not None:
        if method != "fit" or noise_sigma is not None or not gain_e_per_dn > 0:
            raise InputError(f"gain_e_per_dn (> 0, got {gain_e_per_dn!r}) is for method 'fit' without "
                             "noise_sigma")
        # integer frames add the rounding's 1/12 DN^2
        quant = 1.0 / 12.0 if np.issubdtype(np.asarray(image).dtype, np.integer) else 0.0
        noise_sigma = np.sqrt(read_noise_dn ** 2 + quant
                              + np.clip(np.asarray(image, float), 0.0, None) / gain_e_per_dn)

    img = np.asarray(image)
    if img.ndim != 2:
        raise InputError(f"the spot detector needs a grey frame (H, W), got shape {img.shape}")
    at, _ = _extreme(img, True)
    roi = _window(img, at, half_px)
    try:
        m = (fit_gaussian_spot(img, roi, min_snr=min_snr, noise_sigma=noise_sigma) if method == "fit" else
             centroid_spot(img, roi, min_snr=min_snr, noise_sigma=noise_sigma))
    except (InputError, ConvergenceError):
        return []
    if m.covariance_px2 is None or not np.all(np.isfinite(m.covariance_px2)):
        return []
    return [Detection("spot", np.asarray(m.centre_px, float), np.asarray(m.covariance_px2, float), m.method)]


def detect_marker(image, *, ring: bool = False, polarity: str = "dark", half_px: int = 20,
                  min_snr: float = 5.0) -> list[Detection]:
    """A disc or ring marker near the darkest (or brightest) point of ``image``; [] when none is found."""
    from theograph.targets import measure_disc_marker, measure_ring_marker

    img = np.asarray(image)
    at, _ = _extreme(img, polarity == "bright")
    roi = _window(img, at, half_px)
    fn = measure_ring_marker if ring else measure_disc_marker
    try:
        m = fn(img, roi, polarity=polarity, min_snr=min_snr)
    except (InputError, ConvergenceError):
        return []
    if m.covariance_px2 is None:
        return []
    return [Detection("spot", np.asarray(m.centre_px, float), np.asarray(m.covariance_px2, float), m.method)]


def _diagonal_crossing(c: np.ndarray) -> np.ndarray:
    """Intersection (2,) of the diagonals 0-2 and 1-3 of a quadrilateral's corners (4, 2)."""
    p, r = c[0], c[2] - c[0]
    q, s = c[1], c[3] - c[1]
    den = r[0] * s[1] - r[1] * s[0]
    if abs(den) < 1e-12:
        return c.mean(axis=0)
    t = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / den
    return p + t * r


def aruco_detector(dictionary: str = "DICT_4X4_50", corner_sigma_px: float = 0.3) -> Callable:
    """A detector of the ArUco markers of ``dictionary`` (a ``cv2.aruco`` name), IDs as target names."""
    import cv2

    if not hasattr(cv2.aruco, dictionary) or not dictionary.startswith("DICT_"):
        raise InputError(f"unknown ArUco dictionary {dictionary!r}; e.g. DICT_4X4_50, DICT_6X6_250")
    if not corner_sigma_px > 0:
        raise InputError(f"corner_sigma_px must be > 0, got {corner_sigma_px!r}")
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)),
                                  cv2.aruco.DetectorParameters())
    cov = np.eye(2) * corner_sigma_px ** 2 / 4.0

    def detect(image) -> list[Detection]:
        img = np.asarray(image)
        if img.dtype != np.uint8:
            img = np.clip(img, 0, 255).astype(np.uint8)
        corners, ids, _ = det.detectMarkers(img)
        if ids is None:
            return []
        return [Detection(str(int(i)), _diagonal_crossing(np.asarray(c, float).reshape(4, 2)), cov.copy(), "aruco")
                for c, i in zip(corners, ids.reshape(-1))]

    return detect


def make_detector(kind: str, **options) -> Callable:
    """A built-in detector by name (:data:`DETECTORS`) with its options (module docstring)."""
    if kind == "spot":
        return lambda image: detect_spot(image, **options)
    if kind in ("disc", "ring"):
        return lambda image: detect_marker(image, ring=kind == "ring", **options)
    if kind == "aruco":
        return aruco_detector(**options)
    raise InputError(f"unknown detector {kind!r}; expected one of {DETECTORS} or a callable")


def pick(detections: list[Detection], target: str) -> Detection | None:
    """The detection of ``target`` (the first one when several carry the name), or None."""
    for d in detections:
        if d.target == target:
            return d
    return None


def isotropic_sigma_px(cov_px2: np.ndarray) -> float:
    """A scalar pixel sigma for a 2x2 covariance: the root of its larger eigenvalue (never optimistic)."""
    return math.sqrt(float(np.linalg.eigvalsh(0.5 * (cov_px2 + cov_px2.T))[-1]))
