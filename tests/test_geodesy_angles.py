"""parse_angle: every accepted spelling against hand-computed radians, and the error messages."""

from __future__ import annotations

import math

import pytest

from theograph.errors import InputError
from theograph.geodesy import parse_angle

DMS_12_30_15_5 = math.radians(12 + 30 / 60 + 15.5 / 3600)


@pytest.mark.parametrize("text,unit,expected", [
    ("12.5", "deg", math.radians(12.5)),
    ("-12.5°", "deg", math.radians(-12.5)),
    ("1e1", "deg", math.radians(10.0)),
    ("12°30'15.5\"", "deg", DMS_12_30_15_5),  # DMS text under unit 'deg' is read as DMS
    ("12°30'15.5\"", "dms", DMS_12_30_15_5),
    ("12d30m15.5s", "dms", DMS_12_30_15_5),
    ("12:30:15.5", "dms", DMS_12_30_15_5),
    ("12 30 15.5", "dms", DMS_12_30_15_5),
    ("-12 30 15.5", "dms", -DMS_12_30_15_5),
    ("12°30'15.5\"S", "dms", -DMS_12_30_15_5),
    ("W 12 30 15.5", "dms", -DMS_12_30_15_5),
    ("N12°30'15.5\"", "dms", DMS_12_30_15_5),
    ("100", "gon", math.pi / 2),
    ("100.0000g", "gon", math.pi / 2),
    ("400 gon", "gon", 2 * math.pi),
    ("3600", "arcsec", math.radians(1.0)),
    ('1.5"', "arcsec", math.radians(1.5 / 3600)),
    ("60'", "arcmin", math.radians(1.0)),
    ("1600", "mil", math.pi / 2),  # NATO: 6400 per circle
    ("1600 mil", "mil_nato", math.pi / 2),
    ("1500", "mil_warsaw", math.pi / 2),  # 6000 per circle
    ("1575", "mil_sweden", math.pi / 2),  # 6300 per circle
    ("0.25", "rad", 0.25),
    ("250 mrad", "mrad", 0.25),
    ("10000", "cc", math.pi / 200),  # 1 cc = 1e-4 gon
])
def test_parse_angle_values(text, unit, expected):
    assert parse_angle(text, unit) == pytest.approx(expected, rel=1e-15, abs=1e-16)


@pytest.mark.parametrize("text,unit,match", [
    ("abc", "deg", "'abc'"),
    ("12.5g", "deg", "'12.5g'"),
    ("100°", "gon", "'100°'.*gon"),
    ("12 61 0", "dms", "below 60"),
    ("N12 30 0S", "dms", "two hemisphere"),
    ("-12 30 0 S", "dms", "sign and a hemisphere"),
    ("", "deg", "empty"),
    ("nan", "deg", "'nan'"),
    ("12", "furlong", "unknown angle unit 'furlong'"),
])
def test_parse_angle_errors_quote_the_text(text, unit, match):
    with pytest.raises(InputError, match=match):
        parse_angle(text, unit)


def test_an_unreadable_dms_angle_is_said_once():
    with pytest.raises(InputError) as err:
        parse_angle("abc", "dms")
    assert str(err.value) == "cannot read 'abc' as an angle in degrees-minutes-seconds"


def test_parse_angle_rejects_non_text():
    with pytest.raises(InputError, match="12.5"):
        parse_angle(12.5, "deg")
