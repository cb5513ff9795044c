"""Kind ``zenith-angle``: zenith angle (0 up, 90 deg level) from the instrument to the target."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from theograph.factors.geodetic import ZenithAngles
from theograph.kinds._twopoint import TwoPointKind, TwoPointObservations
from theograph.kinds.base import ResidualSpec


@dataclass
class ZenithAngleObservations(TwoPointObservations):
    kind: ClassVar[str] = "zenith-angle"


class ZenithAngleKind(TwoPointKind):
    name = "zenith-angle"
    title = "zenith angle (0 up, 90 deg level) from the instrument to the target"
    constrains = "their height difference relative to their distance"
    quantity = "angle"
    value = "zenith"
    value_doc = "zenith angle from the instrument to the target (0 = up)"
    family = ZenithAngles
    heights = True
    ppm = False
    positive = False
    plausible = "zenith"
    approximation = "z-angle"
    residuals = ResidualSpec("zenith", "rad", ("",), "computed minus observed zenith-angle")
    table_class = ZenithAngleObservations


KIND = ZenithAngleKind()
