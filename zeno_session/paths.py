"""Where the package finds its bundled files (assets/) and where sessions go by default."""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_DIR = PACKAGE_DIR.parent


def assets_dir() -> Path:
    """The bundled assets folder: $ZENO_ASSETS, else `<repo>/assets` (editable install / clone)."""
    env = os.environ.get("ZENO_ASSETS")
    return Path(env) if env else REPO_DIR / "assets"


def sessions_dir() -> Path:
    """Default root for session folders: $ZENO_SESSIONS, else `<repo>/sessions`."""
    env = os.environ.get("ZENO_SESSIONS")
    return Path(env) if env else REPO_DIR / "sessions"
