"""CI runs exactly the test command the README's quick start gives."""

from __future__ import annotations

from helpers.paths import REPO


def _readme_test_command() -> str:
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    start = lines.index("<!-- test-command -->")
    assert lines[start + 1].startswith("```")
    return lines[start + 2].strip()


def test_ci_runs_the_readme_test_command_verbatim():
    command = _readme_test_command()
    assert command.endswith("python -m pytest")
    ci_lines = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()
                if ln.strip() and not ln.lstrip().startswith("#")]
    assert command in ci_lines
    assert ci_lines[-1] == command  # the test run is the script's last (and deciding) step
