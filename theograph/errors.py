"""The project's own exceptions.

Every error raised for a user's mistake is a :class:`TheographError`; the command line turns those into a
one-line message and a non-zero exit code instead of a traceback.  Messages quote what was received.
"""

from __future__ import annotations


class TheographError(Exception):
    """Base class of every error theograph raises on purpose."""


class InputError(TheographError, ValueError):
    """Bad input: wrong shape, non-finite numbers, unknown names, values out of range."""


class FileFormatError(InputError):
    """A file that does not follow its schema.  Carries the file, line/row and field."""

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None,
                 field: str | None = None):
        where = ""
        if path is not None:
            where = str(path)
            if line is not None:
                where += f", line {line}"
            if field is not None:
                where += f", field '{field}'"
            where += ": "
        super().__init__(where + message)
        self.path = path
        self.line = line
        self.field = field


class OutputError(TheographError):
    """A result cannot be written: the output folder is a file, not writable, or its disk is full.  ``path``
    names the folder or file concerned; nothing was half-written and no earlier file was replaced."""

    def __init__(self, message: str, *, path=None):
        super().__init__(message)
        self.path = path


class ObservabilityError(TheographError):
    """The data cannot determine some parameters (or only combinations of them).

    ``report`` holds the :class:`theograph.observability.ObservabilityReport` that explains which.
    """

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class IndeterminateError(ObservabilityError):
    """GTSAM found the linear system indeterminate (or too poorly conditioned to solve) near a variable.

    ``variable`` names the variable GTSAM was eliminating (None when its message named none)."""

    def __init__(self, message: str, variable: str | None = None, report=None):
        super().__init__(message, report)
        self.variable = variable


class GeometryError(InputError):
    """A configuration that cannot be imaged or computed (e.g. a point behind the camera).  ``rows``: the
    observations (indices into what was computed) it concerns, where known, and ``what`` the message without
    its location, for a caller that can name them better."""

    def __init__(self, message: str, rows=None, what: str | None = None):
        super().__init__(message)
        self.rows = rows
        self.what = what


class ConvergenceError(TheographError):
    """The optimiser did not reach a solution (diverged or hit a non-finite cost)."""


class InstrumentError(TheographError):
    """A device did not answer, answered garbage, or refused a command."""
