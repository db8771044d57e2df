"""score.py's pieces at their edges (issue 18: mutants the scoring tests left alive): the
exact keys and defaults of the stored records, each refusal's message, the selection's and
the onset's defaults and boundaries, the duration ratio and the timing worked by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zeno_session.errors import InputError
from zeno_session.score import (
    JointScore,
    Score,
    ScoreParams,
    _prepared,
    auto_select,
    duration_ratio,
    fill_gaps,
    movement_onset,
    normalise,
    parse_joints,
    robot_variances,
    score_trial,
    select_by_variance,
    unwrapped_arm,
    weighted_score,
)
from zeno_session.trajectory import AngleTrajectory, arm_columns

RIGHT = arm_columns("right")
TIMING_KEYS = {"lag_s", "duration_ratio", "robot_onset_s", "robot_offset_s",
               "subject_onset_s", "subject_offset_s"}


def arm(t, beta, theta=None):
    """A right-arm trajectory moving beta (and theta; alpha and gamma still at 10 deg)."""
    t = np.asarray(t, float)
    beta = np.asarray(beta, float)
    theta = beta if theta is None else np.asarray(theta, float)
    vals = np.column_stack([np.full(t.size, 10.0), beta, np.full(t.size, 10.0), theta])
    return AngleTrajectory(t, RIGHT, vals)


# -- records ------------------------------------------------------------------------------------
def test_the_records_keys_and_defaults():
    js = JointScore(1.0, 0.5, 2.0, 1.1, 2.2, 2, 0.25, 3, True, 4.0, 16.0)
    assert js.to_dict() == {"dtw": 1.0, "dtw_per_step": 0.5, "range": 2.0,
                            "amplitude_ratio": 1.1, "subject_range": 2.2, "path_length": 2,
                            "missing": 0.25, "filled": 3, "selected": True, "robot_std": 4.0,
                            "robot_variance": 16.0}
    assert JointScore.from_dict(js.to_dict()) == js
    bare = JointScore.from_dict({"range": 2.0})
    assert (bare.missing, bare.filled, bare.selected) == (0.0, 0, False)
    assert isinstance(bare.missing, float) and isinstance(bare.filled, int)
    s = Score.from_dict({"joints": {}, "weighted": 1.0, "selected_joints": []})
    assert (s.timing, s.params) == ({}, {})


def test_score_params_round_trip_and_kwargs():
    p = ScoreParams()
    assert p.to_dict() == {"joints": ["beta", "theta"], "normalize": None, "window": None}
    assert ScoreParams.from_dict(p.to_dict()) == p
    assert ScoreParams.from_dict(None) == p
    assert p.kwargs() == {"joints": ("beta", "theta")}
    q = ScoreParams(joints="auto", normalize="zscore", window=3)
    assert q.to_dict() == {"joints": "auto", "normalize": "zscore", "window": 3}
    assert ScoreParams.from_dict(q.to_dict()) == q
    assert q.kwargs() == {"joints": "auto", "normalize": "zscore", "window": 3}


# -- refusals, word for word -----------------------------------------------------------------
def test_refusal_messages():
    with pytest.raises(ValueError, match=r"^arm must be one of right, left, not 'up'$"):
        parse_joints("up", "beta")
    with pytest.raises(ValueError, match=r"^no joints selected$"):
        parse_joints("right", " , ")
    with pytest.raises(ValueError, match=r"^unknown joint 'elbow' for the right arm; use alpha, "
                                         r"beta, gamma, theta \(or all, auto\)$"):
        parse_joints("right", "elbow")
    with pytest.raises(ValueError, match=r"^normalize must be one of robot, zscore, none, not "
                                         r"'x'$"):
        normalise(np.zeros(2), np.zeros(2), "x")
    with pytest.raises(ValueError, match=r"^the weights \(robot ranges\) of the selected joints "
                                         r"sum to 0$"):
        weighted_score({"a": 1.0}, {"a": 0.0})
    r = arm([0, 0.5, 1.0], [0, 10, 0])
    with pytest.raises(ValueError, match=r"^normalize must be one of robot, zscore, none, not "
                                         r"'x'$"):
        score_trial(r, r, normalize="x")
    with pytest.raises(TypeError, match=r"^unknown scorer option\(s\): bar, foo$"):
        score_trial(r, r, foo=1, bar=2)
    half = AngleTrajectory(r.time_s, RIGHT[:2], r.values[:, :2])
    with pytest.raises(InputError) as err:
        score_trial(half, r)
    assert (err.value.source, err.value.message) == (
        "robot", "has no right arm columns (missing right_gamma, right_theta)")
    with pytest.raises(InputError) as err:
        score_trial(r, half)
    assert err.value.source == "subject"


def test_too_short_to_score():
    # 2 samples 0.1 s apart: resampled at 30 Hz from 0 s -> 0, 1/30, 2/30, 3/30
    out = _prepared(arm([5.0, 5.1], [0, 1]), "x.csv", 30.0)
    assert len(out) == 4 and out.time_s[0] == 0.0
    # exactly 1/30 s: two samples after resampling, still scored
    assert len(_prepared(arm([0.0, 1 / 30], [0, 1]), "x.csv", 30.0)) == 2
    with pytest.raises(InputError) as err:
        _prepared(arm([0.0, 0.01], [0, 1]), "x.csv", 30.0)
    assert (err.value.source, err.value.message) == ("x.csv",
                                                     "too short to score at 30 Hz (0.010 s)")


# -- weights, selection, gaps, normalisation -----------------------------------------------------
def test_small_weights_still_weigh():
    """eq. (10) by hand with ranges below 1: (0.5 * 2 + 0.25 * 4) / 0.75."""
    assert weighted_score({"a": 2.0, "b": 4.0}, {"a": 0.5, "b": 0.25}) == pytest.approx(8 / 3)


def test_robot_variance_of_an_all_nan_joint_is_0():
    assert robot_variances({"a": np.array([np.nan, np.nan]), "b": np.array([1.0, 3.0])}) == {
        "a": 0.0, "b": 1.0}


def test_selection_defaults_and_boundaries():
    # rel_std 0.2: at least 0.04 x the largest; min_std 1 deg: at least 1 deg^2 (inclusive)
    v = {"a": 100.0, "b": 4.01, "c": 3.99, "d": 20.0}
    assert select_by_variance(v) == ["a", "b", "d"]
    assert select_by_variance({"a": 20.0, "b": 1.0, "c": 0.99}) == ["a", "b"]
    assert select_by_variance({"a": 20.0, "b": 4.0, "c": 3.9}, min_std_deg=2.0) == ["a", "b"]
    assert select_by_variance(v, keep=0) == ["a"]          # at least one joint
    # auto_select passes its own floor: std 2.1 deg kept at the default, not at 3 deg
    robot = {"a": np.array([0.0, 20.0]), "b": np.array([0.0, 4.2]), "c": np.array([0.0, 1.9])}
    assert auto_select(robot) == ["a", "b"]
    assert auto_select(robot, min_std_deg=3.0) == ["a"]
    assert auto_select(robot, rel_std=0.5) == ["a"]


def test_fill_gaps_from_the_second_sample_and_as_float():
    y, n = fill_gaps(np.array([0.0, np.nan, 2.0]), 1)
    assert y.tolist() == [0.0, 1.0, 2.0] and n == 1
    y, n = fill_gaps([1, 2, 3], 1)
    assert y.dtype == np.float64 and n == 0


def test_robot_normalisation_floors_the_std_at_1_deg():
    """robot [0, 1]: mean 0.5, std 0.5 -> floored to 1 deg by default."""
    r, s = normalise(np.array([0.0, 1.0]), np.array([2.0, 3.0]), "robot")
    assert r.tolist() == [-0.5, 0.5] and s.tolist() == [1.5, 2.5]


def test_a_subject_half_a_turn_away_is_shifted_to_the_robot():
    """Medians 180.4 deg apart: round(180.4 / 360) = 1 turn back (to -179.6 deg away)."""
    t = np.arange(5) / 30.0
    robot = arm(t, np.zeros(5))
    subject = arm(t, np.full(5, 180.4))
    out, jumps = unwrapped_arm(subject, RIGHT, "s", reference=robot)
    assert out.column("right_beta") == pytest.approx(np.full(5, 180.4 - 360.0))
    assert jumps == 0
    _, jumps = unwrapped_arm(robot, RIGHT, "r")
    assert jumps == 0


# -- movement onset (hand-made signals, dt = 0.1 s) ----------------------------------------------
T10 = np.arange(10) / 10.0
MAIN = np.array([0, 0, 0, 5, 0, 0, 10, 10, 10, 10], float)


def test_onset_defaults_on_a_hand_made_signal():
    """ref 0.2 s = 2 samples: start 0, end 10; hold 0.1 s = 1 sample; 10 % of the peak.

    From the start: |x - 0| >= 1 first at 0.3 s (held 1 sample). From the end: |x - 10|
    reversed is [0, 0, 0, 0, 10, 10, 5, 10, 10, 10]: first at reversed index 4 -> 0.5 s.
    """
    assert movement_onset(T10, MAIN) == (pytest.approx(0.3), pytest.approx(0.5))
    # two columns: each against its own start and end pose
    two = np.column_stack([MAIN, np.full(10, 50.0)])
    assert movement_onset(T10, two) == (pytest.approx(0.3), pytest.approx(0.5))
    # hold 0.2 s = 2 samples: the single sample at 0.3 s is not held; 0.6 s is
    assert movement_onset(T10, MAIN, hold_s=0.2)[0] == pytest.approx(0.6)


def test_onset_reference_window_and_threshold():
    x = np.array([0, 1, 0, 0, 10, 10, 10, 10, 10, 10], float)
    # default ref 2 samples: start 0.5, peak 9.5, threshold 0.95: 0.1 s is 0.5 away -> 0.4 s
    assert movement_onset(T10, x)[0] == pytest.approx(0.4)
    # ref 1 sample: start 0, peak 10, threshold 1: 0.1 s is exactly 1 away (>=) -> 0.1 s
    assert movement_onset(T10, x, ref_s=0.05)[0] == pytest.approx(0.1)


def test_onset_min_deg_is_inclusive_and_two_samples_suffice():
    x = np.array([0, 0, 0, 0, 2, 2, 2, 2, 2, 2], float)   # peak exactly 2 deg
    assert movement_onset(T10, x)[0] == pytest.approx(0.4)
    assert movement_onset(T10, x, min_deg=2.5) == (None, None)
    # two samples: start = end = 5 (ref 2 samples), both 5 away -> (0.0, 0.1)
    assert movement_onset([0.0, 0.1], [0.0, 10.0]) == (0.0, pytest.approx(0.1))


def test_no_offset_means_no_onset_either():
    """Start 0, end 1: 2.1 deg away from the start but only 1.1 from the end (< 2 deg)."""
    t = np.arange(6) / 10.0
    assert movement_onset(t, [0, 0, 2.1, 2.1, 1, 1]) == (None, None)


# -- duration ratio and timing -------------------------------------------------------------------
def test_duration_ratio_by_hand():
    t = np.arange(5) * 0.5                       # robot 0 .. 2 s
    ts = np.arange(5) * 1.0                      # subject 0 .. 4 s, twice as slow
    path = np.array([[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]])
    assert duration_ratio(path, t, ts, None, None) == 2.0
    assert duration_ratio(path, t, ts, 0.5, 1.5) == 2.0       # rows 1..3 -> 1..3 s / 1 s
    # an offset not after the onset: the whole span
    assert duration_ratio(path, t, ts, 1.0, 0.5) == 2.0
    assert duration_ratio(path, t, ts, 1.0, 1.0) == 2.0
    # a robot span of 0.5 s is a span
    assert duration_ratio(path[:2], t[:2], ts[:2], None, None) == 2.0
    assert duration_ratio(path[:1], t[:1], ts[:1], None, None) is None


def test_timing_keys_and_two_sample_trials():
    r = arm([0.0, 1 / 30], [0.0, 10.0])
    sc = score_trial(r, r)
    assert set(sc.timing) == TIMING_KEYS
    assert sc.timing["duration_ratio"] == pytest.approx(1.0)
    assert sc.params["unwrapped_jumps"] == {"robot": 0, "subject": 0}
    assert "robot_variance_deg2" not in sc.params
    assert "robot_variance_deg2" in score_trial(r, r, joints="auto").params
    # no row valid in all selected joints: every key still there, all None
    nan = arm(np.arange(20) / 30.0, np.r_[np.arange(10.0), np.full(10, np.nan)],
              np.r_[np.full(10, np.nan), np.arange(10.0)])
    sc = score_trial(nan, nan, max_missing=0.6, max_gap_s=0.0)
    assert sc.timing == dict.fromkeys(TIMING_KEYS)


def test_a_robot_without_onset_has_no_lag():
    """Robot beta/theta move 1.5 deg (below onset_min_deg 2): no robot onset, so no lag,
    while the subject's 20 deg movement has one."""
    t = np.arange(30) / 30.0
    ramp = np.clip((t - 0.3) * 5, 0, 1)
    sc = score_trial(arm(t, 1.5 * ramp), arm(t, 20 * ramp))
    assert sc.timing["robot_onset_s"] is None and sc.timing["lag_s"] is None
    assert sc.timing["subject_onset_s"] is not None


def test_the_onset_options_reach_the_timing():
    t = np.arange(60) / 30.0
    ramp = np.clip((t - 0.5) * 2, 0, 1)
    r = arm(t, 30 * ramp)
    late = score_trial(r, r, onset_frac=0.5)
    early = score_trial(r, r)
    # 10 % of the 30 deg rise is reached 0.05 s after 0.5 s, 50 % 0.25 s after
    assert early.timing["robot_onset_s"] == pytest.approx(0.5 + 0.05, abs=1 / 30)
    assert late.timing["robot_onset_s"] == pytest.approx(0.5 + 0.25, abs=1 / 30)
    assert not math.isclose(late.timing["robot_onset_s"], early.timing["robot_onset_s"])
    assert late.timing["subject_onset_s"] == late.timing["robot_onset_s"]   # both ways


def test_boundaries_of_the_relative_and_absolute_floors():
    assert select_by_variance({"a": 100.0, "b": 25.0}, rel_std=0.5) == ["a", "b"]   # >=
    # default floor 1 deg: std 1.5 deg kept (variance 2.25 >= 1; 0.04 x 6.25 = 0.25)
    assert auto_select({"a": np.array([0.0, 5.0]), "b": np.array([0.0, 3.0])}) == ["a", "b"]


def _trial_with_an_unscorable_joint():
    """30 samples at 30 Hz. Robot: beta and theta a 0..20 deg ramp, gamma alternating 10 and
    10.8 (range 0.8, population variance 0.16), alpha still. Subject: the same beta and theta,
    alpha all NaN, gamma alternating 11 and 12 for 10 samples then NaN (2/3 missing)."""
    t = np.arange(30) / 30.0
    ramp = np.linspace(0.0, 20.0, 30)
    g_robot = np.where(np.arange(30) % 2, 10.8, 10.0)
    g_subj = np.r_[np.where(np.arange(10) % 2, 12.0, 11.0), np.full(20, np.nan)]
    robot = AngleTrajectory(t, RIGHT, np.column_stack([np.full(30, 10.0), ramp, g_robot, ramp]))
    subject = AngleTrajectory(t, RIGHT, np.column_stack([np.full(30, np.nan), ramp, g_subj,
                                                         ramp]))
    return robot, subject, ramp


def test_a_joint_not_scored_is_still_described():
    robot, subject, ramp = _trial_with_an_unscorable_joint()
    sc = score_trial(robot, subject)
    g = sc.joints["right_gamma"]
    assert (g.dtw, g.dtw_per_step, g.path_length, g.selected, g.filled) == (None, None, None,
                                                                          False, 0)
    assert g.range == pytest.approx(0.8) and g.robot_variance == pytest.approx(0.16)
    assert g.subject_range == pytest.approx(1.0) and g.amplitude_ratio == pytest.approx(1.25)
    assert g.missing == pytest.approx(20 / 30)
    a = sc.joints["right_alpha"]
    assert (a.subject_range, a.amplitude_ratio, a.range, a.missing) == (None, None, 0.0, 1.0)
    # the scored joints (after gamma) carry every figure; here subject = robot
    for c in ("right_beta", "right_theta"):
        js = sc.joints[c]
        assert js.selected and js.dtw == 0.0 and js.path_length == 30
        assert js.subject_range == pytest.approx(20.0) and js.amplitude_ratio == 1.0
        assert js.robot_std == pytest.approx(np.std(ramp))
        assert js.robot_variance == pytest.approx(np.var(ramp))
    assert sc.params["weights"] == "W_j = max - min of the robot trajectory (thesis eq. 9-10)"
    assert sc.params["unwrap"] == ("±360° jumps removed per joint; subject shifted by whole "
                                   "turns to the robot's median")


def test_a_selected_joint_with_one_valid_sample_is_refused_by_name():
    robot, subject, _ = _trial_with_an_unscorable_joint()
    vals = subject.values.copy()
    vals[1:, 3] = np.nan                             # subject theta: one valid sample
    one = AngleTrajectory(subject.time_s, RIGHT, vals)
    with pytest.raises(InputError) as err:
        score_trial(robot, one, max_missing=1.0, subject_name="s.csv")
    assert (err.value.source, err.value.message) == (
        "s.csv", "right_theta: fewer than 2 valid samples; cannot score this joint")
    # the robot's theta with one valid sample: the robot's file is named; with two (and the
    # subject's one) the subject's is
    for keep, who in ((1, "r.csv"), (2, "s.csv")):
        rv = robot.values.copy()
        rv[keep:, 3] = np.nan
        with pytest.raises(InputError) as err:
            score_trial(AngleTrajectory(robot.time_s, RIGHT, rv), one if keep == 2 else subject,
                        max_missing=1.0, robot_name="r.csv", subject_name="s.csv")
        assert err.value.source == who
        assert err.value.message.startswith("right_theta: fewer than 2 valid samples")
    with pytest.raises(InputError) as err:
        score_trial(robot, AngleTrajectory([0.0], RIGHT, np.zeros((1, 4))))
    assert err.value.source == "subject"
    still = AngleTrajectory(robot.time_s, RIGHT, np.full((30, 4), 10.0))
    with pytest.raises(InputError) as err:
        score_trial(still, subject)
    assert err.value.message == ("the robot does not move in the selected joints (right_beta, "
                                 "right_theta): all ranges W_j are 0")


# -- options that must reach every step (issue 18: score.py's last six survivors) ------------
def test_auto_min_std_deg_reaches_the_auto_selection():
    """Robot beta std 30 deg, theta std 7.5 deg (0.25 x beta: above auto_rel_std 0.2), alpha
    and gamma still: the auto floor of 1 deg keeps both, a floor of 10 deg keeps beta only."""
    t = np.arange(90) / 30.0
    wave = np.sin(2 * np.pi * t / 3.0) * math.sqrt(2)      # std 1 over whole periods
    r = arm(t, 30 * wave, 7.5 * wave)
    assert score_trial(r, r, joints="auto").selected_joints == ["right_beta", "right_theta"]
    assert score_trial(r, r, joints="auto", auto_min_std_deg=10.0).selected_joints == [
        "right_beta"]
    assert score_trial(r, r, joints="auto", auto_min_std_deg=7.4).selected_joints == [
        "right_beta", "right_theta"]


def test_max_missing_is_inclusive_at_its_value():
    """A joint missing exactly `max_missing` of its samples is scored; one just above, not."""
    t = np.arange(30) / 30.0
    beta = 40 * np.clip(t - 0.2, 0, 0.5)
    r = arm(t, beta)
    holed = beta.copy()
    holed[12:18] = np.nan                                   # 6 of 30 samples
    s = arm(t, holed, beta)
    miss = score_trial(r, s, max_missing=1.0).joints["right_beta"].missing
    assert miss == pytest.approx(6 / 30, abs=1 / 30)       # resampled onto the same grid
    score_trial(r, s, max_missing=miss)                    # exactly at the limit: scored
    with pytest.raises(InputError, match="more than max_missing"):
        score_trial(r, s, max_missing=miss * (1 - 1e-9))


def _slow_subject():
    """Robot beta and theta rise 60 deg over samples 20..40 of 100; the subject's rise takes
    twice as long (20..60): the DTW path maps the robot's rise onto 40 subject samples."""
    t = np.arange(100) / 30.0
    i = np.arange(100)
    return arm(t, 60 * np.clip((i - 20) / 20, 0, 1)), arm(t, 60 * np.clip((i - 20) / 40, 0, 1))


def test_the_window_reaches_the_timing_path():
    """Window 0 on equal lengths allows only the diagonal, so each robot sample is matched to
    the subject sample at the same time and the duration ratio is exactly 1; without a
    window the subject's slower rise is found (ratio about 2)."""
    r, s = _slow_subject()
    assert score_trial(r, s, window=0).timing["duration_ratio"] == 1.0
    free = score_trial(r, s).timing["duration_ratio"]
    assert free == pytest.approx(2.0, abs=0.15)
    assert score_trial(r, s, window=5).timing["duration_ratio"] < free


def test_min_std_deg_reaches_the_timing_normalisation():
    """With min_std_deg far above every std, "robot" normalisation is (x - mean) / floor for
    both series of a joint: the same DTW path as no normalisation (a common shift and scale).
    All four joints scored: beta rises 60 deg and follows the slow subject, alpha, gamma and
    theta rise 3 deg at the robot's pace. Unnormalised, beta decides the path (ratio about
    2); normalised by each joint's own std (the default floor of 1 deg is below them), the
    three small joints weigh as much as beta each and the path keeps closer to the robot's
    pace."""
    t = np.arange(100) / 30.0
    i = np.arange(100)
    fast = np.clip((i - 20) / 20, 0, 1)
    slow = np.clip((i - 20) / 40, 0, 1)
    r = AngleTrajectory(t, RIGHT, np.column_stack([3 * fast, 60 * fast, 3 * fast, 3 * fast]))
    s = AngleTrajectory(t, RIGHT, np.column_stack([3 * fast, 60 * slow, 3 * fast, 3 * fast]))
    none = score_trial(r, s, joints="all", normalize="none").timing["duration_ratio"]
    floored = score_trial(r, s, joints="all", min_std_deg=1000.0).timing["duration_ratio"]
    default = score_trial(r, s, joints="all").timing["duration_ratio"]
    assert none == pytest.approx(2.0, abs=0.15)
    assert floored == pytest.approx(none, rel=1e-12)
    assert default < none - 0.2
