"""Reading a user's input file, with the one-line errors every reader gives (SPEC §10).

`what` names the kind of file expected, with its article ("an angle CSV file", "a
skeleton file"), so each message says what the file should have been.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from zeno_session.errors import InputError

#: how much of a file's start is checked for NUL bytes (binary content)
BINARY_PROBE = 65536


def read_input_bytes(path: Path, what: str, limit: int | None = None) -> bytes:
    """The file's bytes (its first `limit` only, if given); `InputError` for a directory, a
    missing, unreadable or empty file."""
    if path.is_dir():
        raise InputError(path, f"is a directory, not {what}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(-1 if limit is None else limit)
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror or exc}") from None
    if not raw.strip():
        raise InputError(path, "empty file")
    return raw


def check_input_text(path: Path, raw: bytes, what: str) -> bytes:
    """`raw` without a UTF-8 BOM; `InputError` for binary or non-UTF-8 content.

    Judged on the first `BINARY_PROBE` bytes only, so a big numeric table is not decoded
    twice (its parser reads the bytes); a multi-byte character cut at the probe's end is fine.
    """
    head = raw[:BINARY_PROBE]
    if b"\x00" in head:
        raise InputError(path, f"binary data, not {what}")
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4 or len(raw) <= len(head):
            raise InputError(path, f"not text (not UTF-8), not {what}") from None
    return raw[3:] if raw.startswith(b"\xef\xbb\xbf") else raw


def parse_json(path: str | os.PathLike[str], text: str, what: str = "") -> Any:
    """`json.loads(text)`; `InputError` naming `path` for text that is not JSON and for JSON
    nested too deeply for the parser (a RecursionError otherwise). `what` ("a DMP model")
    is added to the message about bad JSON."""
    import json

    try:
        return json.loads(text)
    except RecursionError:
        raise InputError(path, "JSON nested too deeply (more than about 900 levels); not a "
                               "file this program wrote") from None
    except ValueError as exc:
        raise InputError(path, f"not JSON ({exc}), not {what}" if what
                         else f"unreadable JSON ({exc})") from None


def decode_input_text(path: Path, raw: bytes, what: str) -> str:
    """`raw` as UTF-8 text (a BOM dropped); `InputError` for binary or non-UTF-8 content."""
    check_input_text(path, raw, what)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(path, f"not text (not UTF-8), not {what}") from None
