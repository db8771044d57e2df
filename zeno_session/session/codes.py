"""Subject codes are pseudonyms: validated so a code is a safe folder name and never a name.

Pattern (documented in docs/session.md): 1–32 characters from `A–Z a–z 0–9 - _`, starting
with a letter or digit, containing at least one digit (so a plain first name such as
"Anna" is refused), and not a reserved device name (CON, NUL, COM1, ...). Dots, spaces and
path separators are never allowed, so `..`, `a/b` and `C:\\x` cannot reach the file system.
"""

from __future__ import annotations

import re

from zeno_session.errors import InputError

MAX_CODE_LENGTH = 32
CODE_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")
_RESERVED = {"con", "prn", "aux", "nul", *(f"com{i}" for i in range(10)),
             *(f"lpt{i}" for i in range(10))}
MAX_OPERATOR_LENGTH = 64


def validate_subject_code(code: str, *, source: str = "subject code") -> str:
    """Return `code` if it is a valid pseudonym, else raise `InputError` saying why."""
    if not isinstance(code, str) or not code:
        raise InputError(source, "a subject code is required (e.g. S01)")
    shown = code if len(code) <= 40 else code[:40] + "…"
    if len(code) > MAX_CODE_LENGTH:
        raise InputError(source, f"{shown!r} is longer than {MAX_CODE_LENGTH} characters")
    if ".." in code:
        raise InputError(source, f"{shown!r} contains '..'")
    if any(sep in code for sep in ("/", "\\", ":")):
        raise InputError(source, f"{shown!r} contains a path separator")
    if not CODE_PATTERN.fullmatch(code):
        raise InputError(source, f"{shown!r} is not a pseudonym code: use 1-{MAX_CODE_LENGTH} "
                                 "letters, digits, '-' or '_', starting with a letter or digit")
    if not any(ch.isdigit() for ch in code):
        raise InputError(source, f"{shown!r} has no digit: use a pseudonym code such as S01, "
                                 "never the subject's name")
    if code.lower() in _RESERVED:
        raise InputError(source, f"{shown!r} is a reserved device name")
    return code


def validate_operator(name: str, *, source: str = "operator") -> str:
    """The operator's free-text label: one line, at most 64 characters (may be empty)."""
    if not isinstance(name, str):
        raise InputError(source, "must be text")
    if any(ch in name for ch in "\r\n\t\x00"):
        raise InputError(source, "must be a single line")
    if len(name) > MAX_OPERATOR_LENGTH:
        raise InputError(source, f"longer than {MAX_OPERATOR_LENGTH} characters")
    return name.strip()
