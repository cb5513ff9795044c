"""``theograph acquire``: record a session from an instrument into observation files (CSV) with progress."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from theograph.cli import HelpFormatter, add_output_options, command, emit_json, progress_for, say

DEVICES = ("geocom", "pelco-d", "ptu", "stream")
#: default encoder sigma [arcsec] per device when --encoder-sigma-arcsec is not given (PTU: its step / sqrt 12)
DEFAULT_ENCODER_SIGMA_ARCSEC = {"geocom": 1.0, "pelco-d": 36.0 / math.sqrt(12.0), "stream": 1.0}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "acquire", help="record encoder readings, image points and sightings from an instrument",
        formatter_class=HelpFormatter,
        description="Record a session from a Leica total station (GeoCOM), a Pelco-D pan-tilt head, a FLIR PTU\n"
                    "or a line-based encoder stream: every reading with its timestamp (readings.csv; gaps are\n"
                    "reported, nothing is filled in), and, on request, telescope sightings of named points\n"
                    "(sightings.csv).  With --simulate the device is a simulated one that speaks the real\n"
                    "protocol over a pseudo-terminal, sweeping in front of a wall of control-point markers; a\n"
                    "simulated camera exposes images between the readings, the markers are measured in them, the\n"
                    "readings are interpolated to the exposure times (images.csv, with the interpolation's\n"
                    "uncertainty), and a project file is written so that 'theograph calibrate' can run on it.",
        epilog="files: readings.csv, exposures.csv, images.csv, sightings.csv (project format), session.json,\n"
               "       observations.toml; with --simulate also project.toml, control.csv, truth.json\n"
               "examples:\n"
               "  theograph acquire --device stream --simulate --out sess --duration 3\n"
               "  theograph calibrate sess/project.toml\n"
               "  theograph acquire --device ptu --port /dev/ttyUSB0 --out run1 --duration 60 --rate 20\n"
               "  theograph acquire --device geocom --port /dev/ttyUSB0 --out tps --count 1 --sight CP01 CP02 "
               "--faces left right\n"
               "(each example runs on the simulated devices with --simulate in place of --port ...; the\n"
               "simulated marker wall's control points are CP01 ... CP45)")
    p.add_argument("--device", required=True, choices=DEVICES, help="instrument protocol")
    p.add_argument("--port", help="serial port or pyserial URL (/dev/ttyUSB0, COM3, socket://host:port, ...)")
    p.add_argument("--baudrate", type=int, default=None, help="baud rate (default: the driver's)")
    p.add_argument("--simulate", action="store_true",
                   help="record from a simulated device (and camera) instead of --port")
    p.add_argument("--out", type=Path, required=True, help="directory to write the session into (created)")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds to record, in the readings' own time (default 5 unless --count)")
    p.add_argument("--count", type=int, default=None, help="number of readings to record")
    p.add_argument("--rate", type=float, default=None,
                   help="polled devices: readings per second (default: as fast as the device answers)")
    p.add_argument("--max-gap", type=float, default=30.0, metavar="SECONDS",
                   help="how long a device that went away (unplugged, switched off) is waited for before the "
                        "recording ends (default 30)")
    p.add_argument("--station", default="S1", help="station name written into the files (default S1)")
    p.add_argument("--sight", nargs="+", metavar="POINT", default=(),
                   help="after recording, take telescope sightings of these points (the operator aims and "
                        "presses Enter; with --simulate a simulated operator aims)")
    p.add_argument("--faces", nargs="+", choices=("left", "right"), default=("left",),
                   help="faces for --sight (default: left)")
    p.add_argument("--sight-sigma-arcsec", type=float, default=None,
                   help="sigma given to sightings (default: 1, or the encoder sigma if larger)")
    p.add_argument("--encoder-sigma-arcsec", type=float, default=None,
                   help="encoder noise per reading (default: 1 for GeoCOM and streams, the step / sqrt(12) for "
                        "the PTU and Pelco-D)")
    p.add_argument("--interpolation", choices=("linear", "cubic"), default="linear",
                   help="interpolation of the readings to exposure times (default linear)")
    p.add_argument("--exposure-period", type=float, default=0.1,
                   help="--simulate: seconds between simulated camera exposures (0: no camera; default 0.1)")
    p.add_argument("--points-per-image", type=int, default=8,
                   help="--simulate: markers measured per image, nearest the image centre first (default 8)")
    p.add_argument("--angle-unit", default="deg", help="stream devices: unit of the angles in the lines (default deg)")
    p.add_argument("--seed", type=int, default=7, help="--simulate: random seed (default 7)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier session in --out")
    add_output_options(p)
    p.set_defaults(func=run)


# ----------------------------------------------------------------------------------------------------------
def _check_args(args):
    from theograph.errors import InputError

    if args.simulate == bool(args.port):
        raise InputError("give either --port URL (a real device) or --simulate")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration must be > 0, got {args.duration}")
    if args.count is not None and args.count < 1:
        raise InputError(f"--count must be >= 1, got {args.count}")
    if not args.max_gap > 0:
        raise InputError(f"--max-gap must be > 0 seconds, got {args.max_gap}")
    if args.rate is not None and not args.rate > 0:
        raise InputError(f"--rate must be > 0, got {args.rate}")
    if args.exposure_period < 0:
        raise InputError(f"--exposure-period must be >= 0, got {args.exposure_period}")
    if args.points_per_image < 1:
        raise InputError(f"--points-per-image must be >= 1, got {args.points_per_image}")
    if args.sight and args.device == "stream":
        raise InputError("--sight needs a device that can be read on demand (geocom, pelco-d, ptu), not a stream")
    if "right" in args.faces and args.device != "geocom":
        raise InputError(f"face right (the telescope transited through the zenith) needs a theodolite "
                         f"(--device geocom); a {args.device} head cannot transit")
    if args.encoder_sigma_arcsec is not None and args.encoder_sigma_arcsec < 0:
        raise InputError(f"--encoder-sigma-arcsec must be >= 0, got {args.encoder_sigma_arcsec}")
    if args.duration is None and args.count is None:
        args.duration = 5.0
    if (args.out / "readings.csv").exists() and not args.overwrite:
        raise InputError(f"{args.out / 'readings.csv'} exists; choose another --out or pass --overwrite")


def _simulated_device(kind: str, scene, seed: int):
    """(simulator, pose source) of ``kind`` following the scene's sweep."""
    import math as m

    from theograph.instruments.simulated import (
        SimulatedEncoderStream,
        SimulatedFlirPtu,
        SimulatedGeoComStation,
        SimulatedPelcoD,
    )
    from theograph.simulate.camera_images import DevicePose
    from theograph.units import arcsec_from_rad

    traj = scene.trajectory
    if kind == "stream":
        sim = SimulatedEncoderStream(traj, rate_hz=100.0, seed=seed)
    elif kind == "ptu":
        pr, tr = 92.5714, 46.2857

        def steps(t):
            a, e = traj(t)
            return float(arcsec_from_rad(a)) / pr, float(arcsec_from_rad(e)) / tr

        sim = SimulatedFlirPtu(pan_resolution_arcsec=pr, tilt_resolution_arcsec=tr, trajectory=steps, seed=seed)
    elif kind == "pelco-d":
        sim = SimulatedPelcoD(trajectory=traj, seed=seed)
    else:
        sim = SimulatedGeoComStation(trajectory=lambda t: (traj(t)[0] % (2 * m.pi), 0.5 * m.pi - traj(t)[1]),
                                     rate_rad_s=20.0, seed=seed)
    return sim, DevicePose(sim)


def open_driver(kind: str, url: str, *, baudrate: int | None = None, angle_unit: str = "deg", clock=None):
    """The driver of ``kind`` (one of :data:`DEVICES`) on ``url`` (a serial port or a pyserial URL), opened;
    ``clock`` the time stamped on its readings (the drivers' default: the host's ``time.time``).  A port that
    cannot be opened raises :class:`~theograph.instruments.errors.InstrumentDisconnected`."""
    from theograph.instruments import EncoderStreamReader, FlirPtu, LeicaGeoCom, PelcoD

    kw = {} if baudrate is None else {"baudrate": baudrate}
    if clock is not None and kind != "stream":
        kw["clock"] = clock
    if kind == "geocom":
        return LeicaGeoCom(url, timeout_s=1.0 if clock is None else 0.5, **kw)
    if kind == "ptu":
        return FlirPtu(url, timeout_s=0.3, **kw)
    if kind == "pelco-d":
        return PelcoD(url, timeout_s=0.3, **kw)
    return EncoderStreamReader(url, timeout_s=1.0, angle_unit=angle_unit, **kw)


def _driver(kind: str, url: str, args, clock=None):
    return open_driver(kind, url, baudrate=args.baudrate, angle_unit=args.angle_unit, clock=clock)


def _encoder_sigma_arcsec(args, driver) -> float:
    if args.encoder_sigma_arcsec is not None:
        return float(args.encoder_sigma_arcsec)
    if args.device == "ptu":
        return max(driver.pan_resolution_arcsec, driver.tilt_resolution_arcsec) / math.sqrt(12.0)
    return DEFAULT_ENCODER_SIGMA_ARCSEC[args.device]


def _measure_function(scene, n_max: int):
    import numpy as np

    from theograph.procedures.measure import try_measure_near

    w, h = scene.sensor.width_px, scene.sensor.height_px

    def measure(shot, a_rad, e_rad):
        pred = scene.predict_px(a_rad, e_rad)
        inside = [k for k, uv in pred.items() if 15 <= uv[0] <= w - 16 and 15 <= uv[1] <= h - 16]
        inside.sort(key=lambda k: float(np.hypot(pred[k][0] - w / 2, pred[k][1] - h / 2)))
        out = []
        for name in inside[:n_max]:
            p, _ = try_measure_near(shot.image, name, pred[name], "disc", roi_half_px=10)
            if p is not None:
                out.append(p)
        return out

    return measure


def _prompt_aim(progress):
    def aim(name, face):
        sys.stderr.write(f"aim the telescope at {name} in face {face}, then press Enter: ")
        sys.stderr.flush()
        line = sys.stdin.readline()
        if line == "":
            from theograph.errors import InputError

            raise InputError(f"no input while waiting for the sighting of {name!r} (stdin closed)")

    return aim


def hold_undetermined(path, station_params, camera_params, write, progress) -> list[str]:
    """Solve the project just written at ``path`` and, when its data cannot determine some of the station's
    or camera's free parameters (few images, a short session), write it again with those held at their
    starting values (``write(station_params, camera_params, note)`` writes it), so that ``theograph
    calibrate`` solves it as printed.  Returns the held parameters' names (``S1.mount_pitch``)."""
    from dataclasses import replace

    from theograph.errors import TheographError
    from theograph.model.parameters import Fixed, Free
    from theograph.project import load_project
    from theograph.project.run import solve_project

    progress("checking that the data determine the project's free parameters")
    try:
        solved = solve_project(load_project(path), "calibration", on_deficiency="report", covariance="none")
    except TheographError:
        return []  # calibrate will say what is wrong, in its own words
    report = solved.result.observability
    labels = sorted(report.undetermined_parameters()) if report is not None else []
    names = {label.rpartition(".")[2] for label in labels}
    held = []
    sets = []
    for ps in (station_params, camera_params):
        fix = [n for n in ps.names if n in names and isinstance(ps.states[n], Free)]
        held += fix
        sets.append(replace(ps, states={**ps.states, **{n: Fixed() for n in fix}}) if fix else ps)
    if held:
        write(*sets, note="\nHeld at their starting values (the session's data cannot determine them): "
                          + ", ".join(held) + ".")
    return [lab for lab in labels if lab.rpartition(".")[2] in held]


def run(args):
    import json

    import numpy as np

    from theograph.errors import InputError, TheographError
    from theograph.files.writer import write_csv, write_text_atomic
    from theograph.procedures.acquisition import Throttled, record_session, take_sightings, write_project_file
    from theograph.units import rad_from_arcsec

    _check_args(args)
    progress = progress_for(args)
    failure = None
    sim = scene = pose = None
    driver = None
    try:
        if args.simulate:
            from theograph.simulate.camera_images import marker_wall_scene

            scene = marker_wall_scene(args.seed, pan_period_s=8.0)
            unknown = [p for p in args.sight if p not in scene.control_m]
            if unknown:
                raise InputError(f"--sight names points the simulated scene does not have: {unknown}; it has "
                                 f"{', '.join(sorted(scene.control_m)[:3])} ... {sorted(scene.control_m)[-1]}")
            sim, pose = _simulated_device(args.device, scene, args.seed)
            url = sim.url
            progress(f"simulated {args.device} device on {url}")
        else:
            url = args.port
        progress(f"connecting to {args.device} on {url}")
        driver = _driver(args.device, url, args, clock=pose.clock if pose is not None else None)
        enc_sigma_arcsec = _encoder_sigma_arcsec(args, driver)
        enc_sigma = float(rad_from_arcsec(enc_sigma_arcsec))
        reader = Throttled(driver, args.rate) if (args.rate and args.device != "stream") else driver
        camera = measure = None
        if scene is not None and args.exposure_period > 0:
            camera = scene.camera_for(pose, seed=args.seed + 1)
            measure = _measure_function(scene, args.points_per_image)
        what = f"{args.count} readings" if args.count else f"{args.duration:g} s"
        progress(f"recording {what}" + (f", exposing every {args.exposure_period:g} s" if camera else ""))
        session, _ = record_session(
            reader, station=args.station, n=args.count, duration_s=args.duration if not args.count else None,
            camera=camera, exposure_period_s=args.exposure_period if camera else None,
            exposure_mode="thread" if args.device == "stream" else "between", measure=measure,
            method=args.interpolation, encoder_sigma_rad=enc_sigma, progress=progress, max_gap_s=args.max_gap)
        session.meta.update({"device": args.device, "port": None if args.simulate else args.port,
                             "simulated": bool(args.simulate), "source": getattr(driver, "source", ""),
                             "faults": dict(getattr(driver, "faults", {}) or {}),
                             "encoder_sigma_arcsec": enc_sigma_arcsec})
        if args.sight:
            sight_arcsec = (max(1.0, enc_sigma_arcsec) if args.sight_sigma_arcsec is None
                            else float(args.sight_sigma_arcsec))
            sight_sigma = float(rad_from_arcsec(sight_arcsec))
            if scene is not None:
                from theograph.simulate.camera_images import SimulatedOperator

                op = SimulatedOperator(scene.station, driver, (sight_sigma, sight_sigma), seed=args.seed + 2)

                def aim(name, face):
                    op.aim(scene.control_m[name], face)
            else:
                aim = _prompt_aim(progress)
            try:
                n = take_sightings(driver, session, list(args.sight), faces=tuple(args.faces), aim=aim,
                                   sigma_rad=(sight_sigma, sight_sigma), progress=progress)
                progress(f"{n} sighting(s) taken")
            except TheographError as exc:
                # what was recorded is written all the same; the failure is reported after that
                failure = exc
                session.meta["sighting_error"] = str(exc)
    finally:
        if driver is not None:
            driver.close()
        if sim is not None:
            sim.close()
    files = session.write(args.out, method=args.interpolation, encoder_sigma_rad=enc_sigma,
                          overwrite=args.overwrite)
    written = [v for v in (files.readings, files.exposures, files.images, files.sightings, files.observations,
                           files.session) if v is not None]
    if scene is not None:
        rows = [[k, *map(float, v)] for k, v in scene.control_m.items()]
        written.append(write_csv(args.out / "control.csv", ["point", "x_m", "y_m", "z_m"], rows,
                                 "Control points of the simulated marker wall (exact: fixed)"))
        from theograph.kinds.image import KIND as IMAGE
        from theograph.kinds.sighting import KIND as SIGHTING

        obs = [(k, f.name) for k, f in ((IMAGE, files.images), (SIGHTING, files.sightings)) if f is not None]
        if obs:
            def project(station_params, camera_params, note=""):
                return write_project_file(
                    args.out / "project.toml", name=f"acquire-{args.device}", station=args.station,
                    station_params=station_params, camera_name="C1", camera_params=camera_params,
                    width_px=scene.sensor.width_px, height_px=scene.sensor.height_px, control_file="control.csv",
                    observations=obs,
                    comment=f"Written by 'theograph acquire --simulate' ({args.device}); starting values are the "
                            "truth perturbed,\ntruth.json has the truth." + note)

            path = project(scene.start_station, scene.start_camera)
            held = hold_undetermined(path, scene.start_station, scene.start_camera, project, progress)
            if held:
                progress(f"note: the session's data cannot determine {', '.join(held)}: held at their starting "
                         f"values in {path}")
            written.append(path)
        from theograph.model.parameters import split_theodolite_camera

        st_true, mt_true = split_theodolite_camera(scene.station)
        truth = {"schema": "theograph.truth/1", "scenario": "marker-wall", "seed": args.seed,
                 "stations": {args.station: {"camera": "C1",
                                             "parameters": dict(zip(st_true.names, st_true.values.tolist()))}},
                 "mounts": {f"{args.station}/C1": {"station": args.station, "camera": "C1",
                                                   "parameters": dict(zip(mt_true.names, mt_true.values.tolist()))}},
                 "cameras": {"C1": {"distortion": "brown",
                                    "parameters": dict(zip(scene.camera.names, scene.camera.values.tolist()))}},
                 "points": {k: {"xyz_m": np.asarray(v).tolist(), "kind": "control"}
                            for k, v in scene.control_m.items()}}
        written.append(write_text_atomic(args.out / "truth.json", json.dumps(truth, indent=1) + "\n"))
    for pth in written:
        progress(f"wrote {pth}")
    if failure is not None:
        raise type(failure)(f"{failure} (the session recorded so far was written to {args.out})")
    counts = {"readings": len(session.readings), "gaps": len(session.gaps), "exposures": len(session.exposures),
              "image_points": sum(len(e.points) for e in session.exposures), "sightings": len(session.sightings),
              "flagged_readings": sum(1 for r in session.readings if r.flags)}
    gone = session.device_gone()
    if args.json:
        emit_json({"ok": True, "out": str(args.out), "device": args.device, "simulated": bool(args.simulate),
                   "counts": counts, "device_gone": gone, "flags": session.flag_counts(),
                   "stopped_early": session.stopped_early, "stop_reason": session.stop_reason or None,
                   "files": [str(p) for p in written]})
    else:
        say(args, f"{args.out}: {counts['readings']} readings ({counts['gaps']} gaps), {counts['exposures']} "
                  f"exposures with {counts['image_points']} image points, {counts['sightings']} sightings")
        if gone["times"]:
            say(args, f"device gone {gone['times']} time(s), {gone['total_s']:.3g} s in all (longest "
                      f"{gone['longest_s']:.3g} s)")
        if session.flag_counts():
            say(args, "flagged readings: " + ", ".join(f"{k} {v}" for k, v in session.flag_counts().items()))
        if session.stopped_early:
            say(args, f"recording ended early: {session.stop_reason}")
        if (args.out / "project.toml").exists() and scene is not None:
            say(args, "next: " + command("theograph", "calibrate", args.out / "project.toml"))
    return 0
