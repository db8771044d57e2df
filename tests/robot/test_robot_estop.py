"""Emergency stop against the player at every moment: nothing switches torque on after a stop.

Two ways to reach "every moment" deterministically: on the simulated robot a stop is injected
from another thread at the N-th robot call of a replay (hypothesis picks N, so every
interleaving at call granularity is covered: approach reads, torque on, goal frames, reads);
on the serial robot a stop arrives in the middle of switching torque on (inside the bus
sequence) and at a spread of wall-clock moments of a real-time replay through the emulator,
where the emulator's packet log must show no goal or torque-on after the first torque-off.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from helpers.robot import emulated_serial_robot
from helpers.servo_emulator import ServoEmulator
from helpers.trajectories import ramp
from hypothesis import given, settings
from hypothesis import strategies as st

from zeno_session.robot.base import EmergencyStopped
from zeno_session.robot.config import load_robot_config
from zeno_session.robot.player import play_trajectory
from zeno_session.robot.sim import SimulatedRobot
from zeno_session.trajectory import AngleTrajectory, arm_columns

CFG = load_robot_config()
RIGHT = arm_columns("right")
NINE = (*RIGHT, *arm_columns("left"), "torso")


def _stop_from_another_thread(robot) -> None:
    t = threading.Thread(target=robot.emergency_stop)
    t.start()
    t.join()


class _StopAtCall(SimulatedRobot):
    """Raises the emergency stop (from another thread) just before its N-th public call."""

    def __init__(self, config, at: int) -> None:
        super().__init__(config)
        self.at = at
        self.calls = 0
        self.goal_writes_after_stop = 0
        self.stopped = False

    def _tick(self) -> None:
        self.calls += 1
        if self.calls == self.at:
            _stop_from_another_thread(self)
            self.stopped = True

    def read_present(self, joints=None, *, deadline=None):
        self._tick()
        return super().read_present(joints, deadline=deadline)

    def torque(self, on, joints=None, *, rearm=True):
        self._tick()
        return super().torque(on, joints, rearm=rearm)

    def write_goals(self, goals_deg, speeds_dps=None):
        self._tick()
        super().write_goals(goals_deg, speeds_dps)  # raises once stopped
        if self.stopped:
            self.goal_writes_after_stop += 1


@settings(max_examples=40, deadline=None)
@given(at=st.integers(min_value=1, max_value=60))
def test_a_stop_at_any_call_of_a_replay_ends_it_with_torque_off(at):
    robot = _StopAtCall(CFG, at)
    robot.connect()
    res = play_trajectory(robot, ramp(0.4), CFG, realtime=False)
    if not robot.stopped:  # the replay had fewer calls than `at`
        assert res.status == "completed"
        return
    assert res.status == "stopped", res.message
    assert robot.estopped
    assert robot.goal_writes_after_stop == 0
    assert not any(s.torque_on for s in robot.status().values())
    assert len(res.command) <= len(ramp(0.4))


def test_a_stop_during_the_approach_reads_is_not_undone_by_torque_on():
    # the stop arrives while the player reads the present pose, before it switches torque on:
    # before the fix the player's torque(True) cleared the stop and the replay completed
    robot = _StopAtCall(CFG, 1)
    robot.connect()
    res = play_trajectory(robot, ramp(0.4), CFG, realtime=False)
    assert res.status == "stopped" and robot.estopped
    assert robot.writes == 0 and len(res.command) == 0
    assert not any(s.torque_on for s in robot.status().values())


def test_torque_on_rearms_only_when_asked():
    robot = SimulatedRobot(CFG)
    robot.connect()
    robot.emergency_stop()
    with pytest.raises(EmergencyStopped):
        robot.torque(True, rearm=False)
    assert robot.estopped and not any(s.torque_on for s in robot.status().values())
    robot.torque(True)  # the operator's explicit re-arm
    assert not robot.estopped and all(s.torque_on for s in robot.status().values())


# -- serial robot through the emulator -------------------------------------------------
@pytest.fixture()
def serial_robot():
    with emulated_serial_robot(CFG) as robot_and_emu:
        yield robot_and_emu


def _switched_on_after_first_stop(emu: ServoEmulator) -> list[tuple[int, int, bytes]]:
    """Packets after the first broadcast torque-off that can switch a servo's torque on."""
    packets = list(emu.packets)
    first = next(i for i, (sid, inst, prm) in enumerate(packets)
                 if sid == 0xFE and inst == 0x03 and prm[:2] == b"\x18\x00")
    def switches_on(inst: int, prm: bytes) -> bool:
        goal_frame = inst == 0x83  # SYNC_WRITE of goals (a goal write switches RX torque on)
        goal_or_torque = inst == 0x03 and (prm[0] == 30 or prm[:2] == b"\x18\x01")
        return goal_frame or goal_or_torque

    return [pk for pk in packets[first + 1:] if switches_on(pk[1], pk[2])]


@pytest.mark.parametrize("rearm", [False, True])
def test_a_stop_in_the_middle_of_switching_torque_on_wins(serial_robot, rearm):
    robot, emu = serial_robot
    robot.torque(False)
    robot.ping()  # handled by the emulator before its log is cleared
    emu.packets.clear()
    real_write = robot.bus.write
    stopper: list[threading.Thread] = []

    def write(servo_id, address, data, **kw):
        out = real_write(servo_id, address, data, **kw)
        if address == 30 and not stopper:  # the first hold-goal write has gone out
            t = threading.Thread(target=robot.emergency_stop)
            stopper.append(t)
            t.start()
            deadline = time.monotonic() + 2.0
            while not robot.estopped and time.monotonic() < deadline:
                time.sleep(0.001)  # it flags the stop, then waits for the bus lock we hold
        return out

    robot.bus.write = write
    with pytest.raises(EmergencyStopped, match="while switching torque on"):
        robot.torque(True, rearm=rearm)
    stopper[0].join(2.0)
    robot.bus.write = real_write
    assert robot.estopped and robot.stop_error is None
    robot.ping()  # the torque-off broadcast has been handled by the emulator
    assert not any(s.torque_on for s in emu.servos.values())
    assert _switched_on_after_first_stop(emu) == []


def test_a_stop_at_a_spread_of_moments_of_a_realtime_serial_replay(serial_robot):
    robot, emu = serial_robot
    t = np.arange(16) / 50.0
    rest = np.array([CFG.joints[c].to_joint_deg(512 * 300 / 1023) for c in NINE])
    rest = np.clip(rest, [CFG.joints[c].min_deg for c in NINE],
                   [CFG.joints[c].max_deg for c in NINE])
    traj = AngleTrajectory(t, NINE, rest[None, :] + 5.0 * np.sin(2 * np.pi * t)[:, None])
    outcomes = []
    for delay in (0.001, 0.003, 0.006, 0.01, 0.02, 0.04, 0.07, 0.1, 0.15, 0.2):
        robot.torque(True)
        robot.ping()
        emu.packets.clear()
        timer = threading.Timer(delay, robot.emergency_stop)
        t0 = time.monotonic()
        timer.start()
        res = play_trajectory(robot, traj, CFG, rate_hz=50)
        timer.join()
        took = time.monotonic() - t0
        outcomes.append(res.status)
        # either the stop came before the replay began (refused) or it ended it; a loaded host
        # may finish a 0.3 s replay before a late timer fires: then nothing to check here
        if res.status == "completed":
            assert delay >= 0.1
            continue
        assert res.status in ("stopped", "refused"), res.message
        assert took < delay + 1.0  # the stream ended promptly, not at its natural end
        robot.ping()
        assert not any(s.torque_on for s in emu.servos.values()), delay
        assert _switched_on_after_first_stop(emu) == [], delay
        assert robot.estopped
    assert outcomes.count("stopped") >= 5, outcomes


def test_a_stop_does_not_wait_on_a_stuck_bus(serial_robot):
    robot, emu = serial_robot
    robot.torque(True)
    holding, release = threading.Event(), threading.Event()

    def stuck() -> None:  # another thread holds the bus (a transaction that never ends)
        with robot.bus.lock:
            holding.set()
            release.wait(5.0)

    t = threading.Thread(target=stuck)
    t.start()
    holding.wait(2.0)
    t0 = time.monotonic()
    robot.emergency_stop()  # waits 0.25 s per torque-off for the lock, then writes anyway
    took = time.monotonic() - t0
    try:
        assert 0.4 <= took < 1.5, took
        deadline = time.monotonic() + 2.0
        while any(s.torque_on for s in emu.servos.values()) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not any(s.torque_on for s in emu.servos.values())
        assert robot.estopped and robot.stop_error is None
    finally:
        release.set()
        t.join()


def test_collection_is_paused_while_any_owner_needs_it_and_restored_after():
    """A full collection holds the GIL for up to a second on a loaded machine (the app's e-stop
    thread then waits): the pause keeps automatic collection off until the last owner ends
    it, survives a library's gc.enable(), and gives back the thresholds it found."""
    import gc

    from zeno_session import gc_pause

    before = gc.get_threshold()
    a, b = object(), object()
    try:
        gc_pause.pause(a, True)
        gc_pause.pause(b, True)
        gc.enable()  # e.g. Textual after a smooth scroll
        assert gc.get_threshold()[0] == 0 and gc_pause.paused()
        gc.collect()
        counted = gc.get_count()[0]
        cycles = []
        for _ in range(5 * max(before[0], 1)):  # many threshold's worth of allocations
            x: list = []
            x.append(x)
            cycles.append(x)
        assert gc.get_count()[0] >= counted + len(cycles)  # nothing collected them
        gc_pause.pause(a, False)
        assert gc.get_threshold()[0] == 0  # b still needs it
        gc_pause.pause(b, False)
        assert gc.get_threshold() == before and not gc_pause.paused()
    finally:
        gc_pause.pause(a, False)
        gc_pause.pause(b, False)


def test_the_start_up_heap_is_frozen_once_per_process():
    """A test run starts many apps: freezing at each mount would keep every finished app
    (all cycles) out of the collector's reach for good."""
    import gc

    from zeno_session import gc_pause

    gc_pause.freeze_startup_heap()
    frozen = gc.get_freeze_count()
    later = [[] for _ in range(1000)]  # alive when a second app would mount
    gc_pause.freeze_startup_heap()
    assert gc.get_freeze_count() == frozen and later


def test_the_app_pauses_collection_exactly_while_the_robot_moves(tmp_path):
    import gc

    from zeno_session.tui.app import AppConfig, ZenoApp

    before = gc.get_threshold()
    app = ZenoApp(AppConfig(sessions_root=tmp_path))
    try:
        app.robot_moving = True
        assert app.robot_moving and gc.get_threshold()[0] == 0
        app.robot_moving = False
        assert not app.robot_moving and gc.get_threshold() == before
        app.robot_moving = True
        app.on_unmount()  # the app ends while the robot moves: collection comes back
        assert gc.get_threshold() == before
    finally:
        app.on_unmount()
