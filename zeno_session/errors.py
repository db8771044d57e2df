"""The one error type for bad user input: it names the file and what is wrong with it.

The CLI prints it as `error: <file>: <what is wrong>` and exits 2; the app shows it in a
message (`describe_error`, the one place an error becomes the operator's title and text).
Anything else escaping is a bug, not bad input.
"""

from __future__ import annotations

import os


class InputError(Exception):
    """Bad input from a file, an argument or a device; `source` names it."""

    def __init__(self, source: str | os.PathLike[str], message: str) -> None:
        self.source = os.fspath(source)
        self.message = message
        super().__init__(f"{self.source}: {message}")

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        # pickled as (source, message): it crosses process boundaries (Dask workers)
        return (type(self), (self.source, self.message))


class RobotError(Exception):
    """A robot/bus fault (servo alarm, lost port, timeout); the robot has been stopped."""


def file_problem(error: OSError) -> str:
    """`<file>: <what is wrong>` for an OS error on a file (the CLI's line and the app's text)."""
    return f"{error.filename or '?'}: {error.strerror or error}"


def describe_error(error: BaseException) -> tuple[str, str]:
    """(title, text) for the operator: bad input names its file; robot faults say so."""
    if isinstance(error, InputError):
        return "Bad input", f"{error.source}: {error.message}"
    if isinstance(error, RobotError):
        return "Robot fault", f"{error} — the robot has been stopped."
    if isinstance(error, (FileNotFoundError, IsADirectoryError, PermissionError)):
        return "File problem", file_problem(error)
    return "Unexpected error", f"{type(error).__name__}: {error}"
