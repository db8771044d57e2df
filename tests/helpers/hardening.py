"""Shared helpers of the hardening tests: a full disk, a folder's state, the one-line error."""

from __future__ import annotations

import errno
import hashlib
import os
from pathlib import Path
from typing import Any

import pytest

from helpers.paths import REPO
from zeno_session.cli.main import main

WAVE = REPO / "assets/recordings/labanotation-kinect-v2/Ges01_wavehand.csv"
SUBJECT = REPO / "assets/recordings/msr-action3d/a01_s01_e01_high_arm_wave_skeleton3D.txt"


class _FullFile:
    """A file object whose writes fail as on a full disk."""

    def __init__(self, fh: Any) -> None:
        self._fh = fh

    def write(self, data: Any) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._fh, name)

    def __enter__(self) -> _FullFile:
        return self

    def __exit__(self, *exc: Any) -> Any:
        return self._fh.__exit__(*exc)


def full_disk_after(monkeypatch: pytest.MonkeyPatch, files: int) -> dict[str, int]:
    """The disk fills up after `files` more files have been written through the write layer
    (zeno_session.atomic opens every output with os.fdopen): later writes raise ENOSPC.
    Setting the returned dict's "files" to None frees the disk again."""
    real = os.fdopen
    count: dict[str, Any] = {"opened": 0, "files": files}

    def fdopen(fd: int, *args: Any, **kwargs: Any) -> Any:
        fh = real(fd, *args, **kwargs)
        count["opened"] += 1
        full = count["files"] is not None and count["opened"] > count["files"]
        return _FullFile(fh) if full else fh

    monkeypatch.setattr(os, "fdopen", fdopen)
    return count


def state(folder: Path) -> dict[str, tuple[str, int, bool]]:
    """Every entry under `folder`: (SHA-256 or link target, mode, is a link) by relative path."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if p.is_symlink():
            out[rel] = (os.readlink(p), 0, True)
        elif p.is_file():
            out[rel] = (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mode, False)
        else:
            out[rel] = ("dir", p.stat().st_mode, False)
    return out


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one stderr line of a refused command (asserting there is exactly one)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def make_session(folder: Path, subjects: int = 2) -> Path:
    """A complete headless session (bundled recordings, simulated robot) in `folder`."""
    args = ["run", "--trainer", str(WAVE), "--fast", "--out", str(folder), "--quiet",
            "--gesture", "wave"]
    for _ in range(subjects):
        args += ["--subject", str(SUBJECT)]
    assert main(args) == 0
    return folder
