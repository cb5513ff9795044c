"""A field-like network after document 000, section 5.2: three theodolite-cameras calibrated on surveyed
markers, then intersection of three check points seen by two of them.  Run:
``python examples/quasi_concentric_network.py``.

Set-up (simulated; the numbers are the document's where it gives them):

- World: the document's W (origin at the centre of the field on the ground, X horizontal towards the field,
  Y up, Z to the right); internally theograph's ENU via :mod:`theograph.documents.doc000.conversions`
  (X_W north, Y_W up, Z_W east).
- Three stations at the document's plan positions (X, Z) = left (-37.0619, -47.3143), middle (-110.0070,
  0.0087), right (-36.9063, 47.2215), about 1 m high, with the focal lengths, k and mount angles of its
  Table 1 as the truth; 1280 x 1024 px cameras; each camera's projection centre 2-5 cm off the rotation
  centre (quasi-concentric: the document's model cannot represent that; ours estimates it under a 5 cm
  prior).
- A 40 m x 40 m x 70 m volume with 20 control markers (4 on the ground, 16 on four tower columns up to 70 m)
  surveyed from one total station (1", 1 mm + 1 ppm): every marker has its own 3x3 covariance, and its
  given coordinates are drawn from it.  The stations' rough positions are "measured" to 5 cm.
- Each station images every marker at five places in the frame (two radii); image noise 0.2 px, encoder noise 2".
- The three check points of Table 2 (true coordinates as printed), imaged by the middle and right cameras.

Steps:

1. Calibration of each station (Table 1): the rigorous model (station, camera, eccentricity under a prior,
   markers as points under their survey covariance, readings as observations), and the document's method
   on the same data for comparison.
2. Intersection of the check points (Table 2).  There is no ``theograph.intersection`` module yet, so the
   intersection is a second solve: the calibrated stations and cameras held fixed, the check points as
   variables, the image noise and the encoder noise of the check-point images propagated; the calibration's
   own uncertainty is *not* propagated in that solve.  A third solve adjusts everything together (all three
   stations, the markers and the check points in one graph), whose check-point covariance includes the
   calibration and survey uncertainty: that is the predicted 3-D sigma to compare with the error.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.priors import PointPriors, ReadingPriors
from theograph.factors.projection import ProjectionFactors

from theograph.documents.doc000.baseline import Doc000Observations, Doc000Params, calibrate_doc000
from theograph.documents.doc000.conversions import (
    doc000_covariance_from_parameters,
    doc000_covariance_from_world,
    doc000_from_parameters,
    doc000_points_from_world,
    doc000_points_to_world,
    doc000_readings_from_model,
    doc000_to_parameters,
)
from theograph.graph import Problem
from theograph.model import camera_pose, project, readings_for_pixel
from theograph.model.parameters import THEODOLITE_CAMERA_PARAMETERS, ParameterSet, camera_specs
from theograph.rotations import direction_from_angles
from theograph.solver import SolverSettings, solve
from theograph.units import arcsec_from_rad, mm_from_m, rad_from_arcsec

WIDTH, HEIGHT = 1280, 1024
PRINCIPAL_POINT = np.array([WIDTH / 2.0, HEIGHT / 2.0])
IMAGE_SIGMA_PX = 0.2
ENCODER_SIGMA_ARCSEC = 2.0
ECC_PRIOR_M = 0.05
CENTRE_ROUGH_M = 0.05

# Table 1 of the document (f [px], k, alpha, beta, gamma, rho [arcsec], O_C [m] in W) as the truth.
TABLE1 = {
    "left": (13706.9082, 0.4587, (-2582.15, 183.99, -1338.51, 573.86), (-37.06689, 0.98329, -47.29873)),
    "middle": (28016.8144, 0.3326, (-1678.65, -1229.34, -325.53, 1046.85), (-110.03084, 0.96541, -0.00106)),
    "right": (13607.0127, 0.4963, (-1178.62, -573.44, 262.41, -557.35), (-36.91705, 0.95576, 47.20161)),
}
# Projection centre off the rotation centre, telescope frame (right, down, forward) [m].
ECCENTRICITY = {"left": (0.03, -0.02, 0.04), "middle": (-0.02, -0.03, 0.05), "right": (0.025, 0.02, 0.03)}
# Nominal focal lengths from the lenses (400 mm and 200 mm at 14 um pixels): the initial values.
F_NOMINAL = {"left": 200e-3 / 14e-6, "middle": 400e-3 / 14e-6, "right": 200e-3 / 14e-6}
# Table 2 of the document: the check points' true coordinates in W [m].
CHECK_TRUE_W = np.array([[13.0675, 80.7361, -1.7506], [12.9063, 92.5776, -5.8544], [12.3142, 92.5907, 5.8313]])
CHECK_STATIONS = ("middle", "right")
TOTAL_STATION_W = np.array([-60.0, 1.6, 25.0])
# Two radii (and the centre): with one radius only f and k could not be told apart (docs/method-000.md 4.8).
PLACEMENTS_PX = np.array([[0.0, 0.0], [-420.0, -330.0], [420.0, 330.0], [-210.0, 165.0], [210.0, -165.0]])


def markers_w() -> np.ndarray:
    """20 markers in W [m]: ground corners of the 40 m x 40 m field and four tower columns up to 70 m."""
    ground = [(x, 0.0, z) for x in (-20.0, 20.0) for z in (-20.0, 20.0)]
    columns = [(x, y, z) for y in (15.0, 35.0, 55.0, 70.0) for x in (-8.0, 8.0) for z in (-8.0, 8.0)]
    return np.array(ground + columns)


def total_station_survey(points_enu, station_enu, rng, sigma_angle_arcsec=1.0, sigma_dist_m=1e-3, ppm=1.0):
    """Polar survey from one total station: given coordinates (M, 3) drawn from, and covariance (M, 3, 3) of,
    each point [m, ENU].  Distance sigma 1 mm + 1 ppm, angles 1"."""
    d = points_enu - station_enu
    r = np.linalg.norm(d, axis=1)
    az = np.arctan2(d[:, 0], d[:, 1])
    el = np.arcsin(d[:, 2] / r)
    u = direction_from_angles(az, el)
    du_daz = np.stack([np.cos(az) * np.cos(el), -np.sin(az) * np.cos(el), np.zeros_like(az)], axis=1)
    du_del = np.stack([-np.sin(az) * np.sin(el), -np.cos(az) * np.sin(el), np.cos(el)], axis=1)
    J = np.stack([u, r[:, None] * du_daz, r[:, None] * du_del], axis=2)  # d p / d (r, az, el)
    s_ang = float(rad_from_arcsec(sigma_angle_arcsec))
    sig = np.stack([sigma_dist_m + ppm * 1e-6 * r, np.full_like(r, s_ang), np.full_like(r, s_ang)], axis=1)
    cov = J @ (sig[:, :, None] ** 2 * np.eye(3)) @ np.swapaxes(J, 1, 2)
    noise = np.einsum("mij,mj->mi", np.linalg.cholesky(cov), rng.standard_normal(points_enu.shape))
    return points_enu + noise, cov


def truth_parameters(name):
    f, k, ang, o_c = TABLE1[name]
    p = Doc000Params(f, k, *rad_from_arcsec(np.array(ang)), np.array(o_c))
    st, cam = doc000_to_parameters(p, PRINCIPAL_POINT)
    for comp, v in zip(("ecc_x", "ecc_y", "ecc_z"), ECCENTRICITY[name]):
        st[comp] = v
    return st, cam


def image(st, cam, points_enu, targets, rng):
    """Readings (true, given) and pixels (true, observed) that put ``points_enu`` (N, 3) at ``targets``."""
    n = points_enu.shape[0]
    S, M, C = np.tile(st.values[:15], (n, 1)), np.tile(st.values[15:], (n, 1)), np.tile(cam.values, (n, 1))
    a, e = readings_for_pixel(S, M, C, points_enu, targets, "image_radial", iterations=30, tol_px=1e-10)
    uv = project(S, M, C, a, e, points_enu, "image_radial", jacobians=False).uv
    s_enc = float(rad_from_arcsec(ENCODER_SIGMA_ARCSEC))
    return (a, e, a + s_enc * rng.standard_normal(n), e + s_enc * rng.standard_normal(n), uv,
            uv + IMAGE_SIGMA_PX * rng.standard_normal((n, 2)))


def simulate(seed: int = 7) -> dict:
    """The whole data set (ENU world): markers (true, given, covariance), per station the truth, the rough
    position and the marker and check-point images."""
    rng = np.random.default_rng(seed)
    m_true = doc000_points_to_world(markers_w())
    m_given, m_cov = total_station_survey(m_true, doc000_points_to_world(TOTAL_STATION_W), rng)
    check = doc000_points_to_world(CHECK_TRUE_W)
    stations = {}
    for name in TABLE1:
        st, cam = truth_parameters(name)
        idx = np.repeat(np.arange(m_true.shape[0]), len(PLACEMENTS_PX))
        targets = PRINCIPAL_POINT + np.tile(PLACEMENTS_PX, (m_true.shape[0], 1))
        a, e, a_obs, e_obs, uv, uv_obs = image(st, cam, m_true[idx], targets, rng)
        data = {"truth": (st, cam), "marker_index": idx, "a": a_obs, "e": e_obs, "uv": uv_obs,
                "rough_position": st.values[:3] + CENTRE_ROUGH_M * rng.standard_normal(3)}
        if name in CHECK_STATIONS:
            _, _, ca, ce, _, cuv = image(st, cam, check, np.tile(PRINCIPAL_POINT, (3, 1)), rng)
            data["check"] = {"a": ca, "e": ce, "uv": cuv}
        stations[name] = data
    return {"markers_true": m_true, "markers_given": m_given, "markers_cov": m_cov, "check_true": check,
            "stations": stations}


def doc_observations(data, sim):
    """The document's inputs for one station (its frame W)."""
    pts = doc000_points_from_world(sim["markers_given"][data["marker_index"]])
    a, e = doc000_readings_from_model(data["a"], data["e"])
    return Doc000Observations(pts, data["uv"], a, e, PRINCIPAL_POINT)


def add_station(problem, name, data, sim, init: Doc000Params, marker_names, prefix=""):
    """Station, camera, readings and image factors of one station; markers must exist in ``problem``."""
    st, cam = doc000_to_parameters(init, PRINCIPAL_POINT)
    for comp in ("ecc_x", "ecc_y", "ecc_z"):
        st.prior(comp, 0.0, ECC_PRIOR_M)
    problem.add_theodolite_camera(f"{prefix}S_{name}", f"{prefix}C_{name}", st, cam, "image_radial")
    readings = [f"{prefix}R_{name}_{i}" for i in range(len(data["a"]))]
    for r, a, e in zip(readings, data["a"], data["e"]):
        problem.add_readings(r, a, e)
    problem.add_family(ReadingPriors(readings, data["a"], data["e"], rad_from_arcsec(ENCODER_SIGMA_ARCSEC),
                                     name=f"encoder {name}"))
    problem.add_family(ProjectionFactors(f"{prefix}S_{name}", f"{prefix}C_{name}",
                                         [marker_names[j] for j in data["marker_index"]], data["a"], data["e"],
                                         data["uv"], IMAGE_SIGMA_PX, readings=readings, name=f"images {name}"))


def add_markers(problem, sim):
    names = [f"M{i:02d}" for i in range(sim["markers_given"].shape[0])]
    problem.add_points(names, sim["markers_given"])
    problem.add_family(PointPriors(names, sim["markers_given"], cov_m2=sim["markers_cov"], name="survey"))
    return names


def rays_midpoint(stations, check_index):
    """Initial check-point coordinates (ENU) from two rays (pinhole, no distortion): the midpoint of their
    closest approach."""
    origins, dirs = [], []
    for st, cam, a, e, uv in stations:
        R, p = camera_pose(st[None, :15], st[None, 15:], np.array([a]), np.array([e]))
        f, cx, cy = cam[0], cam[2], cam[3]
        d = R[0] @ np.array([(uv[0] - cx) / f, (uv[1] - cy) / f, 1.0])
        origins.append(p[0])
        dirs.append(d / np.linalg.norm(d))
    (p1, d1), (p2, d2) = zip(origins, dirs)
    A = np.array([[d1 @ d1, -d1 @ d2], [d1 @ d2, -d2 @ d2]])
    t = np.linalg.solve(A, np.array([(p2 - p1) @ d1, (p2 - p1) @ d2]))
    return 0.5 * (p1 + t[0] * d1 + p2 + t[1] * d2)


def table1_row(params: Doc000Params, sigma9, rms_arcsec):
    row = {"f_px": params.f, "k": params.k}
    for n in ("alpha", "beta", "gamma", "rho"):
        row[f"{n}_arcsec"] = float(arcsec_from_rad(getattr(params, n)))
    row.update({f"o_c{a}_m": float(v) for a, v in zip("xyz", params.o_c)})
    row["theta_x_arcsec"], row["theta_y_arcsec"] = (float(v) for v in rms_arcsec)
    if sigma9 is not None:
        row["sigma"] = dict(zip(("f_px", "k", "alpha_arcsec", "beta_arcsec", "gamma_arcsec", "rho_arcsec",
                                 "o_cx_m", "o_cy_m", "o_cz_m"),
                                np.sqrt(np.diag(sigma9)) * np.array([1, 1] + [float(arcsec_from_rad(1))] * 4
                                                                    + [1, 1, 1])))
    return row


def main(seed: int = 7, verbose: bool = True) -> dict:
    """Simulate, calibrate, intersect; returns ``table1`` {camera: {rigorous, document, truth rows,
    eccentricity_m, sigma0, converged}}, ``table2`` (one row per check point: true and intersected
    coordinates in W [m], error and predicted 3-D sigma [mm], for the fixed-station intersection and the
    joint adjustment) and the calibration ``results`` (SolveResult per camera)."""
    sim = simulate(seed)
    table1, calibrated, results, initial = {}, {}, {}, {}
    for name, data in sim["stations"].items():
        st_true, cam_true = data["truth"]
        o_c_rough = doc000_points_from_world(data["rough_position"])
        obs = doc_observations(data, sim)
        doc = calibrate_doc000(obs, o_c_rough, F_NOMINAL[name])
        initial[name] = doc.initial
        # The rigorous calibration starts from the document's linear initial values.
        problem = Problem()
        names = add_markers(problem, sim)
        add_station(problem, name, data, sim, doc.initial, names)
        res = solve(problem, SolverSettings(covariance="parameters"))
        s_name, m_name, c_name = f"S_{name}", f"S_{name}/C_{name}", f"C_{name}"
        st = np.concatenate([problem.value(s_name), problem.value(m_name)])
        cam = problem.value(c_name)
        est, _ = doc000_from_parameters(st, cam, approximate=True)
        labels = [l for v in (s_name, m_name) for l in problem[v].estimated_labels() if ".ecc_" not in l]
        conv = [l.rpartition(".")[2] for l in labels] + ["camera." + l.rpartition(".")[2]
                                                        for l in problem[c_name].estimated_labels()]
        lab_all, cov_all = res.joint_covariance([s_name, m_name, c_name])
        keep = [lab_all.index(l) for l in labels + list(problem[f"C_{name}"].estimated_labels())]
        cov9 = doc000_covariance_from_parameters(st, cam, conv, cov_all[np.ix_(keep, keep)])
        # Eq (33) as the document computes it: measured readings and surveyed markers (so the encoder and
        # survey noise are in it), and the image residuals of the adjustment alone.
        n = len(data["a"])
        uv = project(np.tile(st[:15], (n, 1)), np.tile(st[15:], (n, 1)), np.tile(cam, (n, 1)), data["a"], data["e"],
                     sim["markers_given"][data["marker_index"]], "image_radial", jacobians=False).uv
        theta = arcsec_from_rad(np.arctan((uv - data["uv"]) / cam[0]))
        ang = res.family(f"images {name}").angular_arcsec
        truth9, _ = doc000_from_parameters(st_true, cam_true, approximate=True)
        row = table1_row(est, cov9, np.sqrt(np.mean(theta**2, axis=0)))
        row["theta_image_x_arcsec"], row["theta_image_y_arcsec"] = (float(v) for v in np.sqrt(np.mean(ang**2, 0)))
        table1[name] = {
            "rigorous": row,
            "document": table1_row(doc.params, doc.refinement.covariance,
                                   (doc.reproj_rms_x_arcsec, doc.reproj_rms_y_arcsec)),
            "truth": table1_row(truth9, None, (np.nan, np.nan)),
            "eccentricity_m": {"estimate": [res.estimate(f"{m_name}.ecc_{a}") for a in "xyz"],
                               "sigma": [res.sigma(f"{m_name}.ecc_{a}") for a in "xyz"],
                               "truth": list(ECCENTRICITY[name])},
            "sigma0": res.sigma0, "converged": res.converged,
        }
        calibrated[name] = (st.copy(), cam.copy())
        results[name] = res

    # Intersection with the calibrated stations held fixed (second solve).
    table2 = intersect_fixed(sim, calibrated)
    joint = adjust_jointly(sim, initial)
    for row, (xyz, sig) in zip(table2, joint):
        row["joint_xyz_w"] = xyz
        row["joint_error_mm"] = float(mm_from_m(np.linalg.norm(np.array(xyz) - np.array(row["true_xyz_w"]))))
        row["joint_sigma3d_mm"] = sig
    if verbose:
        print_tables(table1, table2)
    return {"table1": table1, "table2": table2, "results": results}


def intersect_fixed(sim, calibrated):
    """Check points by intersection with the calibrated stations and cameras held fixed; one row per point
    (coordinates in W [m], error and predicted 3-D sigma [mm], sigma per W axis [mm])."""
    problem = Problem()
    for name in CHECK_STATIONS:
        st, cam = calibrated[name]
        stp = ParameterSet(THEODOLITE_CAMERA_PARAMETERS, st)
        camp = ParameterSet(camera_specs("image_radial"), cam)
        problem.add_theodolite_camera(f"S_{name}", f"C_{name}", stp.fix(*stp.names), camp.fix(*camp.names))
    checks = [f"Q{i + 1}" for i in range(3)]
    for i, q in enumerate(checks):
        rays = [(calibrated[n][0], calibrated[n][1], sim["stations"][n]["check"]["a"][i],
                 sim["stations"][n]["check"]["e"][i], sim["stations"][n]["check"]["uv"][i]) for n in CHECK_STATIONS]
        problem.add_point(q, rays_midpoint(rays, i))
    for name in CHECK_STATIONS:
        c = sim["stations"][name]["check"]
        problem.add_family(ProjectionFactors(
            f"S_{name}", f"C_{name}", checks, c["a"], c["e"], c["uv"], IMAGE_SIGMA_PX,
            reading_sigma_rad=rad_from_arcsec(ENCODER_SIGMA_ARCSEC), name=f"check {name}"))
    res = solve(problem, SolverSettings())
    rows = []
    for i, q in enumerate(checks):
        xyz = problem.value(q)
        _, cov = res.covariance(q)
        cov_w = doc000_covariance_from_world(cov)
        rows.append({"point": i + 1, "true_xyz_w": CHECK_TRUE_W[i].tolist(),
                     "intersected_xyz_w": doc000_points_from_world(xyz).tolist(),
                     "error_mm": float(mm_from_m(np.linalg.norm(xyz - sim["check_true"][i]))),
                     "sigma3d_mm": float(mm_from_m(np.sqrt(np.trace(cov)))),
                     "sigma_xyz_w_mm": mm_from_m(np.sqrt(np.diag(cov_w))).tolist()})
    return rows


def adjust_jointly(sim, inits):
    """All three stations, the markers and the check points in one graph; returns per check point its
    (xyz in W, predicted 3-D sigma [mm])."""
    problem = Problem()
    names = add_markers(problem, sim)
    for name, data in sim["stations"].items():
        add_station(problem, name, data, sim, inits[name], names)
    checks = [f"Q{i + 1}" for i in range(3)]
    # Start the check points from the document-initialised stations' rays.
    for i, q in enumerate(checks):
        rays = []
        for n in CHECK_STATIONS:
            st, cam = doc000_to_parameters(inits[n], PRINCIPAL_POINT)
            c = sim["stations"][n]["check"]
            rays.append((st.values, cam.values, c["a"][i], c["e"][i], c["uv"][i]))
        problem.add_point(q, rays_midpoint(rays, i))
    for name in CHECK_STATIONS:
        c = sim["stations"][name]["check"]
        readings = [f"RQ_{name}_{i}" for i in range(3)]
        for r, a, e in zip(readings, c["a"], c["e"]):
            problem.add_readings(r, a, e)
        problem.add_family(ReadingPriors(readings, c["a"], c["e"], rad_from_arcsec(ENCODER_SIGMA_ARCSEC),
                                         name=f"check encoder {name}"))
        problem.add_family(ProjectionFactors(f"S_{name}", f"C_{name}", checks, c["a"], c["e"], c["uv"],
                                             IMAGE_SIGMA_PX, readings=readings, name=f"check {name}"))
    res = solve(problem, SolverSettings())
    out = []
    for q in checks:
        _, cov = res.covariance(q)
        out.append((doc000_points_from_world(problem.value(q)).tolist(), float(mm_from_m(np.sqrt(np.trace(cov))))))
    return out


def print_tables(table1, table2):
    print("Table 1 - calibration: rigorous model ± its sigma [document's method]; truth below.  theta: eq (33)\n"
          "RMS with the measured readings and surveyed markers (the rigorous model's image residuals alone in\n"
          "parentheses)")
    keys = [("f_px", "f/px", "{:.2f}"), ("k", "k", "{:.4f}"), ("alpha_arcsec", "alpha/\"", "{:.2f}"),
            ("beta_arcsec", "beta/\"", "{:.2f}"), ("gamma_arcsec", "gamma/\"", "{:.2f}"),
            ("rho_arcsec", "rho/\"", "{:.2f}"), ("o_cx_m", "O_cx/m", "{:.5f}"), ("o_cy_m", "O_cy/m", "{:.5f}"),
            ("o_cz_m", "O_cz/m", "{:.5f}"), ("theta_x_arcsec", "theta_x/\"", "{:.2f}"),
            ("theta_y_arcsec", "theta_y/\"", "{:.2f}")]
    image_only = {"theta_x_arcsec": "theta_image_x_arcsec", "theta_y_arcsec": "theta_image_y_arcsec"}
    print(f"{'parameter':<11}" + "".join(f"{n + ' camera':>36}" for n in table1))
    for key, label, fmt in keys:
        cells = []
        for t in table1.values():
            r, d = t["rigorous"], t["document"]
            s = r.get("sigma", {}).get(key)
            cell = fmt.format(r[key]) + (f" ±{fmt.format(s)}" if s is not None else "") + f" [{fmt.format(d[key])}]"
            if key in image_only:
                cell = f"({fmt.format(r[image_only[key]])}) " + cell
            cells.append(f"{cell:>36}")
        print(f"{label:<11}" + "".join(cells))
        if not key.startswith("theta"):
            print(f"{'  truth':<11}" + "".join(f"{fmt.format(t['truth'][key]):>36}" for t in table1.values()))
    print("\nTable 2 - intersection of the check points (middle and right cameras), W [m]")
    print(f"{'point':<6}{'true':>30}{'intersected':>30}{'error/mm':>10}{'sigma3d/mm':>11}"
          f"{'joint err/mm':>13}{'joint sigma/mm':>15}")
    for r in table2:
        t = " ".join(f"{v:.4f}" for v in r["true_xyz_w"])
        m = " ".join(f"{v:.4f}" for v in r["intersected_xyz_w"])
        print(f"{r['point']:<6}{t:>30}{m:>30}{r['error_mm']:>10.2f}{r['sigma3d_mm']:>11.2f}"
              f"{r['joint_error_mm']:>13.2f}{r['joint_sigma3d_mm']:>15.2f}")


if __name__ == "__main__":
    main()
