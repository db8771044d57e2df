"""The CLI surface of SPEC §10: every subcommand exists in --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from zeno_session.cli.main import COMMANDS


def test_every_subcommand_is_in_help():
    out = subprocess.run([sys.executable, "-m", "zeno_session", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for name in ("angles", "fit", "rollout", "score", "replay", "run", "export", "study"):
        assert name in COMMANDS
        assert f"    {name}" in out


@pytest.mark.parametrize("argv", [["fit"], ["angles", "x.csv"],
                                  ["score", "a.csv", "b.csv", "--window", "w"], ["nonsense"]],
                         ids=" ".join)
def test_usage_errors_are_one_line_with_exit_2(argv):
    proc = subprocess.run([sys.executable, "-m", "zeno_session", *argv],
                          capture_output=True, text=True)
    assert proc.returncode == 2, argv
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: zeno-session"), proc.stderr
    assert "Traceback" not in proc.stderr
