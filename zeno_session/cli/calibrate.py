"""`zeno-session calibrate scan|show|zero`: read a real Zeno's servos to calibrate its config.

scan: every servo that answers (id, model, baud, return delay, angle limits); show: servo and
joint degrees live (`--limp` first switches torque off so the arms can be moved by hand);
zero: the `offset_deg` lines that make the present pose the zero pose. Read-only: it never
writes EEPROM (docs/robot.md, "Calibrating a real Zeno"). Ctrl-C ends `show`.
"""

from __future__ import annotations

import argparse

from zeno_session.cli.options import add_robot_options, robot_spec

#: the highest Dynamixel id (254 is the broadcast id)
MAX_SERVO_ID = 253


def _max_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, not {text!r}") from None
    if not 0 <= value <= MAX_SERVO_ID:
        raise argparse.ArgumentTypeError(f"must be a servo id 0..{MAX_SERVO_ID}, not {value}")
    return value


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the `calibrate` subcommand and its options."""
    p = sub.add_parser(
        "calibrate", help="read a real robot's servos: find them, show their angles, propose "
                          "zero offsets (SPEC §7)",
        description="Calibration helper for the real Zeno on a serial port: scan finds the "
                    "servos, show prints their angles live, zero proposes offset_deg lines for "
                    "the robot config. It only reads (and with --limp switches torque off); "
                    "it never writes the servos' EEPROM.")
    p.add_argument("action", choices=("scan", "show", "zero"),
                   help="scan the bus, show the angles, or propose zero offsets")
    add_robot_options(p, kind=False)
    p.add_argument("--limp", action="store_true",
                   help="switch torque off first so joints can be moved by hand "
                        "(SUPPORT THE ARMS: they drop)")
    p.add_argument("--once", action="store_true", help="show: print one reading and stop")
    p.add_argument("--max-id", type=_max_id, default=MAX_SERVO_ID, metavar="N",
                   help=f"scan: highest id to try (default {MAX_SERVO_ID})")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Open the bus, run the action, close the bus; 0 done (a Ctrl-C included)."""
    from zeno_session.robot import calibrate as cal

    spec = robot_spec(args, kind="serial")
    config = spec.load_config()
    bus = cal.open_bus(spec, config)
    try:
        if args.limp:
            cal.limp(bus)
        if args.action == "scan":
            cal.print_scan(bus, config, args.max_id)
        elif args.action == "show":
            cal.print_show(bus, config, args.once)
        else:
            cal.print_zero(bus, config)
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()
    return 0
