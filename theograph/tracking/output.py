"""A finished track as files, written together (:func:`theograph.files.output.staged`: all or nothing).

* ``trajectory.csv`` -- one row per epoch with a state: time, kind ('point', 'ray', 'prediction'), stations
  used, degraded reasons, then for ``filtered`` (live, ISAM2) and ``smoothed`` (batch) each: position x, y, z
  m, velocity vx, vy, vz m/s, the position covariance's 6 distinct elements m^2 (calibration included) and
  the velocity's 3 variances (m/s)^2;
* ``frames.csv`` -- every frame received: station, index, exposure mid-time, arrival, detection (u, v and
  its sigmas) or why there is none, the epoch it went into;
* ``readings.csv`` -- every encoder reading received, per station, in the order received (none dropped).
"""

from __future__ import annotations

import math
import re
from collections import Counter
from pathlib import Path

import numpy as np

from theograph.files.output import staged
from theograph.files.writer import write_csv

_COV = (("xx", 0, 0), ("yy", 1, 1), ("zz", 2, 2), ("xy", 0, 1), ("xz", 0, 2), ("yz", 1, 2))


def _state_columns(prefix: str) -> list[str]:
    return ([f"{prefix}_{c}_m" for c in "xyz"] + [f"{prefix}_v{c}_m_s" for c in "xyz"]
            + [f"{prefix}_cov_{n}_m2" for n, _, _ in _COV] + [f"{prefix}_var_v{c}_m2_s2" for c in "xyz"])


TRAJECTORY_COLUMNS = ["epoch", "t_s", "kind", "stations", "degraded"] + _state_columns("filtered") + \
    _state_columns("smoothed")


def _state_values(est) -> list:
    if est is None or est.state is None:
        return [None] * 15
    C = est.position_cov
    return (list(est.state[:6]) + [float(C[i, j]) for _, i, j in _COV]
            + [float(est.cov[3 + k, 3 + k]) for k in range(3)])


def trajectory_rows(result):
    smoothed = {e.index: e for e in result.smoothed}
    for f in result.filtered:
        s = smoothed.get(f.index)
        if f.state is None and (s is None or s.state is None):
            continue
        kind = f.kind if f.state is not None else s.kind
        yield ([f.index, f.t_s, kind, " ".join(f.stations), "; ".join(f.degraded)] + _state_values(f)
               + _state_values(s))


def write_track(result, folder, extra_files=None) -> list[Path]:
    """Write the three files (module docstring) into ``folder``; returns their paths.  ``extra_files``:
    {name: writer(path)} written in the same staging."""
    names = ["trajectory.csv", "frames.csv", "readings.csv"]
    with staged(folder) as stage:
        write_csv(stage / names[0], TRAJECTORY_COLUMNS, trajectory_rows(result),
                  comment="theograph track: filtered (live) and smoothed (batch) states; world frame, m, m/s; "
                          "position covariances include the calibration's")
        frame_rows = []
        for r in result.frames:
            d = r.detection
            sig = (None, None) if d is None else (math.sqrt(d.cov_px2[0, 0]), math.sqrt(d.cov_px2[1, 1]))
            frame_rows.append([r.station, r.index, r.t_s, r.time_sigma_s, r.arrival_s,
                               None if d is None else float(d.uv_px[0]), None if d is None else float(d.uv_px[1]),
                               sig[0], sig[1], r.status, r.epoch])
        write_csv(stage / names[1], ["station", "frame", "t_s", "time_sigma_s", "arrival_s", "u_px", "v_px",
                                     "sigma_u_px", "sigma_v_px", "status", "epoch"], frame_rows)
        rows = []
        for st, readings in result.readings.items():
            rows += [[st, r.timestamp_s, r.a_rad, r.e_rad, r.seq, r.source] for r in readings]
        write_csv(stage / names[2], ["station", "t_s", "a_rad", "e_rad", "seq", "source"], rows)
        for name, writer in (extra_files or {}).items():
            writer(stage / name)
            names.append(name)
    return [Path(folder) / n for n in names]


def degraded_reasons(result) -> dict:
    """{reason: number of filtered epochs it degraded}, commonest first; a reason is what the tracker says
    (``'S1: no frame'``, ``'S2: no target'``) up to its first detail in parentheses or after a semicolon.
    An epoch may have several reasons, so the counts may add up to more than the degraded epochs."""
    counts = Counter(re.split(r" \(|; ", reason)[0] for e in result.filtered
                     for reason in dict.fromkeys(e.degraded))
    return dict(counts.most_common())


def figures(result, truth=None) -> dict:
    """Summary numbers of a track: epochs, degraded epochs and the reasons they were degraded
    (:func:`degraded_reasons`), median 1-sigma (sqrt of the position covariance's trace / 3) filtered and
    smoothed, and with ``truth(t (n,)) -> (n, 3)`` the RMS 3-D errors and the fractions inside the 95 %
    ellipsoids."""
    import scipy.stats

    k95 = scipy.stats.chi2.ppf(0.95, 3)
    out = {"epochs": len(result.filtered), "degraded_epochs": result.degraded,
           "degraded_reasons": degraded_reasons(result),
           "kinds": {k: sum(1 for e in result.filtered if e.kind == k) for k in ("point", "ray", "prediction",
                                                                                  "skipped")}}
    for which in ("filtered", "smoothed"):
        t, p, _, C, _ = result.arrays(which)
        if not len(t):
            continue
        out[f"{which}_sigma_m"] = float(np.median(np.sqrt(np.trace(C, axis1=1, axis2=2) / 3)))
        if truth is not None:
            err = p - truth(t)
            m = np.einsum("ni,nij,nj->n", err, np.linalg.inv(C), err)
            out[f"{which}_rms_error_m"] = float(np.sqrt(np.mean(np.sum(err * err, axis=1))))
            out[f"{which}_coverage_95"] = float(np.mean(m <= k95))
    return out
