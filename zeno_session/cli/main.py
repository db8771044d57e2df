"""Entry point of `zeno-session`: the Textual app with no arguments, else a subcommand.

Bad input ends as one line `error: <file>: <what is wrong>` on stderr and exit status 2,
never a traceback (set ZENO_DEBUG=1 to see one).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from zeno_session import __version__
from zeno_session.errors import InputError, RobotError, file_problem

#: subcommand name -> module under zeno_session.cli (each owns its parser and handler)
COMMANDS: tuple[str, ...] = ("app", "angles", "fit", "rollout", "score", "replay", "run",
                             "export", "study", "report", "batch", "calibrate")


class NotBuiltError(Exception):
    """A part of the product that is not built yet; says so plainly instead of pretending."""


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line, like every other error (exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="zeno-session",
        description="Robot-assisted imitation sessions: with no subcommand, opens the operator "
                    "app on its embedded defaults (simulated robot, bundled recordings).",
    )
    parser.add_argument("--version", action="version", version=f"zeno-session {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name in COMMANDS:
        module = importlib.import_module(f"zeno_session.cli.{name.replace('-', '_')}")
        module.register(sub)
    return parser


def _fail(message: str, code: int = 2) -> int:
    print(f"error: {message}", file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        return _run_app()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        return _fail(str(exc))
    except RobotError as exc:
        return _fail(f"robot: {exc}")
    except NotBuiltError as exc:
        return _fail(f"{args.command}: not built yet: {exc}")
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    except OSError as exc:  # a file that cannot be read or written (missing, full disk, ...)
        return _fail(file_problem(exc))
    except Exception as exc:  # a bug, not bad input: still one line unless debugging
        if os.environ.get("ZENO_DEBUG"):
            raise
        return _fail(f"internal error ({type(exc).__name__}): {exc} "
                     "(run with ZENO_DEBUG=1 for a traceback)", 1)


def _run_app() -> int:
    try:
        from zeno_session.tui.app import run_app
    except ImportError as exc:
        return _fail(f"app: not built yet ({exc})")
    return int(run_app() or 0)


if __name__ == "__main__":
    raise SystemExit(main())
