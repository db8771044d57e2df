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


# -- issue 18: atomic.py's surviving mutants of the third round -----------------------------
def test_check_writable_names_a_symbolic_link_loop(tmp_path):
    """The output given is a link loop: refused before any work, naming the path given."""
    loop = tmp_path / "loop.csv"
    loop.symlink_to(loop)
    with pytest.raises(InputError) as err:
        atomic.check_writable(loop)
    assert (str(err.value.source), err.value.message) == (str(loop), "is a symbolic link loop")
    assert str(err.value) == f"{loop}: is a symbolic link loop"


def test_check_writable_gives_the_os_reason_alone(tmp_path, monkeypatch):
    """A folder it cannot write in (as root no permission bit refuses, so the refusal is
    the one tempfile would raise): the reason in words, not the exception's repr."""
    def refuse(*a, **kw):
        raise PermissionError(13, "Permission denied", str(tmp_path / "tmpXYZ"))

    monkeypatch.setattr(tempfile, "TemporaryFile", refuse)
    with pytest.raises(InputError) as err:
        atomic.check_writable(tmp_path / "out.csv")
    assert str(err.value) == f"{tmp_path}: cannot write there: Permission denied"


def test_an_output_not_given_does_not_end_the_checks(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("data")
    with pytest.raises(InputError, match="is an input of this command"):
        atomic.check_outputs([("--log", None), ("-o", src)], [src])


def test_the_input_folder_refusal_word_for_word(tmp_path):
    folder = tmp_path / "S"
    folder.mkdir()
    inside = folder / "session.json"
    inside.write_text("{}")
    with pytest.raises(InputError) as err:
        atomic.check_outputs([("-o", inside)], folders=[folder])
    assert str(err.value) == (f"{inside}: is a file of this command's input folder; -o "
                              f"{inside} would overwrite it (give the output another name)")


def test_a_dangling_link_in_an_input_folder_does_not_break_the_hard_link_search(tmp_path):
    """An output with two hard links makes check_outputs walk the input folders; a file
    there that cannot be stat'ed (a dangling link) is passed over."""
    folder = tmp_path / "S"
    folder.mkdir()
    (folder / "gone.csv").symlink_to(tmp_path / "nowhere.csv")
    inside = folder / "trial.json"
    inside.write_text("{}")
    out = tmp_path / "out.json"
    out.write_text("mine")
    os.link(out, tmp_path / "out_link.json")          # two links, none of them in S
    atomic.check_outputs([("-o", out)], folders=[folder])
    os.link(inside, tmp_path / "hard.json")           # a hard link of S's file: found
    with pytest.raises(InputError, match="input folder"):
        atomic.check_outputs([("-o", tmp_path / "hard.json")], folders=[folder])


def test_a_failed_cleanup_does_not_hide_the_file_written_twice(tmp_path, monkeypatch):
    real = os.unlink

    def unlink(p, *a, **kw):  # the second temporary file vanished (removed by someone else)
        real(p, *a, **kw)
        raise FileNotFoundError(2, "No such file or directory", os.fspath(p))

    with pytest.raises(ValueError, match="written twice"), atomic.output_set():
        atomic.atomic_write_text(tmp_path / "a.txt", "1")
        monkeypatch.setattr(os, "unlink", unlink)
        atomic.atomic_write_text(tmp_path / "a.txt", "2")


def _failing_set(tmp_path, monkeypatch, *, restore_fails=False, no_links=False):
    """An output set of a (existing), b (new), c whose rename fails with EIO."""
    import errno

    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    a.write_text("old a")
    real = os.replace

    def replace(src, dst):
        if os.fspath(dst) == str(c):
            raise OSError(errno.EIO, "Input/output error")
        if restore_fails and ".bak.tmp" in os.fspath(src):
            raise OSError(errno.EIO, "restore failed")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    if no_links:                                      # a file system without hard links
        def link(*a, **kw):
            raise OSError(errno.EPERM, "Operation not permitted")
        monkeypatch.setattr(os, "link", link)
    with pytest.raises(OSError) as ei, atomic.output_set():
        for p in (a, b, c):
            atomic.atomic_write_text(p, "new")
    return a, b, c, ei.value


def test_a_restore_that_fails_does_not_replace_the_first_error(tmp_path, monkeypatch):
    _a, b, c, err = _failing_set(tmp_path, monkeypatch, restore_fails=True)
    assert (err.strerror, err.filename) == ("Input/output error", str(c))
    assert not b.exists() and not c.exists()          # the new file is still removed


def test_without_a_backup_a_replaced_target_is_removed_on_rollback(tmp_path, monkeypatch):
    """No hard link could be made, so a's old content cannot come back: as documented, the
    renamed targets are removed rather than left half a set."""
    a, b, c, err = _failing_set(tmp_path, monkeypatch, no_links=True)
    assert err.filename == str(c)
    assert not a.exists() and not b.exists() and not c.exists()
    assert list(tmp_path.iterdir()) == []             # no temporary or backup file left
