"""A simulated close-range network: free-camera images and theodolite-camera images of targets on an object.

:func:`close_range_scene` places targets on the faces of a box of a few metres, free cameras on two rings
around it (each looking at the centre, rolled by 0 or 90 degrees, as a photographer does to decouple the
principal point from the orientation), and theodolite-cameras that point at target groups with their
encoders.  Everything is returned in internal units with the truth, noise-free and noisy pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from theograph.model import camera_parameters, mount_parameters, project, readings_for_pixel, station_parameters
from theograph.model.free_camera import pose_vector, project_free
from theograph.model.parameters import ParameterSet, join_theodolite_camera
from theograph.rotations import rot_z

FREE_CAMERA = {"focal_px": 3200.0, "cx_px": 2012.0, "cy_px": 1490.0, "k1": -0.08, "k2": 0.05, "p1": 2e-4,
               "p2": -1e-4}
FREE_SIZE_PX = (4000, 3000)
THEODOLITE_CAMERA = {"focal_px": 2500.0, "cx_px": 639.5, "cy_px": 511.5, "k1": 0.05}
THEODOLITE_SIZE_PX = (1280, 1024)


@dataclass
class FreeImages:
    """Free-camera image measurements: ``image``, ``camera``, ``point`` (M,) names; ``uv_true``, ``uv`` (M, 2)
    px; ``sigma_px``."""

    image: list[str]
    camera: list[str]
    point: list[str]
    uv_true: np.ndarray
    uv: np.ndarray
    sigma_px: float


@dataclass
class StationImages:
    """Theodolite-camera image measurements: ``station``, ``camera``, ``image``, ``point`` (M,) names;
    ``a_rad``, ``e_rad`` (M,) readings; ``uv_true``, ``uv`` (M, 2) px."""

    station: list[str]
    camera: list[str]
    image: list[str]
    point: list[str]
    a_rad: np.ndarray
    e_rad: np.ndarray
    uv_true: np.ndarray
    uv: np.ndarray
    sigma_px: float


@dataclass
class CloseRangeScene:
    """Truth and observations.  ``points`` (P, 3) m with ``point_names``; ``poses`` image -> pose (6,);
    ``cameras`` name -> (ParameterSet, (width_px, height_px)); ``image_camera`` image -> camera name;
    ``stations`` name -> (station ParameterSet, mount ParameterSet, camera name); ``bars`` (from, to, length m)."""

    point_names: list[str]
    points: np.ndarray
    poses: dict[str, np.ndarray]
    image_camera: dict[str, str]
    cameras: dict[str, tuple[ParameterSet, tuple[int, int]]]
    stations: dict[str, tuple[ParameterSet, ParameterSet, str]]
    free: FreeImages
    station_images: StationImages | None
    bars: list[tuple[str, str, float]] = field(default_factory=list)

    def point(self, name: str) -> np.ndarray:
        return self.points[self.point_names.index(name)]


def _box_targets(rng, n: int, size_m) -> np.ndarray:
    """``n`` targets (n, 3) m on the four sides and the top of a box of ``size_m`` (3,) centred above the origin."""
    sx, sy, sz = (np.asarray(size_m, float) / 2.0)
    face = rng.integers(0, 5, n)
    u, v = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    p = np.empty((n, 3))
    for f, (ax, sign) in enumerate([(0, 1), (0, -1), (1, 1), (1, -1), (2, 1)]):
        sel = face == f
        a, b = [i for i in range(3) if i != ax]
        half = (sx, sy, sz)
        p[sel, ax] = sign * half[ax]
        p[sel, a] = u[sel] * half[a] * 0.95
        p[sel, b] = v[sel] * half[b] * 0.95
    p[:, 2] += sz
    return p


def look_at(p_world_camera: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """``R_world_camera`` (3, 3) of an OpenCV camera at ``p_world_camera`` looking at ``target``, rolled by ``roll``
    rad about its axis (0: image rows horizontal, v down)."""
    z = target - p_world_camera
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z]) @ rot_z(roll)


def _visible(uv: np.ndarray, depth: np.ndarray, size, margin: float = 20.0) -> np.ndarray:
    w, h = size
    return ((depth > 0) & (uv[:, 0] > margin) & (uv[:, 0] < w - 1 - margin) & (uv[:, 1] > margin)
            & (uv[:, 1] < h - 1 - margin))


def _facing(points: np.ndarray, normals: np.ndarray, centre: np.ndarray, cos_min: float = 0.2) -> np.ndarray:
    """Targets (P,) bool whose face points towards the camera at ``centre`` (a flat target seen too obliquely is lost)."""
    d = centre - points
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.sum(d * normals, axis=1) > cos_min


def _normals(points: np.ndarray, size_m) -> np.ndarray:
    half = np.asarray(size_m, float) / 2.0
    q = (points - [0.0, 0.0, half[2]]) / half
    n = np.zeros_like(points)
    ax = np.argmax(np.abs(q), axis=1)
    n[np.arange(len(points)), ax] = np.sign(q[np.arange(len(points)), ax])
    return n


def close_range_scene(seed: int = 0, n_points: int = 200, n_images: int = 20, size_m=(3.0, 2.0, 1.5),
                      ring_m: float = 6.0, sigma_px: float = 0.1, stations: int = 2, station_sigma_px: float = 0.2,
                      pointings: int = 12, bars: int = 2) -> CloseRangeScene:
    """A simulated network (see the module docstring): ``n_points`` targets (plus two per scale bar) on a box of
    ``size_m``, ``n_images`` free images of camera K1 at ``ring_m`` from the centre with pixel noise ``sigma_px``,
    ``stations`` theodolite-cameras (0 for none) each with ``pointings`` images at ``station_sigma_px``."""
    rng = np.random.default_rng(seed)
    pts = _box_targets(rng, n_points, size_m)
    names = [f"T{j + 1:03d}" for j in range(n_points)]
    bar_list = []
    for b in range(bars):
        # bars lie on the ground beside the object, along x and along y
        c = np.array([0.0, -(size_m[1] / 2 + 0.6), 0.02]) if b % 2 == 0 else np.array([size_m[0] / 2 + 0.6, 0.0, 0.02])
        d = np.array([1.0, 0.0, 0.0]) if b % 2 == 0 else np.array([0.0, 1.0, 0.0])
        ends = np.stack([c - 0.5 * d, c + 0.5 * d])
        pts = np.vstack([pts, ends])
        names += [f"B{b + 1}A", f"B{b + 1}B"]
        bar_list.append((f"B{b + 1}A", f"B{b + 1}B", 1.0))
    normals = _normals(pts, size_m)
    normals[n_points:] = [0.0, 0.0, 1.0]
    centre = np.array([0.0, 0.0, size_m[2] / 2])
    cam = camera_parameters(FREE_CAMERA)
    poses, image_camera = {}, {}
    for i in range(n_images):
        az = 2 * np.pi * i / n_images + rng.normal(0, 0.05)
        height = (2.8 if i % 2 else 0.8) + rng.normal(0, 0.1)
        c = np.array([ring_m * np.cos(az), ring_m * np.sin(az), height])
        roll = (np.pi / 2 if i % 4 in (1, 2) else 0.0) + rng.normal(0, 0.03)
        poses[f"I{i + 1:02d}"] = pose_vector(look_at(c, centre + rng.normal(0, 0.2, 3), roll), c)
        image_camera[f"I{i + 1:02d}"] = "K1"
    img, pt, uvs = [], [], []
    for name, pose in poses.items():
        pr = project_free(pose[None], cam.values[None], pts, pose_index=np.zeros(len(pts), int),
                          camera_index=np.zeros(len(pts), int), jacobians=False, check_depth=False)
        ok = np.flatnonzero(_visible(pr.uv, pr.depth, FREE_SIZE_PX) & _facing(pts, normals, pose[:3]))
        img += [name] * ok.size
        pt += [names[j] for j in ok]
        uvs.append(pr.uv[ok])
    uv_true = np.vstack(uvs)
    free = FreeImages(img, ["K1"] * len(img), pt, uv_true, uv_true + rng.normal(0, sigma_px, uv_true.shape), sigma_px)
    cameras = {"K1": (cam, FREE_SIZE_PX)}
    st_list, st_images = {}, None
    if stations:
        cams_t = camera_parameters(THEODOLITE_CAMERA)
        rows = {k: [] for k in ("station", "camera", "image", "point", "a", "e", "uv")}
        for s in range(stations):
            az = np.pi / 4 + s * np.pi / 2 * 1.3
            name, cname = f"S{s + 1}", f"C{s + 1}"
            xy = 9.0 * np.array([np.cos(az), np.sin(az)])
            # one face only: index error and collimation are the mount's pitch and yaw (docs/conventions.md)
            st = station_parameters({"x": xy[0], "y": xy[1], "z": 1.6,
                                     "orientation": float(rng.uniform(0, 2 * np.pi))})
            mt = mount_parameters({"mount_pitch": float(rng.normal(0, 3e-3)), "mount_yaw": float(rng.normal(0, 3e-3)),
                                   "mount_roll": float(rng.normal(0, 3e-3))})
            cameras[cname] = (cams_t.copy(), THEODOLITE_SIZE_PX)
            st_list[name] = (st, mt, cname)
            seen = np.flatnonzero(_facing(pts, normals, np.array([xy[0], xy[1], 1.6])))
            aims = rng.choice(seen, size=min(pointings, seen.size), replace=False)
            for k, j in enumerate(aims):
                a, e = readings_for_pixel(st.values[None], mt.values[None], cams_t.values[None], pts[j][None],
                                          np.array([[639.5, 511.5]]) + rng.normal(0, 100, (1, 2)))
                n = len(pts)
                pr = project(np.repeat(st.values[None], n, 0), np.repeat(mt.values[None], n, 0),
                             np.repeat(cams_t.values[None], n, 0), np.repeat(a, n), np.repeat(e, n), pts,
                             jacobians=False, check_depth=False)
                ok = np.flatnonzero(_visible(pr.uv, pr.depth, THEODOLITE_SIZE_PX)
                                    & _facing(pts, normals, np.array([xy[0], xy[1], 1.6])))
                rows["station"] += [name] * ok.size
                rows["camera"] += [cname] * ok.size
                rows["image"] += [f"{name}-{k + 1:03d}"] * ok.size
                rows["point"] += [names[i] for i in ok]
                rows["a"] += [float(a[0])] * ok.size
                rows["e"] += [float(e[0])] * ok.size
                rows["uv"].append(pr.uv[ok])
        uv_t = np.vstack(rows["uv"])
        st_images = StationImages(rows["station"], rows["camera"], rows["image"], rows["point"], np.array(rows["a"]),
                                  np.array(rows["e"]), uv_t, uv_t + rng.normal(0, station_sigma_px, uv_t.shape),
                                  station_sigma_px)
    return CloseRangeScene(names, pts, poses, image_camera, cameras, st_list, free, st_images, bar_list)


def _perturbed(rng, ps: ParameterSet, sigma: dict[str, float]) -> ParameterSet:
    """A copy of ``ps`` with its estimated parameters scattered by ``sigma`` (name -> sigma, internal units);
    lens coefficients start at zero."""
    out = ps.copy()
    for n in out.estimated_names():
        if n in sigma:
            out[n] = out[n] + rng.normal(0, sigma[n])
        elif n not in ("aspect",) and n not in ("x", "y", "z", "orientation", "focal_px", "cx_px", "cy_px"):
            out[n] = 0.0
    return out


START_SIGMA = {"x": 0.05, "y": 0.05, "z": 0.05, "orientation": 0.002, "focal_px": 20.0, "cx_px": 10.0,
               "cy_px": 10.0, "mount_pitch": 0.003, "mount_yaw": 0.003, "mount_roll": 0.003}


def write_close_range(scene: CloseRangeScene, out_dir, *, seed: int = 0, control: dict[str, float] | None = None,
                      datum: dict | None = None, name: str = "close_range", description: str = "") -> Path:
    """Write ``scene`` as a project into ``out_dir``: ``project.toml``, ``free_images.csv``, ``images.csv``
    (theodolite-cameras), ``scale_bars.csv``, ``control.csv`` (``control``: point -> sigma m) and
    ``truth.json``; ``datum`` the project's ``[datum]`` table.  Starting values: the stations' and cameras' truth
    scattered by :data:`START_SIGMA`, lens coefficients zero; the free images' poses are not given."""
    import json

    from theograph.files.output import prepare_folder
    from theograph.files.writer import TomlWriter, parameter_lines, write_csv, write_text_atomic
    from theograph.kinds.base import degrees

    rng = np.random.default_rng(seed)
    out = prepare_folder(out_dir)
    w = TomlWriter()
    w.comment("Simulated by theograph.simulate.close_range; truth.json has the truth.\n"
              "The free images' poses are not given: calibrate orients them from the images alone.")
    w.set("schema", "theograph.project/1")
    w.set("name", name)
    if description:
        w.set("description", description)
    for cname, (cam, (width, height)) in scene.cameras.items():
        w.table("cameras", cname)
        w.set("distortion", "brown")
        w.set("width_px", width)
        w.set("height_px", height)
        start = cam.copy().free("focal_px", "cx_px", "cy_px", "k1", "k2", *(("p1", "p2") if cname == "K1" else ()))
        parameter_lines(w, _perturbed(rng, start, START_SIGMA))
    for sname, (st, mt, cname) in scene.stations.items():
        w.table("stations", sname)
        w.set("camera", cname)
        ps = join_theodolite_camera(st.copy(), mt.copy())
        parameter_lines(w, _perturbed(rng, ps, START_SIGMA))
    if control:
        w.table("control")
        w.set("file", "control.csv")
        rows = [[p, *scene.point(p).tolist(), s, s, s] for p, s in control.items()]
        write_csv(out / "control.csv", ["point", "x_m", "y_m", "z_m", "sigma_x_m", "sigma_y_m", "sigma_z_m"], rows)
    if datum:
        w.table("datum")
        for k, v in datum.items():
            w.set(k, v)
    f = scene.free
    write_csv(out / "free_images.csv", ["image", "camera", "point", "u_px", "v_px", "sigma_px"],
              [list(r) for r in zip(f.image, f.camera, f.point, f.uv[:, 0], f.uv[:, 1], [f.sigma_px] * len(f.image))],
              "Free-camera images: pixel measurements of the targets")
    w.array_table("observations")
    w.set("type", "free-image")
    w.set("file", "free_images.csv")
    if scene.station_images is not None:
        s = scene.station_images
        write_csv(out / "images.csv", ["station", "camera", "image", "point", "a_deg", "e_deg", "u_px", "v_px",
                                       "sigma_px"],
                  [list(r) for r in zip(s.station, s.camera, s.image, s.point, degrees(s.a_rad), degrees(s.e_rad),
                                        s.uv[:, 0], s.uv[:, 1], [s.sigma_px] * len(s.image))],
                  "Theodolite-camera images at encoder readings")
        w.array_table("observations")
        w.set("type", "image")
        w.set("file", "images.csv")
    if scene.bars:
        write_csv(out / "scale_bars.csv", ["from", "to", "length_m", "sigma_m"],
                  [[a, b, length, 2e-5] for a, b, length in scene.bars], "Scale bars: certified lengths")
        w.array_table("observations")
        w.set("type", "scale-bar")
        w.set("file", "scale_bars.csv")
    project = write_text_atomic(out / "project.toml", w.text())
    truth = {"schema": "theograph.truth/1", "scenario": name, "seed": seed,
             "stations": {n: {"camera": c, "parameters": dict(zip(st.names, st.values.tolist()))}
                          for n, (st, _, c) in scene.stations.items()},
             "mounts": {f"{n}/{c}": {"station": n, "camera": c, "parameters": dict(zip(mt.names, mt.values.tolist()))}
                        for n, (_, mt, c) in scene.stations.items()},
             "cameras": {n: {"distortion": "brown", "parameters": dict(zip(c.names, c.values.tolist()))}
                         for n, (c, _) in scene.cameras.items()},
             "poses": {n: {"parameters": dict(zip(("x", "y", "z", "rx", "ry", "rz"), p.tolist()))}
                       for n, p in scene.poses.items()},
             "points": {n: {"xyz_m": x.tolist(), "kind": "target"} for n, x in zip(scene.point_names, scene.points)}}
    write_text_atomic(out / "truth.json", json.dumps(truth, indent=1) + "\n")
    return project


#: The shipped example's scene (theograph/data/close_range): 2 theodolite-cameras, 20 free images, 200
#: targets on a 3 m x 2 m x 1.5 m object, 2 scale bars of 1 m.
EXAMPLE = dict(seed=2027, n_points=200, n_images=20, stations=2, pointings=12, bars=2)


def make_close_range(out_dir) -> Path:
    """Write the shipped close-range example into ``out_dir`` (a free network: ``[datum] type = "free"``);
    returns the project file."""
    sc = close_range_scene(**EXAMPLE)
    return write_close_range(sc, out_dir, seed=EXAMPLE["seed"], datum={"type": "free"}, name="close_range",
                             description="Two theodolite-cameras and twenty free-camera images of 200 targets "
                                         "on an object of 3 m, two scale bars, adjusted as a free network")


def main(argv=None) -> int:
    """``python -m theograph.simulate.close_range OUT_DIR``: write the shipped example into OUT_DIR."""
    from theograph.simulate import module_main

    return module_main(argv, "python -m theograph.simulate.close_range",
                       "Write the shipped close-range example (theograph/data/close_range) into OUT_DIR.",
                       lambda out, progress: make_close_range(out))


if __name__ == "__main__":
    raise SystemExit(main())
