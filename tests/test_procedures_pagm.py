"""Document 001's PAGM end to end: a turntable moved through its driver (simulated FLIR PTU or an in-memory
pointer), a simulated collimator camera rendering the star from the device's true pose, the star measured
with theograph.targets, and run_pagm through TurntableBench -- compared with PAGM on the pure bench."""

import math

import numpy as np
import pytest
from scipy import stats

from theograph.documents.doc001.baseline import PagmSettings, run_pagm
from theograph.documents.doc001.procedure import TurntableBench, TurntableBenchSettings
from theograph.documents.doc001.scenario import BenchNoise, CollimatorCameraTruth, SimulatedCollimatorBench
from theograph.errors import InputError, InstrumentError
from theograph.instruments import FlirPtu
from theograph.instruments.simulated import SimulatedFlirPtu
from theograph.model import camera_parameters, station_parameters
from theograph.simulate.camera_images import DevicePose, IdealPointer, SensorModel, SimulatedCamera, Star
from theograph.units import rad_from_arcsec, rad_from_deg

W, H, PITCH, F = 1600, 24, 10e-6, 0.05
X0_PX, Y0_PX = 10.0, -2.0          # principal point from the CCD centre [px]
X0, Y0 = X0_PX * PITCH, Y0_PX * PITCH
ANGLES = np.linspace(-rad_from_deg(8.0), rad_from_deg(8.0), 11)
SIGMA_ALPHA = float(rad_from_arcsec(1.0))
STEP = float(rad_from_arcsec(0.1))
ZERO_EXPOSURES = 2
ZERO_READINGS = 4


def _camera(seed, pose, size=(W, H), offset_px=(X0_PX, Y0_PX)):
    cam = camera_parameters({"focal_px": F / PITCH, "cx_px": (size[0] - 1) / 2 + offset_px[0],
                             "cy_px": (size[1] - 1) / 2 + offset_px[1]})
    return SimulatedCamera(station_parameters(), cam, [Star("star", (0.0, 1.0, 0.0), 1.0, 1000.0)],
                           SensorModel(size[0], size[1], background=100.0, read_noise_dn=20.0), pose, seed=seed)


def _bench(pointer, seed, **kw):
    cam = _camera(seed, DevicePose(pointer))
    return TurntableBench(pointer, cam, TurntableBenchSettings(
        pixel_pitch_m=PITCH, sensor_size_px=(W, H), focal_guess_m=0.048, zero_exposures=ZERO_EXPOSURES,
        zero_readings=ZERO_READINGS, **kw))


def _settings(sigma_x_m):
    return PagmSettings(angles_rad=ANGLES, sigma_x_m=sigma_x_m, sigma_alpha_rad=SIGMA_ALPHA, fixed_groups=3)


SIGMA_X_M = 0.0175 * PITCH   # the spot fit's reported sigma at this SNR (checked in the tests)


def _driver_trial(seed):
    ptr = IdealPointer(resolution_rad=STEP, reading_sigma_rad=SIGMA_ALPHA, seed=seed)
    bench = _bench(ptr, seed + 1000)
    res = run_pagm(bench, _settings(SIGMA_X_M))
    return res, bench


def _pure_errors(n, seed):
    """PAGM on the pure bench (document 001's simulation) with the same noise: image noise SIGMA_X_M,
    turntable SIGMA_ALPHA, and the closed loop's zero-setting error: the star measured ZERO_EXPOSURES times
    and the zero read ZERO_READINGS times (a common angle offset of a group is a zero offset of f times it)."""
    truth = CollimatorCameraTruth(F, X0, Y0, pixel_pitch_m=PITCH)
    sigma_zero = math.sqrt(SIGMA_X_M**2 / ZERO_EXPOSURES + (F * SIGMA_ALPHA) ** 2 / ZERO_READINGS)
    noise = BenchNoise(SIGMA_X_M, SIGMA_ALPHA, sigma_zero)
    seeds = np.random.default_rng(seed).integers(0, 2**31, n)
    out = []
    for s in seeds:
        r = run_pagm(SimulatedCollimatorBench(truth, noise, seed=int(s)).axis("x"), _settings(SIGMA_X_M))
        out.append((r.x0_m - X0, r.f_m - F))
    return np.array(out)


def test_driver_bench_measures_what_the_pure_bench_models():
    """One run: sign found by the probe, zeros where asked, star measurements with the spot's sigma, and
    the CollimatorBench data obey the document's model x = x0 + f tan(alpha - d_alpha) up to the noise."""
    res, bench = _driver_trial(1)
    assert bench.sign == -1   # a pan to the right moves the star left (-u)
    assert len(res.groups) == 3
    sig = np.array([r.sigma_px[0] for r in bench.records if r.phase == "sample"])
    assert np.allclose(np.median(sig) * PITCH, SIGMA_X_M, rtol=0.15)
    for z in bench.zero_log:
        assert abs(z.measured_m - z.target_m) < 4 * SIGMA_X_M / math.sqrt(ZERO_EXPOSURES)
        assert z.iterations < 10   # converged before the iteration limit
    # every group's (alpha, x_rel) pairs against the rigorous model with the true x0, f (relative to M_t)
    for g in res.groups:
        x0_rel = X0 - g.zero_position_m
        model = x0_rel + F * np.tan(g.alpha_rad - np.arctan(x0_rel / F))
        resid = g.x_rel_m - model
        # image noise plus the reading noise seen through f sec^2, plus the zero residual (common offset)
        scale = np.sqrt(SIGMA_X_M**2 + (F / np.cos(g.alpha_rad) ** 2 * SIGMA_ALPHA) ** 2)
        assert np.sqrt(np.mean(((resid - resid.mean()) / scale) ** 2)) < 1.8
        assert abs(resid.mean()) < 4 * SIGMA_X_M
    assert abs(res.x0_m - X0) < 4 * res.u_x0_m + 1e-7 and abs(res.f_m - F) < 4 * res.u_f_m + 1e-7


def test_pagm_through_the_ptu_driver_equals_the_in_memory_pointer():
    """The same procedure through FlirPtu over the simulated unit's pty gives the same result as through
    an in-memory pointer of the same step size and the same camera noise: the driver chain adds nothing."""
    res_ptu = None
    with SimulatedFlirPtu(pan_resolution_arcsec=0.1, tilt_resolution_arcsec=0.1, pan_limits=(-400000, 400000),
                          tilt_limits=(-400000, 400000), rate_steps_s=1e12, seed=5) as sim:
        pose = DevicePose(sim)
        ptu = FlirPtu(sim.url, timeout_s=0.3, position_tolerance_steps=0, clock=pose.clock)
        try:
            cam = _camera(77, pose)
            bench = TurntableBench(ptu, cam, TurntableBenchSettings(
                pixel_pitch_m=PITCH, sensor_size_px=(W, H), focal_guess_m=0.048, zero_exposures=ZERO_EXPOSURES))
            res_ptu = run_pagm(bench, _settings(SIGMA_X_M))
            n_ptu = len(bench.records)
        finally:
            ptu.close()
    ptr = IdealPointer(resolution_rad=STEP)
    bench2 = TurntableBench(ptr, _camera(77, DevicePose(ptr)), TurntableBenchSettings(
        pixel_pitch_m=PITCH, sensor_size_px=(W, H), focal_guess_m=0.048, zero_exposures=ZERO_EXPOSURES))
    res_mem = run_pagm(bench2, _settings(SIGMA_X_M))
    assert n_ptu == len(bench2.records)
    for g1, g2 in zip(res_ptu.groups, res_mem.groups):
        assert np.allclose(g1.alpha_rad, g2.alpha_rad, atol=1e-12)
        assert np.allclose(g1.x_rel_m, g2.x_rel_m, atol=1e-12)
    assert res_ptu.x0_m == pytest.approx(res_mem.x0_m, abs=1e-10)
    assert res_ptu.f_m == pytest.approx(res_mem.f_m, abs=1e-10)
    # with exact readings the turntable noise is only the step: PAGM lands near the truth
    assert abs(res_ptu.x0_m - X0) < 5 * res_ptu.u_x0_m and abs(res_ptu.f_m - F) < 5 * res_ptu.u_f_m


def test_driver_pagm_agrees_statistically_with_the_pure_bench():
    """A few driver-path runs are drawn from the pure bench's distribution of (X0, F) errors: the sum of
    their squared errors in units of the pure bench's Monte-Carlo scatter is chi-square (2 n dof)."""
    pure = _pure_errors(300, 3)
    mu, sd = pure.mean(axis=0), pure.std(axis=0, ddof=1)
    n = 5
    errs = []
    for s in range(n):
        res, _ = _driver_trial(100 + s)
        errs.append((res.x0_m - X0, res.f_m - F))
    z = (np.array(errs) - mu) / sd
    chi2 = float(np.sum(z**2))
    assert chi2 < stats.chi2.ppf(0.999, 2 * n), (z, sd)
    # the pure bench's own errors are centred on the truth (PAGM's truncation bias is far below the noise)
    assert np.all(np.abs(mu) < 4 * sd / math.sqrt(len(pure)))


@pytest.mark.slow
def test_driver_pagm_scatter_matches_the_pure_bench_monte_carlo():
    """40 driver-path runs against 400 pure-bench runs: equal means and scatters (F-test bounds)."""
    pure = _pure_errors(400, 4)
    drv = []
    for s in range(40):
        res, _ = _driver_trial(500 + s)
        drv.append((res.x0_m - X0, res.f_m - F))
    drv = np.array(drv)
    ratio = drv.std(axis=0, ddof=1) / pure.std(axis=0, ddof=1)
    lo, hi = math.sqrt(stats.f.ppf(0.001, 39, 399)), math.sqrt(stats.f.ppf(0.999, 39, 399))
    assert np.all((ratio > lo) & (ratio < hi)), ratio
    se = np.sqrt(drv.var(axis=0, ddof=1) / 40 + pure.var(axis=0, ddof=1) / 400)
    assert np.all(np.abs(drv.mean(axis=0) - pure.mean(axis=0)) < 3.5 * se)


def test_y_axis_is_scanned_by_the_elevation_axis():
    """axis='y': the tilt axis scans image v; the probe finds +1 (tilting up moves the star down, +v)."""
    ptr = IdealPointer(resolution_rad=STEP, seed=2)
    size = (24, 1600)   # a tall, narrow strip: the star moves along v
    cam = _camera(9, DevicePose(ptr), size=size, offset_px=(0.0, -4.0))
    bench = TurntableBench(ptr, cam, TurntableBenchSettings(
        pixel_pitch_m=PITCH, sensor_size_px=size, focal_guess_m=0.05, axis="y", zero_exposures=2))
    res = run_pagm(bench, _settings(SIGMA_X_M))
    assert bench.sign == 1
    assert abs(res.x0_m - (-4.0 * PITCH)) < 4 * res.u_x0_m + 1e-7
    assert abs(res.f_m - F) < 4 * res.u_f_m + 1e-7


def test_probe_reports_a_turntable_that_does_not_move_the_star():
    class Stuck(IdealPointer):
        def point_to(self, a_rad, e_rad, *, wait=True):
            pass

    ptr = Stuck()
    bench = _bench(ptr, 1)
    with pytest.raises(InstrumentError, match="probe move"):
        bench.set_zero_to_image_position(0.0)
    with pytest.raises(InputError, match="set_zero"):
        _bench(IdealPointer(), 1).move_to(0.1)
    with pytest.raises(InputError, match="axis"):
        TurntableBenchSettings(pixel_pitch_m=PITCH, sensor_size_px=(W, H), focal_guess_m=0.05, axis="z")

