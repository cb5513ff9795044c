"""Visualisation with rerun.  Imported only by the command line and by users, never by the core.

``record(result_or_path, rrd_path, confidence=0.95, problem=None)`` writes a recording of a result: the
world frame (ENU, m) with stations and their axes, the frustum of every image at its encoder pose, rays
to the targets, control and tie points with confidence ellipsoids, observed vs reprojected points and
magnified residuals per image and per sensor, the solver's convergence on an ``iteration`` timeline and
intersected trajectories on a ``time`` timeline.  See docs/visualisation.md.

Modules: :mod:`~theograph.viz.scene` (what to show, plain numpy, no rerun), :mod:`~theograph.viz.geometry`
(ellipsoids, quaternions, scales), :mod:`~theograph.viz.colors`, :mod:`~theograph.viz.layers` (one function
per layer), :mod:`~theograph.viz.recording` (the whole file), :mod:`~theograph.viz.readback` (rerun's
reader).  Names are loaded on first use, so ``theograph.viz.scene`` works without importing rerun.
"""

from __future__ import annotations

from theograph.lazy import lazy_exports

_EXPORTS = {
    "record": "recording", "record_result": "recording", "write_scene": "recording",
    "log_scene": "recording", "blueprint": "recording", "spawn_viewer": "recording",
    "scene_from": "scene", "merge": "scene", "observations_section": "scene", "Scene": "scene", "Trajectory": "scene",
    "confidence_ellipsoids": "geometry", "confidence_scale": "geometry",
    "read_recording": "readback", "Recording": "readback",
    "Style": "layers", "style_for": "layers", "log_world": "layers", "log_stations": "layers",
    "log_points": "layers", "log_rays": "layers", "log_images": "layers", "log_sensors": "layers",
    "log_convergence": "layers", "log_direction_uncertainty": "layers", "log_trajectories": "layers", "log_summary": "layers",
}

__all__ = list(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
