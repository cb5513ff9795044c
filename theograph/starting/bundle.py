"""Starting values of free-camera images and their points from the image measurements alone.

No approximate coordinates are needed: the two images sharing the most points with a good baseline are
oriented relative to each other by OpenCV's essential matrix (five-point algorithm in RANSAC,
``cv2.findEssentialMat`` and ``cv2.recoverPose``), their common points intersected; then, image by image
(the one seeing the most points already placed first), each further image is resected (``cv2.solvePnPRansac``,
then ``cv2.solvePnP`` on the inliers) and the points it newly sees by two images are intersected, outward
until every image that can be is placed.  Lens distortion is ignored here (the adjustment removes it).

The reconstruction is in the first image's frame at an arbitrary scale.  :func:`to_world` moves it onto
points whose world coordinates are known (a 3-D similarity; from control, or from theodolite-camera rays),
or, with no such points, scales it by scale bars.

Poses given in the world frame (a project's ``[poses]``) replace the relative orientation: from two or more
of them the points they see are intersected and the other images resected outward, all in the world frame;
where they do not reach every image (or only one is given), the images are oriented as above and the given
poses' projection centres join the known points (one given pose alone places the reconstruction by its
rotation and centre), and the given poses keep their values.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from theograph.errors import GeometryError
from theograph.model.free_camera import pose_from_opencv, pose_matrices, pose_vector
from theograph.model.parameters import INTRINSIC_INDEX
from theograph.rotations import apply, apply_transpose
from theograph.units import rad_from_deg

_GOOD_PARALLAX_RAD = rad_from_deg(10.0)
_MIN_SHARED = 8  # points two images must share for a relative orientation
_MIN_RESECTION = 6  # placed points an image must see to be resected
MIN_RAY_ANGLE_RAD = rad_from_deg(2.0)  # rays meeting at a smaller angle do not place a point


@dataclass
class BundleStart:
    """``poses`` image -> pose vector (6,) (:data:`~theograph.model.free_camera.POSE_PARAMETERS`); ``points``
    name -> (3,) m; ``unplaced`` images no resection placed; ``notes`` what was done, in words."""

    poses: dict[str, np.ndarray]
    points: dict[str, np.ndarray]
    unplaced: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    given: list[str] = field(default_factory=list)  # images whose poses were given (the others are computed)
    world: bool = False  # in the world frame already (started from given poses), else in a frame of its own
    misfit_rad: dict[str, float] = field(default_factory=dict)  # given image -> :func:`ray_misfit` at the start


def normalised(uv_px: np.ndarray, camera: np.ndarray) -> np.ndarray:
    """Normalised image coordinates (M, 2) (x/z, y/z in the camera frame) of pixels ``uv_px`` (M, 2) through
    camera vectors ``camera`` (M, K) or (K,), ignoring lens distortion."""
    c = np.broadcast_to(np.asarray(camera, float), (len(uv_px), np.shape(camera)[-1]))
    f = c[:, INTRINSIC_INDEX["focal_px"]]
    return np.column_stack([(uv_px[:, 0] - c[:, INTRINSIC_INDEX["cx_px"]]) / f,
                            (uv_px[:, 1] - c[:, INTRINSIC_INDEX["cy_px"]]) / (f * c[:, INTRINSIC_INDEX["aspect"]])])


def ray_normal_equations(origin: np.ndarray, direction: np.ndarray, group: np.ndarray, n: int):
    """The normal equations ``A x = b`` of the least-squares intersections of rays ``origin`` (K, 3), unit
    ``direction`` (K, 3) grouped by ``group`` (K,) in 0..n-1: ``A`` (n, 3, 3) each group's sum of the rays'
    projections ``I - d d^T`` (its smallest eigenvalue says how well the rays fix the point), ``b`` (n, 3) the
    sum of the projected origins."""
    P = np.eye(3)[None] - direction[:, :, None] * direction[:, None, :]
    A = np.zeros((n, 3, 3))
    b = np.zeros((n, 3))
    np.add.at(A, group, P)
    np.add.at(b, group, apply(P, origin))
    return A, b


def intersect_rays(origin: np.ndarray, direction: np.ndarray, group: np.ndarray, n: int, normal=None):
    """Least-squares intersections (n, 3) of rays ``origin`` (K, 3), unit ``direction`` (K, 3) grouped by
    ``group`` (K,) in 0..n-1 (NaN where the rays do not determine one), and the largest angle (n,) rad between
    two rays of a group.  ``normal``: their :func:`ray_normal_equations` where already made."""
    A, b = ray_normal_equations(origin, direction, group, n) if normal is None else normal
    ok = np.linalg.det(A) > 1e-12
    x = np.full((n, 3), np.nan)
    x[ok] = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
    angle = np.zeros(n)
    mean = np.zeros((n, 3))
    np.add.at(mean, group, direction)
    cnt = np.bincount(group, minlength=n).astype(float)
    m = mean / np.maximum(cnt, 1)[:, None]
    # angle of each ray from the group's mean direction, doubled: close to the widest pair's angle
    cos = np.sum(direction * (m / np.maximum(np.linalg.norm(m, axis=1), 1e-300)[:, None])[group], axis=1)
    np.maximum.at(angle, group, 2.0 * np.arccos(np.clip(cos, -1.0, 1.0)))
    return x, angle


def _rays(pose: np.ndarray, xn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R, c = pose_matrices(pose)
    d = apply(R, np.column_stack([xn, np.ones(len(xn))]))
    return np.broadcast_to(c, d.shape), d / np.linalg.norm(d, axis=1, keepdims=True)


def ray_misfit(pose: np.ndarray, xn: np.ndarray, xyz: np.ndarray) -> float:
    """Median angle (rad) between the rays of normalised image points ``xn`` (N, 2) through the pose ``pose``
    (6,) and the directions from its projection centre to the points ``xyz`` (N, 3) m they image (more than
    pi/2 for a point behind the camera): how well a pose fits points placed otherwise."""
    origin, d = _rays(pose, xn)
    to = xyz - origin
    cos = np.sum(d * to, axis=1) / np.maximum(np.linalg.norm(to, axis=1), 1e-300)
    return float(np.median(np.arccos(np.clip(cos, -1.0, 1.0))))


def _relative(xa: np.ndarray, xb: np.ndarray):
    """(R_b_a, t_b, inliers) of two images' normalised coordinates (N, 2) of the same points, or None."""
    E, mask = cv2.findEssentialMat(xa, xb, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=2e-4)
    if E is None or E.shape != (3, 3):
        return None
    n, R, t, mask = cv2.recoverPose(E, xa, xb, np.eye(3), mask=mask)
    if n < _MIN_SHARED:
        return None
    return R, t.reshape(3), mask.reshape(-1) > 0


def bundle_start(image: list[str], point: list[str], uv_px: np.ndarray, camera_of_row: np.ndarray,
                 progress=None, given: dict[str, np.ndarray] | None = None) -> BundleStart:
    """Poses and points from image measurements (module docstring): rows ``image``, ``point`` (M,) names,
    pixels ``uv_px`` (M, 2) and each row's camera vector ``camera_of_row`` (M, K) at its starting intrinsics;
    ``given`` image -> pose vector (6,) in the world frame.  From two or more given poses that reach every
    image the frame is the world's; otherwise the first image's, its scale the pair's baseline of 1.  Raises
    GeometryError when no two images share enough points."""
    given = {n: np.asarray(p, float) for n, p in (given or {}).items() if n in set(image)}
    if len(given) >= 2:
        start = _bundle(image, point, uv_px, camera_of_row, progress, given)
        if not start.unplaced:
            return start
    start = _bundle(image, point, uv_px, camera_of_row, progress, {})
    start.given = list(given)
    return start


def _bundle(image, point, uv_px, camera_of_row, progress, given: dict[str, np.ndarray]) -> BundleStart:
    """:func:`bundle_start` from the relative orientation of a pair (no ``given``) or from the ``given`` poses."""
    xn = normalised(np.asarray(uv_px, float), camera_of_row)
    images = list(dict.fromkeys(image))
    names = list(dict.fromkeys(point))
    ii = np.array([images.index(i) for i in image]) if images else np.zeros(0, int)
    pidx = {n: j for j, n in enumerate(names)}
    pp = np.array([pidx[p] for p in point], int)
    rows_of = [np.flatnonzero(ii == k) for k in range(len(images))]
    sets = [set(pp[r].tolist()) for r in rows_of]
    # candidate pairs: the most shared points; of those the widest baseline (median parallax after E)
    pairs = sorted(((len(sets[a] & sets[b]), a, b) for a in range(len(images)) for b in range(a + 1, len(images))),
                   reverse=True)
    best = None
    for shared, a, b in ([] if given else pairs[:12]):
        if shared < _MIN_SHARED:
            break
        common = sorted(sets[a] & sets[b])
        ra = {pp[r]: r for r in rows_of[a]}
        rb = {pp[r]: r for r in rows_of[b]}
        xa = xn[[ra[j] for j in common]]
        xb = xn[[rb[j] for j in common]]
        rel = _relative(xa, xb)
        if rel is None:
            continue
        R, t, inl = rel
        da = np.column_stack([xa, np.ones(len(xa))])
        db = apply_transpose(R, np.column_stack([xb, np.ones(len(xb))]))
        cos = np.sum(da * db, 1) / np.linalg.norm(da, axis=1) / np.linalg.norm(db, axis=1)
        parallax = float(np.median(np.arccos(np.clip(cos[inl], -1, 1))))
        # enough parallax for a clear intersection, then as many common points as possible
        score = min(parallax, _GOOD_PARALLAX_RAD) * int(inl.sum())
        if best is None or score > best[0]:
            best = (score, a, b, R, t)
    if given:
        poses = {images.index(n): p for n, p in given.items()}
        notes = [f"outward from the {len(given)} given pose(s)"]
    elif best is None:
        raise GeometryError(f"no two of the {len(images)} free images share {_MIN_SHARED} points with a relative "
                            "orientation: they cannot be oriented from the images alone")
    else:
        _, a, b, R, t = best
        poses = {a: pose_vector(np.eye(3), np.zeros(3)), b: pose_from_opencv(cv2.Rodrigues(R)[0].reshape(3), t)}
        notes = [f"relative orientation of {images[a]} and {images[b]} ({len(sets[a] & sets[b])} common points, "
                 "essential matrix)"]
    first = len(poses)
    xyz = np.full((len(names), 3), np.nan)

    def triangulate():
        placed = np.array(sorted(poses))
        rows = np.concatenate([rows_of[k] for k in placed])
        origin, d = [], []
        for k in placed:
            o, dk = _rays(poses[k], xn[rows_of[k]])
            origin.append(o)
            d.append(dk)
        x, angle = intersect_rays(np.vstack(origin), np.vstack(d), pp[rows], len(names))
        cnt = np.bincount(pp[rows], minlength=len(names))
        new = np.isnan(xyz[:, 0]) & (cnt >= 2) & (angle > MIN_RAY_ANGLE_RAD) & np.isfinite(x[:, 0])
        xyz[new] = x[new]
        return int(new.sum())

    triangulate()
    unplaced = []
    todo = [k for k in range(len(images)) if k not in poses]
    while todo:
        seen = [(int(np.sum(np.isfinite(xyz[pp[rows_of[k]], 0]))), k) for k in todo]
        count, k = max(seen)
        if count < _MIN_RESECTION:
            unplaced = [images[j] for j in todo]
            break
        r = rows_of[k]
        known = np.isfinite(xyz[pp[r], 0])
        obj = xyz[pp[r[known]]].reshape(-1, 1, 3)
        img = xn[r[known]].reshape(-1, 1, 2)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, np.eye(3), None, reprojectionError=2e-3,
                                                 flags=cv2.SOLVEPNP_SQPNP)
        if ok and inl is not None and len(inl) >= _MIN_RESECTION:
            ok, rvec, tvec = cv2.solvePnP(obj[inl[:, 0]], img[inl[:, 0]], np.eye(3), None, rvec, tvec,
                                          useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            unplaced.append(images[k])
            todo.remove(k)
            continue
        poses[k] = pose_from_opencv(rvec.reshape(3), tvec.reshape(3))
        todo.remove(k)
        triangulate()
    if progress:
        progress(f"free images: {len(poses)} of {len(images)} oriented, {int(np.sum(np.isfinite(xyz[:, 0])))} "
                 "points placed from the images alone")
    notes.append(f"{len(poses) - first} image(s) resected, {int(np.sum(np.isfinite(xyz[:, 0])))} point(s) "
                 "intersected")
    return BundleStart({images[k]: p for k, p in poses.items()},
                       {n: xyz[j] for j, n in enumerate(names) if np.isfinite(xyz[j, 0])}, unplaced, notes,
                       list(given), bool(given))


def similarity_3d(local: np.ndarray, world: np.ndarray, scale: bool = True) -> tuple[float, np.ndarray, np.ndarray]:
    """(scale, R_world_local (3, 3), t (3,)) with ``world ~ scale R local + t`` in least squares (Umeyama's
    closed form, no reflection) for ``local``, ``world`` (n, 3), n >= 3 not on a line; without ``scale`` the
    scale is 1 (a rigid motion)."""
    L, W = np.asarray(local, float), np.asarray(world, float)
    lc, wc = L.mean(0), W.mean(0)
    A, B = L - lc, W - wc
    U, S, Vt = np.linalg.svd(B.T @ A / len(L))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / np.mean(np.sum(A * A, 1))) if scale else 1.0
    return s, R, wc - s * R @ lc


def to_world(start: BundleStart, known: dict[str, np.ndarray], bars: list[tuple[str, str, float]] = (),
             given: dict[str, np.ndarray] | None = None) -> BundleStart:
    """The start moved into the world: onto ``known`` points (name -> (3,) m) and the projection centres of
    the ``given`` poses (image -> pose vector (6,), world frame; at least 3 places, a 3-D similarity), else onto
    the one given pose (its rotation and centre; scaled by the bars), else scaled by the scale ``bars`` ((from,
    to, length m)) whose ends it placed, else as it is (a free network's frame).  The given poses keep their
    values.  A start already in the world frame is returned as it is."""
    if start.world:
        return start
    given = {n: np.asarray(p, float) for n, p in (given or {}).items() if n in start.poses}
    shared = [n for n in start.points if n in known]
    notes = list(start.notes)
    local = [start.points[n] for n in shared] + [start.poses[n][:3] for n in given]
    world = [known[n] for n in shared] + [given[n][:3] for n in given]
    if len(local) >= 3 and np.linalg.matrix_rank(np.array(local) - np.mean(local, axis=0), tol=1e-9) >= 2:
        s, R, t = similarity_3d(np.array(local), np.array(world))
        notes.append(f"moved onto {len(shared)} point(s) located otherwise"
                     + (f" and {len(given)} given projection centre(s)" if given else "") + " (3-D similarity)")
    else:
        ratios = [length / np.linalg.norm(start.points[a] - start.points[b]) for a, b, length in bars
                  if a in start.points and b in start.points]
        s, R, t = (float(np.mean(ratios)) if ratios else 1.0), np.eye(3), np.zeros(3)
        notes.append(f"scaled by {len(ratios)} scale bar(s)" if ratios else "in the first image's frame, baseline 1")
        if given:
            # one given pose: the reconstruction's rotation and centre of that image become the given ones
            n = next(iter(given))
            R_local, c_local = pose_matrices(start.poses[n])
            R_given, c_given = pose_matrices(given[n])
            R = R_given @ R_local.T
            t = c_given - s * R @ c_local
            notes.append(f"placed by the given pose of {n}")
    points = {n: s * R @ x + t for n, x in start.points.items()}
    poses = {}
    for name, pose in start.poses.items():
        R_wc, c = pose_matrices(pose)
        poses[name] = given[name] if name in given else pose_vector(R @ R_wc, s * R @ c + t)
    return BundleStart(poses, points, list(start.unplaced), notes, list(start.given), True)
