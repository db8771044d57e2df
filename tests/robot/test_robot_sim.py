"""`SimulatedRobot`: the servo model moves toward the goal at the moving speed, on any clock."""

from __future__ import annotations

import threading

import pytest

from zeno_session.robot import protocol as p
from zeno_session.robot.base import EmergencyStopped, VirtualClock
from zeno_session.robot.config import load_robot_config
from zeno_session.robot.sim import SimulatedRobot

TICK = 300 / 1023


@pytest.fixture()
def sim():
    clock = VirtualClock()
    robot = SimulatedRobot(load_robot_config(), clock=clock)
    robot.connect()
    robot.torque(True)
    return robot, clock


def test_present_moves_at_the_moving_speed_and_stops_at_the_goal(sim):
    robot, clock = sim
    robot.write_goals({"right_beta": 30.0}, {"right_beta": 20.0})
    speed = round(20.0 / 0.666) * 0.666  # the servo's speed unit is 0.666 deg/s
    clock.advance(1.0)
    assert robot.true_position("right_beta") == pytest.approx(speed)
    assert robot.read_present(["right_beta"])["right_beta"] == pytest.approx(speed, abs=TICK)
    clock.advance(1.0)
    assert robot.true_position("right_beta") == 30.0
    assert robot.status(["right_beta"])["right_beta"].moving is False


def test_time_scale_speeds_the_model_up():
    clock = VirtualClock()
    robot = SimulatedRobot(load_robot_config(), time_scale=2.0, clock=clock)
    robot.connect()
    robot.torque(True)
    robot.write_goals({"torso": 40.0}, {"torso": 6.66})
    clock.advance(1.0)
    assert robot.true_position("torso") == pytest.approx(2 * 6.66)


def test_a_goal_without_a_speed_moves_at_the_joints_max_speed(sim):
    robot, clock = sim
    robot.write_goals({"torso": 50.0})  # torso max_speed_dps = 90 in assets/zeno.toml
    clock.advance(0.25)
    assert robot.true_position("torso") == pytest.approx(round(90 / 0.666) * 0.666 * 0.25)


def test_goals_are_clamped_and_torque_off_holds_still(sim):
    robot, clock = sim
    robot.write_goals({"right_theta": 500.0}, {"right_theta": 180.0})
    clock.advance(5.0)
    assert robot.true_position("right_theta") == 135.0  # max_deg in assets/zeno.toml
    robot.torque(False)
    robot.write_goals({"right_theta": 0.0}, {"right_theta": 180.0})
    clock.advance(5.0)
    assert robot.true_position("right_theta") == 135.0


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_a_goal_that_is_not_a_number_is_refused_and_nothing_moves(sim, bad):
    """Clamped, NaN would become the lower limit (-5° for right_beta) and drive the joint
    there; the whole frame is refused instead, the other joint's goal too."""
    robot, clock = sim
    robot.write_goals({"right_beta": 30.0, "right_theta": 20.0})
    clock.advance(5.0)
    writes = robot.writes
    with pytest.raises(ValueError) as err:
        robot.write_goals({"right_theta": 90.0, "right_beta": bad})
    assert str(err.value) == (f"goal angle of right_beta is not a finite number ({bad!r}); "
                              "no frame sent")
    clock.advance(5.0)
    assert robot.writes == writes
    assert robot.true_position("right_beta") == 30.0
    assert robot.true_position("right_theta") == 20.0


def test_emergency_stop_from_another_thread_refuses_commands_until_re_armed(sim):
    robot, clock = sim
    t = threading.Thread(target=robot.emergency_stop)
    t.start()
    t.join()
    assert robot.estopped
    assert not any(s.torque_on for s in robot.status().values())
    with pytest.raises(EmergencyStopped):
        robot.write_goals({"torso": 10.0})
    robot.torque(True)
    assert not robot.estopped
    robot.write_goals({"torso": 10.0}, {"torso": 66.6})
    clock.advance(1.0)
    assert robot.true_position("torso") == 10.0


def test_injected_faults(sim):
    robot, _ = sim
    robot.fail_reads("left_beta", 1)
    assert "left_beta" not in robot.read_present(["left_beta", "left_alpha"])
    assert "left_beta" in robot.read_present(["left_beta"])
    robot.inject_alarm("left_alpha", ["overheating"])
    with pytest.raises(p.ServoAlarm, match=r"left_alpha.*overheating"):
        robot.read_present()
    assert robot.status(["left_alpha"])["left_alpha"].torque_on is False
    robot.inject_port_loss()
    with pytest.raises(p.PortLost):
        robot.write_goals({"torso": 0.0})


def test_unknown_joint_is_an_error(sim):
    robot, _ = sim
    with pytest.raises(KeyError, match="left_wrist"):
        robot.write_goals({"left_wrist": 1.0})
