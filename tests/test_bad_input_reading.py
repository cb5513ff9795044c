"""The corpus of malformed inputs, reading side: every file a command reads, replaced by each kind of file
that is not a readable text file (a directory, a FIFO, /dev/zero, a symlink loop, a file over the size
limit, non-UTF-8 bytes on a known line), plus XML entity bombs and duplicate declarations.

Each case runs the command line and checks (tests/badinput.py) exit code 2, no traceback, a message that
names the file and what is wrong with it (the kind of file, the line of the bad byte, both lines of a
duplicate), and the output folder unchanged.  The cases are generated: every reader x every corruption.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest
from badinput import BadInput, check

from theograph.cli import main

GAMA = Path(__file__).resolve().parents[2] / "shared" / "peer-data" / "gnu-gama"

# A gama-local network small enough to write here: two fixed points, one adjusted, one distance each.
GKF = """<?xml version="1.0" ?>
<gama-local xmlns="http://www.gnu.org/software/gama/gama-local">
<network axes-xy="ne">
<description>
a tiny network for the malformed-input corpus
</description>
<parameters sigma-apr="1" conf-pr="0.95" sigma-act="apriori" />
<points-observations distance-stdev="5">
<point id="A" x="0" y="0" fix="xy" />
<point id="B" x="100" y="0" fix="xy" />
<point id="P" x="50" y="50" adj="xy" />
<obs from="P">
<distance to="A" val="70.711" />
<distance to="B" val="70.710" />
<distance to="A" val="70.712" />
</obs>
</points-observations>
</network>
</gama-local>
"""


@dataclass(frozen=True)
class Reader:
    """One file a command reads: ``target`` the file (relative to the case's folder) and ``argv`` the
    command line (``{d}`` the folder, ``{out}`` an output folder that must stay untouched)."""

    name: str
    target: str
    argv: tuple


READERS = [
    Reader("project toml", "project.toml", ("calibrate", "{d}/project.toml", "--out", "{out}")),
    Reader("control csv", "control.csv", ("calibrate", "{d}/project.toml", "--check")),
    Reader("image csv", "images.csv", ("calibrate", "{d}/project.toml", "--check")),
    Reader("truth json", "truth.json", ("calibrate", "{d}/project.toml", "--check", "--truth", "{d}/truth.json")),
    Reader("result json (report)", "res/calibration.json", ("report", "{d}/res/calibration.json", "--out", "{out}")),
    Reader("result json (intersect)", "res/calibration.json",
           ("intersect", "{d}/project.toml", "--calibration", "{d}/res/calibration.json", "--out", "{out}")),
    Reader("scenario toml", "scenario.toml", ("simulate", "{d}/scenario.toml", "--out", "{out}")),
    Reader("two-pole csv", "two_pole/poles.csv", ("calibrate", "{d}/two_pole/project.toml", "--check")),
    Reader("gama gkf", "net.gkf", ("gama", "{d}/net.gkf")),
    Reader("gama result xml", "net.xml", ("gama", "{d}/net.gkf", "--compare", "{d}/net.xml")),
]


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> Path:
    """A folder with one valid input of every reader: a simulated project, its calibration, a scenario,
    the shipped two-pole project, a gama network and a gama result."""
    from theograph.project.scenario import scenario_path

    d = tmp_path_factory.mktemp("valid")
    assert main(["simulate", "demo", "--out", str(d), "-q"]) == 0
    assert main(["calibrate", str(d / "project.toml"), "--out", str(d / "res"), "-q", "--statistics", "never"]) == 0
    shutil.copy(scenario_path("demo"), d / "scenario.toml")
    shutil.copytree(scenario_path("demo").parents[1] / "two_pole", d / "two_pole")
    (d / "net.gkf").write_text(GKF, encoding="utf-8")
    xml = GAMA / "minimal.xml"
    if xml.is_file():
        shutil.copy(xml, d / "net.xml")
    return d


def _case_folder(valid: Path, tmp_path: Path) -> Path:
    d = tmp_path / "in"
    shutil.copytree(valid, d, symlinks=True)
    return d


def _argv(reader: Reader, d: Path, out: Path) -> tuple:
    return tuple(a.format(d=d, out=out) for a in reader.argv)


def _replace(path: Path, kind: str) -> tuple:
    """Replace ``path`` by a file of ``kind``; returns the words its error must contain."""
    path.unlink()
    if kind == "directory":
        path.mkdir()
        return ("directory",)
    if kind == "fifo":
        os.mkfifo(path)
        return ("FIFO",)
    if kind == "dev-zero":
        path.symlink_to("/dev/zero")
        return ("character device",)
    if kind == "symlink-loop":
        other = path.with_name(path.name + ".loop")
        path.symlink_to(other.name)
        other.symlink_to(path.name)
        return ("symbolic links",)
    raise AssertionError(kind)


SPECIAL = ("directory", "fifo", "dev-zero", "symlink-loop")


def _needs(reader: Reader, d: Path):
    if not (d / reader.target).exists() and not (d / reader.target).is_symlink():
        pytest.skip(f"no valid {reader.target} (GNU Gama peer data not found at {GAMA})")


@pytest.mark.parametrize("kind", SPECIAL)
@pytest.mark.parametrize("reader", READERS, ids=lambda r: r.name)
def test_special_file(valid, tmp_path, capsys, reader, kind):
    d = _case_folder(valid, tmp_path)
    _needs(reader, d)
    out = tmp_path / "out"
    words = _replace(d / reader.target, kind)
    check(BadInput(f"{reader.name}/{kind}", _argv(reader, d, out), 2, (reader.target.rpartition("/")[2],) + words),
          capsys, watched=[out, d])


@pytest.mark.parametrize("reader", READERS, ids=lambda r: r.name)
def test_file_over_the_size_limit(valid, tmp_path, capsys, monkeypatch, reader):
    """The target padded with blank lines (valid in every format) to twice the largest input; the limit set
    between the two, so that only the target is refused."""
    d = _case_folder(valid, tmp_path)
    _needs(reader, d)
    out = tmp_path / "out"
    largest = max(p.stat().st_size for p in d.rglob("*") if p.is_file())
    target = d / reader.target
    with open(target, "ab") as f:
        f.write(b"\n" * (2 * largest))
    monkeypatch.setenv("THEOGRAPH_MAX_INPUT_MB", str(1.5 * largest / 2**20))
    check(BadInput(f"{reader.name}/too large", _argv(reader, d, out), 2, (target.name, "THEOGRAPH_MAX_INPUT_MB")),
          capsys, watched=[out, d])


def _bad_byte_line(data: bytes) -> tuple[bytes, int]:
    """``data`` with an ISO-8859-1 'é' inside the first quoted value (or the first cell) of its 5th
    non-empty line; returns the bytes and that line's number."""
    lines = data.split(b"\n")
    seen = 0
    for i, line in enumerate(lines):
        if line.strip() and not line.lstrip().startswith(b"<?xml"):
            seen += 1
            if seen == 5:
                q = line.find(b'"')
                at = q + 1 if q >= 0 else len(line) - len(line.lstrip()) + 1
                lines[i] = line[:at] + b"\xe9" + line[at:]
                return b"\n".join(lines), i + 1
    raise AssertionError("fewer than 5 lines")


@pytest.mark.parametrize("reader", READERS, ids=lambda r: r.name)
def test_non_utf8_byte_names_its_line(valid, tmp_path, capsys, reader):
    d = _case_folder(valid, tmp_path)
    _needs(reader, d)
    out = tmp_path / "out"
    target = d / reader.target
    data, line = _bad_byte_line(target.read_bytes())
    target.write_bytes(data)
    check(BadInput(f"{reader.name}/latin-1 byte", _argv(reader, d, out), 2, (target.name, f"line {line}:")),
          capsys, watched=[out, d])


# ----- XML: entity declarations, long text ---------------------------------------------------------
def _gkf_with_doctype(doctype: str, description: str = "&e9;") -> str:
    head, _, rest = GKF.partition("<gama-local")
    body = ("<gama-local" + rest).replace("a tiny network for the malformed-input corpus", description)
    return head + doctype + "\n" + body


LAUGHS = "<!DOCTYPE gama-local [\n<!ENTITY e0 \"lol\">\n" + "".join(
    f"<!ENTITY e{i} \"{('&e' + str(i - 1) + ';') * 10}\">\n" for i in range(1, 10)) + "]>"


@pytest.mark.parametrize("name, doctype, description, line", [
    ("billion laughs", LAUGHS, "&e9;", 3),
    ("one internal entity", '<!DOCTYPE gama-local [\n<!ENTITY who "me">\n]>', "&who;", 3),
    ("external entity", '<!DOCTYPE gama-local [\n<!ENTITY x SYSTEM "file:///etc/passwd">\n]>', "&x;", 3),
])
@pytest.mark.parametrize("file", ["gkf", "xml"])
def test_xml_entity_declarations_are_refused(valid, tmp_path, capsys, name, doctype, description, line, file):
    d = _case_folder(valid, tmp_path)
    if file == "xml":
        _needs(READERS[-1], d)
        target = d / "net.xml"
        text = target.read_text(encoding="utf-8")
        head, _, rest = text.partition("<gama-local-adjustment")
        target.write_text(head.rstrip("\n") + "\n" + doctype.replace("gama-local", "gama-local-adjustment")
                          + "\n<gama-local-adjustment" + rest, encoding="utf-8")
        line = head.rstrip("\n").count("\n") + line
        argv = ("gama", d / "net.gkf", "--compare", target)
    else:
        target = d / "net.gkf"
        target.write_text(_gkf_with_doctype(doctype, description), encoding="utf-8")
        argv = ("gama", target)
    check(BadInput(f"{file}/{name}", argv, 2, (target.name, f"line {line}", "entity")), capsys, watched=[d])


def test_long_description_is_read_whole(tmp_path, capsys):
    """A 2 MB description in 200000 lines (each a separate piece of character data for expat) is read
    exactly, and the network still adjusts."""
    from theograph.gama.gkf import read_gkf

    text = "".join(f"line {i:06d}\n" for i in range(200_000))
    gkf = tmp_path / "long.gkf"
    gkf.write_text(GKF.replace("a tiny network for the malformed-input corpus", text), encoding="utf-8")
    assert read_gkf(gkf).description.strip() == text.strip()
    capsys.readouterr()
    assert main(["gama", str(gkf), "-q"]) == 0


# ----- duplicate declarations ----------------------------------------------------------------------
def _gkf_lines(text: str) -> dict[str, int]:
    return {ln.strip(): i for i, ln in enumerate(text.splitlines(), start=1)}


@pytest.mark.parametrize("pid", ["A", "P"])
def test_gama_point_declared_twice(tmp_path, capsys, pid):
    first = next(ln for ln in GKF.splitlines() if f'<point id="{pid}"' in ln)
    again = first.replace('x="', 'x="25')
    text = GKF.replace("</points-observations>", again + "\n</points-observations>")
    lines = _gkf_lines(text)
    gkf = tmp_path / "twice.gkf"
    gkf.write_text(text, encoding="utf-8")
    check(BadInput(f"gkf/point {pid} twice", ("gama", gkf), 2,
                   (gkf.name, f"line {lines[again.strip()]}", f"line {lines[first.strip()]}", repr(pid))),
          capsys, watched=[tmp_path])


@pytest.mark.parametrize("target, column", [("control.csv", "point"), ("images.csv", "point")])
def test_csv_row_given_twice(valid, tmp_path, capsys, target, column):
    """A data row repeated at the end of the file: both lines named."""
    d = _case_folder(valid, tmp_path)
    path = d / target
    lines = path.read_text(encoding="utf-8").splitlines()
    first = next(i for i, ln in enumerate(lines, start=1) if ln and not ln.startswith("#") and i > 2)
    path.write_text("\n".join(lines + [lines[first - 1]]) + "\n", encoding="utf-8")
    check(BadInput(f"{target}/row twice", ("calibrate", d / "project.toml", "--check"), 2,
                   (target, f"line {len(lines) + 1}", f"line {first}", column)), capsys, watched=[d])


def test_approximate_point_given_twice(valid, tmp_path, capsys):
    d = _case_folder(valid, tmp_path)
    rows = ["point,x_m,y_m,z_m", "T1,0,0,1", "T2,1,0,1", "T1,0,1,1"]
    (d / "approx.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    with open(d / "project.toml", "a", encoding="utf-8") as f:
        f.write('\n[points]\nfile = "approx.csv"\n')
    check(BadInput("approx.csv/point twice", ("calibrate", d / "project.toml", "--check"), 2,
                   ("approx.csv", "line 4", "line 2", "point")), capsys, watched=[d])


# ----- the input layer itself ----------------------------------------------------------------------
@pytest.mark.parametrize("data, line, column", [
    (b"ab\ncd\xe9f\n", 2, 3),
    (b"x\r\n\xc3\xa9\xc3\xa9\xff\r\n", 2, 3),  # columns count characters, not bytes; CRLF lines
    (b"\xef\xbb\xbf\xff", 1, 1),  # after a byte-order mark
])
def test_bad_byte_line_and_column(data, line, column):
    from theograph.errors import FileFormatError
    from theograph.files.reading import decode_utf8

    with pytest.raises(FileFormatError) as err:
        decode_utf8(data, "f.csv")
    assert err.value.line == line and f"at column {column} " in str(err.value)


def test_decoding_drops_the_bom_and_unifies_line_ends():
    from theograph.files.reading import decode_utf8

    assert decode_utf8("\ufeffa\r\nb\rc\n".encode(), "f") == "a\nb\nc\n"


@pytest.mark.parametrize("raw", ["0", "-1", "lots", "inf", "nan"])
def test_size_limit_variable_must_be_a_positive_number(monkeypatch, raw):
    from theograph.errors import InputError
    from theograph.files.reading import max_input_bytes

    monkeypatch.setenv("THEOGRAPH_MAX_INPUT_MB", raw)
    with pytest.raises(InputError, match="THEOGRAPH_MAX_INPUT_MB"):
        max_input_bytes()
    monkeypatch.setenv("THEOGRAPH_MAX_INPUT_MB", "0.5")
    assert max_input_bytes() == 2**19


@pytest.mark.parametrize(("name", "text", "words"), [
    ("empty.toml", "", ("empty.toml", "the file is empty")),
    ("blank.toml", "\n  \n", ("blank.toml", "the file is empty")),
    ("images.csv", "station,camera,image\nS1,C1,I1\n", ("images.csv", "line 1", "looks like a CSV file")),
])
def test_an_empty_project_or_a_csv_given_as_the_project_is_named_for_what_it_is(tmp_path, capsys, name, text,
                                                                                 words):
    path = tmp_path / name
    path.write_text(text)
    check(BadInput(f"project/{name}", ("calibrate", path, "--out", tmp_path / "out"), names=words), capsys,
          watched=[tmp_path / "out"])
