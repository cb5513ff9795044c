"""A simulated camera on a simulated head: frames rendered from the instrument model while the head moves.

Behind the :class:`~theograph.instruments.camera.Camera` interface, on a simulated clock (no sleeping): frame
k is exposed from ``t0_s + k / fps - exposure_s / 2`` to ``t0_s + k / fps + exposure_s / 2``.  Its image is
the target (a pixel-integrated Gaussian spot, :func:`theograph.targets.render_gaussian_spot`) projected
through the true instrument (:func:`theograph.model.project`) at the head's true readings, averaged over
``blur_steps`` instants of the exposure (motion blur), on a sky of ``background_dn`` with its photon and
read noise, the spot with its own photon noise (:func:`theograph.targets.add_noise`).  The frame's time stamp is the true mid-exposure time plus Gaussian
``jitter_s``; it arrives ``delivery_s`` after the exposure ends.

Faults: ``drop_rate`` (each frame lost with that probability), ``offline`` intervals (no frames at all),
``hidden`` intervals (frames without the target: lost from view).  :attr:`SimulatedCamera.log` keeps what
happened to every frame ('delivered', 'dropped', 'offline') with its true time and, when the target was in
the frame, its true pixel position.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from theograph.errors import InputError
from theograph.instruments.camera import Frame
from theograph.instruments.simulated_head import SimulatedSource, within
from theograph.model import project


@dataclass(frozen=True)
class FrameTruth:
    """What the simulation did with frame ``index``: ``status`` 'delivered', 'dropped' or 'offline';
    ``t_s`` the true mid-exposure time [s]; ``uv_px`` (2,) the target's true position (None when hidden or
    outside the image)."""

    index: int
    t_s: float
    status: str
    uv_px: np.ndarray | None


class SimulatedCamera(SimulatedSource):
    """A camera on a station whose head follows ``head(t_s (n,)) -> (a_rad (n,), e_rad (n,))`` (true raw
    readings), looking at a target at ``target(t_s (n,)) -> (n, 3)`` world m.

    station, mount, camera: the true instrument's parameter vectors (15,), (6,), (K,) in internal units;
    distortion: its lens model.  size_px: (width, height).  fps, exposure_s, t0_s, duration_s: the frame
    timing (frames while ``k / fps <= duration_s``).  spot_sigma_px, peak_dn, background_dn, read_noise_dn,
    photon: the spot and the noise (grey values, 8-bit frames).  drop_rate, jitter_s, delivery_s, offline,
    hidden: faults and timing (module docstring).  seed: the generator of every random choice.
    """

    def __init__(self, station, mount, camera, head: Callable, target: Callable, *, distortion: str = "brown",
                 size_px=(256, 192), fps: float = 50.0, exposure_s: float = 1e-3, t0_s: float = 0.0,
                 duration_s: float = 10.0, spot_sigma_px: float = 1.2, peak_dn: float = 160.0,
                 background_dn: float = 20.0, read_noise_dn: float = 2.0, photon: bool = True,
                 blur_steps: int = 3, drop_rate: float = 0.0, jitter_s: float = 0.0, delivery_s: float = 2e-3,
                 offline=(), hidden=(), seed: int = 0, name: str = "sim"):
        if not fps > 0 or not (0 <= exposure_s < 1.0 / fps):
            raise InputError(f"need fps > 0 and 0 <= exposure_s < 1/fps, got fps={fps!r}, exposure_s={exposure_s!r}")
        if not 0 <= drop_rate < 1:
            raise InputError(f"drop_rate must be in [0, 1), got {drop_rate!r}")
        self.station = np.asarray(station, float)
        self.mount = np.asarray(mount, float)
        self.camera = np.asarray(camera, float)
        self.distortion = distortion
        self.head, self.target = head, target
        self.width, self.height = (int(x) for x in size_px)
        self.fps, self.exposure_s, self.t0_s, self.duration_s = float(fps), float(exposure_s), float(t0_s), duration_s
        self.spot_sigma_px, self.peak_dn, self.background_dn = spot_sigma_px, peak_dn, background_dn
        self.read_noise_dn, self.photon, self.blur_steps = read_noise_dn, photon, max(1, int(blur_steps))
        self.drop_rate, self.jitter_s, self.delivery_s = drop_rate, jitter_s, delivery_s
        self.offline, self.hidden = list(offline), list(hidden)
        self.rng = np.random.default_rng(seed)
        self.name = name
        self.log: list[FrameTruth] = []
        self._rate = self.fps

    @property
    def source(self) -> str:
        return f"simulated:{self.name}"

    def true_uv(self, t_s) -> np.ndarray:
        """The target's true image position (n, 2) px at times (n,) (NaN behind the camera)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        a, e = self.head(t)
        n = t.size
        pr = project(np.broadcast_to(self.station, (n, self.station.size)), np.broadcast_to(self.mount, (n, 6)),
                     np.broadcast_to(self.camera, (n, self.camera.size)), a, e, self.target(t), self.distortion,
                     jacobians=False, check_depth=False)
        return pr.uv

    def _render(self, t_mid: float, visible: bool):
        """The frame (uint8) and the target's true mid-exposure position (or None).  The spot is drawn into a
        patch around it; the sky's photon and read noise (Gaussian of the same variance, it is bright enough)
        over the whole frame."""
        from theograph.targets import add_noise, render_gaussian_spot

        bg = float(self.background_dn)
        img = bg + math.sqrt(bg * self.photon + self.read_noise_dn ** 2) * self.rng.standard_normal(
            (self.height, self.width), dtype=np.float32)
        uv_mid = None
        if visible:
            offs = (np.arange(self.blur_steps) + 0.5) / self.blur_steps - 0.5 if self.blur_steps > 1 else np.zeros(1)
            uvs = self.true_uv(t_mid + np.append(offs, 0.0) * self.exposure_s)
            uvs, uv_mid = uvs[:-1], uvs[-1]
            half = int(math.ceil(5 * self.spot_sigma_px)) + 2
            inside = (np.isfinite(uvs).all() and half <= uv_mid[0] <= self.width - 1 - half
                      and half <= uv_mid[1] <= self.height - 1 - half)
            if inside:
                u0, v0 = int(round(uv_mid[0])) - half, int(round(uv_mid[1])) - half
                patch = np.zeros((2 * half + 1, 2 * half + 1))
                flux = 2 * math.pi * self.spot_sigma_px ** 2 * self.peak_dn / len(uvs)
                for uv in uvs:
                    patch = render_gaussian_spot(patch.shape, uv - [u0, v0], self.spot_sigma_px, flux=flux,
                                                 image=patch)
                # the spot's own photon noise on top of the sky's
                spot = add_noise(patch, self.rng, photon=self.photon) if self.photon else patch
                img[v0:v0 + patch.shape[0], u0:u0 + patch.shape[1]] += spot
            else:
                uv_mid = None
        return np.clip(np.rint(img), 0, 255).astype(np.uint8), uv_mid

    def _lost(self, k: int, t_s: float, status: str) -> None:
        self.log.append(FrameTruth(k, t_s, status, None))

    def _make(self, k: int, t: float):
        """(arrival, frame k) or None when it is dropped."""
        if self.drop_rate and self.rng.random() < self.drop_rate:
            self._lost(k, t, "dropped")
            return None
        img, uv = self._render(t, not within(self.hidden, t))
        stamp = t + (self.rng.normal(0.0, self.jitter_s) if self.jitter_s > 0 else 0.0)
        self.log.append(FrameTruth(k, t, "delivered", uv))
        arrival = t + 0.5 * self.exposure_s + self.delivery_s
        return arrival, Frame(img, k, float(stamp), self.exposure_s, float(arrival), float(self.jitter_s),
                              self.source)
