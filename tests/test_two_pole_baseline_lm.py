"""Document 002 LM refinement (eq 14), scenarios of sections 4.1 / 4.2, trials and the field statistics."""

import math

import numpy as np
import pytest

from theograph.documents.doc002.baseline import (
    PARAM_NAMES,
    parameter_errors,
    refine_doc002,
    reprojection_mean_abs,
    rigid_invariants,
    two_pole_linear,
)
from theograph.documents.doc002.scenario import (
    FIELD_MEAN_ABS_OPTIMISED_PX,
    STUDIES,
    TABLE1_OPTIMISED,
    FieldSettings,
    SimulationSettings,
    field_reprojection,
    field_section42,
    run_trial,
    simulate_section41,
)
from theograph.errors import InputError


def test_lm_recovers_truth_face_signed_noise_free():
    sc = simulate_section41(np.random.default_rng(5), SimulationSettings(model="face_signed", t_x_m=0.3,
                                                                         roll_deg=0.1))
    lin = two_pole_linear(sc.measurements)
    assert parameter_errors(lin.params, sc.truth)["g"] > 1e-7        # the start is not already the truth
    lm = refine_doc002(sc.measurements.to_observations(), lin.params, model="face_signed")
    assert lm.converged and lm.rank == lm.n_free == 8
    np.testing.assert_allclose(lm.params.as_vector(), sc.truth.as_vector(), atol=1e-9)
    assert np.max(np.abs(lm.residuals)) < 1e-6


def test_lm_recovers_rigid_invariants_noise_free():
    sc = simulate_section41(np.random.default_rng(6), SimulationSettings(model="rigid", t_x_m=-0.4,
                                                                         roll_deg=-0.2))
    lin = two_pole_linear(sc.measurements, variant="document")
    lm = refine_doc002(sc.measurements.to_observations(), lin.params, model="rigid")
    assert lm.converged and lm.n_free == 8 and lm.rank == 7              # the h / c_y / t direction
    assert np.max(np.abs(lm.residuals)) < 1e-6
    got, want = rigid_invariants(lm.params), rigid_invariants(sc.truth)
    for name in ("g", "c_x", "roll", "h_plus_c_y"):
        assert got[name] == pytest.approx(want[name], abs=1e-10), name
    np.testing.assert_allclose(got["t_pitched"], want["t_pitched"], atol=1e-8)
    assert lm.params.t_z == pytest.approx(sc.truth.t_z, abs=1e-8)
    # h and c_y are not separately determined: their sigmas are unbounded, and the LM says so
    sig = np.sqrt(np.diag(lm.covariance))
    assert lm.unbounded == ("h", "c_y") and np.all(np.isinf(sig[[1, 3]])) and np.all(np.isfinite(sig[[0, 2, 4, 7]]))
    assert lm.warnings == (lm.warnings[0],) and lm.warnings[0].startswith("The data cannot separate h, c_y")
    held = refine_doc002(sc.measurements.to_observations(), lin.params, model="rigid", fixed=("h",))
    assert held.unbounded == () and held.warnings == () and held.covariance[1, 1] == 0.0
    short = refine_doc002(sc.measurements.to_observations(), lin.params, model="rigid", fixed=("h",), max_iter=1)
    assert not short.converged and short.reason == "1 iterations reached before a tolerance was met"
    assert short.warnings[0].startswith("the document's LM did not converge: 1 iterations reached")


def test_lm_t_x_modes():
    sc = simulate_section41(np.random.default_rng(7), SimulationSettings(model="face_signed", t_x_m=0.8))
    obs = sc.measurements.to_observations()
    lin = two_pole_linear(sc.measurements)
    fixed = refine_doc002(obs, lin.params, model="face_signed", t_x="fixed")
    assert fixed.params.t_x == 0.0 and fixed.n_free == 7
    bounded = refine_doc002(obs, lin.params, model="face_signed", t_x="bounded", t_x_bounds=(0.0, 0.5))
    assert bounded.params.t_x == pytest.approx(0.5)                       # truth 0.8 is outside the bound
    free = refine_doc002(obs, lin.params, model="face_signed", t_x="free")
    assert free.params.t_x == pytest.approx(0.8, abs=1e-8)
    assert free.cost < bounded.cost and free.cost < fixed.cost
    with pytest.raises(InputError):
        refine_doc002(obs, lin.params, t_x="loose")
    with pytest.raises(InputError):
        refine_doc002(obs, lin.params, fixed=("f",))


def test_scenario_section41_matches_document_setup():
    s = SimulationSettings(sigma_px=0.7, t_x_m=0.25)
    sc1 = simulate_section41(np.random.default_rng(3), s)
    sc2 = simulate_section41(np.random.default_rng(3), s)
    assert sc1.truth == sc2.truth
    np.testing.assert_array_equal(sc1.uv_true, sc2.uv_true)
    m = sc1.measurements
    assert len(m.images) == 2 * 2 * 9
    assert np.linalg.norm(m.near_pole) == pytest.approx(90.0) and np.linalg.norm(m.far_pole) == pytest.approx(270.0)
    for name in ("g", "h", "c_x", "c_y"):
        assert abs(getattr(sc1.truth, name)) <= math.radians(2.0)
    assert abs(sc1.truth.t_y) <= 0.5 and abs(sc1.truth.t_z) <= 0.5 and sc1.truth.t_x == 0.25
    assert m.camera.f_x == 10000 and (m.camera.u0, m.camera.v0) == (1000, 1000)


def test_scenario_noise_level():
    s = SimulationSettings(sigma_px=0.8)
    dev = []
    for k in range(30):
        sc = simulate_section41(np.random.default_rng(100 + k), s)
        uv = np.array([[im.u, im.v] for im in sc.measurements.images])
        dev.append(uv - sc.uv_true)
    dev = np.concatenate(dev)
    assert abs(np.mean(dev)) < 0.05
    assert np.std(dev) == pytest.approx(0.8, rel=0.06)         # 2160 samples: sd of the estimate ~1.5 %


def test_field_scenario_is_table1_and_in_image():
    sc = field_section42(np.random.default_rng(0), FieldSettings(sigma_px=(0.0, 0.0)))
    assert sc.truth.t_z == TABLE1_OPTIMISED["t_z_m"]
    assert math.degrees(sc.truth.g) == pytest.approx(TABLE1_OPTIMISED["g_deg"])
    assert len(sc.measurements.images) == 36 and np.all(sc.in_image)
    cam = sc.measurements.camera
    assert cam.f_x == 9750 and (cam.width, cam.height) == (1280, 800) and (cam.u0, cam.v0) == (640, 400)


def test_run_trial_and_studies():
    res = run_trial(np.random.default_rng(1), sigma_px=0.0, model="face_signed")
    assert set(res.linear_errors) == set(PARAM_NAMES) | {"h_plus_c_y"}
    assert max(res.lm_errors[n] for n in ("g", "h", "c_x", "c_y", "roll")) < 1e-9
    res1 = run_trial(np.random.default_rng(1), sigma_px=1.0, t_x_m=0.5, near_dist_m=45.0, run_lm=False)
    assert res1.lm is None and res1.linear_errors["g"] > 0
    assert set(STUDIES) == {"noise", "t_x", "near_distance"}
    noise = STUDIES["noise"].values
    assert noise[0] == 0.0 and noise[-1] == 2.0 and len(noise) == 21 and STUDIES["noise"].trials == 200
    assert STUDIES["t_x"].values[0] == -2.0 and len(STUDIES["t_x"].values) == 41
    assert STUDIES["near_distance"].values[0] == 9.0 and STUDIES["near_distance"].values[-1] == 225.0
    assert STUDIES["near_distance"].fixed["t_x_m"] == 0.5


@pytest.mark.parametrize("model,variant", [("rigid", "eq5"), ("face_signed", "document")])
def test_field_statistics_are_comparable_to_document(model, variant):
    runs = [field_reprojection(np.random.default_rng(k), FieldSettings(model=model), linear_variant=variant)
            for k in range(40)]
    lm = np.mean([r.lm_mean_abs_px for r in runs], axis=0)
    lin = np.mean([r.linear_mean_abs_px for r in runs], axis=0)
    # optimised: the document's 0.2744 / 0.2287 px with the chosen sigma (0.36, 0.30) px (sd of the mean ~0.01)
    np.testing.assert_allclose(lm, FIELD_MEAN_ABS_OPTIMISED_PX, atol=0.025)
    assert np.all(lin > lm)                             # the linear solution is worse, as in the document
    r0 = runs[0]
    obs = r0.scenario.measurements.to_observations()
    assert reprojection_mean_abs(r0.lm.params, obs, model=model) == pytest.approx(r0.lm_mean_abs_px)


def test_printed_formulas_on_rigid_field_data_leave_face_right_parallax():
    r = field_reprojection(np.random.default_rng(0), FieldSettings(model="rigid"), linear_variant="document")
    # 2 t_z / L1 f = 2 * 0.1444 / 92.96 * 9750 = 30.3 px on the 18 face-right images; with the small
    # face-left residuals the mean is ~15.3 px
    assert r.linear_mean_abs_px[0] == pytest.approx(15.3, abs=1.0)
    assert r.lm_mean_abs_px[0] < 0.4
