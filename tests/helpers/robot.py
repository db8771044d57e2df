"""Shared set-up for the robot tests: the shipped config, a nine-joint test trajectory, a
simulated robot, and a SerialRobot connected to a pty bus of emulated servos."""

from __future__ import annotations

import contextlib
import tomllib
from collections.abc import Iterator

import numpy as np

from helpers.paths import ASSETS
from helpers.servo_emulator import EmulatedServo, ServoEmulator
from zeno_session.robot.config import RobotConfig, load_robot_config, parse_robot_config
from zeno_session.robot.serial_robot import SerialRobot
from zeno_session.robot.sim import SimulatedRobot
from zeno_session.trajectory import AngleTrajectory, arm_columns

CFG = load_robot_config()
RIGHT = arm_columns("right")


def config_with(**joint_changes: dict) -> RobotConfig:
    """The shipped assets/zeno.toml with some joints' fields changed (a lower speed cap, a
    tighter limit), parsed as a config file would be."""
    with open(ASSETS / "zeno.toml", "rb") as fh:
        data = tomllib.load(fh)
    for name, change in joint_changes.items():
        data["joints"][name].update(change)
    return parse_robot_config(data, "test.toml")


def sim_robot(**kw) -> SimulatedRobot:
    """A connected SimulatedRobot on the shipped config (keywords go to SimulatedRobot)."""
    r = SimulatedRobot(CFG, **kw)
    r.connect()
    return r


def nine_joint_wave(duration=0.4) -> AngleTrajectory:
    """All nine joints from the rest pose, a 1 Hz sine of 10° on each (50 Hz frames)."""
    cols = (*RIGHT, *arm_columns("left"), "torso")
    rest = np.array([CFG.joints[c].to_joint_deg(512 * 300 / 1023) for c in cols])
    rest = np.clip(rest, [CFG.joints[c].min_deg for c in cols],
                   [CFG.joints[c].max_deg for c in cols])
    t = np.arange(round(duration * 50) + 1) / 50.0
    return AngleTrajectory(t, cols, rest[None, :] + 10.0 * np.sin(2 * np.pi * t)[:, None])


def emulator_at_pose(cfg: RobotConfig, pose: dict[str, float]) -> ServoEmulator:
    """An emulator (use it with `with`) whose servos stand at `pose` (joint degrees; joints
    not named at centre, tick 512), so a replay starting there has a short approach."""
    from zeno_session.robot.control_table import deg_to_ticks

    return ServoEmulator([EmulatedServo(j.id, position=deg_to_ticks(j.to_servo_deg(j.clamp(
        pose[n]))) if n in pose else 512) for n, j in cfg.joints.items()])


def centred_emulator(cfg: RobotConfig) -> ServoEmulator:
    """An emulator (use it with `with`) with one RX-28 per configured joint at tick 512."""
    return ServoEmulator([EmulatedServo(j.id, position=512) for j in cfg.joints.values()])


@contextlib.contextmanager
def emulated_serial_robot(cfg: RobotConfig) -> Iterator[tuple[SerialRobot, ServoEmulator]]:
    """Yield a connected SerialRobot and its emulator, every servo at centre (tick 512)."""
    with centred_emulator(cfg) as emu:
        # reply timeouts adapt to the measured round trips (a fixed long one would leave no
        # room for reads in a 20 ms frame: a read starts only if its whole timeout fits)
        robot = SerialRobot(cfg, emu.port, 1_000_000)
        robot.connect()
        try:
            yield robot, emu
        finally:
            robot.close()


def _emulator_process_main(conn, ids: list[int]) -> None:
    with ServoEmulator([EmulatedServo(i, position=512) for i in ids]) as emu:
        conn.send(emu.port)
        while True:
            cmd = conn.recv()
            if cmd == "state":
                conn.send((len(emu.frames), [s.torque_on for s in emu.servos.values()]))
            elif cmd == "stop":
                return


class EmulatorProcess:
    """The emulator in a forked process of its own: a test that also runs the app in this
    interpreter must not slow the emulated servos' replies down (they stand for hardware)."""

    def __init__(self, cfg: RobotConfig) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_emulator_process_main,
                                 args=(child, [j.id for j in cfg.joints.values()]), daemon=True)
        self._proc.start()
        self.port: str = self._conn.recv()

    def state(self) -> tuple[int, list[bool]]:
        """(goal frames received so far, each servo's torque)."""
        self._conn.send("state")
        return self._conn.recv()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self._conn.send("stop")
        self._proc.join(5)
