"""Document 002 linear two-pole method (eqs 6-13, section 3.4): formula inverses, first-order exactness on
noise-free data (errors shrink as the square of the small quantities), and the biases of the printed
face-right formulas under the rigid eq (5)."""

import math

import numpy as np
import pytest

from theograph.documents.doc002.baseline import (
    Doc002Camera,
    PoleImage,
    TwoPoleMeasurements,
    face_right_errors,
    parameter_errors,
    t_y_from_face_left,
    t_z_from_face_left,
    two_pole_linear,
)
from theograph.documents.doc002.scenario import SimulationSettings, simulate_section41
from theograph.errors import InputError, ObservabilityError

CAM = Doc002Camera(10000.0, 10000.0, 1000.0, 1000.0, 2000, 2000)
D2R = math.pi / 180.0


def test_eq8_eq9_invert_eq7():
    L1, L2, t_z, t_y, k = 90.0, 270.0, 0.31, -0.17, 0.0123       # k: the pole-independent part of eq (7)
    f = CAM.f_x
    A1, A2 = 1000 + f * (k + t_z / L1), 1000 + f * (k + t_z / L2)
    C1, C2 = 1000 + f * (-k + t_y / L1), 1000 + f * (-k + t_y / L2)
    assert t_z_from_face_left(A1, A2, L1, L2, CAM) == pytest.approx(t_z, rel=1e-12)
    assert t_y_from_face_left(C1, C2, L1, L2, CAM) == pytest.approx(t_y, rel=1e-12)
    with pytest.raises(ObservabilityError):
        t_z_from_face_left(A1, A2, L1, L1, CAM)


def test_face_right_formulas_invert_eq7_eq11_eq13():
    g, c_x, h, c_y, t_y, t_z, L = 0.011, -0.007, 0.004, 0.009, 0.2, -0.3, 120.0
    f = CAM.f_x
    az, ay = math.atan(t_z / L), math.atan(t_y / L)
    # printed eq (7), eq (11) and their vertical counterparts (eq 13)
    A, A_r = 1000 + f * (g + c_x + az), 1000 + f * (-g + c_x - az)
    C, C_r = 1000 + f * (h + c_y + ay), 1000 + f * (-h + c_y - ay)
    got = face_right_errors(A, A_r, C, C_r, t_y, t_z, L, CAM, variant="document")
    assert got == pytest.approx((g, c_x, h, c_y), abs=1e-15)
    # the rigid eq (5) counterpart: face right keeps the sign of the parallax and of h
    A_r5, C_r5 = 1000 + f * (-g + c_x + az), 1000 + f * (h + c_y + ay)
    g5, cx5, h5, cy5 = face_right_errors(A, A_r5, C, C_r5, t_y, t_z, L, CAM, variant="eq5")
    assert (g5, cx5, h5, cy5) == pytest.approx((g, c_x, 0.0, h + c_y), abs=1e-15)
    # and the printed formulas applied to rigid data are off by exactly the parallax angle
    gd, cxd, hd, cyd = face_right_errors(A, A_r5, C, C_r5, t_y, t_z, L, CAM, variant="document")
    assert (gd, cxd, hd, cyd) == pytest.approx((g - az, c_x + az, -ay, h + c_y + ay), abs=1e-15)
    with pytest.raises(InputError):
        face_right_errors(A, A_r, C, C_r, t_y, t_z, L, CAM, variant="printed")


def _scaled_trial(lam, model, variant, seed):
    """Noise-free section 4.1 trial with every small quantity (angles, t / L, elevations) scaled by lam."""
    s = SimulationSettings(model=model, error_range_deg=2 * lam, t_range_m=0.5 * lam, t_x_m=0.5 * lam,
                           roll_deg=0.5 * lam, elevation_range_deg=(-1 * lam, 3 * lam))
    sc = simulate_section41(np.random.default_rng(seed), s)
    lin = two_pole_linear(sc.measurements, variant=variant)
    return parameter_errors(lin.params, sc.truth), sc, lin


# The combinations each (model, variant) pair claims: all of them for the face-signed model with the printed
# formulas; h + c_y instead of h and c_y for the rigid eq (5) with the eq5 variant.
CLAIMS = {("face_signed", "document"): ("g", "c_x", "h", "c_y", "t_y", "t_z"),
          ("rigid", "eq5"): ("g", "c_x", "h_plus_c_y", "t_y", "t_z")}


@pytest.mark.parametrize("model,variant", list(CLAIMS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_linear_method_is_exact_to_first_order(model, variant, seed):
    lam = 0.1
    e1, sc, lin = _scaled_trial(lam, model, variant, seed)
    e2, _, _ = _scaled_trial(lam / 2, model, variant, seed)
    s = math.radians(2 * lam)                       # largest small angle
    L1, L2 = 90.0, 270.0
    for name in CLAIMS[(model, variant)]:
        # second order: halving every small quantity quarters the error
        assert 3.3 < e1[name] / e2[name] < 4.8, (name, e1[name], e2[name])
        # predicted size: angles below s^2, t below s^2 times the lever L1 L2 / (L2 - L1) of eqs (8)-(9)
        bound = s**2 * (L1 * L2 / (L2 - L1) if name.startswith("t_") else 1.0)
        assert e1[name] < bound, (name, e1[name], bound)


@pytest.mark.parametrize("seed", [0, 1])
def test_printed_face_right_formulas_are_biased_under_rigid_eq5(seed):
    lam = 0.1
    err, sc, lin = _scaled_trial(lam, "rigid", "document", seed)
    tr, est, L = sc.truth, lin.params, lin.near.distance
    s = math.radians(2 * lam)
    # first-order biases predicted in docs/method-002.md (face-right pole = near pole)
    assert est.g - tr.g == pytest.approx(-math.atan(tr.t_z / L), abs=s**2)
    assert est.c_x - tr.c_x == pytest.approx(math.atan(tr.t_z / L), abs=s**2)
    assert est.h == pytest.approx(-math.atan(tr.t_y / L), abs=s**2)
    assert est.c_y == pytest.approx(tr.h + tr.c_y + math.atan(tr.t_y / L), abs=s**2)
    # the biases are first order: halving all small quantities only halves them
    err2, _, _ = _scaled_trial(lam / 2, "rigid", "document", seed)
    assert 1.8 < err["g"] / err2["g"] < 2.2


def test_pointing_reduction_and_nominal_image_selection():
    sc = simulate_section41(np.random.default_rng(4), SimulationSettings(model="face_signed"))
    meas = sc.measurements
    exact = two_pole_linear(meas).params
    # move the three nominal images off by 0.02 deg and re-project: the first-order reduction compensates
    from theograph.documents.doc002.baseline import project_doc002
    moved = []
    for k, im in enumerate(meas.images):
        if np.all(sc.offsets[k] == 0.0):
            a, e = im.a + math.radians(0.02), im.e + math.radians(0.02)
            u, v = project_doc002(sc.truth, [a], [e], [meas.pole_point(im.pole)], camera=meas.camera,
                                  model="face_signed")[0]
            im = PoleImage(im.pole, a, e, im.face, u, v)
        moved.append(im)
    meas2 = TwoPoleMeasurements(meas.station, meas.near_pole, meas.far_pole, meas.camera, moved)
    reduced = two_pole_linear(meas2).params
    raw = two_pole_linear(meas2, reduce_pointing=False).params
    assert abs(reduced.g - exact.g) < 2e-6 and abs(reduced.c_x - exact.c_x) < 2e-6
    assert abs(raw.c_x - exact.c_x) > 1e-4 or abs(raw.g - exact.g) > 1e-4
    with pytest.raises(InputError):
        two_pole_linear(meas2, max_pointing_offset=math.radians(0.01))
    only_left = [im for im in meas.images if im.face == "left"]
    with pytest.raises(ObservabilityError):
        two_pole_linear(TwoPoleMeasurements(meas.station, meas.near_pole, meas.far_pole, meas.camera, only_left))
