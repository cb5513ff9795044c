"""examples/lab_then_field.py: the lab intrinsics, saved and read back, as a prior in a field calibration."""

import numpy as np
import pytest
from scripts import EXAMPLES, load_script

from theograph.units import arcsec_from_rad

EXAMPLE = EXAMPLES / "lab_then_field.py"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    mod = load_script(EXAMPLE, "lab_then_field")
    return mod.main(out_dir=tmp_path_factory.mktemp("lab"), verbose=False)


def test_both_stages_recover_the_truth_within_their_sigmas(out):
    assert out["lab"].result.converged and out["without"].converged and out["with_prior"].converged
    assert out["lab"].result.observability.ok
    assert out["max_normalised_error"] < 4.0
    assert 0.8 < out["lab"].result.sigma0 < 1.2 and 0.8 < out["with_prior"].sigma0 < 1.2


def test_the_lab_prior_breaks_the_long_lens_degeneracy(out):
    r = out["sigma_ratio"]
    # the principal distance and distortion come from the lab (two orders of magnitude) ...
    assert r["C1.focal_px"] > 50 and r["C1.k1"] > 50
    # ... and the principal point, which a long lens confuses with the mount rotation in the field
    assert r["C1.cx_px"] > 3 and r["C1.cy_px"] > 3
    assert r["S1/C1.mount_yaw"] > 3 and r["S1/C1.mount_pitch"] > 3
    # the mount now is as good as the lab's principal point allows: sigma(yaw) = sigma(cx) / f
    s_yaw = out["rows_with"]["S1/C1.mount_yaw"][1]
    s_cx = out["rows_with"]["C1.cx_px"][1]
    assert s_yaw == pytest.approx(s_cx / 6000.0, rel=0.1)
    assert arcsec_from_rad(s_yaw) < 60 < arcsec_from_rad(out["rows_without"]["S1/C1.mount_yaw"][1])
    # what the field data alone determine well is not changed
    for lab in ("S1.x", "S1.y", "S1.z", "S1.orientation"):
        assert r[lab] == pytest.approx(1.0, rel=0.05)
    assert np.isfinite(out["correlation"][("C1.cx_px", "S1/C1.mount_yaw")][1])
