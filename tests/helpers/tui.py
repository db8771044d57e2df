"""Pilot helpers for the operator app: an app on its own sessions root, `settle` until its
jobs end, keys pressed one by one, the status line (the `assets` fixture of
these tests is in tests/tui/conftest.py)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

from textual.worker import WorkerFailed

from helpers.paths import ASSETS
from zeno_session.tui.app import AppConfig, ZenoApp
from zeno_session.tui.score_screen import ScoreScreen

BUNDLED = ASSETS
SIZE = (140, 45)


def has_bundled_recordings() -> bool:
    """True when the repo's assets hold recordings (not only their README/licence files)."""
    d = BUNDLED / "recordings"
    return d.is_dir() and any(p.is_file() and not p.name.endswith((".md", ".json"))
                              for p in d.rglob("*"))


def make_app(tmp_path: Path, assets: Path, **kw: Any) -> ZenoApp:
    kw.setdefault("realtime", False)
    return ZenoApp(AppConfig(sessions_root=tmp_path / "sessions", assets_dir=assets, **kw))


async def settle(pilot: Any, app: ZenoApp, rounds: int = 12) -> None:
    """Let jobs finish and their messages land (a finished job may start the next one)."""
    for _ in range(rounds):
        with contextlib.suppress(WorkerFailed):
            await app.workers.wait_for_complete()
        await pilot.pause()
        if not any(w.is_running for w in app.workers):
            await pilot.pause()
            if not any(w.is_running for w in app.workers):
                return


async def press(pilot: Any, app: ZenoApp, *keys: str) -> None:
    for k in keys:
        await pilot.press(k)
        await settle(pilot, app)


def status_text(app: ZenoApp) -> str:
    return str(app.screen.query_one("#status").render())


async def reopen_first(pilot: Any, app: ZenoApp) -> None:
    """From setup, reopen the one session listed (a finished trial opens on its score)."""
    await settle(pilot, app)
    assert app.screen.query_one("#sessions").row_count == 1
    await press(pilot, app, "f4")
    assert isinstance(app.screen, ScoreScreen), app.errors_shown
