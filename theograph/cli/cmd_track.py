"""``theograph track CONFIG --out DIR`` / ``theograph track --simulate --out DIR``: a moving target followed by
several theodolite-cameras, frames and encoder readings to a filtered and a smoothed 3-D trajectory with
covariances, optionally streamed to rerun (see theograph/tracking and docs/tracking.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from theograph.cli import (
    EXIT_UNSOLVED,
    HelpFormatter,
    add_output_options,
    emit_json,
    output_directory,
    progress_for,
    say,
)

MAX_DURATION_S = 3600.0  # a simulated flight of at most an hour


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "track", help="track a moving target from several stations: frames + encoders -> trajectory",
        formatter_class=HelpFormatter,
        description="Follow a moving target seen by several calibrated theodolite-cameras.  Every frame is\n"
                    "searched for the target, the encoder angles are interpolated to its exposure time, the\n"
                    "stations' rays are intersected (two or more stations, calibration uncertainty propagated)\n"
                    "or used one by one, and a motion model (constant velocity or constant acceleration) in a\n"
                    "GTSAM graph gives the filtered position live (ISAM2) and the smoothed trajectory at the end.\n"
                    "CONFIG names each station's calibration result, encoder log and video or image folder,\n"
                    "or, live, its driver (device, port) and camera (docs/tracking.md); --simulate runs the\n"
                    "whole chain on three simulated stations following an aircraft and prints the figures\n"
                    "against the truth.  Writes DIR/trajectory.csv, DIR/frames.csv and DIR/readings.csv (every\n"
                    "reading received).",
        epilog="exit codes: 0 tracked, 2 invalid input (the message names file, line and field), 3 no epoch\n"
               "            could be tracked\n"
               "examples:\n"
               "  theograph track --simulate --out sim-track --rrd sim-track/track.rrd\n"
               "  theograph track --simulate --faults --duration 20 --out sim-track\n"
               "  theograph track range.toml --out run7 --spawn\n"
               "  theograph track live.toml --out run8 --duration 120      # live stations; Ctrl-C ends early")
    p.add_argument("config", type=Path, nargs="?", help="track configuration (.toml); not with --simulate")
    p.add_argument("--simulate", action="store_true", help="three simulated stations and a simulated aircraft")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--rrd", type=Path, help="write a rerun recording (.rrd) of the track")
    p.add_argument("--spawn", action="store_true", help="stream the track live to a rerun viewer")
    p.add_argument("--frames-every", type=int, default=5, help="log every N-th frame of each camera to rerun")
    p.add_argument("--duration", type=float, default=None,
                   help="--simulate: seconds of flight (default 10); live stations: seconds to track (default: "
                        "until Ctrl-C or every camera ended)")
    p.add_argument("--max-gap", type=float, default=30.0, metavar="SECONDS",
                   help="live stations: how long a driver that went away is waited for (default 30)")
    g = p.add_argument_group("simulation (--simulate)")
    g.add_argument("--seed", type=int, default=0, help="seed of the scenario and its noise")
    g.add_argument("--faults", action="store_true",
                   help="dropped frames, an encoder gap, a target lost in one station, a station offline and "
                        "back, a stalled encoder driver")
    g.add_argument("--motion", choices=("cv", "ca"), default="ca", help="motion model (default ca)")
    g.add_argument("--q", type=float, default=50.0,
                   help="its white-noise spectral density (m^2/s^3 for cv, m^2/s^5 for ca; default 50)")
    add_output_options(p)
    p.set_defaults(func=run)


def simulated_faults(duration_s: float) -> dict:
    """The --faults preset: one of each kind, spread over the flight (intervals in s)."""
    d = duration_s
    return {"S1": {"drop_rate": 0.05, "gaps": [(0.2 * d, 0.2 * d + 0.08)]},
            "S2": {"hidden": [(0.35 * d, 0.35 * d + 0.6)], "stalls": [(0.7 * d, 0.7 * d + 0.3)]},
            "S3": {"offline": [(0.5 * d, 0.5 * d + 1.0)]}}


def _format(fig: dict) -> list[str]:
    from theograph.units import mm_from_m

    lines = [f"epochs: {fig['epochs']} ({fig['kinds']['point']} intersected, {fig['kinds']['ray']} one station, "
             f"{fig['kinds']['prediction']} predicted, {fig['kinds']['skipped']} before the track started); "
             f"degraded: {fig['degraded_epochs']}"]
    reasons = fig.get("degraded_reasons") or {}
    if reasons:
        lines.append("  epochs degraded by (one may have several reasons): "
                     + "; ".join(f"{n} {why}" for why, n in reasons.items()))
    if "latency_median_ms" in fig:
        period = fig["frame_period_ms"]
        lines.append(f"latency frame arrival -> updated position: median {fig['latency_median_ms']:.2f} ms "
                     f"({fig['latency_median_ms'] / period:.1f} frame periods of {period:.2f} ms), "
                     f"p99 {fig['latency_p99_ms']:.2f} ms ({fig['latency_p99_ms'] / period:.1f}); "
                     f"{fig['epochs_per_s']:.0f} epochs/s sustained")
        lines.append("  measured on one simulated processor that takes, per frame and reading, the CPU time it "
                     "took on this machine (loaded or not), waits for the encoder readings and queues behind "
                     "earlier work")
        if fig["latency_median_ms"] > period:
            lines.append(f"  the median latency is over a frame period: on this machine, as loaded while it ran, "
                         f"the live track could not keep up with {1000 / period:g} frames/s")
    for which in ("filtered", "smoothed"):
        if f"{which}_sigma_m" not in fig:
            continue
        text = f"{which}: median sigma {mm_from_m(fig[f'{which}_sigma_m']):.1f} mm"
        if f"{which}_rms_error_m" in fig:
            text += (f", RMS error vs truth {mm_from_m(fig[f'{which}_rms_error_m']):.1f} mm, inside the 95 % "
                     f"ellipsoid {100 * fig[f'{which}_coverage_95']:.1f} %")
        lines.append(text)
    return lines


def run(args):
    import numpy as np

    from theograph.errors import InputError
    from theograph.tracking.output import figures, write_track
    from theograph.tracking.tracker import Tracker, TrackSettings, TrackStation
    from theograph.units import ms_from_s

    if args.simulate == (args.config is not None):
        raise InputError("give either a track configuration file or --simulate")
    if args.frames_every < 1:
        raise InputError(f"--frames-every must be >= 1, got {args.frames_every}")
    output_directory(args.out, create=False)
    progress = progress_for(args)
    recorder = None
    truth = None
    live = False
    try:
        if args.simulate:
            from theograph.tracking.motion import MotionModel
            from theograph.tracking.simulation import range_scenario
            from theograph.tracking.simulation import run as run_devices

            args.duration = 10.0 if args.duration is None else args.duration
            if not 0 < args.duration <= MAX_DURATION_S:
                raise InputError(f"--duration must be in (0, {MAX_DURATION_S:g}] s, got {args.duration}")
            progress(f"simulating three stations, {args.duration:g} s of flight")
            sc = range_scenario(args.seed, args.duration)
            stations = [TrackStation(s.name, s, sc.encoder_sigma_rad) for s in sc.stations]
            settings = TrackSettings(MotionModel(args.motion, args.q), frame_rate_hz=sc.fps)

            detector, cal, truth = sc.detector(), sc.calibration, sc.target
        else:
            from theograph.tracking.config import load_track_config, replay

            cfg = load_track_config(args.config)
            live = cfg.sources[0].live
            if args.duration is not None and not (live and args.duration > 0):
                raise InputError(f"--duration is for --simulate or live stations and must be > 0, got "
                                 f"{args.duration}" + ("" if live else f" with the recorded stations of {args.config}"))
            if not args.max_gap > 0:
                raise InputError(f"--max-gap must be > 0, got {args.max_gap}")
            stations, settings, detector, cal = cfg.stations, cfg.settings, cfg.detector, cfg.calibration
        if args.rrd is not None or args.spawn:
            from theograph.viz.tracking import TrackRecorder

            recorder = TrackRecorder({s.name: s.instrument for s in stations}, rrd_path=args.rrd, spawn=args.spawn,
                                     frame_every=args.frames_every)
        tracker = Tracker(stations, detector, settings, cal, on_epoch=None if recorder is None else recorder.epoch)
        on_frame = None if recorder is None else recorder.frame
        if args.simulate:
            faults = simulated_faults(args.duration) if args.faults else {}
            stats = run_devices(tracker, sc.devices(faults), on_frame=on_frame, progress=progress)
        elif live:
            from theograph.cli.cmd_acquire import open_driver
            from theograph.tracking.live import run_live

            progress("tracking live stations" + (f" for {args.duration:g} s" if args.duration else
                                                 " until Ctrl-C or every camera ended"))
            live_stats = run_live(cfg, tracker, open_driver, duration_s=args.duration, max_gap_s=args.max_gap,
                                  on_frame=on_frame, progress=progress)
            for name, why in live_stats.ended:
                progress(f"{name}: {why}")
            if live_stats.interrupted:
                progress("interrupted: tracking what was received")
        else:
            replay(cfg, tracker, on_frame=on_frame, progress=progress)
        progress("smoothing the whole track")
        result = tracker.finish()
        fig = figures(result, truth)
        if args.simulate and len(stats.latency_s):
            fig.update(latency_median_ms=float(ms_from_s(np.median(stats.latency_s))),
                       latency_p99_ms=float(ms_from_s(np.percentile(stats.latency_s, 99))),
                       epochs_per_s=stats.epochs_per_s, frame_period_ms=float(ms_from_s(1 / sc.fps)))
        files = write_track(result, args.out)
        if recorder is not None:
            recorder.smoothed(result)
            rrd = recorder.close(ok=True)
            recorder = None
            if rrd is not None:
                files.append(rrd)
    finally:
        if recorder is not None:
            recorder.close(ok=False)
    tracked = any(e.state is not None for e in result.filtered)
    if not tracked:
        sys.stderr.write("theograph: error: no epoch could be tracked: none had the target in two stations with "
                         f"encoder readings around the exposure (what each frame gave is in {files[1]})\n")
    if args.json:
        emit_json({"ok": tracked, **fig, "files": [str(f) for f in files]})
    else:
        for line in _format(fig):
            say(args, line)
        for f in files:
            say(args, f"wrote: {f}")
    return 0 if tracked else EXIT_UNSOLVED
