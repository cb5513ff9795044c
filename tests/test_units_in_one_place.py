"""``theograph/units.py`` is the one place that converts units: no degree, arcsecond, gon or millimetre
factor in the code anywhere else (comments and docstrings may name them).  A conversion that appears
elsewhere fails here; route it through :mod:`theograph.units` (``rad_from_deg``, ``mm_from_m`` ...)."""

import io
import re
import tokenize
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WHERE = ("theograph", "factors", "viz", "examples")
CONVERSION = re.compile(
    r"(np|math)\.pi\s*/\s*(180|200)\b|\b(180|200)(\.0*)?\s*/\s*(np|math)\.pi"      # deg, gon
    r"|np\.(deg2rad|rad2deg|radians|degrees)\b|math\.(radians|degrees)\b"
    r"|\b206264|\b648000\b|\b3600(\.0*)?\b"                                     # arcseconds
    r"|\b1e-?3\s*\*|\*\s*1e-?3\b|/\s*1e-?3\b|\b1000(\.0*)?\s*\*|\*\s*1000(\.0*)?\b|/\s*1000(\.0*)?\b"  # mm, km
    r"|\b1e6\s*\*|\*\s*1e6\b"                                                   # um
)
#: (file, text on the line) that match but convert no unit of angle or length.
ALLOWED = {
    ("theograph/units.py", ""),                                   # the one place
    ("theograph/progress.py", "divmod(seconds, 3600)"),           # hours of a clock
    ("theograph/instruments/simulated/geocom.py", "int(t * 1000)"),  # GeoCOM's time stamps are in ms
    ("examples/intersection_trajectory.py", "seconds * 1e3"),     # a duration in ms
    ("theograph/cli/cmd_track.py", "MAX_DURATION_S = 3600.0"),    # a limit of one hour, not a conversion
}


def _code(path: Path) -> list[tuple[int, str]]:
    """(line number, code) of a Python file with its comments and its plain strings (docstrings) blanked;
    f-strings are kept, since their fields are code."""
    src = path.read_text(encoding="utf-8")
    lines = src.splitlines()
    kept = [list(line) for line in lines]
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        is_plain_string = tok.type == tokenize.STRING and "f" not in tok.string.split(tok.string[-1])[0].lower()
        if tok.type == tokenize.COMMENT or is_plain_string:
            (r0, c0), (r1, c1) = tok.start, tok.end
            for r in range(r0, r1 + 1):
                a = c0 if r == r0 else 0
                b = c1 if r == r1 else len(kept[r - 1])
                kept[r - 1][a:b] = " " * (b - a)
    return [(i + 1, "".join(k)) for i, k in enumerate(kept)]


def _allowed(rel: str, line: str) -> bool:
    return any(rel == f and text in line for f, text in ALLOWED)


def test_the_pattern_catches_conversions():
    for bad in ("x * 180 / np.pi", "np.radians(a)", "math.degrees(e)", "v * 206264.8", "s / 3600.0",
                "1e-3 * noise_mm", "sigma * 1000", "d / 1000.0", "x * 1e3", "change * 1e6", "np.pi / 200"):
        assert CONVERSION.search(bad), bad
    for good in ("tol = 1e-9", "n_max = 10000", "x * 1e-30", "rad_from_deg(a)", "mm_from_m(x)", "1e-6 * overall"):
        assert not CONVERSION.search(good), good


def test_no_unit_conversion_outside_units_py():
    found = []
    for root in WHERE:
        for path in sorted((REPO / root).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            for n, code in _code(path):
                if CONVERSION.search(code) and not _allowed(rel, code):
                    found.append(f"{rel}:{n}: {code.strip()[:120]}")
    assert not found, "unit conversions outside theograph/units.py:\n" + "\n".join(found)
