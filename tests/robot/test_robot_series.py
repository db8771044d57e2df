"""The robot series scored (SPEC §5, `robot/series.py`): the feedback on the control times,
over the motion only (no approach, nothing after the last goal, no DMP settling tail), with
skipped reads interpolated; the command when there is no feedback. Hand-made logs."""

from __future__ import annotations

import numpy as np
import pytest

from zeno_session.robot.series import (
    COMMAND,
    FEEDBACK,
    MAX_GAP_S,
    feedback_series,
    motion_window,
    scored_series,
)
from zeno_session.trajectory import AngleTrajectory

COLS = ("right_alpha", "right_beta", "right_gamma", "right_theta")
RATE = 50.0


def _line(t: np.ndarray) -> np.ndarray:
    """A different straight line per joint: interpolation between reads is then exact."""
    return np.column_stack([10 + 20 * t, 30 - 5 * t, 2 * t, 40 + 7 * t])


def _log(t: np.ndarray, values: np.ndarray) -> AngleTrajectory:
    return AngleTrajectory(t, COLS, values)


def test_motion_window_is_first_to_last_goal_sent_and_stops_at_the_motion_end():
    t = np.arange(20) / RATE
    sent = _line(t)
    sent[[0, 1, 19]] = np.nan  # a dropped first frame pair and a dropped last frame
    assert motion_window(t, sent) == (t[2], t[18])
    assert motion_window(t, sent, motion_end_s=0.205) == (t[2], t[10])  # 0.2 s <= end
    assert motion_window(t, sent, motion_end_s=10.0) == (t[2], t[18])
    assert motion_window(t, np.full_like(sent, np.nan)) is None


def test_round_robin_reads_are_interpolated_onto_the_control_times():
    t = np.arange(50) / RATE
    truth = _line(t)
    fb = np.full_like(truth, np.nan)
    for k in range(len(t)):  # one read per frame, joints in turn (reads_per_frame = 1)
        fb[k, k % 4] = truth[k, k % 4]
    traj, filled, missing = feedback_series(_log(t, fb), t, (t[0], t[-1]))
    np.testing.assert_array_equal(traj.time_s, t)
    # interior frames where a joint was not read: exactly the line between its reads
    inner = slice(4, 46)
    np.testing.assert_allclose(traj.values[inner], truth[inner], atol=1e-9)
    # before a joint's first read / after its last, its nearest read is held
    assert traj.values[0, 3] == truth[3, 3] and traj.values[-1, 0] == truth[48, 0]
    assert filled == {c: 50 - len(range(j, 50, 4)) for j, c in enumerate(COLS)}
    assert missing == dict.fromkeys(COLS, 0)


def test_a_gap_longer_than_max_gap_stays_missing():
    t = np.arange(100) / RATE
    fb = _line(t)
    lost = (t > 0.5) & (t < 0.5 + MAX_GAP_S + 0.1)  # alpha silent for 0.4 s
    fb[lost, 0] = np.nan
    fb[(t > 1.0) & (t < 1.2), 1] = np.nan  # beta: a short gap, bridged
    traj, filled, missing = feedback_series(_log(t, fb), t, (t[0], t[-1]))
    assert np.isnan(traj.values[lost, 0]).all() and missing["right_alpha"] == lost.sum()
    assert np.isfinite(traj.values[:, 1]).all() and filled["right_beta"] > 0
    np.testing.assert_allclose(traj.values[:, 1], _line(t)[:, 1], atol=1e-9)


def test_approach_reads_and_a_tail_after_the_last_goal_are_left_out():
    goals = np.arange(0, 2.0 + 1e-9, 1 / RATE)  # stream: 0 .. 2 s
    sent = _log(goals, _line(goals))
    # feedback with approach reads before the first goal and reads after the last one, far
    # off the line so any of them leaking into the window would show
    t_fb = np.concatenate([np.linspace(-1.0, -0.02, 25), goals, np.linspace(2.02, 3.0, 25)])
    v_fb = _line(t_fb)
    v_fb[t_fb < 0] = -99.0
    v_fb[t_fb > 2.0] = 99.0
    # ... and the DMP's settling tail: the gesture ends at 1.5 s
    rs = scored_series(_log(goals, _line(goals) + 1000), sent=sent, feedback=_log(t_fb, v_fb),
                       motion_end_s=1.5)
    assert rs.kind == FEEDBACK and rs.window_s == (0.0, pytest.approx(1.5))
    assert rs.trajectory.time_s[0] == 0.0 and rs.trajectory.time_s[-1] == pytest.approx(1.5)
    np.testing.assert_allclose(rs.trajectory.values, _line(rs.trajectory.time_s), atol=1e-9)
    assert rs.to_dict()["robot_series"] == "feedback"
    # no motion end known: to the last goal, still nothing after it
    rs = scored_series(_log(goals, _line(goals)), sent=sent, feedback=_log(t_fb, v_fb))
    assert rs.trajectory.time_s[-1] == pytest.approx(2.0)
    assert np.abs(rs.trajectory.values).max() < 99.0


@pytest.mark.parametrize("case", ["no logs", "empty logs", "feedback all NaN"])
def test_without_feedback_the_command_over_the_motion_is_scored(case):
    t = np.arange(0, 3.0 + 1e-9, 1 / RATE)
    command = _log(t, _line(t))
    empty = AngleTrajectory(np.zeros(0), COLS, np.zeros((0, 4)))
    fb, sent = {"no logs": (None, None), "empty logs": (empty, empty),
                "feedback all NaN": (_log(t, np.full((t.size, 4), np.nan)), command)}[case]
    rs = scored_series(command, sent=sent, feedback=fb, motion_end_s=2.0)
    assert rs.kind == COMMAND and rs.window_s == (0.0, pytest.approx(2.0))
    assert rs.trajectory.time_s[-1] == pytest.approx(2.0)
    np.testing.assert_array_equal(rs.trajectory.values, command.values[t <= 2.0 + 1e-9])
