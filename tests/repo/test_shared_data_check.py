"""The real recordings cannot silently drop out of CI (issue 18): with CI=true and no
`../shared/data` the run fails at start; in a user's clone the same tests skip with the
reason. Checked by running pytest itself on the test below with a folder that is absent."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.paths import REPO, running_in_ci, shared_data_problem


def test_the_shared_data_folder_has_its_readme(shared_data: Path):
    assert (shared_data / "README.md").read_text(encoding="utf-8").strip()


def _pytest_with(tmp_path: Path, **env: str) -> subprocess.CompletedProcess[str]:
    full = {k: v for k, v in os.environ.items() if k != "CI"}
    full.update(env, ZENO_SHARED_DATA=str(tmp_path / "no-such-shared" / "data"))
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
         "tests/repo/test_shared_data_check.py::test_the_shared_data_folder_has_its_readme"],
        cwd=REPO, env=full, capture_output=True, text=True, timeout=120)


def test_ci_fails_loudly_when_the_recordings_are_missing(tmp_path):
    out = _pytest_with(tmp_path, CI="true")
    assert out.returncode != 0, out.stdout
    err = out.stdout + out.stderr
    assert "CI needs the real recordings" in err and "no-such-shared" in err
    assert "passed" not in out.stdout and "skipped" not in out.stdout


def test_a_users_clone_skips_with_the_reason(tmp_path):
    out = _pytest_with(tmp_path)  # no CI variable
    assert out.returncode == 0, out.stdout + out.stderr
    assert "1 skipped" in out.stdout
    assert "real recordings not available" in out.stdout and "no-such-shared" in out.stdout


@pytest.mark.parametrize(("value", "ci"), [("true", True), ("1", True), ("yes", True),
                                           ("", False), ("0", False), ("false", False),
                                           ("False", False), ("no", False)])
def test_which_ci_values_count(value, ci):
    assert running_in_ci({"CI": value}) is ci
    assert running_in_ci({}) is False


def test_shared_data_problem_names_the_folder(tmp_path):
    assert "is absent" in shared_data_problem(tmp_path) and str(tmp_path) in \
        shared_data_problem(tmp_path)
    (tmp_path / "README.md").write_text("recordings\n")
    assert shared_data_problem(tmp_path) is None


def test_ci_script_checks_the_recordings_before_installing(tmp_path):
    """.ci/run, copied next to an empty ../shared, stops with the one-line error (before
    it builds a venv)."""
    repo = tmp_path / "clone"
    (repo / ".ci").mkdir(parents=True)
    script = repo / ".ci" / "run"
    script.write_text((REPO / ".ci" / "run").read_text())
    script.chmod(0o755)
    out = subprocess.run([str(script)], capture_output=True, text=True, timeout=30,
                         env={k: v for k, v in os.environ.items() if k != "CI"})
    assert out.returncode == 1
    assert out.stderr.strip() == ("error: ../shared/data: the real recordings are missing; "
                                  "CI cannot skip them")
    assert not (repo / ".venv").exists()
