"""Kind ``scale-bar``: the calibrated length between two targets of a scale bar (or any two marked points).

A scale bar gives a photogrammetric network its scale where no distance meter and no control does: its two
targets are points (imaged like any other), and the bar's certified length is an observation of the
distance between them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from theograph.factors.geodetic import SlopeDistances
from theograph.kinds._twopoint import BAR_FROM, BAR_TO, TwoPointKind, TwoPointObservations
from theograph.kinds.base import ResidualSpec


@dataclass
class ScaleBarObservations(TwoPointObservations):
    kind: ClassVar[str] = "scale-bar"


class ScaleBarKind(TwoPointKind):
    name = "scale-bar"
    title = "the certified length between the two targets of a scale bar"
    constrains = "the scale of the network (the distance between the two targets)"
    quantity = "length"
    value = "length"
    value_doc = "the bar's certified length between its targets' centres"
    family = SlopeDistances
    positive = True
    plausible = "distance"
    residuals = ResidualSpec("scale", "m", ("",), "computed minus certified length")
    table_class = ScaleBarObservations
    ends = (BAR_FROM, BAR_TO)


KIND = ScaleBarKind()
