"""study/analysis.py step by step on hand-made observations (issue 18: mutants the study
tests left alive): the missing-cell notes, the order of the tables, the refusals of cleaning
and testing, the variance selection and eq. (10), and the sources of a removed value.

Every expected value is worked by hand in the test (no file, no earlier run).
"""

from __future__ import annotations

import pytest
from scipy import stats as sps

from zeno_session.errors import InputError
from zeno_session.study.analysis import (
    JointTable,
    _missing_cells,
    analyse,
    clean_table,
    select_by_variance,
    sort_tables,
    welch_table,
)
from zeno_session.study.inputs import Inputs, Observation
from zeno_session.study.robot import RobotMotion


def obs(subject, weight, dtw, *, joint="beta", gesture="wave", hand="right", source="a.csv",
        row=1):
    return Observation(subject, gesture, hand, float(weight), joint, float(dtw), source, row)


def table(values, *, gesture="wave", hand="right", joint="beta"):
    """A sorted JointTable of {load: {subject: dtw}} (subjects in natural order)."""
    loads = sorted(values)
    subjects = sorted({s for col in values.values() for s in col},
                      key=lambda s: int(s[1:]))
    return JointTable(gesture, hand, joint, loads, subjects, {w: values[w] for w in loads})


# -- missing cells ----------------------------------------------------------------------------
def test_a_missing_cell_names_each_file_and_subject():
    t = table({0.0: {"S1": 1.0, "S2": 2.0, "S3": 3.0}, 5.0: {"S1": 4.0}})
    observations = [obs("S1", 0, 1.0), obs("S2", 0, 2.0, source="b.csv"),
                    obs("S2", 0, 2.0, source="c.csv"),   # only the first file is named
                    obs("S3", 0, 3.0, source="a.csv"), obs("S1", 5, 4.0)]
    problems = []
    _missing_cells([t], observations, problems)
    assert [(p.source, p.message, p.column) for p in problems] == [
        ("b.csv", "wave (right): no value at 5 lb for subject S2 (missing cell); the column is "
                  "analysed without them", "beta"),
        ("a.csv", "wave (right): no value at 5 lb for subject S3 (missing cell); the column is "
                  "analysed without them", "beta")]
    assert all(p.kind == "skipped" and p.rows == () for p in problems)


def test_missing_cells_of_one_file_are_one_note_cut_after_20_subjects():
    full = {f"S{i}": float(i) for i in range(1, 24)}
    t = table({0.0: dict(full), 2.5: {"S1": 1.0}})
    observations = [obs(s, 0, v) for s, v in full.items()]
    problems = []
    _missing_cells([t], observations, problems)
    [p] = problems
    shown = ", ".join(f"S{i}" for i in range(2, 22))
    assert p.message == (f"wave (right): no value at 2.5 lb for subjects {shown} (+2 more) "
                         "(missing cell); the column is analysed without them")
    # 21: one more
    t = table({0.0: {f"S{i}": 1.0 for i in range(1, 23)}, 5.0: {"S1": 1.0}})
    problems = []
    _missing_cells([t], [obs(f"S{i}", 0, 1.0) for i in range(1, 23)], problems)
    assert f"subjects {shown} (+1 more) (missing cell)" in problems[0].message
    # two: plural
    t = table({0.0: {"S1": 1.0, "S2": 1.0, "S3": 1.0}, 5.0: {"S1": 1.0}})
    problems = []
    _missing_cells([t], [obs(f"S{i}", 0, 1.0) for i in range(1, 4)], problems)
    assert "no value at 5 lb for subjects S2, S3 (missing cell)" in problems[0].message
    # exactly 20: no "more"
    t = table({0.0: {f"S{i}": 1.0 for i in range(1, 22)}, 5.0: {"S1": 1.0}})
    problems = []
    _missing_cells([t], [obs(f"S{i}", 0, 1.0) for i in range(1, 22)], problems)
    assert problems[0].message.endswith(f"subjects {shown} (missing cell); the column is "
                                        "analysed without them")


def test_no_missing_cell_no_note():
    t = table({0.0: {"S1": 1.0}, 5.0: {"S1": 2.0}})
    problems = ["kept"]
    _missing_cells([t], [obs("S1", 0, 1.0), obs("S1", 5, 2.0)], problems)
    assert problems == ["kept"]


# -- sorting ------------------------------------------------------------------------------------
def test_tables_by_hand_then_gesture_then_joint_with_natural_subject_order():
    cells = {("wave", "left", "alpha"): {5.0: {"S10": 1.0}, 0.0: {"S2": 2.0}},
             ("rub", "left", "theta"): {0.0: {"S1": 1.0}},
             ("wave", "right", "weighted"): {0.0: {"S1": 1.0}},
             ("wave", "right", "beta"): {0.0: {"S1": 1.0}},
             ("rub", "right", "gamma"): {},                      # nothing in it: no table
             ("arm", "right", "theta"): {0.0: {"S1": 1.0}}}
    tables = sort_tables(cells)
    assert [(t.hand, t.gesture, t.joint) for t in tables] == [
        ("right", "arm", "theta"), ("right", "wave", "beta"), ("right", "wave", "weighted"),
        ("left", "rub", "theta"), ("left", "wave", "alpha")]
    t = tables[-1]
    assert t.loads == [0.0, 5.0] and list(t.values) == [0.0, 5.0]
    assert t.subjects == ["S2", "S10"]
    assert t.values[5.0] == {"S10": 1.0}


# -- cleaning and testing ------------------------------------------------------------------------
def test_clean_table_keeps_fences_removed_values_and_refusals():
    # 0 lb holds 3 values: refused. Quartiles at the (n+1)/4 positions (thesis eq. 11-12)
    t = table({0.0: {"S1": 1.0, "S2": 2.0, "S3": 3.0},
               5.0: {"S1": 10.0, "S2": 11.0, "S3": 12.0, "S4": 13.0, "S10": 90.0, "S9": -60.0}})
    refused = []
    removed = clean_table(t, refused)                 # the thesis' k = 1.5 by default
    # 5 lb sorted: -60, 10, 11, 12, 13, 90 (n = 6): Q1 at 1.75 = -60 + 0.75 * 70 = -7.5,
    # Q3 at 5.25 = 13 + 0.25 * 77 = 32.25; IQR 39.75; fences -67.125 and 91.875: none out
    assert removed == [] and t.removed[5.0] == set()
    f = t.fences[5.0]
    assert (f.k, f.low, f.high) == (1.5, pytest.approx(-67.125), pytest.approx(91.875))
    assert t.fences[0.0] is None and t.cleaned(0.0) is None
    [r] = refused
    assert (r.gesture, r.hand, r.joint, r.weight_lb) == ("wave", "right", "beta", 0.0)
    assert r.message == ("not cleaned and not tested: only 3 values; the IQR rule needs at "
                         "least 4")
    refused = []
    removed = clean_table(t, refused, k=0.1)
    # k = 0.1: fences -7.5 - 3.975 = -11.475 and 32.25 + 3.975 = 36.225: S9 and S10 out,
    # listed in natural subject order
    f = t.fences[5.0]
    assert (f.q1, f.q3, f.n) == (pytest.approx(-7.5), pytest.approx(32.25), 6)
    assert t.removed[5.0] == {"S9", "S10"}
    assert [(x.subject, x.dtw, x.weight_lb, x.joint, x.sources) for x in removed] == [
        ("S9", -60.0, 5.0, "beta", ()), ("S10", 90.0, 5.0, "beta", ())]
    assert all(x.fences is f for x in removed)
    assert t.cleaned(5.0) == [10.0, 11.0, 12.0, 13.0]


def _cleaned(values, k=1.5):
    t = table(values)
    refused = []
    clean_table(t, refused, k=k)
    return t, refused


def test_welch_table_tests_each_load_against_0_lb_or_says_why_not():
    base = {"S1": 1.0, "S2": 2.0, "S3": 3.0, "S4": 4.0}
    high = {"S1": 5.0, "S2": 7.0, "S3": 6.0, "S4": 9.0}
    t, refused = _cleaned({0.0: base, 5.0: high, 10.0: {"S1": 1.0, "S2": 2.0, "S3": 3.0},
                           15.0: {s: 7.0 for s in base}})
    refused_before = len(refused)            # 10 lb: n = 3, refused by the cleaning
    out = welch_table(t, refused)
    assert [row[3] for row in out] == [5.0, 15.0]     # 10 lb skipped: refused by the cleaning
    g, h, j, w, res = out[0]
    assert (g, h, j, w) == ("wave", "right", "beta", 5.0)
    want = sps.ttest_ind([5, 7, 6, 9], [1, 2, 3, 4], equal_var=False, alternative="greater")
    assert res.t == pytest.approx(want.statistic, rel=1e-12)    # x = the load, x0 = 0 lb
    assert res.p == pytest.approx(want.pvalue, rel=1e-9)
    assert refused_before == 1
    # 15 lb: constant against a non-constant baseline is testable (no new refusal); both
    # constant is not
    assert len(refused) == 1 and out[1][4].t == pytest.approx(
        (7 - 2.5) / (sps.tvar([1, 2, 3, 4]) / 4) ** 0.5, rel=1e-12)
    t, refused = _cleaned({0.0: {s: 3.0 for s in base}, 5.0: {s: 3.0 for s in base},
                           10.0: high}, )
    t.joint = "theta"
    # 5 lb refused (both constant), 10 lb after it still tested
    assert [row[3] for row in welch_table(t, refused)] == [10.0]
    [r] = refused
    assert (r.gesture, r.hand, r.joint, r.weight_lb, r.message) == (
        "wave", "right", "theta", 5.0,
        "not tested: both groups are constant; the t statistic is undefined")


def test_welch_table_without_a_usable_baseline():
    four = {"S1": 1.0, "S2": 2.0, "S3": 3.0, "S4": 4.0}
    t, refused = _cleaned({5.0: four, 10.0: four})
    assert welch_table(t, refused) == []
    assert [(r.weight_lb, r.message) for r in refused] == [
        (5.0, "not tested: no 0 lb (baseline) column"),
        (10.0, "not tested: no 0 lb (baseline) column")]
    t, refused = _cleaned({0.0: {"S1": 1.0, "S2": 2.0}, 5.0: four, 10.0: four})
    refused = []
    assert welch_table(t, refused) == []
    assert [(r.weight_lb, r.message) for r in refused] == [
        (5.0, "not tested: the 0 lb column could not be cleaned"),
        (10.0, "not tested: the 0 lb column could not be cleaned")]
    assert all((r.gesture, r.hand, r.joint) == ("wave", "right", "beta") for r in refused)


# -- the variance selection (thesis §6.1.2 / §6.2, eq. 10) -----------------------------------
def _motion(var, rng):
    return RobotMotion(dict(zip(("alpha", "beta", "gamma", "theta"), var, strict=True)),
                       dict(zip(("alpha", "beta", "gamma", "theta"), rng, strict=True)), "r.csv")


def test_select_by_variance_by_hand():
    d = {"alpha": 1.0, "beta": 2.0, "gamma": 3.0, "theta": 4.0}
    rows = []
    for row, (hand, gesture) in enumerate([("left", "wave"), ("right", "wave"), ("right", "arm"),
                                           ("right", "arm"), ("left", "wave")], start=1):
        rows += [obs(f"S{row}", 0, d[j], joint=j, hand=hand, gesture=gesture, row=row)
                 for j in d]
        rows.append(obs(f"S{row}", 0, 99.0, joint="weighted", hand=hand, gesture=gesture,
                        row=row))
    robot = {
        # left wave: beta and gamma vary most; W = 10 and 30 -> (10*2 + 30*3) / 40 = 2.75
        ("a.csv", 1): _motion((1, 5, 9, 2), (1, 10, 30, 1)),
        ("a.csv", 5): _motion((1, 7, 3, 2), (1, 0, 0, 1)),        # ranges 0: not rebuilt
        # right wave: theta (8) and alpha (6); W 2 and 6 -> (2*1 + 6*4) / 8 = 3.25
        ("a.csv", 2): _motion((6, 1, 1, 8), (2, 1, 1, 6)),
        # right arm: mean variances alpha 2, beta 4, gamma 6, theta 3 -> gamma, beta
        ("a.csv", 3): _motion((1, 4, 8, 3), (1, 4, 1, 1)),        # (4*2 + 1*3) / 5 = 2.2
        ("a.csv", 4): _motion((3, 4, 4, 3), (1, 1, 1, 1)),
    }
    inputs = Inputs(observations=rows, robot=robot, files=["a.csv"])
    kept, chosen = select_by_variance(inputs, keep=2)
    # right hand first, gestures A-Z: (right, arm), (right, wave), (left, wave)
    assert [(s.hand, s.gesture, s.selected) for s in chosen] == [
        ("right", "arm", ("beta", "gamma")), ("right", "wave", ("alpha", "theta")),
        ("left", "wave", ("beta", "gamma"))]
    assert chosen[0].variances == {"alpha": 2.0, "beta": 4.0, "gamma": 6.0, "theta": 3.0}
    assert chosen[2].variances == {"alpha": 1.0, "beta": 6.0, "gamma": 6.0, "theta": 2.0}
    weighted = {o.row: o.dtw for o in kept if o.joint == "weighted"}
    assert weighted == pytest.approx({1: 2.75, 2: 3.25, 3: 2.2, 4: 2.5})
    assert [o.joint for o in kept].count("weighted") == 4       # the recorded 99s are gone
    rebuilt = next(o for o in kept if o.joint == "weighted" and o.row == 2)
    assert (rebuilt.subject, rebuilt.gesture, rebuilt.hand, rebuilt.source) == (
        "S2", "wave", "right", "a.csv")
    assert len(kept) == 4 * 5 + 4
    # the study keeps two joints unless told otherwise
    res = analyse(inputs, select_variance=True)
    assert [s.selected for s in res.selection] == [sel.selected for sel in chosen]


def test_select_by_variance_leaves_unselected_groups_and_incomplete_rows_alone():
    d = {"alpha": 1.0, "beta": 2.0, "gamma": 3.0, "theta": 4.0}
    # row 2 lacks beta and theta, row 4's robot does not move them: both come first in the
    # group and are passed over, rows 1 and 5 after them are rebuilt
    rows = [obs("S2", 0, 5.0, joint="alpha", row=2), obs("S2", 0, 99.0, joint="weighted", row=2)]
    rows += [obs("S4", 0, d[j], joint=j, row=4) for j in d]
    rows += [obs("S1", 0, d[j], joint=j, row=1) for j in d]
    rows.append(obs("S1", 0, 99.0, joint="weighted", row=1))
    rows += [obs("S5", 0, d[j], joint=j, row=5) for j in d]
    rows += [obs("S3", 0, 1.0, joint=j, gesture="rub", row=3) for j in d]
    rows.append(obs("S3", 0, 77.0, joint="weighted", gesture="rub", row=3))   # no robot: kept
    robot = {("a.csv", 2): _motion((1, 5, 1, 9), (1, 2, 1, 2)),
             ("a.csv", 4): _motion((1, 5, 1, 9), (1, 0, 1, 0)),
             ("a.csv", 1): _motion((1, 5, 1, 9), (1, 2, 1, 2)),
             # ranges below 1 degree still weigh: (0.25 * 2 + 0.5 * 4) / 0.75
             ("a.csv", 5): _motion((1, 5, 1, 9), (1, 0.25, 1, 0.5))}
    kept, chosen = select_by_variance(Inputs(observations=rows, robot=robot))   # keep 2
    assert [(s.gesture, s.selected) for s in chosen] == [("wave", ("beta", "theta"))]
    weighted = sorted((o.row, o.dtw) for o in kept if o.joint == "weighted")
    assert weighted == [(1, pytest.approx((2 * 2 + 2 * 4) / 4)), (3, 77.0),
                        (5, pytest.approx((0.25 * 2 + 0.5 * 4) / 0.75))]
    # keep 1: theta alone, each row's weighted score is its theta value
    kept, chosen = select_by_variance(Inputs(observations=rows, robot=robot), keep=1)
    assert chosen[0].selected == ("theta",)
    assert sorted((o.row, o.dtw) for o in kept if o.joint == "weighted") == [
        (1, 4.0), (3, 77.0), (5, 4.0)]


def test_analyse_asks_for_the_robot_series_by_file():
    o = [obs("S1", 0, 1.0)]
    with pytest.raises(InputError) as err:
        analyse(Inputs(observations=o, files=["x/scores.csv"]), select_variance=True)
    assert err.value.source == "x/scores.csv"
    assert err.value.message == ("--select-by-variance needs the robot trajectories of the "
                                 "scored takes, and none was found in the session folders")
    with pytest.raises(InputError) as err:
        analyse(Inputs(observations=o), select_variance=True)
    assert str(err.value).startswith("study: ")


def test_a_removed_value_is_traced_to_every_file_and_row():
    # 0 lb: 10, 11, 12, 13 and S5 = 100 twice (two rows of b.csv, averaged to 100):
    # n = 5, Q1 at 1.5 = 10.5, Q3 at 4.5 = 56.5 -> with k = 0.1 the high fence is 61.1
    rows = [obs(f"S{i}", 0, 9.0 + i, row=i) for i in range(1, 5)]
    rows += [obs("S5", 0, 100.0, source="b.csv", row=7), obs("S5", 0, 100.0, source="b.csv",
                                                               row=9)]
    rows += [obs(f"S{i}", 5, 20.0, row=10 + i) for i in range(1, 6)]   # IQR 0: none out
    res = analyse(Inputs(observations=rows, files=["a.csv", "b.csv"]), iqr_k=0.1)
    [r] = [x for x in res.removed if x.weight_lb == 0.0]
    assert (r.subject, r.dtw, r.sources) == ("S5", 100.0, ("b.csv:7", "b.csv:9"))
    assert any(p.kind == "averaged" and p.source == "b.csv" for p in res.problems)
    [t] = res.tests
    assert (t.n, t.n_0) == (5, 4)


def test_the_averaged_note_names_the_file_of_the_first_value():
    rows = [obs("S1", 0, 1.0, source="a.csv", row=3), obs("S1", 0, 3.0, source="b.csv", row=8)]
    res = analyse(Inputs(observations=rows, files=["a.csv", "b.csv"]))
    [p] = [p for p in res.problems if p.kind == "averaged"]
    assert p.source == "a.csv" and p.column == "beta"
    assert p.message == ("subject S1 has 2 values for wave (right) at 0 lb (a.csv row 3; "
                         "b.csv row 8); their mean is used")
    assert res.tables[0].values[0.0] == {"S1": 2.0}
