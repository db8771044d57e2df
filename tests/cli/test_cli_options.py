"""The robot options are declared once (`cli/options.py`) and give the same `RobotSpec` in
every command; `open_robot` builds what the spec names (`robot/factory.py`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from zeno_session.cli.main import build_parser
from zeno_session.cli.options import robot_spec
from zeno_session.errors import InputError
from zeno_session.robot.config import load_robot_config
from zeno_session.robot.factory import RobotSpec, open_robot
from zeno_session.robot.loop import RobotProcess
from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.robot.sim import SimulatedRobot

CFG = load_robot_config()
#: each command's arguments before the robot options
COMMANDS = {
    "replay": ["replay", "t.csv"],
    "run": ["run", "--trainer", "a.csv", "--subject", "b.csv"],
    "app": ["app"],
}


def parse(argv: list[str]):
    return build_parser().parse_args(argv)


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_gives_the_same_spec(command: str) -> None:
    args = parse([*COMMANDS[command], "--robot", "serial", "--port", "/dev/ttyUSB3",
                  "--baud", "57600", "--config", "my.toml"])
    assert robot_spec(args) == RobotSpec("serial", "/dev/ttyUSB3", 57600, Path("my.toml"))


def test_calibrate_is_serial_only_with_the_same_options() -> None:
    args = parse(["calibrate", "scan", "--port", "/dev/ttyUSB3", "--baud", "57600",
                  "--config", "my.toml"])
    assert robot_spec(args, kind="serial") == RobotSpec("serial", "/dev/ttyUSB3", 57600,
                                                        Path("my.toml"))


def test_run_keeps_robot_config_as_an_alias() -> None:
    assert robot_spec(parse([*COMMANDS["run"], "--robot-config", "old.toml"])).config == \
        Path("old.toml")


@pytest.mark.parametrize(("command", "kind"), [("replay", "sim"), ("run", "sim"),
                                               ("app", "serial")])
def test_a_port_alone_means_serial_only_in_the_app(command: str, kind: str) -> None:
    # replay and run default to the simulated robot whatever the port (unchanged behaviour);
    # the app pre-selects serial when a port is given
    assert robot_spec(parse([*COMMANDS[command], "--port", "/dev/x"])).kind == kind
    assert robot_spec(parse(COMMANDS[command])) == RobotSpec()


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_the_baud_is_checked_in_every_command(command: str) -> None:
    with pytest.raises(InputError) as exc:
        robot_spec(parse([*COMMANDS[command], "--baud", "300000"]))
    assert str(exc.value).startswith("--baud: 300000 is not a rate the RX-28 can run at")


def test_an_unknown_kind_is_refused() -> None:
    with pytest.raises(InputError, match="unknown robot kind 'usb'"):
        RobotSpec("usb")


def test_open_robot_builds_what_the_spec_names() -> None:
    sim = open_robot(RobotSpec(), CFG, in_process=True)
    assert type(sim) is SimulatedRobot and sim.config is CFG
    serial = open_robot(RobotSpec("serial"), CFG, in_process=True)  # not opened yet
    assert type(serial) is SerialRobot
    assert (serial.bus.port, serial.baud) == (CFG.bus.port, CFG.bus.baud)
    serial = open_robot(RobotSpec("serial", "/dev/ttyUSB7", 57600), CFG, in_process=True)
    assert (serial.bus.port, serial.baud) == ("/dev/ttyUSB7", 57600)
    proc = open_robot(RobotSpec("serial", "/dev/ttyUSB7", 57600), CFG)
    assert type(proc) is RobotProcess and proc._proc is None  # not started until connect()
    assert (proc.kind, proc.port, proc.baud) == ("serial", "/dev/ttyUSB7", 57600)
    proc = open_robot(RobotSpec("sim", "/dev/ttyUSB7"), CFG)
    assert (proc.kind, proc.port, proc.baud) == ("sim", None, CFG.bus.baud)


def test_open_robot_loads_the_spec_config(tmp_path: Path) -> None:
    text = Path(CFG.source).read_text(encoding="utf-8")
    cfg = tmp_path / "zeno.toml"
    cfg.write_text(text.replace("baud = 1000000", "baud = 57600", 1), encoding="utf-8")
    robot = open_robot(RobotSpec("serial", "/dev/x", config=cfg), in_process=True)
    assert robot.baud == 57600 and robot.config.source == str(cfg)
    with pytest.raises(InputError):
        open_robot(RobotSpec(config=tmp_path / "missing.toml"))


@pytest.mark.parametrize("argv", [["batch", "angles", "r", "-o", "o"], ["study", "s", "-o", "x"]])
def test_workers_and_scheduler_exclude_each_other(argv: list[str], capsys) -> None:
    assert parse([*argv, "--workers", "2"]).workers == 2
    assert parse([*argv, "--scheduler", "tcp://h:1"]).scheduler == "tcp://h:1"
    with pytest.raises(SystemExit):
        parse([*argv, "--workers", "2", "--scheduler", "tcp://h:1"])
    with pytest.raises(SystemExit):
        parse([*argv, "--workers", "0"])
    assert "must be at least 1, not 0" in capsys.readouterr().err


def test_robots_are_built_only_by_the_factory() -> None:
    import ast

    package = Path(__file__).resolve().parents[2] / "zeno_session"
    builders = {"SimulatedRobot", "SerialRobot", "RobotProcess"}
    where = []
    for path in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                name = getattr(node.func, "id", None) or getattr(node.func, "attr", None)
                if name in builders:
                    where.append(f"{path.relative_to(package)}:{node.lineno}")
    assert where and all(w.startswith("robot/factory.py:") for w in where), where
