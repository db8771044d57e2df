"""Trial scores (SPEC §5): weighting formula, joint selection, normalisation, NaN policy, timing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers.trajectories import RATE, bump, bump_onset, trial

from zeno_session import __version__
from zeno_session.dtw import dtw_distance
from zeno_session.errors import InputError
from zeno_session.score import (
    DEFAULTS,
    JointScore,
    Score,
    auto_select,
    fill_gaps,
    joint_range,
    movement_onset,
    parse_joints,
    score_trial,
    select_by_variance,
    weighted_score,
)
from zeno_session.trajectory import AngleTrajectory, arm_columns

RIGHT = arm_columns("right")



# -- eq. (9)–(10) ------------------------------------------------------------------------------
def test_weighting_formula_worked_example():
    # W = (10, 20, 0, 30), D = (2, 4, 1, 3): A_w = (20 + 80 + 0 + 90) / 60
    d = {"a": 2.0, "b": 4.0, "g": 1.0, "t": 3.0}
    w = {"a": 10.0, "b": 20.0, "g": 0.0, "t": 30.0}
    assert weighted_score(d, w) == pytest.approx(190.0 / 60.0)
    # the thesis' beta + theta selection: (80 + 90) / 50
    assert weighted_score({"b": 4.0, "t": 3.0}, w) == pytest.approx(170.0 / 50.0)
    with pytest.raises(ValueError):
        weighted_score({"g": 1.0}, w)


def test_joint_range_is_max_minus_min_ignoring_nan():
    assert joint_range(np.array([3.0, -2.0, np.nan, 7.5])) == 9.5
    assert joint_range(np.array([np.nan])) == 0.0


def test_score_trial_weights_by_robot_range_and_equals_direct_dtw():
    robot = trial()
    subject = trial(t0=1.3, dur=2.4, total=4.5, amps=(50.0, 20.0, 3.0, 70.0))
    sc = score_trial(robot, subject, normalize="none", joints="all")
    ranges = {c: sc.joints[c].range for c in RIGHT}
    assert ranges == pytest.approx({"right_alpha": 60.0, "right_beta": 30.0,
                                    "right_gamma": 0.0, "right_theta": 80.0})
    for k, c in enumerate(RIGHT):  # same rate already: the per-joint DTW is the plain one
        assert sc.joints[c].dtw == pytest.approx(
            dtw_distance(robot.values[:, k], subject.values[:, k]), rel=1e-12)
        assert sc.joints[c].dtw_per_step == pytest.approx(
            sc.joints[c].dtw / sc.joints[c].path_length)
    expect = sum(ranges[c] * sc.joints[c].dtw for c in RIGHT) / sum(ranges.values())
    assert sc.weighted == pytest.approx(expect, rel=1e-12)
    assert sc.joints["right_alpha"].amplitude_ratio == pytest.approx(50.0 / 60.0)
    assert sc.joints["right_theta"].amplitude_ratio == pytest.approx(70.0 / 80.0)
    assert sc.joints["right_gamma"].amplitude_ratio is None  # robot range 0


def test_identical_trials_score_zero():
    robot = trial()
    sc = score_trial(robot, robot)
    assert sc.weighted == 0.0
    assert all(js.dtw == 0.0 for js in sc.joints.values())
    assert sc.timing["lag_s"] == pytest.approx(0.0)
    assert sc.timing["duration_ratio"] == pytest.approx(1.0)


def test_default_weighted_score_is_eq10_over_beta_and_theta_by_hand():
    # three samples at the scoring rate, degrees (normalize none); the DTW sums by hand:
    # beta  robot 0,10,0 vs 0,6,0:    diagonal path |0|+|4|+|0| = 4,        W = 10
    # theta robot 20,50,20 vs 20,40,30: D(3,3) = 0+10+10 = 20 (diagonal),   W = 30
    # alpha robot 0,40,0 vs 0,0,0:    every path crosses row 2 once: 40,   W = 40
    # gamma still (W = 0, D = 0)
    t = np.arange(3) / RATE
    robot = AngleTrajectory(t, RIGHT, np.array([[0, 0, 5, 20], [40, 10, 5, 50], [0, 0, 5, 20]],
                                               float))
    subject = AngleTrajectory(t, RIGHT, np.array([[0, 0, 5, 20], [0, 6, 5, 40], [0, 0, 5, 30]],
                                                 float))
    sc = score_trial(robot, subject, normalize="none")
    assert [sc.joints[c].dtw for c in RIGHT] == pytest.approx([40.0, 4.0, 0.0, 20.0])
    assert sc.selected_joints == ["right_beta", "right_theta"]
    assert sc.weighted == pytest.approx((10 * 4 + 30 * 20) / (10 + 30))  # 16.0
    assert sc.params["joints"] == ["beta", "theta"]
    assert sc.params["joints_used"] == ["right_beta", "right_theta"]
    every = score_trial(robot, subject, normalize="none", joints="all")
    assert every.weighted == pytest.approx((40 * 40 + 10 * 4 + 0 + 30 * 20) / 80)  # 28.0
    assert every.params["joints_used"] == list(RIGHT)


# -- joint selection ---------------------------------------------------------------------------
def test_explicit_selection_beta_theta():
    robot, subject = trial(), trial(t0=1.2, amps=(40.0, 20.0, 0.0, 60.0))
    sc = score_trial(robot, subject, joints=["beta", "theta"])
    assert sc.selected_joints == ["right_beta", "right_theta"]
    j = sc.joints
    expect = (30 * j["right_beta"].dtw + 80 * j["right_theta"].dtw) / 110
    assert sc.weighted == pytest.approx(expect, rel=1e-12)
    assert score_trial(robot, subject, joints="beta,theta").weighted == sc.weighted
    assert score_trial(robot, subject, joints=["right_beta", "right_theta"]).weighted == sc.weighted
    assert j["right_alpha"].dtw is not None and not j["right_alpha"].selected


def test_auto_selection_by_robot_variance():
    # alpha 60°, beta 30°, gamma 3° (std < 20 % of alpha's), theta still
    robot = trial(amps=(60.0, 30.0, 3.0, 0.0))
    sc = score_trial(robot, trial(t0=1.1), joints="auto")
    assert sc.selected_joints == ["right_alpha", "right_beta"]
    assert sc.params["joints"] == "auto"
    std = {"a": 10.0, "b": 1.9, "c": 0.5}
    assert auto_select({k: np.array([0.0, 2 * v]) for k, v in std.items()}, 0.2, 1.0) == ["a"]


def test_auto_selection_uses_the_robot_variance_not_the_outcome():
    # a square wave of amplitude A about its mean has population variance A² exactly:
    # robot alpha ±20 (400 deg²), beta ±3 (9), gamma ±0.5 (0.25), theta ±10 (100)
    n = 60
    sq = np.where(np.arange(n) % 20 < 10, 1.0, -1.0)
    amps = np.array([20.0, 3.0, 0.5, 10.0])
    robot = AngleTrajectory(np.arange(n) / RATE, RIGHT, sq[:, None] * amps[None, :] + 30.0)
    # the subject copies alpha and theta and gets beta and gamma wildly wrong: the DTW
    # outcome is largest on beta/gamma, which must not matter for the selection
    wrong = sq[:, None] * np.array([20.0, 60.0, 50.0, 10.0])[None, :] + 30.0
    subject = AngleTrajectory(robot.time_s, RIGHT, wrong)
    sc = score_trial(robot, subject, joints="auto")
    var = sc.params["robot_variance_deg2"]
    assert [var[c] for c in RIGHT] == pytest.approx([400.0, 9.0, 0.25, 100.0])
    # beta: 9 >= 0.04 * 400 = 16? no; theta: 100 >= 16 and >= 1: yes
    assert sc.selected_joints == ["right_alpha", "right_theta"]
    assert sc.weighted == pytest.approx(
        (40 * sc.joints["right_alpha"].dtw + 20 * sc.joints["right_theta"].dtw) / 60)
    assert select_by_variance({c: var[c] for c in RIGHT}, keep=3) == \
        ["right_alpha", "right_beta", "right_theta"]
    # nothing moves: the most-varying joint is kept so a score still exists
    assert auto_select({"a": np.zeros(5), "b": np.array([0, 0.1, 0, 0, 0])}) == ["b"]


def test_parse_joints():
    assert parse_joints("left", "theta,beta") == ["left_theta", "left_beta"]
    assert parse_joints("right", "all") == "all"


@pytest.mark.parametrize(("arm", "bad"), [("right", "elbow"), ("right", "left_beta"),
                                          ("right", ""), ("middle", "all")])
def test_parse_joints_refuses(arm, bad):
    with pytest.raises(ValueError):
        parse_joints(arm, bad)


def test_left_arm_and_missing_arm():
    robot = trial(arm="left")
    sc = score_trial(robot, trial(arm="left", t0=1.2), arm="left")
    assert list(sc.joints) == list(arm_columns("left"))
    with pytest.raises(InputError, match=r"robot\.csv: has no right arm"):
        score_trial(robot, robot, arm="right", robot_name="robot.csv")
    with pytest.raises(InputError, match=r"subject\.csv: has no right arm .*missing right_alpha"):
        score_trial(trial(), robot, arm="right", subject_name="subject.csv")


# -- normalisation -----------------------------------------------------------------------------
def test_normalisations_and_their_relations():
    robot = trial(amps=(60.0, 30.0, 20.0, 80.0))
    half = AngleTrajectory(robot.time_s, RIGHT, robot.values * 0.5)  # an amplitude deficit
    z = score_trial(robot, half, normalize="zscore")
    r = score_trial(robot, half, normalize="robot")
    n = score_trial(robot, half, normalize="none")
    for k, c in enumerate(RIGHT):
        assert z.joints[c].dtw == pytest.approx(0.0, abs=1e-9)  # z-scoring hides the deficit
        assert r.joints[c].dtw > 1.0                                # robot scaling keeps it
        sd = np.std(robot.values[:, k])
        # DTW is translation invariant and scales linearly: none = sd × robot-normalised
        assert n.joints[c].dtw == pytest.approx(sd * r.joints[c].dtw, rel=1e-9)
        assert r.joints[c].amplitude_ratio == pytest.approx(0.5)
    with pytest.raises(ValueError, match="normalize"):
        score_trial(robot, half, normalize="minmax")


def test_still_robot_joint_does_not_blow_up():
    # gamma constant in the robot: its std is floored at min_std_deg, not divided by ~0
    robot = trial(amps=(60.0, 30.0, 0.0, 80.0))
    subject = trial(t0=1.2)
    subject.values[:, 2] += np.random.default_rng(0).normal(0, 0.5, len(subject))
    sc = score_trial(robot, subject)
    assert math.isfinite(sc.joints["right_gamma"].dtw) and sc.joints["right_gamma"].dtw < 1e3
    # floor exactly 1°: (x - mean) / 1 is a shift of the degrees, which DTW does not see
    degrees = score_trial(robot, subject, normalize="none").joints["right_gamma"].dtw
    assert sc.joints["right_gamma"].dtw == pytest.approx(degrees, rel=1e-9)
    halved = score_trial(robot, subject, min_std_deg=2.0).joints["right_gamma"].dtw
    assert halved == pytest.approx(degrees / 2.0, rel=1e-9)


def test_robot_that_moves_nothing_is_refused():
    still = trial(amps=(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="does not move"):
        score_trial(still, trial(), robot_name="r.csv")


# -- rates, lengths ----------------------------------------------------------------------------
def test_different_rates_are_resampled_to_one():
    robot = trial(rate=100.0)
    subject = trial(rate=30.0)
    sc = score_trial(robot, subject)
    assert sc.params["rate_hz"] == 30.0
    # the same motion sampled at two rates: almost nothing left after resampling
    assert all(js.dtw_per_step < 0.01 for js in sc.joints.values())
    # a different common rate changes the sums (why the rate is a recorded parameter)
    sc60 = score_trial(trial(), trial(t0=1.2), rate_hz=60.0)
    sc30 = score_trial(trial(), trial(t0=1.2))
    assert sc60.params["rate_hz"] == 60.0 and sc60.weighted != sc30.weighted


def test_too_short_input():
    one = AngleTrajectory(np.array([0.0]), RIGHT, np.zeros((1, 4)))
    with pytest.raises(InputError, match="at least 2 samples"):
        score_trial(one, trial(), robot_name="r.csv")


# -- missing samples ---------------------------------------------------------------------------
def test_fill_gaps_fills_only_short_interior_runs():
    x = np.array([np.nan, 1.0, np.nan, 3.0, np.nan, np.nan, np.nan, 7.0, np.nan])
    y, n = fill_gaps(x, 2)
    np.testing.assert_allclose(y[:4], [np.nan, 1.0, 2.0, 3.0])
    assert np.isnan(y[4:7]).all() and np.isnan(y[-1]) and n == 1
    y3, n3 = fill_gaps(x, 3)
    np.testing.assert_allclose(y3[3:8], [3.0, 4.0, 5.0, 6.0, 7.0])
    assert n3 == 4


def test_short_gap_is_filled_and_scored():
    robot = trial()
    subject = trial(t0=1.2)
    clean = score_trial(robot, subject)
    subject.values[50:55, 0] = np.nan  # 5 samples = 0.17 s < 0.3 s
    sc = score_trial(robot, subject)
    js = sc.joints["right_alpha"]
    assert js.filled == 5 and js.missing == pytest.approx(5 / len(subject))
    assert math.isfinite(sc.weighted)
    # a linear fill over 0.17 s of a smooth curve changes the score only slightly
    assert abs(js.dtw - clean.joints["right_alpha"].dtw) < 0.05


def test_long_gap_is_dropped_then_too_much_missing_is_refused():
    robot, subject = trial(), trial(t0=1.2)
    subject.values[10:25, 3] = np.nan  # 0.5 s: not filled, dropped (12.5 % missing)
    sc = score_trial(robot, subject)
    assert sc.joints["right_theta"].filled == 0
    assert sc.joints["right_theta"].path_length < score_trial(robot, trial(t0=1.2)) \
        .joints["right_theta"].path_length
    assert math.isfinite(sc.weighted)
    subject.values[10:60, 3] = np.nan  # 42 % missing
    with pytest.raises(InputError, match=r"subj.csv: right_theta: 42% of the samples are missing"):
        score_trial(robot, subject, subject_name="subj.csv")
    # not selected: reported as unscored (None), the selected joints still score
    sc2 = score_trial(robot, subject, joints="alpha,beta")
    assert sc2.joints["right_theta"].dtw is None and math.isfinite(sc2.weighted)
    json.dumps(sc2.to_dict(), allow_nan=False)  # never a NaN in the document


def test_timing_undefined_when_no_row_is_valid_in_all_selected_joints():
    robot, subject = trial(), trial(t0=1.2)
    half = len(subject) // 2
    subject.values[:half, 0] = np.nan   # alpha lost in the first half
    subject.values[half:, 1] = np.nan   # beta lost in the second half
    sc = score_trial(robot, subject, joints="alpha,beta", max_missing=0.6)
    assert math.isfinite(sc.weighted)
    assert sc.timing["lag_s"] is None and sc.timing["duration_ratio"] is None


# -- timing ------------------------------------------------------------------------------------
def test_movement_onset_against_analytic_crossing_and_spikes():
    t = np.arange(0.0, 4.0, 1 / 30)
    x = bump(t, 1.0, 2.0, 50.0)[:, None]
    on, off = movement_onset(t, x)
    assert on == pytest.approx(bump_onset(1.0, 2.0), abs=1 / 30)
    assert off == pytest.approx(3.0 - (bump_onset(1.0, 2.0) - 1.0), abs=1 / 30)
    spiky = x.copy()
    spiky[10, 0] = 40.0  # one-sample glitch at 0.33 s is not an onset
    assert movement_onset(t, spiky)[0] == pytest.approx(on)
    assert movement_onset(t, np.full((len(t), 1), 3.0)) == (None, None)


@pytest.mark.parametrize("lag", [0.4, 0.5, 1.0])
def test_known_lag(lag):
    robot = trial(t0=1.0, total=4.0)
    subject = trial(t0=1.0 + lag, total=4.0 + lag)
    sc = score_trial(robot, subject)
    assert sc.timing["lag_s"] == pytest.approx(lag, abs=1.01 / RATE)
    assert sc.timing["duration_ratio"] == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize("stretch", [0.75, 1.5, 2.0])
def test_known_stretch(stretch):
    robot = trial(t0=1.0, dur=2.0, total=4.0)
    subject = trial(t0=1.0, dur=2.0 * stretch, total=2.0 + 2.0 * stretch)
    sc = score_trial(robot, subject)
    assert sc.timing["duration_ratio"] == pytest.approx(stretch, rel=0.05)
    expect_lag = bump_onset(1.0, 2.0 * stretch) - bump_onset(1.0, 2.0)
    assert sc.timing["lag_s"] == pytest.approx(expect_lag, abs=1.01 / RATE)


# -- the stored record -------------------------------------------------------------------------
def test_to_dict_is_the_spec_document_and_round_trips():
    sc = score_trial(trial(), trial(t0=1.2, dur=2.5, total=4.5), joints="auto", window=10)
    doc = json.loads(json.dumps(sc.to_dict(), allow_nan=False))
    assert set(doc) >= {"joints", "weighted", "selected_joints", "timing", "params"}
    for col in RIGHT:
        assert set(doc["joints"][col]) >= {"dtw", "dtw_per_step", "range", "amplitude_ratio"}
    assert set(doc["timing"]) >= {"lag_s", "duration_ratio"}
    p = doc["params"]
    assert p["version"] == __version__ and p["window"] == 10 and p["normalize"] == "robot"
    assert set(DEFAULTS) <= set(p) and p["arm"] == "right" and "eq. (7)" in p["dtw"]
    back = Score.from_dict(doc)
    assert back == sc
    assert isinstance(back.joints["right_alpha"], JointScore)


def test_window_is_applied_and_recorded():
    robot, subject = trial(), trial(t0=1.6)
    free = score_trial(robot, subject)
    tight = score_trial(robot, subject, window=2)
    assert tight.params["window"] == 2
    assert tight.joints["right_alpha"].dtw > free.joints["right_alpha"].dtw
    with pytest.raises(ValueError, match="window"):
        score_trial(robot, subject, window=-1)
    np_window = score_trial(robot, subject, window=np.int64(2))
    assert type(np_window.params["window"]) is int  # JSON-ready
    assert np_window.weighted == tight.weighted


@pytest.mark.parametrize("bad", [2.0, True, "2"], ids=repr)
def test_a_window_that_is_not_an_int_is_refused_up_front(bad):
    # the DTW module's own window rule, checked before any work
    with pytest.raises(ValueError, match="window must be None or an int"):
        score_trial(trial(), trial(t0=1.6), window=bad)


def test_unknown_option_is_an_error():
    with pytest.raises(TypeError, match="rate"):
        score_trial(trial(), trial(), rate=20)


# -- real recordings ---------------------------------------------------------------------------
@pytest.mark.shared_data
def test_real_recording_against_itself_and_its_slowed_copy(shared_data):
    from zeno_session.capture import angles_from_source

    _, robot = angles_from_source(shared_data / "msr-action3d" / "a01_s01_e01_skeleton3D.txt",
                                  side="right")
    same = score_trial(robot, robot)
    assert same.weighted == 0.0 and same.timing["lag_s"] == 0.0
    # the same movement played 1.5× slower: the shape score stays small, the ratio shows it
    slow = AngleTrajectory(robot.time_s * 1.5, robot.columns, robot.values)
    sc = score_trial(robot, slow)
    assert sc.timing["duration_ratio"] == pytest.approx(1.5, rel=0.1)
    other_subject = angles_from_source(
        shared_data / "msr-action3d" / "a01_s03_e01_skeleton3D.txt", side="right")[1]
    sc_other = score_trial(robot, other_subject)
    assert sc.weighted < sc_other.weighted
    json.dumps(sc_other.to_dict(), allow_nan=False)


def test_overhead_wrap_of_alpha_is_not_scored_as_a_full_turn():
    """alpha wraps at ±180° with the arm overhead (SPEC §3); the score must see the same pose."""
    from zeno_session.trajectory import AngleTrajectory, arm_columns

    t = np.linspace(0.0, 3.0, 91)
    true_alpha = 170.0 + 20.0 * np.sin(2 * np.pi * t)          # crosses 180° back and forth
    wrapped = (true_alpha + 180.0) % 360.0 - 180.0               # what atan2 reports
    other = np.stack([30 * np.sin(t), 10 + 0 * t, 40 * np.cos(t)], axis=1)
    cols = arm_columns("right")
    robot = AngleTrajectory(t, cols, np.column_stack([true_alpha, other]))
    subject = AngleTrajectory(t, cols, np.column_stack([wrapped, other]))
    s = score_trial(robot, subject)
    assert s.joints["right_alpha"].dtw == pytest.approx(0.0, abs=1e-6)
    assert s.joints["right_alpha"].amplitude_ratio == pytest.approx(1.0, abs=1e-6)
    assert s.weighted == pytest.approx(0.0, abs=1e-6)
    assert s.params["unwrapped_jumps"]["subject"] > 0
    # a subject recorded one whole turn away is the same pose
    shifted = AngleTrajectory(t, cols, np.column_stack([true_alpha - 360.0, other]))
    assert score_trial(robot, shifted).joints["right_alpha"].dtw == pytest.approx(0.0, abs=1e-6)
