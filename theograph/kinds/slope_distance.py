"""Kind ``slope-distance`` (also ``distance``): EDM or laser distances from an instrument to a target.

From a theodolite-camera station the distance meter is taken as centred on the rotation centre (the
intersection of the axes, as in a total station); instrument and target heights are along world z."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from theograph.factors.geodetic import SlopeDistances
from theograph.kinds._twopoint import TwoPointKind, TwoPointObservations
from theograph.kinds.base import ResidualSpec


@dataclass
class SlopeDistanceObservations(TwoPointObservations):
    kind: ClassVar[str] = "slope-distance"


class SlopeDistanceKind(TwoPointKind):
    name = "slope-distance"
    aliases = ("distance",)
    title = "slope distance: instrument (its rotation centre, plus the instrument height) to target"
    constrains = "the distance between the places (with directions: polar points)"
    quantity = "length"
    value = "dist"
    value_doc = "slope distance from the instrument (rotation centre plus instrument height) to the target"
    family = SlopeDistances
    heights = True
    ppm = True
    positive = True
    plausible = "distance"
    approximation = "s-distance"
    residuals = ResidualSpec("distance", "m", ("",), "computed minus observed slope-distance")
    table_class = SlopeDistanceObservations

    def ranges(self, obs):
        return list(zip(obs.frm, obs.to, obs.value.tolist()))


KIND = SlopeDistanceKind()
