"""The corpus of output faults: every writing command x every way its output folder can refuse a write.

Each case runs one command line (demo, simulate, calibrate, report, intersect, view) whose output goes to a
folder that cannot take it: ``--out`` is an existing file, lies below a file, is read-only, or sits on a
full disk (reported by ``shutil.disk_usage``, or the write itself failing with ENOSPC, or rerun's file
writer dying).  The promise (:func:`badinput.check`): exit code 2, no traceback, the message names the
path, and the folders around it, holding an earlier good result, byte-identical afterwards.  A calibration
that does not converge writes its last iterate beside, never over, an earlier good ``calibration.json``.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from collections import namedtuple
from dataclasses import dataclass
from pathlib import Path

import pytest
from badinput import BadInput, check

from theograph.cli import main


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    """A simulated project and its calibration (made once; the cases only read them)."""
    d = tmp_path_factory.mktemp("valid")
    assert main(["simulate", "demo", "--out", str(d / "project"), "-q"]) == 0
    assert main(["calibrate", str(d / "project" / "project.toml"), "--out", str(d / "result"), "-q",
                 "--statistics", "never"]) == 0
    return d


@dataclass(frozen=True)
class Command:
    """A writing command: its name, its argv for an output folder, and the file it writes there (``None``:
    the folder is ``--out``; else the folder holds that file, e.g. ``--rrd``)."""

    name: str
    argv: object  # (valid, folder) -> argv list
    file: str | None = None

    def target(self, folder: Path) -> Path:
        return folder if self.file is None else folder / self.file


COMMANDS = (
    # the earlier result is calibrate's, not a demo's: the demo writes over it only with --overwrite
    Command("demo", lambda v, o: ["demo", "--out", o, "-q", "--no-extras", "--overwrite"]),
    Command("simulate", lambda v, o: ["simulate", "demo", "--out", o, "-q"]),
    Command("calibrate", lambda v, o: ["calibrate", v / "project" / "project.toml", "--out", o, "-q",
                                       "--statistics", "never"]),
    Command("report", lambda v, o: ["report", v / "result" / "calibration.json", "--out", o, "-q"]),
    Command("intersect", lambda v, o: ["intersect", v / "project" / "project.toml", "--calibration",
                                       v / "result" / "calibration.json", "--out", o, "-q"]),
    Command("view", lambda v, o: ["view", v / "result" / "calibration.json", "--rrd", o / "view.rrd", "-q"],
            file="view.rrd"),
)

Setup = namedtuple("Setup", "folder named watched")  # the output folder, the path the message must name, watch


def _earlier_result(valid: Path, folder: Path) -> None:
    """A good earlier result in ``folder``: the files a run would replace."""
    folder.mkdir(parents=True, exist_ok=True)
    for f in (valid / "result").iterdir():
        shutil.copy2(f, folder / f.name)
    (folder / "view.rrd").write_bytes(b"an earlier recording")


def existing_file(valid, tmp, cmd, monkeypatch):
    """``--out`` names an existing file (view: ``--rrd`` names an existing folder)."""
    if cmd.file is None:
        out = tmp / "taken"
        out.write_text("not a folder\n")
        return Setup(out, out, [tmp])
    folder = tmp / "out"
    _earlier_result(valid, folder)
    (folder / cmd.file).unlink()
    (folder / cmd.file).mkdir()
    (folder / cmd.file / "keep.txt").write_text("kept\n")
    return Setup(folder, folder / cmd.file, [tmp])


def below_file(valid, tmp, cmd, monkeypatch):
    """``--out`` is a path below a file."""
    blocker = tmp / "a-file"
    blocker.write_text("not a folder\n")
    return Setup(blocker / "sub", blocker, [tmp])


def read_only(valid, tmp, cmd, monkeypatch):
    """``--out`` is a read-only folder holding an earlier result.  As root chmod does not stop writes: there
    the folder also reports itself not writable through ``os.access`` (what a read-only mount does)."""
    folder = tmp / "ro"
    _earlier_result(valid, folder)
    folder.chmod(0o555)
    if os.geteuid() == 0:
        real = os.access

        def access(path, mode, *a, **k):
            p, ro = Path(path).resolve(), folder.resolve()
            if mode & os.W_OK and (p == ro or ro in p.parents):
                return False
            return real(path, mode, *a, **k)

        monkeypatch.setattr(os, "access", access)
    return Setup(folder, folder, [tmp])


def full_disk(valid, tmp, cmd, monkeypatch):
    """The file system of ``--out`` has almost no free space left (as ``shutil.disk_usage`` reports it)."""
    folder = tmp / "full"
    _earlier_result(valid, folder)
    real = shutil.disk_usage
    monkeypatch.setattr(shutil, "disk_usage", lambda p: real(p)._replace(free=4096))
    return Setup(folder, folder, [tmp])


def no_space_on_write(valid, tmp, cmd, monkeypatch):
    """The disk fills while writing: the rename that would commit a file fails with ENOSPC."""
    folder = tmp / "filling"
    _earlier_result(valid, folder)

    def replace(src, dst, *a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))

    monkeypatch.setattr(os, "replace", replace)
    return Setup(folder, folder, [tmp])


def rerun_writer_dies(valid, tmp, cmd, monkeypatch):
    """rerun's file-writer thread dies (what it does on a full disk) while the recording is flushed."""
    import rerun as rr

    folder = tmp / "rrd"
    _earlier_result(valid, folder)

    def flush(self, *a, **k):
        raise RuntimeError("File-writer thread shut down prematurely")

    monkeypatch.setattr(rr.RecordingStream, "flush", flush)
    return Setup(folder, folder, [tmp])


FAULTS = {f.__name__: f for f in (existing_file, below_file, read_only, full_disk, no_space_on_write)}
ONLY = {"rerun_writer_dies": (rerun_writer_dies, ("view",))}
WORDS = {"existing_file": "directory", "below_file": "directory", "read_only": "writable", "full_disk": "space",
         "no_space_on_write": "space", "rerun_writer_dies": "view.rrd"}

CASES = [(c, f) for c in COMMANDS for f in FAULTS] + [(c, f) for f, (_, names) in ONLY.items()
                                                      for c in COMMANDS if c.name in names]


@pytest.mark.parametrize(("cmd", "fault"), CASES, ids=[f"{c.name}-{f}" for c, f in CASES])
def test_output_fault(valid, tmp_path, monkeypatch, capsys, cmd, fault):
    make = FAULTS[fault] if fault in FAULTS else ONLY[fault][0]
    setup = make(valid, tmp_path, cmd, monkeypatch)
    argv = tuple(cmd.argv(valid, setup.folder))
    case = BadInput(f"{cmd.name}/{fault}", argv, expect_code=2, names=(str(setup.named), WORDS[fault]))
    try:
        check(case, capsys, watched=setup.watched)
    finally:
        for p in (tmp_path / "ro",):
            if p.exists():
                p.chmod(0o755)
    leftovers = [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    assert not leftovers, f"{case}: temporary files left: {leftovers}"


def _not_converging(valid: Path, tmp: Path) -> Path:
    proj = tmp / "project"
    shutil.copytree(valid / "project", proj)
    text = (proj / "project.toml").read_text()
    (proj / "project.toml").write_text(text.replace("[control]", "[solver]\nmax_iterations = 1\n\n[control]", 1))
    return proj / "project.toml"


def test_not_converged_is_written_beside_the_good_result(valid, tmp_path, capsys):
    out = tmp_path / "results"
    _earlier_result(valid, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code = main(["calibrate", str(_not_converging(valid, tmp_path)), "--out", str(out), "-q",
                 "--statistics", "never"])
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err
    iterate = out / "calibration.not-converged.json"
    assert f"the last iterate is in {iterate}" in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name != iterate.name} == before
    data = json.loads(iterate.read_text())
    assert data["solver"]["converged"] is False
    good = json.loads((out / "calibration.json").read_text())
    assert good["solver"]["converged"] is True
    assert data["solver"]["iterations"] != good["solver"]["iterations"]


def test_not_converged_json_names_the_iterate(valid, tmp_path, capsys):
    out = tmp_path / "results"
    code = main(["calibrate", str(_not_converging(valid, tmp_path)), "--out", str(out), "-q", "--json",
                 "--statistics", "never"])
    s = json.loads(capsys.readouterr().out)
    assert code == 3 and s["converged"] is False
    assert Path(s["result"]) == out / "calibration.not-converged.json" and Path(s["result"]).is_file()
    assert not (out / "calibration.json").exists()


@pytest.mark.parametrize("which", [2, 4], ids=["calibrate", "intersect"])
def test_a_disk_that_fills_after_the_result_leaves_the_earlier_result_and_tables_whole(valid, tmp_path,
                                                                                        monkeypatch, capsys,
                                                                                        which):
    """The result and its tables are one write: a failure at the second file (the first table) must not
    leave a new calibration.json beside the earlier tables."""
    folder = tmp_path / "filling"
    _earlier_result(valid, folder)
    real, calls = os.replace, []

    def replace(src, dst, *a, **k):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    argv = tuple(COMMANDS[which].argv(valid, folder))
    check(BadInput(f"{COMMANDS[which].name}/fills after the result", argv, expect_code=2, names=("space",)),
          capsys, watched=[folder])
    assert len(calls) == 2, calls  # the result was written (into the staging folder) before the failure
    assert not [p for p in folder.iterdir() if p.name.startswith(".")], list(folder.iterdir())


def test_the_last_iterate_of_a_solve_that_did_not_converge_is_no_calibration(valid, tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["calibrate", str(_not_converging(valid, tmp_path)), "--out", str(out), "-q", "--statistics",
                 "never"]) == 3
    iterate = out / "calibration.not-converged.json"
    argv = ("intersect", valid / "project" / "project.toml", "--calibration", iterate, "--out", tmp_path / "ix", "-q")
    check(BadInput("intersect/not-converged calibration", argv, expect_code=2,
                   names=(str(iterate), "did not converge", "calibrate again")), capsys, watched=[tmp_path / "ix"])
