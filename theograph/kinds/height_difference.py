"""Kind ``height-difference``: levelled height difference z(to) - z(from)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from theograph.factors.geodetic import HeightDifferences
from theograph.kinds._twopoint import TwoPointKind, TwoPointObservations
from theograph.kinds.base import ResidualSpec


@dataclass
class HeightDifferenceObservations(TwoPointObservations):
    kind: ClassVar[str] = "height-difference"


class HeightDifferenceKind(TwoPointKind):
    name = "height-difference"
    aliases = ("levelling",)
    title = "levelled height difference z(to) - z(from)"
    constrains = "the places' heights relative to each other"
    quantity = "length"
    value = "dh"
    value_doc = "height difference z_to - z_from"
    family = HeightDifferences
    heights = False
    ppm = False
    positive = False
    approximation = "dh"
    residuals = ResidualSpec("levelling", "m", ("",), "computed minus observed height-difference")
    table_class = HeightDifferenceObservations


KIND = HeightDifferenceKind()
