"""The true pointing of a simulated two-axis device: slewing to targets, or following a trajectory."""

from __future__ import annotations

import math
from collections.abc import Callable

from theograph.units import rad_from_deg, wrap_pi


class SlewAxes:
    """Two axes (a, e) [rad] that move at ``rate_rad_s`` (each axis on its own) towards a target.

    ``trajectory(t_s) -> (a_rad, e_rad)``, if given, drives the axes until the first :meth:`set_target`.
    With ``shortest_a`` the first axis takes the shorter way round (a continuous pan axis); otherwise both
    move along the number line (axes with end stops).
    """

    def __init__(self, a_rad: float = 0.0, e_rad: float = 0.0, *, rate_rad_s: float = float(rad_from_deg(500.0)),
                 trajectory: Callable[[float], tuple[float, float]] | None = None, shortest_a: bool = True):
        self.rate = rate_rad_s
        self.trajectory = trajectory
        self.shortest_a = shortest_a
        self._start = (a_rad, e_rad)
        self._target = (a_rad, e_rad)
        self._t_start = 0.0

    def _delta(self) -> tuple[float, float]:
        da = self._target[0] - self._start[0]
        if self.shortest_a:
            da = float(wrap_pi(da))
        return da, self._target[1] - self._start[1]

    def pose(self, t_s: float) -> tuple[float, float]:
        if self.trajectory is not None:
            return self.trajectory(t_s)
        dt = max(0.0, t_s - self._t_start)
        out = []
        for start, d in zip(self._start, self._delta()):
            step = min(abs(d), self.rate * dt)
            out.append(start + math.copysign(step, d))
        return out[0], out[1]

    def arrival_s(self) -> float:
        """Device time at which the current target is reached."""
        if self.trajectory is not None:
            return self._t_start
        return self._t_start + max(abs(d) for d in self._delta()) / self.rate

    def target(self, t_s: float) -> tuple[float, float]:
        """Where the axes are going (where they are, while a trajectory drives them)."""
        return self.pose(t_s) if self.trajectory is not None else self._target

    def set_target(self, a_rad: float, e_rad: float, t_s: float):
        self._start = self.pose(t_s)
        self.trajectory = None
        self._target = (a_rad, e_rad)
        self._t_start = t_s
