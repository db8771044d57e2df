"""The dependency set: lower bounds + tested pins, every import declared, one working cv2.

Truth used: pyproject.toml and constraints.txt as written; the installed distributions'
own RECORD files (importlib.metadata); deptry's import scan; a real `import cv2`; the
dynamic loader, with libGL.so.1 hidden in a private mount namespace (root only).
"""

from __future__ import annotations

import importlib.metadata as md
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from helpers.paths import REPO
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
PROJECT = PYPROJECT["project"]


def _requirements() -> list[Requirement]:
    extras = PROJECT.get("optional-dependencies", {})
    return [Requirement(r) for group in (PROJECT["dependencies"], *extras.values())
            for r in group]


def _constraints() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (REPO / "constraints.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints.txt: not a name==version pin: {line!r}"
            pins[canonicalize_name(name)] = version
    return pins


def _unmet_requirement() -> str | None:
    """Why this environment was not installed from this pyproject (a stale venv), or None."""
    for req in map(Requirement, PROJECT["dependencies"]):
        try:
            have = md.version(req.name)
        except md.PackageNotFoundError:
            return f"{req.name} is not installed"
        if not req.specifier.contains(have, prereleases=True):
            return f"{req.name} {have} does not satisfy {req}"
    return None


@pytest.fixture
def installed_from_this_pyproject() -> None:
    why = _unmet_requirement()
    if why:
        pytest.skip(f"this environment was not installed from this pyproject.toml ({why}); "
                    "reinstall with the README's command")


def test_requirements_are_lower_bounds_with_a_tested_pin_each():
    pins = _constraints()
    assert PROJECT["requires-python"] == ">=3.11"
    for req in _requirements():
        name = canonicalize_name(req.name)
        ops = {s.operator for s in req.specifier}
        assert ops == {">="}, f"{req}: a lower bound only (the tested pin is in constraints.txt)"
        assert name in pins, f"{req.name} has no tested version in constraints.txt"
        assert req.specifier.contains(pins[name]), f"constraints.txt {name}=={pins[name]} vs {req}"
    # no unused pins: protobuf was pinned for mediapipe 0.10.21 and is never imported
    assert "protobuf" not in pins and "jax" not in pins


def test_licence_metadata_is_spdx():
    assert PROJECT["license"] == "MIT"
    for path in PROJECT["license-files"]:
        assert (REPO / path).is_file(), path
    assert "MIT License" in (REPO / "LICENSE").read_text(encoding="utf-8")
    build = PYPROJECT["build-system"]["requires"]
    assert build == ["setuptools>=77.0.3"]  # PEP 639 license expressions need setuptools 77


def test_every_import_is_declared_deptry():
    """deptry: no import missing from the dependencies (DEP001/DEP003), none unused (DEP002)."""
    try:
        import deptry  # noqa: F401
    except ImportError:
        pytest.skip("deptry is not installed (it is in the `test` extra)")
    res = subprocess.run([sys.executable, "-m", "deptry", "."], cwd=REPO, capture_output=True,
                         text=True, timeout=120, env={**os.environ, "NO_COLOR": "1"})
    assert res.returncode == 0, res.stdout + res.stderr


def _cv2_providers() -> list[str]:
    """Installed distributions whose RECORD holds cv2/__init__.py (each writes the module)."""
    out = []
    for dist in md.distributions():
        if any(str(f).replace("\\", "/") == "cv2/__init__.py" for f in dist.files or ()):
            out.append(canonicalize_name(dist.metadata["Name"]))
    return sorted(out)


def test_exactly_one_cv2_distribution_and_it_imports(installed_from_this_pyproject):
    """mediapipe requires opencv-contrib-python; a second cv2 wheel (headless) would write the
    same files, and uninstalling either one would break the other (docs/dependencies.md)."""
    assert _cv2_providers() == ["opencv-contrib-python"]
    import cv2
    import numpy as np

    dist = md.distribution("opencv-contrib-python")
    assert str(dist.locate_file("cv2/__init__.py")) == cv2.__file__
    grey = cv2.cvtColor(np.full((4, 6, 3), (10, 20, 30), np.uint8), cv2.COLOR_BGR2GRAY)
    assert grey.shape == (4, 6) and int(grey[0, 0]) == round(0.114 * 10 + 0.587 * 20 + 0.299 * 30)


def test_pip_check_is_clean(installed_from_this_pyproject):
    res = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


def _mapped_library(stem: str) -> str | None:
    """Real path of a shared library this process has loaded (from /proc/self/maps)."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    m = re.search(rf"(/\S*/{re.escape(stem)}\.so[\d.]*)$", maps, re.M)
    return os.path.realpath(m.group(1)) if m else None


def test_without_libgl_the_video_path_fails_with_one_clear_line(tmp_path, shared_data):
    """On a machine without libGL.so.1 (simulated: the file hidden in a private mount
    namespace) `angles VIDEO` ends with exit 2 and one line naming the library and the
    packages to install, never a traceback."""
    import cv2  # noqa: F401  (loads libGL.so.1 through OpenCV's Qt, so /proc/self/maps has it)

    lib = _mapped_library("libGL")
    if os.geteuid() != 0 or shutil.which("unshare") is None or lib is None:
        pytest.skip("needs root, unshare(1) and a cv2 that loads libGL.so.1 to simulate its "
                    "absence")
    video = shared_data / "kard-rgb-video" / "a02_s01_e02.mp4"
    out = tmp_path / "angles.csv"
    script = 'mount --bind /dev/null "$1" && shift && exec "$@"'
    res = subprocess.run(["unshare", "-m", "sh", "-c", script, "sh", lib, sys.executable, "-m",
                          "zeno_session", "angles", str(video), "-o", str(out)],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    if "mount" in res.stderr and res.returncode != 2:
        pytest.skip(f"cannot make a private mount namespace here: {res.stderr.strip()}")
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: libGL.so.1: cannot be loaded")
    assert "apt-get install libgl1 libegl1 libgles2" in lines[0]
    assert not out.exists()
