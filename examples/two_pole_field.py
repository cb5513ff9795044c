"""Document 002, section 4.2: calibrate a T-type theodolite-camera from two surveyed poles -- the document's
linear method and LM, and the rigorous factor graph -- on the document's field geometry.

Simulated with the document's Table 1 values as the truth (rigid instrument, t_x = 0, roll = 0): station
and pole tops as printed (a local frame with Y up), K = 9750 px, 1280 x 800 px, 9 images per pole per face,
image noise 0.36 / 0.30 px (the level that reproduces the document's optimised reprojection errors).  The
survey is not perfect: station and pole tops are known to ``survey_sigma_m`` (each axis), and the
measured coordinates the methods use carry that error.  The rigorous graph runs twice: from the images alone
(then only h + c_y is determined; h is held at 0) and with the theodolite's own telescope sightings of both
poles in both faces (``sighting_sigma_arcsec``), which separate h from c_y.

Run: ``python examples/two_pole_field.py``.  ``main()`` returns the Table 1-style comparison (one row per
parameter: truth, the document's printed values, and the estimates with sigmas) and the reprojection
statistics (horizontal / vertical mean |error|, as the document reports them).
"""

from __future__ import annotations

import math

import numpy as np

from theograph.documents.doc002.baseline import (
    PARAM_NAMES,
    Doc002Params,
    TwoPoleMeasurements,
    refine_doc002,
    reprojection_mean_abs,
    two_pole_linear,
)
from theograph.documents.doc002.experiment import simulate_sightings
from theograph.documents.doc002.rigorous import (
    TwoPoleSettings,
    calibrate_two_pole,
    measurements_from_doc002,
)
from theograph.documents.doc002.scenario import (
    FIELD_MEAN_ABS_LINEAR_PX,
    FIELD_MEAN_ABS_OPTIMISED_PX,
    TABLE1_LINEAR,
    TABLE1_OPTIMISED,
    FieldSettings,
    default_lm_fixed,
    field_section42,
)
from theograph.units import deg_from_rad, rad_from_arcsec

ROWS = ("t_y", "t_z", "g", "c_x", "h", "c_y", "h_plus_c_y", "t_x", "roll")
COLUMNS = ("truth", "doc_linear", "doc_optimised", "linear", "linear_eq5", "lm", "rig", "rigs")
TITLES = {"truth": "truth (Table 1 opt.)", "doc_linear": "doc. printed linear", "doc_optimised": "doc. printed opt.",
          "linear": "linear (eqs 12-13)", "linear_eq5": "linear (rigid eq 5)", "lm": "document LM",
          "rig": "rigorous (images)", "rigs": "rigorous (+ sightings)"}


def _values(p: Doc002Params) -> dict:
    v = dict(zip(PARAM_NAMES, p.as_vector()))
    v["h_plus_c_y"] = p.h + p.c_y
    return v


def _display(key: str, value: float) -> float:
    """Internal -> Table 1 units: m for t, degrees for the angles."""
    return value if key.startswith("t_") else float(deg_from_rad(value))


def _table1(row: dict) -> dict:
    out = {k: row.get(f"{k}_m", row.get(f"{k}_deg")) for k in ("t_y", "t_z", "g", "c_x", "h", "c_y")}
    out["h_plus_c_y"] = row["h_deg"] + row["c_y_deg"]
    return out


def main(seed: int = 7, survey_sigma_m: float = 0.005, sighting_sigma_arcsec: float = 2.0,
         verbose: bool = True) -> dict:
    fs = FieldSettings()
    rng = np.random.default_rng(seed)
    sc = field_section42(rng, fs)
    truth = sc.truth
    # The survey: every coordinate the methods are given carries the survey error.
    true_m = sc.measurements
    noisy = lambda p: np.asarray(p, float) + rng.normal(size=3) * survey_sigma_m
    meas = TwoPoleMeasurements(noisy(true_m.station), noisy(true_m.near_pole), noisy(true_m.far_pole),
                               true_m.camera, true_m.images)
    obs = meas.to_observations()

    # The document's method: linear (eqs 6-13), then LM on eq (14) with t_x not optimised and h held (in a
    # rigid instrument only h + c_y is determined; see docs/method-002.md).
    lin = two_pole_linear(meas)
    lin5 = two_pole_linear(meas, variant="eq5")
    fixed = default_lm_fixed("rigid") + ("t_x",)
    lm = refine_doc002(obs, lin.params, model="rigid", t_x="fixed", fixed=default_lm_fixed("rigid"))
    C = lm.covariance
    lm_sigma = {k: (math.nan if k in fixed else float(np.sqrt(C[i, i]))) for i, k in enumerate(PARAM_NAMES)}
    lm_sigma["h_plus_c_y"] = lm_sigma["c_y"]   # h held: h + c_y moves with c_y

    # The rigorous graph, from the images alone and with the telescope sightings.
    sigma_s = float(rad_from_arcsec(sighting_sigma_arcsec))
    ms = measurements_from_doc002(meas, sigma_px=fs.sigma_px, station_sigma_m=survey_sigma_m,
                                  pole_sigma_m=survey_sigma_m)
    # sightings of the true poles from the true station (the survey error is in the given coordinates only)
    ms_true = measurements_from_doc002(true_m, sigma_px=fs.sigma_px)
    sights = simulate_sightings(rng, truth, ms_true, sigma_s, station_w=true_m.station)
    ms_s = measurements_from_doc002(meas, sigma_px=fs.sigma_px, station_sigma_m=survey_sigma_m,
                                    pole_sigma_m=survey_sigma_m, sightings=sights, sighting_sigma_rad=sigma_s)
    rig = calibrate_two_pole(ms, TwoPoleSettings())
    rigs = calibrate_two_pole(ms_s, TwoPoleSettings())

    est = {"truth": _values(truth), "linear": _values(lin.params), "linear_eq5": _values(lin5.params),
           "lm": _values(lm.params),
           "rig": _values(rig.doc002), "rigs": _values(rigs.doc002)}
    sig = {"lm": lm_sigma, "rig": rig.doc002_sigma, "rigs": rigs.doc002_sigma}
    t1 = {"doc_linear": _table1(TABLE1_LINEAR), "doc_optimised": _table1(TABLE1_OPTIMISED)}
    table = []
    for k in ROWS:
        row = {"parameter": k, "unit": "m" if k.startswith("t_") else "deg"}
        for c in COLUMNS:
            if c in t1:
                row[c] = t1[c].get(k, math.nan)
                continue
            v = _display(k, est[c][k])
            if (c == "rig" and (rig.doc002_status[k] in ("held", "undetermined") or k == "c_y")) \
                    or (c == "linear_eq5" and k == "h"):
                # not determined: the images give h + c_y only (the rigorous run holds h = 0, the eq-5 linear
                # variant returns h = 0 and puts h + c_y in c_y)
                v = math.nan
            row[c] = v
            if c in sig:
                row[f"{c}_sigma"] = _display(k, sig[c].get(k, math.nan))
        table.append(row)
    for row in table:
        if row["parameter"] in ("t_x", "roll"):
            row["doc_linear"] = row["doc_optimised"] = 0.0 if row["parameter"] == "t_x" else math.nan

    img = rig.solve.family("images").raw
    imgs = rigs.solve.family("images").raw
    reproj = {
        "doc_linear": FIELD_MEAN_ABS_LINEAR_PX, "doc_optimised": FIELD_MEAN_ABS_OPTIMISED_PX,
        "linear": reprojection_mean_abs(lin.params, obs), "linear_eq5": reprojection_mean_abs(lin5.params, obs),
        "lm": reprojection_mean_abs(lm.params, obs),
        "rig": tuple(float(x) for x in np.mean(np.abs(img), axis=0)),
        "rigs": tuple(float(x) for x in np.mean(np.abs(imgs), axis=0)),
    }
    errors = {c: {k: _display(k, est[c][k] - est["truth"][k]) for k in ROWS}
              for c in ("linear", "linear_eq5", "lm", "rig", "rigs")}
    out = {"table": table, "reprojection_mean_abs_px": reproj, "errors": errors, "rigorous": rig,
           "rigorous_sightings": rigs, "lm": lm, "linear": lin, "sightings_rms_arcsec": rigs.sighting_rms_arcsec}
    if verbose:
        print(format_table(out))
    return out


def format_table(out: dict) -> str:
    """The Table 1-style comparison and the reprojection statistics as text."""
    lines = ["Document 002, section 4.2 (simulated with Table 1's optimised values as the truth)", ""]
    head = f"{'':<17}" + "".join(f"{TITLES[c]:>23}" for c in COLUMNS)
    lines.append(head)
    for row in out["table"]:
        k, u = row["parameter"], row["unit"]
        cells = []
        for c in COLUMNS:
            v = row[c]
            s = row.get(f"{c}_sigma")
            if not np.isfinite(v):
                cells.append(f"{'-':>12}{'':11}")
            elif s is not None and np.isfinite(s):
                cells.append(f"{v:>12.5f} ± {s:<8.5f}")
            else:
                cells.append(f"{v:>12.5f}{'':11}")
        lines.append(f"{k + ' [' + u + ']':<17}" + "".join(cells))
    lines += ["", "mean |reprojection error| [px], horizontal / vertical:"]
    for c, (h, v) in out["reprojection_mean_abs_px"].items():
        lines.append(f"  {TITLES.get(c, c):<24} {h:8.4f} / {v:.4f}")
    rs = out["rigorous_sightings"]
    lines += ["", "rigorous, images only: " + out["rigorous"].notes[0] if out["rigorous"].notes else "",
              "rigorous, with sightings: " + rs.observability.text(),
              f"sighting residuals rms: {rs.sighting_rms_arcsec[0]:.2f}\" / {rs.sighting_rms_arcsec[1]:.2f}\""]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
