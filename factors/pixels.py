"""What the families of pixel measurements share: image noise, encoder noise propagated into it, the
Jacobian slots of a :class:`~theograph.model.instrument.Projection`, and residuals as angles.

A pixel family's observations name a station, the camera, and the camera's mount on that station (by
default the mount named :func:`~theograph.model.parameters.mount_name` of the two).  Its measurement noise
is ``sigma_px`` (scalar, (M,), (M, 2) or covariances (M, 2, 2)); encoder (turntable) noise
``reading_sigma_rad`` (scalar, (2,) or (M, 2)) is propagated into the pixel covariance through the model's
exact Jacobian and held between reweightings (:class:`~theograph.factors.base.FactorFamily`).
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import Linearized, NamedFamily, estimated_columns, shared_distortion, whitening_from_sigma

from theograph.errors import InputError
from theograph.model.parameters import INTRINSIC_INDEX, N_MOUNT, N_STATION, camera_size, mount_name
from theograph.rotations import apply


def default_mounts(station, camera, n: int) -> list[str]:
    """The mount names (n) of ``camera`` on ``station`` (each one name or n names)."""
    st = [station] * n if isinstance(station, str) else list(station)
    cam = [camera] * n if isinstance(camera, str) else list(camera)
    if len(st) != n or len(cam) != n:
        raise InputError(f"expected {n} station and camera names, got {len(st)} and {len(cam)}")
    made = {}  # a mount name per distinct (station, camera): a large family has few of them
    return [made.get(sc) or made.setdefault(sc, mount_name(*sc)) for sc in zip(st, cam)]


class PixelFamily(NamedFamily):
    """Base of the families whose observations are pixels: subclasses set ``roles`` (with ``station``,
    ``mount`` and ``camera`` first) and implement :meth:`predict` returning a Projection."""

    unit = "px"
    problem_caches = NamedFamily.problem_caches + ("_columns",)
    # Projection attribute of each role's Jacobian
    slot_of_role = {"station": "d_station", "mount": "d_mount", "camera": "d_camera", "point": "d_point",
                    "readings": "d_read"}

    def _pixels(self, name: str, uv: np.ndarray, sigma_px, reading_sigma_rad) -> None:
        m = uv.shape[0]
        self.W = whitening_from_sigma(sigma_px, m, 2)
        d = np.diagonal(self.W, axis1=1, axis2=2)  # W is triangular: W^T W is singular where d^2 underflows
        if not np.all(np.prod(d * d, axis=1) > 0):
            raise np.linalg.LinAlgError(f"{name}: a pixel weight 1/sigma^2 is zero in double precision")
        self.pixel_cov = self.reading_cov = None  # the pixel covariance is needed only beside reading noise
        if reading_sigma_rad is not None:
            rs = np.asarray(reading_sigma_rad, float)
            try:
                rs = np.broadcast_to(rs, (m, 2))
            except ValueError:
                raise InputError(f"{name}: reading_sigma_rad must be a scalar, (2,) or ({m}, 2); got shape "
                                 f"{rs.shape}") from None
            if np.any(rs < 0) or not np.all(np.isfinite(rs)):
                raise InputError(f"{name}: reading sigmas must be finite and >= 0; got {rs.min()!r}..{rs.max()!r}")
            self.reading_cov = rs**2
            self.pixel_cov = np.linalg.inv(np.swapaxes(self.W, 1, 2) @ self.W)
        diagonal = not (np.any(self.W[:, 0, 1] != 0.0) or np.any(self.W[:, 1, 0] != 0.0))
        self._diagonal_w = np.stack([self.W[:, 0, 0], self.W[:, 1, 1]], axis=-1) if diagonal else None

    def __len__(self):
        return self.uv.shape[0]

    @property
    def dim(self):
        return 2

    @property
    def components(self) -> tuple[str, ...]:
        return ("u", "v")

    @property
    def reweighted(self) -> bool:
        # encoder noise propagated through the model: the pixel covariance depends on the state
        return self.reading_cov is not None

    def _derived(self, problem, indices):
        """Per problem: the cameras' distortion model and the unique stations, mounts and cameras with
        each observation's row among them (their constant work is done once per row)."""
        st, mt, cam = indices[:3]
        out = [shared_distortion(problem, cam, self.name)]
        for idx in (st, mt, cam):
            u, local = np.unique(idx, return_inverse=True)
            out += [u, local.reshape(-1)]
        return tuple(out)

    def _instrument(self, problem, estimated_only: bool):
        """Station, mount and camera rows, their indices and (``estimated_only``) the wanted columns."""
        distortion, st_u, st_l, mt_u, mt_l, cam_u, cam_l = self.derived(problem)
        rows = dict(station=problem.gather(st_u, N_STATION), mount=problem.gather(mt_u, N_MOUNT),
                    camera=problem.gather(cam_u, camera_size(distortion)),
                    station_index=st_l, mount_index=mt_l, camera_index=cam_l)
        if estimated_only:
            rows.update(zip(("station_columns", "mount_columns", "camera_columns"),
                            self._estimated_columns(problem)[1:]))
        return distortion, rows

    def _estimated_columns(self, problem) -> tuple:
        """(structure, the station's, mount's and camera's estimated columns): made once per structure
        (a changed mask makes a new one)."""
        st = problem.structure
        cached = getattr(self, "_columns", None)
        if cached is None or cached[0] is not st:
            _, st_u, _, mt_u, _, cam_u, _ = self.derived(problem)
            cached = self._columns = (st, estimated_columns(problem, st_u), estimated_columns(problem, mt_u),
                                      estimated_columns(problem, cam_u))
        return cached

    def predict(self, problem, jacobians: bool = True, estimated_only: bool = False):
        raise NotImplementedError

    def whitening(self, problem) -> np.ndarray:
        """Per-observation whitening (M, 2, 2): ``L^-1`` of the pixel covariance, plus (with reading noise)
        the encoder noise propagated through the model, held since the last :meth:`reweight`."""
        return self.held_whitening(problem) if self.reading_cov is not None else self.W

    def whitening_at(self, problem) -> np.ndarray:
        d_read = self.predict(problem, jacobians=True).d_read
        cov = self.pixel_cov + (d_read * self.reading_cov[:, None, :]) @ np.swapaxes(d_read, 1, 2)
        return np.linalg.inv(np.linalg.cholesky(cov))

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        indices = self.indices(problem)
        pr = self.predict(problem, jacobians=jacobians, estimated_only=True)
        raw = pr.uv - self.uv
        roles = [(idx, self.slot_of_role[role]) for idx, (role, _) in zip(indices, self.roles) if idx is not None]
        if self.reading_cov is None and self._diagonal_w is not None:
            # Diagonal whitening (independent u, v sigmas): scale rows instead of 2x2 products.
            w = self._diagonal_w
            r = raw * w
            if not jacobians:
                return Linearized(r, raw)
            wj = w[:, :, None]
            _, _, mcols, ccols = self._estimated_columns(problem)
            estimated = {"d_mount": mcols.any(), "d_camera": ccols.any()}
            slots = []
            for idx, attr in roles:
                J = getattr(pr, attr)
                # The prediction's arrays are this call's own: whiten them in place (at 1e5 observations the
                # station Jacobian alone is 34 MB).  A fixed variable's Jacobian is all zeros: no slot matrix.
                slots.append((idx, np.multiply(J, wj, out=J) if estimated.get(attr, True) else None))
            return Linearized(r, raw, slots)
        W = self.whitening(problem)
        r = apply(W, raw)
        if not jacobians:
            return Linearized(r, raw)
        return Linearized(r, raw, [(idx, W @ getattr(pr, attr)) for idx, attr in roles])

    def angular_arcsec(self, problem, raw: np.ndarray) -> np.ndarray:
        """Residuals as angles (M, 2) arcsec: ``atan(du / fx), atan(dv / fy)`` (document 000 eq 33)."""
        from theograph.units import arcsec_from_rad

        distortion, rows = self._instrument(problem, False)
        cam = rows["camera"][rows["camera_index"]]
        fx = cam[:, INTRINSIC_INDEX["focal_px"]]
        fy = fx * cam[:, INTRINSIC_INDEX["aspect"]]
        return arcsec_from_rad(np.arctan(raw / np.stack([fx, fy], axis=-1)))
