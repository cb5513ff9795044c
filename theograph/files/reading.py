"""Reading a user's input file: a regular file of bounded size, decoded as UTF-8, every failure a
:class:`~theograph.errors.FileFormatError` that names the file (and the line of a bad byte).

Every reader of user files (project and scenario TOML, observation CSV, result and truth JSON, Gama XML)
goes through :func:`read_input_bytes` or :func:`read_input_text`, so that a directory, a FIFO, a device such
as ``/dev/zero`` or a symlink loop is named for what it is before anything is opened for reading (a FIFO
would block, a device would be read for ever), and a file larger than :func:`max_input_bytes` is refused
before it is read into memory.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from theograph.errors import FileFormatError, InputError

MAX_INPUT_MB = 512.0
"""Default size limit of one input file (MiB); the environment variable ``THEOGRAPH_MAX_INPUT_MB``
overrides it."""

LIMIT_VARIABLE = "THEOGRAPH_MAX_INPUT_MB"

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def max_input_bytes() -> int:
    """The size limit of one input file in bytes: ``THEOGRAPH_MAX_INPUT_MB`` (MiB, may be fractional) or
    :data:`MAX_INPUT_MB`."""
    raw = os.environ.get(LIMIT_VARIABLE)
    if raw is None or raw.strip() == "":
        return int(MAX_INPUT_MB * 2**20)
    try:
        mb = float(raw)
    except ValueError:
        mb = -1.0
    if not mb > 0 or mb == float("inf"):
        raise InputError(f"{LIMIT_VARIABLE}={raw!r}: expected a positive number of MiB")
    return int(mb * 2**20)


def kind_of(mode: int) -> str:
    """'a directory', 'a named pipe (FIFO)', ... for a ``st_mode`` that is not a regular file."""
    for test, words in _KINDS:
        if test(mode):
            return words
    return "not a regular file"


def _limit_words(size: int, limit: int) -> str:
    return (f"the file has {size / 2**20:.3g} MiB, more than the limit of {limit / 2**20:.3g} MiB for an input "
            f"file (set {LIMIT_VARIABLE} to raise it)")


def input_problem(path) -> str | None:
    """What keeps ``path`` from being read as an input file ('file not found', 'expected a regular file,
    got a directory', the size limit, ...), following symlinks; None when it is a regular file within the
    limit.  Opens nothing."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "file not found"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "cannot read: a loop of symbolic links"
        return f"cannot read: {exc.strerror}"
    if not stat.S_ISREG(st.st_mode):
        return f"expected a regular file, got {kind_of(st.st_mode)}"
    limit = max_input_bytes()
    if st.st_size > limit:
        return _limit_words(st.st_size, limit)
    return None


def check_input(path) -> None:
    """Raise :class:`FileFormatError` naming ``path`` unless it can be read (see :func:`input_problem`)."""
    problem = input_problem(path)
    if problem is not None:
        raise FileFormatError(problem, path=str(path))


def read_input_bytes(path) -> bytes:
    """The content of the regular file ``path`` (checked by :func:`check_input` first).

    The file is opened non-blocking and checked again on the open descriptor, so that a file swapped for a
    FIFO or a device between the check and the open is refused too, and at most limit + 1 bytes are read
    (a file that grows while being read)."""
    check_input(path)
    limit = max_input_bytes()
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror}", path=str(path)) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise FileFormatError(f"expected a regular file, got {kind_of(st.st_mode)}", path=str(path))
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise FileFormatError(f"cannot read: {exc.strerror}", path=str(path)) from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise FileFormatError(_limit_words(len(data), limit), path=str(path))
    return data


def decode_utf8(data: bytes, path) -> str:
    """``data`` as text: UTF-8 (a leading byte-order mark dropped), line ends made ``\\n`` as Python's
    text files do; a bad byte is reported with its line and column."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        start = data.rfind(b"\n", 0, exc.start) + 1
        line = data.count(b"\n", 0, exc.start) + 1
        column = len(data[start:exc.start].decode("utf-8", errors="replace")) + 1
        raise FileFormatError(f"not valid UTF-8: byte 0x{data[exc.start]:02x} at column {column} "
                              "(save the file as UTF-8)", path=str(path), line=line) from None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text


def read_input_text(path) -> str:
    """The UTF-8 text of the regular file ``path``; see :func:`read_input_bytes` and :func:`decode_utf8`."""
    return decode_utf8(read_input_bytes(Path(path)), path)


def read_input_json(path):
    """The JSON document in the file ``path`` (read by :func:`read_input_text`); a syntax error is a
    :class:`FileFormatError` with its line."""
    import json

    try:
        return json.loads(read_input_text(path))
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"not valid JSON: {exc.msg}", path=str(path), line=exc.lineno) from None
