"""Rigorous two-pole calibration (theograph/documents/doc002/rigorous.py): exact recovery on noise-free data, the index-error
gauge without sightings, the document's LM in the graph, the Monte-Carlo check of the reported sigmas, and
surveyed coordinates under priors."""

import json

import numpy as np
import pytest
from theograph.factors.priors import PointPriors

from theograph.documents.doc002.baseline import Doc002Params, refine_doc002, two_pole_linear
from theograph.documents.doc002.conversions import doc002_to_parameters
from theograph.documents.doc002.experiment import simulate_sightings
from theograph.documents.doc002.family import Doc002ReprojectionFactors, add_doc002_parameters
from theograph.documents.doc002.rigorous import (
    TwoPoleSettings,
    build_two_pole_problem,
    calibrate_two_pole,
    measurements_from_doc002,
)
from theograph.documents.doc002.scenario import (
    FieldSettings,
    SimulationSettings,
    field_section42,
    simulate_section41,
)
from theograph.errors import InputError
from theograph.graph import Problem
from theograph.model import Prior, readings_for_sighting, sight
from theograph.solver import SolverSettings, solve
from theograph.units import rad_from_arcsec

SIGMA_S = float(rad_from_arcsec(2.0))


def _field(seed, sigma=None, sightings=True, survey=0.0):
    fs = FieldSettings() if sigma is None else FieldSettings(sigma_px=sigma)
    rng = np.random.default_rng(seed)
    sc = field_section42(rng, fs)
    ms = measurements_from_doc002(sc.measurements, sigma_px=fs.sigma_px if sigma is None else max(sigma[0], 0.1))
    kw = {}
    if sightings:
        sg = simulate_sightings(rng, sc.truth, ms, SIGMA_S if sigma is None or sigma[0] > 0 else 1e-12,
                                station_w=fs.station_m)
        kw = dict(sightings=sg, sighting_sigma_rad=SIGMA_S)
    ms = measurements_from_doc002(sc.measurements, sigma_px=fs.sigma_px if sigma is None else max(sigma[0], 0.1),
                                  station_sigma_m=survey, pole_sigma_m=survey, **kw)
    return sc, ms


def test_noise_free_recovers_the_documents_parameters_exactly():
    sc, ms = _field(0, sigma=(0.0, 0.0))
    res = calibrate_two_pole(ms)
    assert res.converged and res.held == ()
    np.testing.assert_allclose(res.doc002.as_vector(), sc.truth.as_vector(), atol=1e-9)
    assert all(s == "determined" for s in res.doc002_status.values())
    assert res.image_mean_abs_px[0] < 1e-6


def test_section41_geometry_from_a_zero_start():
    # g, h, c_x, c_y up to 2 deg and t up to 0.5 m: LM from all-zero starting values converges to the truth
    rng = np.random.default_rng(4)
    sc = simulate_section41(rng, SimulationSettings(t_x_m=0.5, roll_deg=0.3))
    ms0 = measurements_from_doc002(sc.measurements, sigma_px=1.0)
    sg = simulate_sightings(rng, sc.truth, ms0, 1e-12)
    ms = measurements_from_doc002(sc.measurements, sigma_px=1.0, sightings=sg, sighting_sigma_rad=SIGMA_S)
    res = calibrate_two_pole(ms)
    np.testing.assert_allclose(res.doc002.as_vector(), sc.truth.as_vector(), atol=1e-8)


def test_images_only_hold_the_index_error_and_report_h_plus_c_y():
    sc, ms = _field(1, sightings=False)
    res = calibrate_two_pole(ms)
    assert res.held == ("index_error",) and res.station["index_error"] == 0.0
    assert res.doc002_status["h"] == "held" and res.doc002_status["h_plus_c_y"] == "determined"
    assert res.doc002_status["c_y"] == "given h"
    assert "only h + c_y" in res.notes[0]
    truth = sc.truth.h + sc.truth.c_y
    assert abs(res.h_plus_c_y - truth) < 4 * res.doc002_sigma["h_plus_c_y"]
    assert "held" in res.text() and "h_plus_c_y" in res.text()
    summary = json.loads(json.dumps(res.to_dict(), allow_nan=False))   # strict JSON: NaN sigma -> null
    assert summary["held"] == ["index_error"] and summary["doc002"][1]["sigma"] is None
    # without the gauge the solver reports the pair and holds the direction instead (on_deficiency='report')
    free = calibrate_two_pole(ms, TwoPoleSettings(hold_index_error=False))
    assert not free.observability.ok
    assert free.doc002_status["h"] == "undetermined" and free.doc002_status["h_plus_c_y"] == "determined"
    assert free.h_plus_c_y == pytest.approx(res.h_plus_c_y, abs=1e-9)
    assert free.doc002_sigma["h_plus_c_y"] == pytest.approx(res.doc002_sigma["h_plus_c_y"], rel=1e-3)


def test_document_lm_runs_in_the_graph_and_equals_refine_doc002():
    sc, _ = _field(2, sightings=False)
    obs = sc.measurements.to_observations()
    lin = two_pole_linear(sc.measurements)
    ref = refine_doc002(obs, lin.params, model="rigid", t_x="fixed", fixed=("h",))
    p = Problem()
    add_doc002_parameters(p, "D", lin.params, fixed=("h", "t_x"))
    p.add_family(Doc002ReprojectionFactors("D", obs, sigma_px=1.0))
    res = solve(p, SolverSettings(relative_tolerance=1e-14))
    np.testing.assert_allclose(p.value("D"), ref.params.as_vector(), atol=1e-11)
    assert res.sigma0 == pytest.approx(ref.sigma0, rel=1e-9)
    # and equals the rigorous graph from the images alone (same model, same data, h held at the same value)
    ms = measurements_from_doc002(sc.measurements, sigma_px=1.0)
    ms.initial["index_error"] = lin.params.h
    rig = calibrate_two_pole(ms, TwoPoleSettings(free=("orientation", "index_error", "mount_pitch", "mount_yaw",
                                                        "mount_roll", "ecc_x", "ecc_y")))
    for k in ("g", "c_x", "c_y", "roll", "t_y", "t_z"):
        assert getattr(rig.doc002, k) == pytest.approx(getattr(ref.params, k), abs=1e-8)


def test_monte_carlo_check_of_reported_sigmas():
    # 80 field data sets with images and sightings: mean reported sigma / RMS error near 1 for every
    # parameter (sampling error of an RMS over 80 trials ~ 8 %; bounds at 4 of those)
    errs, sigs = [], []
    for seed in range(80):
        sc, ms = _field(100 + seed)
        res = calibrate_two_pole(ms)
        d = res.doc002.as_vector() - sc.truth.as_vector()
        errs.append(np.append(d, d[1] + d[3]))
        sigs.append([res.doc002_sigma[k] for k in ("g", "h", "c_x", "c_y", "roll", "t_x", "t_y", "t_z",
                                                   "h_plus_c_y")])
    errs, sigs = np.array(errs), np.array(sigs)
    ratio = sigs.mean(axis=0) / np.sqrt(np.mean(errs**2, axis=0))
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio


def test_survey_priors_enter_as_point_and_parameter_priors():
    _, ms = _field(3, survey=0.005)
    problem = build_two_pole_problem(ms)
    assert any(isinstance(f, PointPriors) for f in problem.families)
    assert problem["near"].dim == 3 and problem["far"].dim == 3
    assert isinstance(problem["S"].params.states["x"], Prior)
    res = calibrate_two_pole(ms)
    assert res.converged
    exact = calibrate_two_pole(_field(3, survey=0.0)[1])
    # the survey error bounds g (pole azimuths) but hardly c_x (images and sightings see the same pole)
    assert res.doc002_sigma["g"] > 3 * exact.doc002_sigma["g"]
    assert res.doc002_sigma["c_x"] == pytest.approx(exact.doc002_sigma["c_x"], rel=0.1)


def test_sighting_readings_put_the_crosshair_on_the_point():
    st = doc002_to_parameters(Doc002Params(g=0.01, h=-0.02, c_x=0.03))
    st["collimation"] = 1e-3
    st["trunnion_tilt"] = 2e-4
    p = np.array([[30.0, 80.0, 2.0], [-50.0, -200.0, 5.0]])
    for face in ("left", "right"):
        a, e = readings_for_sighting(st, p, face)
        s = sight(np.tile(st.values[:15], (2, 1)), a, e, p, jacobians=False)
        np.testing.assert_allclose(s.offset, 0.0, atol=1e-12)
        assert np.all((np.cos(e) < 0) == (face == "right"))


def test_bad_input_is_named():
    _, ms = _field(0)
    with pytest.raises(InputError, match="unknown station parameters"):
        calibrate_two_pole(ms, TwoPoleSettings(free=("orientation", "nonsense")))
    with pytest.raises(InputError, match="hold_index_error"):
        calibrate_two_pole(ms, TwoPoleSettings(hold_index_error="sometimes"))
    from dataclasses import replace
    with pytest.raises(InputError, match="unknown poles"):
        replace(ms, sighting_pole=["near", "middle", "far", "far"])
