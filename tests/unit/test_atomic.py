"""Atomic writes leave either the old file or the new one, never a half-written one."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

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


def test_append_after_a_torn_line_ends_it_first(tmp_path):
    """A crash mid-append leaves a line without its newline: the next line must start on
    a line of its own (else both are one corrupt line and the new event is lost)."""
    log = tmp_path / "e.jsonl"
    log.write_bytes(b'{"a": 1}\n{"a": ')  # torn
    append_line(log, '{"a": 3}')
    assert log.read_bytes() == b'{"a": 1}\n{"a": \n{"a": 3}\n'  # nothing deleted
    append_line(tmp_path / "new.jsonl", "x")  # an empty/new file gets no leading newline
    assert (tmp_path / "new.jsonl").read_bytes() == b"x\n"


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


def test_check_writable_accepts_folders_it_can_make(tmp_path):
    from zeno_session.atomic import check_writable

    a_file = tmp_path / "f"
    a_file.write_text("x")
    check_writable(tmp_path / "new" / "deeper" / "out.csv")  # missing folders can be made
    check_writable(tmp_path / "plots", folder=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]  # the probes leave nothing


# targets relative to tmp_path (which holds a file "f") unless absolute; {tmp} in the message
@pytest.mark.parametrize(("target", "folder", "message"), [
    (".", False, "{tmp}: is a folder, not a file"),
    ("f", True, "{tmp}/f: is a file, not a folder"),
    ("f/x.csv", False, "{tmp}/f: is a file, not a folder"),
    ("/dev/null", False, "/dev/null: is not a regular file"),
    ("/proc/zeno/x.csv", False, "/proc: cannot write there")])
def test_check_writable_names_what_is_wrong(tmp_path, target, folder, message):
    from zeno_session.atomic import check_writable
    from zeno_session.errors import InputError

    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError) as err:
        check_writable(tmp_path / target, folder=folder)
    assert str(err.value).startswith(message.format(tmp=tmp_path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]  # the probe leaves nothing


# -- file modes and symbolic links ------------------------------------------------------------
def test_new_files_get_the_umask_and_replaced_files_keep_their_mode(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "new.txt", "x")
        assert stat.S_IMODE(os.stat(tmp_path / "new.txt").st_mode) == 0o640  # 0666 & ~027
        kept = tmp_path / "kept.txt"
        kept.write_text("old")
        os.chmod(kept, 0o604)
        atomic_write_text(kept, "new")
        assert stat.S_IMODE(os.stat(kept).st_mode) == 0o604 and kept.read_text() == "new"
    finally:
        os.umask(old)


def test_current_umask_reads_without_changing_it():
    from zeno_session.atomic import current_umask

    old = os.umask(0o077)
    try:
        assert current_umask() == 0o077
        assert os.umask(0o077) == 0o077  # unchanged by the read
    finally:
        os.umask(old)


def test_a_symbolic_link_output_is_written_through_and_stays_a_link(tmp_path):
    real = tmp_path / "data" / "real.csv"
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new"
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "data" / "later.csv")
    atomic_write_text(dangling, "made")  # like open(..., "w"): the link's target is created
    assert dangling.is_symlink() and (tmp_path / "data" / "later.csv").read_text() == "made"


def test_a_symbolic_link_loop_is_refused_naming_the_link(tmp_path):
    loop = tmp_path / "loop.csv"
    loop.symlink_to(loop)
    with pytest.raises(OSError, match="symbolic link loop") as ei:
        atomic_write_text(loop, "x")
    assert ei.value.filename == str(loop) and loop.is_symlink()


# -- output sets -------------------------------------------------------------------------------
def _fail_nth_write(monkeypatch, n):
    """Make the n-th fsync of a file fail as a full disk would (the write layer's last step)."""
    real = os.fsync
    calls = {"n": 0}

    def fsync(fd):
        if stat.S_ISREG(os.fstat(fd).st_mode):
            calls["n"] += 1
            if calls["n"] == n:
                raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


def test_an_output_set_lands_all_or_nothing_on_a_full_disk(tmp_path, monkeypatch):
    from zeno_session.atomic import output_set

    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("old a")
    _fail_nth_write(monkeypatch, 2)
    with pytest.raises(OSError, match="No space left") as ei, output_set():
        atomic_write_text(a, "new a")
        assert a.read_text() == "old a"  # held back until the set ends
        atomic_write_text(b, "new b")
    assert ei.value.filename == str(b)
    assert a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]  # no temporary left
    monkeypatch.undo()
    with output_set() as s:
        atomic_write_text(a, "new a")
        atomic_write_text(b, "new b")
        assert s.targets == [a, b]
    assert (a.read_text(), b.read_text()) == ("new a", "new b")


def test_an_output_set_is_discarded_when_its_block_fails(tmp_path):
    from zeno_session.atomic import output_set

    with pytest.raises(KeyboardInterrupt), output_set():
        atomic_write_text(tmp_path / "a.txt", "x")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_a_failed_rename_in_a_set_restores_the_files_already_renamed(tmp_path, monkeypatch):
    from zeno_session.atomic import output_set

    a, b, c = tmp_path / "a.txt", tmp_path / "b.txt", tmp_path / "c.txt"
    a.write_text("old a")
    real = os.replace

    def replace(src, dst):
        if Path(dst) == c:
            raise OSError(errno.EIO, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError, match="Input/output error") as ei, output_set():
        for p in (a, b, c):
            atomic_write_text(p, "new")
    assert ei.value.filename == str(c)
    assert a.read_text() == "old a" and not b.exists() and not c.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_one_file_twice_in_a_set_is_a_bug(tmp_path):
    from zeno_session.atomic import output_set

    with pytest.raises(ValueError, match="written twice"), output_set():
        atomic_write_text(tmp_path / "a.txt", "1")
        atomic_write_text(tmp_path / "." / "a.txt", "2")
    assert list(tmp_path.iterdir()) == []


# -- outputs against inputs ------------------------------------------------------------------
@pytest.mark.parametrize("name", ["A.csv", "sym.csv", "hard.csv", "sub/../A.csv"])
def test_check_outputs_catches_an_input_by_path_symbolic_and_hard_link(tmp_path, name):
    from zeno_session.atomic import check_outputs
    from zeno_session.errors import InputError

    src = tmp_path / "A.csv"
    src.write_text("data")
    (tmp_path / "sym.csv").symlink_to(src)
    os.link(src, tmp_path / "hard.csv")
    (tmp_path / "sub").mkdir()
    out = tmp_path / name
    with pytest.raises(InputError) as err:
        check_outputs([("-o", out)], [src])
    assert str(err.value) == (f"{src}: is an input of this command; -o {out} would "
                              "overwrite it (give the output another name)")
    check_outputs([("-o", tmp_path / "B.csv")], [src])  # a different file is fine
    assert src.read_text() == "data"


def test_check_outputs_catches_two_outputs_that_are_one_file(tmp_path):
    from zeno_session.atomic import check_outputs
    from zeno_session.errors import InputError

    x = tmp_path / "X.csv"
    (tmp_path / "Y.csv").symlink_to(x)
    with pytest.raises(InputError) as err:
        check_outputs([("--command-log", x), ("--feedback-log", tmp_path / "Y.csv")])
    assert str(err.value) == (f"{tmp_path / 'Y.csv'}: --feedback-log would overwrite the "
                              f"--command-log output {x}, the same file; give each output its "
                              "own name")
    with pytest.raises(InputError) as err:
        check_outputs([("-o", x), ("--csv", x)])
    assert str(err.value) == f"{x}: --csv would overwrite the -o output; give each output its " \
                             "own name"
    check_outputs([("-o", x), ("--csv", None)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Y.csv"]


def test_check_outputs_protects_the_files_of_an_input_folder(tmp_path):
    from zeno_session.atomic import check_outputs
    from zeno_session.errors import InputError

    folder = tmp_path / "S"
    (folder / "trial_001").mkdir(parents=True)
    (folder / "trial_001" / "trial.json").write_text("{}")
    (folder / "session.xlsx").write_text("old workbook")
    (tmp_path / "link.pdf").symlink_to(folder / "trial_001" / "trial.json")
    os.link(folder / "trial_001" / "trial.json", tmp_path / "hard.pdf")
    for out in (tmp_path / "link.pdf", tmp_path / "hard.pdf"):
        with pytest.raises(InputError) as err:
            check_outputs([("-o", out)], folders=[folder])
        assert str(err.value).startswith(f"{folder / 'trial_001' / 'trial.json'}: is a file of "
                                         f"this command's input folder; -o {out} would")
    with pytest.raises(InputError, match="input folder"):
        check_outputs([("-o", folder / "session.xlsx")], folders=[folder])
    check_outputs([("-o", folder / "session.xlsx")], folders=[folder],
                  derived=[folder / "session.xlsx"])  # the file the command rebuilds there
    check_outputs([("-o", folder / "new.xlsx")], folders=[folder])  # a new file is fine
