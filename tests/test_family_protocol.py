"""Every factor family follows one protocol and has Jacobians equal to central differences away from the
solution, with its whitening held as the solver holds it (theograph.factors.check).

``SAMPLES`` holds a small problem for every family class; a family class that exists anywhere in the
package without a sample here fails :func:`test_every_family_has_a_sample`.
"""

import importlib
import pkgutil

import numpy as np
import pytest
from theograph.factors import geodetic as G
from theograph.factors.base import FactorFamily, NamedFamily
from theograph.factors.check import check_family
from theograph.factors.collimator import CollimatorFactors
from theograph.factors.geodetic import SlopeDistances
from theograph.factors.pixels import PixelFamily
from theograph.factors.pose_prior import _PosePriors
from theograph.factors.priors import ParameterPriors, PointPriors, ReadingPriors
from theograph.factors.projection import ProjectionFactors
from theograph.factors.sighting import SightingFactors

import theograph
from theograph.graph import Problem
from theograph.model import camera_parameters, mount_parameters, station_parameters
from theograph.rotations import angles_from_direction
from theograph.simulate.single_station import single_station
from theograph.units import rad_from_arcsec

RNG = np.random.default_rng(11)


def _station_problem(distortion="brown", free_points=2):
    """One station imaging nine points (two of them unknown), with axis and encoder errors estimated."""
    sc = single_station(seed=4, face_right=True, camera={"k2": -0.2, "p1": 1e-4, "p2": -2e-4},
                        station={"index_error": 1e-4, "collimation": -2e-4, "trunnion_tilt": 1e-4,
                                 "ecc_x": 0.02, "ecc_y": -0.01, "ecc_z": 0.05})
    p = Problem()
    st = sc.station.copy().free("index_error", "collimation", "trunnion_tilt", "scale_a", "ecc_a_sin",
                                "scale_e", "ecc_e_cos", "tilt_x")
    p.add_station("S1", st)
    p.add_mount("S1", "C1", sc.mount.copy().free("ecc_x", "ecc_y", "ecc_z"))
    intrinsics = {n: sc.camera[n] for n in ("focal_px", "aspect", "cx_px", "cy_px")}
    coefficients = {"brown": dict(k1=0.15, k2=-0.2, p1=1e-4, p2=-2e-4), "image_radial": dict(k1=0.02),
                    "rational": dict(k1=0.15, k2=-0.2, p1=1e-4, p2=-2e-4, k4=0.05, k5=-0.01),
                    "fisheye": dict(k1=0.05, k2=-0.01, k3=2e-3),
                    "photogrammetric": dict(a1=0.15, a2=-0.2, a3=0.05, b1=1e-4, b2=-2e-4, c1=3e-4, c2=-2e-4)}[distortion]
    cam = camera_parameters({**intrinsics, **coefficients}, distortion)
    cam.free("cx_px", "cy_px", "aspect", *cam.names[4:])
    p.add_camera("C1", cam)
    for j, (name, x) in enumerate(zip(sc.point_names, sc.points)):
        p.add_point(name, x, fixed=j >= free_points)
    return sc, p


def projection_plain():
    sc, p = _station_problem()
    names = [sc.point_names[j] for j in sc.point]
    return p, p.add_family(ProjectionFactors("S1", "C1", names, sc.a, sc.e, sc.uv, 0.3))


def projection_correlated_pixels():
    sc, p = _station_problem()
    names = [sc.point_names[j] for j in sc.point]
    cov = np.array([[0.09, 0.03], [0.03, 0.16]])
    return p, p.add_family(ProjectionFactors("S1", "C1", names, sc.a, sc.e, sc.uv, np.broadcast_to(cov, (len(names), 2, 2))))


def projection_reading_noise():
    sc, p = _station_problem()
    names = [sc.point_names[j] for j in sc.point]
    return p, p.add_family(ProjectionFactors("S1", "C1", names, sc.a, sc.e, sc.uv, 0.3,
                                             reading_sigma_rad=rad_from_arcsec(3.0)))


def projection_reading_variables():
    sc, p = _station_problem()
    names = [sc.point_names[j] for j in sc.point]
    rd = [f"R{i}" for i in range(len(names))]
    for r, a, e in zip(rd, sc.a, sc.e):
        p.add_readings(r, a, e)
    p.add_family(ReadingPriors(rd, sc.a, sc.e, 1e-5))
    return p, p.add_family(ProjectionFactors("S1", "C1", names, sc.a, sc.e, sc.uv, 0.3, readings=rd))


def _projection(distortion):
    def build():
        sc, p = _station_problem(distortion)
        names = [sc.point_names[j] for j in sc.point]
        return p, p.add_family(ProjectionFactors("S1", "C1", names, sc.a, sc.e, sc.uv, 0.3))
    return build


def two_cameras_on_one_station():
    """An image-assisted total station: an overview and a telescope camera on one station, each on its own
    mount, imaging the same points."""
    sc, p = _station_problem()
    tele = camera_parameters({"focal_px": 12000.0, "cx_px": 640.0, "cy_px": 512.0, "k1": 0.02}).free("cx_px", "k1")
    p.add_camera("TELE", tele)
    p.add_mount("S1", "TELE", mount_parameters({"mount_pitch": -0.003, "ecc_z": 0.1}).free("ecc_z"))
    names = [sc.point_names[j] for j in sc.point]
    n = len(names)
    cams = ["C1" if i % 2 else "TELE" for i in range(n)]
    uv = sc.uv + np.where(np.array(cams)[:, None] == "TELE", 3.0, 0.0)
    return p, p.add_family(ProjectionFactors("S1", cams, names, sc.a, sc.e, uv, 0.3))


def reading_priors():
    p, _ = projection_reading_variables()
    return p, next(f for f in p.families if isinstance(f, ReadingPriors))


def _theodolite(points=4, free_points=1):
    p = Problem()
    st = station_parameters({"x": 1.0, "y": -2.0, "z": 1.6, "orientation": 0.4, "collimation": 1e-4,
                             "trunnion_tilt": -2e-4, "index_error": 3e-4})
    p.add_station("T1", st.free("collimation", "trunnion_tilt", "index_error", "tilt_y"))
    pts = RNG.uniform([-50, 20, -5], [50, 80, 20], (points, 3))
    names = [f"P{i}" for i in range(points)]
    for i, (n, x) in enumerate(zip(names, pts)):
        p.add_point(n, x, fixed=i >= free_points)
    az, el = angles_from_direction(pts - st.values[:3])
    a = np.concatenate([az - 0.4, az - 0.4 + np.pi])
    e = np.concatenate([el, np.pi - el])
    return p, names, pts, a, e


def sighting():
    p, names, _, a, e = _theodolite()
    s = rad_from_arcsec(1.0)
    return p, p.add_family(SightingFactors("T1", names + names, a, e, s, 2 * s, centring_sigma_m=0.002))


def distance():
    p, names, pts, _, _ = _theodolite()
    return p, p.add_family(SlopeDistances("T1", names, np.linalg.norm(pts - [1.0, -2.0, 1.6], axis=1) + 0.01,
                                           0.002))


def parameter_priors():
    p, names, _, a, e = _theodolite()
    p["T1"].params.prior("collimation", 0.0, 1e-4).prior("tilt_y", 0.0, 5e-5)
    p.add_family(SightingFactors("T1", names + names, a, e, 1e-5, 1e-5))
    return p, p.add_family(ParameterPriors())


def point_priors():
    p, names, pts, a, e = _theodolite(free_points=3)
    cov = np.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]]) * 1e-6
    return p, p.add_family(PointPriors(names[:3], pts[:3] + 0.001, np.broadcast_to(cov, (3, 3, 3))))


def collimator():
    cam = camera_parameters({"focal_px": 3000.0, "cx_px": 612.0, "cy_px": 488.0, "k1": 0.1, "k2": -0.02})
    cam.free("cx_px", "cy_px", "k1", "k2")
    st = station_parameters({"orientation": 0.02})
    st.fix(*st.names).free("orientation", "index_error", "trunnion_tilt")
    p = Problem()
    p.add_station("TT", st)
    p.add_mount("TT", "C", mount_parameters({"mount_yaw": 0.01, "mount_roll": -0.005}))
    p.add_camera("C", cam)
    a = RNG.uniform(-0.15, 0.15, 20)
    e = RNG.uniform(-0.12, 0.12, 20)
    uv = np.column_stack([612 + 3000 * np.tan(-a), 488 - 3000 * np.tan(e)]) + RNG.normal(0, 0.1, (20, 2))
    return p, p.add_family(CollimatorFactors("TT", "C", a, e, uv, 0.1, reading_sigma_rad=rad_from_arcsec(2.0)))


def _network():
    p = Problem()
    pts = {"A": [0.0, 0.0, 100.0], "B": [412.0, 95.0, 103.5], "C": [180.0, 530.0, 97.0], "D": [-260.0, 310.0, 120.0]}
    for n, x in pts.items():
        p.add_point(n, np.array(x) + RNG.normal(0, 0.01, 3))
    p.add_station("S", station_parameters({"x": 50.0, "y": -40.0, "z": 101.6, "orientation": 0.3}))
    p.add_vector("o1", [0.7], labels=["o1.orientation"], units=["rad"])
    return p


def _geodetic(make):
    def build():
        p = _network()
        return p, p.add_family(make())
    build.__name__ = make.__name__
    return build


def _cluster_covariance():
    C = np.diag([1e-6, 2e-6, 1e-10, 1e-6, 1e-6, 1e-6])
    C[0, 1] = C[1, 0] = 0.5e-6
    C[3, 5] = C[5, 3] = 0.2e-6
    return C


GEODETIC = [
    lambda: G.Directions(["A", "A", "S"], ["B", "C", "D"], ["o1", "o1", "S"], [0.1, 0.2, 0.3], 1e-5),
    lambda: G.Directions("S", ["A", "B"], "S", [0.1, 0.2], 2e-5),
    lambda: G.Angles(["A", "S"], ["B", "C"], ["C", "D"], [0.5, 0.7], 1e-5),
    lambda: G.Azimuths(["A", "C"], ["B", "S"], [1.0, 2.0], 1e-5),
    lambda: G.HorizontalDistances(["A", "S"], ["B", "C"], [400.0, 500.0], 1e-3),
    lambda: G.SlopeDistances(["A", "S"], ["B", "D"], [400.0, 500.0], 1e-3, from_dh=[1.5, 0.0], to_dh=[1.3, 0.2]),
    lambda: G.ZenithAngles(["A", "S"], ["B", "D"], [1.5, 1.55], 1e-5, from_dh=[1.5, 0.0], to_dh=[1.3, 0.2]),
    lambda: G.HeightDifferences(["A", "B"], ["B", "S"], [3.0, -2.0], 1e-3),
    lambda: G.CoordinateObservations(["A", "S"], [[0.0, 0.0, 100.0], [50.0, -40.0, 101.6]],
                                     cov_m2=np.stack([np.diag([1e-6, 2e-6, 3e-6])] * 2)),
    lambda: G.CoordinateObservations(["B"], [[103.0]], components=("z",), sigma_m=2e-3),
    lambda: G.Vectors(["A", "S"], ["B", "C"], [[412.0, 95.0, 3.5], [130.0, 570.0, -4.6]],
                      cov_m2=np.stack([np.array([[4.0, 0.5, 0.2], [0.5, 3.0, 0.1], [0.2, 0.1, 5.0]]) * 1e-6] * 2)),
    lambda: G.CorrelatedCluster(
        [G.HorizontalDistances(["A", "A"], ["B", "C"], [400.0, 500.0], 1.0), G.ZenithAngles(["A"], ["B"], [1.5], 1.0),
         G.Vectors(["C"], ["A"], [[-180.0, -530.0, 3.0]], sigma_m=1.0)],
        _cluster_covariance(), name="cluster"),
]


def inner_constraints():
    from theograph.datum import InnerConstraints, datum_defect

    p = Problem()
    true = np.array([[0, 0, 0], [500, 40, 3], [620, 480, -2], [90, 560, 5]], float)
    names = [f"P{i}" for i in range(4)]
    for n, x in zip(names, true):
        p.add_point(n, x + RNG.normal(0, 0.03, 3))
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    d = true[[j for _, j in pairs]] - true[[i for i, _ in pairs]]
    p.add_family(G.Vectors([names[i] for i, _ in pairs], [names[j] for _, j in pairs], d, sigma_m=1e-3))
    return p, p.add_family(InnerConstraints(p, datum_defect(p), names))


def joint_parameter_prior():
    from theograph.factors.priors import JointParameterPrior

    p, _ = projection_plain()
    cov = np.array([[4.0, 0.3, 0.1, 0.0], [0.3, 1.0, 0.2, 1e-5], [0.1, 0.2, 2.0, 0.0], [0.0, 1e-5, 0.0, 1e-8]])
    mount = next(v.name for v in p.variables if v.kind == "mount" and v.dim)
    entries = [("C1", "focal_px"), ("C1", "cx_px"), ("C1", "cy_px"), (mount, p[mount].params.estimated_names()[0])]
    return p, p.add_family(JointParameterPrior(entries, [6001.0, 651.0, 499.0, 0.0], cov))


def scaled():
    from theograph.reweighting import _Scaled

    p, fam = sighting()
    return p, _Scaled(fam, 2.5)


def doc000_residuals():
    from theograph.documents.doc000.family import Doc000Residuals, add_doc000_parameters
    from theograph.documents.doc000.scenario import make_quasi_concentric_scenario

    sc = make_quasi_concentric_scenario(rng=1)
    p = Problem()
    add_doc000_parameters(p, "p", sc.truth)
    return p, p.add_family(Doc000Residuals("p", sc.observations(), sigma_px=0.5))


def doc002_reprojection():
    from theograph.documents.doc002.family import Doc002ReprojectionFactors, add_doc002_parameters
    from theograph.documents.doc002.scenario import simulate_section41

    sc = simulate_section41(np.random.default_rng(2))
    p = Problem()
    add_doc002_parameters(p, "d", sc.truth)
    return p, p.add_family(Doc002ReprojectionFactors("d", sc.measurements.to_observations(), sigma_px=0.5))


def free_camera_images():
    """Three free images of one camera (Brown lens, intrinsics estimated) and eight points, two of them fixed."""
    from theograph.factors.free_camera import FreeCameraImages

    from theograph.model.free_camera import pose_parameters
    from theograph.simulate.close_range import close_range_scene

    sc = close_range_scene(seed=3, n_points=12, n_images=3, stations=0, bars=0)
    p = Problem()
    cam = sc.cameras["K1"][0].copy().free("aspect", "cx_px", "cy_px", "k1", "k2", "p1", "p2", "k3")
    p.add_camera("K1", cam)
    for name, pose in sc.poses.items():
        p.add_pose(name, pose_parameters(dict(zip(("x", "y", "z", "rx", "ry", "rz"), pose))))
    for j, (name, x) in enumerate(zip(sc.point_names, sc.points)):
        p.add_point(name, x, fixed=j < 2)
    f = sc.free
    return p, p.add_family(FreeCameraImages(f.image, f.camera, f.point, f.uv, 0.2))


def _pose_priors(rotations: bool):
    """Three free images' poses 3 cm and a few degrees off priors of their centres or rotations: general
    angles, a nadir image across the half turn of its rotation vector, kappa near a half turn."""
    def make():
        from theograph.factors.pose_prior import PoseCentrePriors, PoseRotationPriors

        from theograph.model.free_camera import pose_from_opk, pose_parameters

        p = Problem()
        opk = np.radians([[5.0, -8.0, 30.0], [0.5, 0.2, -0.3], [1.0, 2.0, 178.0]])
        centre = np.array([[10.0, -4.0, 30.0], [12.0, -4.0, 30.0], [14.0, -4.0, 30.0]])
        names = ["I1", "I2", "I3"]
        for n, a, c in zip(names, opk, centre):
            off = pose_from_opk(*(a + np.radians([2.0, -3.0, 4.0])), c + [0.03, -0.02, 0.01])
            p.add_pose(n, pose_parameters(dict(zip(("x", "y", "z", "rx", "ry", "rz"), off))))
        if rotations:
            return p, p.add_family(PoseRotationPriors(names, opk, [1e-3, 1e-3, 2e-3]))
        return p, p.add_family(PoseCentrePriors(names, centre, [0.01, 0.01, 0.02]))
    return make


SAMPLES = {
    "free-camera images": free_camera_images,
    "pose priors: centres": _pose_priors(False), "pose priors: rotations": _pose_priors(True),
    "projection": projection_plain, "projection, correlated pixels": projection_correlated_pixels,
    "projection, encoder noise propagated": projection_reading_noise,
    "projection, encoder readings as variables": projection_reading_variables,
    **{f"projection, {d} lens": _projection(d) for d in ("image_radial", "rational", "fisheye", "photogrammetric")},
    "projection, two cameras on one station": two_cameras_on_one_station, "reading priors": reading_priors,
    "sighting": sighting, "distance": distance, "parameter priors": parameter_priors, "point priors": point_priors,
    "collimator": collimator, "inner constraints": inner_constraints, "joint parameter prior": joint_parameter_prior,
    "scaled": scaled, "document 000 residuals": doc000_residuals, "document 002 reprojection": doc002_reprojection,
    **{f"geodetic {i}": _geodetic(make) for i, make in enumerate(GEODETIC)},
}
ABSTRACT = {FactorFamily, NamedFamily, PixelFamily, G.GeodeticFamily, G._TwoPoint, _PosePriors}


def _all_family_classes() -> set[type]:
    for mod in pkgutil.walk_packages(theograph.__path__, "theograph."):
        if ".cli" in mod.name:
            continue
        importlib.import_module(mod.name)
    out, todo = set(), [FactorFamily]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub not in out:
                out.add(sub)
                todo.append(sub)
    return out - ABSTRACT


@pytest.mark.parametrize("name", list(SAMPLES))
def test_family_protocol_and_jacobians(name):
    problem, family = SAMPLES[name]()
    check_family(family, problem).assert_ok()


def test_every_family_has_a_sample():
    covered = {type(SAMPLES[name]()[1]) for name in SAMPLES}
    missing = sorted(c.__module__ + "." + c.__qualname__ for c in _all_family_classes() - covered)
    assert not missing, f"factor families without a sample in tests/test_family_protocol.py: {missing}"


def test_the_check_catches_a_wrong_jacobian_and_undeclared_state_dependence():
    problem, family = sighting()

    class Wrong(SightingFactors):
        def evaluate(self, problem, jacobians=True):
            lin = super().evaluate(problem, jacobians)
            if jacobians:
                lin.slots[0] = (lin.slots[0][0], lin.slots[0][1] * 1.001)
            return lin

    wrong = Wrong.__new__(Wrong)
    wrong.__dict__.update(family.__dict__)
    report = check_family(wrong, problem)
    assert not report.ok and report.worst[1] > 1e-4

    class Undeclared(SightingFactors):
        reweighted = False

        def whitening(self, problem):
            return self.whitening_at(problem)

    und = Undeclared.__new__(Undeclared)
    und.__dict__.update(family.__dict__)
    report = check_family(und, problem)
    assert not report.ok and any("not 'reweighted'" in p for p in report.problems), report.text()
