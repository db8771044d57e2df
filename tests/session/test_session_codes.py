"""Subject codes are pseudonyms (SPEC §8): the documented pattern, and nothing that could
reach the file system as a path or that is plainly a name."""

from __future__ import annotations

import pytest

from zeno_session.errors import InputError
from zeno_session.session.codes import (
    MAX_CODE_LENGTH,
    validate_operator,
    validate_subject_code,
)


@pytest.mark.parametrize("code", ["S01", "P-017", "ab_12", "7", "X" * 31 + "1", "s01"])
def test_valid_codes(code):
    assert validate_subject_code(code) == code


@pytest.mark.parametrize(("code", "why"), [
    ("", "required"),
    ("..", r"'\.\.'"),
    ("S01/..", r"'\.\.'"),
    ("../S01", r"'\.\.'"),
    ("S01/x", "path separator"),
    ("S01\\x", "path separator"),
    ("C:S01", "path separator"),
    ("S01.x", "not a pseudonym"),
    ("S 01", "not a pseudonym"),
    ("_S01", "not a pseudonym"),
    ("-S01", "not a pseudonym"),
    ("S01\n", "not a pseudonym"),
    ("Sé01", "not a pseudonym"),
    ("Anna", "no digit"),
    ("JohnSmith", "no digit"),
    ("COM1", "reserved"),
    ("lpt3", "reserved"),
    ("S" * MAX_CODE_LENGTH + "1", "longer than 32"),
])
def test_invalid_codes(code, why):
    with pytest.raises(InputError, match=why):
        validate_subject_code(code)


def test_error_names_the_source():
    with pytest.raises(InputError) as exc:
        validate_subject_code("a/b", source="--subject-id")
    assert str(exc.value).startswith("--subject-id: ")


def test_operator_is_one_bounded_line():
    assert validate_operator("  R. Balakrishnan ") == "R. Balakrishnan"
    assert validate_operator("") == ""
    with pytest.raises(InputError, match="single line"):
        validate_operator("a\nb")
    with pytest.raises(InputError, match="64"):
        validate_operator("x" * 65)
