"""Observability of document 002's configuration (section 4.2 field geometry): camera images only, telescope
sightings only, both.  The framework's report must say the right thing in words, and the numbers must agree
with independent arithmetic (two-face sightings: sigma / sqrt(n))."""

import math

import numpy as np
import pytest

from theograph.documents.doc002.baseline import two_pole_linear
from theograph.documents.doc002.conversions import doc002_to_parameters
from theograph.documents.doc002.experiment import simulate_sightings
from theograph.documents.doc002.family import Doc002ReprojectionFactors, add_doc002_parameters
from theograph.documents.doc002.rigorous import (
    TwoPoleSettings,
    build_two_pole_problem,
    measurements_from_doc002,
    two_pole_observability,
)
from theograph.documents.doc002.scenario import FieldSettings, field_section42
from theograph.errors import ObservabilityError
from theograph.graph import Problem
from theograph.solver import SolverSettings, solve
from theograph.units import rad_from_arcsec

SIGMA_S = float(rad_from_arcsec(2.0))


@pytest.fixture(scope="module")
def field():
    fs = FieldSettings()
    rng = np.random.default_rng(5)
    sc = field_section42(rng, fs)
    ms = measurements_from_doc002(sc.measurements, sigma_px=fs.sigma_px)
    sights = simulate_sightings(rng, sc.truth, ms, SIGMA_S, station_w=fs.station_m)
    both = measurements_from_doc002(sc.measurements, sigma_px=fs.sigma_px, sightings=sights,
                                    sighting_sigma_rad=SIGMA_S)
    truth = doc002_to_parameters(sc.truth, station_w=fs.station_m).values
    return sc, ms, both, truth


def test_images_only_cannot_separate_index_error_and_mount_pitch(field):
    _, ms, _, truth = field
    obs = two_pole_observability(ms, station_values=truth)
    rep = obs.report
    assert not rep.ok
    und = [f for f in rep.findings if f.kind == "undetermined"]
    assert len(und) == 1
    assert set(und[0].parameters) == {"S.index_error", "S/C.mount_pitch"}
    text = rep.text()
    assert "The data cannot separate S.index_error, S/C.mount_pitch" in text
    assert "Only S.index_error + S/C.mount_pitch is determined" in text
    # exactly one null direction; the rest well determined
    assert np.sum(obs.eigenvalues < 1e-10) == 1 and np.sort(obs.eigenvalues)[1] > 1e-2
    # in the document's parameters: h + c_y determined, h and c_y (and t_x, which the null shift turns by
    # t_y) not; with t_x = 0 in the truth, t_y is still determined to first order
    assert set(obs.determined) == {"g", "c_x", "roll", "t_y", "t_z", "h_plus_c_y"}
    assert math.isnan(obs.doc002_sigma["h"]) and math.isnan(obs.doc002_sigma["c_y"])
    assert math.isnan(obs.doc002_sigma["t_x"])
    # h + c_y as well determined as c_y is once h is known (sigma about 2.4 arcsec)
    assert obs.doc002_sigma["h_plus_c_y"] == pytest.approx(1.17e-5, rel=0.05)


def test_sightings_only_determine_orientation_and_index_error(field):
    _, _, both, truth = field
    obs = two_pole_observability(both.without_images(), station_values=truth)
    rep = obs.report
    unobserved = {f.parameters[0] for f in rep.findings if f.kind == "unobserved"}
    assert unobserved == {"S/C.mount_pitch", "S/C.mount_yaw", "S/C.mount_roll", "S/C.ecc_x", "S/C.ecc_y", "S/C.ecc_z"}
    assert "S/C.mount_yaw is not determined: no observation depends on it" in rep.text()
    # 4 sightings (2 poles x 2 faces), each reading +-2": g and h to 2"/sqrt(4)
    assert obs.sigma["S.orientation"] == pytest.approx(SIGMA_S / 2.0, rel=0.01)
    assert obs.sigma["S.index_error"] == pytest.approx(SIGMA_S / 2.0, rel=1e-6)
    assert set(obs.determined) == {"g", "h"}


def test_images_and_sightings_determine_everything(field):
    _, ms, both, truth = field
    obs = two_pole_observability(both, station_values=truth)
    assert obs.report.ok and not obs.report.findings
    assert "All 8 estimated parameters are determined" in obs.report.text()
    assert set(obs.determined) == {"g", "h", "c_x", "c_y", "roll", "t_x", "t_y", "t_z", "h_plus_c_y"}
    img = two_pole_observability(ms, station_values=truth)
    # the sightings fix h; c_y then follows from h + c_y: var(c_y) = var(h + c_y) + var(h) (uncorrelated)
    expect = math.hypot(img.doc002_sigma["h_plus_c_y"], obs.doc002_sigma["h"])
    assert obs.doc002_sigma["c_y"] == pytest.approx(expect, rel=0.05)
    assert obs.doc002_sigma["h"] == pytest.approx(SIGMA_S / 2.0, rel=0.02)
    # what the images determine, the sightings hardly improve
    for k in ("c_x", "roll", "t_z", "h_plus_c_y"):
        assert obs.doc002_sigma[k] == pytest.approx(img.doc002_sigma[k], rel=0.02)
    # and with the telescope's own collimation free, two-face sightings still determine everything
    col = two_pole_observability(both, TwoPoleSettings(telescope_collimation=True, hold_index_error=False),
                                 station_values=truth)
    assert col.report.ok


def test_solver_raises_the_same_words_and_reports_when_asked(field):
    _, ms, _, _ = field
    problem = build_two_pole_problem(ms, TwoPoleSettings(hold_index_error=False))
    with pytest.raises(ObservabilityError, match="cannot separate S.index_error, S/C.mount_pitch") as exc:
        solve(problem, SolverSettings(covariance="none"))
    assert not exc.value.report.ok


def test_document_lm_in_the_graph_reports_h_and_c_y(field):
    # The document's own parameters in the graph (theograph/documents/doc002/family.py): with h free the rigid eq (5) leaves
    # h and c_y inseparable, and the report says so in the document's names.
    sc, _, _, _ = field
    lin = two_pole_linear(sc.measurements)
    p = Problem()
    add_doc002_parameters(p, "D", lin.params)
    p.add_family(Doc002ReprojectionFactors("D", sc.measurements.to_observations(), sigma_px=0.33))
    with pytest.raises(ObservabilityError) as exc:
        solve(p)
    assert "The data cannot separate D.h, D.c_y" in str(exc.value)
    assert "Only D.h + D.c_y is determined" in str(exc.value)
    # the face_signed reading of eq (5) separates them (h and t_y, t_z flip with the face)
    p2 = Problem()
    add_doc002_parameters(p2, "D", lin.params)
    p2.add_family(Doc002ReprojectionFactors("D", sc.measurements.to_observations(), sigma_px=0.33,
                                            model="face_signed"))
    assert solve(p2).observability.ok
