"""The layers of a recording: each function logs one part of a :class:`~theograph.viz.scene.Scene`.

Every function takes an explicit ``rerun.RecordingStream`` (no global recording), logs static data unless
the layer is a time series, and returns the entity paths it wrote.  Entity paths (names escaped with
``rr.escape_entity_path_part``):

- ``world`` (view coordinates: right-handed, z up = ENU), metres throughout;
- ``world/stations/{S}`` rotation centre, ``.../axes`` station frame x, y, z (vertical axis),
  ``.../ellipsoid`` confidence ellipsoid of the estimated position;
- ``world/points/{control,tie,target}`` with ``.../ellipsoids``, and ``world/points/control_shift``
  (surveyed -> adjusted coordinates of control points under a prior);
- ``world/rays/{S}/images`` (rotation centre -> imaged point), ``.../sightings`` (the line of sight the
  readings give, as long as the distance to the target), ``.../{family}`` observations between the station and
  another place (distances, directions, zenith angles, baselines; ``world/links/{family}/{P}`` from a point);
- ``world/images/{S}/{image}`` Transform3D + Pinhole (the frustum at the image's encoder pose), with 2-D
  children ``observed``, ``reprojected``, ``residuals`` (arrows magnified, the factor is in the label);
- ``sensor/{C}`` every observation of camera C in one pixel frame: ``frame``, ``observed``,
  ``reprojected``, ``residuals``;
- ``convergence/{solve}/cost``, ``.../log10_cost``, ``.../variance_factor``, ``.../lambda``, ``.../step`` on the
  timeline (solve: 'calibration', 'intersection' or 'adjustment');
- ``world/trajectories/{T}/path``, ``.../position`` and ``.../ellipsoid`` on the ``time`` timeline
  (seconds), ``trajectories/{T}/sigma_max_mm``;
- ``world/direction_uncertainty/{S}/{C}/{face}`` the direction-uncertainty map over the pointings (the
  result's ``direction_uncertainty`` section) at the principal point: a dot per pointing on a sphere
  about the station, coloured and sized by the major axis of its error ellipse (labels in arc seconds);
  ``sensor/{C}/direction_uncertainty/{face}`` the map over the image at its pointing, the same way;
- ``summary``: a markdown text of statistics, legend and scales.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr
from theograph.viz import colors as C
from theograph.viz.geometry import RESIDUAL_FRACTION, confidence_ellipsoids, confidence_scale, residual_scale
from theograph.viz.scene import BLUNDER_WEIGHT, Scene

from theograph.errors import InputError
from theograph.model import camera_pose, world_from_station, world_from_telescope
from theograph.units import deg_from_rad, mm_from_m, rad_from_deg


def part(name) -> str:
    """One entity-path component for a user-given name (spaces, slashes escaped)."""
    return rr.escape_entity_path_part(str(name))


@dataclass
class Style:
    """Sizes and scales shared by the layers.  Lengths in m; ``residual_scale``: pixel residual arrows
    are drawn this many times longer than they are; sigmas (m) span the colour map; ``ellipsoid_scale``
    magnifies every confidence ellipsoid (1: true size; the factor is stated in labels and summary)."""

    confidence: float = 0.95
    axis_length_m: float = 1.0
    frustum_depth_m: float = 2.0
    residual_scale: float = 1.0
    sigma_low_m: float = 1.0
    sigma_high_m: float = 1.0
    max_images: int = 400
    ellipsoid_scale: float = 1.0  # drawn ellipsoids magnified by this (1: true size)
    residual_scale_why: str = ""  # how residual_scale was chosen, for the summary

    @property
    def k(self) -> float:
        return confidence_scale(self.confidence, 3)


def _sigma_max(cov: np.ndarray) -> np.ndarray:
    return np.sqrt(np.linalg.eigvalsh(cov)[:, -1])


def style_for(scene: Scene, confidence: float = 0.95, residual_scale_: float | None = None,
              max_images: int = 400, ellipsoid_scale: float = 1.0) -> Style:
    """Sizes from the scene's extent; residual magnification from the RMS image residual of the theodolite-
    cameras' and the free images (1-2-5 rounded, about 3 % of the image width, the median width of cameras of
    several sizes); the sigma colour range over stations and points."""
    ext = scene.extent_m()
    sig = []
    covs = [s.cov_xyz_m2 for s in scene.stations.values() if s.cov_xyz_m2 is not None]
    if covs:
        sig.append(_sigma_max(np.array(covs)))
    has = scene.points.has_cov
    if np.any(has):
        sig.append(_sigma_max(scene.points.cov_m2[has]))
    lo, hi = C.sigma_range(np.concatenate(sig) if sig else [])
    rs, why = residual_scale_, "as given"
    if rs is None:
        # the theodolite-cameras' and the free images' arrows alike: both are drawn with this one scale
        tables = [t for t in (scene.images, scene.free_images) if t is not None and len(t)]
        if tables:
            widths = [scene.cameras[c].width_px for c in np.unique(np.concatenate([t.camera for t in tables]))]
            width = float(np.median(widths))
            # blunders would shrink the arrows of everything else: scale to the unflagged residuals
            r = np.concatenate([t.residual_px[np.all(np.isfinite(t.residual_px), axis=1) & ~t.flagged]
                                for t in tables])
            rs = residual_scale(r, width)
            of = (f"the {width:.0f} px image width" if min(widths) == max(widths) else
                  f"{width:.0f} px, the median of the image widths of the {len(widths)} cameras "
                  f"({min(widths):.0f} to {max(widths):.0f} px)")
            why = (f"the RMS of {len(r)} unflagged image residuals drawn as about {100 * RESIDUAL_FRACTION:g} % "
                   f"of {of}, rounded down to 1-2-5, at least 1")
        else:
            rs, why = 1.0, "no image residuals"
    if not ellipsoid_scale > 0:
        raise InputError(f"ellipsoid_scale must be positive, got {ellipsoid_scale!r}")
    return Style(confidence, 0.04 * ext, 0.06 * ext, float(rs), lo, hi, int(max_images), float(ellipsoid_scale),
                 why)


def _ellipsoids(cov, style: Style):
    half, quat, smax = confidence_ellipsoids(cov, style.confidence)
    return half * style.ellipsoid_scale, quat, smax


def _ell_label(name: str, style: Style) -> str:
    mag = f", x {style.ellipsoid_scale:g}" if style.ellipsoid_scale != 1 else ""
    return f"{name} ({100 * style.confidence:g} %{mag})"


def _ui(points: float) -> float:
    return rr.Radius.ui_points(points)


def _mm(x_m: float) -> str:
    return f"{mm_from_m(x_m):.3g} mm"


# ------------------------------------------------------------------------------------------- world
def log_world(rec: rr.RecordingStream) -> list[str]:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return ["world"]


def log_stations(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    """Each station's rotation centre, its frame axes (length ``style.axis_length_m``) and the
    confidence ellipsoid of its position, coloured by the largest 1-sigma semi-axis."""
    paths = []
    L = style.axis_length_m
    for s in scene.stations.values():
        base = f"world/stations/{part(s.name)}"
        p = s.p_world_m
        R = world_from_station(s.params[None])[0]
        label = s.name
        color = C.STATION
        if s.cov_xyz_m2 is not None:
            half, quat, smax = _ellipsoids(s.cov_xyz_m2[None], style)
            color = tuple(C.sigma_colors(smax, style.sigma_low_m, style.sigma_high_m)[0])
            label = f"{s.name} (sigma max {_mm(smax[0])})"
            rec.log(f"{base}/ellipsoid", rr.Ellipsoids3D(
                centers=[p], half_sizes=half, quaternions=quat, colors=[color],
                labels=[_ell_label(s.name, style)]), static=True)
            paths.append(f"{base}/ellipsoid")
        rec.log(base, rr.Points3D([p], colors=[color], radii=_ui(6), labels=[label]), static=True)
        rec.log(f"{base}/axes", rr.Arrows3D(origins=np.repeat(p[None], 3, 0), vectors=L * R.T,
                                            colors=C.AXES, labels=["x", "y (circle zero)", "z (vertical axis)"]),
                static=True)
        paths += [base, f"{base}/axes"]
    return paths


def log_points(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    """Points by group: ``world/points/control`` (white), ``.../tie`` and ``.../target`` (sigma colours),
    each computed covariance as a confidence ellipsoid at ``style.confidence`` under
    ``world/points/{group}/ellipsoids`` (semi-axes k sqrt(eigenvalues), k from chi-square with 3 dof), and
    the shift surveyed -> adjusted of control points under a prior."""
    pts = scene.points
    paths = []
    if not len(pts):
        return paths
    names = np.array(pts.names, object)
    has = pts.has_cov
    smax = np.full(len(pts), np.nan)
    if np.any(has):
        smax[has] = _sigma_max(pts.cov_m2[has])
    labels = np.array([n if not np.isfinite(s) else f"{n} (sigma max {_mm(s)})" for n, s in zip(names, smax)],
                      object)
    colors = C.sigma_colors(smax, style.sigma_low_m, style.sigma_high_m)
    group = pts.group
    for g in ("control", "tie", "target"):
        sel = group == g
        if not np.any(sel):
            continue
        cols = np.broadcast_to(np.array(C.CONTROL, np.uint8), (int(sel.sum()), 3)) if g == "control" else colors[sel]
        rec.log(f"world/points/{g}", rr.Points3D(pts.xyz_m[sel], colors=cols, radii=_ui(5), labels=list(labels[sel])),
                static=True)
        paths.append(f"world/points/{g}")
        e = sel & has
        if np.any(e):
            half, quat, _ = _ellipsoids(pts.cov_m2[e], style)
            rec.log(f"world/points/{g}/ellipsoids", rr.Ellipsoids3D(
                centers=pts.xyz_m[e], half_sizes=half, quaternions=quat, colors=colors[e],
                labels=list(names[e]), show_labels=False), static=True)
            paths.append(f"world/points/{g}/ellipsoids")
    shift = pts.control & ~pts.fixed & np.all(np.isfinite(pts.surveyed_xyz_m), axis=1)
    if np.any(shift):
        rec.log("world/points/control_shift", rr.Arrows3D(
            origins=pts.surveyed_xyz_m[shift], vectors=pts.xyz_m[shift] - pts.surveyed_xyz_m[shift],
            colors=C.CONTROL, labels=[f"{n}: surveyed -> adjusted" for n in names[shift]]), static=True)
        paths.append("world/points/control_shift")
    return paths


def log_rays(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    """Rays from each station to what it observed; flagged observations in red."""
    paths = []
    pidx = scene.points.index()
    xyz = scene.points.xyz_m
    for s in scene.stations.values():
        base = f"world/rays/{part(s.name)}"
        p0 = s.p_world_m
        im = scene.images
        if im is not None and np.any(im.station == s.name):
            sel = im.station == s.name
            pnames, inv = np.unique(im.point[sel], return_inverse=True)
            bad = np.bincount(inv.reshape(-1), weights=im.flagged[sel], minlength=len(pnames)) > 0
            strips = [[p0, xyz[pidx[p]]] for p in pnames]
            cols = np.where(bad[:, None], np.array(C.FLAGGED), np.array(C.RAY)).astype(np.uint8)
            rec.log(f"{base}/images", rr.LineStrips3D(strips, colors=cols, labels=list(pnames)), static=True)
            paths.append(f"{base}/images")
        sg = scene.sightings
        if sg is not None and np.any(sg.station == s.name):
            sel = np.flatnonzero(sg.station == s.name)
            tgt = xyz[[pidx[p] for p in sg.point[sel]]]
            R = world_from_telescope(np.repeat(s.params[None], sel.size, 0), sg.a_rad[sel], sg.e_rad[sel])
            d = np.linalg.norm(tgt - p0, axis=1)
            ends = p0 + R[:, :, 2] * d[:, None]
            cols = np.where(sg.flagged[sel][:, None], np.array(C.FLAGGED), np.array(C.SIGHTING)).astype(np.uint8)
            rec.log(f"{base}/sightings", rr.LineStrips3D(
                [[p0, e] for e in ends], colors=cols,
                labels=[f"{p} ({f})" for p, f in zip(sg.point[sel], sg.face[sel])]), static=True)
            paths.append(f"{base}/sightings")
    paths += _log_links(rec, scene)
    return paths


def _place(scene: Scene, name: str) -> np.ndarray:
    st = scene.stations.get(name)
    return st.p_world_m if st is not None else scene.points.xyz_m[scene.points.index()[name]]


def _log_links(rec: rr.RecordingStream, scene: Scene) -> list[str]:
    """Observations between two places, per family: under the station they were made from
    (``world/rays/{S}/{family}``) or, from a point, ``world/links/{family}``."""
    ln = scene.links
    if ln is None or not len(ln):
        return []
    paths = []
    for fam in dict.fromkeys(ln.family.tolist()):
        for frm in dict.fromkeys(ln.frm[ln.family == fam].tolist()):
            sel = np.flatnonzero((ln.family == fam) & (ln.frm == frm))
            base = f"world/rays/{part(frm)}" if frm in scene.stations else "world/links"
            path = f"{base}/{part(fam)}" if base != "world/links" else f"{base}/{part(fam)}/{part(frm)}"
            color = np.array(C.LINKS.get(str(ln.kind[sel[0]]), C.DISTANCE))
            cols = np.where(ln.flagged[sel][:, None], np.array(C.FLAGGED), color).astype(np.uint8)
            strips = [[_place(scene, ln.frm[i]), _place(scene, ln.to[i])] for i in sel]
            rec.log(path, rr.LineStrips3D(strips, colors=cols,
                                          labels=[f"{ln.to[i]}: {ln.text[i]}" for i in sel]), static=True)
            paths.append(path)
    return paths


# ------------------------------------------------------------------------------------------ images
def image_entity(scene: Scene, k: int) -> str:
    """Entity path of image ``k`` of ``scene.images``: ``world/images/{station}/img{k:04d}``."""
    im = scene.images
    return f"world/images/{part(im.station[np.flatnonzero(im.image == k)[0]])}/img{k:04d}"


def _point_colors(face, flagged) -> np.ndarray:
    return C.with_flags(C.face_colors(face), flagged)


def _log_2d(rec, base, uv_obs, uv_rep, flagged, face, labels, scale):
    ok = np.all(np.isfinite(uv_rep), axis=1)
    cols = _point_colors(face, flagged)
    rec.log(f"{base}/observed", rr.Points2D(uv_obs, colors=cols, radii=np.where(flagged, _ui(6), _ui(3)),
                                            labels=labels), static=True)
    rec.log(f"{base}/reprojected", rr.Points2D(uv_rep[ok], colors=C.REPROJECTED, radii=_ui(2)), static=True)
    rec.log(f"{base}/residuals", rr.Arrows2D(
        origins=uv_obs[ok], vectors=scale * (uv_rep[ok] - uv_obs[ok]), colors=cols[ok],
        labels=[f"{lab}: residual x {scale:g}" for lab in np.asarray(labels, object)[ok]]), static=True)
    return [f"{base}/observed", f"{base}/reprojected", f"{base}/residuals"]


def chosen_images(im, max_images: int) -> np.ndarray:
    """Indices of the images that get a frustum: all if there are at most ``max_images``, else every
    image holding a flagged observation and, for the rest, images evenly spread over the sequence (so
    every station and every solve stays represented)."""
    n = im.n_images
    if n <= max_images:
        return np.arange(n)
    if max_images <= 0:
        return np.zeros(0, int)
    bad = np.unique(im.image[im.flagged])[:max_images]
    rest = np.setdiff1d(np.arange(n), bad)
    take = max_images - bad.size
    pick = rest[np.unique(np.linspace(0, rest.size - 1, take).round().astype(int))] if take > 0 else rest[:0]
    return np.sort(np.concatenate([bad, pick]))


def images_drawn(scene: Scene, style: Style) -> int:
    """How many images :func:`log_images` and :func:`log_free_images` draw: the chosen theodolite-camera
    images and every free image (the steps of the images' progress bar)."""
    n = 0 if scene.images is None or not len(scene.images) else len(chosen_images(scene.images, style.max_images))
    fi = scene.free_images
    return n + (0 if fi is None or not len(fi) else len(dict.fromkeys(fi.image)))


def _rows_of_each(codes: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows of each of ``n`` codes (``codes`` (M,) ints in [0, n)) by one stable sort: code ``k``'s rows
    are ``order[starts[k]:starts[k + 1]]``, in table order."""
    order = np.argsort(codes, kind="stable")
    return order, np.searchsorted(codes[order], np.arange(n + 1))


def log_images(rec: rr.RecordingStream, scene: Scene, style: Style, bar=None) -> list[str]:
    """One frustum per image (at most ``style.max_images``, see :func:`chosen_images`) at its encoder pose,
    with observed and
    reprojected points and magnified residual arrows in its image plane; frusta blue (face left), orange
    (face right) or red (holding a flagged observation).  ``bar``: a :class:`theograph.progress.Bar`
    advanced once per image drawn (None: none)."""
    im = scene.images
    paths = []
    if im is None or not len(im):
        return paths
    order, starts = _rows_of_each(im.image, im.n_images)
    chosen = chosen_images(im, style.max_images)
    if chosen.size == 0:
        return paths
    first = order[starts[chosen]]
    S = np.array([scene.stations[s].params for s in im.station[first]]).reshape(len(first), -1)
    M = np.array([scene.mounts[k] for k in im.mount[first]]).reshape(len(first), -1)
    R_wc, p_wc = camera_pose(S, M, im.a_rad[first], im.e_rad[first])
    flagged_all = im.flagged
    for j, k in enumerate(chosen):
        _log_image(rec, scene, style, im, order[starts[k]:starts[k + 1]], k, R_wc[j], p_wc[j], flagged_all, paths)
        if bar is not None:
            bar.advance()
    return paths


def _log_frustum(rec, base: str, cam, style, color, R_wc, p_wc) -> None:
    """A camera's frustum at ``base``, posed by ``R_wc`` (3, 3) and ``p_wc`` (3,) m in the world frame."""
    rec.log(base, rr.Transform3D(translation=p_wc, mat3x3=R_wc),
            rr.Pinhole(image_from_camera=cam.image_from_camera, resolution=[cam.width_px, cam.height_px],
                       camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=style.frustum_depth_m,
                       color=color),
            static=True)


def _log_image(rec, scene, style, im, rows, k, R_wc, p_wc, flagged_all, paths) -> None:
    """Image ``k`` (observation ``rows``) with its frustum at camera pose (``R_wc`` (3, 3), ``p_wc`` (3,) m,
    world frame); appends its entity paths to ``paths``."""
    i0 = rows[0]
    cam = scene.cameras[im.camera[i0]]
    flagged = flagged_all[rows]
    color = C.FLAGGED if np.any(flagged) else (C.FACE_RIGHT if im.face[i0] == "right" else C.FACE_LEFT)
    base = f"world/images/{part(im.station[i0])}/img{k:04d}"
    _log_frustum(rec, base, cam, style, color, R_wc, p_wc)
    paths.append(base)
    paths += _log_2d(rec, base, im.uv_observed_px[rows], im.uv_reprojected_px[rows], flagged, im.face[rows],
                     [f"{im.point[i]} ({im.face[i]})" for i in rows], style.residual_scale)


def log_free_images(rec: rr.RecordingStream, scene: Scene, style: Style, bar=None) -> list[str]:
    """Free-camera images: a frustum at each image's own pose (green; red holding a flagged observation) with its
    observed and reprojected points and magnified residuals, and the rays from its projection centre to the
    points it saw (``world/free_images/{image}``, ``world/rays/free/{image}``).  ``bar``: as for
    :func:`log_images`."""
    from theograph.model.free_camera import pose_matrices

    fi = scene.free_images
    paths = []
    if fi is None or not len(fi):
        return paths
    pidx = scene.points.index()
    flagged_all = fi.flagged
    # the rows of each image at once (one sort, not a scan of every row per image), images in order of
    # first appearance, each image's rows in table order
    names, first, inverse = np.unique(fi.image, return_index=True, return_inverse=True)
    order, starts = _rows_of_each(inverse.reshape(-1), names.size)
    for k in np.argsort(first):
        name, rows = names[k], order[starts[k]:starts[k + 1]]
        R_wc, p_wc = pose_matrices(scene.poses[name])
        cam = scene.cameras[fi.camera[rows[0]]]
        flagged = flagged_all[rows]
        base = f"world/free_images/{part(name)}"
        _log_frustum(rec, base, cam, style, C.FLAGGED if np.any(flagged) else C.FREE_CAMERA, R_wc, p_wc)
        paths.append(base)
        paths += _log_2d(rec, base, fi.uv_observed_px[rows], fi.uv_reprojected_px[rows], flagged,
                         np.full(rows.size, "left"), [str(fi.point[i]) for i in rows], style.residual_scale)
        ray = f"world/rays/free/{part(name)}"
        cols = np.where(flagged[:, None], np.array(C.FLAGGED), np.array(C.RAY)).astype(np.uint8)
        rec.log(ray, rr.LineStrips3D([[p_wc, scene.points.xyz_m[pidx[p]]] for p in fi.point[rows]], colors=cols,
                                     labels=[str(p) for p in fi.point[rows]]), static=True)
        paths.append(ray)
        if bar is not None:
            bar.advance()
    return paths


def log_sensors(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    """All observations of each camera in one pixel frame (``sensor/{C}``): the residual pattern over
    the sensor (distortion left in the residuals shows as a radial or tangential field)."""
    im = scene.images
    paths = []
    if im is None or not len(im):
        return paths
    for c in np.unique(im.camera):
        cam = scene.cameras[c]
        base = f"sensor/{part(c)}"
        w, h = cam.width_px, cam.height_px
        # pixel (0, 0) is the centre of the top-left pixel: the sensor's edge is half a pixel outside
        frame = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5], [-0.5, -0.5]])
        rec.log(f"{base}/frame", rr.LineStrips2D([frame], colors=C.STATION,
                                                 labels=[f"{c}: {w:.0f} x {h:.0f} px"]), static=True)
        sel = im.camera == c
        paths.append(f"{base}/frame")
        paths += _log_2d(rec, base, im.uv_observed_px[sel], im.uv_reprojected_px[sel], im.flagged[sel],
                         im.face[sel], [f"{im.labels[i]}" for i in np.flatnonzero(sel)], style.residual_scale)
    return paths


def log_direction_uncertainty(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    """The direction-uncertainty maps (see the module docstring): over the pointings as dots on a sphere
    of a fifth of the scene's extent about each station (placed along the telescope's line of sight at
    the readings), over the image as dots at the grid's pixels; colour (log scale over all maps) and size
    by the major axis, the label gives major x minor in arc seconds."""
    du = scene.direction_uncertainty.get("cameras") if scene.direction_uncertainty else None
    if not du:
        return []
    faces = ("left", "right")
    majors = [np.asarray(m[k][f]["major_arcsec"], float).ravel() for m in du.values() for k in ("image", "pointings")
              for f in faces if f in m[k]]
    lo, hi = C.sigma_range(np.concatenate(majors))
    radius = 0.2 * scene.extent_m()
    paths = []
    for name, m in du.items():
        st, cam = m.get("station"), m.get("camera")
        if st not in scene.stations:
            continue
        pts = m["pointings"]
        A, E = np.meshgrid(rad_from_deg(pts["azimuth_deg"]), rad_from_deg(pts["elevation_deg"]))
        pixel = pts["pixels"][0]["name"]
        for face in faces:
            if face not in pts:
                continue
            a, e = (A.ravel(), E.ravel()) if face == "left" else (A.ravel() + np.pi, np.pi - E.ravel())
            s = np.broadcast_to(scene.stations[st].params, (a.size, scene.stations[st].params.size))
            los = world_from_telescope(s, a, e)[:, :, 2]
            major = np.asarray(pts[face]["major_arcsec"], float)[0].ravel()
            minor = np.asarray(pts[face]["minor_arcsec"], float)[0].ravel()
            path = f"world/direction_uncertainty/{part(st)}/{part(cam)}/{face}"
            rec.log(path, rr.Points3D(scene.stations[st].p_world_m + radius * los,
                                      colors=C.sigma_colors(major, lo, hi),
                                      radii=0.02 * radius * (0.3 + major / hi),
                                      labels=[f"{pixel}, face {face}, A {deg_from_rad(x):.0f}° "
                                              f"E {deg_from_rad(y):.0f}°: {p:.2f}\" x {q:.2f}\""
                                              for x, y, p, q in zip(A.ravel(), E.ravel(), major, minor)]),
                    static=True)
            paths.append(path)
        img = m["image"]
        uu, vv = np.meshgrid(img["u_px"], img["v_px"])
        width = float(m.get("image_size_px", [uu.max() + 1])[0])
        for face in faces:
            if face not in img:
                continue
            major = np.asarray(img[face]["major_arcsec"], float).ravel()
            minor = np.asarray(img[face]["minor_arcsec"], float).ravel()
            path = f"sensor/{part(cam)}/direction_uncertainty/{face}"
            rec.log(path, rr.Points2D(np.column_stack([uu.ravel(), vv.ravel()]), colors=C.sigma_colors(major, lo, hi),
                                      radii=0.015 * width * (0.3 + major / hi),
                                      labels=[f"{p:.2f}\" x {q:.2f}\" (face {face})" for p, q in zip(major, minor)]),
                    static=True)
            paths.append(path)
    return paths


# ------------------------------------------------------------------------------------- time series
def log_convergence(rec: rr.RecordingStream, scene: Scene) -> list[str]:
    """Per solve (``convergence/{label}/...``, label 'calibration', 'intersection' or 'adjustment'): cost,
    variance factor (2 cost / dof), Marquardt lambda and step norm per iteration on the ``iteration``
    timeline; the initial cost is iteration 0."""
    paths = []
    for solve in scene.solves:
        cv = solve.convergence
        if cv is None:
            continue
        it, cost = cv.iteration, cv.cost
        if cv.cost_initial is not None and (it.size == 0 or it[0] > 0):
            it = np.concatenate([[0], it])
            cost = np.concatenate([[cv.cost_initial], cost])
        vf = 2.0 * cost / cv.dof if cv.dof else np.full(cost.shape, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            log_cost = np.log10(cost)  # the cost falls by orders of magnitude: a linear plot shows one spike
        series = {"cost": (it, cost), "log10_cost": (it, log_cost), "variance_factor": (it, vf),
                  "lambda": (cv.iteration, cv.lambda_), "step": (cv.iteration, cv.step)}
        for name, (t, v) in series.items():
            ok = np.isfinite(v)
            if not np.any(ok):
                continue
            path = f"convergence/{part(solve.label)}/{name}"
            rec.log(path, rr.SeriesLines(names=[f"{solve.label} {name.replace('_', ' ')}"]), static=True)
            rec.send_columns(path, indexes=[rr.TimeColumn("iteration", sequence=t[ok].astype(int))],
                             columns=rr.Scalars.columns(scalars=v[ok]))
            paths.append(path)
    return paths


def log_trajectories(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    """Each trajectory as a static path, a moving point and its confidence ellipsoid on the ``time``
    timeline (``epochs_s`` as durations), and its largest 1-sigma semi-axis in mm as a time series."""
    paths = []
    for t in scene.trajectories:
        base = f"world/trajectories/{part(t.name)}"
        time = [rr.TimeColumn("time", duration=t.epochs_s)]
        rec.log(f"{base}/path", rr.LineStrips3D([t.xyz_m], colors=C.TRAJECTORY, labels=[t.name]), static=True)
        rec.send_columns(f"{base}/position", indexes=time, columns=rr.Points3D.columns(positions=t.xyz_m))
        paths += [f"{base}/path", f"{base}/position"]
        if t.cov_m2 is not None:
            half, quat, smax = _ellipsoids(t.cov_m2, style)
            lo, hi = C.sigma_range(smax)
            cols = C.sigma_colors(smax, lo, hi)
            rec.send_columns(f"{base}/ellipsoid", indexes=time, columns=rr.Ellipsoids3D.columns(
                centers=t.xyz_m, half_sizes=half, quaternions=quat, colors=cols))
            sp = f"trajectories/{part(t.name)}/sigma_max_mm"
            rec.log(sp, rr.SeriesLines(names=[f"{t.name} sigma max (mm)"]), static=True)
            rec.send_columns(sp, indexes=time, columns=rr.Scalars.columns(scalars=mm_from_m(smax)))
            paths += [f"{base}/ellipsoid", sp]
    return paths


# ----------------------------------------------------------------------------------------- summary
def _stats_table(solve) -> list[str]:
    st = solve.statistics
    if not st:
        return []

    def fmt(x):
        return "n/a" if x is None else (f"{x:.4g}" if isinstance(x, float) else str(x))

    return [f"## {solve.label}", "", "| statistic | value |", "|---|---|",
            f"| observations (rows) | {fmt(st.get('n_rows'))} |", f"| unknowns | {fmt(st.get('n_parameters'))} |",
            f"| degrees of freedom | {fmt(st.get('dof'))} |", f"| variance factor | {fmt(st.get('variance_factor'))} |",
            f"| sigma0 | {fmt(st.get('sigma0'))} |", ""]


def summary_text(scene: Scene, style: Style) -> str:
    """The markdown of the ``summary`` entity: statistics, legend, the scales used, and notes."""
    title = scene.project.get("name") or scene.source
    lines = [f"# theograph: {title}", ""]
    for solve in scene.solves:
        lines += _stats_table(solve)
    cov_kind = "scaled by the variance factor (a posteriori)" if scene.covariance_scaled else "a priori (unscaled)"
    if style.sigma_high_m > style.sigma_low_m:
        sig = (f"log scale from {_mm(style.sigma_low_m)} (dark purple) to {_mm(style.sigma_high_m)} (yellow)")
    else:
        sig = f"all {_mm(style.sigma_low_m)} (dark purple)"
    lines += ["## Legend", "",
              "- World frame: local east-north-up, metres; station axes x red, y green (circle zero), "
              "z blue (vertical axis).",
              f"- Ellipsoids: {100 * style.confidence:g} % confidence (k = {style.k:.3f} x sigma, chi-square "
              f"3 dof), covariances {cov_kind}, "
              + ("true size." if style.ellipsoid_scale == 1 else f"magnified x {style.ellipsoid_scale:g}."),
              f"- Colours of stations, tie points, targets and their ellipsoids: largest 1-sigma semi-axis, {sig}; "
              "control points white.",
              "- Images: face left blue, face right orange; flagged blunders red (robust weight < "
              f"{BLUNDER_WEIGHT}, or a residual the w-test flags, as calibrate counts them); reprojected points "
              "light grey.",
              f"- Residual arrows (observed -> reprojected) magnified x {style.residual_scale:g}"
              + (f" ({style.residual_scale_why})." if style.residual_scale_why else "."),
              f"- Frusta drawn {style.frustum_depth_m:.3g} m deep; axes {style.axis_length_m:.3g} m long.", ""]
    im = scene.images
    if im is not None and len(im):
        good = ~im.flagged & np.all(np.isfinite(im.residual_px), axis=1)
        r = im.residual_px[good]
        rms = float(np.sqrt(np.mean(np.sum(r**2, axis=1)))) if len(r) else float("nan")
        lines += [f"- {len(im)} image observations in {im.n_images} images ({int(np.sum(im.face == 'right'))} "
                  f"face right), RMS length of the unflagged 2-D residuals {rms:.3g} px, {int(im.flagged.sum())} "
                  "flagged."]
        if im.n_images > style.max_images:
            lines.append(f"- Frusta of {style.max_images} of the {im.n_images} images are drawn (those with "
                         "flagged observations, the rest evenly spread); `sensor/` holds every observation.")
    if scene.families:
        lines += ["", "## Observations", "", "| family | kind | group | residual rows | RMS v/sigma |", "|---|---|---|---|---|"]
        lines += [f"| {f.name} | {f.kind or '-'} | {f.group} | {f.rows} | {f.rms_whitened:.3g} |" for f in scene.families]
    if scene.notes:
        lines += ["", "## Notes", ""] + [f"- {n}" for n in scene.notes]
    return "\n".join(lines) + "\n"


def log_summary(rec: rr.RecordingStream, scene: Scene, style: Style) -> list[str]:
    rec.log("summary", rr.TextDocument(summary_text(scene, style), media_type=rr.MediaType.MARKDOWN), static=True)
    return ["summary"]
