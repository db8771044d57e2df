"""The CLI surface of SPEC §10: every subcommand exists in --help."""

from __future__ import annotations

import subprocess
import sys

from zeno_session.cli.main import COMMANDS


def test_every_subcommand_is_in_help():
    out = subprocess.run([sys.executable, "-m", "zeno_session", "--help"], capture_output=True,
                         text=True, check=True).stdout
    for name in ("angles", "fit", "rollout", "score", "replay", "run", "export", "study"):
        assert name in COMMANDS
        assert f"    {name}" in out
