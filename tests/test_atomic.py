"""Atomic writes leave either the old file or the new one, never a half-written one."""

from __future__ import annotations

import errno
import os
import stat

import pytest

from zeno_session.atomic import append_line, atomic_open, atomic_write_json, atomic_write_text


def test_failed_write_keeps_old_content_and_leaves_no_temp(tmp_path):
    p = tmp_path / "x.txt"
    atomic_write_text(p, "old")
    with pytest.raises(RuntimeError), atomic_open(p) as fh:
        fh.write("new half")
        raise RuntimeError("crash mid-write")
    assert p.read_text() == "old"
    assert [q.name for q in tmp_path.iterdir()] == ["x.txt"]


def test_json_nan_becomes_null_and_append_line(tmp_path):
    atomic_write_json(tmp_path / "a.json", {"v": float("nan"), "w": [1.0, float("inf")]})
    assert '"v": null' in (tmp_path / "a.json").read_text()
    append_line(tmp_path / "e.jsonl", '{"a": 1}')
    append_line(tmp_path / "e.jsonl", '{"a": 2}')
    assert (tmp_path / "e.jsonl").read_text() == '{"a": 1}\n{"a": 2}\n'
    with pytest.raises(ValueError):
        append_line(tmp_path / "e.jsonl", "two\nlines")


def test_refuses_folders_devices_and_pipes_naming_the_target(tmp_path):
    """A rename over a FIFO or device would replace it (as root even /dev/null)."""
    folder = tmp_path / "dir"
    folder.mkdir()
    with pytest.raises(IsADirectoryError) as ei:
        atomic_write_text(folder, "x")
    assert ei.value.filename == str(folder)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(PermissionError, match="not a regular file") as ei:
        atomic_write_text(fifo, "x")
    assert ei.value.filename == str(fifo) and stat.S_ISFIFO(os.stat(fifo).st_mode)
    afile = tmp_path / "a.txt"
    afile.write_text("keep")
    with pytest.raises(NotADirectoryError, match="is a file, not a folder") as ei:
        atomic_write_text(afile / "sub" / "x.txt", "x")
    assert ei.value.filename == str(afile / "sub" / "x.txt") and afile.read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "dir", "pipe"]


def test_write_errors_name_the_target_not_the_temporary_file(tmp_path, monkeypatch):
    target = tmp_path / "out.csv"

    def full(*_a):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left") as ei:
        atomic_write_text(target, "data")
    assert ei.value.filename == str(target) and ei.value.errno == errno.ENOSPC
    assert list(tmp_path.iterdir()) == []


def test_check_writable_refuses_before_any_work(tmp_path):
    from zeno_session.atomic import check_writable
    from zeno_session.errors import InputError

    a_file = tmp_path / "f"
    a_file.write_text("x")
    check_writable(tmp_path / "new" / "deeper" / "out.csv")  # missing folders can be made
    check_writable(tmp_path / "plots", folder=True)
    for target, folder, message in (
            (tmp_path, False, f"{tmp_path}: is a folder, not a file"),
            (a_file, True, f"{a_file}: is a file, not a folder"),
            (a_file / "x.csv", False, f"{a_file}: is a file, not a folder"),
            ("/dev/null", False, "/dev/null: is not a regular file"),
            ("/proc/zeno/x.csv", False, "/proc: cannot write there")):
        with pytest.raises(InputError) as err:
            check_writable(target, folder=folder)
        assert str(err.value).startswith(message)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]  # the probes leave nothing
