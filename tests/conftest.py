"""Shared fixtures: where the real recordings live, and a skip when they are absent.

In a user's clone without `../shared` the tests that need the recordings skip with the
reason. Under CI (`CI` set to anything but "", "0", "false" or "no", as CI services and
`.ci/run` do) the run fails at start instead, so a CI job cannot pass without testing a
single real recording. `ZENO_SHARED_DATA` names another folder (the check's own test).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.paths import ASSETS, SHARED_DATA, running_in_ci, shared_data_problem


def pytest_sessionstart(session: pytest.Session) -> None:
    problem = shared_data_problem()
    if problem and running_in_ci():
        raise pytest.UsageError(f"CI needs the real recordings: {problem}; the tests that "
                                "use them would all be skipped (see tests/conftest.py)")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """`../shared/data` (the real recordings); skips when this clone has no ../shared."""
    problem = shared_data_problem()
    if problem:
        pytest.skip(f"real recordings not available: {problem} (a user's own clone)")
    return SHARED_DATA


@pytest.fixture(scope="session")
def assets() -> Path:
    return ASSETS
