"""Joint calibration of several stations with tie points under each datum option."""

import numpy as np
import pytest
from theograph.factors.geodetic import SlopeDistances
from theograph.factors.projection import ProjectionFactors
from theograph.factors.sighting import SightingFactors

from theograph.errors import ObservabilityError
from theograph.model import camera_parameters, readings_for_pixel, sight
from theograph.model.parameters import THEODOLITE_CAMERA_NAMES, split_theodolite_camera, theodolite_camera_parameters
from theograph.network import Datum, adjust_network, build_network
from theograph.rotations import angles_from_direction

SIG_PX, SIG_ANG, SIG_D = 0.3, 1.5e-5, 1e-3


def scene(seed=0):
    """Three theodolite-cameras and a total station around 20 tie points; 4 points are also surveyed."""
    rng = np.random.default_rng(seed)
    truth_st = {}
    places = {"C1": (-35, -25, 1.6), "C2": (40, -20, 1.5), "C3": (0, 45, 1.7), "TS": (30, 35, 1.55)}
    for name, (x, y, z) in places.items():
        vals = {"x": x, "y": y, "z": z, "orientation": rng.uniform(-3, 3)}
        if name != "TS":
            vals.update({"mount_pitch": rng.normal(0, 0.01), "mount_yaw": rng.normal(0, 0.01),
                         "mount_roll": rng.normal(0, 0.01)})
        truth_st[name] = theodolite_camera_parameters(vals).values  # the station and its camera's mount
    cam = camera_parameters({"focal_px": 2800.0, "cx_px": 640.0, "cy_px": 512.0}).values
    pts = rng.uniform([-12, -12, 0], [12, 12, 8], (20, 3))
    names = [f"P{i}" for i in range(len(pts))]
    fams = []
    for cname in ("C1", "C2", "C3"):
        st = truth_st[cname]
        S, M = np.broadcast_to(st[:15], (len(pts), 15)), np.broadcast_to(st[15:], (len(pts), 6))
        C = np.broadcast_to(cam, (len(pts), 9))
        target = rng.uniform([200, 150], [1080, 870], (len(pts), 2))
        az, el = angles_from_direction(pts - st[:3])
        a_l, e_l = readings_for_pixel(S, M, C, pts, target, a0=az - st[3], e0=el)
        a_r, e_r = readings_for_pixel(S, M, C, pts, target[::-1], a0=az - st[3] + np.pi, e0=np.pi - el)
        a = np.concatenate([a_l, a_r])
        e = np.concatenate([e_l, e_r])
        uv = np.concatenate([target, target[::-1]]) + rng.normal(0, SIG_PX, (2 * len(pts), 2))
        fams.append(ProjectionFactors(cname, f"cam{cname}", names * 2, a, e, uv, SIG_PX, name=f"images {cname}"))
    st = truth_st["TS"][:15]
    S = np.broadcast_to(st, (len(pts), 15))
    az, el = angles_from_direction(pts - st[:3])
    a, e = az - st[3], el
    for _ in range(6):  # readings with the crosshair on the target
        sg = sight(S, a, e, pts)
        step = np.linalg.solve(sg.d_read, sg.offset[..., None])[..., 0]
        a, e = a - step[:, 0], e - step[:, 1]
    fams.append(SightingFactors("TS", names, a + rng.normal(0, SIG_ANG, a.shape), e + rng.normal(0, SIG_ANG, e.shape),
                                SIG_ANG, SIG_ANG, name="sightings TS"))
    fams.append(SlopeDistances("TS", names, np.linalg.norm(pts - st[:3], axis=1) + rng.normal(0, SIG_D, len(pts)),
                                SIG_D, name="distances TS"))
    return truth_st, cam, pts, names, fams


def _problem(seed=0, perturb=True):
    truth_st, cam, pts, names, fams = scene(seed)
    rng = np.random.default_rng(100 + seed)
    stations = {}
    mounts = {}
    for n, v in truth_st.items():
        ps, mt = split_theodolite_camera(theodolite_camera_parameters(dict(zip(THEODOLITE_CAMERA_NAMES, v))))
        if n != "TS":
            mounts[(n, f"cam{n}")] = mt
        if perturb:
            for par in ("x", "y", "z"):
                ps[par] = ps[par] + rng.normal(0, 0.02)
            ps["orientation"] = ps["orientation"] + rng.normal(0, 1e-3)
        stations[n] = ps
    cameras = {f"cam{c}": (camera_parameters({"focal_px": 2790.0, "cx_px": 640.0, "cy_px": 512.0}), "brown")
               for c in ("C1", "C2", "C3")}
    approx = {n: p + (rng.normal(0, 0.02, 3) if perturb else 0) for n, p in zip(names, pts)}
    return build_network(stations, approx, fams, cameras, mounts=mounts), truth_st, pts, names


def test_each_datum_option_and_invariants():
    prob, truth_st, pts, names = _problem()
    control = {n: (pts[i] + np.random.default_rng(5).normal(0, 0.002, 3), 0.002) for i, n in enumerate(names[:4])}
    ctl = adjust_network(prob, Datum("control", control=control))
    assert ctl.datum_kind == "control" and "control points" in ctl.datum_text
    r = ctl.result
    assert r.converged
    for n in ("C1", "C2", "TS"):
        err = r.problem.value(n)[:3] - truth_st[n][:3]
        sig = np.array([r.sigma(f"{n}.{c}") for c in "xyz"])
        assert np.all(np.abs(err) < 5 * sig + 1e-4), (n, err, sig)
    # ~330 w-tests at alpha 0.001: at most a chance flag or two, nothing gross
    assert ctl.global_test.passed and ctl.statistics.flagged("w").size <= 2
    assert np.max(np.abs(ctl.statistics.w)) < 4.5

    prob_s, *_ = _problem()
    fixed = adjust_network(prob_s, Datum("stations", stations=("TS",)))
    assert fixed.datum_kind == "stations" and "TS" in fixed.datum_text
    assert fixed.result.sigma("TS.x") == 0.0

    prob_f, *_ = _problem()
    free = adjust_network(prob_f)
    assert free.datum_kind == "free" and "inner constraints" in free.datum_text
    assert set(free.inner_constraints.defect_names) == {"tx", "ty", "tz", "rz"}  # scale from the EDM
    ic = free.inner_constraints
    assert np.max(np.abs(ic.C.T @ (prob_f.get_estimate() - ic.x0))) < 1e-9
    # datum-invariant: same residuals and s0, same distances between points
    assert np.isclose(free.result.sigma0, fixed.result.sigma0, rtol=1e-7)
    d_free = np.linalg.norm(prob_f.value("P3") - prob_f.value("P11"))
    d_fix = np.linalg.norm(prob_s.value("P3") - prob_s.value("P11"))
    assert abs(d_free - d_fix) < 1e-9
    # the free network's points are the best determined on average (minimum trace)
    tr_free = sum(np.trace(free.result.marginals[n]) for n in names)
    tr_fix = sum(np.trace(fixed.result.marginals[n]) for n in names)
    assert tr_free < tr_fix
    assert "datum:" in free.summary()


def test_insufficient_datum_is_explained():
    prob, *_ = _problem()
    with pytest.raises(ObservabilityError, match="free to move"):
        adjust_network(prob, Datum("stations", stations=("TS",), station_parameters=("z",)))


def test_statistics_recover_each_familys_weights():
    """The statistics need every family's whitening (for camera and sighting families it depends on the
    geometry): it must reproduce the families' own whitened residuals."""
    from theograph.statistics import _whitening

    prob, *_ = _problem()
    for f in prob.families:
        lin = f.evaluate(prob, False)
        M, m = lin.residual.shape
        W = _whitening(f, prob)
        assert np.allclose(np.einsum("mij,mj->mi", W, lin.raw), lin.residual, rtol=1e-10, atol=1e-12), f.name
