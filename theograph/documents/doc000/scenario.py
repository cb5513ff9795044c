"""Simulation of document 000, section 5.1: a quasi-concentric theodolite-camera calibrated on 9 control points.

All geometry is in the document's frames (world W: Y up, X and Z horizontal; see
:mod:`theograph.documents.doc000.baseline`).  The 9 control points form a 3 x 3 ("tian", 田) grid on the plane
X_W = ``distance_m`` in front of the camera; each point is imaged once per placement, with the turntable
readings (A, E) computed from the model so that the point lands exactly at ``principal_point + offset``.
The document does not say where in the frame it imaged its points; the default (centre plus four diagonal
offsets of 384 px) is this module's choice.  Noise levels are standard deviations per coordinate / per
reading (the document's "RMS" noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from theograph.documents.doc000.baseline import (
    Doc000Observations,
    Doc000Params,
    pointing_for_pixel_doc000,
    project_doc000,
)
from theograph.errors import InputError
from theograph.units import m_from_mm, rad_from_arcsec, rad_from_deg

DEFAULT_PLACEMENTS_PX = ((0.0, 0.0), (-384.0, -384.0), (384.0, 384.0), (-192.0, 192.0), (192.0, -192.0))


@dataclass
class QuasiConcentricScenarioSettings:
    """Section 5.1 set-up (defaults are the document's values; units in the names).

    distance_m: X_W of the control-point plane; width_m (along Z_W), height_m (along Y_W) of the 3 x 3 grid,
    centred at (distance_m, grid_centre_y_m, grid_centre_z_m); image_size_px (width, height);
    f_px; principal_point_px; k (radial coefficient of eq 24; the document's simulation has none);
    o_c_m true optical centre in W; angles_deg (alpha, beta, gamma, rho); placements_px (P, 2) offsets from
    the principal point at which every control point is imaged; noise: image_noise_px, object_noise_mm
    (on the given control points), centre_noise_mm (on the given rough O_C), encoder_noise_arcsec (on the
    given A and E), focal_init_sigma_px (on the initial focal length)."""

    distance_m: float = 100.0
    width_m: float = 60.0
    height_m: float = 60.0
    grid_centre_y_m: float = 0.0
    grid_centre_z_m: float = 0.0
    image_size_px: tuple[int, int] = (1024, 1024)
    f_px: float = 20000.0
    principal_point_px: tuple[float, float] = (512.0, 512.0)
    k: float = 0.0
    o_c_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angles_deg: tuple[float, float, float, float] = (3.0, 3.0, 3.0, 3.0)
    placements_px: tuple = DEFAULT_PLACEMENTS_PX
    image_noise_px: float = 0.3
    object_noise_mm: float = 0.0
    centre_noise_mm: float = 0.0
    encoder_noise_arcsec: float = 0.0
    focal_init_sigma_px: float = 0.0


@dataclass
class QuasiConcentricScenario:
    """A simulated calibration data set.

    truth: Doc000Params; principal_point (2,) [px]; image_size_px (width, height);
    points_w_true / points_w_given (M, 3) control points in W [m] (given = true + object noise);
    point_index (N,) control point of each image; enc_true / enc_given (N, 2) readings (A, E) [rad];
    uv_true (N, 2) exact image points [px]; uv_obs (N, 2) with image noise; o_c_given (3,) rough optical centre
    [m]; f_init [px] initial focal length; settings; seed (None if a Generator was passed)."""

    truth: Doc000Params
    principal_point: np.ndarray
    image_size_px: tuple[int, int]
    points_w_true: np.ndarray
    points_w_given: np.ndarray
    point_index: np.ndarray
    enc_true: np.ndarray
    enc_given: np.ndarray
    uv_true: np.ndarray
    uv_obs: np.ndarray
    o_c_given: np.ndarray
    f_init: float
    settings: QuasiConcentricScenarioSettings = field(repr=False)
    seed: int | None = None

    def observations(self) -> Doc000Observations:
        """The algorithm's inputs: given control points, noisy image points and noisy readings."""
        return Doc000Observations(self.points_w_given[self.point_index], self.uv_obs, self.enc_given[:, 0],
                                  self.enc_given[:, 1], self.principal_point)

    def exact_observations(self) -> Doc000Observations:
        """Noise-free inputs (true points, exact image points, exact readings)."""
        return Doc000Observations(self.points_w_true[self.point_index], self.uv_true, self.enc_true[:, 0],
                                  self.enc_true[:, 1], self.principal_point)


def tian_grid_points(distance_m: float, width_m: float, height_m: float, centre_y_m: float = 0.0,
                     centre_z_m: float = 0.0) -> np.ndarray:
    """The 9 nodes of a 3 x 3 grid on the plane X_W = distance_m: (9, 3) [m], row-major in (Y, Z)."""
    ys = centre_y_m + height_m * np.array([0.5, 0.0, -0.5])
    zs = centre_z_m + width_m * np.array([-0.5, 0.0, 0.5])
    yy, zz = np.meshgrid(ys, zs, indexing="ij")
    return np.stack([np.full(9, float(distance_m)), yy.ravel(), zz.ravel()], axis=1)


def make_quasi_concentric_scenario(settings: QuasiConcentricScenarioSettings | None = None,
                                   rng: np.random.Generator | int | None = None) -> QuasiConcentricScenario:
    """Build a section-5.1 scenario; ``rng`` is a numpy Generator or a seed (None: fresh entropy)."""
    s = settings or QuasiConcentricScenarioSettings()
    seed = rng if isinstance(rng, (int, np.integer)) else None
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    placements = np.asarray(s.placements_px, dtype=float).reshape(-1, 2)
    if placements.shape[0] < 1:
        raise InputError(f"placements_px must hold at least one (du, dv) offset, got {s.placements_px!r}")
    for name in ("image_noise_px", "object_noise_mm", "centre_noise_mm", "encoder_noise_arcsec",
                 "focal_init_sigma_px"):
        if getattr(s, name) < 0:
            raise InputError(f"{name} must be >= 0, got {getattr(s, name)}")

    angles = rad_from_deg(np.asarray(s.angles_deg, dtype=float))
    truth = Doc000Params(float(s.f_px), float(s.k), *map(float, angles), np.asarray(s.o_c_m, float))
    pp = np.asarray(s.principal_point_px, dtype=float)
    pts = tian_grid_points(s.distance_m, s.width_m, s.height_m, s.grid_centre_y_m, s.grid_centre_z_m)

    n_pl = placements.shape[0]
    point_index = np.repeat(np.arange(pts.shape[0]), n_pl)
    targets = pp + np.tile(placements, (pts.shape[0], 1))
    w, h = s.image_size_px
    if np.any(targets < 0.0) or np.any(targets[:, 0] >= w) or np.any(targets[:, 1] >= h):
        raise InputError(f"placements {placements.tolist()} put image points outside the {w} x {h} frame")
    enc_az, enc_el = pointing_for_pixel_doc000(truth, pts[point_index], targets, pp)
    enc_true = np.stack([enc_az, enc_el], axis=1)
    uv_true = project_doc000(truth, pts[point_index], enc_az, enc_el, pp)

    n = uv_true.shape[0]
    uv_obs = uv_true + s.image_noise_px * gen.standard_normal((n, 2))
    points_given = pts + m_from_mm(s.object_noise_mm) * gen.standard_normal(pts.shape)
    enc_given = enc_true + rad_from_arcsec(s.encoder_noise_arcsec) * gen.standard_normal((n, 2))
    o_c_given = truth.o_c + m_from_mm(s.centre_noise_mm) * gen.standard_normal(3)
    f_init = float(s.f_px + s.focal_init_sigma_px * gen.standard_normal())
    return QuasiConcentricScenario(truth, pp, (int(w), int(h)), pts, points_given, point_index, enc_true,
                                   enc_given, uv_true, uv_obs, o_c_given, f_init, s,
                                   int(seed) if seed is not None else None)
