"""Reading a user's input file, with the one-line errors every reader gives (SPEC §10).

`what` names the kind of file expected, with its article ("an angle CSV file", "a
skeleton file"), so each message says what the file should have been.
"""

from __future__ import annotations

from pathlib import Path

from zeno_session.errors import InputError

#: how much of a file's start is checked for NUL bytes (binary content)
BINARY_PROBE = 65536


def read_input_bytes(path: Path, what: str) -> bytes:
    """The file's bytes; `InputError` for a directory, a missing, unreadable or empty file."""
    if path.is_dir():
        raise InputError(path, f"is a directory, not {what}")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror or exc}") from None
    if not raw.strip():
        raise InputError(path, "empty file")
    return raw


def decode_input_text(path: Path, raw: bytes, what: str) -> str:
    """`raw` as UTF-8 text (a BOM dropped); `InputError` for binary or non-UTF-8 content."""
    if b"\x00" in raw[:BINARY_PROBE]:
        raise InputError(path, f"binary data, not {what}")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(path, f"not text (not UTF-8), not {what}") from None
