"""Crash-safe file writes: a write either lands whole or not at all (SPEC §8).

Every file the package writes goes through here: data goes to a temporary file in the
same folder, is flushed and fsync'ed, then renamed over the target (atomic on POSIX), and
the folder is fsync'ed so the rename survives a power cut. Only regular files are
replaced: a target that is a folder, a device or a pipe is refused (as root, renaming over
``/dev/null`` would replace the device). Every OSError raised here names the target path,
never the temporary file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any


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


def check_writable(path: str | os.PathLike[str], *, folder: bool = False) -> None:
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
        if target.is_dir():
            raise InputError(target, "is a folder, not a file")
        if target.exists() and not target.is_file():
            raise InputError(target, "is not a regular file (a device, pipe or socket)")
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


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", *, fsync: bool = True,
                **kwargs: Any) -> Iterator[IO[Any]]:
    """Open `path` for writing through a temporary file that replaces it on success only.

    If the body raises, the temporary file is removed and `path` is left as it was. OSErrors
    of the write itself (disk full, no permission) name `path`.
    """
    if mode not in ("w", "wb"):
        raise ValueError("atomic_open supports modes 'w' and 'wb' only")
    target = Path(path)
    _check_target(target)
    if mode == "w":
        kwargs.setdefault("encoding", "utf-8")
        kwargs.setdefault("newline", "")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise _about(target, exc, f"cannot create a file in {target.parent}: ") from None
    try:
        with os.fdopen(fd, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if exc.filename in (None, tmp):  # ours (write, flush, replace), not the body's own I/O
            raise _about(target, exc) from None
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    if fsync:
        _fsync_dir(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, fsync: bool = True) -> None:
    """Write `data` to `path` atomically."""
    with atomic_open(path, "wb", fsync=fsync) as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, fsync: bool = True) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, fsync: bool = True) -> None:
    """Write `obj` as indented JSON (NaN written as null) atomically."""
    text = json.dumps(_nan_to_none(obj), indent=2, ensure_ascii=False, allow_nan=False)
    atomic_write_text(path, text + "\n", fsync=fsync)


def append_line(path: str | os.PathLike[str], line: str, *, fsync: bool = True) -> None:
    """Append one line to an append-only log (events.jsonl); fsync'ed so it is durable.

    A crash can at worst leave the last line incomplete; readers skip an unterminated
    final line.
    """
    if "\n" in line:
        raise ValueError("a log line must not contain a newline")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target, "a", encoding="utf-8") as fh:
        fh.write(line + "\n")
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
