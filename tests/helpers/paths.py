"""Where things are: the repository, its bundled assets, and the real recordings
(`../shared/data`, or the folder `ZENO_SHARED_DATA` names), and whether this run is CI.

Every test finds the repository from here, so moving a test file never breaks a path."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ASSETS = REPO / "assets"
SHARED_DATA = Path(os.environ.get("ZENO_SHARED_DATA") or REPO.parent / "shared" / "data")


def running_in_ci(env: dict[str, str] | os._Environ[str] = os.environ) -> bool:
    """True when `CI` is set to a true value (GitHub/GitLab set CI=true; .ci/run does too)."""
    return env.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def shared_data_problem(folder: Path = SHARED_DATA) -> str | None:
    """Why the real recordings cannot be used, or None when `folder` has them."""
    if (folder / "README.md").is_file():
        return None
    return f"{folder} is absent"
