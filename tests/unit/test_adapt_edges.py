"""adapt.py and rollout_params.py at their edges (issue 18: mutants test_adapt.py left alive).

The records' keys and defaults, each refusal and reason word for word, the thresholds at
their boundaries (inclusive where docs/session.md says "within" / "at most"), the step back
and the clamping worked by hand, and the limit checks against trajectories made by hand.
Scores are `Score` records built by hand (so a ratio is exactly the value the rule reads);
models are small DMPs fitted here. Each expected number is derived in the test from the
documented rule (docs/session.md "Adaptation", SPEC §6–§7) or by hand.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
from helpers.robot import config_with

from zeno_session.adapt import (
    OWN_RULES,
    AdaptConfig,
    Proposal,
    _blend,
    _near_ideal,
    _range_check,
    _range_moves,
    _settled,
    fastest_tau,
    ideal_params,
    propose,
    score_metrics,
    stretch_for_speed,
)
from zeno_session.dmp import DMP
from zeno_session.rollout_params import (
    RolloutParams,
    _control_rate,
    _excess,
    check_params,
    ideal_rollout,
    rollout_params,
    safe_command,
)
from zeno_session.score import JointScore, Score
from zeno_session.trajectory import AngleTrajectory, arm_columns

COLS = arm_columns("right")
ALPHA, BETA, GAMMA, THETA = COLS
RATE = 50.0  # [bus] rate_hz of assets/zeno.toml


def gesture(T: float = 4.0, n: int = 121, amp: float = 90.0) -> DMP:
    """A right-arm bump (start = goal on every joint) whose peak falls between samples."""
    t = np.linspace(0.0, T, n)
    b = np.sin(np.pi * (t / T) ** 1.3) ** 2
    return DMP.fit(AngleTrajectory(t, COLS, np.column_stack(
        [amp * b, 10 + amp / 3 * b, amp / 9 * b, 20 + amp * 4 / 9 * b])))


def travel() -> DMP:
    """Beta travels 10° → 40° (start != goal) with a bump; theta a 20 → 60 → 20 bump."""
    t = np.arange(121) / 30.0
    u = t / t[-1]
    b = np.sin(np.pi * u) ** 2
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    return DMP.fit(AngleTrajectory(t, COLS, np.column_stack(
        [5 * b, 10 + 30 * mj + 10 * b, 2 * b, 20 + 40 * b])))


@pytest.fixture(scope="module")
def model() -> DMP:
    return gesture()


@pytest.fixture(scope="module")
def cfg() -> object:
    return config_with()


def peak_speed(traj: AngleTrajectory, col: str) -> float:
    """The largest |Δangle / Δt| of one column, by finite differences (independent of
    robot.limits)."""
    return float(np.max(np.abs(np.diff(traj.column(col))) / np.diff(traj.time_s)))


def ptp(traj: AngleTrajectory, col: str) -> float:
    return float(np.ptp(traj.column(col)))


# =================================== rollout_params.py =======================================
def test_rollout_params_records_keys_defaults_and_types():
    p = RolloutParams(tau=2.5, amplitude=0.75, goal={THETA: 30}, range_scale={BETA: 0.5})
    d = p.to_dict()
    assert d == {"tau": 2.5, "amplitude": 0.75, "goal": {THETA: 30.0},
                 "range_scale": {BETA: 0.5}}
    assert type(d["goal"][THETA]) is float
    assert RolloutParams.from_dict(d) == p
    assert RolloutParams.from_dict({}) == RolloutParams() == RolloutParams.from_dict(None)
    assert RolloutParams.from_dict({"goal": None, "range_scale": None}) == RolloutParams()
    q = RolloutParams.from_dict({"tau": "2", "amplitude": 0.5, "goal": {7: "3"},
                                 "range_scale": {8: "0.25"}})
    assert (q.tau, q.amplitude, q.goal, q.range_scale) == (2.0, 0.5, {"7": 3.0}, {"8": 0.25})
    assert RolloutParams.from_dict({"amplitude": 0.5}) == RolloutParams(1.0, 0.5)
    assert RolloutParams.from_dict({"tau": 3.0}) == RolloutParams(3.0, 1.0)


def test_rollout_params_is_the_dmp_rollout_with_every_parameter(model):
    # the same call made on the DMP directly (SPEC §4 parameters), at the control rate;
    # goal / range entries for joints the gesture does not have are left out
    want = model.rollout(tau=2.0, amplitude=0.5, goal={THETA: 35.0}, dt=1.0 / RATE,
                         range_scale={BETA: 0.5})
    got = rollout_params(model, RolloutParams(2.0, 0.5, {THETA: 35.0, "left_alpha": 3.0},
                                              {BETA: 0.5, "left_beta": 2.0}), rate_hz=RATE)
    np.testing.assert_array_equal(got.values, want.trajectory.values)
    np.testing.assert_array_equal(got.time_s, want.trajectory.time_s)
    assert np.allclose(np.diff(got.time_s), 1.0 / RATE)  # the control rate, whatever tau
    assert want.settled_s is not None and got.meta["settled_s"] == want.settled_s
    # no rate: the demonstration's step times tau (0.1 s at 30 Hz, tau 3)
    slow = rollout_params(model, RolloutParams(tau=3.0))
    assert np.allclose(np.diff(slow.time_s), 3.0 * model.dt)


def test_control_rate_of_a_config_without_a_bus():
    assert _control_rate(None) is None
    assert _control_rate(SimpleNamespace()) is None
    assert _control_rate(config_with()) == RATE


def test_parameter_refusals_word_for_word(model, cfg):
    bad = RolloutParams(tau=-1.0, amplitude=math.nan, goal={THETA: math.inf},
                        range_scale={BETA: -0.5})
    expected = ["tau -1.0 is not a positive number", "amplitude nan is not a number",
                f"goal {THETA} = inf is not a number",
                f"range scale {BETA} = -0.5 is not a number >= 0"]
    assert check_params(model, bad, cfg) == (expected, None)
    cmd, used, notes, refusals = safe_command(model, bad, cfg)
    assert (refusals, used, notes) == (expected, bad, [])
    assert (len(cmd), cmd.columns, cmd.values.shape, cmd.time_s.shape) == (0, (), (0, 0), (0,))
    assert check_params(model, RolloutParams(tau=0.0), cfg)[0] == [
        "tau 0.0 is not a positive number"]
    assert check_params(model, RolloutParams(tau=math.inf), cfg)[0] == [
        "tau inf is not a positive number"]
    # a range scale of 0 is allowed: the joint stays at its start
    v, traj = check_params(model, RolloutParams(range_scale={BETA: 0.0}), cfg)
    assert v == [] and ptp(traj, BETA) == pytest.approx(0.0, abs=1e-9)
    # goals or ranges for joints the gesture does not have, named
    assert check_params(model, RolloutParams(goal={"left_alpha": 1.0},
                                             range_scale={"left_beta": 1.0}), cfg) == (
        ["goal or range for left_alpha, left_beta: not a joint of this gesture"], None)


def test_excess_by_hand():
    cfg = config_with()  # alpha -45..180, beta -10..120, theta 0..135
    traj = AngleTrajectory(np.arange(3.0), ("torso_x", ALPHA, BETA, THETA),
                           np.array([[0.0, 0.0, -12.5, 10.0],
                                     [500.0, 183.0, 0.0, math.nan],
                                     [0.0, 10.0, 5.0, 20.0]]))
    # a column the robot does not have is skipped; NaN ignored; within = 0
    assert _excess(traj, cfg) == {ALPHA: 3.0, BETA: 2.5, THETA: 0.0}


def test_check_params_samples_at_the_control_rate(model, cfg):
    _, traj = check_params(model, RolloutParams(tau=2.0), cfg)
    assert np.allclose(np.diff(traj.time_s), 1.0 / RATE)


def test_a_limit_is_counted_beyond_the_demonstrated_gestures_own_excursion(model):
    ideal = rollout_params(model, RolloutParams())
    top = float(ideal.column(ALPHA).max())
    # the demonstrated gesture itself goes 2° past alpha's limit: at its ideal params that
    # is no violation (the player clamps it on every trial) ...
    cfg = config_with(right_alpha={"max_deg": top - 2.0})
    assert check_params(model, RolloutParams(), cfg)[0] == []
    # ... with reference=None any excursion counts, with the limit's own words
    v, _ = check_params(model, RolloutParams(), cfg, reference=None)
    assert len(v) == 1 and v[0].startswith(f"{ALPHA}: ") and v[0].endswith(
        f"is above the limit {top - 2.0:g}°")
    # a range 10 % larger goes ~9° further out: counted, and the words say how far the
    # demonstrated gesture already goes (2.0°)
    v, _ = check_params(model, RolloutParams(range_scale={ALPHA: 1.1}), cfg)
    assert len(v) == 1 and v[0].endswith("(the demonstrated gesture goes 2.0° past it)")
    # the reference's own excursion below 1° is said too (0.6°)
    cfg6 = config_with(right_alpha={"max_deg": top - 0.6})
    v, _ = check_params(model, RolloutParams(range_scale={ALPHA: 1.1}), cfg6)
    assert len(v) == 1 and v[0].endswith("(the demonstrated gesture goes 0.6° past it)")


def test_the_position_tolerance_and_every_problem_after_the_first(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)  # as check_params rolls out
    top = float(ideal.column(ALPHA).max())
    th_top = float(ideal.column(THETA).max())
    # alpha 0.3° past its limit (within tol_deg 0.5), theta 5° past: only theta counts
    cfg = config_with(right_alpha={"max_deg": top - 0.3}, right_theta={"max_deg": th_top - 5.0})
    v, _ = check_params(model, RolloutParams(), cfg, reference=None)
    assert len(v) == 1 and v[0].startswith(f"{THETA}: ") and "above the limit" in v[0]
    # exactly at the tolerance: still within (inclusive)
    exact = top - (top - 0.3)  # the excess as _excess computes it: max - max_deg
    assert check_params(model, RolloutParams(), config_with(right_alpha={"max_deg": top - 0.3}),
                        reference=None, tol_deg=exact)[0] == []
    # a reference without the joint: its excursion counts as 0 (1° > 0.5° is counted)
    ref = ideal.select([BETA])
    v, _ = check_params(model, RolloutParams(), config_with(right_alpha={"max_deg": top - 1.0}),
                        reference=ref)
    assert len(v) == 1 and v[0].startswith(f"{ALPHA}: ") and v[0].endswith(
        f"is above the limit {top - 1.0:g}°")


def test_a_reference_excursion_and_a_speed_problem_are_both_listed(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    top = float(ideal.column(ALPHA).max())
    cfg = config_with(right_alpha={"max_deg": top - 2.0},
                right_theta={"max_speed_dps": peak_speed(ideal, THETA) / 2})
    v, _ = check_params(model, RolloutParams(range_scale={ALPHA: 1.1}), cfg)
    assert len(v) == 2
    assert v[0].startswith(f"{ALPHA}: ") and "demonstrated gesture goes 2.0°" in v[0]
    assert v[1].startswith(f"{THETA}: ") and "exceeds its max speed" in v[1]


def test_ideal_rollout_is_cached_on_the_model():
    m = gesture()
    first = ideal_rollout(m)
    assert m._cache["adapt_ideal"] is first and ideal_rollout(m) is first
    np.testing.assert_array_equal(first.values, rollout_params(m, RolloutParams()).values)
    bare = SimpleNamespace(columns=m.columns, rollout=m.rollout)  # a model without a cache
    np.testing.assert_array_equal(ideal_rollout(bare).values, first.values)


def test_fastest_tau_ignores_the_params_own_tau(model):
    demo = rollout_params(model, RolloutParams(), rate_hz=RATE)
    cfg = config_with(right_alpha={"max_speed_dps": peak_speed(demo, ALPHA) / 2})
    # peak speed at tau 1 / max speed x 1.01 (docs/session.md), whatever tau is passed
    assert fastest_tau(model, RolloutParams(tau=3.0), cfg) == pytest.approx(2.0 * 1.01,
                                                                            rel=1e-9)


def test_stretch_for_speed(model):
    demo = rollout_params(model, RolloutParams(), rate_hz=RATE)
    v_peak = peak_speed(demo, ALPHA)
    cfg = config_with(right_alpha={"max_speed_dps": v_peak / 1.5})
    # one correction: tau x (peak / max) x margin
    s = stretch_for_speed(model, RolloutParams(), cfg)
    assert s == RolloutParams(tau=pytest.approx(1.5 * 1.01, rel=1e-9))
    assert check_params(model, s, cfg)[0] == []
    assert stretch_for_speed(model, RolloutParams(tau=2.0), cfg) == RolloutParams(tau=2.0)
    # a position limit is not fixed by time: None; nor bad params
    assert stretch_for_speed(model, RolloutParams(range_scale={ALPHA: 2.5}), cfg) is None
    assert stretch_for_speed(model, RolloutParams(tau=-1.0), cfg) is None
    # at a fixed control rate the sampled peak scales by 1/tau only nearly: without a
    # margin this case takes a second correction (found by search), which must be made
    cfg2 = config_with(right_alpha={"max_speed_dps": v_peak / 1.1492})
    s2 = stretch_for_speed(model, RolloutParams(), cfg2, margin=1.0)
    assert s2 is not None and s2.tau > 1.1492 * (1 - 1e-3)
    assert check_params(model, s2, cfg2)[0] == []


def test_safe_command_clamps_positions_and_notes_them(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    top = float(ideal.column(ALPHA).max())
    lo_th = float(ideal.column(THETA).min())
    cfg = config_with(right_alpha={"max_deg": top - 2.0},
                right_theta={"min_deg": lo_th + 1.0, "rest_deg": lo_th + 1.0})
    cmd, used, notes, refusals = safe_command(model, RolloutParams(), cfg)
    assert refusals == [] and used == RolloutParams()
    assert cmd.column(ALPHA).max() == top - 2.0  # clamped to the limit, both sides
    assert cmd.column(THETA).min() == lo_th + 1.0
    assert len(notes) == 2 and notes[0].startswith(f"clamped to the joint limit: {ALPHA}: ")
    assert notes[1].startswith(f"clamped to the joint limit: {THETA}: ")
    assert notes[1].endswith(f"is below the limit {lo_th + 1.0:g}°")
    assert cmd.meta["limit_notes"] == notes and cmd.meta["settled_s"] == ideal.meta["settled_s"]


def test_safe_command_stretches_for_speed_and_says_so(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    top = float(ideal.column(ALPHA).max())
    cfg = config_with(right_alpha={"max_deg": top - 2.0,
                             "max_speed_dps": peak_speed(ideal, ALPHA) / 1.5},
                right_theta={"max_speed_dps": peak_speed(ideal, THETA) / 1.25})
    _, _, _, raw_refusals = safe_command(model, RolloutParams(), cfg, time_stretch=False)
    assert len(raw_refusals) == 2 and all("exceeds its max speed" in r for r in raw_refusals)
    cmd, used, notes, refusals = safe_command(model, RolloutParams(), cfg)
    assert refusals == []
    assert used.tau == pytest.approx(1.5 * 1.01, rel=1e-3)
    assert np.allclose(np.diff(cmd.time_s), 1.0 / RATE)  # rolled out again at the rate
    for c in (ALPHA, THETA):
        assert peak_speed(cmd, c) <= cfg.joints[c].max_speed_dps * (1 + 1e-9)
    assert notes[0] == (f"tau 1.000 → {used.tau:.3f} (×{used.tau:.2f}) so every joint stays "
                        f"within its max speed: {'; '.join(raw_refusals)}")
    assert len(notes) == 2 and notes[1].startswith(f"clamped to the joint limit: {ALPHA}: ")
    assert cmd.column(ALPHA).max() == top - 2.0
    _, used2, notes2, _ = safe_command(model, RolloutParams(tau=0.8), cfg)
    assert f"(×{used2.tau / 0.8:.2f})" in notes2[0] and used2.tau / 0.8 > 1.8


def test_safe_command_makes_a_second_correction_when_the_first_is_not_enough():
    # a 0.4 s gesture at 50 Hz: re-timing moves the samples enough that one correction of
    # 1 % is not enough here (found by search over the speed cap); the command that comes
    # back must be within every speed limit all the same
    m = gesture(T=0.4, n=21, amp=30.0)
    demo = rollout_params(m, RolloutParams(), rate_hz=RATE)
    cfg = config_with(right_alpha={"max_speed_dps": peak_speed(demo, ALPHA) / 1.55183},
                right_theta={"max_speed_dps": 680.0})
    cmd, used, _, refusals = safe_command(m, RolloutParams(), cfg)
    assert refusals == [] and used.tau > 1.55183 * 1.01
    for c in COLS:
        assert peak_speed(cmd, c) <= cfg.joints[c].max_speed_dps * (1 + 1e-9)


def test_safe_command_refuses_a_joint_the_robot_does_not_have():
    t = np.arange(61) / 30.0
    m = DMP.fit(AngleTrajectory(t, (ALPHA, "right_wrist"),
                                np.column_stack([10 * np.sin(t), 5 * np.sin(t)])))
    cmd, _, notes, refusals = safe_command(m, RolloutParams(), config_with())
    assert refusals == ["right_wrist: no such joint in the robot config (test.toml)"]
    assert notes == [] and cmd.columns == (ALPHA, "right_wrist")


# ====================================== adapt.py =============================================
def score(ratios: dict, *, ranges: dict | None = None, costs: dict | None = None,
          dr: float | None = 1.0, lag: float | None = 0.25, normalize: str = "robot",
          stds: dict | None = None, weighted: float = 0.5, selected: list | None = None,
          ) -> Score:
    """A `Score` record with exactly these per-joint ratios, robot ranges and costs."""
    ranges = ranges or {c: 30.0 for c in ratios}
    costs = costs or {c: 0.25 for c in ratios}
    stds = stds or {c: 2.0 for c in ratios}
    joints = {c: JointScore(dtw=1.0, dtw_per_step=costs[c], range=ranges[c],
                            amplitude_ratio=r, subject_range=None if r is None else r * ranges[c],
                            path_length=100, missing=0.0, filled=0, selected=True,
                            robot_std=stds[c])
              for c, r in ratios.items()}
    return Score(joints, weighted, list(ratios) if selected is None else selected,
                 {"duration_ratio": dr, "lag_s": lag}, {"normalize": normalize})


MATCHED = {BETA: 1.0, THETA: 1.0}


# -- records ----------------------------------------------------------------------------------
def test_proposal_records_keys_defaults_and_round_trip(model):
    preview = rollout_params(model, RolloutParams(tau=2.0), rate_hz=RATE)
    p = Proposal(trial=7, status="clamped", phase="meet",
                 params=RolloutParams(2.0, 1.0, {THETA: 30.0}, {BETA: 0.5}),
                 previous=RolloutParams(1.5, 0.8), reasons=["One.", "Two."],
                 violations=["v1", "v2"], metrics={"x": 1.0}, config={"c": 2},
                 preview=preview)
    assert p.with_id("7-2").id == "7-2" and p.id == ""
    d = p.with_id("7-2").to_dict()
    assert d == {"id": "7-2", "trial": 7, "status": "clamped", "phase": "meet",
                 "params": {"tau": 2.0, "amplitude": 1.0, "goal": {THETA: 30.0},
                            "range_scale": {BETA: 0.5}},
                 "previous": {"tau": 1.5, "amplitude": 0.8, "goal": {}, "range_scale": {}},
                 "reasons": ["One.", "Two."], "reason": "One. Two.", "violations": ["v1", "v2"],
                 "metrics": {"x": 1.0}, "config": {"c": 2},
                 "preview": {"duration_s": preview.duration, "samples": len(preview),
                             "columns": list(COLS)}}
    assert "preview" not in replace(p, preview=None).to_dict()
    q = Proposal.from_dict(d)
    assert q == replace(p, preview=None, id="7-2")
    # the minimal record: everything else takes its default
    bare = Proposal.from_dict({"trial": "3", "status": "ok", "phase": "hold",
                               "params": {"tau": 2.0}})
    assert bare == Proposal(trial=3, status="ok", phase="hold", params=RolloutParams(2.0),
                            previous=RolloutParams(), reasons=[])
    assert (bare.violations, bare.metrics, bare.config, bare.id) == ([], {}, {}, "")


# -- score_metrics ----------------------------------------------------------------------------
def test_score_metrics_by_hand():
    sc = score({BETA: 1.0, THETA: 2.0}, ranges={BETA: 10.0, THETA: 30.0},
               costs={BETA: 0.5, THETA: 1.0}, dr=1.2, weighted=0.7)
    # range-weighted (thesis eq. 10 weights): (10 x 1 + 30 x 2) / 40, (10 x 0.5 + 30 x 1) / 40
    assert score_metrics(sc, "right") == {
        "amplitude_ratio": 1.75, "cost_per_step": 0.875,
        "cost_unit": "standard deviations per step", "normalize": "robot",
        "amplitude_ratios": {BETA: 1.0, THETA: 2.0}, "ranges_deg": {BETA: 10.0, THETA: 30.0},
        "subject_ranges_deg": {BETA: 10.0, THETA: 60.0}, "duration_ratio": 1.2, "lag_s": 0.25,
        "weighted": 0.7, "joints": [BETA, THETA]}
    # in degrees (normalize none) each cost is divided by its robot std: 1/2 and 4/4
    deg = score({BETA: 1.0, THETA: 2.0}, ranges={BETA: 10.0, THETA: 30.0},
                costs={BETA: 1.0, THETA: 4.0}, stds={BETA: 2.0, THETA: 4.0}, normalize="none")
    m = score_metrics(deg, "right")
    assert (m["cost_per_step"], m["normalize"], m["cost_unit"]) == (
        0.875, "none", "standard deviations per step (degrees / robot std)")
    # ranges below 1°, summing to 1°, are still weights: (0.25 x 1 + 0.75 x 2) / 1
    small = score({BETA: 1.0, THETA: 2.0}, ranges={BETA: 0.25, THETA: 0.75},
                  costs={BETA: 0.5, THETA: 1.0})
    m = score_metrics(small, "right")
    assert (m["amplitude_ratio"], m["cost_per_step"]) == (1.75, 0.875)
    # no usable range (all 0, or one NaN): equal weights, (1 + 2) / 2
    for ranges in ({BETA: 0.0, THETA: 0.0}, {BETA: math.nan, THETA: 30.0}):
        m = score_metrics(score({BETA: 1.0, THETA: 2.0}, ranges=ranges), "right")
        assert m["amplitude_ratio"] == 1.5


def test_score_metrics_defaults_and_fallbacks():
    sc = score(MATCHED)
    plain = replace(sc, params={})
    assert score_metrics(plain, "right")["normalize"] == "robot"
    no_params = SimpleNamespace(joints=sc.joints, selected_joints=sc.selected_joints,
                                timing=sc.timing, weighted=sc.weighted)
    assert score_metrics(no_params, "right")["normalize"] == "robot"
    # no selection (or none of it scored): the arm's joints that were scored, in arm order
    for sel in ([], ["right_elbow"]):
        m = score_metrics(replace(sc, selected_joints=sel), "right")
        assert m["joints"] == [BETA, THETA]
    with pytest.raises(ValueError, match="arm must be one of"):
        score_metrics(replace(sc, selected_joints=[]), "up")
    # a joint record without robot_std, in degrees, and no timing or weighted score: NaN
    bare = SimpleNamespace(range=30.0, amplitude_ratio=1.0, dtw_per_step=2.0,
                           subject_range=30.0)
    m = score_metrics(SimpleNamespace(joints={THETA: bare}, selected_joints=[THETA],
                                      timing=None, weighted=None, params={"normalize": "none"}),
                      "right")
    assert all(math.isnan(m[k]) for k in ("cost_per_step", "duration_ratio", "lag_s",
                                          "weighted"))


def test_score_metrics_without_a_usable_ratio_or_cost_is_nan_without_warnings():
    # only a joint of range 0 has a ratio and a cost: nothing to weight them by
    sc = score({BETA: 1.2, THETA: None}, ranges={BETA: 0.0, THETA: 30.0},
               costs={BETA: 0.5, THETA: None})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no 0/0 RuntimeWarning reaches the caller
        m = score_metrics(sc, "right")
        none = score_metrics(score({BETA: None, THETA: None}, costs={BETA: None, THETA: None}),
                             "right")
    assert math.isnan(m["amplitude_ratio"]) and math.isnan(m["cost_per_step"])
    assert m["amplitude_ratios"] == {BETA: 1.2}
    assert math.isnan(none["amplitude_ratio"]) and none["amplitude_ratios"] == {}


# -- _range_moves -------------------------------------------------------------------------------
FAKE = SimpleNamespace(columns=COLS, start={ALPHA: 0.0, BETA: 10.0, GAMMA: 0.0, THETA: 20.0},
                       goal={ALPHA: 0.0, BETA: 40.0, GAMMA: 0.0, THETA: 20.0})


def _m(ratios: dict, ranges: dict | None = None) -> dict:
    ranges = ranges or {c: 30.0 for c in ratios}
    return {"amplitude_ratios": ratios, "ranges_deg": ranges,
            "subject_ranges_deg": {c: r * ranges[c] for c, r in ratios.items()}}


def test_range_moves_thresholds_are_inclusive_and_each_joint_is_judged_alone():
    cfg = AdaptConfig(amplitude_tol=0.25)
    # |ratio - 1| at the tolerance is "the same range"; the next joint is still judged
    scales, _ = _range_moves(_m({BETA: 1.25, THETA: 0.7}), RolloutParams(), FAKE, cfg)
    assert scales == {THETA: pytest.approx(0.7)}
    scales, _ = _range_moves(_m({BETA: 0.75, THETA: 0.7}), RolloutParams(), FAKE, cfg)
    assert scales == {THETA: pytest.approx(0.7)}
    # a robot range of exactly amplitude_min_range_deg (5°) is matched, below it is not
    scales, _ = _range_moves(_m({BETA: 0.5, THETA: 0.7}, {BETA: 4.9, THETA: 5.0}),
                             RolloutParams(), FAKE, cfg)
    assert scales == {THETA: pytest.approx(0.7)}
    # a joint the gesture does not have is left alone
    assert _range_moves(_m({"left_beta": 0.7}), RolloutParams(), FAKE, cfg)[0] == {}


def test_range_moves_reasons_word_for_word():
    cfg = AdaptConfig()
    # beta travels 10° → 40° (its end moves with its range), theta starts where it ends
    scales, reasons = _range_moves(_m({BETA: 0.75, THETA: 0.75}, {BETA: 30.0, THETA: 40.0}),
                                   RolloutParams(range_scale={THETA: 0.8}), FAKE, cfg)
    assert scales == {BETA: 0.75, THETA: pytest.approx(0.6)}  # scale x (1 + (0.75 - 1))
    assert reasons == [
        "beta: the subject's range was 22° against the robot's 30° (ratio 0.75, tolerance "
        "±0.15): beta range ×0.75 (range scale 1.00 → 0.75); it does not end where it starts, "
        "so its end moves with the range (40.0° → 32.5°).",
        "theta: the subject's range was 30° against the robot's 40° (ratio 0.75, tolerance "
        "±0.15): theta range ×0.75 (range scale 0.80 → 0.60)."]
    # the goal in force is the current one (50°: 10 + 40 → 10 + 0.75 x 40)
    _, reasons = _range_moves(_m({BETA: 0.75}), RolloutParams(goal={BETA: 50.0}), FAKE, cfg)
    assert reasons[0].endswith("(50.0° → 40.0°).")
    # an end exactly snap_goal_deg (1°) from the start counts as "ends where it starts"
    _, reasons = _range_moves(_m({THETA: 0.75}), RolloutParams(goal={THETA: 21.0}), FAKE, cfg)
    assert reasons[0].endswith("(range scale 1.00 → 0.75).")


# -- propose: metrics, defaults, timing and goals ----------------------------------------------
def test_propose_defaults_metrics_and_the_ideal_words(model, cfg):
    sc = score(MATCHED, selected=[])
    hist = [SimpleNamespace(weighted=0.5), SimpleNamespace(weighted=None)]
    p = propose(sc, RolloutParams(), model, cfg, history=hist)  # default arm, trial
    assert (p.trial, p.status, p.phase, p.params) == (0, "ok", "ideal", RolloutParams())
    assert p.metrics["history_weighted"][0] == 0.5 and math.isnan(p.metrics["history_weighted"][1])
    assert p.metrics["ideal_tau"] == 1.0 and "range_check" not in p.metrics
    assert p.config == AdaptConfig().to_dict() and p.previous == RolloutParams()
    assert p.reasons == [
        OWN_RULES,
        "The subject matched the robot's pace and range (duration ratio 1.00, amplitude ratio "
        "1.00) at the trainer's ideal parameters (tau 1.00, amplitude 1.00, the demonstrated "
        "range and goal): keep them."]
    assert propose(sc, RolloutParams(), model, cfg, arm="right").metrics["joints"] == [BETA, THETA]


def test_timing_tolerance_is_inclusive_and_the_pace_reasons(model, cfg):
    c = AdaptConfig(timing_tol=0.25)
    for dr in (1.25, 0.75):  # exactly at the tolerance: the same pace
        assert propose(score(MATCHED, dr=dr), RolloutParams(), model, cfg,
                       config=c).params.tau == 1.0
    slow = propose(score(MATCHED, dr=1.2), RolloutParams(), model, cfg)
    assert slow.params.tau == pytest.approx(1.2, rel=1e-12) and slow.phase == "meet"
    assert slow.reasons[1] == ("The subject moved slower than the robot (duration ratio 1.20, "
                               "tolerance ±0.15): tau 1.00 → 1.20 to match their pace.")
    # faster: tau x 0.8; the weight amplitude in force is never changed by a meet step
    fast = propose(score(MATCHED, dr=0.8), RolloutParams(tau=2.0, amplitude=0.8), model, cfg)
    assert (fast.params.tau, fast.params.amplitude) == (pytest.approx(1.6, rel=1e-12), 0.8)
    assert fast.reasons[1] == ("The subject moved faster than the robot (duration ratio 0.80, "
                               "tolerance ±0.15): tau 2.00 → 1.60 to match their pace.")
    assert "range_check" not in fast.metrics


def test_goal_moves_words_directions_and_boundaries(model, cfg):
    g = model.goal[THETA]
    ends = dict(model.goal)
    above = {**ends, THETA: ends[THETA] + 30.0}
    below = {**ends, THETA: ends[THETA] - 30.0}
    up = propose(score(MATCHED), RolloutParams(), model, cfg, subject_end=above, robot_end=ends)
    assert up.params.goal == {THETA: pytest.approx(g + 20.0)}
    assert up.reasons[-1] == (f"The subject ended {THETA} 30° above the robot (tolerance 10°): "
                              f"goal {g:.1f}° → {g + 20.0:.1f}°.")
    down = propose(score(MATCHED), RolloutParams(), model, cfg, subject_end=below,
                   robot_end=ends)
    assert down.params.goal == {THETA: pytest.approx(g - 20.0)}  # capped at 20° either way
    assert down.reasons[-1] == (f"The subject ended {THETA} 30° below the robot (tolerance "
                                f"10°): goal {g:.1f}° → {g - 20.0:.1f}°.")
    # from the goal in force (g + 5), not the demonstrated one
    moved = propose(score(MATCHED), RolloutParams(goal={THETA: g + 5.0}), model, cfg,
                    subject_end=above, robot_end=ends)
    assert moved.params.goal == {THETA: pytest.approx(g + 25.0)}
    # no goal change: switched off, an end missing on either side, or exactly 10° apart
    r20 = {BETA: 10.0, THETA: 20.0}
    for kw in ({"config": AdaptConfig(adapt_goal=False), "subject_end": above, "robot_end": ends},
               {"subject_end": None, "robot_end": ends},
               {"subject_end": above, "robot_end": {BETA: ends[BETA]}},
               {"subject_end": {BETA: 10.0, THETA: 30.0}, "robot_end": r20}):
        p = propose(score(MATCHED), RolloutParams(), model, cfg, **kw)
        assert p.params.goal == {} and p.phase == "ideal", kw


# -- propose: the speed floor of a faster subject ----------------------------------------------
def theta_limited(model: DMP, factor: float) -> object:
    """A robot on which theta's speed cap alone asks for tau = factor x 1.01 (alpha's cap
    raised out of the way), so the fastest safe tau scales with theta's range."""
    demo = rollout_params(model, RolloutParams(), rate_hz=RATE)
    return config_with(right_alpha={"max_speed_dps": 680.0},
                 right_theta={"max_speed_dps": peak_speed(demo, THETA) / factor})


def test_the_floor_is_for_the_proposed_smaller_range(model):
    cfg = theta_limited(model, 1.9)
    # a faster subject (x0.7) with a smaller theta range (x0.6, capped at 1/1.5): at theta x2/3
    # the fastest safe tau is 2/3 x 1.919 = 1.28 < 1.4, so the subject's pace is met in full
    sc = score({BETA: 1.0, THETA: 0.6}, dr=0.7)
    p = propose(sc, RolloutParams(tau=2.0), model, cfg)
    assert p.params.range_scale == {THETA: pytest.approx(1 / 1.5)}
    assert p.params.tau == pytest.approx(1.4, rel=1e-12) and p.status == "ok"
    assert "to match their pace" in p.reasons[1]


def test_the_floor_words_when_the_pace_cannot_be_met(model):
    cfg = theta_limited(model, 1.2)
    floor = fastest_tau(model, RolloutParams(), cfg)
    assert floor == pytest.approx(1.2 * 1.01, rel=1e-6)
    # tau 1.6, duration ratio 0.5: matching needs tau 0.8; one step reaches 1.6 / 1.5, the
    # speed cap stops it at the floor
    p = propose(score(MATCHED, dr=0.5), RolloutParams(tau=1.6), model, cfg)
    assert p.params.tau == floor and p.phase == "meet"
    assert p.reasons[1] == (f"The subject moved faster than the robot (duration ratio 0.50, "
                            f"tolerance ±0.15): tau 1.60 → {floor:.2f}, the fastest the robot's "
                            f"speed limits allow (matching their pace would need tau 0.80).")


def test_a_tau_exactly_at_the_floor_is_the_subjects_pace(model):
    cfg = theta_limited(model, 1.9)
    floor = fastest_tau(model, RolloutParams(), cfg)
    # tau_min = the floor: the step ends exactly there, which is allowed (not "below")
    p = propose(score(MATCHED, dr=0.5), RolloutParams(tau=2.0), model, cfg,
                config=AdaptConfig(tau_min=floor))
    assert p.params.tau == floor
    assert p.reasons[1].endswith(f"tau 2.00 → {floor:.2f} to match their pace.")


def test_pinned_pace_words_and_the_snap_boundary(model):
    cfg = theta_limited(model, 1.9)
    floor = fastest_tau(model, RolloutParams(), cfg)
    ideal = ideal_params(model, cfg)
    assert ideal.tau == floor and 1.0 < floor < 2.0
    # already at the floor (the capped ideal): the pace is kept and counts as matched
    p = propose(score(MATCHED, dr=0.5), RolloutParams(tau=floor), model, cfg)
    assert (p.phase, p.status, p.params) == ("ideal", "ok", ideal)
    words = (f"tau {floor:.2f}, amplitude 1.00, the demonstrated range and goal — tau above 1 "
             "because the demonstration is faster than the robot's speed limits allow")
    assert p.reasons[1:] == [
        f"The subject moved faster than the robot (duration ratio 0.50, tolerance ±0.15), but "
        f"the robot already runs this gesture as fast as its speed limits allow (tau "
        f"{floor:.2f}): pace kept at tau {floor:.2f}.",
        f"The subject matched the robot's range (amplitude ratio 1.00) at the trainer's ideal "
        f"parameters ({words}): keep them."]
    # no ratio at all: the range words lose their figure
    q = propose(score({BETA: None, THETA: None}, dr=0.5), RolloutParams(tau=floor), model, cfg)
    assert q.reasons[-1].startswith("The subject matched the robot's range at the trainer's")
    # the floor exactly snap_tau below the current tau counts as "already as fast"
    snap = 2.0 - floor  # exact (Sterbenz): 2.0 - snap == floor
    r = propose(score(MATCHED, dr=0.5), RolloutParams(tau=2.0), model, cfg,
                config=AdaptConfig(snap_tau=snap))
    assert r.phase == "ideal" and "as fast as its speed limits allow" in r.reasons[1]


def test_a_slower_subject_on_a_too_fast_current_pace_is_slowed_for_the_limits(model):
    cfg = theta_limited(model, 1.9)
    demo = rollout_params(model, RolloutParams(), rate_hz=RATE)
    cfg = config_with(right_alpha={"max_speed_dps": 680.0},
                right_beta={"max_speed_dps": peak_speed(demo, BETA) / 1.6},
                right_theta={"max_speed_dps": cfg.joints[THETA].max_speed_dps})
    # current tau 1 is itself too fast (needs 1.919); the subject is slower (x1.3): tau 1.3
    # is still too fast for theta and beta, so it is slowed to the fastest safe pace
    p = propose(score(MATCHED, dr=1.3), RolloutParams(), model, cfg)
    assert (p.status, p.phase) == ("clamped", "meet")
    assert p.params.tau == pytest.approx(1.9 * 1.01, rel=2e-3)
    assert len(p.violations) == 2
    assert p.reasons[-1] == (f"Slowed down for the robot's speed limits: as proposed, "
                             f"{'; '.join(p.violations)}; tau 1.30 → {p.params.tau:.2f}, the "
                             "fastest safe pace for this range and goal.")
    assert p.preview.duration == rollout_params(model, p.params, rate_hz=RATE).duration
    # a stretch exactly to tau_max is still allowed
    s = stretch_for_speed(model, RolloutParams(tau=1.3), cfg)
    q = propose(score(MATCHED, dr=1.3), RolloutParams(), model, cfg,
                config=AdaptConfig(tau_max=s.tau))
    assert q.params == s and q.reasons[-1].startswith("Slowed down for the robot's speed")


# -- propose: clamping, pace-only and refusals --------------------------------------------------
def _fraction(p: Proposal, joint: str, full: float) -> float:
    """The share of a range change (1 → full) that a clamped proposal kept."""
    return (p.params.scale(joint) - 1.0) / (full - 1.0)


def test_clamping_words_and_the_bisections_resolution(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    cfg = config_with(right_alpha={"max_deg": 110.0},
                right_theta={"max_deg": float(ideal.column(THETA).max()) + 7.005})
    sc = score({ALPHA: 1.4, THETA: 1.4}, ranges={ALPHA: 90.0, THETA: 40.0})
    p = propose(sc, RolloutParams(), model, cfg)
    assert (p.status, p.phase, p.params.tau) == ("clamped", "meet", 1.0)
    lo = _fraction(p, ALPHA, 1.4)
    assert _fraction(p, THETA, 1.4) == pytest.approx(lo, abs=1e-12)  # one share for both
    assert len(p.violations) == 2
    assert p.reasons[-1] == (f"Clamped: the range/goal change is cut to {lo:.0%} of what was "
                             f"proposed — in full it breaks the robot limits "
                             f"({'; '.join(p.violations)}).")
    # the largest safe share to 1/4096 (12 halvings, docs/session.md): a multiple of 1/4096,
    # safe, and 1/4096 more is not. Theta's limit (+7.005°) was chosen by search so that the
    # multiple is odd and half a step more is still safe: a bisection to 1/2048 or to
    # 1/8192 ends on another share
    k = lo * 4096
    assert k == pytest.approx(round(k), abs=1e-6)
    k = round(k)
    assert k % 2 == 1

    def share(f: float) -> RolloutParams:
        return RolloutParams(range_scale={ALPHA: 1 + 0.4 * f, THETA: 1 + 0.4 * f})

    assert check_params(model, p.params, cfg)[0] == []
    assert check_params(model, share((k + 1) / 4096), cfg)[0] != []
    assert check_params(model, share((2 * k + 1) / 8192), cfg)[0] == []
    # a share exactly min_clamp_fraction is still a clamp
    q = propose(sc, RolloutParams(), model, cfg, config=AdaptConfig(min_clamp_fraction=k / 4096))
    assert q.status == "clamped" and q.params == p.params


def test_a_pace_change_within_snap_tau_is_not_reported_as_kept(model):
    cfg = config_with(right_alpha={"max_deg": 110.0})
    sc = score({ALPHA: 1.4}, ranges={ALPHA: 90.0}, dr=1.25)
    c = AdaptConfig(timing_tol=0.1, snap_tau=0.25)  # tau 1 → 1.25: exactly snap_tau
    p = propose(sc, RolloutParams(), model, cfg, config=c)
    assert p.status == "clamped" and p.params.tau == 1.25
    assert p.reasons[-1].startswith("Clamped: the range/goal change is cut to ")
    # tau_max exactly at the proposed pace: the pace is still kept and only the range cut
    sc = score({ALPHA: 1.4}, ranges={ALPHA: 90.0}, dr=1.5)
    q = propose(sc, RolloutParams(), model, cfg, config=AdaptConfig(tau_max=1.2))
    assert q.status == "clamped" and q.params.tau == 1.2 and 1.0 < q.params.scale(ALPHA) < 1.4
    assert q.reasons[-1].startswith("Clamped: the pace change is kept (tau 1.20), the "
                                    "range/goal change is cut to ")


def test_a_clamped_goal_change_is_blended_from_the_goal_in_force(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    top = float(ideal.column(THETA).max())
    cfg = config_with(right_theta={"max_deg": top + 4.0})  # the full 20° step goes ~8° higher
    g = model.goal[THETA]
    ends = dict(model.goal)
    p = propose(score(MATCHED), RolloutParams(), model, cfg,
                subject_end={**ends, THETA: g + 30.0}, robot_end=ends)
    assert p.status == "clamped" and p.phase == "meet"
    assert g < p.params.goal[THETA] < g + 20.0  # part of the 20° step
    assert check_params(model, p.params, cfg)[0] == []


def test_the_clamped_pace_is_the_slowed_base_pace_whole(model):
    # faster subject (x0.7 of tau 2) with theta's range x2/3 and beta's end 30° higher: beta
    # breaks its limit, so the shape change is cut; the pace part alone (tau 1.4 at theta x1)
    # is too fast for theta and is slowed to ~1.919, and that whole pace is kept
    cfg0 = theta_limited(model, 1.9)
    cfg = config_with(right_alpha={"max_speed_dps": 680.0},
                right_theta={"max_speed_dps": cfg0.joints[THETA].max_speed_dps},
                right_beta={"max_deg": 45.0})
    ends = dict(model.goal)
    p = propose(score({BETA: 1.0, THETA: 0.6}, dr=0.7), RolloutParams(tau=2.0), model, cfg,
                subject_end={**ends, BETA: ends[BETA] + 30.0}, robot_end=ends)
    assert p.status == "clamped"
    assert p.params.tau == pytest.approx(1.9 * 1.01, rel=2e-3)
    assert 0 < _fraction(p, THETA, 1 / 1.5) < 1
    assert p.reasons[-1].startswith(f"Clamped: the pace change is kept (tau {p.params.tau:.2f}), ")
    assert check_params(model, p.params, cfg)[0] == []


def test_only_the_pace_change_is_kept_in_words(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    cfg = config_with(right_alpha={"max_deg": 90.5},
                right_theta={"max_deg": float(ideal.column(THETA).max()) + 0.2})
    sc = score({ALPHA: 1.4, THETA: 1.4}, ranges={ALPHA: 90.0, THETA: 40.0}, dr=1.3)
    p = propose(sc, RolloutParams(), model, cfg)
    assert p.status == "clamped" and p.params == RolloutParams(tau=pytest.approx(1.3))
    assert len(p.violations) == 2
    assert p.reasons[-1] == (f"Only the pace change is kept (tau 1.30; amplitude and goal stay "
                             f"as they were): the range/goal change breaks the robot limits "
                             f"({'; '.join(p.violations)}).")
    assert p.preview.duration == rollout_params(model, p.params, rate_hz=RATE).duration


def test_a_current_set_already_past_the_limits_is_refused_in_words(model):
    ideal = rollout_params(model, RolloutParams(), rate_hz=RATE)
    cfg = config_with(right_alpha={"max_deg": 110.0},
                right_theta={"max_deg": float(ideal.column(THETA).max()) + 5.0})
    current = RolloutParams(range_scale={ALPHA: 1.3, THETA: 1.3})  # both past (edited)
    p = propose(score(MATCHED, dr=1.3), current, model, cfg)
    assert p.status == "refused" and len(p.violations) == 2
    assert p.reasons[-1] == (f"Refused: the adapted trajectory breaks the robot limits "
                             f"({'; '.join(p.violations)}) and no safe part of the change was "
                             "found.")


# -- the range check on the preview ------------------------------------------------------------
def test_range_check_against_the_aim_by_hand(model, cfg):
    current = RolloutParams(range_scale={THETA: 0.8})
    params = RolloutParams(range_scale={THETA: 0.4})
    preview = rollout_params(model, params, rate_hz=RATE)
    reasons: list[str] = []
    out = _range_check(model, current, params, preview, {THETA: 0.4}, AdaptConfig(), cfg,
                       reasons)
    # range scaling is exact (DMP.rollout: start + r (unscaled - start)), at one rate
    assert out == {THETA: {"target_ratio": 0.5, "preview_ratio": pytest.approx(0.5, rel=1e-9),
                           "ok": True}}
    assert reasons == []
    # a preview that did not scale: both joints missed, said
    flat = rollout_params(model, RolloutParams(), rate_hz=RATE)
    out = _range_check(model, RolloutParams(), RolloutParams(range_scale={BETA: 0.5, THETA: 0.7}),
                       flat, {BETA: 0.5, THETA: 0.7}, AdaptConfig(), cfg, reasons)
    assert not out[BETA]["ok"] and not out[THETA]["ok"]
    assert reasons == ["Range check on the preview missed its aim (tolerance ±0.15): "
                       "beta ×1.00 instead of ×0.50; theta ×1.00 instead of ×0.70."]


def test_range_check_at_the_tolerance_and_for_small_or_still_joints(cfg):
    t = np.arange(121) / 30.0
    b = np.sin(np.pi * (t / t[-1]) ** 1.3) ** 2
    m = DMP.fit(AngleTrajectory(t, COLS, np.column_stack(
        [40 * b, 10 + 0.5 * b, 5 + 2 * b, 20 + 30 * b])))
    now = rollout_params(m, RolloutParams(), rate_hz=RATE)
    params = RolloutParams(range_scale={BETA: 0.7})
    preview = rollout_params(m, params, rate_hz=RATE)
    out = _range_check(m, RolloutParams(), params, preview, {BETA: 0.7}, AdaptConfig(), cfg, [])
    assert out[BETA] == {"target_ratio": 0.7, "preview_ratio": pytest.approx(0.7, rel=1e-9),
                         "ok": True}  # a range below 1° is still measured
    # a joint that does not move at the current parameters has no ratio: a miss, said
    still = AngleTrajectory(now.time_s, now.columns, np.column_stack(
        [now.values[:, :2], np.full(len(now), 5.0), now.values[:, 3]]))
    fake = SimpleNamespace(columns=COLS, rollout=lambda **kw: SimpleNamespace(
        trajectory=still, settled_s=None))
    reasons: list[str] = []
    out = _range_check(fake, RolloutParams(), RolloutParams(range_scale={GAMMA: 0.7}), preview,
                       {GAMMA: 0.7}, AdaptConfig(), cfg, reasons)
    assert math.isnan(out[GAMMA]["preview_ratio"]) and out[GAMMA]["ok"] is False
    assert reasons == ["Range check on the preview missed its aim (tolerance ±0.15): "
                       "gamma ×nan instead of ×0.70."]
    # |preview / aim - 1| exactly amplitude_tol is within (theta scaled x0.9 about 0)
    scaled = AngleTrajectory(now.time_s, now.columns, np.column_stack(
        [now.values[:, :3], now.values[:, 3] * 0.9]))
    got = float(np.ptp(scaled.column(THETA))) / ptp(now, THETA)
    tol = abs(got / 0.7 - 1.0)
    out = _range_check(m, RolloutParams(), RolloutParams(range_scale={THETA: 0.7}), scaled,
                       {THETA: 0.7}, AdaptConfig(amplitude_tol=tol), cfg, [])
    assert out[THETA]["ok"] is True


def test_a_preview_that_misses_its_range_is_said_by_propose(model, cfg):
    # a model whose rollout ignores range_scale (as a global weight factor did for a joint
    # that travels, the issue behind SPEC §6's check): the check on the preview says so
    deaf = SimpleNamespace(columns=model.columns, start=model.start, goal=model.goal,
                           _cache={}, rollout=lambda **kw: model.rollout(
                               **{**kw, "range_scale": None}))
    p = propose(score({BETA: 1.0, THETA: 0.7}), RolloutParams(), deaf, cfg)
    assert p.params.range_scale == {THETA: pytest.approx(0.7)}
    assert p.metrics["range_check"][THETA]["ok"] is False
    assert p.reasons[-1] == ("Range check on the preview missed its aim (tolerance ±0.15): "
                             "theta ×1.00 instead of ×0.70.")


# -- step back, hold and the ideal, by hand -----------------------------------------------------
GOALS = SimpleNamespace(goal={BETA: 10.0, THETA: 20.0})
UNIT = "standard deviations per step"


def _sm(dr: float = 1.0, ar: float = 1.0, cost: float = 0.25) -> dict:
    return {"duration_ratio": dr, "amplitude_ratio": ar, "cost_per_step": cost,
            "cost_unit": UNIT}


def test_step_back_by_hand():
    current = RolloutParams(tau=2.0, amplitude=0.5, goal={THETA: 36.0, "left_alpha": 3.0},
                            range_scale={BETA: 0.6, THETA: 0.97})
    reasons: list[str] = []
    out = _settled(_sm(), current, RolloutParams(), GOALS, AdaptConfig(), False, reasons)
    # half-way to the ideal: tau 2 → 1.5, amplitude 0.5 → 0.75, beta 0.6 → 0.8, theta 0.97 →
    # 0.985 (within snap_amplitude 0.02: dropped, i.e. 1), goal 36 → 28; a goal for a joint
    # the gesture does not have has nowhere to go and is dropped
    assert out == ("step_back", 1.5, 0.75, {THETA: 28.0}, {BETA: pytest.approx(0.8)})
    assert reasons == [
        "The subject matched the robot's pace and range (duration ratio 1.00, amplitude ratio "
        "1.00), and the per-step cost 0.25 is good (at most 0.75 standard deviations per "
        "step): step back 50% of the way towards the trainer's ideal (tau 1.00, amplitude 1.00, "
        "the demonstrated range and goal): tau 2.00 → 1.50, amplitude 0.50 → 0.75, beta range "
        "scale 0.60 → 0.80, theta range scale 0.97 → 1.00."]


def test_step_back_snaps_inclusively():
    # close to the ideal: 1.03 → 1.015 and 0.97 → 0.985 snap to 1
    out = _settled(_sm(), RolloutParams(tau=1.03, amplitude=0.97), RolloutParams(), GOALS,
                   AdaptConfig(), False, [])
    assert out == ("step_back", 1.0, 1.0, {}, {})
    # exactly at the (binary-exact) snap tolerances after the step: snapped
    c = AdaptConfig(snap_tau=0.25, snap_amplitude=0.25, snap_goal_deg=0.25)
    current = RolloutParams(tau=1.5, amplitude=0.5, goal={THETA: 20.5},
                            range_scale={BETA: 0.5})
    assert _settled(_sm(), current, RolloutParams(), GOALS, c, False, []) == (
        "step_back", 1.0, 1.0, {}, {})
    # the ideal's own tau (a capped ideal) is the target
    out = _settled(_sm(), RolloutParams(tau=3.0), RolloutParams(tau=2.0), GOALS, AdaptConfig(),
                   False, [])
    assert out[1] == 2.5


def test_good_cost_is_inclusive_and_the_hold_words():
    current = RolloutParams(tau=2.0, goal={THETA: 30.0})
    assert _settled(_sm(cost=0.75), current, RolloutParams(), GOALS, AdaptConfig(), False,
                    [])[0] == "step_back"
    reasons: list[str] = []
    out = _settled(_sm(cost=0.8), current, RolloutParams(), GOALS, AdaptConfig(), False, reasons)
    assert out == ("hold", 2.0, 1.0, {THETA: 30.0}, {})
    assert reasons == ["The subject matched the robot's pace and range (duration ratio 1.00, "
                       "amplitude ratio 1.00), but the per-step cost 0.80 (standard deviations "
                       "per step) is above the good threshold 0.75: keep the same parameters."]
    # without a timing figure the words lose their figures; pinned: "range" only
    for dr, pinned, start in ((math.nan, False, "The subject matched the robot's pace and "
                               "range, but"),
                              (1.0, True, "The subject matched the robot's range (amplitude "
                               "ratio 1.00), but"),
                              (1.0, False, "The subject matched the robot's pace and range ("),
                              (math.nan, True, "The subject matched the robot's range (")):
        reasons = []
        _settled(_sm(dr=dr, cost=0.8), current, RolloutParams(), GOALS, AdaptConfig(), pinned,
                 reasons)
        assert reasons[0].startswith(start), (dr, pinned)
    reasons = []
    _settled(_sm(ar=math.nan, cost=0.8), current, RolloutParams(), GOALS, AdaptConfig(), True,
             reasons)
    assert reasons[0].startswith("The subject matched the robot's range, but")


def test_any_matched_trial_is_good_without_a_threshold():
    reasons: list[str] = []
    out = _settled(_sm(cost=math.nan), RolloutParams(tau=2.0), RolloutParams(), GOALS,
                   AdaptConfig(good_cost=None), False, reasons)
    assert out[0] == "step_back"
    assert reasons[0].startswith("The subject matched the robot's pace and range (duration "
                                 "ratio 1.00, amplitude ratio 1.00): step back 50% ")
    reasons = []
    _settled(_sm(cost=0.25), RolloutParams(tau=2.0), RolloutParams(), GOALS,
             AdaptConfig(good_cost=None), False, reasons)
    assert "per-step cost" not in reasons[0]


def test_at_the_ideal_within_the_snaps_it_is_kept():
    reasons: list[str] = []
    out = _settled(_sm(), RolloutParams(goal={THETA: 20.5}), RolloutParams(), GOALS,
                   AdaptConfig(), False, reasons)
    assert out == ("ideal", 1.0, 1.0, {}, {})
    assert reasons[0].endswith("at the trainer's ideal parameters (tau 1.00, amplitude 1.00, "
                               "the demonstrated range and goal): keep them.")


def test_near_ideal_boundaries():
    c = AdaptConfig(snap_tau=0.25, snap_amplitude=0.25, snap_goal_deg=0.25)
    ideal = RolloutParams()
    near = RolloutParams(tau=1.25, amplitude=0.75, goal={THETA: 20.25, "left_alpha": 7.0},
                         range_scale={BETA: 1.25, THETA: 1.0})
    assert _near_ideal(near, ideal, GOALS, c) is True  # every difference exactly the snap
    assert _near_ideal(RolloutParams(tau=2.25), RolloutParams(tau=2.0), GOALS, c) is True
    for far in (RolloutParams(tau=1.3), RolloutParams(amplitude=0.7),
                RolloutParams(range_scale={BETA: 0.5}), RolloutParams(range_scale={BETA: 1.3}),
                RolloutParams(goal={THETA: 25.0}), RolloutParams(goal={THETA: -20.0})):
        assert _near_ideal(far, ideal, GOALS, c) is False, far


def test_blend_by_hand():
    a = RolloutParams(tau=1.0, amplitude=1.0, goal={BETA: 10.0}, range_scale={BETA: 0.5})
    b = RolloutParams(tau=2.0, amplitude=0.5, goal={THETA: 30.0}, range_scale={THETA: 1.5})
    model = SimpleNamespace(goal={BETA: 0.0, THETA: 20.0})
    # a + f (b - a) per field, a goal or scale not named taking the demonstrated one / 1
    assert _blend(a, b, 0.25, model) == RolloutParams(
        tau=1.25, amplitude=0.875, goal={BETA: 7.5, THETA: 22.5},
        range_scale={BETA: 0.625, THETA: 1.125})


def test_a_goal_under_a_degree_above_is_above(model, cfg):
    g = model.goal[THETA]
    ends = dict(model.goal)
    p = propose(score(MATCHED), RolloutParams(), model, cfg, config=AdaptConfig(goal_tol_deg=0.5),
                subject_end={**ends, THETA: g + 0.75}, robot_end=ends)
    assert p.params.goal == {THETA: pytest.approx(g + 0.75)}
    assert p.reasons[-1].startswith(f"The subject ended {THETA} 1° above the robot (tolerance "
                                    "0.5°)")


def test_the_range_check_of_a_proposal_is_measured_at_the_control_rate(model, cfg):
    # same pace, theta x0.7: the preview and the current rollout are sampled at the same
    # times, and range scaling is exact, so the measured ratio is the aim to rounding
    p = propose(score({BETA: 1.0, THETA: 0.7}), RolloutParams(), model, cfg)
    check = p.metrics["range_check"][THETA]
    assert check["target_ratio"] == pytest.approx(0.7, rel=1e-12)
    assert check["preview_ratio"] == pytest.approx(0.7, rel=1e-9) and check["ok"] is True


# -- settings no rule can work with (hand-edited session.json) ----------------------------
@pytest.mark.parametrize(("field", "value", "words"), [
    ("timing_tol", -0.1, "timing_tol must be at least 0, not -0.1"),
    ("goal_tol_deg", -1, "goal_tol_deg must be at least 0, not -1"),
    ("good_cost", -0.5, "good_cost must be at least 0, not -0.5"),
    ("meet_fraction", 1.5, "meet_fraction must be between 0 and 1, not 1.5"),
    ("step_back", -0.01, "step_back must be between 0 and 1, not -0.01"),
    ("max_tau_factor", 0.9, "max_tau_factor must be at least 1, not 0.9"),
    ("tau_min", 0.0, "tau_min must be above 0, not 0.0"),
    ("amplitude_max", -1.0, "amplitude_max must be above 0, not -1.0"),
    ("snap_tau", math.nan, "snap_tau must be a finite number, not nan"),
    ("amplitude_tol", "0.15", "amplitude_tol must be a finite number, not '0.15'"),
    ("timing_tol", True, "timing_tol must be a finite number, not True"),
    ("adapt_goal", "yes", "adapt_goal must be true or false, not 'yes'"),
])
def test_an_unusable_setting_is_refused_naming_it(field, value, words):
    with pytest.raises(ValueError) as err:
        AdaptConfig(**{field: value})
    assert str(err.value) == f"adapt settings: {words}"


def test_bounds_in_the_wrong_order_and_every_problem_at_once():
    with pytest.raises(ValueError) as err:
        AdaptConfig(tau_min=3.0, tau_max=2.0, amplitude_min=1.2, amplitude_max=1.1,
                    timing_tol=-1.0)
    assert str(err.value) == ("adapt settings: timing_tol must be at least 0, not -1.0; "
                              "tau_min 3.0 is above tau_max 2.0; "
                              "amplitude_min 1.2 is above amplitude_max 1.1")


def test_the_edges_of_each_range_are_usable():
    """0 tolerances and snaps, shares of exactly 0 and 1, factors of exactly 1, equal bounds,
    no good_cost: each is a setting a rule can work with (a band of zero width, never meet,
    never change), so it is kept."""
    c = AdaptConfig(timing_tol=0, amplitude_tol=0.0, goal_tol_deg=0.0, snap_tau=0.0,
                    meet_fraction=0.0, step_back=1.0, min_clamp_fraction=1.0,
                    max_tau_factor=1.0, max_amplitude_factor=1, tau_min=2.0, tau_max=2.0,
                    amplitude_min=1.0, amplitude_max=1.0, good_cost=None, adapt_goal=False)
    assert AdaptConfig.from_dict(c.to_dict()) == c
