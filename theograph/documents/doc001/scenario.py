"""Simulated collimator + two-axis precision turntable + camera (document 001), and the Table 1 experiments.

Physics (rigorous, no linearisation).  The collimator sends a star along +z of the laboratory frame.  The
camera (OpenCV frame: x right, y down, z forward) sits on a two-axis turntable with encoder angles
(a, b): ``R_cam_lab = rot_y(a) @ rot_x(-b)``, so at encoder (0, 0) the star lies on the optical axis and
images on the principal point.  The star direction in the camera is ``d = R_cam_lab @ [0, 0, 1]`` and

    x_u = x0 + f d_x / d_z = x0 + f tan(a),      y_u = y0 + f d_y / d_z = y0 + f tan(b) / cos(a),

then radial distortion about the principal point, ``(x, y) = p0 + (x_u - p0)(1 + k1 r^2 + k2 r^4)``.  Image
coordinates are metres in the CCD frame (origin at the CCD geometric centre); pixels only at the edge
(:meth:`SimulatedCollimatorBench.measure_star_px`).  Scanning ``a`` images the star exactly on
``x = x0 + f tan(a)``; scanning ``b`` with ``a`` at 0 on ``y = y0 + f tan(b)``.

Noise: image centroid noise ``sigma_x_m`` per coordinate and measurement; turntable angle error
``sigma_alpha_rad`` (the table stands at reading + N(0, sigma_alpha)); optional zero-setting error
``sigma_zero_m`` (the star lands at target + N(0, sigma_zero) when the zero is set).

The experiments :func:`reproduce_table1` and :func:`monte_carlo_pagm` run the document's PAGM
(:mod:`theograph.documents.doc001.baseline`) on this bench; see docs/method-001.md for what they show.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from theograph.documents.doc001.baseline import (
    PagmResult,
    PagmSettings,
    pooled_fit,
    run_pagm,
)
from theograph.errors import GeometryError, InputError
from theograph.rotations import rot_x, rot_y
from theograph.units import from_internal, rad_from_arcsec, rad_from_deg

__all__ = [
    "CollimatorCameraTruth", "BenchNoise", "SimulatedCollimatorBench", "BenchAxis", "CollimatorScenario",
    "table1_scenario", "realistic_scenario", "DOCUMENT_TABLE1", "Table1Row", "Table1Reproduction",
    "reproduce_table1", "format_table1", "PagmMonteCarlo", "monte_carlo_pagm",
]

_E_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CollimatorCameraTruth:
    """True interior orientation.  principal_distance_m: f (m); x0_m, y0_m: principal point in the CCD frame
    (m, from the CCD geometric centre); k1_per_m2, k2_per_m4: radial distortion about the principal point;
    pixel_pitch_m: (m/px); sensor_size_px: (width, height) or None for an unbounded sensor."""

    principal_distance_m: float
    x0_m: float = 0.0
    y0_m: float = 0.0
    k1_per_m2: float = 0.0
    k2_per_m4: float = 0.0
    pixel_pitch_m: float = 10e-6
    sensor_size_px: tuple[int, int] | None = None


@dataclass(frozen=True)
class BenchNoise:
    """sigma_x_m: centroid noise per image coordinate (m); sigma_alpha_rad: turntable angle error (rad);
    sigma_zero_m: error of 'put the star at image position x' when setting a zero (m, image plane)."""

    sigma_x_m: float = 0.0
    sigma_alpha_rad: float = 0.0
    sigma_zero_m: float = 0.0


class SimulatedCollimatorBench:
    """Collimator + two-axis turntable + camera.  Axis 0 ('x') is encoder a, axis 1 ('y') is encoder b.

    State: true encoder angles and the true encoder position of each axis's zero.  :meth:`axis` returns a
    one-axis view that implements :class:`theograph.documents.doc001.baseline.CollimatorBench`.
    """

    def __init__(self, truth: CollimatorCameraTruth, noise: BenchNoise = BenchNoise(), *, seed=None):
        if not truth.principal_distance_m > 0:
            raise InputError(f"principal_distance_m must be > 0; got {truth.principal_distance_m!r}")
        for name in ("sigma_x_m", "sigma_alpha_rad", "sigma_zero_m"):
            if not getattr(noise, name) >= 0:
                raise InputError(f"{name} must be >= 0; got {getattr(noise, name)!r}")
        self.truth = truth
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.encoder_rad = np.zeros(2)
        self.zero_rad = np.zeros(2)

    # -- noiseless physics ------------------------------------------------------------------------------
    def image_xy(self, a_rad: float, b_rad: float) -> np.ndarray:
        """Noise-free star image (2,) in the CCD frame (m) at true encoder angles (a, b) (rad)."""
        tr = self.truth
        d = rot_y(a_rad) @ rot_x(-b_rad) @ _E_Z
        if d[2] <= 1e-9:
            raise GeometryError(f"the star is not in front of the camera at encoder angles "
                                f"({a_rad!r}, {b_rad!r}) rad")
        p0 = np.array([tr.x0_m, tr.y0_m])
        du = tr.principal_distance_m * d[:2] / d[2]
        r2 = float(du @ du)
        p = p0 + du * (1.0 + tr.k1_per_m2 * r2 + tr.k2_per_m4 * r2 * r2)
        if tr.sensor_size_px is not None:
            half = 0.5 * np.asarray(tr.sensor_size_px, float) * tr.pixel_pitch_m
            if np.any(np.abs(p) > half):
                raise GeometryError(f"the star image {p!r} m falls off the sensor (half size {half!r} m)")
        return p

    # -- device behaviour -------------------------------------------------------------------------------
    def set_zero(self, axis: int, image_position_m: float) -> None:
        """Park the other axis at its zero, turn ``axis`` until the (noise-free) star image coordinate is
        image_position_m + N(0, sigma_zero_m) and take that encoder position as the axis's zero."""
        other = 1 - axis
        self.encoder_rad[other] = self.zero_rad[other]
        target = float(image_position_m) + self.noise.sigma_zero_m * self.rng.standard_normal()
        tr = self.truth
        offset = tr.x0_m if axis == 0 else tr.y0_m
        angle = float(np.arctan((target - offset) / tr.principal_distance_m))

        def coord(ang):
            e = self.encoder_rad.copy()
            e[axis] = ang
            return self.image_xy(e[0], e[1])[axis]

        h = 1e-7
        for _ in range(50):
            err = coord(angle) - target
            if abs(err) < 1e-13:
                break
            slope = (coord(angle + h) - coord(angle - h)) / (2 * h)
            angle -= err / slope
        else:
            raise GeometryError(f"could not place the star at image position {target!r} m on axis {axis}")
        self.zero_rad[axis] = angle
        self.encoder_rad[axis] = angle

    def move(self, axis: int, alpha_rad: float) -> float:
        """Move ``axis`` to alpha_rad from its zero; the table actually stands at the reading plus
        N(0, sigma_alpha).  Returns the reading (rad)."""
        err = self.noise.sigma_alpha_rad * self.rng.standard_normal()
        self.encoder_rad[axis] = self.zero_rad[axis] + float(alpha_rad) + err
        return float(alpha_rad)

    def measure_star_xy(self) -> np.ndarray:
        """Noisy star image (2,) in the CCD frame (m)."""
        p = self.image_xy(self.encoder_rad[0], self.encoder_rad[1])
        return p + self.noise.sigma_x_m * self.rng.standard_normal(2)

    def measure_star_px(self) -> np.ndarray:
        """Noisy star image (2,) in pixels (u right, v down) with the CCD centre at ((w-1)/2, (h-1)/2)."""
        tr = self.truth
        if tr.sensor_size_px is None:
            raise InputError("measure_star_px needs truth.sensor_size_px")
        centre = (np.asarray(tr.sensor_size_px, float) - 1.0) / 2.0
        return centre + self.measure_star_xy() / tr.pixel_pitch_m

    def axis(self, name: str) -> BenchAxis:
        """One-axis view ('x' scans encoder a, 'y' scans encoder b) implementing CollimatorBench."""
        if name not in ("x", "y"):
            raise InputError(f"axis must be 'x' or 'y'; got {name!r}")
        return BenchAxis(self, 0 if name == "x" else 1)


@dataclass
class BenchAxis:
    """One axis of a :class:`SimulatedCollimatorBench`, in the CollimatorBench protocol."""

    bench: SimulatedCollimatorBench
    index: int

    def set_zero_to_image_position(self, x_m: float) -> None:
        self.bench.set_zero(self.index, x_m)

    def move_to(self, alpha_rad: float) -> float:
        return self.bench.move(self.index, alpha_rad)

    def measure_star(self) -> float:
        return float(self.bench.measure_star_xy()[self.index])


# ----------------------------------------------------------------------------------------------------------
# Scenarios
# ----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class CollimatorScenario:
    """A bench configuration plus the PAGM sampling plan (equal angle steps over +-half_field_rad)."""

    name: str
    principal_distance_m: float
    x0_m: float
    y0_m: float
    half_field_rad: float
    n_points: int
    sigma_x_m: float
    sigma_alpha_rad: float
    xi_m: float = 0.5e-6
    pixel_pitch_m: float = 10e-6
    k1_per_m2: float = 0.0
    k2_per_m4: float = 0.0
    sigma_zero_m: float = 0.0
    note: str = ""

    def angles_rad(self) -> np.ndarray:
        """(n_points,) sampling plan from each group's zero (rad)."""
        return np.linspace(-self.half_field_rad, self.half_field_rad, self.n_points)

    def truth(self) -> CollimatorCameraTruth:
        return CollimatorCameraTruth(self.principal_distance_m, self.x0_m, self.y0_m, self.k1_per_m2,
                                     self.k2_per_m4, self.pixel_pitch_m)

    def noise(self) -> BenchNoise:
        return BenchNoise(self.sigma_x_m, self.sigma_alpha_rad, self.sigma_zero_m)

    def make_bench(self, seed=None) -> SimulatedCollimatorBench:
        return SimulatedCollimatorBench(self.truth(), self.noise(), seed=seed)

    def pagm_settings(self, **overrides) -> PagmSettings:
        """PAGM settings with the scenario's plan, xi and a-priori sigmas (overrides: PagmSettings fields)."""
        s = PagmSettings(angles_rad=self.angles_rad(), sigma_x_m=self.sigma_x_m,
                         sigma_alpha_rad=self.sigma_alpha_rad, xi_m=self.xi_m)
        return replace(s, **overrides)


def table1_scenario() -> CollimatorScenario:
    """Noise and field chosen so the per-group sigmas of eqs (7)-(8) match Table 1's magnitudes.

    sigma_f / sigma_x0 = 12.075 / 7.275 = 1.66 forces a very wide field: for equal image noise
    sigma_f / sigma_x0 = sqrt(sum t^4 / sum t^2) <= max |tan alpha|, i.e. max |alpha| >= 59 deg.  With 30
    points over +-65 deg, f = 50 mm, sigma_alpha = 2": sigma_x = 66 um gives sigma_x0 = 7.28 um and
    sigma_f = 11.90 um.  The principal point is 0.1 mm from the CCD centre (Table 1's first 'xi' is 0.1037 mm).
    """
    return CollimatorScenario(
        name="table1", principal_distance_m=0.050, x0_m=0.100e-3, y0_m=-0.050e-3,
        half_field_rad=float(rad_from_deg(65.0)), n_points=30, sigma_x_m=66e-6,
        sigma_alpha_rad=float(rad_from_arcsec(2.0)), xi_m=0.5e-6, pixel_pitch_m=10e-6,
        note="reproduces Table 1's sigma magnitudes; the +-65 deg field and 66 um centroid noise are not physical")


def realistic_scenario() -> CollimatorScenario:
    """A plausible lab set-up for contrast: f = 50 mm, +-20 deg, 0.5 um centroid noise, 1" turntable."""
    return CollimatorScenario(
        name="realistic", principal_distance_m=0.050, x0_m=0.100e-3, y0_m=-0.050e-3,
        half_field_rad=float(rad_from_deg(20.0)), n_points=30, sigma_x_m=0.5e-6,
        sigma_alpha_rad=float(rad_from_arcsec(1.0)), xi_m=0.5e-6, pixel_pitch_m=10e-6,
        note="plausible noise levels; not the document's")


# ----------------------------------------------------------------------------------------------------------
# Table 1
# ----------------------------------------------------------------------------------------------------------

DOCUMENT_TABLE1 = {
    "xi_um": (103.7, 42.68, 8.4, 0.3),
    "sigma_x0_um": (7.2, 8.7, 6.8, 6.4),
    "sigma_f_um": (12.2, 13.4, 11.8, 10.9),
    "prs": (4.5, 5.5, 4.2, 4.7),            # column headed "sum Delta^2, um"; the unit must be um^2
    "sigma_x0_mean_um": 7.275, "sigma_f_mean_um": 12.075,
    "u_x0_um": 2.12, "u_f_um": 4.02,
    "v_percent": 243.2, "lambda_percent": 200.3,
}


@dataclass(frozen=True)
class Table1Row:
    """Per-group row: t, x0 change xi (um), sigma_x0_t (um), sigma_f_t (um), PRS_t (um^2)."""

    t: int
    xi_um: float
    sigma_x0_um: float
    sigma_f_um: float
    prs_um2: float


@dataclass(frozen=True)
class Table1Reproduction:
    """Table 1 in structure, from one simulated PAGM run.

    rows; sigma_x0_mean_um, sigma_f_mean_um ([0146]); u_x0_um, u_f_um (formal, sqrt diag (A^T P A)^-1);
    u_x0_apost_um, u_f_apost_um (times s0); v_percent, lambda_percent ([0147], formal u);
    x0_error_um, f_error_um: X0 - true x0, F - true f; result: the full PagmResult.
    """

    rows: list[Table1Row]
    sigma_x0_mean_um: float
    sigma_f_mean_um: float
    u_x0_um: float
    u_f_um: float
    u_x0_apost_um: float
    u_f_apost_um: float
    v_percent: float
    lambda_percent: float
    x0_error_um: float
    f_error_um: float
    result: PagmResult


def _um(v):
    return float(from_internal(v, "um"))


def reproduce_table1(scenario: CollimatorScenario | None = None, *, seed=1, n_groups: int | None = 4,
                     max_groups: int = 200, **settings_overrides) -> Table1Reproduction:
    """Run PAGM on the simulated bench and tabulate like Table 1.

    n_groups=4 runs exactly 4 groups, as in the document; n_groups=None applies the xi stopping rule
    (up to max_groups, returning what was measured if xi is never met).
    """
    sc = scenario or table1_scenario()
    settings = sc.pagm_settings(fixed_groups=n_groups, max_groups=max_groups, require_termination=False,
                                **settings_overrides)
    res = run_pagm(sc.make_bench(seed).axis("x"), settings)
    rows = [Table1Row(g.index, _um(g.change_m), _um(g.sigmas.sigma_x0_m), _um(g.sigmas.sigma_f_m),
                      float(from_internal(from_internal(g.prs_m2, "um"), "um"))) for g in res.groups]
    adj = res.adjustment
    return Table1Reproduction(
        rows, _um(res.sigma_x0_mean_m), _um(res.sigma_f_mean_m), _um(adj.u_x0_m), _um(adj.u_f_m),
        _um(adj.u_x0_apost_m), _um(adj.u_f_apost_m), 100.0 * res.v, 100.0 * res.lam,
        _um(adj.x0_m - sc.x0_m), _um(adj.f_m - sc.principal_distance_m), res)


def format_table1(rep: Table1Reproduction) -> str:
    """Plain-text table of a reproduction next to the document's numbers."""
    doc = DOCUMENT_TABLE1
    lines = ["  t |   xi um (doc) | sigma_x0 um (doc) | sigma_f um (doc) |   PRS um^2 (doc)"]
    for i, r in enumerate(rep.rows):
        d = [doc[k][i] if i < 4 else float("nan") for k in ("xi_um", "sigma_x0_um", "sigma_f_um", "prs")]
        lines.append(f"{r.t:3d} | {r.xi_um:7.2f} ({d[0]:6.2f}) | {r.sigma_x0_um:8.2f} ({d[1]:5.1f}) | "
                     f"{r.sigma_f_um:8.2f} ({d[2]:5.1f}) | {r.prs_um2:9.1f} ({d[3]:4.1f})")
    lines += [
        f"mean sigma_x0 = {rep.sigma_x0_mean_um:.3f} um (doc {doc['sigma_x0_mean_um']}), "
        f"mean sigma_f = {rep.sigma_f_mean_um:.3f} um (doc {doc['sigma_f_mean_um']})",
        f"u_X0 = {rep.u_x0_um:.3f} um formal, {rep.u_x0_apost_um:.3f} um a-posteriori (doc {doc['u_x0_um']}); "
        f"u_Fx = {rep.u_f_um:.3f} um formal, {rep.u_f_apost_um:.3f} um a-posteriori (doc {doc['u_f_um']})",
        f"v = {rep.v_percent:.1f} % (doc {doc['v_percent']}), lambda = {rep.lambda_percent:.1f} % "
        f"(doc {doc['lambda_percent']})",
        f"actual errors: X0 - x0 = {rep.x0_error_um:+.3f} um, F - f = {rep.f_error_um:+.3f} um",
    ]
    return "\n".join(lines)


@dataclass(frozen=True)
class PagmMonteCarlo:
    """Repeated PAGM runs on independent benches.  All *_um arrays are (n_trials,) errors against truth.

    x0_err_um, f_err_um: PAGM X0, F; x0_bar_err_um, f_bar_err_um: weighted means eq (12); x0_pooled_err_um,
    f_pooled_err_um: one least-squares fit to all groups (reference); u_x0_um, u_f_um: formal PAGM
    precisions; u_x0_apost_um, u_f_apost_um: a-posteriori; group_x0_err_um, group_f_err_um: per-group
    estimates of every trial (flattened); group_sigma_x0_um, group_sigma_f_um: their eq (7)-(8) sigmas;
    n_groups: (n_trials,) groups used; terminated: (n_trials,) xi criterion met; converged: adjustment.
    """

    x0_err_um: np.ndarray
    f_err_um: np.ndarray
    x0_bar_err_um: np.ndarray
    f_bar_err_um: np.ndarray
    x0_pooled_err_um: np.ndarray
    f_pooled_err_um: np.ndarray
    u_x0_um: np.ndarray
    u_f_um: np.ndarray
    u_x0_apost_um: np.ndarray
    u_f_apost_um: np.ndarray
    group_x0_err_um: np.ndarray
    group_f_err_um: np.ndarray
    group_sigma_x0_um: np.ndarray
    group_sigma_f_um: np.ndarray
    n_groups: np.ndarray
    terminated: np.ndarray
    converged: np.ndarray

    def summary(self) -> dict:
        """Scatter (std) of each estimator next to the median reported precisions (um; nan-aware, the
        formal u is nan when A^T P A is singular)."""
        return {
            "std_X0_pagm_um": float(np.std(self.x0_err_um)), "std_F_pagm_um": float(np.std(self.f_err_um)),
            "std_x0_bar_um": float(np.std(self.x0_bar_err_um)), "std_f_bar_um": float(np.std(self.f_bar_err_um)),
            "std_X0_pooled_um": float(np.std(self.x0_pooled_err_um)),
            "std_F_pooled_um": float(np.std(self.f_pooled_err_um)),
            "median_u_X0_formal_um": float(np.nanmedian(self.u_x0_um)),
            "median_u_F_formal_um": float(np.nanmedian(self.u_f_um)),
            "median_u_X0_apost_um": float(np.nanmedian(self.u_x0_apost_um)),
            "median_u_F_apost_um": float(np.nanmedian(self.u_f_apost_um)),
            "std_group_x0_um": float(np.std(self.group_x0_err_um)),
            "std_group_f_um": float(np.std(self.group_f_err_um)),
            "mean_group_sigma_x0_um": float(np.mean(self.group_sigma_x0_um)),
            "mean_group_sigma_f_um": float(np.mean(self.group_sigma_f_um)),
            "mean_X0_bias_um": float(np.mean(self.x0_err_um)), "mean_F_bias_um": float(np.mean(self.f_err_um)),
            "mean_n_groups": float(np.mean(self.n_groups)), "median_n_groups": float(np.median(self.n_groups)),
            "fraction_terminated": float(np.mean(self.terminated)),
            "fraction_converged": float(np.mean(self.converged)),
            # the document's ratio [0147] with the *actual* scatter in place of u
            "v_actual_percent": 100.0 * float(np.mean(self.group_sigma_x0_um) / np.std(self.x0_err_um) - 1.0),
            "lambda_actual_percent": 100.0 * float(np.mean(self.group_sigma_f_um) / np.std(self.f_err_um) - 1.0),
        }


def monte_carlo_pagm(scenario: CollimatorScenario | None = None, *, n_trials: int = 500, seed=12345,
                     n_groups: int | None = 4, max_groups: int = 200, **settings_overrides) -> PagmMonteCarlo:
    """Run PAGM n_trials times on independent simulated benches (seeds drawn from ``seed``)."""
    sc = scenario or table1_scenario()
    if n_trials < 2:
        raise InputError(f"n_trials must be >= 2; got {n_trials!r}")
    settings = sc.pagm_settings(fixed_groups=n_groups, max_groups=max_groups, require_termination=False,
                                **settings_overrides)
    seeds = np.random.default_rng(seed).integers(0, 2 ** 63 - 1, size=n_trials)
    cols = {k: [] for k in ("x0", "f", "x0b", "fb", "x0p", "fp", "ux", "uf", "uxa", "ufa", "n", "term", "conv")}
    gx, gf, gsx, gsf = [], [], [], []
    for s in seeds:
        res = run_pagm(sc.make_bench(int(s)).axis("x"), settings)
        adj = res.adjustment
        x0p, fp = pooled_fit(res.groups)
        for k, v in (("x0", adj.x0_m - sc.x0_m), ("f", adj.f_m - sc.principal_distance_m),
                     ("x0b", adj.x0_bar_m - sc.x0_m), ("fb", adj.f_bar_m - sc.principal_distance_m),
                     ("x0p", x0p - sc.x0_m), ("fp", fp - sc.principal_distance_m),
                     ("ux", adj.u_x0_m), ("uf", adj.u_f_m), ("uxa", adj.u_x0_apost_m), ("ufa", adj.u_f_apost_m)):
            cols[k].append(_um(v))
        cols["n"].append(len(res.groups))
        cols["term"].append(res.terminated)
        cols["conv"].append(adj.converged)
        for g in res.groups:
            gx.append(_um(g.x0_m - sc.x0_m))
            gf.append(_um(g.f_m - sc.principal_distance_m))
            gsx.append(_um(g.sigmas.sigma_x0_m))
            gsf.append(_um(g.sigmas.sigma_f_m))
    a = {k: np.array(v) for k, v in cols.items()}
    return PagmMonteCarlo(a["x0"], a["f"], a["x0b"], a["fb"], a["x0p"], a["fp"], a["ux"], a["uf"], a["uxa"],
                          a["ufa"], np.array(gx), np.array(gf), np.array(gsx), np.array(gsf), a["n"],
                          a["term"], a["conv"])
