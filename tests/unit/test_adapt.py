"""Adaptation (SPEC §6): meet the subject where they are, step back to the ideal, stay safe.

Scores come from the real scorer (`score_trial`) on subject trajectories made from the
robot's own rollout by a known transformation (slowed ×1.5, range ×0.6, ...), so the
expected proposal follows from the documented rule, not from the code under test.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from helpers.robot import config_with

from zeno_session.adapt import (
    AdaptConfig,
    RolloutParams,
    check_params,
    propose,
    rollout_params,
    safe_command,
)
from zeno_session.dmp import DMP
from zeno_session.score import score_trial
from zeno_session.trajectory import AngleTrajectory, arm_columns

COLS = arm_columns("right")


def _gesture() -> DMP:
    """A smooth right-arm gesture (start = goal): alpha 0→90→0 etc. over 4 s at 30 Hz."""
    t = np.arange(121) / 30.0
    bump = np.sin(np.pi * t / t[-1]) ** 2
    vals = np.column_stack([90 * bump, 10 + 30 * bump, 10 * bump, 20 + 40 * bump])
    return DMP.fit(AngleTrajectory(t, COLS, vals))


@pytest.fixture(scope="module")
def model() -> DMP:
    return _gesture()


@pytest.fixture(scope="module")
def config() -> object:
    return config_with()


def _about_start(traj: AngleTrajectory, factor: float) -> AngleTrajectory:
    start = traj.values[0]
    return AngleTrajectory(traj.time_s, traj.columns, start + factor * (traj.values - start))


def _stretched(traj: AngleTrajectory, factor: float) -> AngleTrajectory:
    """The same angles over `factor` times the duration (a slower or faster subject)."""
    return AngleTrajectory(traj.time_s * factor, traj.columns, traj.values)


def _bigger_and_slower(model: DMP, factor: float = 1.4) -> object:
    """Score (all four joints) of a subject with `factor` times the range at 1/`factor` of
    the robot's pace."""
    ideal = rollout_params(model, RolloutParams())
    return score_trial(ideal, _stretched(_about_start(ideal, factor), factor), arm="right",
                       joints="all")


def _travel() -> DMP:
    """Beta travels 10° → 40° (start != goal) with a bump on the way; theta is a 20→60→20
    bump (start = goal); alpha and gamma barely move."""
    t = np.arange(121) / 30.0
    u = t / t[-1]
    bump = np.sin(np.pi * u) ** 2
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    vals = np.column_stack([5 * bump, 10 + 30 * mj + 10 * bump, 2 * bump, 20 + 40 * bump])
    return DMP.fit(AngleTrajectory(t, COLS, vals))


def _ptp(traj: AngleTrajectory, col: str) -> float:
    return float(np.ptp(traj.column(col)))


def test_slower_subject_yields_larger_tau(model, config):
    robot = rollout_params(model, RolloutParams())
    slow = _stretched(robot, 1.5)
    sc = score_trial(robot, slow, arm="right")
    assert sc.timing["duration_ratio"] == pytest.approx(1.5, abs=0.1)
    p = propose(sc, RolloutParams(), model, config, arm="right")
    assert p.phase == "meet"
    assert p.status == "ok"
    # documented rule: tau' = tau * (1 + meet_fraction * (duration_ratio - 1)), capped x1.5
    assert p.params.tau == pytest.approx(min(1.5, sc.timing["duration_ratio"]), rel=1e-9)
    assert p.params.tau > 1.3
    assert p.params.amplitude == 1.0
    assert "slower" in p.reason
    # the preview is the adapted robot trajectory: the same gesture, ~1.5x as long
    assert p.preview is not None
    assert p.preview.duration == pytest.approx(robot.duration * p.params.tau, rel=0.02)


def test_faster_subject_yields_smaller_tau(model, config):
    robot = rollout_params(model, RolloutParams(tau=2.0))
    fast = _stretched(robot, 0.8)
    sc = score_trial(robot, fast, arm="right")
    p = propose(sc, RolloutParams(tau=2.0), model, config, arm="right")
    assert p.params.tau < 2.0
    assert p.params.tau == pytest.approx(2.0 * sc.timing["duration_ratio"], rel=1e-9)


def test_smaller_range_yields_documented_per_joint_range_change(model, config):
    robot = rollout_params(model, RolloutParams())
    small = _about_start(robot, 0.7)
    sc = score_trial(robot, small, arm="right")  # beta + theta, the default
    p = propose(sc, RolloutParams(), model, config, arm="right")
    assert p.phase == "meet" and p.status == "ok"
    # per scored joint: scale' = scale * (1 + meet_fraction * (ratio - 1))
    for c in ("right_beta", "right_theta"):
        ratio = sc.joints[c].amplitude_ratio
        assert ratio == pytest.approx(0.7, abs=0.01)
        assert p.params.range_scale[c] == pytest.approx(ratio, rel=1e-9)
        # measured on the preview: the joint's range is what the rule aimed for
        assert _ptp(p.preview, c) / _ptp(robot, c) == pytest.approx(ratio, rel=0.01)
        assert p.metrics["range_check"][c]["ok"]
    assert set(p.params.range_scale) == {"right_beta", "right_theta"}  # alpha not scored
    assert p.params.amplitude == 1.0 and p.params.tau == 1.0  # pace matched: left alone
    assert _ptp(p.preview, "right_alpha") == pytest.approx(_ptp(robot, "right_alpha"),
                                                           rel=0.01)
    assert "rule of this tool, not of the thesis" in p.reason.lower()
    assert "beta: the subject's range was" in p.reason


def test_a_joint_that_travels_from_start_to_goal_reaches_the_smaller_range(config):
    # the case: a global weight factor of 0.3 left such a joint at x0.92 of its range
    travel = _travel()
    robot = rollout_params(travel, RolloutParams())
    assert abs(travel.goal["right_beta"] - travel.start["right_beta"]) > 25  # start != goal
    sc = score_trial(robot, _about_start(robot, 0.7), arm="right")
    ends = {c: float(robot.column(c)[-1]) for c in COLS}
    sub_ends = {c: float(_about_start(robot, 0.7).column(c)[-1]) for c in COLS}
    p = propose(sc, RolloutParams(), travel, config, arm="right", subject_end=sub_ends,
                robot_end=ends)
    assert p.status == "ok" and p.phase == "meet"
    for c in ("right_beta", "right_theta"):  # start != goal and start = goal
        assert p.params.range_scale[c] == pytest.approx(0.7, abs=0.01)
        got = _ptp(p.preview, c) / _ptp(robot, c)
        assert got == pytest.approx(p.params.range_scale[c], rel=0.01)
        assert p.metrics["range_check"][c] == {"target_ratio": pytest.approx(
            p.params.range_scale[c]), "preview_ratio": pytest.approx(got), "ok": True}
    # beta's end moves with its range (10 + 0.7 x 30 = 31°), not by the goal rule as well
    assert p.params.goal == {}
    assert p.preview.column("right_beta")[-1] == pytest.approx(
        travel.start["right_beta"] + 0.7 * (travel.goal["right_beta"]
                                            - travel.start["right_beta"]), abs=0.5)
    assert "its end moves with the range" in p.reason


def test_the_per_step_cost_threshold_means_the_same_in_degrees(model, config):
    # a matched but noisy subject: the hold/step-back decision must not depend on whether
    # the score was made in robot units or in degrees (normalize none)
    robot = rollout_params(model, RolloutParams(tau=1.5))
    noise = np.random.default_rng(3).normal(0, 6, robot.values.shape)
    noisy = AngleTrajectory(robot.time_s, robot.columns, robot.values + noise)
    cfg = AdaptConfig(amplitude_tol=10, timing_tol=10)
    outcome = {}
    for good in (0.05, 1.0):
        phases = set()
        costs = []
        for norm in ("robot", "none"):
            sc = score_trial(robot, noisy, arm="right", normalize=norm)
            p = propose(sc, RolloutParams(tau=1.5), model, config, arm="right",
                        config=replace(cfg, good_cost=good))
            phases.add(p.phase)
            costs.append(p.metrics["cost_per_step"])
        assert len(phases) == 1
        assert costs[0] == pytest.approx(costs[1], rel=1e-9)  # degrees / robot std
        outcome[good] = phases.pop()
    assert outcome == {0.05: "hold", 1.0: "step_back"}
    deg = score_trial(robot, noisy, arm="right", normalize="none")
    # in plain degrees the per-step cost is far above 1: read as is, it would "hold"
    assert deg.joints["right_theta"].dtw_per_step > 1.0 > costs[0]


def test_meet_fraction_and_step_caps_are_honoured(model, config):
    robot = rollout_params(model, RolloutParams())
    sc = score_trial(robot, _about_start(robot, 0.2), arm="right")
    half = propose(sc, RolloutParams(), model, config, arm="right",
                   config=AdaptConfig(meet_fraction=0.5))
    capped = propose(sc, RolloutParams(), model, config, arm="right")
    for c in ("right_beta", "right_theta"):
        r = sc.joints[c].amplitude_ratio
        assert half.params.range_scale[c] == pytest.approx(max(1 + 0.5 * (r - 1), 1 / 1.5),
                                                           abs=1e-9)
        assert capped.params.range_scale[c] == pytest.approx(1 / 1.5, abs=1e-9)  # x1.5 a trial
        assert capped.metrics["range_check"][c]["ok"]


def test_limit_break_is_refused(model):
    # alpha may reach 90.5°: the ideal peaks at ~90°, a 1.4x larger range cannot be made safe
    tight = config_with(right_alpha={"max_deg": 90.5})
    ideal = rollout_params(model, RolloutParams())
    assert ideal.column("right_alpha").max() < 90.5
    big = _about_start(ideal, 1.4)
    sc = score_trial(ideal, big, arm="right", joints="all")
    p = propose(sc, RolloutParams(), model, tight, arm="right")
    assert p.status == "refused"
    assert p.violations
    assert "right_alpha" in p.violations[0] and "above the limit" in p.violations[0]
    assert "Refused" in p.reason
    violations, _ = check_params(model, p.params, tight)
    assert violations


def test_limit_break_is_clamped_to_the_largest_safe_step(model):
    roomy = config_with(right_alpha={"max_deg": 110.0})
    ideal = rollout_params(model, RolloutParams())
    sc = score_trial(ideal, _about_start(ideal, 1.4), arm="right", joints="all")
    p = propose(sc, RolloutParams(), model, roomy, arm="right")
    assert p.status == "clamped"
    assert 1.0 < p.params.range_scale["right_alpha"] < 1.4
    # the range check measures against the clamped aim, on the preview
    check = p.metrics["range_check"]["right_alpha"]
    assert check["ok"] and check["target_ratio"] == pytest.approx(
        p.params.range_scale["right_alpha"])
    assert check_params(model, p.params, roomy)[0] == []
    peak = p.preview.column("right_alpha").max()
    assert 105.0 < peak <= 110.5  # close to the limit (bisection), never past it + tolerance


def test_speed_limit_is_met_by_slowing_down(model):
    slow_servo = config_with(right_alpha={"max_speed_dps": 40.0})
    ideal = rollout_params(model, RolloutParams())
    v = np.abs(np.diff(ideal.column("right_alpha"))) / np.diff(ideal.time_s)
    assert v.max() > 40  # the ideal is too fast for this servo
    cmd, used, notes, refusals = safe_command(model, RolloutParams(), slow_servo)
    assert refusals == []
    assert used.tau == pytest.approx(v.max() / 40 * 1.01, rel=1e-3)
    v2 = np.abs(np.diff(cmd.column("right_alpha"))) / np.diff(cmd.time_s)
    assert v2.max() <= 40.0
    assert notes and "max speed" in notes[0]
    _, _, _, refused = safe_command(model, RolloutParams(), slow_servo, time_stretch=False)
    assert refused and "exceeds its max speed" in refused[0]


def test_repeated_good_scores_walk_back_to_the_ideal(model, config):
    goal_theta = model.goal["right_theta"] + 15.0
    current = RolloutParams(tau=2.0, amplitude=0.5, goal={"right_theta": goal_theta})
    taus, phases = [current.tau], []
    for _ in range(12):
        robot = rollout_params(model, current)
        sc = score_trial(robot, robot, arm="right")  # the subject keeps up perfectly
        p = propose(sc, current, model, config, arm="right")
        assert p.status == "ok"
        phases.append(p.phase)
        current = p.params
        taus.append(current.tau)
        if p.phase == "ideal":
            break
    assert phases[0] == "step_back"
    assert phases[-1] == "ideal"
    assert current == RolloutParams()  # exactly the trainer's ideal
    # each good trial halves the distance to the ideal (step_back = 0.5), then snaps
    assert taus[1] == pytest.approx(1.5)
    assert all(abs(b - 1) <= abs(a - 1) for a, b in itertools.pairwise(taus))


def test_poor_but_matched_score_holds(model, config):
    robot = rollout_params(model, RolloutParams(tau=1.5))
    noise = np.random.default_rng(1).normal(0, 25, robot.values.shape)
    noisy = AngleTrajectory(robot.time_s, robot.columns, robot.values + noise)
    sc = score_trial(robot, noisy, arm="right")
    p = propose(sc, RolloutParams(tau=1.5), model, config, arm="right",
                config=AdaptConfig(good_cost=0.05, amplitude_tol=10, timing_tol=10))
    assert p.phase == "hold"
    assert p.params == RolloutParams(tau=1.5)


def test_goal_moves_towards_where_the_subject_ended(model, config):
    robot = rollout_params(model, RolloutParams())
    sc = score_trial(robot, robot, arm="right")
    g = model.goal
    p = propose(sc, RolloutParams(), model, config, arm="right",
                subject_end={**g, "right_theta": g["right_theta"] + 30.0}, robot_end=dict(g))
    assert p.phase == "meet"
    # the goal moves at most max_goal_step_deg (20°) towards the subject's end pose
    assert p.params.goal == {"right_theta": pytest.approx(g["right_theta"] + 20.0)}


def test_proposal_round_trips(model, config):
    robot = rollout_params(model, RolloutParams())
    sc = score_trial(robot, _about_start(robot, 0.7), arm="right")
    p = propose(sc, RolloutParams(), model, config, arm="right", trial=3).with_id("3-1")
    from zeno_session.adapt import Proposal

    q = Proposal.from_dict(p.to_dict())
    assert (q.id, q.trial, q.status, q.phase, q.params, q.reasons) == \
        (p.id, p.trial, p.status, p.phase, p.params, p.reasons)


# -- the bundled wave on the real robot config: the 180°/s cap forces tau ≈ 2.6 ----------------
@pytest.fixture(scope="module")
def wave() -> DMP:
    return DMP.load("assets/gestures/wave/v001/model.json")


def test_ideal_is_the_fastest_safe_tau_of_the_demonstration(wave, config):
    from zeno_session.adapt import ideal_params

    ideal = ideal_params(wave, config)
    assert (ideal.amplitude, ideal.goal) == (1.0, {})
    # the wave's demonstration is faster than 180°/s: its ideal is slowed to the cap ...
    # (at the robot's control rate, which robot commands are rolled out at)
    demo = rollout_params(wave, RolloutParams(), rate_hz=config.bus.rate_hz)
    peak = max(float(np.max(np.abs(np.diff(np.clip(demo.column(c), config.joints[c].min_deg,
                                                       config.joints[c].max_deg)))
                                / np.diff(demo.time_s))) / config.joints[c].max_speed_dps
               for c in demo.columns)
    assert ideal.tau == pytest.approx(peak * 1.01, rel=1e-9)
    assert 2.0 < ideal.tau < 3.5
    # ... exactly the tau the first trial's rollout is stretched to, and it is safe there,
    # while 3 % faster is not
    _, used, _, refusals = safe_command(wave, RolloutParams(), config)
    assert refusals == [] and used.tau == pytest.approx(ideal.tau, rel=1e-9)
    assert check_params(wave, ideal, config)[0] == []
    assert any("max speed" in v for v in check_params(wave, RolloutParams(ideal.tau * 0.97),
                                                      config)[0])
    # a slow gesture's ideal is the demonstration's own pace
    assert ideal_params(_gesture(), config) == RolloutParams()


def test_subject_faster_than_the_speed_cap_is_not_slowed_down(wave, config):
    # the trainer imitating its own demonstration: 1/2.6 of the robot's capped duration
    _, used, _, _ = safe_command(wave, RolloutParams(), config)
    robot = rollout_params(wave, used)
    demo = rollout_params(wave, RolloutParams())
    sc = score_trial(robot, demo, arm="right")
    assert sc.timing["duration_ratio"] == pytest.approx(1 / used.tau, abs=0.05)
    p = propose(sc, used, wave, config, arm="right")
    assert p.status == "ok"
    assert p.params.tau == pytest.approx(used.tau)  # never slower than before, nor faster
    assert p.phase == "ideal"  # range matched at the (capped) ideal: nothing left to do
    assert "as fast as its speed limits allow" in p.reason
    assert check_params(wave, p.params, config)[0] == []


def test_good_scores_walk_back_to_the_capped_ideal_not_to_tau_1(wave, config):
    from zeno_session.adapt import ideal_params

    ideal = ideal_params(wave, config)
    current = RolloutParams(tau=5.0, amplitude=0.6,
                            goal={"right_alpha": wave.goal["right_alpha"] + 12.0})
    phases, statuses = [], []
    for _ in range(15):
        robot = rollout_params(wave, current)
        p = propose(score_trial(robot, robot, arm="right"), current, wave, config, arm="right")
        phases.append(p.phase)
        statuses.append(p.status)
        assert check_params(wave, p.params, config)[0] == []
        assert p.params.tau >= ideal.tau - 1e-9  # never asks for an unsafe pace
        current = p.params
        if p.phase == "ideal":
            break
    assert phases[0] == "step_back" and phases[-1] == "ideal"
    assert current == ideal  # exactly the trainer's ideal on this robot
    assert "clamped" not in statuses  # the target itself is safe: no clamping on the way


def test_unsafe_range_change_keeps_the_pace_change(model):
    # alpha may reach 90.5°: a slower subject with a 1.4x range gets the slower pace only
    tight = config_with(right_alpha={"max_deg": 90.5})
    sc = _bigger_and_slower(model, 1.4)
    p = propose(sc, RolloutParams(), model, tight, arm="right")
    assert p.status == "clamped"
    assert p.params.range_scale == {} and p.params.goal == {}
    assert p.params.tau == pytest.approx(min(1.5, sc.timing["duration_ratio"]), rel=1e-9)
    assert "Only the pace change is kept" in p.reason
    assert check_params(model, p.params, tight)[0] == []


def test_clamping_cuts_the_range_change_and_keeps_the_whole_pace_change(model):
    roomy = config_with(right_alpha={"max_deg": 110.0})
    sc = _bigger_and_slower(model, 1.4)
    p = propose(sc, RolloutParams(), model, roomy, arm="right")
    assert p.status == "clamped" and p.phase == "meet"
    # the pace change (documented rule, capped x1.5) is kept whole: it moves no position
    assert p.params.tau == pytest.approx(min(1.5, sc.timing["duration_ratio"]), rel=1e-9)
    assert 1.0 < p.params.range_scale["right_alpha"] < 1.4  # only the range change is cut
    assert "the pace change is kept" in p.reason
    assert check_params(model, p.params, roomy)[0] == []
    assert 105.0 < p.preview.column("right_alpha").max() <= 110.5


def test_a_faster_subject_never_makes_the_robot_slower(model):
    # faster and larger than the robot, on a robot whose alpha limit forbids the larger range
    # and whose alpha speed allows tau 1.9 at the current range (tau 2.66 at the larger
    # one): the range change goes, the pace goes as fast as allowed — never slower
    ideal = rollout_params(model, RolloutParams())
    peak = float(np.max(np.abs(np.diff(ideal.column("right_alpha"))) / np.diff(ideal.time_s)))
    tight = config_with(right_alpha={"max_deg": 90.5, "max_speed_dps": peak * 1.01 / 1.9})
    robot = rollout_params(model, RolloutParams(tau=2.0))
    assert check_params(model, RolloutParams(tau=2.0), tight)[0] == []
    big = _about_start(robot, 1.4)
    big_fast = _stretched(big, 0.7)
    sc = score_trial(robot, big_fast, arm="right", joints="all")
    p = propose(sc, RolloutParams(tau=2.0), model, tight, arm="right")
    assert p.status == "clamped" and p.params.range_scale == {} and p.params.goal == {}
    assert p.params.tau == pytest.approx(1.9, rel=1e-3)  # the fastest safe pace, < 2
    assert "the fastest the robot's speed limits allow" in p.reason
    assert check_params(model, p.params, tight)[0] == []
