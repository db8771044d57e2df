"""Every figure of the study against an independent source (issue 18): scipy for the Welch
test, numpy's Weibull-position percentiles for the quartiles, Python's `statistics` for the
means, variances and Hedges' g, and Holm's step-down worked by hand — the source is named
beside each expected number. Also the Holm column as it reaches the CSV, JSON and workbook.
"""

from __future__ import annotations

import csv
import json
import math
import statistics

import numpy as np
import pytest
from helpers.study import LOADS, TABLE_5_2, TABLE_5_3, thesis_long_table, write_long
from scipy import stats as sps

from zeno_session.study import holm, run_study, write_csv, write_xlsx
from zeno_session.study.report import json_text

# -- Holm, worked by hand --------------------------------------------------------------------
# Holm (1979): sort the m p-values, p(1) <= ... <= p(m); the adjusted value of p(i) is
# max over j <= i of min(1, (m - j + 1) p(j)) (R's p.adjust(method = "holm")).
HOLM_TABLES = [
    # m = 6 (the NaN is not a test): sorted 0.001, 0.012, 0.030, 0.030, 0.040, 0.200
    #   x 6, 5, 4, 3, 2, 1 = 0.006, 0.060, 0.120, 0.090, 0.080, 0.200
    #   running max        = 0.006, 0.060, 0.120, 0.120, 0.120, 0.200 (ties share 0.120)
    ([0.040, 0.001, 0.030, 0.030, 0.200, math.nan, 0.012],
     [0.120, 0.006, 0.120, 0.120, 0.200, math.nan, 0.060]),
    # m = 3: 0.02 x 3 = 0.06; 0.3 x 2 = 0.6; 0.6 x 1 = 0.6
    ([0.3, 0.6, 0.02], [0.6, 0.6, 0.06]),
    # m = 2, capped: 0.6 x 2 = 1.2 -> 1; then max(1, 0.7) = 1
    ([0.7, 0.6], [1.0, 1.0]),
    # m = 2, monotone: 0.4 x 2 = 0.8; max(0.8, 0.45 x 1) = 0.8
    ([0.45, 0.4], [0.8, 0.8]),
    # one test: unchanged; none: empty
    ([0.03], [0.03]),
    ([], []),
    ([math.nan, math.nan], [math.nan, math.nan]),
]


@pytest.mark.parametrize(("p", "want"), HOLM_TABLES)
def test_holm_against_hand_worked_tables(p, want):
    got = holm(p)
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert (math.isnan(g) and math.isnan(w)) or g == pytest.approx(w, rel=1e-12)


def holm_reference(p: list[float]) -> list[float]:
    """Holm's definition, term by term (O(m^2), no running state): for the test ranked i,
    max over the tests ranked j <= i of min(1, (m - j + 1) p(j))."""
    ranked = sorted((v, i) for i, v in enumerate(p) if not math.isnan(v))
    m = len(ranked)
    out = [math.nan] * len(p)
    for i, (_v, idx) in enumerate(ranked):
        out[idx] = max(min(1.0, (m - j) * ranked[j][0]) for j in range(i + 1))
    return out


def test_the_reference_agrees_with_the_hand_tables():
    for p, want in HOLM_TABLES:
        assert [round(v, 12) for v in holm_reference(p)] == pytest.approx(want, nan_ok=True)


# -- the thesis excerpt: every figure of every test ------------------------------------------
def _weibull_fences(values: list[float], k: float = 1.5) -> tuple[float, float]:
    """Q1, Q3 at the (n+1)/4, 3(n+1)/4 positions = numpy's 'weibull' percentiles."""
    q1, q3 = np.percentile(values, [25, 75], method="weibull")
    return q1 - k * (q3 - q1), q3 + k * (q3 - q1)


def _clean(values: list[float]) -> list[float]:
    lo, hi = _weibull_fences(values)
    return [v for v in values if lo <= v <= hi]


def _hedges_g(x: list[float], x0: list[float]) -> float:
    """Hedges (1981): (mean − mean0) / pooled SD × J, J = 1 − 3 / (4 (n + n0) − 9)."""
    n, n0 = len(x), len(x0)
    pooled = math.sqrt(((n - 1) * statistics.variance(x) + (n0 - 1) * statistics.variance(x0))
                       / (n + n0 - 2))
    return (statistics.fmean(x) - statistics.fmean(x0)) / pooled * (1 - 3 / (4 * (n + n0) - 9))


@pytest.fixture(scope="module")
def thesis_result(tmp_path_factory):
    return run_study([thesis_long_table(tmp_path_factory.mktemp("thesis") / "thesis.csv")])


def _column(table, load) -> list[float]:
    return [row[LOADS.index(load)] for row in table]


@pytest.mark.parametrize("joint", ["weighted", "theta"])
@pytest.mark.parametrize("load", [5, 10, 15])
def test_every_thesis_test_figure_against_scipy_and_statistics(thesis_result, joint, load):
    table = TABLE_5_3 if joint == "weighted" else TABLE_5_2
    x, x0 = _clean(_column(table, load)), _clean(_column(table, 0))
    ref = sps.ttest_ind(x, x0, equal_var=False, alternative="greater")  # eq. 17, one-tailed
    row = next(t for t in thesis_result.tests if (t.joint, t.weight_lb) == (joint, load))
    assert (row.n, row.n_0) == (len(x), len(x0))
    assert row.mean == pytest.approx(statistics.fmean(x), rel=1e-14)
    assert row.mean_0 == pytest.approx(statistics.fmean(x0), rel=1e-14)
    assert row.mean_diff == pytest.approx(statistics.fmean(x) - statistics.fmean(x0),
                                          rel=1e-12)
    assert row.t == pytest.approx(ref.statistic, rel=1e-12)
    assert row.df == pytest.approx(ref.df, rel=1e-12)
    assert row.p == pytest.approx(ref.pvalue, rel=1e-10)
    assert row.effect_size == pytest.approx(_hedges_g(x, x0), rel=1e-12)
    assert row.verdict == ("Reject H0" if ref.pvalue < 0.05 else "Not significant")
    # Holm over the study's family of six tests (the reference's definition)
    family = [t.p for t in thesis_result.tests]
    k = thesis_result.tests.index(row)
    assert row.p_holm == pytest.approx(holm_reference(family)[k], rel=1e-12)
    assert row.verdict_holm == ("Reject H0" if row.p_holm < 0.05 else "Not significant")


def test_thesis_fences_against_numpy_percentiles(thesis_result):
    for table in thesis_result.tables:
        data = TABLE_5_3 if table.joint == "weighted" else TABLE_5_2
        for load in LOADS:
            lo, hi = _weibull_fences(_column(data, load))
            f = table.fences[float(load)]
            assert (f.low, f.high) == (pytest.approx(lo, rel=1e-12), pytest.approx(hi, rel=1e-12))
            gone = {table.subjects.index(s) for s in table.removed.get(float(load), set())}
            assert gone == {i for i, v in enumerate(_column(data, load)) if not lo <= v <= hi}


# -- the Holm column as it reaches the outputs -----------------------------------------------
def test_holm_column_in_the_csv_json_and_workbook(tmp_path):
    """At alpha = 0.02 the correction changes a verdict of the thesis excerpt (weighted,
    5 lb: p = 0.0198, Holm 0.0396), so a missing column or a copy of p would show."""
    alpha = 0.02
    thesis_result = run_study([thesis_long_table(tmp_path / "thesis.csv")], alpha=alpha)
    write_csv(thesis_result, tmp_path / "r.csv")
    with open(tmp_path / "r.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    p = [float(r["p"]) for r in rows]
    want = holm_reference(p)
    assert [float(r["p_holm"]) for r in rows] == pytest.approx(want, rel=1e-12)
    assert [r["verdict_holm"] for r in rows] == [
        "Reject H0" if w < alpha else "Not significant" for w in want]
    assert [r["verdict"] for r in rows] == [
        "Reject H0" if v < alpha else "Not significant" for v in p]
    assert any(r["verdict"] != r["verdict_holm"] for r in rows)
    doc = json.loads(json_text(thesis_result))
    assert [t["p_holm"] for t in doc["tests"]] == pytest.approx(want, rel=1e-12)
    assert [t["reject_holm"] for t in doc["tests"]] == [w < alpha for w in want]
    write_xlsx(thesis_result, tmp_path / "r.xlsx")
    from openpyxl import load_workbook

    wb = load_workbook(tmp_path / "r.xlsx", read_only=True)
    cells = list(wb["summary"].iter_rows(values_only=True))
    wb.close()
    head = next(i for i, r in enumerate(cells) if r and r[0] == "gesture")
    names = list(cells[head])
    got = [r[names.index("p_holm")] for r in cells[head + 1: head + 1 + len(want)]]
    assert got == pytest.approx(want, rel=1e-12)


# -- edges of the pure functions (found by mutation testing, docs/testing.md) ---------------
def test_quantile_at_the_first_and_last_positions():
    """Positions 1 and n are the smallest and largest value (no interpolation past the end);
    outside 1..n is refused naming the position."""
    from zeno_session.study.stats import quantile_exc

    assert quantile_exc([1.0, 2.0, 3.0], 1.0) == 1.0
    assert quantile_exc([1.0, 2.0, 3.0], 3.0) == 3.0
    assert quantile_exc([1.0, 2.0, 3.0], 2.5) == 2.5


@pytest.mark.parametrize("bad", [0.999, 3.001])
def test_a_quantile_position_outside_1_to_n_is_refused_naming_it(bad):
    from zeno_session.study.stats import TooFewValues, quantile_exc

    with pytest.raises(TooFewValues, match=rf"position {bad:g} lies outside 1\.\.3"):
        quantile_exc([1.0, 2.0, 3.0], bad)


@pytest.mark.parametrize(("n", "text"), [(0, "only 0 values"), (1, "only 1 value;"),
                                         (2, "only 2 values"), (3, "only 3 values")])
def test_too_few_values_message_counts_them(n, text):
    from zeno_session.study.stats import TooFewValues, quartiles_exc

    with pytest.raises(TooFewValues) as err:
        quartiles_exc([1.0] * n)
    assert str(err.value) == f"{text.rstrip(';')}; the IQR rule needs at least 4"


def test_fences_keep_n_and_k():
    """k = 3 (Tukey's 'far out' fences): Q1 1.25, Q3 3.75 (positions 1.25, 3.75 of 1..4)."""
    from zeno_session.study import iqr_fences

    f = iqr_fences([4.0, 1.0, 3.0, 2.0], k=3.0)
    assert (f.n, f.k, f.low, f.high) == (4, 3.0, 1.25 - 3 * 2.5, 3.75 + 3 * 2.5)


def test_mean_var_of_one_value_has_no_variance():
    """n - 1 = 0: the sample variance is undefined (NaN), the mean is the value."""
    from zeno_session.study.stats import mean_var

    m, v = mean_var([5.0])
    assert m == 5.0 and math.isnan(v)
    assert mean_var([2.0, 2.0, 2.0]) == (2.0, 0.0)
    assert mean_var([1.0, 3.0]) == (2.0, 2.0)  # (1 + 1) / (2 - 1)


def test_constant_groups_are_refused_with_the_reason():
    from zeno_session.study.stats import TooFewValues, welch_greater

    with pytest.raises(TooFewValues) as err:
        welch_greater([1.0, 1.0], [2.0, 2.0])
    assert str(err.value) == "both groups are constant; the t statistic is undefined"


# -- the SPEC §10 `study --json` records, key by key ------------------------------------------
def test_the_json_records_have_the_documented_keys_and_values(tmp_path):
    from zeno_session.study.analysis import Refusal, Removed, Selection
    from zeno_session.study.stats import Fences

    ref = Refusal("wave", "right", "theta", 5.0, "only 3 values")
    assert ref.to_json() == {"gesture": "wave", "hand": "right", "joint": "theta",
                             "weight_lb": 5.0, "message": "only 3 values",
                             "text": "wave (right) theta at 5 lb: only 3 values"}
    assert Refusal("wave", "left", "beta", None, "no 0 lb").text() == "wave (left) beta: no 0 lb"
    rem = Removed("wave", "right", "theta", 15.0, "S7", 455.9,
                  Fences(n=10, q1=100.0, q3=140.0), ("a.csv:12",))
    assert rem.to_json() == {"gesture": "wave", "hand": "right", "joint": "theta",
                             "weight_lb": 15.0, "subject": "S7", "dtw": 455.9, "q1": 100.0,
                             "q3": 140.0, "iqr": 40.0, "low": 40.0, "high": 200.0, "n": 10,
                             "sources": ["a.csv:12"]}
    sel = Selection("wave", "right", {"beta": 4.0, "theta": 9.0}, ("theta", "beta"))
    assert sel.to_json() == {
        "gesture": "wave", "hand": "right", "variances": {"beta": 4.0, "theta": 9.0},
        "variance_of": "robot joint angles (deg²), mean over the scored takes",
        "selected_joints": ["theta", "beta"],
        "weights": "eq. (10): W_j = max - min of each take's robot series"}
    result = run_study([thesis_long_table(tmp_path / "thesis.csv")], alpha=0.05)
    doc = result.to_json()
    assert set(doc) == {"alpha", "tests", "removed", "skipped", "refused", "selection",
                        "inputs"}
    assert doc["alpha"] == 0.05 and doc["refused"] == [] and doc["selection"] == []
    assert doc["inputs"] == [str(tmp_path / "thesis.csv")]
    t = doc["tests"][0]
    assert t["effect_size_kind"] == "hedges_g"
    assert set(t) >= {"gesture", "hand", "joint", "weight_lb", "n", "n_0", "mean", "mean_0",
                      "mean_diff", "t", "df", "p", "effect_size", "reject", "verdict",
                      "p_holm", "reject_holm", "verdict_holm"}


def test_refusals_name_the_table_load_and_reason(tmp_path):
    """Hand-made long tables: a 3-value 5 lb column (not cleaned, not tested), a 3-value
    0 lb column (every load refused for want of a baseline), a table without 0 lb, and
    constant groups; every other test still runs."""
    rows = []
    for i in range(1, 7):  # wave/right/theta: 0, 10 lb with 6 subjects, 5 lb with 3
        rows += [(f"S{i}", "wave", "right", 0, "theta", 10.0 + i),
                 (f"S{i}", "wave", "right", 10, "theta", 30.0 + 2 * i)]
        if i <= 3:
            rows.append((f"S{i}", "wave", "right", 5, "theta", 20.0 + i))
    for i in range(1, 7):  # wave/left/beta: 0 lb with 3 subjects only
        if i <= 3:
            rows.append((f"S{i}", "wave", "left", 0, "beta", 5.0 + i))
        rows.append((f"S{i}", "wave", "left", 5, "beta", 9.0 + i))
    for i in range(1, 6):  # fist bump/right/alpha: no 0 lb at all
        rows.append((f"S{i}", "fist bump", "right", 15, "alpha", 1.0 + i))
    result = run_study([write_long(tmp_path / "t.csv", rows)])
    got = {(r.gesture, r.hand, r.joint, r.weight_lb, r.message) for r in result.refused}
    assert got == {
        ("wave", "right", "theta", 5.0,
         "not cleaned and not tested: only 3 values; the IQR rule needs at least 4"),
        ("wave", "left", "beta", 0.0,
         "not cleaned and not tested: only 3 values; the IQR rule needs at least 4"),
        ("wave", "left", "beta", 5.0, "not tested: the 0 lb column could not be cleaned"),
        ("fist bump", "right", "alpha", 15.0, "not tested: no 0 lb (baseline) column"),
    }
    assert [(t.gesture, t.hand, t.joint, t.weight_lb) for t in result.tests] == [
        ("wave", "right", "theta", 10.0)]
    # the one test equals scipy on the hand-made columns (nothing is outside the fences)
    ref = sps.ttest_ind([30.0 + 2 * i for i in range(1, 7)], [10.0 + i for i in range(1, 7)],
                        equal_var=False, alternative="greater")
    assert result.tests[0].t == pytest.approx(ref.statistic, rel=1e-12)
    assert result.tests[0].p_holm == pytest.approx(ref.pvalue, rel=1e-10)  # a family of one


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, 1.5])
def test_alpha_outside_0_1_is_refused(tmp_path, alpha):
    with pytest.raises(ValueError) as err:
        run_study([thesis_long_table(tmp_path / "t.csv")], alpha=alpha)
    assert str(err.value) == f"alpha must lie in (0, 1), not {alpha}"
