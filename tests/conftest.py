"""Shared fixtures: where the real recordings live, and a skip when they are absent."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"
ASSETS = REPO / "assets"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """`../shared/data` (the real recordings); skips when this clone has no ../shared."""
    if not (SHARED_DATA / "README.md").is_file():
        pytest.skip(f"real recordings not available: {SHARED_DATA} is absent (a user's own clone)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def assets() -> Path:
    return ASSETS
