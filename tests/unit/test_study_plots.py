"""The study's pictures (study/report.py): box plots with units, the Welch result on each
panel, the thesis' load order, and the workbook's native mean-by-load chart.

Data: the thesis' own Table 5.2/5.3 excerpts (left-hand fist bump, theta and weighted),
written as a long table with its rows shuffled so no load comes in order by accident.
"""

from __future__ import annotations

import random
from pathlib import Path
from statistics import fmean

import pytest
from helpers.study import LOADS, TABLE_5_2, TABLE_5_3, write_long

from zeno_session.study import run_study, write_xlsx
from zeno_session.study.report import DTW_AXIS, group_figure


@pytest.fixture
def result(tmp_path: Path):
    rows = []
    for joint, table in (("weighted", TABLE_5_3), ("theta", TABLE_5_2)):
        for i, vals in enumerate(table, start=1):
            rows += [(f"subject {i}", "fist bump", "left", w, joint, v)
                     for w, v in zip(LOADS, vals, strict=True)]
    random.Random(7).shuffle(rows)  # the 15 lb rows may come first: order is the report's job
    return run_study([write_long(tmp_path / "thesis.csv", rows)])


def test_each_panel_has_units_the_thesis_load_order_and_its_welch_tests(result) -> None:
    (tables,) = result.by_group().values()
    fig = group_figure(result, tables)
    axes = fig.axes
    assert [ax.get_title() for ax in axes] == [t.joint for t in tables]
    assert axes[0].get_ylabel() == DTW_AXIS == "DTW distance (score units)"
    for ax, table in zip(axes, tables, strict=True):
        assert ax.get_xlabel() == "load held (lb)"
        assert [x.get_text() for x in ax.get_xticklabels()] == ["no weight", "5 lb", "10 lb",
                                                                 "15 lb"]
        texts = [x.get_text() for x in ax.texts]
        assert texts[0] == "reference"
        tests = sorted((t for t in result.tests if t.joint == table.joint),
                       key=lambda t: t.weight_lb)
        assert [t.weight_lb for t in tests] == [5, 10, 15]
        for text, test in zip(texts[1:], tests, strict=True):
            assert f"t = {test.t:.2f}" in text and f"df = {test.df:.1f}" in text
            p = "p < 0.001" if test.p < 0.001 else f"p = {test.p:.3f}"
            assert p in text
            assert text.endswith(" *") == (test.p < result.alpha)
    # the thesis excerpt's weighted 5 lb test (docs/study.md): t 2.159, df 27.99, p 0.0198
    weighted = [x.get_text() for x in axes[[t.joint for t in tables].index("weighted")].texts]
    assert weighted[1] == "t = 2.16\ndf = 28.0\np = 0.020 *"
    assert weighted[2].endswith("p = 0.093")  # 10 lb: not significant, no star
    assert "score units" in fig.texts[-1].get_text() + DTW_AXIS


def test_the_workbook_charts_each_joints_cleaned_mean_by_load(result, tmp_path: Path) -> None:
    from openpyxl import load_workbook
    from openpyxl.utils import range_boundaries

    write_xlsx(result, tmp_path / "r.xlsx")
    wb = load_workbook(tmp_path / "r.xlsx")
    ws = wb["fist bump left"]
    (chart,) = ws._charts
    (tables,) = result.by_group().values()

    def cells(ref: str) -> list[object]:
        c0, r0, c1, r1 = range_boundaries(ref.rsplit("!", 1)[1].replace("$", ""))
        return [ws.cell(r, c).value for r in range(r0, r1 + 1) for c in range(c0, c1 + 1)]

    assert [s.tx.v for s in chart.series] == [t.joint for t in tables]
    for s, table in zip(chart.series, tables, strict=True):
        assert cells(s.xVal.numRef.f) == list(LOADS)
        expected = [fmean(table.cleaned(w)) for w in LOADS]
        assert cells(s.yVal.numRef.f) == pytest.approx(expected, rel=1e-12)
    # the thesis' cleaning removed subject 7's 455.9 and subject 5's 36.8 from theta 15 lb
    theta = tables[[t.joint for t in tables].index("theta")]
    assert 455.93224 not in theta.cleaned(15)
