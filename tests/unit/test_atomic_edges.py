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


def _refusal(path) -> OSError:
    with pytest.raises(OSError) as err:
        atomic.atomic_write_text(path, "x")
    return err.value


def test_each_refused_target_has_its_errno_reason_and_path(tmp_path):
    import errno

    folder = tmp_path / "a_folder"
    folder.mkdir()
    e = _refusal(folder)
    assert (type(e), e.errno, e.strerror, e.filename) == (
        IsADirectoryError, errno.EISDIR, "is a folder, not a file", str(folder))
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    e = _refusal(fifo)
    assert (type(e), e.errno, e.filename) == (PermissionError, errno.EPERM, str(fifo))
    assert e.strerror == ("is not a regular file (a device, pipe or socket); refusing to "
                          "replace it")
    afile = tmp_path / "afile"
    afile.write_text("keep")
    e = _refusal(afile / "sub" / "x.txt")
    assert (type(e), e.errno, e.strerror, e.filename) == (
        NotADirectoryError, errno.ENOTDIR, f"{afile} is a file, not a folder",
        str(afile / "sub" / "x.txt"))
    loop = tmp_path / "loop"
    os.symlink(loop, loop)
    e = _refusal(loop)
    assert (e.errno, e.strerror, e.filename) == (errno.ELOOP, "is a symbolic link loop",
                                                 str(loop))
    assert afile.read_text() == "keep"


def test_missing_parent_folders_are_made_and_a_failure_says_which(tmp_path, monkeypatch):
    atomic.atomic_write_text(tmp_path / "a" / "b" / "c.txt", "x")
    atomic.append_line(tmp_path / "d" / "e" / "f.jsonl", "{}")
    assert (tmp_path / "a/b/c.txt").read_text() == "x"
    assert (tmp_path / "d/e/f.jsonl").read_text() == "{}\n"

    def refuse(self, *a, **kw):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(type(tmp_path), "mkdir", refuse)
    e = _refusal(tmp_path / "g" / "h.txt")
    assert (e.errno, e.filename) == (13, str(tmp_path / "g" / "h.txt"))
    assert e.strerror == f"cannot create the folder {tmp_path / 'g'}: Permission denied"


def test_a_log_line_with_a_newline_is_refused_saying_so(tmp_path):
    with pytest.raises(ValueError) as err:
        atomic.append_line(tmp_path / "e.jsonl", "a\nb")
    assert str(err.value) == "a log line must not contain a newline"


@pytest.mark.parametrize("proc", [True, False])
def test_new_files_get_0666_less_the_umask(tmp_path, monkeypatch, proc):
    """Read from /proc where there is one, else by the set-and-restore fallback."""
    import builtins

    if not proc:
        real_open = builtins.open

        def no_proc(path, *a, **kw):
            if str(path).startswith("/proc"):
                raise FileNotFoundError(2, "No such file", str(path))
            return real_open(path, *a, **kw)

        monkeypatch.setattr(builtins, "open", no_proc)
    old = os.umask(0o027)
    try:
        assert atomic.current_umask() == 0o027
        assert os.umask(0o027) == 0o027  # the fallback put it back
        atomic.atomic_write_text(tmp_path / "new.txt", "x")
        assert (tmp_path / "new.txt").stat().st_mode & 0o777 == 0o640
        os.umask(0o022)
        atomic.atomic_write_text(tmp_path / "new2.txt", "x")
        assert (tmp_path / "new2.txt").stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)


def test_numpy_values_become_plain_json(tmp_path):
    import numpy as np

    atomic.atomic_write_json(tmp_path / "n.json", {"a": np.array([1.5, np.nan]),
                                                  "b": np.float64(np.inf), "c": np.int64(3),
                                                  "d": (float("-inf"), 2.0)})
    import json

    assert json.loads((tmp_path / "n.json").read_text()) == {"a": [1.5, None], "b": None,
                                                             "c": 3, "d": [None, 2.0]}


def test_writes_are_fsynced_by_default(tmp_path, monkeypatch):
    """Durable unless a caller opts out (scores.csv, the workbook): the defaults fsync."""
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    atomic.atomic_write_bytes(tmp_path / "a.bin", b"x")
    atomic.atomic_write_json(tmp_path / "b.json", {})
    atomic.append_line(tmp_path / "c.jsonl", "{}")
    assert len(calls) == 2 + 2 + 1
