"""dmp.py and dmp_equations.py at their edges (issue 18: mutants the DMP tests left alive):
the model file's keys and every refusal of `DMP.load` / `from_dict` word for word, the
rollout's refusals naming the option they came from, the boundaries that are accepted, and
small cases whose expected numbers come from the thesis equations worked by hand."""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from helpers.dmp_oracle import closed_form_f0
from helpers.trajectories import smooth_demo

from zeno_session import dmp_equations as E
from zeno_session.dmp import DMP, ParameterError, _check_bounded
from zeno_session.errors import InputError
from zeno_session.trajectory import AngleTrajectory, arm_columns

RIGHT = arm_columns("right")
JOINTS = ", ".join(RIGHT)


@pytest.fixture(scope="module")
def model() -> DMP:
    return DMP.fit(smooth_demo())


def _ramp_demo(n: int = 11, dt: float = 0.1) -> AngleTrajectory:
    """Two joints rising linearly: a 0 -> 10 deg ramp and a constant 5 deg."""
    t = np.arange(n) * dt
    return AngleTrajectory(t, ("a", "b"), np.column_stack([10 * t / t[-1], np.full(n, 5.0)]))


# -- the model file ------------------------------------------------------------------------------
def test_to_dict_has_the_documented_keys_with_their_values():
    """docs/dmp.md "JSON model format": start / goal are the first / last samples, duration
    and the demonstration's rate, step and sample count (an 11-sample 10 Hz ramp: 1 s,
    10 Hz, 0.1 s, 11)."""
    m = DMP.fit(_ramp_demo())
    d = m.to_dict()
    assert set(d) == {"format", "version", "columns", "params", "start", "goal", "duration_s",
                      "weights", "demonstration", "meta"}
    assert d["start"] == {"a": 0.0, "b": 5.0}
    assert d["goal"] == {"a": 10.0, "b": 5.0}
    assert d["duration_s"] == pytest.approx(1.0)
    demo = d["demonstration"]
    assert set(demo) == {"rate_hz", "dt_s", "n_samples", "values"}
    assert demo["rate_hz"] == pytest.approx(10.0)
    assert demo["dt_s"] == pytest.approx(0.1)
    assert demo["n_samples"] == 11
    assert demo["values"]["a"] == pytest.approx(list(np.linspace(0, 10, 11)))


def _bad(good: dict, path: str, value) -> dict:
    """`good` (deep-copied through JSON) with the key at dotted `path` set (or, for the
    sentinel `...`, removed)."""
    d = json.loads(json.dumps(good))
    *parents, last = path.split(".")
    node = d
    for k in parents:
        node = node[k]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return d


def test_from_dict_names_the_model_by_default_and_the_format_it_found(model: DMP):
    with pytest.raises(InputError) as ei:
        DMP.from_dict({"format": "other"})
    assert ei.value.source == "model"
    assert ei.value.message == "not a DMP model (format 'other', expected 'zeno-session.dmp')"
    with pytest.raises(InputError) as ei:
        DMP.from_dict([1, 2], "m.json")
    assert ei.value.message == "not a DMP model (format 'list', expected 'zeno-session.dmp')"
    assert ei.value.source == "m.json"


@pytest.mark.parametrize(("path", "value", "message"), [
    ("columns", [], "columns must be distinct joint names"),
    ("columns", ["right_alpha", "right_alpha", "right_gamma", "right_theta"],
     "columns must be distinct joint names"),
    ("columns", [1, 2, 3, 4], "columns must be distinct joint names"),
    ("params.method", "magic", "params.method must be one of forcing, trajectory"),
    ("params.n_basis", 24, "weights must have 24 values per joint"),
    ("demonstration.dt_s", 0.0, "demonstration.dt_s must be positive"),
    ("demonstration.dt_s", -0.01, "demonstration.dt_s must be positive"),
    ("demonstration.dt_s", math.inf, "demonstration.dt_s must be positive"),
    ("demonstration.values", {c: [1.0, 2.0, 3.0, 4.0] for c in RIGHT},
     "demonstration must have at least 5 samples"),
    ("weights.right_beta", [math.nan] * 25, "weights and demonstration must be finite numbers"),
    ("demonstration.values.right_gamma", [math.inf] * 301,
     "weights and demonstration must be finite numbers"),
    ("meta", [1], "meta must be an object"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_each_malformed_model_is_refused_in_words(model: DMP, path, value, message):
    with pytest.raises(InputError) as ei:
        DMP.from_dict(_bad(model.to_dict(), path, value), "m.json")
    assert ei.value.source == "m.json"
    assert ei.value.message == f"malformed DMP model: {message}"


def test_a_model_without_a_method_is_a_thesis_fit_and_five_samples_are_enough(model: DMP):
    """Model files written before `method` existed load as the thesis' forcing fit; a
    demonstration of exactly MIN_SAMPLES = 5 samples is a valid model, and meta may be
    absent or null."""
    back = DMP.from_dict(_bad(model.to_dict(), "params.method", ...))
    assert back.params["method"] == "forcing"
    d = _bad(model.to_dict(), "demonstration.values",
             {c: [1.0, 2.0, 3.0, 4.0, 5.0] for c in RIGHT})
    assert len(DMP.from_dict(d).demo_time_s) == 5
    assert DMP.from_dict(_bad(model.to_dict(), "meta", None)).meta == {}


@pytest.mark.parametrize(("name", "content", "message"), [
    ("folder.json", None, "is a directory, not a DMP model file (JSON)"),
    ("binary.json", b"\x00\x01{}", "binary data, not a DMP model file (JSON)"),
    ("latin1.json", '{"a": "\xe9t\xe9"}'.encode("latin-1"),
     "not text (not UTF-8), not a DMP model file (JSON)"),
])
def test_load_says_what_the_file_should_have_been(tmp_path: Path, name, content, message):
    p = tmp_path / name
    if content is None:
        p.mkdir()
    else:
        p.write_bytes(content)
    with pytest.raises(InputError) as ei:
        DMP.load(p)
    assert ei.value.message == message


def test_load_of_text_that_is_not_json_says_a_dmp_model_was_expected(tmp_path: Path):
    p = tmp_path / "m.json"
    p.write_text("hello")
    with pytest.raises(InputError) as ei:
        DMP.load(p)
    assert re.fullmatch(r"not JSON \(.+\), not a DMP model", ei.value.message), ei.value.message


def test_with_width_keeps_the_models_record(model: DMP):
    """The refit comes from the same demonstration, so its source and preparation report
    travel with it (a saved refit still says where it came from)."""
    refit = model.with_width(300.0)
    assert refit.meta == model.meta
    assert refit.meta["demo"]["resampled"] is False


# -- rollout refusals ----------------------------------------------------------------------------
@pytest.mark.parametrize(("kw", "param", "message"), [
    ({"start": {"right_alpha": 2e5}}, "start",
     "start of right_alpha must be an angle from -100000 to 100000 degrees, not 200000"),
    ({"goal": {"right_beta": -1e6}}, "goal",
     "goal of right_beta must be an angle from -100000 to 100000 degrees, not -1e+06"),
    ({"goal_change": (1.0, {"right_theta": 3e5})}, "goal_change",
     "goal_change of right_theta must be an angle from -100000 to 100000 degrees, not 300000"),
    ({"range_scale": {"right_gamma": -0.5}}, "range_scale", "range_scale must be >= 0, not -0.5"),
])
def test_rollout_refusals_name_the_option(model: DMP, kw, param, message):
    with pytest.raises(ParameterError) as ei:
        model.rollout(**kw)
    assert ei.value.param == param
    assert str(ei.value) == message


@pytest.mark.parametrize(("kw", "message"), [
    ({"start": {"nope": 1.0}}, f"start: the model has no joint 'nope' (joints: {JOINTS})"),
    ({"goal": {"nope": 1.0}}, f"goal: the model has no joint 'nope' (joints: {JOINTS})"),
    ({"amplitude": {"nope": 1.0}},
     f"amplitude: the model has no joint 'nope' (joints: {JOINTS})"),
    ({"range_scale": {"nope": 1.0}},
     f"range_scale: the model has no joint 'nope' (joints: {JOINTS})"),
    ({"goal_change": (1.0, {"nope": 1.0})},
     f"goal_change: the model has no joint 'nope' (joints: {JOINTS})"),
    ({"start": [1.0, 2.0]}, "start must be a dict of joint -> value"),
    ({"goal": {"right_beta": math.nan}}, "goal: right_beta must be a finite number, not nan"),
    ({"amplitude": "big"}, "amplitude must be a finite number or a dict, not 'big'"),
    ({"amplitude": math.inf}, "amplitude must be a finite number or a dict, not inf"),
    ({"goal_change": (1.0,)}, "goal_change must be (t_s, {joint: goal})"),
    ({"goal_change": ("soon", {"right_beta": 1.0})}, "goal_change must be (t_s, {joint: goal})"),
    ({"goal_change": (-1.0, {"right_beta": 1.0})}, "goal change time must be >= 0 s, not -1.0"),
    ({"goal_change": (math.inf, {"right_beta": 1.0})},
     "goal change time must be >= 0 s, not inf"),
], ids=str)
def test_rollout_refusals_in_words(model: DMP, kw, message):
    with pytest.raises(ValueError) as ei:
        model.rollout(**kw)
    assert str(ei.value) == message


def test_a_goal_change_at_0_s_is_that_goal_from_the_start(model: DMP):
    """t_s = 0 is accepted (>= 0) and switches before the first step: the same run as the
    goal given up front (eq. 5 reads the goal only through g)."""
    a = model.rollout(goal_change=(0.0, {"right_beta": 12.0}))
    b = model.rollout(goal={"right_beta": 12.0})
    assert np.array_equal(a.trajectory.values, b.trajectory.values)


def test_range_scale_0_holds_the_joint_at_its_start(model: DMP):
    """r = 0 is allowed (r >= 0): start + 0 (unscaled - start) is the start, sample for
    sample (to rounding: the affine step's coefficients sum to 1 only in exact arithmetic),
    while the other joints move as without it."""
    ro = model.rollout(range_scale={"right_theta": 0.0})
    x = ro.trajectory.values
    np.testing.assert_allclose(x[:, 3], model.start["right_theta"], rtol=0, atol=1e-12)
    base = model.rollout().trajectory.values
    n = min(len(x), len(base))
    np.testing.assert_allclose(x[:n, :3], base[:n, :3], rtol=0, atol=1e-12)


# -- a diverging rollout ------------------------------------------------------------------------
def test_check_bounded_accepts_the_largest_angle_the_csv_holds():
    """A SPEC §3 CSV holds |angle| <= 1e5 (the reader refuses only beyond it), so exactly
    ±1e5 passes and the next float up does not."""
    w, f = np.ones((3, 2)), np.ones(2)
    _check_bounded(np.array([[1e5, -1e5]]), 0.1, ("a", "b"), w, f)
    with pytest.raises(ValueError, match="the rollout diverges: b leaves"):
        _check_bounded(np.array([[0.0, -np.nextafter(1e5, np.inf)]]), 0.1, ("a", "b"), w, f)


def test_check_bounded_names_the_first_sample_and_joint_out_of_range():
    """Finite angles beyond 1e5 count as well as non-finite ones; the message names the
    earliest bad sample (row 2 at dt = 0.25 s: t = 0.5 s), its joint and that joint's
    largest |weight x factor| (max(|3 x 2|, |-7 x 2|) = 14)."""
    x = np.array([[0.0, 0.0], [1.0, 2.0], [0.0, 2e5], [np.nan, np.inf]])
    w = np.array([[1.0, 3.0], [100.0, -7.0]])
    with pytest.raises(ValueError) as ei:
        _check_bounded(x, 0.25, ("a", "b"), w, np.array([5.0, 2.0]))
    assert str(ei.value) == (
        "the rollout diverges: b leaves ±100000 degrees at t = 0.5 s (its largest weight x "
        "amplitude is 14); the model's weights, or the amplitude, are too large for an angle")


def test_a_huge_amplitude_is_refused_before_it_is_written(model: DMP):
    """amplitude 1e5 on a model whose excursions are tens of degrees drives the angles far
    past 1e5 degrees while they stay finite: refused, naming a joint."""
    with pytest.raises(ValueError, match=r"^the rollout diverges: right_\w+ leaves ±100000 "):
        model.rollout(amplitude=1e5)


@pytest.mark.parametrize("value", [1e5, -1e5])
def test_a_start_or_goal_of_exactly_1e5_degrees_is_accepted(model: DMP, value):
    """The CSV holds |angle| <= 1e5, so the largest start and goal it holds are allowed (a
    run at 1e5 exactly reaches only that angle: its start or goal is not refused)."""
    ro = model.rollout(start={"right_alpha": value}, goal={"right_alpha": value},
                       amplitude={"right_alpha": 0.0}, max_time_factor=1.0)
    np.testing.assert_allclose(ro.trajectory.values[:, 0], value, rtol=1e-12)


# -- the demonstration ---------------------------------------------------------------------------
def test_fit_refuses_what_is_not_an_angle_trajectory():
    with pytest.raises(TypeError) as ei:
        DMP.fit([[0.0, 1.0]] * 10)
    assert str(ei.value) == "expected an AngleTrajectory, not list"


def test_a_demonstration_without_joints_is_refused_naming_its_source():
    t = np.arange(10) / 10
    traj = AngleTrajectory(t, (), np.zeros((10, 0)), {"source": "demo.csv"})
    with pytest.raises(InputError) as ei:
        DMP.fit(traj)
    assert (ei.value.source, ei.value.message) == ("demo.csv",
                                                   "demonstration has no joint columns")


def test_the_model_records_its_source_and_the_preparation():
    """meta names the demonstration's source ("demonstration" when it has none), and the
    report is the fit's docstring in numbers: 10 Hz, no gap, no wrap, not resampled."""
    named = DMP.fit(_ramp_demo().with_meta(source="trainer.csv"))
    assert named.meta["source"] == "trainer.csv"
    bare = DMP.fit(_ramp_demo())
    assert bare.meta["source"] == "demonstration"
    assert bare.meta["demo"] == {
        "filled_samples": {}, "unwrapped": {}, "resampled": False, "rate_hz": pytest.approx(10),
        "fill": "interior gaps linear in time, edges held at the nearest tracked value"}
    with pytest.raises(InputError) as ei:
        DMP.fit(AngleTrajectory(np.arange(4.0), ("a",), np.zeros(4)))
    assert ei.value.source == "demonstration"
    assert ei.value.message == "demonstration has 4 samples; a DMP fit needs at least 5"


def test_five_samples_and_five_tracked_with_half_missing_are_enough():
    """The documented limits are inclusive: a demonstration of 5 samples, and a joint tracked
    in 5 of 10 samples (50 % missing is "at most half"), both fit."""
    t = np.arange(5) / 10
    assert len(DMP.fit(AngleTrajectory(t, ("a",), 3 * t)).demo_time_s) == 5
    t = np.arange(10) / 10
    vals = 3 * t
    vals[5:] = np.nan  # 5 tracked, the last 5 held at the last tracked value
    m = DMP.fit(AngleTrajectory(t, ("a",), vals))
    assert m.meta["demo"]["filled_samples"] == {"a": 5}
    np.testing.assert_array_equal(m.demo_values[5:, 0], np.full(5, 3 * 0.4))


def test_a_joint_with_four_tracked_samples_is_refused_even_at_half_missing():
    t = np.arange(8) / 10
    vals = np.column_stack([t, t])
    vals[::2, 1] = np.nan  # 4 of 8 tracked: 50 % missing is allowed, 4 < 5 samples is not
    with pytest.raises(InputError) as ei:
        DMP.fit(AngleTrajectory(t, ("a", "b"), vals, {"source": "d.csv"}))
    assert ei.value.message == ("joint b is tracked in only 4 of 8 samples; a DMP fit needs "
                                "at least 5 and at most 50% missing")


def test_a_demonstration_that_resamples_to_four_samples_is_refused():
    """Times 0, 1 ms, then every 1 s to 3.001 s: the median step is 1 s, so the uniform grid
    holds floor(3.001 / 1) + 1 = 4 samples, fewer than a fit needs; one more second gives 5."""
    t = np.array([0.0, 0.001, 1.001, 2.001, 3.001])
    with pytest.raises(InputError) as ei:
        DMP.fit(AngleTrajectory(t, ("a",), t, {"source": "d.csv"}))
    assert (ei.value.source, ei.value.message) == (
        "d.csv", "demonstration resamples to 4 samples; a DMP fit needs at least 5")
    t = np.append(t, 4.001)
    m = DMP.fit(AngleTrajectory(t, ("a",), t))
    assert len(m.demo_time_s) == 5 and m.meta["demo"]["resampled"] is True


def test_jitter_of_four_nanoseconds_at_1_khz_is_resampled():
    """Uniform means every step within 1e-6 of the median (relative): 4 ns on a 1 ms step is
    4e-6, so a 1 kHz demonstration with that jitter is resampled onto the exact grid."""
    k = np.arange(201)
    t = k * 1e-3 + np.where(k % 2 == 1, 4e-9, 0.0)
    vals = 10 * np.sin(2 * np.pi * t / 0.2)
    m = DMP.fit(AngleTrajectory(t, ("a",), vals))
    assert m.meta["demo"]["resampled"] is True
    np.testing.assert_allclose(m.demo_time_s, k * 1e-3, rtol=0, atol=1e-12)
    # values within slope x jitter (314 deg/s x 4 ns) of linear interpolation
    np.testing.assert_allclose(m.demo_values[:, 0], np.interp(m.demo_time_s, t, vals),
                               rtol=0, atol=1.3e-6)
    # without the jitter the same times are uniform
    assert DMP.fit(AngleTrajectory(k * 1e-3, ("a",), vals)).meta["demo"]["resampled"] is False


@pytest.mark.parametrize(("kw", "param"), [
    ({"D": math.nan, "phase": "cubic"}, "D"),
    ({"width": 0.0, "phase": "cubic"}, "width"),
])
def test_with_two_bad_parameters_the_first_checked_is_named(kw, param):
    """`fit` checks every given parameter, in the order n_basis, alpha, K, D, width, phase,
    before it fills in the defaults of D and width: a bad D or width is named even when the
    phase is bad too (the CLI reports one option)."""
    with pytest.raises(ParameterError) as ei:
        DMP.fit(_ramp_demo(), **kw)
    assert ei.value.param == param


def test_a_bad_method_is_refused_listing_the_methods():
    with pytest.raises(ParameterError) as ei:
        DMP.fit(_ramp_demo(), method="magic")
    assert ei.value.param == "method"
    assert str(ei.value) == "method must be one of forcing, trajectory, not 'magic'"


def test_a_model_built_from_integer_lists_is_its_saved_and_loaded_copy(tmp_path: Path):
    """The constructor stores float arrays and a tuple of columns, whatever it is given, so a
    model built in memory equals its own save -> load round trip, dtype included."""
    n, N = 6, 2
    params = {"n_basis": N, "alpha": 1.0, "K": 100.0, "D": 20.0, "phase": "linear",
              "width": 4.0, "method": "forcing"}
    m = DMP(["a", "b"], params, [[1, 2], [3, 4]], list(range(n)),
            [[i, 2 * i] for i in range(n)])
    assert m.columns == ("a", "b")
    m.save(tmp_path / "m.json")
    back = DMP.load(tmp_path / "m.json")
    assert back.columns == m.columns
    for name in ("weights", "demo_time_s", "demo_values"):
        a, b = getattr(m, name), getattr(back, name)
        assert a.dtype == b.dtype == np.float64, name
        np.testing.assert_array_equal(a, b)


# -- the parameters ------------------------------------------------------------------------------
@pytest.mark.parametrize(("kw", "param", "message"), [
    ({"n_basis": 0}, "n_basis", "n_basis must be a positive integer, not 0"),
    ({"n_basis": True}, "n_basis", "n_basis must be a positive integer, not True"),
    ({"n_basis": 501}, "n_basis", "n_basis must be at most 500, not 501"),
    ({"alpha": -1.0}, "alpha", "alpha must be a positive finite number, not -1.0"),
    ({"K": math.inf}, "K", "K must be a positive finite number, not inf"),
    ({"K": 0.5}, "K", "K (stiffness) must be from 1 to 1e+06, not 0.5"),
    ({"K": 2e6}, "K", "K (stiffness) must be from 1 to 1e+06, not 2e+06"),
    ({"D": 2e4}, "D", "D (damping) must be above 0 and at most 10000, not 20000"),
    ({"width": "wide"}, "width", "width must be a positive finite number, not 'wide'"),
    ({"phase": "cubic"}, "phase", "phase must be one of linear, exponential, not 'cubic'"),
    ({"alpha": 1.02}, "alpha", "alpha must be at most 1 for the linear phase, not 1.02: the "
                               "phase would reach 0 (no forcing) before the demonstration ends"),
    ({"alpha": 1e6, "phase": "exponential"}, "alpha",
     "the basis centres coincide (alpha too small or too large for this phase): the basis "
     "widths are not finite"),
], ids=str)
def test_each_parameter_refusal_in_words(kw, param, message):
    """alpha = 1.02 (linear) still gives 25 distinct centres (only the last is clipped to 0),
    so it is the linear phase's own limit that refuses it."""
    with pytest.raises(ParameterError) as ei:
        DMP.fit(_ramp_demo(), **kw)
    assert (ei.value.param, str(ei.value)) == (param, message)


@pytest.mark.parametrize("kw", [
    {"n_basis": 1}, {"K": 1.0}, {"K": 1e6}, {"D": 1e4},
    {"alpha": 1.02, "phase": "exponential"}, {"n_basis": np.int64(3)}], ids=str)
def test_the_documented_parameter_limits_are_accepted(kw):
    """docs/dmp.md: N 1-500, K 1 to 1e6, D at most 1e4 (inclusive), alpha > 1 only limited
    for the linear phase; a numpy integer N is an integer."""
    m = DMP.fit(_ramp_demo(), **kw)
    assert m.weights.shape == (int(kw.get("n_basis", 25)), 2)
    assert np.all(np.isfinite(m.weights))


def test_a_model_file_with_500_basis_functions_loads(model: DMP):
    """N = 500 is the largest allowed (checked on loading as on fitting; a fit that large
    would only slow the suite down)."""
    d = model.to_dict()
    d["params"]["n_basis"] = 500
    d["weights"] = {c: [0.0] * 500 for c in RIGHT}
    assert DMP.from_dict(d).weights.shape == (500, 4)


# -- settling and the run's length (integrate_rollout) ------------------------------------------
def _still(n: int = 5, dt: float = 0.1, **fit) -> DMP:
    """A motionless demonstration (x = 5 deg throughout): every target of eq. (6) is 0, so the
    weights are 0 and the rollout stays at rest at x0 = g; it is settled wherever it is
    checked, which shows where the check starts."""
    t = np.arange(n) * dt
    return DMP.fit(AngleTrajectory(t, ("a",), np.full(n, 5.0)), **fit)


@pytest.mark.parametrize(("fit", "kw", "want_s"), [
    ({}, {}, 0.4),                                   # linear, alpha = 1: t = tau = 0.4 s
    ({"alpha": 0.5}, {}, 0.8),                       # linear: s = 0 at tau / alpha
    ({"phase": "exponential"}, {}, 0.4),             # exponential: s never 0, tau is used
    ({}, {"tau": 2.0}, 0.8),                         # tau_run = 2 x 0.4 s
    ({}, {"max_time_factor": 1.0}, 0.4),             # the phase end is the run's last sample
], ids=str)
def test_a_motionless_run_settles_exactly_at_the_phase_end(fit, kw, want_s):
    """docs/dmp.md: the settle check starts at the phase end (eq. 3: s = 0 at tau_run /
    alpha for the linear phase; tau_run for the exponential one) — not earlier, not later."""
    ro = _still(**fit).rollout(**kw)
    assert ro.settled_s == pytest.approx(want_s, rel=1e-12)
    assert ro.trajectory.time_s[-1] == pytest.approx(want_s, rel=1e-12)


def test_a_run_whose_phase_ends_after_the_cap_is_not_settled():
    """alpha = 0.5: the forcing acts until 2 tau = 0.8 s, after a 1.5 x tau = 0.6 s cap. The
    check never starts (docs/dmp.md), so even a run at rest ends at the cap with settled_s
    None: "settled" promises that nothing moves it afterwards, which the still active
    forcing does not."""
    ro = _still(alpha=0.5).rollout(max_time_factor=1.5)
    assert ro.settled_s is None
    assert ro.trajectory.time_s[-1] == pytest.approx(0.6, rel=1e-12)


def test_a_goal_change_after_the_phase_end_is_still_carried_out():
    """The check starts at the goal change when that is later than the phase end: a run at
    rest at 0.4 s must not stop there when its goal moves to 6 deg at 0.8 s."""
    ro = _still().rollout(goal_change=(0.8, {"a": 6.0}), max_time_factor=8.0)
    assert ro.settled_s is not None and ro.settled_s > 0.8
    assert abs(ro.trajectory.values[-1, 0] - 6.0) <= 0.1
    np.testing.assert_allclose(ro.trajectory.values[ro.trajectory.time_s < 0.8, 0], 5.0,
                               rtol=0, atol=1e-12)


def test_a_goal_change_smaller_than_the_tolerance_still_delays_the_check():
    """At rest at 5 deg, a goal moved to 5.05 deg at 0.8 s is within the 0.1 deg tolerance of
    where the run already is, but the check starts at the change (docs/dmp.md), so the run
    settles at 0.8 s, not at the phase end 0.4 s."""
    ro = _still().rollout(goal_change=(0.8, {"a": 5.05}))
    assert ro.settled_s == pytest.approx(0.8, rel=1e-12)


def test_a_goal_change_at_a_step_time_acts_from_that_step(model: DMP):
    """The new goal holds from t_s on (t >= t_s): with dt = 2^-7 s (one sub-step) t_s = 1 s is
    a step time, and the run equals the one switched an instant (one float) earlier, at
    which no step lies, sample for sample; it differs from switching a step later."""
    dt = 2.0 ** -7
    kw = {"dt": dt, "settle_tol_deg": 0.0}
    at = model.rollout(goal_change=(1.0, {"right_beta": 30.0}), **kw)
    assert at.meta["substeps"] == 1
    before = model.rollout(goal_change=(np.nextafter(1.0, 0.0), {"right_beta": 30.0}), **kw)
    assert np.array_equal(at.trajectory.values, before.trajectory.values)
    late = model.rollout(goal_change=(1.0 + dt / 2, {"right_beta": 30.0}), **kw)
    assert not np.array_equal(at.trajectory.values, late.trajectory.values)


def test_a_goal_change_at_the_end_of_the_run_is_refused(model: DMP):
    cap = 3.0 * (1.0 * model.duration)  # max_time_factor x tau x duration, 9 s
    with pytest.raises(ValueError) as ei:
        model.rollout(goal_change=(cap, {"right_beta": 1.0}))
    assert str(ei.value) == ("goal change at 9 s is after the end of the run (9 s = "
                             "max_time_factor x tau x duration)")


def _settle_energy(model: DMP, t: np.ndarray) -> np.ndarray:
    """(x - g)^2 + v^2 / K of the f = 0 critically damped rollout from the closed form
    (helpers.dmp_oracle), v = tau_run x' by a central difference of it (h = 1e-6 s)."""
    x0, g = np.array(list(model.start.values())), np.array(list(model.goal.values()))
    K, tau = model.params["K"], model.duration

    def x(tt):
        return closed_form_f0(tt, x0, g, K, tau)[:, 0]

    v = tau * (x(t + 1e-6) - x(t - 1e-6)) / 2e-6
    return (x(t) - g[0]) ** 2 + v ** 2 / K


@pytest.mark.parametrize("k_want", [340, 376, 377])
def test_the_first_settled_sample_is_the_closed_forms(k_want):
    """With f = 0 and D = 2 sqrt(K) the settle quantity is known in closed form; after the
    phase end (sample 300 of a 0.01 s, 3 s demonstration) it only falls. With the tolerance
    between its values at samples k - 1 and k, the run settles at sample k exactly —
    whichever part of the run k falls in (the run is integrated in pieces of tau / 4 = 75
    samples after the phase end: 376 is the first sample of the second piece)."""
    demo = smooth_demo(301, 3.0).select(["right_theta"])  # 5 -> 35 deg, rest to rest
    fitted = DMP.fit(demo)
    m = DMP(fitted.columns, fitted.params, np.zeros_like(fitted.weights), fitted.demo_time_s,
            fitted.demo_values, fitted.meta)
    t = np.arange(k_want - 1, k_want + 1) * 0.01
    e_before, e_at = _settle_energy(m, t)
    assert e_before > 1.02 * e_at  # a clear step for the tolerance to fall in
    tol = math.sqrt(math.sqrt(e_before * e_at))
    ro = m.rollout(settle_tol_deg=tol)
    assert ro.settled_s == pytest.approx(k_want * 0.01, rel=1e-12)


# the step budget: a motionless 1-joint model, N = 1, demonstration 1 s
def test_exactly_a_million_steps_are_allowed_and_one_more_is_not():
    """MAX_STEPS = 1,000,000 RK4 sub-steps over the whole allowed run (cap / dt x sub-steps).
    dt = 2^-20 s and tau_run = 250,000 dt, so a 4 x tau_run cap is exactly 1,000,000 steps of
    one sub-step each (omega h = 10 / 250,000); a cap of 4.000004 x tau_run is 1,000,001."""
    m = _still(5, 0.25, n_basis=1)
    dt = 2.0 ** -20
    tau = 250_000 * dt  # m.duration is 1 s
    ro = m.rollout(tau=tau, dt=dt, max_time_factor=4.0)
    assert ro.meta["substeps"] == 1
    assert ro.settled_s == pytest.approx(tau, rel=1e-12)
    with pytest.raises(ValueError, match=r"^the rollout would take 1,000,001 integration steps"):
        m.rollout(tau=tau, dt=dt, max_time_factor=4.000004)


def test_the_step_budget_message_counts_sub_steps():
    """K = 1e6 over tau_run = 2 s with dt = 2^-12 s: omega h = 1000 / 2 x 2^-12 = 0.12 per
    sample, so 2 sub-steps; a 64 x tau_run = 128 s cap is 524,288 samples, 1,048,576 steps."""
    m = _still(5, 0.25, n_basis=1, K=1e6)
    with pytest.raises(ValueError) as ei:
        m.rollout(tau=2.0, dt=2.0 ** -12, max_time_factor=64.0)
    assert str(ei.value) == ("the rollout would take 1,048,576 integration steps (limit "
                             "1,000,000): dt = 0.000244141 s is too small or max_time_factor "
                             "= 64 too large")


@pytest.mark.parametrize(("demo_n", "T", "fit", "want"), [
    (31, 3.0, {"K": 400.0, "D": 40.0, "n_basis": 2}, 7),  # omega h = 20 x 0.1 / 3 = 0.67 -> 7
    (301, 3.0, {"D": 1e4}, 34),                           # D h / tau = 1e4 x 0.01 / 3 = 33.3
    (31, 3.0, {"K": 1.0}, 4),     # 4 per basis spacing: 4 x 24 x 0.1 / 3 = 3.2 -> 4
    (96, 0.95, {"K": 1.0}, 2),    # 4 x 24 x 0.01 / 0.95 = 1.01 -> 2
    (31, 3.0, {"K": 1.0, "phase": "exponential"}, 15),  # x alpha = ln 100: 14.7 -> 15
    (31, 3.0, {"K": 1.0, "phase": "exponential", "n_basis": 2}, 1),  # 4 x 1 x 4.6 / 30: 0.61
], ids=str)
def test_the_sub_steps_follow_the_three_documented_rules(demo_n, T, fit, want):
    """docs/dmp.md "Integration": sub-steps per output sample so that omega h <= 0.1 (omega
    = sqrt(K) / tau_run), D h / tau_run <= 1 and 4 (N - 1) alpha h / tau_run <= 1 (at least 4
    steps per basis spacing, alpha times more for a phase that starts alpha times faster),
    the largest of the three; each case is one rule binding, worked by hand."""
    m = DMP.fit(smooth_demo(demo_n, T).select(["right_theta"]), **fit)
    assert m.rollout().meta["substeps"] == want


def test_a_heavily_damped_model_stays_between_start_and_goal():
    """D = 1e4 (the largest allowed) with K = 100: an overdamped spring following the start ->
    goal line (f = 0) never overshoots, so every sample lies between start and goal; RK4
    without the D h / tau <= 1 rule (33 per sample here) would blow up."""
    demo = smooth_demo(301, 3.0).select(["right_theta"])
    fitted = DMP.fit(demo, D=1e4)
    m = DMP(fitted.columns, fitted.params, np.zeros_like(fitted.weights), fitted.demo_time_s,
            fitted.demo_values, fitted.meta)
    x = m.rollout(settle_tol_deg=0.0).trajectory.values[:, 0]
    assert np.all((x >= 5.0 - 1e-9) & (x <= 35.0 + 1e-9))
    assert np.all(np.diff(x) >= -1e-9)  # and rises monotonically towards the goal


def test_settle_tol_0_means_exactly_at_the_goal_at_rest():
    """(x - g)^2 + v^2 / K <= tol^2 is inclusive: a model of a demonstration held at 0 deg
    stays at exactly 0 (every term of eq. 5 is 0), so it settles at the phase end even with
    tol = 0."""
    t = np.arange(5) * 0.1
    m = DMP.fit(AngleTrajectory(t, ("a",), np.zeros(5)))
    assert m.rollout(settle_tol_deg=0.0).settled_s == pytest.approx(0.4, rel=1e-12)


def test_a_run_that_never_settles_ends_exactly_at_the_cap(model: DMP):
    """settle_tol 0 on a moving model: the run is every sample up to max_time_factor x
    tau_run, 3 x 3 s at 0.01 s: 901 samples, the last at 9 s."""
    ro = model.rollout(settle_tol_deg=0.0)
    assert ro.settled_s is None
    assert len(ro.trajectory) == 901
    assert ro.trajectory.time_s[-1] == pytest.approx(9.0, rel=1e-12)


# -- the equations one by one (dmp_equations) ----------------------------------------------------
def test_phase_end_is_tau_over_alpha_for_the_linear_phase_only():
    """eq. (3): the linear s = 1 - alpha t / tau reaches 0 at t = tau / alpha; the exponential
    phase never does, so tau stands in."""
    assert E.phase_end(2.0, 0.5, "linear") == 4.0
    assert E.phase_end(2.0, 4.0, "linear") == 0.5
    assert E.phase_end(2.0, 0.5, "exponential") == 2.0


def test_float32_times_and_centres_are_computed_in_double_precision():
    """A caller's float32 arrays (times read as float32, say) give the float64 results: the
    phase, the widths and the basis are not rounded to single precision on the way."""
    t = np.linspace(0.0, 3.0, 31)
    t32 = t.astype(np.float32)
    for kind in ("linear", "exponential"):
        want = E.phase(t32.astype(np.float64), 3.0, 0.7, kind)
        got = E.phase(t32, 3.0, 0.7, kind)
        assert got.dtype == np.float64
        np.testing.assert_array_equal(got, want)
    c32 = E.basis_centers(7, math.log(100), "exponential").astype(np.float32)
    got = E.basis_widths(c32, 30.0)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, E.basis_widths(c32.astype(np.float64), 30.0))
    s32 = np.linspace(0.0, 1.0, 13, dtype=np.float32)
    h32 = got.astype(np.float32)
    psi = E.basis(s32, c32, h32)
    assert psi.dtype == np.float64
    np.testing.assert_array_equal(psi, E.basis(s32.astype(np.float64), c32.astype(np.float64),
                                               h32.astype(np.float64)))


def test_one_basis_function_is_allowed_and_none_is_not():
    assert E.basis_centers(1).tolist() == [1.0]  # the phase at t = 0
    with pytest.raises(ValueError) as ei:
        E.basis_centers(0)
    assert str(ei.value) == "n_basis must be at least 1, not 0"


def test_default_width_for_one_and_two_basis_functions():
    """h = 4 ln 2 (n - 1)^2 with n - 1 at least 1: 4 ln 2 for n = 2 (centres 1 and 0 cross at
    half height: exp(-4 ln 2 x 0.5^2) = 1/2) and for n = 1."""
    assert E.default_width(2) == pytest.approx(4 * math.log(2))
    assert E.default_width(1) == pytest.approx(4 * math.log(2))
    assert math.exp(-E.default_width(2) * 0.5 ** 2) == pytest.approx(0.5)
    assert DMP.fit(_ramp_demo(), n_basis=2).params["width"] == pytest.approx(4 * math.log(2))


def test_basis_widths_rescale_by_the_squared_spacing_ratio():
    """Two centres 0.5 apart (not the linear alpha = 1 spacing 1/(n-1) = 1): each h_i = h x
    (1 / 0.5)^2 = 4 h; one centre keeps h as it is."""
    np.testing.assert_allclose(E.basis_widths(np.array([1.0, 0.5]), 10.0), [40.0, 40.0])
    one = E.basis_widths(np.array([1.0]), 7.0)
    assert one.shape == (1,) and one.dtype == np.float64 and one[0] == 7.0


@pytest.mark.parametrize("width", [0.0, -1.0, math.inf, math.nan])
def test_basis_widths_refuse_a_width_that_is_not_positive_and_finite(width):
    with pytest.raises(ValueError) as ei:
        E.basis_widths(np.array([1.0, 0.5, 0.0]), width)
    assert str(ei.value) == f"basis width h must be a positive number, not {width}"


@pytest.mark.parametrize("centers", [[1.0, 1.0, 0.5], [0.5, 1e-300, 0.0]],
                         ids=["coincide", "1e-300-apart"])
def test_coinciding_centres_are_refused_in_words_without_a_numpy_warning(centers):
    """A zero spacing divides by 0, a 1e-300 one overflows the square: both are reported as
    the ValueError, with no RuntimeWarning printed on the way."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError) as ei:
            E.basis_widths(np.array(centers), 10.0)
    assert str(ei.value) == ("the basis centres coincide (alpha too small or too large for "
                             "this phase): the basis widths are not finite")


def test_basis_normalises_every_row_on_its_own():
    """eq. (2)'s ratio psi_i / sum psi_j, one row per phase value: a row at a centre and a row
    far from every (very narrow) Gaussian both sum to 1 and put their weight on the nearest
    centre(s)."""
    c = E.basis_centers(25)
    h = np.full(25, 1e7)
    psi = E.basis(np.array([1.0, 0.5 / 24]), c, h)  # at c_0, and midway between c_23, c_24
    assert np.all(np.isfinite(psi))
    np.testing.assert_allclose(psi.sum(axis=1), 1.0)
    assert psi[0, 0] == pytest.approx(1.0)
    np.testing.assert_allclose(psi[1, 23:], [0.5, 0.5])


def test_forcing_term_and_fit_take_the_phase_as_a_column_or_a_scalar():
    """s may come as (T,), (T, 1) or a scalar, as forcing_target takes it: the same f."""
    c, h = np.array([1.0, 0.0]), np.array([1.0, 1.0])
    w = np.array([[2.0], [4.0]])
    f_row = E.forcing_term(np.array([0.5, 1.0]), w, c, h)
    np.testing.assert_array_equal(E.forcing_term(np.array([[0.5], [1.0]]), w, c, h), f_row)
    assert E.forcing_term(0.5, w, c, h)[0, 0] == pytest.approx(1.5)  # test_dmp's hand value
    s = np.linspace(0, 1, 9)
    target = E.forcing_term(s, w, c, h)
    np.testing.assert_allclose(E.fit_weights(s[:, None], target, c, h), w, rtol=1e-9)


def test_step_map_is_rk4_of_the_linear_system_in_matrix_form():
    """For y' = M y + b(t), y = (x, v), M = [[0, 1/tau], [-K/tau, -D/tau]], b = (0, K q/tau),
    classical RK4 is y+ = R y + h/6 [(I + hM + h^2M^2/2 + h^3M^3/4) b(t) + (4I + 2hM +
    h^2M^2/2) b(t + h/2) + b(t + h)], R = I + hM + (hM)^2/2 + (hM)^3/6 + (hM)^4/24 (the
    stages k1..k4 expanded by hand)."""
    h, K, Dm, tau = 0.07, 100.0, 20.0, 1.3
    M = np.array([[0.0, 1 / tau], [-K / tau, -Dm / tau]])
    I2 = np.eye(2)
    hM = h * M
    R = I2 + hM + hM @ hM / 2 + hM @ hM @ hM / 6 + hM @ hM @ hM @ hM / 24
    b = np.array([0.0, K / tau])
    B = np.column_stack([h / 6 * (I2 + hM + hM @ hM / 2 + hM @ hM @ hM / 4) @ b,
                         h / 6 * (4 * I2 + 2 * hM + hM @ hM / 2) @ b, h / 6 * b])
    A_got, B_got = E.step_map(h, K, Dm, tau)
    assert A_got.shape == (2, 2) and B_got.shape == (2, 3)
    np.testing.assert_allclose(A_got, R, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(B_got, B, rtol=1e-13, atol=1e-15)


# -- the fits against the documented procedures --------------------------------------------------
def _quadratic(n: int, T: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * (T / (n - 1))
    return t, 3.0 + 4.0 * t ** 2  # x' = 8 t and x'' = 8 exactly


@pytest.mark.parametrize(("n", "n_basis", "phase"), [
    (20, 5, "linear"),         # 4 N samples: fitted on the samples themselves
    (11, 5, "linear"),         # fewer: the target interpolated onto 4 N = 20 points first
    (11, 5, "exponential"),
], ids=str)
def test_the_forcing_fit_is_eq6_on_exact_derivatives_then_least_squares(n, n_basis, phase):
    """docs/dmp.md "Fit": x' and x'' by second-order differences (exact for a quadratic, edges
    included), eq. (6) targets, linearly interpolated onto 4 N points when there are fewer
    samples, least squares on eq. (2). The expected weights use the quadratic's exact
    derivatives and np.interp."""
    t, x = _quadratic(n)
    fit = DMP.fit(AngleTrajectory(t, ("a",), x), n_basis=n_basis, phase=phase)
    p = fit.params
    tau = t[-1]
    s = E.phase(t, tau, p["alpha"], phase)
    f = E.forcing_target(x[:, None], 8 * t[:, None], np.full((n, 1), 8.0), s, x[0], x[-1],
                         p["K"], p["D"], tau)
    if n < 4 * n_basis:
        tf = np.linspace(0.0, tau, 4 * n_basis)
        f, s = np.interp(tf, t, f[:, 0])[:, None], E.phase(tf, tau, p["alpha"], phase)
    c = E.basis_centers(n_basis, p["alpha"], phase)
    want = E.fit_weights(s, f, c, E.basis_widths(c, p["width"]))
    np.testing.assert_allclose(fit.weights, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))


def _response(model: DMP) -> tuple[np.ndarray, np.ndarray]:
    """The tau = 1 rollout over the demonstration without forcing (x_base) and its response to
    each unit weight (R, one column per basis function), from rollouts alone: eq. (5) is
    affine in the weights, so rollout(w) = x_base + R w."""
    n = len(model.demo_time_s)

    def run(w):
        m = DMP(model.columns, model.params, w, model.demo_time_s, model.demo_values)
        return m.rollout(max_time_factor=1.0 + 1e-9, settle_tol_deg=0.0).trajectory.values[:n, 0]

    N = model.weights.shape[0]
    base = run(np.zeros((N, 1)))
    return base, np.column_stack([run(np.eye(N)[:, [i]]) - base for i in range(N)])


@pytest.mark.parametrize(("n", "fit", "rtol"), [
    (31, {"K": 400.0, "D": 40.0, "n_basis": 10}, 1e-9),  # 7 sub-steps (omega h)
    (31, {"K": 1.0}, 1e-6),                          # 4 sub-steps (basis spacing), cond 2e5
    (301, {"D": 1e4, "n_basis": 10}, 1e-9),          # 34 sub-steps (D h / tau)
    (31, {"phase": "exponential", "n_basis": 10}, 1e-9),
    (31, {"width": 5.0, "n_basis": 10}, 1e-5),       # wide: the 1e-8 cut-off decides
], ids=str)
def test_the_trajectory_fit_is_the_least_squares_of_the_rollout_itself(n, fit, rtol):
    """docs/dmp.md: method="trajectory" minimises |R w - (x - x_base)| for the rollout as
    `rollout` integrates it, dropping singular values below 1e-8 of the largest. Expected:
    numpy's pseudo-inverse (rcond 1e-8) of R built from N + 1 rollouts."""
    demo = smooth_demo(n, 3.0).select(["right_alpha"])
    m = DMP.fit(demo, method="trajectory", **fit)
    base, R = _response(m)
    want = np.linalg.pinv(R, rcond=1e-8) @ (m.demo_values[:, 0] - base)
    np.testing.assert_allclose(m.weights[:, 0], want, rtol=0,
                               atol=rtol * np.max(np.abs(want)))
