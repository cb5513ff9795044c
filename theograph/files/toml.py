"""Reading TOML with errors that name the line: tomllib plus a light scanner that maps keys to lines.

``tomllib`` returns plain dictionaries without positions.  :func:`key_lines` scans the text once and
records the line on which every table header and key (including keys of one-line inline tables) appears,
so a validation error about ``stations.S1.prior.index_error.sigma_arcsec`` can say "line 23".  The
scanner does not validate TOML (tomllib does); it only needs to find keys in files tomllib accepted.
"""

from __future__ import annotations

import difflib
import re
import tomllib

from theograph.errors import FileFormatError
from theograph.files.reading import read_input_text

_BARE = r"[A-Za-z0-9_-]+"
_QUOTED = r'"(?:[^"\\]|\\.)*"|\'[^\']*\''
_KEY = rf"(?:{_BARE}|{_QUOTED})"
_DOTTED = rf"{_KEY}(?:\s*\.\s*{_KEY})*"
_TABLE_RE = re.compile(rf"^\s*(\[\[?)\s*({_DOTTED})\s*\]\]?")
_ASSIGN_RE = re.compile(rf"^\s*({_DOTTED})\s*=")
_INNER_RE = re.compile(rf"(?:^|[{{,])\s*({_DOTTED})\s*=")
_PART_RE = re.compile(_KEY)


def _parts(dotted: str) -> tuple[str, ...]:
    out = []
    for m in _PART_RE.finditer(dotted):
        p = m.group(0)
        if p[0] in "\"'":
            p = p[1:-1]
        out.append(p)
    return tuple(out)


def _strip_strings(line: str) -> str:
    """The line with string contents blanked (so brackets and '#' inside strings are not counted)."""
    return re.sub(_QUOTED, lambda m: '"' + " " * (len(m.group(0)) - 2) + '"', line)


def key_lines(text: str) -> dict[tuple, int]:
    """Line number (1-based) of every table header and key; array-of-table entries get their index
    (``("observations", 0, "file")``)."""
    out: dict[tuple, int] = {}
    current: tuple = ()
    counters: dict[tuple, int] = {}
    depth = 0
    for no, raw in enumerate(text.splitlines(), start=1):
        line = _strip_strings(raw).split("#", 1)[0]
        if depth == 0:
            m = _TABLE_RE.match(line)
            if m:
                path = _parts(m.group(2))
                if m.group(1) == "[[":
                    i = counters.get(path, -1) + 1
                    counters[path] = i
                    current = path + (i,)
                else:
                    current = path
                out.setdefault(current, no)
                continue
            m = _ASSIGN_RE.match(line)
            if m:
                key = current + _parts(m.group(1))
                out.setdefault(key, no)
                rest = line[m.end():]
                if rest.lstrip().startswith("{"):
                    for im in _INNER_RE.finditer(rest.lstrip()[1:]):
                        out.setdefault(key + _parts(im.group(1)), no)
        depth += line.count("[") + line.count("{") - line.count("]") - line.count("}")
        depth = max(depth, 0)
    return out


class TomlDocument:
    """A parsed TOML file that knows where its keys are, for error messages."""

    def __init__(self, path, text: str | None = None):
        self.path = str(path)
        if text is None:
            text = read_input_text(path)
        if not text.strip():
            raise FileFormatError("the file is empty (expected a TOML file with a schema line)", path=self.path)
        try:
            self.data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            msg = str(exc)
            m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
            line = int(m.group(1)) if m else None
            msg = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg)
            hint = (" (this looks like a CSV file: the project is the .toml file that names it)"
                    if self.path.lower().endswith((".csv", ".txt")) else
                    " (this looks like a result file: 'theograph report' or 'theograph view' shows it, and "
                    "the project it was solved from is the .toml file)"
                    if self.path.lower().endswith(".json") or text.lstrip().startswith("{") else "")
            raise FileFormatError(f"not valid TOML: {msg}{hint}", path=self.path, line=line) from None
        self.lines = key_lines(text)

    def line_of(self, path: tuple) -> int | None:
        """Line of the longest prefix of ``path`` that has one."""
        path = tuple(path)
        for n in range(len(path), 0, -1):
            line = self.lines.get(path[:n])
            if line is not None:
                return line
        return None

    def error(self, message: str, path: tuple) -> FileFormatError:
        return FileFormatError(message, path=self.path, line=self.line_of(path), field=dotted(path))


def dotted(path: tuple) -> str:
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + p
    return out


def suggestion(name: str, known) -> str:
    """' (did you mean 'x'?)' or a list of what is allowed."""
    known = sorted(known)
    if not known:
        return "; there are none"
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    if close:
        return f"; did you mean {close[0]!r}?"
    if len(known) <= 12:
        return f"; expected one of {', '.join(known)}"
    return ""
