"""The one error type for bad user input: it names the file and what is wrong with it.

The CLI prints it as `error: <file>: <what is wrong>` and exits 2; the app shows it in a
message. Anything else escaping is a bug, not bad input.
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
