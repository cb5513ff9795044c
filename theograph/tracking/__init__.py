"""Live tracking of a moving target from several theodolite-cameras (docs/tracking.md).

:mod:`~theograph.tracking.detection` (the target in a frame), :mod:`~theograph.tracking.motion` (the GTSAM
motion graph: ISAM2 and a batch smoother), :mod:`~theograph.tracking.tracker` (frames and readings to epochs
and estimates), :mod:`~theograph.tracking.simulation` (a simulated range), :mod:`~theograph.tracking.config`
(configuration files and replay of recorded stations), :mod:`~theograph.tracking.output` (files, figures).
"""
