"""Kind ``azimuth``: azimuth (clockwise from north) from one place to another."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from theograph.factors.geodetic import Azimuths
from theograph.kinds._twopoint import TwoPointKind, TwoPointObservations
from theograph.kinds.base import ResidualSpec


@dataclass
class AzimuthObservations(TwoPointObservations):
    kind: ClassVar[str] = "azimuth"


class AzimuthKind(TwoPointKind):
    name = "azimuth"
    title = "azimuth (clockwise from north) from one place to another"
    constrains = "the network's orientation"
    quantity = "angle"
    value = "azimuth"
    value_doc = "azimuth clockwise from north (world +y)"
    family = Azimuths
    heights = False
    ppm = False
    positive = False
    circular = True
    approximation = "azimuth"
    residuals = ResidualSpec("azimuth", "rad", ("",), "computed minus observed azimuth")
    table_class = AzimuthObservations


KIND = AzimuthKind()
