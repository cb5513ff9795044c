"""Document 000's calibration done rigorously: theograph's instrument model as a factor graph.

Yuan Yun et al. (2012) calibrate a camera on a two-axis turntable from images of control points with the
encoder readings and control coordinates taken as exact.  Here one section-5.1 data set becomes a
:class:`~theograph.graph.Problem` of the common families (:class:`~theograph.factors.projection.ProjectionFactors`
for the images, :class:`~theograph.factors.priors.PointPriors` for noisy control points and
:class:`~theograph.factors.priors.ReadingPriors` for noisy encoder readings, errors in variables), solved by
the common solver; the result is expressed in the document's parameters through
:mod:`theograph.documents.doc000.conversions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from theograph.documents.doc000.conversions import (
    doc000_covariance_from_parameters,
    doc000_from_parameters,
    doc000_points_to_world,
    doc000_readings_to_model,
    doc000_to_parameters,
)
from theograph.documents.doc000.scenario import QuasiConcentricScenario
from theograph.errors import InputError
from theograph.factors.priors import PointPriors, ReadingPriors
from theograph.factors.projection import ProjectionFactors
from theograph.graph import Problem
from theograph.model.parameters import split_theodolite_camera
from theograph.solver import SolverSettings, solve
from theograph.units import m_from_mm, rad_from_arcsec


@dataclass(frozen=True)
class RigorousSettings:
    """The rigorous model's choices.  ``eccentricity_sigma_m``: None holds the eccentricity at zero (the
    simulated instrument is concentric: the document puts O_C at the rotation centre); a value estimates
    ecc_x, ecc_y, ecc_z under a zero-mean prior of that sigma.  ``image_sigma_floor_px`` keeps the weights
    finite at zero image noise.  ``estimate_k``: k1 free (as in the document's LM)."""

    eccentricity_sigma_m: float | None = None
    estimate_k: bool = True
    image_sigma_floor_px: float = 1e-3
    max_iterations: int = 50



def rigorous_problem(scenario: QuasiConcentricScenario, initial, settings: RigorousSettings | None = None
                     ) -> Problem:
    """The rigorous graph of one section-5.1 data set, started at ``initial`` (Doc000Params, e.g. the
    document's linear initial values).

    Variables: station ``S`` (x, y, z, orientation, mount free; ecc under a prior if asked), camera ``C``
    (focal_px, k1), points ``P0``..``P8`` (fixed when the object noise is zero, else under PointPriors),
    readings ``R0``.. (one per image, under ReadingPriors, when the encoder noise is non-zero).  World: ENU
    via :func:`theograph.documents.doc000.conversions.doc000_points_to_world`."""
    rs = settings or RigorousSettings()
    s = scenario.settings
    station, camera = doc000_to_parameters(initial, scenario.principal_point,
                                           camera_free=("focal_px", "k1") if rs.estimate_k else ("focal_px",))
    if rs.eccentricity_sigma_m is not None:
        for name in ("ecc_x", "ecc_y", "ecc_z"):
            station.prior(name, 0.0, rs.eccentricity_sigma_m)
    problem = Problem()
    station, mount = split_theodolite_camera(station)
    problem.add_station("S", station)
    problem.add_mount("S", "C", mount)
    problem.add_camera("C", camera, "image_radial")
    names = [f"P{i}" for i in range(scenario.points_w_given.shape[0])]
    given = doc000_points_to_world(scenario.points_w_given)
    sigma_obj = float(m_from_mm(s.object_noise_mm))
    problem.add_points(names, given, fixed=sigma_obj == 0.0)
    if sigma_obj > 0.0:
        problem.add_family(PointPriors(names, given, sigma_m=sigma_obj))
    a, e = doc000_readings_to_model(scenario.enc_given[:, 0], scenario.enc_given[:, 1])
    n = a.shape[0]
    readings = None
    sigma_enc = float(rad_from_arcsec(s.encoder_noise_arcsec))
    if sigma_enc > 0.0:
        readings = [f"R{i}" for i in range(n)]
        for nm, ai, ei in zip(readings, a, e):
            problem.add_readings(nm, ai, ei)
        problem.add_family(ReadingPriors(readings, a, e, sigma_enc))
    problem.add_family(ProjectionFactors("S", "C", [names[j] for j in scenario.point_index], a, e,
                                         scenario.uv_obs, max(s.image_noise_px, rs.image_sigma_floor_px),
                                         readings=readings, name="images"))
    return problem


def _rigorous_labels(problem: Problem):
    """Estimated station, mount and camera labels of the rigorous problem, and their conversion-label
    names (station and mount parameters by name, camera ones as 'camera.<name>')."""
    labels = [lab for v in ("S", "S/C", "C") for lab in problem[v].estimated_labels()]
    conv = ["camera." + lab[2:] if lab.startswith("C.") else lab.rpartition(".")[2] for lab in labels]
    return labels, conv


def calibrate_rigorous(scenario: QuasiConcentricScenario, initial, settings: RigorousSettings | None = None):
    """Solve :func:`rigorous_problem`; returns ``(Doc000Params estimate, covariance (9, 9) of the document's
    parameters (a priori, internal units), SolveResult)``."""
    rs = settings or RigorousSettings()
    problem = rigorous_problem(scenario, initial, rs)
    result = solve(problem, SolverSettings(max_iterations=rs.max_iterations, covariance="parameters"))
    st, cam = np.concatenate([problem.value("S"), problem.value("S/C")]), problem.value("C")
    est, _ = doc000_from_parameters(st, cam, approximate=True)
    labels, conv = _rigorous_labels(problem)
    got, cov = result.joint_covariance(["S", "S/C", "C"])
    if list(got) != labels:  # the conversion Jacobian's columns must be the covariance's
        raise InputError(f"joint covariance labels {got} differ from {labels}")
    cov9 = doc000_covariance_from_parameters(st, cam, conv, cov)
    return est, cov9, result
