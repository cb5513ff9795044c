"""No command writes into theograph's package (its shipped examples, the source tree) by default: each
command runs on a shipped example from a temporary working directory, with the defaults, and the package
folders are unchanged afterwards; where a command chose the folder itself it wrote into the working
directory and printed where."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from test_bad_input_reading import GKF

import theograph
from theograph.cli import main

PACKAGE = Path(theograph.__file__).resolve().parent
DATA = PACKAGE / "data"
ROOT = PACKAGE.parent


def _snapshot() -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file of the package and the source folders beside it; Python's bytecode
    caches are not a command's writing."""
    out = {}
    for top in (PACKAGE, ROOT / "factors", ROOT / "viz", ROOT / "examples", ROOT / "docs"):
        if not top.is_dir():
            continue
        for dirpath, dirnames, filenames in os.walk(top):
            dirnames[:] = [d for d in dirnames if d != "__pycache__"]
            for f in filenames:
                p = Path(dirpath) / f
                st = p.stat()
                out[str(p.relative_to(ROOT))] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Every command once, from a temporary working directory: {command: (exit code, stdout, cwd)}."""
    cwd = tmp_path_factory.mktemp("cwd")
    before = _snapshot()
    here = os.getcwd()
    os.chdir(cwd)
    results = {}
    try:
        import io
        from contextlib import redirect_stdout

        (cwd / "tiny.gkf").write_text(GKF)
        lab = DATA / "joint" / "lab" / "result.json"
        commands = {
            "calibrate": ["calibrate", str(DATA / "two_pole" / "project.toml")],
            "demo": ["demo", "--out", "demo", "--no-extras"],
            "simulate": ["simulate", "pan_tilt", "--out", "sim"],
            "intersect": ["intersect", "demo/project/project.toml", "--calibration", "demo/calibration.json",
                          "--out", "ix"],
            "acquire": ["acquire", "--device", "stream", "--simulate", "--out", "sess", "--duration", "0.3"],
            "report": ["report", str(lab)],
            "view": ["view", str(lab)],
            "experiment": ["experiment", "collimator", "--study", "offset", "--trials", "2", "--out", "exp"],
            "gama": ["gama", "tiny.gkf"],
        }
        for name, argv in commands.items():
            buf = io.StringIO()
            with redirect_stdout(buf):
                code = main(argv + ["-q"])
            results[name] = (code, buf.getvalue(), cwd)
    finally:
        os.chdir(here)
    results["_changed"] = sorted(k for k in set(before) | set(_snapshot()) if before.get(k) != _snapshot().get(k))
    return results


def test_no_command_writes_into_the_package_or_the_source_tree(runs):
    assert {n: r[0] for n, r in runs.items() if n != "_changed"} == {n: 0 for n in runs if n != "_changed"}
    assert runs["_changed"] == []


@pytest.mark.parametrize("command, written, printed", [
    ("calibrate", "field-section-4.2-results/calibration.json", "result: "),
    ("report", "result-report/result.html", "report: "),
    ("view", "result.rrd", "recording: "),
])
def test_a_shipped_examples_output_goes_to_the_working_directory_and_is_printed(runs, command, written, printed):
    code, out, cwd = runs[command]
    assert (cwd / written).is_file()
    line = next(x for x in out.splitlines() if x.startswith(printed))
    assert Path(line[len(printed):].strip()) == cwd / written


def test_intersects_printed_next_step_writes_the_intersection_page(runs, capsys):
    import shlex

    code, out, cwd = runs["intersect"]
    line = next(x for x in out.splitlines() if x.startswith("next: theograph report "))
    here = os.getcwd()
    os.chdir(cwd)
    try:
        assert main(shlex.split(line[len("next: theograph "):]) + ["-q"]) == 0
    finally:
        os.chdir(here)
    assert "<h1>Intersection of demo</h1>" in (cwd / "ix" / "report" / "intersection.html").read_text(encoding="utf-8")


def _blocks(text: str) -> list[list[str]]:
    """The command lines of every fenced code block of a Markdown text."""
    blocks, inside = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            inside = not inside
            if inside:
                blocks.append([])
        elif inside:
            blocks[-1].append(line.split("#")[0].strip())
    return blocks


def test_the_docs_read_a_result_where_calibrate_wrote_it():
    """In docs/ and the README, a command after ``theograph calibrate`` without ``--out`` on a shipped example
    reads the result from the folder calibrate writes it to (``NAME-results`` in the working directory)."""
    import tomllib

    wrong = []
    for doc in [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]:
        for block in _blocks(doc.read_text()):
            folder = None
            for line in block:
                words = line.split()
                if words[:2] == ["theograph", "calibrate"]:
                    project = ROOT / words[2]
                    shipped = "--out" not in words and project.is_file() and DATA in project.resolve().parents
                    folder = (tomllib.loads(project.read_text())["name"] + "-results") if shipped else None
                elif folder is not None and any(w.endswith("/calibration.json") for w in words):
                    result = next(w for w in words if w.endswith("/calibration.json"))
                    if result != f"{folder}/calibration.json":
                        wrong.append(f"{doc.name}: {line!r} (calibrate wrote {folder}/calibration.json)")
    assert wrong == []
