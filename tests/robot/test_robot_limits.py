"""`robot.limits`: the one speed/limit check of the player and adaptation, by hand-made cases.

right_alpha in assets/zeno.toml: -45..180°, max speed 180 °/s; right_theta: 0..135°. Each
expected ratio below is worked out by hand from the samples (speed = step / 0.25 s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zeno_session.robot.config import load_robot_config
from zeno_session.robot.limits import (
    SPEED_MARGIN,
    peak_speed_ratio,
    trajectory_problems,
)
from zeno_session.robot.plan import plan_playback
from zeno_session.trajectory import AngleTrajectory

CFG = load_robot_config()
NAN = math.nan
T = np.array([0.0, 0.25, 0.5])  # 0.25 s steps: 45° per step is exactly the 180 °/s cap


def traj(**cols: list[float]) -> AngleTrajectory:
    names = tuple(cols)
    return AngleTrajectory(T[:len(next(iter(cols.values())))], names,
                           np.array([cols[n] for n in names], dtype=float).T)


@pytest.mark.parametrize(("cols", "ratio"), [
    ({"right_alpha": [0.0, 45.0, 45.0]}, 1.0),  # exactly at the cap
    ({"right_alpha": [0.0, 22.5, 45.0]}, 0.5),
    # a NaN gap is held: 0, 0, then 90° in the one step the player takes it = 360 °/s
    ({"right_alpha": [0.0, NAN, 90.0]}, 2.0),
    ({"right_alpha": [NAN, 10.0, 10.0]}, 0.0),  # leading NaN: held at the first value
    ({"right_alpha": [10.0, 10.0, NAN]}, 0.0),  # trailing NaN: held at the last value
    # clamped as played: 170 -> 260 is 170 -> 180, 10° in 0.25 s = 40 °/s
    ({"right_alpha": [170.0, 260.0, 260.0]}, 40.0 / 180.0),
    # an all-NaN joint and a joint the robot lacks are left out (refused elsewhere)
    ({"right_alpha": [0.0, 22.5, 22.5], "right_theta": [NAN, NAN, NAN]}, 0.5),
    ({"right_alpha": [0.0, 22.5, 22.5], "right_wrist": [0.0, 500.0, 0.0]}, 0.5),
    ({"right_alpha": [0.0]}, 0.0),  # one sample: no speed
])
def test_peak_speed_ratio_of_hand_made_cases(cols: dict, ratio: float) -> None:
    assert peak_speed_ratio(traj(**cols), CFG) == pytest.approx(ratio, rel=1e-12)


def test_a_nan_gap_is_checked_as_the_jump_the_player_makes() -> None:
    problems = trajectory_problems(traj(right_alpha=[0.0, NAN, 90.0]), CFG)
    assert [(p.kind, p.text) for p in problems] == [
        ("speed", "right_alpha: 360°/s at t=0.25 s exceeds its max speed 180°/s")]


@pytest.mark.parametrize(("step", "too_fast"), [
    (45.0, False),  # exactly at the cap: allowed
    (45.0 * (1 + 1e-12), False),  # within the rounding allowance
    (45.0 * 1.0001, True),  # just above: refused
])
def test_the_speed_cap_is_inclusive(step: float, too_fast: bool) -> None:
    problems = trajectory_problems(traj(right_alpha=[0.0, step, step]), CFG)
    assert [p.kind for p in problems] == (["speed"] if too_fast else [])


def test_at_the_cap_plays_as_is_just_above_is_refused_or_stretched_by_the_margin() -> None:
    at = plan_playback(traj(right_alpha=[0.0, 45.0, 90.0]), CFG)
    assert not at.refused and at.stretch_factor == 1.0
    assert np.max(np.diff(at.goals[:, 0]) / np.diff(at.times)) == pytest.approx(180.0)
    above = traj(right_alpha=[0.0, 45.009, 90.018])  # 180.036 °/s: ratio 1.0002
    assert plan_playback(above, CFG).refused
    stretched = plan_playback(above, CFG, stretch=True)
    assert stretched.stretch_factor == pytest.approx(1.0002 * SPEED_MARGIN, rel=1e-9)
    assert stretched.times[-1] == pytest.approx(0.5 * 1.0002 * SPEED_MARGIN, rel=1e-9)
    assert np.max(np.diff(stretched.goals[:, 0]) / np.diff(stretched.times)) < 180.0


def test_empty_and_unknown_columns_are_refused() -> None:
    assert [p.kind for p in trajectory_problems(
        AngleTrajectory(np.zeros(0), ("right_alpha",), np.zeros((0, 1))), CFG)] == ["empty"]
    assert [p.kind for p in trajectory_problems(traj(right_wrist=[0.0, 1.0, 2.0]), CFG)] == \
        ["column"]
    assert [p.kind for p in trajectory_problems(traj(right_theta=[NAN, NAN, NAN]), CFG)] == \
        ["column"]
