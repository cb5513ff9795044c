"""Geodesy at the edges: CRS input via pyproj, local east-north-up frames, grid factors, angle parsing.

Everything inside theograph happens in a local right-handed z-up frame (ENU).  This package connects
that frame to the world: :class:`LocalFrame` moves points and covariances between any CRS pyproj reads
and the frame; :mod:`~theograph.geodesy.grid` gives convergence, scale factors and bearing conversions of
map grids; :func:`parse_angle` reads angles typed by people.  PROJ's network access is switched off
on import when pyproj is loaded already, else when :mod:`~theograph.geodesy.crs` is imported, which every
module here that uses pyproj does first (no grid is ever downloaded).  See docs/geodesy.md.
"""

import importlib
import sys

from theograph.lazy import lazy_exports

# Where each name lives: the submodules are imported when a name is first asked for, so that reading angles
# (observation kinds, the command line) does not import pyproj.
_SOURCES = {
    "angles": ("ANGLE_TEXT_UNITS", "parse_angle"),
    "crs": ("as_crs", "checked_transformer"),
    "ellipsoid": ("Ellipsoid", "J_ecef_geodetic", "R_ecef_enu", "ecef_from_geodetic", "geodetic_from_ecef",
                  "radii_of_curvature"),
    "frame": ("COV_UNITS", "LocalFrame"),
    "grid": ("GridFactors", "azimuth_from_grid_bearing", "geodesic_inverse", "grid_bearing_from_azimuth",
             "grid_factors", "meridian_convergence_rad", "point_scale_factor"),
}
_MODULE_OF = {name: module for module, names in _SOURCES.items() for name in names}


__getattr__, __dir__ = lazy_exports(__name__, _MODULE_OF)


if "pyproj" in sys.modules:  # loaded already (by the caller): switch its network off now, as crs does
    importlib.import_module(f"{__name__}.crs")


__all__ = [
    "ANGLE_TEXT_UNITS", "COV_UNITS", "Ellipsoid", "GridFactors", "J_ecef_geodetic", "LocalFrame", "R_ecef_enu",
    "as_crs", "azimuth_from_grid_bearing", "checked_transformer", "ecef_from_geodetic", "geodesic_inverse",
    "geodetic_from_ecef", "grid_bearing_from_azimuth", "grid_factors", "meridian_convergence_rad",
    "parse_angle", "point_scale_factor", "radii_of_curvature",
]
