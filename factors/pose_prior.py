"""A free image's given exterior orientation as a prior: its projection centre and its omega, phi, kappa
(GNSS/INS, an earlier adjustment), each with its sigma or none.

The rotation's residual is the turn from the given rotation to the estimated one, not a difference of
rotation vectors: the pose's rotation vector is kept at most a half turn long, so near a half turn two
vectors of nearly the same rotation differ by nearly a full turn, and a nadir image is there (omega, phi,
kappa near 0: R_world_camera turns the photo frame's z up into the camera's z forward, a half turn about x).  The turn ``theta = Log(R R_given^T)`` (world frame, rad) is expressed in omega, phi, kappa at the
given angles, ``d = B theta`` with ``B`` the inverse of their turn axes, so that each angle's sigma applies
to its own component and an angle without a sigma is simply left out.

Residual rows per image (the ``k`` given components, in this order): ``x, y, z`` (m, estimated minus given)
and ``omega, phi, kappa`` (rad), whitened by the sigmas.  One observation of dimension ``k``.
"""

from __future__ import annotations

import numpy as np
from theograph.factors.base import FactorFamily, Linearized

from theograph.errors import InputError
from theograph.model.free_camera import N_POSE, POSE_INDEX, pose_from_opk, world_turn_jacobian_opk
from theograph.rotations import exp_so3, left_jacobian_so3, log_so3
from theograph.units import deg_from_rad

COMPONENTS = ("x", "y", "z", "omega", "phi", "kappa")
UNITS = ("m", "m", "m", "rad", "rad", "rad")
_ROT = slice(POSE_INDEX["rx"], POSE_INDEX["rz"] + 1)
_XYZ = slice(POSE_INDEX["x"], POSE_INDEX["z"] + 1)


class PosePrior(FactorFamily):
    """The prior of one image's pose variable ``image``: centre ``p_world`` (3,) m and ``opk_rad`` (3,)
    (omega, phi, kappa of R_world_photo), with ``sigma`` (6,) m, m, m, rad, rad, rad; NaN: that component
    has no prior (at least one must have one)."""

    group = "priors"
    unit = "internal"
    is_prior = True

    def __init__(self, image: str, p_world, opk_rad, sigma, *, name: str | None = None):
        self.image = str(image)
        self.name = name or f"pose prior {self.image}"
        self.p = np.asarray(p_world, float).reshape(-1)
        self.opk = np.asarray(opk_rad, float).reshape(-1)
        sigma = np.asarray(sigma, float).reshape(-1)
        if self.p.shape != (3,) or self.opk.shape != (3,) or sigma.shape != (6,):
            raise InputError(f"{self.name}: a pose prior needs a centre (3,), omega/phi/kappa (3,) and six sigmas; "
                             f"got shapes {self.p.shape}, {self.opk.shape} and {sigma.shape}")
        if not (np.all(np.isfinite(self.p)) and np.all(np.isfinite(self.opk))):
            raise InputError(f"{self.name}: the given pose must be finite, got {self.p.tolist()} and {self.opk.tolist()}")
        self.keep = np.flatnonzero(np.isfinite(sigma))
        if self.keep.size == 0 or np.any(sigma[self.keep] <= 0):
            raise InputError(f"{self.name}: the sigmas given must be positive and at least one given, got {sigma.tolist()}")
        self.sigma = sigma
        pose = pose_from_opk(*self.opk, self.p)
        self.R_given = exp_so3(pose[_ROT])  # R_world_camera
        axes = world_turn_jacobian_opk(*self.opk)
        if self.keep.max() >= 3:
            if np.linalg.cond(axes) > 1e8:
                raise InputError(f"{self.name}: phi = {float(deg_from_rad(self.opk[1])):.6g} deg is a gimbal lock of omega, phi, "
                                 "kappa: only omega + kappa (or omega - kappa) is defined there, so their sigmas "
                                 "cannot be applied; give the rotation no prior (leave its sigmas empty)")
        self.B = np.linalg.inv(axes) if self.keep.max() >= 3 else None  # world turn -> omega, phi, kappa
        self.W = np.diag(1.0 / sigma[self.keep])
        self._idx = None

    def __len__(self):
        return 1

    @property
    def dim(self):
        return int(self.keep.size)

    @property
    def components(self) -> tuple[str, ...]:
        return tuple(COMPONENTS[c] for c in self.keep)

    def labels(self):
        return [self.name]

    def row_labels(self) -> list[str]:
        return [f"{self.name}: {self.image}.{c}" for c in self.components]

    def row_units(self) -> list[str]:
        return [UNITS[c] for c in self.keep]

    def whitening(self, problem) -> np.ndarray:
        return self.W[None]

    def _variable(self, problem):
        if self._idx is None or self._idx[0] is not problem:
            var = problem.by_name.get(self.image)
            if var is None or var.kind != "pose":
                got = "no such variable" if var is None else f"a {var.kind}"
                raise InputError(f"{self.name}: {self.image!r} must be a free image's pose, got {got}")
            self._idx = (problem, var.index)
        return problem.variables[self._idx[1]]

    def evaluate(self, problem, jacobians: bool = True) -> Linearized:
        var = self._variable(problem)
        pose = problem.value(var)
        w = pose[_ROT]
        full = np.zeros(6)
        full[:3] = pose[_XYZ] - self.p
        theta = None
        if self.B is not None:
            theta = log_so3(exp_so3(w) @ self.R_given.T)  # the world-frame turn from the given rotation
            full[3:] = self.B @ theta
        raw = full[self.keep][None, :]
        r = raw @ self.W.T
        if not jacobians:
            return Linearized(r, raw)
        J = np.zeros((6, N_POSE))
        J[:3, _XYZ] = np.eye(3)
        if theta is not None:
            # exp(w + dw) R_given^T ~ exp(Jl(w) dw) exp(theta): d theta = Jl(theta)^-1 Jl(w) dw
            J[3:, _ROT] = self.B @ np.linalg.solve(left_jacobian_so3(theta), left_jacobian_so3(w))
        return Linearized(r, raw, [(np.array([var.index]), (self.W @ J[self.keep])[None])])

    def observation_record(self, problem) -> dict:
        return {"name": self.name, "kind": "pose-prior", "image": self.image, "xyz_m": self.p.tolist(),
                "omega_phi_kappa_rad": self.opk.tolist(),
                "sigma": [None if not np.isfinite(s) else float(s) for s in self.sigma], "labels": self.labels()}
