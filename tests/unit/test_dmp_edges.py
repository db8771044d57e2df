"""dmp.py and dmp_equations.py at their edges (issue 18: mutants the DMP tests left alive):
the model file's keys and every refusal of `DMP.load` / `from_dict` word for word, the
rollout's refusals naming the option they came from, the boundaries that are accepted, and
small cases whose expected numbers come from the thesis equations worked by hand."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from helpers.trajectories import smooth_demo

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
    {"n_basis": 1}, {"n_basis": 500}, {"K": 1.0}, {"K": 1e6}, {"D": 1e4},
    {"alpha": 1.02, "phase": "exponential"}, {"n_basis": np.int64(3)}], ids=str)
def test_the_documented_parameter_limits_are_accepted(kw):
    """docs/dmp.md: N 1-500, K 1 to 1e6, D at most 1e4 (inclusive), alpha > 1 only limited
    for the linear phase; a numpy integer N is an integer."""
    m = DMP.fit(_ramp_demo(), **kw)
    assert m.weights.shape == (int(kw.get("n_basis", 25)), 2)
    assert np.all(np.isfinite(m.weights))
