"""What an operator types for a session or trial, checked: subject code, operator, gesture, weights.

Subject codes are pseudonyms: validated so a code is a safe folder name and never a name.

Pattern (documented in docs/session.md): 1–32 characters from `A–Z a–z 0–9 - _`, starting
with a letter or digit, containing at least one digit (so a plain first name such as
"Anna" is refused), and not a reserved device name (CON, NUL, COM1, ...). Dots, spaces and
path separators are never allowed, so `..`, `a/b` and `C:\\x` cannot reach the file system.
"""

from __future__ import annotations

import re
from typing import Any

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


def validate_gesture(gesture: str, *, source: str = "gesture") -> str:
    """A trial's gesture name, stripped: one line, 1-64 characters, no slashes."""
    gesture = str(gesture).strip()
    if not gesture or len(gesture) > 64 or any(ch in gesture for ch in "\r\n\t/\\"):
        raise InputError(source, f"{gesture!r}: give a one-line name (at most 64 "
                                 "characters, no slashes)")
    return gesture


def validate_weight_lb(name: str, value: Any, *, body: bool = False) -> float:
    """A weight in lb: a load lifted from 0 up to 10000, or (`body`) a body weight above 0;
    `name` is the option or field named in the error."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(name, f"not a number: {value!r}") from None
    if body and not (v > 0 and v < 1e4):
        raise InputError(name, f"a body weight must be above 0 and below 10000 lb, not "
                               f"{value!r}")
    if not (v >= 0 and v < 1e4):
        raise InputError(name, f"must be between 0 and 10000 lb, not {value!r}")
    return v
