"""Write a whole recording (.rrd) of a result with no viewer present, and optionally open a viewer on it."""

from __future__ import annotations

import errno
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from theograph.viz import layers
from theograph.viz.scene import Scene, merge, scene_from

from theograph.errors import InputError, TheographError
from theograph.files.output import write_atomic
from theograph.progress import counting

APPLICATION_ID = "theograph"


def blueprint(scene: Scene) -> rrb.Blueprint:
    """The default layout: the 3-D world beside the summary, the sensor views and the time series."""
    right = [rrb.TextDocumentView(origin="summary", name="summary")]
    if any(s.convergence is not None for s in scene.solves):
        right.append(rrb.TimeSeriesView(origin="convergence", name="convergence"))
    if any(t.cov_m2 is not None for t in scene.trajectories):
        right.append(rrb.TimeSeriesView(origin="trajectories", name="trajectory sigma"))
    bottom = []
    if scene.images is not None:
        bottom = [rrb.Spatial2DView(origin=f"sensor/{layers.part(c)}", name=f"sensor {c}")
                  for c in np.unique(scene.images.camera)]
    main = rrb.Vertical(rrb.Spatial3DView(origin="world", name="world (ENU, m)"), *(
        [rrb.Horizontal(*bottom)] if bottom else []), row_shares=[3, 2] if bottom else None)
    return rrb.Blueprint(rrb.Horizontal(main, rrb.Vertical(*right), column_shares=[3, 1]), collapse_panels=True)


def log_scene(rec: rr.RecordingStream, scene: Scene, style: layers.Style, progress=None) -> list[str]:
    """Every layer of ``scene`` into ``rec``; returns the entity paths written.  ``progress``: a progress
    callable (a bar over the images, the longest layer)."""
    paths = layers.log_world(rec)
    paths += layers.log_stations(rec, scene, style)
    paths += layers.log_points(rec, scene, style)
    paths += layers.log_rays(rec, scene, style)
    n = layers.images_drawn(scene, style)
    with counting(progress if n else None, n, "images (frusta, points, residuals)") as bar:
        paths += layers.log_images(rec, scene, style, bar)
        paths += layers.log_free_images(rec, scene, style, bar)
    paths += layers.log_sensors(rec, scene, style)
    paths += layers.log_direction_uncertainty(rec, scene, style)
    paths += layers.log_convergence(rec, scene)
    paths += layers.log_trajectories(rec, scene, style)
    paths += layers.log_summary(rec, scene, style)
    return paths


def record(result_or_path, rrd_path, confidence: float = 0.95, problem=None, *, intersection=None,
           intersection_problem=None, trajectories=None, image_size_px=None, residual_scale: float | None = None,
           scaled_covariance: bool = False, max_images: int = 400, ellipsoid_scale: float = 1.0,
           spawn: bool = False) -> Path:
    """Write a rerun recording of a result to ``rrd_path`` (.rrd) and return its path.

    ``result_or_path``: a result file (``theograph.result/1``), its dictionary, or a SolveResult.
    ``problem``: the Problem whose observations to draw (a SolveResult brings its own; otherwise the
    result's ``observations`` section or the project file it names is used, see
    :func:`theograph.viz.scene.scene_from`).  ``intersection`` (with ``intersection_problem``): a second
    result, the intersection that used this calibration, drawn into the same world (targets and their
    images).  ``confidence``: probability of the covariance ellipsoids (chi-square, 3 dof).
    ``trajectories``: :class:`~theograph.viz.scene.Trajectory` objects or dicts (``name``, ``epochs_s`` (N,),
    ``xyz_m`` (N, 3), ``cov_m2`` (N, 3, 3)).  ``residual_scale``: magnification of the pixel residual
    arrows (default: the RMS of the unflagged residuals drawn as about 3 % of the image width, 1-2-5
    rounded).  ``scaled_covariance``: covariances times the variance factor.  ``max_images``: frusta
    drawn at most.  ``ellipsoid_scale``: magnify the drawn ellipsoids (default 1, true size; mm ellipsoids
    in a 100 m scene are seen only when zoomed in, the sigma colours show them at any zoom).  ``spawn``:
    open a viewer on the file afterwards.  No viewer is needed to write it.
    """
    kw = dict(image_size_px=image_size_px, scaled_covariance=scaled_covariance)
    scene = scene_from(result_or_path, problem, trajectories=trajectories, **kw)
    if intersection is not None:
        scene = merge(scene, scene_from(intersection, intersection_problem, **kw))
    style = layers.style_for(scene, confidence, residual_scale, max_images, ellipsoid_scale)
    path = Path(rrd_path)
    if path.suffix != ".rrd":
        raise InputError(f"a rerun recording must end in .rrd, got {str(path)!r}")
    write_scene(scene, style, path)
    if spawn:
        spawn_viewer(path)
    return path


def record_result(result_path, rrd_path, intersection=None, confidence: float = 0.95, **kwargs) -> Path:
    """:func:`record` of a calibration result file and, optionally, its intersection's (the demo's call)."""
    return record(result_path, rrd_path, confidence, intersection=intersection, **kwargs)


def write_scene(scene: Scene, style: layers.Style, path, progress=None) -> Path:
    """Write ``scene`` to the .rrd ``path`` with the default blueprint, without a viewer (``progress``: see
    :func:`log_scene`)."""
    path = Path(path)
    # Large batches: the default batcher flushes so often that logging hundreds of small images costs
    # three times as long; everything is written at disconnect anyway.
    batcher = rr.ChunkBatcherConfig(flush_tick=10.0, flush_num_bytes=1 << 26, flush_num_rows=1 << 20)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=str(uuid.uuid4()), batcher_config=batcher)

    def write(tmp: Path) -> None:
        try:
            rec.save(tmp, default_blueprint=blueprint(scene))
            log_scene(rec, scene, style, progress)
            if progress:
                progress("flushing the recording to disk")
            rec.flush()
        except RuntimeError as exc:  # rerun's file writer reports a failed write (a full disk) this way
            raise OSError(errno.EIO, f"rerun could not write the recording ({exc}); is the disk full?") from None
        finally:
            rec.disconnect()

    return write_atomic(path, write)


def spawn_viewer(rrd_path) -> subprocess.Popen:
    """Start the rerun viewer on a recording file (detached); raises TheographError when it cannot."""
    exe = shutil.which("rerun")
    cmd = [exe, str(rrd_path)] if exe else [sys.executable, "-m", "rerun", str(rrd_path)]
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, start_new_session=True)
    except OSError as exc:
        raise TheographError(f"cannot start the rerun viewer ({' '.join(cmd)}): {exc.strerror}") from None
    try:
        rc = proc.wait(timeout=1.5)
    except subprocess.TimeoutExpired:
        return proc  # still running: the viewer is up
    err = proc.stderr.read().decode(errors="replace").strip().splitlines() if proc.stderr else []
    if rc != 0:
        raise TheographError(f"the rerun viewer exited with code {rc}: {err[-1] if err else 'no message'} "
                             f"(the recording {rrd_path} was written; open it where a display is available)")
    return proc
