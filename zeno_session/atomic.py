"""Crash-safe file writes: a write either lands whole or not at all (SPEC §8).

Every file the package writes goes through here: data goes to a temporary file in the
same folder, is flushed and fsync'ed, then renamed over the target (atomic on POSIX), and
the folder is fsync'ed so the rename survives a power cut. Only regular files are
replaced: a target that is a folder, a device or a pipe is refused (as root, renaming over
``/dev/null`` would replace the device). Every OSError raised here names the target path,
never the temporary file.

A new file gets the user's umask (like any program's files), a replaced file keeps its
permission bits, and a target that is a symbolic link is written through: its target file
is replaced and the link stays. Inside `output_set()` every write of the block is held
back and renamed into place together at its end, so a command's outputs land all or none.
`check_outputs` is the one check every command makes before its work: each output can be
written, none is one of its inputs and no two are the same file (compared by resolved path
and by inode, so symbolic and hard links are caught).
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import json
import os
import secrets
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

PathLike = str | os.PathLike[str]


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems refuse fsync on folders; the rename is still atomic
    finally:
        os.close(fd)


def _about(target: Path, exc: OSError, what: str = "") -> OSError:
    """The same kind of OSError, naming `target` (not a temporary file)."""
    reason = exc.strerror or str(exc)
    return OSError(exc.errno, f"{what}{reason}" if what else reason, str(target))


def _real_target(path: PathLike) -> Path:
    """The file a write to `path` lands in: `path`, or the file a symbolic link points to
    (written through, the link kept); a link loop is refused."""
    target = Path(path)
    if not os.path.islink(target):
        return target
    real = Path(os.path.realpath(target))
    if os.path.islink(real):  # realpath stops on a loop
        raise OSError(errno.ELOOP, "is a symbolic link loop", str(target))
    return real


def _check_target(target: Path) -> None:
    """Refuse targets an atomic replace must not touch; create missing parent folders."""
    if target.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file", str(target))
    if target.exists() and not target.is_file():
        raise PermissionError(errno.EPERM, "is not a regular file (a device, pipe or socket); "
                                           "refusing to replace it", str(target))
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(errno.ENOTDIR, f"{parent} is a file, not a folder",
                                         str(target))
            break
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _about(target, exc, f"cannot create the folder {target.parent}: ") from None


_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """The process umask, read without changing it where the OS allows (Linux /proc)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:  # elsewhere: set and restore at once (os.umask can only swap)
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def _new_mode(target: Path) -> int:
    """Permission bits for the file replacing `target`: its own if it exists, else 0666
    less the umask (mkstemp alone would give 0600)."""
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        return 0o666 & ~current_umask()


# -- output sets -------------------------------------------------------------------------------
class OutputSet:
    """Files written inside `output_set()`: temporary files waiting to be renamed together."""

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path, bool]] = []  # (temporary, target, fsync)

    @property
    def targets(self) -> list[Path]:
        """The files this set will write, in the order they were written."""
        return [target for _tmp, target, _f in self._pending]

    def _add(self, tmp: Path, target: Path, fsync: bool) -> None:
        key = os.path.realpath(target)
        if any(os.path.realpath(t) == key for t in self.targets):
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise ValueError(f"{target} is written twice in one output set")
        self._pending.append((tmp, target, fsync))

    def _discard(self) -> None:
        for tmp, _target, _f in self._pending:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self._pending.clear()

    def _commit(self) -> None:
        """Rename every temporary file over its target; if one rename fails, the targets
        already renamed get their old content back (hard-link backups) or are removed."""
        done: list[tuple[Path, Path | None]] = []
        backups: list[Path] = []
        try:
            for tmp, target, _f in self._pending:
                backup = None
                if target.exists():
                    backup = target.with_name(f".{target.name}.{secrets.token_hex(6)}.bak.tmp")
                    try:
                        os.link(target, backup)
                        backups.append(backup)
                    except OSError:
                        backup = None
                try:
                    os.replace(tmp, target)
                except OSError as exc:
                    raise _about(target, exc) from None
                done.append((target, backup))
        except BaseException:
            for target, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is not None:
                        os.replace(backup, target)
                    else:
                        os.unlink(target)
            self._discard()
            raise
        finally:
            for b in backups:
                with contextlib.suppress(OSError):
                    os.unlink(b)
        for folder in {target.parent for _tmp, target, f in self._pending if f}:
            _fsync_dir(folder)
        self._pending.clear()


_ACTIVE: contextvars.ContextVar[OutputSet | None] = contextvars.ContextVar(
    "zeno_output_set", default=None)


@contextlib.contextmanager
def output_set() -> Iterator[OutputSet]:
    """Hold back every file written through this module inside the block (in this thread)
    and rename them into place together at its end: all of them land, or none.

    If the block raises (a full disk on the third file, Ctrl-C), every temporary file is
    removed and no target changes. A file written inside the block is not visible under
    its name until the block ends. Nested sets join the outer one.
    """
    outer = _ACTIVE.get()
    if outer is not None:
        yield outer
        return
    pending = OutputSet()
    token = _ACTIVE.set(pending)
    try:
        yield pending
    except BaseException:
        _ACTIVE.reset(token)
        pending._discard()
        raise
    _ACTIVE.reset(token)
    pending._commit()


# -- checks before the work ----------------------------------------------------------------------
def check_writable(path: PathLike, *, folder: bool = False) -> None:
    """`InputError` unless `path` (a file, or with `folder=True` a folder) can be written.

    Called before long work so a bad output neither wastes a run nor leaves some outputs
    written and others not: the target's kind, then a temporary file made and removed in the
    nearest existing folder on its way (permissions, read-only or pseudo file systems).
    """
    from zeno_session.errors import InputError

    target = Path(path)
    if folder:
        if target.exists() and not target.is_dir():
            raise InputError(target, "is a file, not a folder")
        where = target
    else:
        try:
            target = _real_target(target)
        except OSError as exc:
            raise InputError(path, exc.strerror or str(exc)) from None
        if target.is_dir():
            raise InputError(path, "is a folder, not a file")
        if target.exists() and not target.is_file():
            raise InputError(path, "is not a regular file (a device, pipe or socket)")
        where = target.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    if not where.is_dir():
        raise InputError(where, "is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=where):
            pass
    except OSError as exc:
        raise InputError(where, f"cannot write there: {exc.strerror or exc}") from None


def _identity(path: PathLike) -> tuple[str, tuple[int, int] | None]:
    """(resolved path, (device, inode) when the file exists)."""
    real = os.path.realpath(path)
    try:
        st = os.stat(real)
    except OSError:
        return real, None
    return real, (st.st_dev, st.st_ino)


def _same(a: tuple[str, tuple[int, int] | None], b: tuple[str, tuple[int, int] | None]) -> bool:
    return a[0] == b[0] or (a[1] is not None and a[1] == b[1])


def check_outputs(outputs: Iterable[tuple[str, PathLike | None]],
                  inputs: Iterable[PathLike | None] = (), *,
                  folders: Iterable[PathLike] = (), derived: Iterable[PathLike] = ()) -> None:
    """`InputError` (exit 2) before any work unless every output can be written, none is
    one of `inputs` and no two outputs are the same file.

    `outputs` are (option, path) pairs, e.g. ("-o", "m.json") — a sidecar file under the
    option that makes it; a None path is skipped. Files are the same when their resolved
    paths are equal or they share an inode (symbolic links, hard links, `a/../a.csv`).
    `folders` are input folders (a session folder): an existing file inside one is an input
    too, except the `derived` files the command rebuilds there (its own session.xlsx).
    """
    from zeno_session.errors import InputError

    seen_inputs = [(Path(p), _identity(p)) for p in inputs if p is not None]
    folder_list = [Path(f) for f in folders]
    spared = [_identity(p) for p in derived]
    seen: list[tuple[str, Path, tuple[str, tuple[int, int] | None]]] = []
    for option, raw in outputs:
        if raw is None:
            continue
        path = Path(raw)
        ident = _identity(path)
        for given, other in seen_inputs:
            if _same(ident, other):
                raise InputError(given, f"is an input of this command; {option} {path} would "
                                        "overwrite it (give the output another name)")
        if ident[1] is not None and not any(_same(ident, d) for d in spared):
            inside = _file_in_folders(ident, folder_list)
            if inside is not None:
                raise InputError(inside, f"is a file of this command's input folder; {option} "
                                         f"{path} would overwrite it (give the output another "
                                         "name)")
        for other_option, other_path, other in seen:
            if _same(ident, other):
                what = ("" if other_path == path else f" {other_path}, the same file")
                raise InputError(path, f"{option} would overwrite the {other_option} output"
                                       f"{what}; give each output its own name")
        seen.append((option, path, ident))
        check_writable(path)


def _file_in_folders(ident: tuple[str, tuple[int, int] | None],
                     folders: list[Path]) -> Path | None:
    """The file of one of `folders` that `ident` (an existing file) is: the same resolved
    path under the folder, or, for a file with several hard links, the same inode."""
    real = Path(ident[0])
    for folder in folders:
        root = Path(os.path.realpath(folder))
        if root == real or root in real.parents:
            return real
    try:
        links = os.stat(real).st_nlink
    except OSError:
        return None
    if links < 2:
        return None
    for folder in folders:
        for dirpath, _dirs, files in os.walk(folder):
            for name in files:
                p = Path(dirpath) / name
                with contextlib.suppress(OSError):
                    st = os.stat(p)
                    if (st.st_dev, st.st_ino) == ident[1]:
                        return p
    return None


# -- writing ----------------------------------------------------------------------------------
@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w", *, fsync: bool = True,
                **kwargs: Any) -> Iterator[IO[Any]]:
    """Open `path` for writing through a temporary file that replaces it on success only.

    If the body raises, the temporary file is removed and `path` is left as it was. OSErrors
    of the write itself (disk full, no permission) name `path`. Inside `output_set()` the
    rename waits for the end of the set.
    """
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open supports modes 'w' and 'wb' only")
    named = Path(path)
    target = _real_target(named)
    _check_target(target)
    if mode == "w":
        kwargs.setdefault("encoding", "utf-8")
        kwargs.setdefault("newline", "")
    file_mode = _new_mode(target)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise _about(named, exc, f"cannot create a file in {target.parent}: ") from None
    pending = _ACTIVE.get()
    try:
        os.fchmod(fd, file_mode)
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        if pending is not None:
            pending._add(Path(tmp), target, fsync)
            return
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if exc.filename in (None, tmp):  # ours (write, flush, replace), not the body's own I/O
            raise _about(named, exc) from None
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if fsync:
        _fsync_dir(target.parent)


def atomic_write_bytes(path: PathLike, data: bytes, *, fsync: bool = True) -> None:
    """Write `data` to `path` atomically."""
    with atomic_open(path, "wb", fsync=fsync) as fh:
        fh.write(data)


def atomic_write_text(path: PathLike, text: str, *, fsync: bool = True) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def atomic_write_json(path: PathLike, obj: Any, *, fsync: bool = True) -> None:
    """Write `obj` as indented JSON (NaN written as null) atomically."""
    text = json.dumps(_nan_to_none(obj), indent=2, ensure_ascii=False, allow_nan=False)
    atomic_write_text(path, text + "\n", fsync=fsync)


def append_line(path: PathLike, line: str, *, fsync: bool = True) -> None:
    """Append one line to an append-only log (events.jsonl); fsync'ed so it is durable.

    A crash can at worst leave the last line incomplete; readers skip it. The next append
    ends that torn line first, so the new line is not glued onto it (and lost with it).
    """
    if "\n" in line:
        raise ValueError("a log line must not contain a newline")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    data = (line + "\n").encode("utf-8")
    with open(target, "ab+") as fh:
        end = fh.seek(0, os.SEEK_END)
        if end:
            fh.seek(end - 1)
            if fh.read(1) != b"\n":
                data = b"\n" + data
        fh.write(data)  # append mode: written at the end wherever the position is
        fh.flush()
        if fsync:
            os.fsync(fh.fileno())


def _nan_to_none(obj: Any) -> Any:
    """Replace float NaN/inf by None recursively so the JSON is standard (no NaN tokens)."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_nan_to_none(v) for v in obj]
    import numpy as np  # deferred: atomic is imported by modules that never touch numpy

    if isinstance(obj, np.ndarray):
        return _nan_to_none(obj.tolist())
    if isinstance(obj, np.generic):
        return _nan_to_none(obj.item())
    return obj
