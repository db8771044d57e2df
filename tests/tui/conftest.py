"""The app tests' `assets`: the bundled assets when the recordings are in the repo, else two
real MSR Action3D takes from ../shared/data (overrides the top-level fixture)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from helpers.tui import BUNDLED, has_bundled_recordings


@pytest.fixture
def assets(tmp_path: Path, request: pytest.FixtureRequest) -> Path:
    """The bundled assets when the recordings are in the repo, else two real MSR Action3D
    high-arm-wave takes (different people) from ../shared/data as trainer and subject."""
    if has_bundled_recordings():
        return BUNDLED
    shared: Path = request.getfixturevalue("shared_data")
    a = tmp_path / "assets"
    (a / "recordings").mkdir(parents=True)
    shutil.copy(BUNDLED / "zeno.toml", a / "zeno.toml")
    src = shared / "msr-action3d"
    shutil.copy(src / "a01_s01_e01_skeleton3D.txt", a / "recordings" / "wave_trainer_s01.txt")
    shutil.copy(src / "a01_s02_e01_skeleton3D.txt", a / "recordings" / "wave_subject_s02.txt")
    return a
