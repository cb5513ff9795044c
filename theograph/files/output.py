"""Writing output: every file theograph writes goes through :func:`write_atomic`.

Before anything is written the target folder is checked (:func:`prepare_folder`): it exists or can be
made, it is a folder (not a file, not below a file), it is writable, and its file system has room for an
estimate of what will be written plus :data:`FREE_RESERVE`.  The file is then written to a temporary file
in the same folder and renamed over the target (``os.replace``), so a failure leaves neither a half-written
file nor a damaged earlier one.  Every ``OSError`` becomes an :class:`~theograph.errors.OutputError` naming
the path (exit code 2 at the command line).  Commands check their folder before they compute, so a folder
that cannot take the output is reported before any work is done.  Several files that belong together (a
result and its tables) are written into a staging folder first and moved into place only when all of them
are written (:func:`staged`): a failure on the way leaves the target folder as it was.  Files that name
each other by their final paths (a result naming its project file) are written in place instead, with the
entries they replace moved aside first (:func:`replacing`), so that a failure again leaves the folder as it
was.  A command replaces existing files only when told (``--overwrite``): :func:`check_replacing`.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from theograph.errors import OutputError

FREE_RESERVE = 1 << 20  # bytes left free beyond the estimate: a file system this full fails the next write


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _existing_ancestor(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (a file, when the path lies below a file)."""
    p = path
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def prepare_folder(folder, option: str = "output folder", estimate: int = 0, create: bool = True) -> Path:
    """Check that ``folder`` can take about ``estimate`` bytes of new files and make it (``create``; else
    only checked, for a command that writes later, after its computation).  ``option`` names the folder
    in messages (``--out``).  Raises :class:`OutputError` naming the path."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{option} {folder} exists and is not a directory", path=folder)
    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise OutputError(f"{option} {folder}: {base} is a file, not a directory", path=base)
    if not os.access(base, os.W_OK | os.X_OK):
        what = "the folder" if base == folder else f"its nearest existing folder {base}"
        raise OutputError(f"{option} {folder}: {what} is not writable (permissions or a read-only file system)",
                          path=base)
    try:
        free = shutil.disk_usage(base).free
    except OSError as exc:
        raise OutputError(f"{option} {folder}: cannot read the free space ({_reason(exc)})", path=base) from None
    need = int(estimate) + FREE_RESERVE
    if free < need:
        raise OutputError(f"{option} {folder}: not enough free space on its file system ({free} bytes free, "
                          f"about {need} needed)", path=base)
    if create:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"{option} {folder}: cannot make the directory ({_reason(exc)})",
                              path=folder) from None
    return folder


def check_target(path, option: str = "output file", estimate: int = 0, create: bool = False) -> Path:
    """:func:`prepare_folder` for the folder of the file ``path``, and ``path`` itself not a directory."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path} is a directory, not a file", path=path)
    prepare_folder(path.parent, f"{option} {path}: the folder", estimate, create)
    return path


def check_replacing(paths, overwrite: bool, command: str) -> list[Path]:
    """The files of ``paths`` that exist, which ``command`` (e.g. ``'import-aicon'``) is about to replace; when
    there are any and ``overwrite`` is false an :class:`OutputError` (exit code 2) naming them and
    ``--overwrite`` instead, so that nothing the user may have edited is replaced without a word."""
    there = [Path(p) for p in dict.fromkeys(map(str, paths)) if os.path.lexists(p)]
    if there and not overwrite:
        raise OutputError(f"{command} would replace {', '.join(map(str, there))}: choose another output or pass "
                          "--overwrite to replace " + ("it" if len(there) == 1 else "them"), path=there[0])
    return there


def default_permissions(path) -> None:
    """Give a file made by ``tempfile.mkstemp`` (mode 0600) the permissions of an ordinary new file."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def write_atomic(path, content: str | bytes | Callable[[Path], None], estimate: int | None = None) -> Path:
    """Write ``content`` to ``path`` (its folder made) atomically and return the path.

    ``content``: text (UTF-8, newlines as given), bytes, or a function that writes the file it is given
    (a temporary path in the target folder; e.g. a rerun recording).  ``estimate``: bytes the space check
    expects (default: the size of text or bytes, nothing beyond :data:`FREE_RESERVE` for a function)."""
    path = Path(path)
    data = content.encode("utf-8") if isinstance(content, str) else content
    if estimate is None:
        estimate = len(data) if isinstance(data, bytes) else 0
    check_target(path, "cannot write", estimate, create=True)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        if isinstance(data, bytes):
            with os.fdopen(fd, "wb") as f:
                f.write(data)
        else:
            os.close(fd)
            data(Path(tmp))
        default_permissions(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {_reason(exc)}", path=path) from None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text_atomic(path, text: str) -> Path:
    """:func:`write_atomic` of text."""
    return write_atomic(path, text)


@contextmanager
def staged(folder) -> Iterator[Path]:
    """Write several files as one: yields a hidden staging folder inside ``folder`` (checked, and made, by
    :func:`prepare_folder`); when the block ends without an error every file in it is moved into
    ``folder`` (renames within one file system, which need no space), else the staging folder is removed
    and ``folder`` is as it was."""
    folder = prepare_folder(folder)
    try:
        stage = Path(tempfile.mkdtemp(dir=folder, prefix=".theograph-staging-"))
    except OSError as exc:
        raise OutputError(f"cannot write into {folder}: {_reason(exc)}", path=folder) from None
    try:
        yield stage
        files = [p for p in sorted(stage.rglob("*")) if p.is_file()]
        try:
            for f in files:
                target = folder / f.relative_to(stage)
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(f, target)
        except OSError as exc:
            raise OutputError(f"cannot move the written files into {folder}: {_reason(exc)}", path=folder) from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def _merge_back(backup: Path, folder: Path, replaced: list[Path]) -> None:
    """Move every entry of ``backup`` back into ``folder`` where nothing took its place (recursing into
    folders that exist in both); the paths something did take go into ``replaced``."""
    for entry in sorted(backup.iterdir()):
        target = folder / entry.name
        if not os.path.lexists(target):
            os.replace(entry, target)
        elif entry.is_dir() and not entry.is_symlink() and target.is_dir() and not target.is_symlink():
            _merge_back(entry, target, replaced)
        else:
            replaced.append(target)


@contextmanager
def replacing(folder, names) -> Iterator[list[Path]]:
    """Write several files in place as one, for files that name each other by their final paths (so that
    :func:`staged` cannot write them elsewhere first).  The entries ``names`` (top-level names in ``folder``,
    files or folders) that exist are moved aside into a hidden folder inside ``folder`` (renames: no space
    needed) before the block runs.  When it ends without an error, what it did not write over is moved
    back (so a folder such as ``report/`` keeps the files the block did not write) and the list yielded
    receives the paths it wrote over; else everything the block wrote under ``names`` is removed and the
    earlier entries are moved back: ``folder`` is as it was.  The block must write only under ``names``."""
    folder = Path(folder)
    existed = folder.exists()
    folder = prepare_folder(folder)
    try:
        backup = Path(tempfile.mkdtemp(dir=folder, prefix=".theograph-replaced-"))
    except OSError as exc:
        raise OutputError(f"cannot write into {folder}: {_reason(exc)}", path=folder) from None
    names = sorted({str(n) for n in names})
    replaced: list[Path] = []
    keep = False  # the backup holds earlier files that could not be put back: left for the user

    def restore(written: bool) -> None:
        """Remove what the block wrote (``written``) and move the earlier entries back."""
        for n in names if written else ():
            if os.path.lexists(folder / n):
                _remove(folder / n)
        for entry in backup.iterdir():
            os.replace(entry, folder / entry.name)

    try:
        try:
            for n in names:
                if os.path.lexists(folder / n):
                    os.replace(folder / n, backup / n)
        except OSError as exc:
            restore(written=False)
            raise OutputError(f"cannot move the earlier {n} in {folder} aside: {_reason(exc)}", path=folder) from None
        try:
            yield replaced
        except BaseException:
            try:
                restore(written=True)
            except OSError as exc:
                keep = True
                raise OutputError(f"the writing into {folder} failed, and so did putting the earlier files back "
                                  f"({_reason(exc)}): they are in {backup}", path=backup) from None
            raise
        try:
            _merge_back(backup, folder, replaced)
        except OSError as exc:
            keep = True
            raise OutputError(f"cannot move the earlier files back into {folder} ({_reason(exc)}): they are in "
                              f"{backup}", path=backup) from None
    finally:
        if not keep:
            shutil.rmtree(backup, ignore_errors=True)
            if not existed and folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()  # made for the block, which left nothing
