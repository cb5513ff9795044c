"""No absolute path of any machine and no path to the reference documents' own files in what the project
ships and documents: the documents are cited by author, title and year (docs/method-00*.md)."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WHERE = ("README.md", "docs", "theograph", "examples", "factors", "viz")
TEXT = {".md", ".py", ".toml", ".txt", ".csv", ".json", ".svg", ".html", ".rst", ".cfg", ".ini", ".yaml", ".yml"}
FORBIDDEN = re.compile(
    r"(?<![\w.~-])/(work|tmp|home|root|Users|mnt|opt|srv|var/folders)/"   # absolute paths of a machine
    r"|(?<!\w)[A-Za-z]:\\(?=\w)"                                         # C:\Users ...
    r"|\bseeds/|\bshared/"                                                  # the sessions' reference folders
    r"|\b00[0-2]_[0-9a-f]{16}\.txt"                                         # the reference documents' files
)


def _files():
    for name in WHERE:
        root = REPO / name
        paths = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for p in paths:
            if p.suffix in TEXT and "__pycache__" not in p.parts:
                yield p


def test_the_pattern_catches_what_it_must():
    # made-up examples of each form (none names a file that exists anywhere)
    for bad in ("see /srv/example/notes.txt", "written to /opt/example/out", "C:\\Users\\me",
                "../shared/example", "000_0123456789abcdef.txt", "/Users/example/theograph"):
        assert FORBIDDEN.search(bad), bad
    for good in ("theograph demo --out demo-out", "a/tmp/b", "docs/method-000.md", "rad/s", "1/tmp"):
        assert not FORBIDDEN.search(good), good


def test_no_machine_or_reference_document_paths():
    found = []
    for p in _files():
        for n, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if FORBIDDEN.search(line):
                found.append(f"{p.relative_to(REPO)}:{n}: {line.strip()[:120]}")
    assert not found, "machine or reference-document paths:\n" + "\n".join(found)
