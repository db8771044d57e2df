"""The study analysis (SPEC §9, thesis §5.1): IQR positions, Welch test, the thesis' own
tables, a whole study from session folders, and bad input that is reported, not dropped."""

from __future__ import annotations

import csv
import json
import math
import random
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from helpers.study import LOADS, TABLE_5_3, thesis_long_table, write_long, write_session
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from zeno_session.errors import InputError
from zeno_session.study import (
    TooFewValues,
    holm,
    iqr_fences,
    quartiles_exc,
    read_inputs,
    run_study,
    welch_greater,
    write_csv,
    write_plots,
    write_xlsx,
)
from zeno_session.study.report import json_text, summary_text
from zeno_session.trajectory import AngleTrajectory

# --------------------------------------------------------------------------- IQR positions

def test_quartiles_even_n_interpolate_between_neighbours():
    # n = 4: positions 1.25 and 3.75 (Excel QUARTILE.EXC({1,2,3,4}) = 1.25, 3.75)
    assert quartiles_exc([4, 1, 3, 2]) == (1.25, 3.75)
    # n = 8: positions 2.25 and 6.75 -> 3 + .25*(5-3), 11 + .75*(13-11)
    assert quartiles_exc([1, 3, 5, 7, 9, 11, 13, 15]) == (3.5, 12.5)


def test_quartiles_odd_n_hit_whole_positions():
    # n = 7: positions 2 and 6 exactly; n = 5: positions 1.5 and 4.5
    assert quartiles_exc([7, 6, 5, 4, 3, 2, 1]) == (2.0, 6.0)
    assert quartiles_exc([10, 20, 30, 40, 50]) == (15.0, 45.0)


def test_quartiles_with_ties():
    # sorted [1, 2, 5, 5, 5, 9]: positions 1.75 -> 1 + .75*1; 5.25 -> 5 + .25*(9-5)
    assert quartiles_exc([5, 1, 5, 5, 2, 9]) == (1.75, 6.0)
    assert quartiles_exc([3, 3, 3, 3]) == (3.0, 3.0)


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_fewer_than_four_values_are_refused_with_a_clear_message(n):
    with pytest.raises(TooFewValues, match=rf"only {n} value.*at least 4"):
        iqr_fences([1.0] * n)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=4, max_size=60))
def test_quartiles_match_numpy_weibull_positions(values):
    # numpy's "weibull" method places the p-quantile at position p(n+1): QUARTILE.EXC
    q1, q3 = quartiles_exc(values)
    e1, e3 = np.percentile(values, [25, 75], method="weibull")
    assert q1 == pytest.approx(e1, rel=1e-12, abs=1e-6)
    assert q3 == pytest.approx(e3, rel=1e-12, abs=1e-6)


def test_fences_remove_strictly_outside_only():
    # sorted [10..16, 100], n = 8: Q1 = 11.25, Q3 = 15.75, IQR 4.5, fences 4.5 and 22.5
    f = iqr_fences([10, 11, 12, 13, 14, 15, 16, 100])
    assert (f.q1, f.q3, f.iqr, f.low, f.high) == (11.25, 15.75, 4.5, 4.5, 22.5)
    assert f.rejects(100) and f.rejects(4.49) and f.rejects(22.51)
    assert not f.rejects(22.5) and not f.rejects(4.5)  # on the fence is kept


# --------------------------------------------------------------------------- Welch t-test

def test_welch_by_hand():
    # x: mean 5/2, var 5/3; x0: mean 1/2, var 1/3; se² = 5/12 + 1/12 = 1/2 -> t = 2√2
    # df = (1/2)² / ((5/12)²/3 + (1/12)²/3) = 54/13; pooled SD 1, J = 1 − 3/23 -> g = 40/23
    r = welch_greater([1, 2, 3, 4], [0, 0, 1, 1])
    assert r.t == pytest.approx(2 * math.sqrt(2), rel=1e-14)
    assert r.df == pytest.approx(float(Fraction(54, 13)), rel=1e-14)
    assert r.hedges_g == pytest.approx(40 / 23, rel=1e-14)
    assert (r.n, r.n_0, r.mean, r.mean_0, r.mean_diff) == (4, 4, 2.5, 0.5, 2.0)
    ref = sps.ttest_ind([1, 2, 3, 4], [0, 0, 1, 1], equal_var=False, alternative="greater")
    assert r.p == pytest.approx(ref.pvalue, rel=1e-10)
    assert 0.01 < r.p < 0.03  # t(4.15) = 2.83 is one-tailed significant at 0.05, not 0.01
    # equal variances and n = 2 each: df = 2 however tiny the values (no underflow)
    tiny = welch_greater([0.0, 1e-149], [0.0, 1e-149])
    assert tiny.df == pytest.approx(2.0) and tiny.t == 0.0 and tiny.p == pytest.approx(0.5)


@pytest.mark.filterwarnings("ignore:Precision loss:RuntimeWarning")  # scipy, near-equal data
@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 500).map(lambda v: round(v, 6)), min_size=2, max_size=40),
       st.lists(st.floats(0, 500).map(lambda v: round(v, 6)), min_size=2, max_size=40))
def test_welch_matches_scipy(x, x0):
    # DTW-like values (6 decimals): at ~1e-149 scipy's df underflows (0/0) while ours holds
    if min(x) == max(x) and min(x0) == max(x0):
        with pytest.raises(TooFewValues):
            welch_greater(x, x0)
        return
    r = welch_greater(x, x0)
    ref = sps.ttest_ind(x, x0, equal_var=False, alternative="greater")
    assert r.t == pytest.approx(ref.statistic, rel=1e-7, abs=1e-9)
    assert r.df == pytest.approx(ref.df, rel=1e-7)
    assert r.p == pytest.approx(ref.pvalue, rel=1e-6, abs=1e-12)


def test_welch_refuses_groups_too_small_or_constant():
    with pytest.raises(TooFewValues, match="at least 2 values"):
        welch_greater([1.0], [1.0, 2.0])
    with pytest.raises(TooFewValues, match="constant"):
        welch_greater([2.0, 2.0], [1.0, 1.0])
    with pytest.raises(TooFewValues, match="constant"):
        welch_greater([0.1, 0.1, 0.1], [0.7, 0.7, 0.7])  # no rounding residue in the variance


def test_holm_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 -> 4·.005, 3·.01, max(.03, 2·.03), max(.06, 1·.04)
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == [1.0, 1.0]
    out = holm([math.nan, 0.02])
    assert math.isnan(out[0]) and out[1] == pytest.approx(0.02)


# --------------------------------------------------------------------------- thesis tables


def test_thesis_table_5_4_excerpt(tmp_path):
    """The 15-subject excerpt of Tables 5.3/5.4 (left-hand fist bump, weighted DTW).

    What we get on the excerpt, and how it compares with the thesis:
    - IQR rule on the 15 values per load removes nothing. The thesis' Table 5.4 blanks
      subject 13 at 5 lb (86.1781), but on these 15 values the 5 lb fences are
      Q1 = 45.52151, Q3 = 63.68365 -> [18.2783, 90.92686], so 86.18 stays: the thesis
      cleaned over all 56 subjects, whose quartiles the excerpt cannot reproduce.
    - 5 lb vs 0 lb: t = 2.159 (df 27.99, p = 0.0198, g = 0.77, Reject H0); with the thesis'
      blank applied t = 1.864 (df 26.73, p = 0.0367). The thesis reports t = 5.07 for all
      56 subjects; the excerpt gives a smaller t, in the same direction and also significant.
    - 10 lb: t = 1.359, p = 0.093, Not significant here (thesis Table 5.5, 56 subjects:
      Reject H0). 15 lb: t = 2.348, df 28.0, p = 0.0131, Reject H0 (thesis: Reject H0).
    """
    result = run_study([thesis_long_table(tmp_path / "thesis.csv")])
    weighted = {t.weight_lb: t for t in result.tests if t.joint == "weighted"}
    table = next(t for t in result.tables if t.joint == "weighted")
    assert table.subjects[:3] == ["subject 1", "subject 2", "subject 3"]
    assert table.subjects[-1] == "subject 15"  # natural order, not "subject 10" after 1
    f5 = table.fences[5.0]
    assert (f5.q1, f5.q3) == (45.52151, 63.68365)  # positions 4 and 12 of 15 values
    assert f5.low == pytest.approx(18.2783) and f5.high == pytest.approx(90.92686)
    assert not [r for r in result.removed if r.joint == "weighted"]

    t5, t10, t15 = weighted[5.0], weighted[10.0], weighted[15.0]
    assert (t5.n, t5.n_0) == (15, 15)
    col0 = [v[0] for v in TABLE_5_3]
    ref5 = sps.ttest_ind([v[1] for v in TABLE_5_3], col0, equal_var=False, alternative="greater")
    assert t5.t == pytest.approx(ref5.statistic, rel=1e-12)
    assert t5.t == pytest.approx(2.1586, abs=5e-4) and t5.p == pytest.approx(0.0198, abs=5e-4)
    assert t5.df == pytest.approx(27.99, abs=0.01)
    assert t5.effect_size == pytest.approx(0.767, abs=1e-3)
    assert t5.verdict == "Reject H0"
    assert t10.t == pytest.approx(1.3586, abs=5e-4) and t10.p == pytest.approx(0.0928, abs=5e-4)
    assert t10.verdict == "Not significant"
    assert t15.t == pytest.approx(2.3482, abs=5e-4) and t15.df == pytest.approx(28.0, abs=0.01)
    assert t15.p == pytest.approx(0.01308, abs=5e-5) and t15.verdict == "Reject H0"
    assert t5.mean_0 == pytest.approx(44.696351, abs=1e-6)

    # the thesis' own cleaned 5 lb column (subject 13 blank), tested by eq. 17
    thesis_5 = [v[1] for i, v in enumerate(TABLE_5_3) if i != 12]
    r = welch_greater(thesis_5, col0)
    assert (r.n, round(r.t, 3), round(r.df, 2), round(r.p, 4)) == (14, 1.864, 26.73, 0.0367)


def test_thesis_preset_decides_by_the_thesis_rejection_region(tmp_path):
    """--preset thesis: Reject H0 when t > 1.645 (§5.1.4), not when p < 0.05 with Welch's df.

    On the Table 5.4 excerpt the t values (scipy, independently) are 2.159, 1.359, 2.348:
    the same verdicts either way; a constructed pair with t between 1.645 and the small-df
    critical value shows where the two rules part.
    """
    path = thesis_long_table(tmp_path / "thesis.csv")
    res = run_study([path], critical_t=1.645)
    col0 = [v[0] for v in TABLE_5_3]
    for k, w in ((1, 5.0), (2, 10.0), (3, 15.0)):
        ref = sps.ttest_ind([v[k] for v in TABLE_5_3], col0, equal_var=False,
                            alternative="greater")
        t = next(x for x in res.tests if x.joint == "weighted" and x.weight_lb == w)
        assert t.t == pytest.approx(ref.statistic, rel=1e-12)
        assert t.reject == (ref.statistic > 1.645)
        assert t.to_json()["decision"] == "t > 1.645"
    # n = 4 vs 4: t = 1.8 > 1.645 but p(df = 6) > 0.05 -> the thesis rejects, p does not
    base = [10.0, 11.0, 12.0, 13.0]
    load = [v + 1.8 * math.sqrt(2 * (5 / 3) / 4) for v in base]  # t = 1.8 (variances 5/3)
    rows = [(f"S{i}", "g", "left", 0, "theta", a) for i, a in enumerate(base)]
    rows += [(f"S{i}", "g", "left", 5, "theta", b) for i, b in enumerate(load)]
    small = write_long(tmp_path / "small.csv", rows)
    ref = sps.ttest_ind(load, base, equal_var=False, alternative="greater")
    assert ref.statistic == pytest.approx(1.8) and ref.pvalue > 0.05
    by_p = run_study([small]).tests
    by_t = run_study([small], critical_t=1.645).tests
    assert [t.reject for t in by_p] == [False] and [t.reject for t in by_t] == [True]


def test_thesis_table_5_2_theta_outliers(tmp_path):
    """Table 5.2's theta excerpt (10 subjects): the IQR rule catches subject 7's 455.93.

    15 lb sorted: positions 2.75 and 8.25 -> Q1 = 99.95701 + .75·(102.72097 − 99.95701)
    = 102.02998, Q3 = 134.65111 + .25·(157.17472 − 134.65111) = 140.2820125; IQR 38.2520325;
    fences 44.651931 and 197.660061: 455.93224 (subject 7) and 36.82573 (subject 5) go.
    """
    result = run_study([thesis_long_table(tmp_path / "thesis.csv")])
    theta = next(t for t in result.tables if t.joint == "theta")
    f = theta.fences[15.0]
    assert f.q1 == pytest.approx(102.02998) and f.q3 == pytest.approx(140.2820125)
    assert f.low == pytest.approx(44.65193125) and f.high == pytest.approx(197.66006125)
    gone = {(r.subject, r.weight_lb, r.dtw) for r in result.removed if r.joint == "theta"}
    assert gone == {("subject 7", 15.0, 455.93224), ("subject 5", 15.0, 36.82573)}
    assert theta.cleaned(15.0) == [120.95605, 134.65111, 121.90624, 157.17472, 105.57343,
                                   99.95701, 108.48554, 102.72097]
    removed = next(r for r in result.removed if r.subject == "subject 7")
    # row of subject 7 / 15 lb in the long table: header, 60 weighted rows, 6 subjects × 4
    assert removed.sources == (f"{tmp_path / 'thesis.csv'}:{1 + 60 + 6 * 4 + 4}",)
    t15 = next(t for t in result.tests if t.joint == "theta" and t.weight_lb == 15.0)
    assert (t15.n, t15.n_0) == (8, 10)


# --------------------------------------------------------------------------- session folders

GESTURES = ("wave", "fist bump")
JOINT_COLS = ("Theta", "Gamma", "Beta", "Alpha")


def _study_folders(root: Path, n_subjects: int = 12, seed: int = 7) -> dict[tuple, float]:
    """Sessions where wave's DTW grows with load and fist bump's does not; returns truth."""
    rng = random.Random(seed)
    truth: dict[tuple, float] = {}
    for s in range(1, n_subjects + 1):
        code = f"P{s:02d}"
        takes = []
        for hand in ("right", "left"):
            for g in GESTURES:
                for load in LOADS:
                    base = 40 + (2.0 * load if g == "wave" else 0.0)
                    joints = {c: round(base + rng.gauss(0, 4) + 10 * k, 4)
                              for k, c in enumerate(JOINT_COLS)}
                    joints["Weighted"] = round(sum(joints[c] for c in JOINT_COLS) / 4, 4)
                    # a superseded retake first: must not count
                    takes.append({"gesture": g, "hand": hand, "load": load, "used": 0,
                                  "joints": {c: 9999 for c in joints}})
                    takes.append({"gesture": g, "hand": hand, "load": load, "joints": joints})
                    for c, v in joints.items():
                        truth[(code, g, hand, load, c.lower())] = v
        write_session(root / f"2026-12-14_{code}", code, takes)
    return truth


def test_whole_study_from_session_folders(tmp_path):
    root = tmp_path / "sessions"
    truth = _study_folders(root)
    (root / "2026-12-15_P99").mkdir()  # a session interrupted before its first score
    result = run_study([root])  # a sessions root: scanned one level down
    assert len(result.files) == 12 and not result.refused
    assert [p.text() for p in result.problems] == [
        f"{root / '2026-12-15_P99'}: no scores.csv (not a session, or no trial scored yet); "
        "folder skipped"]
    assert all(v < 9999 for t in result.tables for col in t.values.values() for v in col.values())
    # every test equals scipy on the cleaned columns built independently from the truth
    for t in result.tests:
        table = next(x for x in result.tables
                     if (x.gesture, x.hand, x.joint) == (t.gesture, t.hand, t.joint))
        col = {s: truth[(s, t.gesture, t.hand, int(t.weight_lb), t.joint)]
               for s in table.subjects}
        col0 = {s: truth[(s, t.gesture, t.hand, 0, t.joint)] for s in table.subjects}
        f, f0 = iqr_fences(list(col.values())), iqr_fences(list(col0.values()))
        x = [v for v in col.values() if not f.rejects(v)]
        x0 = [v for v in col0.values() if not f0.rejects(v)]
        ref = sps.ttest_ind(x, x0, equal_var=False, alternative="greater")
        assert (t.n, t.n_0) == (len(x), len(x0))
        assert t.t == pytest.approx(ref.statistic, rel=1e-12)
        assert t.p == pytest.approx(ref.pvalue, rel=1e-9)
    # 2 gestures × 2 hands × 5 joints × 3 loads
    assert len(result.tests) == 60
    wave = [t for t in result.tests if t.gesture == "wave"]
    fist = [t for t in result.tests if t.gesture == "fist bump"]
    assert all(t.verdict == "Reject H0" for t in wave)  # +10 lb per 5 lb, noise SD 4
    assert sum(t.reject for t in fist) <= 3  # no effect: a few false positives at most
    assert all(t.p_holm >= t.p for t in result.tests)
    assert all(t.reject for t in wave if t.weight_lb >= 10) and all(
        t.reject_holm for t in wave if t.weight_lb >= 10)


def test_session_study_equals_long_table_study(tmp_path):
    truth = _study_folders(tmp_path / "sessions", n_subjects=6, seed=3)
    long = write_long(tmp_path / "long.csv",
                      [(s, g, h, w, j, v) for (s, g, h, w, j), v in truth.items()])
    a = run_study([tmp_path / "sessions"])
    b = run_study([long])
    key = lambda t: (t.gesture, t.hand, t.joint, t.weight_lb)  # noqa: E731
    assert len(a.tests) == 60 and not a.refused  # 2 gestures × 2 hands × 5 joints × 3 loads
    assert [(key(t), t.t, t.df, t.p) for t in a.tests] == [(key(t), t.t, t.df, t.p)
                                                           for t in b.tests]


def test_outputs_workbook_csv_json_plots(tmp_path):
    result = run_study([thesis_long_table(tmp_path / "thesis.csv")])
    write_xlsx(result, tmp_path / "r.xlsx")
    write_csv(result, tmp_path / "r.csv")
    pngs = write_plots(result, tmp_path / "plots")
    from openpyxl import load_workbook

    wb = load_workbook(tmp_path / "r.xlsx", read_only=True)
    assert wb.sheetnames == ["summary", "fist bump left", "removed", "skipped", "inputs"]
    summary = [r for r in wb["summary"].iter_rows(values_only=True)]
    assert summary[1][:6] == ("Gesture", "Hand", "Joint", "5 lb", "10 lb", "15 lb")
    assert summary[2][:6] == ("fist bump", "left", "theta", "Reject H0", "Reject H0",
                              "Reject H0")
    assert ("fist bump", "left", "weighted", "Reject H0", "Not significant",
            "Reject H0") in [r[:6] for r in summary]
    sheet = list(wb["fist bump left"].iter_rows(values_only=True))
    heads = sheet[2]
    assert heads[0] == "weight lifted (lb)" and heads[1:5] == (0, 5, 10, 15)
    row7 = next(r for r in sheet if r[0] == "subject 7")
    # theta sorted 15 lb = 455.93224; theta cleaned 15 lb is blank (removed)
    width = 5  # 4 loads + spacer per block; blocks: theta, weighted (sorted), then cleaned
    assert row7[1 + 3] == 455.93224
    assert row7[1 + 2 * width + 3] is None and row7[1 + 2 * width + 2] == 38.25065
    removed = list(wb["removed"].iter_rows(values_only=True))
    assert {r[4] for r in removed[1:]} == {"subject 7", "subject 5"}
    wb.close()
    with open(tmp_path / "r.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(result.tests) == 6
    assert float(rows[0]["t"]) == result.tests[0].t  # repr round-trips exactly
    doc = json.loads(json_text(result))
    for t in doc["tests"]:
        assert {"gesture", "hand", "joint", "weight_lb", "n", "n_0", "mean", "mean_0", "t",
                "df", "p", "effect_size", "reject"} <= t.keys()
        assert isinstance(t["reject"], bool) and t["joint"] in ("theta", "weighted")
    assert len(doc["removed"]) == 2
    assert [p.name for p in pngs] == ["fist_bump_left.png"]
    assert pngs[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _square_robot(amps: dict[str, float], hand: str = "right") -> AngleTrajectory:
    """A robot series whose joints are square waves: population variance = amplitude² and
    range = 2 x amplitude, exactly."""
    n = 40
    sq = np.where(np.arange(n) % 10 < 5, 1.0, -1.0)
    cols = tuple(f"{hand}_{j}" for j in ("alpha", "beta", "gamma", "theta"))
    vals = np.column_stack([30.0 + amps[c.split("_")[1]] * sq for c in cols])
    return AngleTrajectory(np.arange(n) / 30.0, cols, vals)


def test_select_by_variance_uses_the_robot_variance_and_eq10_weights(tmp_path):
    # robot: beta ±20 or ±22 (variance 400 / 484), theta ±10 (100), alpha ±2 (4), gamma ±1 (1);
    # the DTW values vary most in alpha and gamma: a selection on the outcome would pick those
    rng = random.Random(1)
    truth = {}
    for s in range(1, 9):
        takes = []
        for w in LOADS:
            beta_amp = 20.0 if s % 2 else 22.0
            dtw = {"Alpha": 50 + rng.gauss(0, 30), "Gamma": 50 + 6 * w + rng.gauss(0, 20),
                   "Beta": 40 + w + rng.gauss(0, 2), "Theta": 30 + w + rng.gauss(0, 2),
                   "Weighted": 1.0}
            takes.append({"gesture": "wave", "hand": "right", "load": w, "joints": dtw,
                          "robot": _square_robot({"alpha": 2, "beta": beta_amp, "gamma": 1,
                                                  "theta": 10})})
            # eq. (10) by hand: W_beta = 2 x beta_amp, W_theta = 20
            truth[(f"P{s}", float(w))] = ((2 * beta_amp * dtw["Beta"] + 20 * dtw["Theta"])
                                         / (2 * beta_amp + 20))
        write_session(tmp_path / f"sess_{s}", f"P{s}", takes)
    result = run_study([tmp_path], select_by_variance=True)
    [sel] = result.selection
    assert sel.selected == ("beta", "theta")
    assert sel.variances == pytest.approx({"alpha": 4.0, "beta": (400 + 484) / 2,
                                           "gamma": 1.0, "theta": 100.0})
    weighted = next(t for t in result.tables if t.joint == "weighted")
    for w in LOADS:
        for subj, v in weighted.values[float(w)].items():
            assert v == pytest.approx(truth[(subj, float(w))], rel=1e-12)
    assert len(weighted.subjects) == 8
    # without the option the recorded Weighted column is used as it is
    plain = run_study([tmp_path])
    assert next(t for t in plain.tables if t.joint == "weighted").values[5.0]["P3"] == 1.0
    # keep 3: the third is alpha (variance 4 > gamma's 1), whatever its DTW does
    assert run_study([tmp_path], select_by_variance=True,
                     keep_joints=3).selection[0].selected == ("alpha", "beta", "theta")


def test_select_by_variance_needs_the_robot_trajectories(tmp_path):
    path = write_long(tmp_path / "t.csv", [("S1", "wave", "right", 0, "beta", 3.0)])
    with pytest.raises(InputError, match=r"robot's joint angles.*table holds no robot"):
        run_study([path], select_by_variance=True)
    write_session(tmp_path / "s1", "P1", [{"gesture": "wave", "hand": "right", "load": 0,
                                           "joints": {"Beta": 3.0, "Theta": 2.0}}])
    with pytest.raises(InputError, match="needs the robot trajectories"):
        run_study([tmp_path / "s1"], select_by_variance=True)


# --------------------------------------------------------------------------- bad input

def test_bad_cells_are_named_and_the_rest_is_analysed(tmp_path):
    rows = [(f"S{s}", "wave", "left", w, "theta", 10 + s + w) for s in range(1, 7)
            for w in (0, 5)]
    rows += [("S7", "wave", "left", 5, "theta", "abc"),      # non-numeric -> row 14
             ("S8", "wave", "left", -5, "theta", 3.0),        # unknown load -> row 15
             ("S9", "wave", "middle", 0, "theta", 3.0),       # bad hand -> row 16
             ("S9", "wave", "left", 0, "elbow", 3.0),         # bad joint -> row 17
             ("S10", "wave", "left", 0, "theta", ""),         # empty -> row 18
             ("S11", "wave", "left", 0, "theta", 12.0)]       # S11 has no 5 lb value
    path = write_long(tmp_path / "bad.csv", rows)
    result = run_study([path])
    texts = [p.text() for p in result.problems]
    src = str(path)
    assert f"{src}: row 14, column dtw: not a number: 'abc'; row skipped" in texts
    assert any(t.startswith(f"{src}: row 15, column weight_lb: unknown load -5 lb") for t in texts)
    assert any(t.startswith(f"{src}: row 16, column hand:") for t in texts)
    assert any(t.startswith(f"{src}: row 17, column joint:") for t in texts)
    assert f"{src}: row 18, column dtw: empty cell; row skipped" in texts
    assert (f"{src}: column theta: wave (left): no value at 5 lb for subject S11 (missing "
            "cell); the column is analysed without them") in texts
    [t] = result.tests
    assert (t.n, t.n_0) == (6, 7)
    doc = json.loads(json_text(result))
    assert len(doc["skipped"]) == len(result.problems) == 6


def test_known_loads_and_too_small_columns_are_refused_not_fatal(tmp_path):
    rows = [(f"S{s}", "wave", "right", w, "beta", 10 + s * (1 + w)) for s in range(1, 6)
            for w in (0, 5, 7)]
    rows += [(f"S{s}", "wave", "right", 10, "beta", 40 + s) for s in (1, 2, 3)]  # n = 3
    rows += [(f"S{s}", "rub", "right", 5, "beta", 40 + s) for s in range(1, 6)]  # no 0 lb
    path = write_long(tmp_path / "t.csv", rows)
    result = run_study([path], loads=[0, 5, 10, 15])
    assert any(p.column == "weight_lb" and "unknown load 7 lb (known loads: 0, 5, 10, 15)"
               in p.message and len(p.rows) == 5 for p in result.problems)
    refused = [r.text() for r in result.refused]
    assert ("wave (right) beta at 10 lb: not cleaned and not tested: only 3 values; the IQR "
            "rule needs at least 4") in refused
    assert "rub (right) beta at 5 lb: not tested: no 0 lb (baseline) column" in refused
    assert [(t.gesture, t.weight_lb) for t in result.tests] == [("wave", 5.0)]


def test_session_file_problems(tmp_path):
    good = tmp_path / "s" / "a1"
    for k in range(1, 6):  # subjects A1..A5, one session each; A1's Beta has bad cells
        write_session(tmp_path / "s" / f"a{k}", f"A{k}", [
            {"gesture": "wave", "hand": "right", "load": w,
             "joints": {"Theta": k + i + w, "Weighted": "",
                        "Beta": "x" if k == 1 and i == 0 else 2.0 + k + i * w}}
            for i in range(4) for w in (0, 5)])
    missing = tmp_path / "s" / "b"
    missing.mkdir()
    (missing / "scores.csv").write_text("session,subject,used,gesture,hand,Theta\nx,B,1,wave,"
                                        "right,3\n")
    result = run_study([tmp_path / "s"])
    texts = [p.text() for p in result.problems]
    scores = str(good / "scores.csv")
    assert f"{scores}: rows 2, 3, column Beta: not a number: 'x'; value skipped" in texts
    assert any(t.startswith(f"{scores}: rows 2, 3, 4, 5, 6, 7, 8, 9, column Weighted: empty")
               for t in texts)
    assert f"{missing / 'session.json'}: missing; the scores' subject column is used" in texts
    assert (f"{missing / 'scores.csv'}: missing column Weight Lifted; file skipped") in texts
    assert {t.joint for t in result.tests} == {"theta", "beta"}


def test_wholly_unusable_input_is_an_input_error(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("subject,gesture,hand,load,joint\nS1,wave,left,0,theta\n")
    with pytest.raises(InputError, match=r"t.csv: missing columns weight_lb, dtw; file "
                                         r"skipped \(no usable DTW"):
        run_study([path])
    with pytest.raises(InputError, match="no such file or folder"):
        run_study([tmp_path / "nope"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="not a session folder"):
        run_study([tmp_path / "empty"])
    with pytest.raises(InputError, match="no usable DTW value"):
        run_study([write_long(tmp_path / "e.csv", [])])


def test_xlsx_long_table_is_read(tmp_path):
    from openpyxl import Workbook

    wb = Workbook()
    ws = wb.active
    ws.append(["Subject", "Gesture", "Hand", "weight_lb", "Joint", "DTW"])
    for s in range(1, 6):
        for w in (0, 10):
            ws.append([f"S{s}", "wave", "L", w, "Theta", 10.0 + s + w])
    wb.save(tmp_path / "t.xlsx")
    inputs = read_inputs([tmp_path / "t.xlsx"])
    assert len(inputs.observations) == 10 and not inputs.problems
    assert {o.hand for o in inputs.observations} == {"left"}
    result = run_study([tmp_path / "t.xlsx"])
    [t] = result.tests
    assert t.mean - t.mean_0 == pytest.approx(10.0) and t.reject


# --------------------------------------------------------------------------- the real engine

@pytest.mark.slow
def test_study_of_sessions_written_by_zeno_session_run(tmp_path, assets):
    """Sessions written by `zeno-session run` (library gesture "wave", simulated robot):
    five pseudonymous subjects "imitate" with five different bundled recordings at 0 lb,
    and at 5 lb with the same recordings handed round one place. Each column then holds
    the same five DTW values in another order, so every test must give t = 0, p = 0.5."""
    from zeno_session.cli.main import main

    recs = sorted((assets / "recordings" / "labanotation-kinect-v2").glob("*.csv"))
    recs += sorted((assets / "recordings" / "msr-action3d").glob("*.txt"))
    assert len(recs) == 5
    root = tmp_path / "sessions"
    for load, shift in ((0, 0), (5, 1)):
        for k in range(5):
            rec = recs[(k + shift) % 5]
            assert main(["run", "--gesture-name", "wave", "--subject", str(rec), "--weight-lb",
                         str(load), "--subject-id", f"S0{k + 1}", "--fast", "--quiet",
                         "--out", str(root / f"S0{k + 1}_{load}lb")]) == 0
    result = run_study([root])
    assert len(result.files) == 10 and not result.refused
    engine = {}  # what the engine wrote, read with the csv module
    for f in result.files:
        with open(f, newline="") as fh:
            for row in csv.DictReader(fh):
                if row["used"] == "1":
                    for j in ("Theta", "Gamma", "Beta", "Alpha", "Weighted"):
                        if row[j]:
                            engine[(row["subject"], float(row["Weight Lifted"]), j.lower())] = \
                                float(row[j])
    seen = 0
    for table in result.tables:
        assert (table.gesture, table.hand) == ("wave", "right")
        assert table.subjects == ["S01", "S02", "S03", "S04", "S05"]
        for w, col in table.values.items():
            for s, v in col.items():
                assert v == engine[(s, w, table.joint)]
                seen += 1
        # the 5 lb column is the 0 lb column handed round by one subject
        assert [table.values[5.0][s] for s in table.subjects] == [
            table.values[0.0][s] for s in table.subjects[1:] + table.subjects[:1]]
    assert seen == len(engine) and {t.joint for t in result.tables} >= {"theta", "weighted"}
    assert len(result.tests) == len(result.tables)  # one test (5 vs 0 lb) per joint
    for t in result.tests:  # same multiset -> same fences -> same removals, same mean
        assert t.n == t.n_0 and t.t == pytest.approx(0.0, abs=1e-12)
        assert t.p == pytest.approx(0.5, abs=1e-12) and t.verdict == "Not significant"


def test_duplicates_are_averaged_and_reported(tmp_path):
    rows = [(f"S{s}", "wave", "right", w, "beta", 10.0 * s + w) for s in range(1, 6)
            for w in (0, 5)]
    rows.append(("S1", "wave", "right", 5, "beta", 25.0))  # S1 at 5 lb twice: 15 and 25
    path = write_long(tmp_path / "d.csv", rows)
    result = run_study([path])
    table = result.tables[0]
    assert table.values[5.0]["S1"] == 20.0
    [p] = result.problems
    assert p.kind == "averaged"
    assert p.text() == (f"{path}: column beta: subject S1 has 2 values for wave (right) at "
                        f"5 lb ({path} row 3; {path} row 12); their mean is used")
    # several joints of the same rows: one note naming them all, not one per joint
    rows += [(r[0], r[1], r[2], r[3], "theta", r[5] + 1.0) for r in rows]
    result = run_study([write_long(tmp_path / "d2.csv", rows)])
    [p] = result.problems
    assert p.column == "beta, theta" and "S1 has 2 values" in p.message
    assert p.message.count(" row ") == 4  # both joints' rows
    assert result.tables[1].values[5.0]["S1"] == 21.0
    text = summary_text(result)
    assert "averaged: 1 cell group(s)" in text and "skipped input" not in text


def test_semicolon_table_and_bad_used_flags(tmp_path):
    path = tmp_path / "semi.csv"
    lines = ["subject;gesture;hand;weight_lb;joint;dtw"]
    lines += [f"S{s};wave;R;{w};theta;{s * 3 + w}" for s in range(1, 6) for w in (0, 10)]
    path.write_text("\n".join(lines) + "\n")
    [t] = run_study([path]).tests
    assert (t.n, t.n_0, t.mean_diff) == (5, 5, 10.0)
    folder = write_session(tmp_path / "s", "U1", [
        {"gesture": "wave", "hand": "left", "load": 0, "used": "yes", "joints": {"Theta": 1}},
        {"gesture": "wave", "hand": "left", "load": 0, "used": 2, "joints": {"Theta": 1}},
        {"gesture": "wave", "hand": "left", "load": 0, "joints": {"Theta": 1}}])
    inputs = read_inputs([folder])
    assert [p.text() for p in inputs.problems if p.column == "used"] == [
        f"{folder / 'scores.csv'}: row 2, column used: not a number: 'yes'; row skipped",
        f"{folder / 'scores.csv'}: row 3, column used: used must be 1 or 0; row skipped"]
    assert [(o.subject, o.joint, o.dtw, o.row) for o in inputs.observations] == [
        ("U1", "theta", 1.0, 4)]


# Thesis Table 5.1: subject 1, no weight (Type of Motion, Human Weight, Weight Lifted, Speed,
# Theta, Gamma, Beta, Alpha), as saved from the experiment.
TABLE_5_1 = [("R Hand Wave", 110, 0, 30, 64.89976, 113.8699, 99.75154, 208.1274),
             ("R Tummy Rub", 110, 0, 30, 37.66691, 183.8677, 105.4256, 163.5452),
             ("R Fist Bump", 110, 0, 30, 49.67777, 46.88298, 13.43332, 109.9783),
             ("L Hand Wave", 110, 0, 30, 46.98202, 280.3508, 64.36042, 227.2815),
             ("L Tummy Rub", 110, 0, 30, 31.44966, 131.9934, 137.7247, 95.98658),
             ("L Fist Bump", 110, 0, 30, 52.09961, 111.806, 69.97854, 106.4875)]


def test_the_thesis_own_table_5_1_sheets_are_read(tmp_path):
    """One sheet per subject in the thesis' layout: hand and gesture come from "Type of
    Motion", the subject from the file name; the 0 lb values are Table 5.1's, the 5 lb ones
    those plus a known shift per subject, so every 5 lb test has mean_diff = the mean shift."""
    header = ["Type of Motion", "Human Weight", "Weight Lifted", "Speed", "Theta", "Gamma",
              "Beta", "Alpha"]
    paths = []
    for k in range(1, 6):
        path = tmp_path / f"Subject {k}.csv"
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for load, shift in ((0, 0.0), (5, 10.0 * k)):
                for motion, hw, _, speed, *vals in TABLE_5_1:
                    w.writerow([motion, hw, load, speed, *(v * (1 + 0.01 * k) + shift
                                                           for v in vals)])
            if k == 1:
                w.writerow(["Hand Wave", 110, 0, 30, 1, 2, 3, 4])  # no hand: named, skipped
        paths.append(path)
    result = run_study(paths)
    groups = {(t.gesture, t.hand) for t in result.tables}
    assert groups == {(g, h) for g in ("Hand Wave", "Tummy Rub", "Fist Bump")
                      for h in ("right", "left")}
    theta = next(t for t in result.tables if (t.gesture, t.hand, t.joint)
                 == ("Hand Wave", "right", "theta"))
    assert theta.subjects == [f"Subject {k}" for k in range(1, 6)]
    assert theta.values[0.0]["Subject 1"] == pytest.approx(64.89976 * 1.01)
    assert theta.values[5.0]["Subject 3"] == pytest.approx(64.89976 * 1.03 + 30.0)
    assert len(result.tests) == 6 * 4  # 6 gesture x hand, 4 joints, one load vs 0 lb
    for t in result.tests:
        assert (t.n, t.n_0) == (5, 5) and t.mean_diff == pytest.approx(30.0)
    [p] = result.problems
    assert p.text() == (f"{paths[0]}: row 14, column Type of Motion: 'Hand Wave' does not "
                        "start with the hand (R or L, as in 'R Hand Wave'); row skipped")


def test_text_summary_lists_ten_problems_and_three_averages_then_counts_the_rest(tmp_path):
    rows = [(f"S{s}", "wave", "left", w, "theta", 10 + s + w) for s in range(1, 7)
            for w in (0, 5)]
    rows += [(f"S{s}", "wave", "left", 0, "theta", 11 + s) for s in range(1, 5)]  # 4 repeats
    rows += [("S9", "wave", f"hand{k}", 0, "theta", 3.0) for k in range(12)]  # 12 bad hands
    result = run_study([write_long(tmp_path / "t.csv", rows)])
    lines = summary_text(result).splitlines()
    skipped = lines.index("skipped input: 12 problem(s)")
    assert all("column hand" in ln for ln in lines[skipped + 1:skipped + 11])
    assert lines[skipped + 11] == "  … 2 more (see the 'skipped' sheet)"
    averaged = lines.index("averaged: 4 cell group(s) with several values (the mean is used)")
    assert all("their mean is used" in ln for ln in lines[averaged + 1:averaged + 4])
    assert lines[averaged + 4] == "  … 1 more (see the 'skipped' sheet)"


def test_robot_series_read_by_the_study_is_the_one_the_session_scored(tmp_path, shared_data):
    # a real session (simulated robot with feedback): the study's robot ranges for the row
    # equal the W_j the scorer used, and the variances it reads from score.json equal the
    # ones it measures on the robot take's files (the feedback over the motion, rebuilt)
    from zeno_session.cli.main import main
    from zeno_session.session import Session
    from zeno_session.study.inputs import read_inputs
    from zeno_session.study.robot import robot_motion

    out = tmp_path / "s"
    msr = shared_data / "msr-action3d"
    assert main(["run", "--trainer", str(msr / "a01_s01_e01_skeleton3D.txt"), "--subject",
                 str(msr / "a01_s02_e01_skeleton3D.txt"), "--fast", "--out", str(out),
                 "--quiet"]) == 0
    score = Session.open(out).trial(1).score_result()
    doc = json.loads(next((out / "trial_001" / "score").glob("take_*/score.json")).read_text())
    assert doc["robot_series"] == "feedback"
    inputs = read_inputs([out], robot=True)
    [recorded] = inputs.robot.values()
    measured = robot_motion(out, 1, 1, 1, "right", from_score=False)
    assert measured.file.endswith("feedback.csv") and recorded.file.endswith("score.json")
    for j in ("alpha", "beta", "gamma", "theta"):
        w = score.joints[f"right_{j}"].range
        assert recorded.range[j] == measured.range[j] == pytest.approx(w, rel=1e-9)
        assert recorded.variance[j] == pytest.approx(measured.variance[j], rel=1e-9)
        assert recorded.variance[j] == score.joints[f"right_{j}"].robot_variance
