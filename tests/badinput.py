"""A harness for the corpus of malformed inputs: run one command line on a corrupted copy of a valid input and
check what the project promises for a user's mistake.

    case = BadInput("project/negative sigma", argv, expect_code=2, names=("images.csv", "line 5", "sigma_px"))
    check(case, capsys, watched=[out_dir])

:func:`check` asserts the exit code, that no traceback was printed, that the message names what the case
says (file, line, field), and that every folder in ``watched`` is byte-identical afterwards (nothing written,
nothing half-written).  Each test module builds its cases from a valid input by a list of corruptions
(generated, so that one corruption is applied to many fields).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from theograph.cli import main


@dataclass(frozen=True)
class BadInput:
    """One corrupted input: a name for the report, the command line, the exit code expected, and words the
    error must contain (the file, the line, the field, the allowed range ...)."""

    name: str
    argv: tuple
    expect_code: int = 2
    names: tuple = ()

    def __str__(self) -> str:
        return self.name


def snapshot(folder: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file below ``folder`` ({} when it does not exist)."""
    folder = Path(folder)
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def run(case: BadInput, capsys) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main([str(a) for a in case.argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def check(case: BadInput, capsys, watched=()) -> str:
    """Run ``case`` and assert the promise; returns the error line."""
    before = {str(w): snapshot(w) for w in watched}
    code, out, err = run(case, capsys)
    assert "Traceback" not in err and "Traceback" not in out, f"{case}: a traceback\n{err}"
    assert code == case.expect_code, f"{case}: exit code {code}, expected {case.expect_code}\n{err}"
    lines = [ln for ln in err.splitlines() if ln.startswith("theograph: error:")]
    assert lines, f"{case}: no 'theograph: error:' line\n{err}"
    message = " ".join(lines)
    for words in case.names:
        assert words in message, f"{case}: the message does not name {words!r}: {message}"
    for w in watched:
        assert snapshot(w) == before[str(w)], f"{case}: {w} changed"
    return message
