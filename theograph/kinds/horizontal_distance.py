"""Kind ``horizontal-distance``: horizontal distance between two places."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from theograph.factors.geodetic import HorizontalDistances
from theograph.kinds._twopoint import TwoPointKind, TwoPointObservations
from theograph.kinds.base import ResidualSpec


@dataclass
class HorizontalDistanceObservations(TwoPointObservations):
    kind: ClassVar[str] = "horizontal-distance"


class HorizontalDistanceKind(TwoPointKind):
    name = "horizontal-distance"
    title = "horizontal distance between two places"
    constrains = "their distance in plan"
    quantity = "length"
    value = "dist"
    value_doc = "horizontal distance between the places"
    family = HorizontalDistances
    heights = False
    ppm = True
    positive = True
    plausible = "distance"
    approximation = "distance"
    residuals = ResidualSpec("distance", "m", ("",), "computed minus observed horizontal-distance")
    table_class = HorizontalDistanceObservations


KIND = HorizontalDistanceKind()
