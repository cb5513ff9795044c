"""residuals.csv: an observation of more than three components, or of components with units of their own,
is written one row per component in its own unit (rad as arcsec); the others as one row of up to three."""

import pytest

from theograph.project.tables import RESIDUAL_COLUMNS, residual_rows
from theograph.units import arcsec_from_rad


def _family(**kw):
    base = {"family": "f", "group": "g", "unit": "px", "labels": ["a", "b"], "raw": [[1.0, 2.0], [3.0, 4.0]],
            "whitened": [[0.5, 1.0], [1.5, 2.0]], "weights": [1.0, 1.0]}
    return {**base, **kw}


def test_a_parameter_prior_of_four_components_has_a_row_for_each_in_its_unit():
    fam = _family(family="lab prior", group="priors", unit="internal", labels=["lab prior"],
                  raw=[[2.0, -1.0, 0.5, 1e-5]], whitened=[[1.0, -1.0, 0.5, 2.0]], weights=[1.0],
                  components=["C1.focal_px", "C1.cx_px", "C1.cy_px", "S1/C1.mount_pitch"],
                  row_units=["px", "px", "px", "rad"], w_test=[[0.9, -1.1, 0.4, 2.2]])
    rows = residual_rows({"residuals": [fam]})
    col = {c: i for i, c in enumerate(RESIDUAL_COLUMNS)}
    assert [r[col["observation"]] for r in rows] == ["lab prior.C1.focal_px", "lab prior.C1.cx_px", "lab prior.C1.cy_px",
                                                      "lab prior.S1/C1.mount_pitch"]
    assert [r[col["unit"]] for r in rows] == ["px", "px", "px", "arcsec"]
    assert rows[3][col["r1"]] == pytest.approx(float(arcsec_from_rad(1e-5)))
    assert [r[col["w1"]] for r in rows] == [1.0, -1.0, 0.5, 2.0]
    assert [r[col["w_test1"]] for r in rows] == [0.9, -1.1, 0.4, 2.2]
    assert all(r[col["r2"]] is None and r[col["w_norm"]] == pytest.approx(2.5) for r in rows)


def test_observations_of_up_to_three_components_are_one_row_each():
    rows = residual_rows({"residuals": [_family(unit="rad")]})
    assert len(rows) == 2 and rows[0][3] == "arcsec"
    assert rows[1][4] == pytest.approx(float(arcsec_from_rad(3.0))) and rows[1][6] is None
