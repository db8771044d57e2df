"""atomic.py at its edges (found by mutation testing, docs/testing.md): the JSON layout,
fsync on and off, the wording of write errors (with and without an OS reason), two
distinct outputs that are not the same file, and check_writable's refusals."""

from __future__ import annotations

import os
import tempfile

import pytest

from zeno_session import atomic
from zeno_session.errors import InputError


def test_json_is_indented_utf8_with_a_final_newline(tmp_path):
    atomic.atomic_write_json(tmp_path / "a.json", {"name": "Zoë", "v": [1, float("nan")]})
    assert (tmp_path / "a.json").read_text(encoding="utf-8") == (
        '{\n  "name": "Zoë",\n  "v": [\n    1,\n    null\n  ]\n}\n')


@pytest.mark.parametrize("fsync", [True, False])
def test_fsync_is_done_exactly_when_asked(tmp_path, monkeypatch, fsync):
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    atomic.atomic_write_json(tmp_path / "a.json", {"a": 1}, fsync=fsync)
    atomic.atomic_write_text(tmp_path / "b.txt", "x", fsync=fsync)
    atomic.append_line(tmp_path / "c.jsonl", "{}", fsync=fsync)
    # file + folder per atomic write, the file per append
    assert len(calls) == (5 if fsync else 0)


@pytest.mark.parametrize(("exc", "reason"), [(OSError(28, "No space left on device"),
                                             "No space left on device"),
                                            (OSError("quota"), "quota")])
def test_a_file_that_cannot_be_created_names_the_target_and_folder(tmp_path, monkeypatch,
                                                                    exc, reason):
    def refuse(*a, **kw):
        raise exc

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    target = tmp_path / "out.json"
    with pytest.raises(OSError) as err:
        atomic.atomic_write_text(target, "x")
    assert err.value.filename == str(target)
    assert err.value.strerror == f"cannot create a file in {tmp_path}: {reason}"


def test_a_failed_write_names_the_target_with_the_os_reason(tmp_path, monkeypatch):
    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError) as err:
        atomic.atomic_write_text(tmp_path / "out.txt", "x")
    assert (err.value.errno, err.value.strerror, err.value.filename) == (
        28, "No space left on device", str(tmp_path / "out.txt"))
    assert not list(tmp_path.iterdir())  # no temp file left, no target


def test_two_different_existing_files_are_two_outputs(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("1")
    b.write_text("2")
    atomic.check_outputs([("-o", a), ("--log", b)])  # distinct inodes: fine
    with pytest.raises(InputError, match="would overwrite the -o output"):
        atomic.check_outputs([("-o", a), ("--log", tmp_path / "x" / ".." / "a.csv")])


def test_check_writable_refusals_name_the_path(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError) as err:
        atomic.check_writable(f, folder=True)
    assert str(err.value) == f"{f}: is a file, not a folder"
    atomic.check_writable(tmp_path, folder=True)  # an existing folder is fine
    atomic.check_writable(tmp_path / "new" / "deeper", folder=True)
    with pytest.raises(InputError) as err:
        atomic.check_writable(f / "below.csv")
    assert str(err.value).startswith(f"{f}") and "not a folder" in str(err.value)
