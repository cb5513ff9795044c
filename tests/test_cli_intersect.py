"""``theograph intersect``: target-epochs from a project and a calibration file, checked against the
solve-based route (GTSAM, stations held fixed), exact synthetic trajectories, numerical differentiation
of the propagated calibration covariance, and its errors (file, line, field; exit codes)."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from theograph.cli import main
from theograph.units import deg_from_rad


# ----------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo project, simulated and calibrated through the command line."""
    d = tmp_path_factory.mktemp("ixdemo")
    assert main(["simulate", "demo", "--out", str(d / "sim"), "-q"]) == 0
    assert main(["calibrate", str(d / "sim" / "project.toml"), "--out", str(d / "cal"), "-q"]) == 0
    return d / "sim" / "project.toml", d / "cal" / "calibration.json"


def _run(capsys, *argv):
    capsys.readouterr()  # drop what fixtures printed
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _json(capsys, *argv):
    code, out, err = _run(capsys, *argv, "--json", "-q")
    return code, json.loads(out), err


def _csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(line for line in f if not line.startswith("#")))


def _copy_project(project: Path, dest: Path, extra_toml: str = "", files: dict | None = None) -> Path:
    shutil.copytree(project.parent, dest)
    p = dest / "project.toml"
    p.write_text(p.read_text() + extra_toml)
    for name, text in (files or {}).items():
        (dest / name).write_text(text)
    return p


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.startswith("theograph: error:")]
    assert len(lines) == 1, err
    return lines[0]


# ----------------------------------------------------------------------------------- good runs
def test_neglect_matches_the_solve_route_and_writes_the_files(demo, capsys, tmp_path):
    from theograph.project import build_problem, load_project
    from theograph.results import load_calibration, read_result
    from theograph.solver import SolverSettings, solve

    project, cal = demo
    out = tmp_path / "ix"
    code, s, _ = _json(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(out),
                       "--calibration-uncertainty", "neglect")
    assert code == 0 and s["ok"] and s["calibration"]["uncertainty"] == "neglect"
    assert len(s["target_epochs"]) == 8 and s["unresolved"] == []
    # independent: the general solver on the project's intersection problem with the stations fixed
    built = build_problem(load_project(project), "intersection", load_calibration(cal))
    res = solve(built.problem, SolverSettings(relative_tolerance=1e-14))
    data = read_result(out / "intersection.json")
    assert data["project"]["role"] == "intersection" and set(data["points"]) == set(built.tie_points)
    for n in built.tie_points:
        assert np.allclose(data["points"][n]["xyz_m"], res.problem.value(n), atol=1e-7)
        C = res.marginals[n]
        assert np.allclose(data["points"][n]["cov_m2"], C, rtol=0, atol=1e-5 * np.max(np.abs(C)))
        assert s["target_epochs"][n]["stations"] == sorted(s["target_epochs"][n]["stations"])
    ix = data["intersection"]
    assert ix["schema"] == "theograph.intersection/1"
    assert ix["statistics"]["chi2"] == pytest.approx(2 * res.cost, rel=1e-6)
    assert ix["statistics"]["dof"] == res.dof
    # the residuals (from theograph.model.project) whiten to each target-epoch's chi2
    (fam,) = data["residuals"]
    w = np.square(np.asarray(fam["whitened"])).sum(axis=1)
    for t in ix["targets"]:
        mine = [i for i, te in enumerate(fam["target_epoch"]) if te == t["name"]]
        assert len(mine) == t["n_obs"] and w[mine].sum() == pytest.approx(t["chi2"], rel=1e-6, abs=1e-9)
    rows = _csv(out / "intersection.csv")
    assert [r["name"] for r in rows] == [t["name"] for t in ix["targets"]]
    for r, t in zip(rows, ix["targets"]):
        assert float(r["sigma_x_m"]) == pytest.approx(math.sqrt(t["cov_m2"][0][0]), rel=1e-12)
        assert 116.39 < float(r["x_crs"]) < 116.392 and 39.90 < float(r["y_crs"]) < 39.91  # EPSG:4326 lon/lat
    assert len(_csv(out / "intersection_residuals.csv")) == 19


def test_propagate_from_the_file_equals_the_joint_covariance_of_the_solve(demo, capsys, tmp_path):
    from theograph.project import load_project
    from theograph.project.intersection import intersect_project
    from theograph.project.run import solve_project

    project, cal = demo
    code, s, err = _json(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path))
    assert code == 0 and s["calibration"]["uncertainty"] == "propagate"
    assert "joint_covariance section" in s["calibration"]["covariance"]
    # without that section the joint covariance is rebuilt from the project, with the same result
    data = json.loads(Path(cal).read_text())
    data.pop("joint_covariance")
    (tmp_path / "nojoint.json").write_text(json.dumps(data))
    code, r, err = _json(capsys, "intersect", str(project), "--calibration", str(tmp_path / "nojoint.json"),
                         "--out", str(tmp_path / "r"))
    assert code == 0 and "re-linearised" in r["calibration"]["covariance"]
    rebuilt = json.loads((tmp_path / "r" / "intersection.json").read_text())["intersection"]["targets"]
    data = json.loads((tmp_path / "intersection.json").read_text())
    p = load_project(project)
    solved = solve_project(p, "calibration")
    ref = intersect_project(p, solved, uncertainty="propagate")
    assert ref.covariance_kind.startswith("joint, from the calibration's solve")
    for i, t in enumerate(data["intersection"]["targets"]):
        assert t["name"] == ref.names[i]
        C, Cm, Cc = (np.asarray(t[k]) for k in ("cov_m2", "cov_measurement_m2", "cov_calibration_m2"))
        assert np.allclose(C, Cm + Cc, rtol=1e-12, atol=0)
        assert np.allclose(Cc, ref.cov_calibration[i], rtol=1e-5, atol=1e-4 * np.max(np.abs(Cc)))
        assert np.allclose(C, ref.cov[i], rtol=1e-6, atol=1e-12)
        assert np.all(np.diag(Cc) > 0)
        assert np.allclose(np.asarray(rebuilt[i]["cov_m2"]), C, rtol=1e-5, atol=1e-12)
    # the per-variable blocks alone (cross-covariances dropped) give other, here much larger, sigmas
    code, b, _ = _json(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path / "b"),
                       "--calibration-covariance", "blocks")
    assert code == 0 and "per-variable blocks" in b["calibration"]["covariance"]
    ratio = [b["target_epochs"][n]["sigma_m"][0] / s["target_epochs"][n]["sigma_m"][0] for n in s["target_epochs"]]
    assert min(ratio) > 2.0


def test_text_output(demo, capsys, tmp_path):
    project, cal = demo
    code, out, err = _run(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path))
    assert code == 0
    assert "Intersection of 8 target-epoch(s)" in out and "measurement only" in out and "T8" in out
    assert f"wrote: {tmp_path / 'intersection.json'}" in out
    assert "grouping 19 observations into target-epochs" in err  # progress on stderr
    assert main(["intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path), "-q"]) == 0
    assert capsys.readouterr().err == ""


# ----------------------------------------------------------------------------------- epochs
def _calibrated(cal_path):
    from theograph.results import load_calibration

    c = load_calibration(cal_path)
    return c, {s: c.station_cameras(s)[0] for s in c.stations}


def _image_rows(cal, sc, station, image, point, p_world, uv, face="left"):
    from theograph.model import readings_for_pixel

    S = cal.stations[station].values[None]
    M = cal.mounts[f"{station}/{sc[station]}"][2].values[None]
    C = cal.cameras[sc[station]].values[None]
    a, e = readings_for_pixel(S, M, C, np.asarray(p_world, float)[None], np.asarray(uv, float)[None],
                              cal.distortion[sc[station]])
    if face == "right":
        a, e = readings_for_pixel(S, M, C, np.asarray(p_world, float)[None], np.asarray(uv, float)[None],
                                  cal.distortion[sc[station]], a0=a + math.pi, e0=math.pi - e)
    return (f"{station},{image},{point},{float(deg_from_rad(a[0]) % 360)!r},{float(deg_from_rad(e[0]))!r},"
            f"{uv[0]!r},{uv[1]!r},0.3,{face}")


TRAJECTORY = np.array([[-2.0 + 0.8 * k, 1.0 - 0.5 * k, 3.0 + 0.2 * k] for k in range(5)])


@pytest.fixture(scope="module")
def moving(demo, tmp_path_factory):
    """The demo project plus a drone D imaged at five epochs (image names S1@0000 ...), exactly (no noise)
    at the calibration's stations; S1 images it in both faces; epoch 0005 is seen by S2 only."""
    project, cal_path = demo
    cal, sc = _calibrated(cal_path)
    rows = ["station,image,point,a_deg,e_deg,u_px,v_px,sigma_px,face"]
    for k, p in enumerate(TRAJECTORY):
        for j, s in enumerate(("S1", "S2", "S3")):
            rows.append(_image_rows(cal, sc, s, f"{s}@{k:04d}", "D", p, (600.0 + 20 * j + 7 * k, 480.0 - 9 * k)))
        rows.append(_image_rows(cal, sc, "S1", f"S1R@{k:04d}", "D", p, (700.0 - 5 * k, 530.0), face="right"))
    rows.append(_image_rows(cal, sc, "S2", "S2@0005", "D", TRAJECTORY[-1] + [0.5, 0, 0], (640.0, 512.0)))
    extra = ('\n[[observations]]\ntype = "image"\nfile = "drone.csv"\nrole = "intersection"\n')
    d = tmp_path_factory.mktemp("moving")
    return _copy_project(project, d / "project", extra, {"drone.csv": "\n".join(rows) + "\n"}), cal_path


def test_trajectory_epochs_from_image_names(moving, capsys, tmp_path):
    project, cal = moving
    code, s, err = _json(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path))
    assert code == 3 and not s["ok"] and s["exit_code"] == 3
    assert "1 target-epoch(s) could not be intersected: D@0005: seen only by station S2 (drone.csv line" in s["error"]
    _one_error_line(err)
    (u,) = s["unresolved"]
    assert u["name"] == "D@0005" and u["stations"] == ["S2"] and u["observations"] == ["drone.csv line 22"]
    data = json.loads((tmp_path / "intersection.json").read_text())
    recs = {t["name"]: t for t in data["intersection"]["targets"]}
    assert len(recs) == 8 + 5
    for k, p in enumerate(TRAJECTORY):
        t = recs[f"D@{k:04d}"]
        assert t["target"] == "D" and t["epoch"] == f"{k:04d}" and t["epoch_s"] == k
        assert t["stations"] == ["S1", "S2", "S3"] and t["n_obs"] == 4 and t["dof"] == 5
        assert np.allclose(t["xyz_m"], p, atol=1e-6)  # exact data: the true point
        assert t["chi2"] < 1e-8
    traj = data["trajectories"]["D"]
    assert traj["epochs_s"] == [0.0, 1.0, 2.0, 3.0, 4.0] and np.allclose(traj["xyz_m"], TRAJECTORY, atol=1e-6)
    assert data["observability"]["findings"][0]["message"].startswith("D@0005 could not be intersected")
    # --allow-unresolved: the same result, exit code 0
    code, s2, _ = _json(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path / "b"),
                        "--allow-unresolved")
    assert code == 0 and [u["name"] for u in s2["unresolved"]] == ["D@0005"]
    # --epochs none: one static target D from all epochs (a poor fit of a moving target)
    code, s3, _ = _json(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path / "c"),
                        "--epochs", "none")
    assert code == 0 and "D" in s3["target_epochs"] and s3["target_epochs"]["D"]["chi2"] > 1e3


def test_propagated_covariance_by_numerical_differentiation(moving, tmp_path):
    """cov_calibration = G Sigma G^T with G = d point / d calibration by central differences of
    re-intersections (two observation slots of S1 per epoch: both faces).  G is the Gauss-Newton
    sensitivity, exact for the noise-free drone epochs; for the noisy static targets it leaves out the
    residuals' second-order term (a few 1e-4 of the effect)."""
    from theograph.model.parameters import CAMERA_INDEX, MOUNT_INDEX, STATION_INDEX
    from theograph.project import load_project
    from theograph.project.intersection import calibration_source, intersect_project

    project, cal_path = moving
    p = load_project(project)
    ix = intersect_project(p, cal_path, uncertainty="propagate", sensitivity=True)
    cov = ix.calibration_covariance
    sd = np.sqrt(np.diag(cov.matrix))
    assert len(cov.labels) == 33
    G = np.zeros((len(ix.targets), 3, len(cov.labels)))
    for k, lab in enumerate(cov.labels):
        var, _, name = lab.rpartition(".")
        h = 1e-2 * sd[k]
        pts = []
        for sign in (1, -1):
            src = calibration_source(cal_path)
            if var in src.stations:
                src.stations[var] = src.stations[var].copy()
                src.stations[var][STATION_INDEX[name]] += sign * h
            elif var in src.mounts:
                src.mounts[var] = src.mounts[var].copy()
                src.mounts[var][MOUNT_INDEX[name]] += sign * h
            else:
                vec, dist = src.cameras[var]
                vec = vec.copy()
                vec[CAMERA_INDEX[name]] += sign * h
                src.cameras[var] = (vec, dist)
            pts.append(intersect_project(p, src, uncertainty="neglect").points)
        G[:, :, k] = (pts[0] - pts[1]) / (2 * h)
    drone = np.array([t.target == "D" for t in ix.targets])
    assert drone.sum() == 5
    effect = np.max(np.abs(G) * sd)  # m per calibration sigma
    err = np.abs(ix.sensitivity - G) * sd
    assert np.max(err[drone]) < 1e-9 * effect
    assert np.max(err[~drone]) < 1e-3 * effect
    Cc = np.einsum("tik,kl,tjl->tij", G, cov.matrix, G)
    scale = np.max(np.abs(Cc))
    # the strongly correlated calibration (orientation against principal point) cancels by ~2000 in
    # G Sigma G^T: compare against the size of the terms that cancel
    terms = np.max(np.einsum("tik,kl,tjl->tij", np.abs(G), np.abs(cov.matrix), np.abs(G)))
    assert np.allclose(ix.cov_calibration[drone], Cc[drone], rtol=0, atol=1e-8 * terms)
    assert np.allclose(ix.cov_calibration[~drone], Cc[~drone], rtol=0, atol=2e-3 * scale)
    # the joint covariance of all target-epochs carries their common calibration error
    J = ix.joint_covariance()
    i, j = np.flatnonzero(drone)[:2]
    assert np.allclose(J[3 * i:3 * i + 3, 3 * j:3 * j + 3], G[i] @ cov.matrix @ G[j].T, rtol=0, atol=1e-8 * terms)
    assert np.allclose(J[3 * i:3 * i + 3, 3 * i:3 * i + 3], ix.cov[i], rtol=1e-12)


def test_sightings_with_epochs_in_point_names(tmp_path, capsys):
    """Total stations: exact sightings of a moving point M@1..3 in both faces; the batched result equals
    the truth and the general solver's covariance; M@4 seen from TS1 only is reported."""
    from theograph.model import sight
    from theograph.project import build_problem, load_project
    from theograph.results import load_calibration
    from theograph.rotations import angles_from_direction
    from theograph.solver import SolverSettings, solve

    assert main(["simulate", "survey", "--out", str(tmp_path / "sim"), "-q"]) == 0
    project = tmp_path / "sim" / "project.toml"
    assert main(["calibrate", str(project), "--out", str(tmp_path / "cal"), "-q"]) == 0
    cal_path = tmp_path / "cal" / "calibration.json"
    cal = load_calibration(cal_path)
    truth = {f"M@{k}": np.array([10.0 + 3 * k, 15.0 - 2 * k, 4.0 + 0.5 * k]) for k in (1, 2, 3, 4)}
    rows = ["station,point,hz_deg,zenith_deg,sigma_hz_arcsec,sigma_v_arcsec,face"]
    for name, pt in truth.items():
        for s in (("TS1",) if name == "M@4" else ("TS1", "TS2")):
            st = cal.stations[s].values
            az, el = angles_from_direction(pt - st[:3])
            for face in ("left", "right"):
                a = np.array([az - st[3] + (math.pi if face == "right" else 0.0)])
                e = np.array([el if face == "left" else math.pi - el])
                for _ in range(10):  # Newton: readings whose line of sight passes through the point
                    sg = sight(st[None], a, e, pt[None])
                    d = np.linalg.solve(sg.d_read[0], sg.offset[0])
                    a, e = a - d[0], e - d[1]
                assert np.max(np.abs(sight(st[None], a, e, pt[None]).offset)) < 1e-14
                rows.append(f"{s},{name},{float(deg_from_rad(a[0]) % 360)!r},{90 - float(deg_from_rad(e[0]))!r},"
                            f"1.0,1.5,{face}")
    (tmp_path / "sim" / "moving.csv").write_text("\n".join(rows) + "\n")
    project.write_text(project.read_text() + '\n[[observations]]\ntype = "sighting"\nfile = "moving.csv"\n'
                       'role = "intersection"\n')
    code, s, err = _json(capsys, "intersect", str(project), "--calibration", str(cal_path), "--out",
                         str(tmp_path / "ix"), "--calibration-uncertainty", "neglect")
    assert code == 3 and [u["name"] for u in s["unresolved"]] == ["M@4"]
    assert "seen only by station TS1 (2 observations)" in s["unresolved"][0]["reason"]
    data = json.loads((tmp_path / "ix" / "intersection.json").read_text())
    for t in data["intersection"]["targets"]:
        assert t["target"] == "M" and t["n_obs"] == 4 and t["stations"] == ["TS1", "TS2"]
        assert np.allclose(t["xyz_m"], truth[t["name"]], atol=1e-7)
    assert data["residuals"][0]["group"] == "sighting" and data["residuals"][0]["unit"] == "rad"
    # the general solver on the same observations (M@4 left out: it cannot be located)
    rows = [r for r in rows if ",M@4," not in r]
    (tmp_path / "sim" / "moving.csv").write_text("\n".join(rows) + "\n")
    built = build_problem(load_project(project), "intersection", load_calibration(cal_path))
    res = solve(built.problem, SolverSettings(relative_tolerance=1e-14))
    for t in data["intersection"]["targets"]:
        C = res.marginals[t["name"]]
        assert np.allclose(t["cov_m2"], C, rtol=0, atol=1e-5 * np.max(np.abs(C)))


# ----------------------------------------------------------------------------------- errors
def test_missing_or_invalid_calibration_file(demo, capsys, tmp_path):
    project, cal = demo
    code, out, err = _run(capsys, "intersect", str(project), "--calibration", str(tmp_path / "nope.json"),
                          "--out", str(tmp_path / "o"))
    assert code == 2 and "nope.json" in _one_error_line(err) and "file not found" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "theograph.result/1", "stations": {}, "cameras": {}}')
    code, s, err = _json(capsys, "intersect", str(project), "--calibration", str(bad), "--out", str(tmp_path / "o"))
    assert code == 2 and s == {"ok": False, "exit_code": 2, "error": s["error"]}
    assert "bad.json, field 'points': missing or malformed section" in s["error"]
    assert not (tmp_path / "o" / "intersection.json").exists()


def test_calibration_without_a_station_or_covariance(demo, capsys, tmp_path):
    project, cal = demo
    data = json.loads(Path(cal).read_text())
    del data["stations"]["S3"]
    (tmp_path / "no_s3.json").write_text(json.dumps(data))
    code, out, err = _run(capsys, "intersect", str(project), "--calibration", str(tmp_path / "no_s3.json"),
                          "--out", str(tmp_path / "o"))
    line = _one_error_line(err)
    assert code == 2 and "station 'S3' (used in the intersection files) is not in the calibration" in line
    data = json.loads(Path(cal).read_text())
    data["covariance"] = {}
    data.pop("joint_covariance", None)
    data["project"].pop("file")
    (tmp_path / "nocov.json").write_text(json.dumps(data))
    code, out, err = _run(capsys, "intersect", str(project), "--calibration", str(tmp_path / "nocov.json"),
                          "--out", str(tmp_path / "o"), "--calibration-covariance", "blocks")
    assert code == 2 and "holds no covariance of the stations' parameters" in _one_error_line(err)
    code, out, err = _run(capsys, "intersect", str(project), "--calibration", str(tmp_path / "nocov.json"),
                          "--out", str(tmp_path / "o"))
    assert code == 2 and "names no project file (project.file)" in _one_error_line(err)
    # neglecting the calibration's uncertainty needs no covariance
    assert main(["intersect", str(project), "--calibration", str(tmp_path / "nocov.json"), "--out",
                 str(tmp_path / "o"), "--calibration-uncertainty", "neglect", "-q"]) == 0
    capsys.readouterr()


def test_changed_observations_are_detected_when_rebuilding_the_covariance(demo, capsys, tmp_path):
    project, cal = demo
    p = _copy_project(project, tmp_path / "proj")
    lines = (p.parent / "images.csv").read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln and not ln.startswith(("#", "station")))
    cells = lines[i].split(",")
    cells[5] = repr(float(cells[5]) + 1.0)  # one pixel moved by 1 px
    lines[i] = ",".join(cells)
    (p.parent / "images.csv").write_text("\n".join(lines) + "\n")
    data = json.loads(Path(cal).read_text())
    data["project"]["file"] = str(p)
    data.pop("joint_covariance")  # so that the covariance is rebuilt from the (changed) project
    (tmp_path / "cal.json").write_text(json.dumps(data))
    code, out, err = _run(capsys, "intersect", str(p), "--calibration", str(tmp_path / "cal.json"), "--out",
                          str(tmp_path / "o"))
    assert code == 2 and "the observation files changed since the calibration?" in _one_error_line(err)


def test_project_errors_name_file_line_and_field(demo, capsys, tmp_path):
    project, cal = demo
    # no intersection files
    p = _copy_project(project, tmp_path / "a")
    p.write_text(p.read_text().replace('role = "intersection"', 'role = "calibration"'))
    code, out, err = _run(capsys, "intersect", str(p), "--calibration", str(cal), "--out", str(tmp_path / "o"))
    assert code == 2 and "has no observation files with role = \"intersection\"" in _one_error_line(err)
    # an image's epoch and its point's disagree
    head = "station,image,point,a_deg,e_deg,u_px,v_px,sigma_px\n"
    extra = '\n[[observations]]\ntype = "image"\nfile = "x.csv"\nrole = "intersection"\n'
    p = _copy_project(project, tmp_path / "b", extra, {"x.csv": head + "S1,S1@7,T9@8,350.0,5.0,640.0,512.0,0.3\n"})
    code, out, err = _run(capsys, "intersect", str(p), "--calibration", str(cal), "--out", str(tmp_path / "o"))
    line = _one_error_line(err)
    assert code == 2 and "x.csv, line 2, field 'image': image 'S1@7' is epoch '7' but its point 'T9@8'" in line
    # pixel sigmas that differ between u and v
    head = "station,image,point,a_deg,e_deg,u_px,v_px,sigma_u_px,sigma_v_px\n"
    p = _copy_project(project, tmp_path / "c", extra, {"x.csv": head + "S1,S1-x,T9,350.0,5.0,640.0,512.0,0.3,0.5\n"})
    code, out, err = _run(capsys, "intersect", str(p), "--calibration", str(cal), "--out", str(tmp_path / "o"))
    line = _one_error_line(err)
    assert code == 2 and "x.csv, line 2, field 'sigma_u_px': sigma_u_px 0.3 and sigma_v_px 0.5 differ" in line
    # a target seen by one station only, nothing else: exit 3, nothing written
    p = _copy_project(project, tmp_path / "d", "", {})
    p.write_text(p.read_text().replace('file = "targets.csv"', 'file = "x.csv"'))
    (p.parent / "x.csv").write_text("station,image,point,a_deg,e_deg,u_px,v_px,sigma_px\n"
                                    "S1,S1-x,T9,350.0,5.0,640.0,512.0,0.3\n")
    code, s, err = _json(capsys, "intersect", str(p), "--calibration", str(cal), "--out", str(tmp_path / "e"))
    assert code == 3 and s["ok"] is False and "no target-epoch can be intersected" in s["error"]
    assert "T9: seen only by station S1 (x.csv line 2)" in s["error"]
    assert not (tmp_path / "e").exists()
    # bad options
    code, out, err = _run(capsys, "intersect", str(project), "--calibration", str(cal), "--out", str(tmp_path),
                          "--calibration-uncertainty", "ignore")
    assert code == 2 and "invalid choice: 'ignore'" in err
