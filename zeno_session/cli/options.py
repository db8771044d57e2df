"""Options shared by several subcommands, each declared once with its one check.

`add_robot_options` / `robot_spec`: --robot, --port, --baud, --config (replay, run, app,
calibrate) → a `RobotSpec` for `zeno_session.robot.open_robot`; the baud check lives here.
`add_processing_options`: --format --side --rate --smooth --max-gap (angles, batch angles).
`add_workers_options`: --workers | --scheduler (batch, study).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from zeno_session.robot.factory import RobotSpec

#: no skeleton source is sampled faster; more would only bloat the CSV (1e6 Hz = 5 M rows)
MAX_RATE_HZ = 1000.0
CONFIG_HELP = "robot config (default: $ZENO_ASSETS/zeno.toml, else the checkout's assets/zeno.toml)"


# -- robot ---------------------------------------------------------------------------------
def add_robot_options(p: argparse.ArgumentParser, *, kind: bool = True,
                      default_kind: str | None = "sim", config_aliases: tuple[str, ...] = (),
                      robot_help: str | None = None) -> None:
    """--robot sim|serial (unless `kind` is False: a serial-only tool), --port, --baud and
    --config (plus `config_aliases`, e.g. run's older --robot-config)."""
    if kind:
        p.add_argument("--robot", choices=("sim", "serial"), default=default_kind,
                       help=robot_help or "simulated robot (default) or the real one on a "
                                          "serial port")
    p.add_argument("--port", help="serial port: a device, a /dev/serial/by-id/... link or a pty "
                                  "(default: the robot config's [bus] port)")
    p.add_argument("--baud", type=int, help="bus baud rate (default: the robot config's)")
    p.add_argument("--config", *config_aliases, dest="config", metavar="TOML", help=CONFIG_HELP)


def check_baud(baud: int | None) -> None:
    """InputError naming --baud when `baud` is not a rate RX-28 servos can run at."""
    if baud is None:
        return
    from zeno_session.errors import InputError
    from zeno_session.robot.config import baud_problem

    problem = baud_problem(baud)
    if problem:
        raise InputError("--baud", problem)


def robot_spec(args: argparse.Namespace, *, kind: str | None = None) -> RobotSpec:
    """The `RobotSpec` of the parsed robot options (`kind` for a serial-only tool; with
    --robot left unset, serial when --port is given, else sim); the baud is checked."""
    from zeno_session.robot.factory import RobotSpec

    check_baud(args.baud)
    kind = kind or getattr(args, "robot", None) or ("serial" if args.port else "sim")
    return RobotSpec(kind, args.port, args.baud, Path(args.config) if args.config else None)


# -- recording processing ------------------------------------------------------------------
def rate_arg(text: str) -> float | None:
    """--rate: Hz (above 0, at most MAX_RATE_HZ) or 'native' (None)."""
    if text.strip().lower() == "native":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be Hz or 'native', not {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive rate in Hz, not {text!r}")
    if value > MAX_RATE_HZ:
        raise argparse.ArgumentTypeError(f"at most {MAX_RATE_HZ:g} Hz, not {text!r}")
    return value


def seconds_arg(text: str) -> float:
    """A duration in seconds, >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be seconds, not {text!r}") from None
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be seconds >= 0, not {text!r}")
    return value


def add_processing_options(p: argparse.ArgumentParser, formats: tuple[str, ...]) -> None:
    """--format --side --rate --smooth --max-gap: declared once, for `angles` and `batch`."""
    p.add_argument("--format", choices=formats, default="auto",
                   help="input format (default: detected from the content)")
    p.add_argument("--side", choices=("right", "left", "both"), default="both",
                   help="which arm(s) to write (default both)")
    p.add_argument("--rate", type=rate_arg, default=30.0, metavar="HZ|native",
                   help="resample to HZ, or keep the native frames (default 30)")
    p.add_argument("--smooth", choices=("none", "savgol", "one-euro"), default="none",
                   help="position smoothing (default none)")
    p.add_argument("--max-gap", type=seconds_arg, default=0.3, metavar="S",
                   help="interpolate tracking gaps up to S seconds; longer stay NaN (default 0.3)")


# -- Dask ------------------------------------------------------------------------------------
def workers_arg(text: str) -> int:
    """--workers: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, not {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def add_workers_options(p: argparse.ArgumentParser, *, workers_help: str,
                        scheduler_help: str) -> None:
    """--workers N | --scheduler ADDRESS (one or the other): where the Dask work runs."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=workers_arg, metavar="N", help=workers_help)
    where.add_argument("--scheduler", metavar="ADDRESS", help=scheduler_help)
