"""Native Excel charts for session.xlsx (SPEC §13): openpyxl chart objects, live in Excel and
LibreOffice, drawn from the cells the workbook holds (never pictures).

- Each trial sheet: one chart per joint of the active arm, robot (commanded and, when the
  replay logged it, measured) vs subject over time (an x-y chart with straight lines: each
  series has its own time column), titled with the joint's plain name.
- The Summary sheet: the weighted score A_w of each trial (the subject take in use), one
  bar series per gesture × hand × load group, from the small table on that sheet.

Colours are the report's (`zeno_session.report.style`), so a reader sees robot and subject
in the same hues in the workbook and the PDF.
"""

from __future__ import annotations

from typing import Any

from zeno_session.report import style
from zeno_session.trajectory import JOINT_PLAIN_NAMES, JOINTS

#: chart size (cm) and where the trial charts start (a column right of the data, 2 x 2)
CHART_W, CHART_H = 15.0, 7.5
_TRIAL_GRID = ((0, 0), (0, 1), (1, 0), (1, 1))


def _col_letter(n: int) -> str:
    from openpyxl.utils import get_column_letter

    return get_column_letter(n)


def _line(series: Any, colour: str, width_emu: int = 19050) -> None:
    series.graphicalProperties.line.solidFill = style.hex_rgb(colour)
    series.graphicalProperties.line.width = width_emu
    series.marker.symbol = "none"
    series.smooth = False


def add_trial_charts(ws: Any, hand: str, blocks: list[tuple[str, Any]],
                     first_row: int = 3) -> int:
    """Add robot-vs-subject charts to a trial sheet whose blocks (label, trajectory) sit side
    by side from column A (time, the columns, a blank column each), data from `first_row`.

    Returns the number of charts added (one per joint of `hand` found in a block).
    """
    from openpyxl.chart import Reference, ScatterChart, Series

    spans: list[tuple[str, int, Any]] = []  # (label, first column of the block, trajectory)
    col = 1
    for label, traj in blocks:
        spans.append((label, col, traj))
        col += len(traj.columns) + 2
    anchor_col = col + 1
    colours = {"robot": style.ROBOT, "robot measured": style.ROBOT_PRESENT,
               "subject": style.SUBJECT}
    names = {"robot": "robot (commanded)", "robot measured": "robot (measured)",
             "subject": "subject"}
    added = 0
    for j in JOINTS:
        name = f"{hand}_{j}"
        series = []
        for label, c0, traj in spans:
            if name not in traj.columns or not len(traj):
                continue
            last = first_row + len(traj) - 1
            x = Reference(ws, min_col=c0, min_row=first_row, max_row=last)
            yc = c0 + 1 + traj.columns.index(name)
            y = Reference(ws, min_col=yc, min_row=first_row, max_row=last)
            s = Series(y, x, title=names.get(label, label))
            _line(s, colours.get(label, style.ROBOT_PRESENT))
            series.append(s)
        if not series:
            continue
        chart = ScatterChart(scatterStyle="line")
        chart.title = f"{JOINT_PLAIN_NAMES[j]} ({j})"
        chart.x_axis.title = "time (s)"
        chart.y_axis.title = "angle (°)"
        chart.x_axis.delete = chart.y_axis.delete = False  # openpyxl 3.1 hides axes otherwise
        chart.x_axis.axPos = "b"
        chart.legend.position = "b"
        chart.width, chart.height = CHART_W, CHART_H
        chart.series.extend(series)
        r, c = _TRIAL_GRID[added]
        ws.add_chart(chart, f"{_col_letter(anchor_col + 9 * c)}{1 + 16 * r}")
        added += 1
    return added


def score_group(row: dict[str, Any]) -> str:
    """A scores row's gesture × hand × load group: "wave (R), 5 lb"."""
    hand = str(row.get("hand") or "right")[:1].upper()
    load = row.get("Weight Lifted")
    return f"{row.get('gesture', '')} ({hand})" + ("" if load is None else f", {load:g} lb")


def score_block(rows: list[dict[str, Any]]) -> list[list[Any]]:
    """The chart's data: a header, then per trial (the subject take in use) its number, group,
    A_w, and A_w again under its own group's column (blank under the others)."""
    used = [r for r in rows if r.get("used") == 1 and isinstance(r.get("Weighted"), float)]
    groups: list[str] = []
    for r in used:
        if score_group(r) not in groups:
            groups.append(score_group(r))
    out: list[list[Any]] = [["trial", "group", "weighted (take in use)", *groups]]
    for r in used:
        g = score_group(r)
        out.append([r["trial"], g, r["Weighted"],
                    *(r["Weighted"] if g == h else None for h in groups)])
    return out


def add_score_chart(ws: Any, block: list[list[Any]], first_col: int,
                    normalize: str | None = None) -> bool:
    """A bar chart of A_w per trial from `block` (as `score_block`, written from row 1 at
    column `first_col`): one series per group. False (no chart) when no trial is scored."""
    from openpyxl.chart import BarChart, Reference

    n = len(block) - 1
    groups = block[0][3:]
    if n < 1 or not groups:
        return False
    chart = BarChart()
    chart.type, chart.grouping, chart.overlap = "col", "clustered", 100
    chart.title = "Weighted score per trial (lower = closer imitation)"
    chart.x_axis.title = "trial"
    chart.y_axis.title = f"weighted score A_w (DTW, {style.dtw_unit(normalize)})"
    chart.x_axis.delete = chart.y_axis.delete = False
    chart.legend.position = "b"
    chart.width, chart.height = 18.0, 8.0
    data = Reference(ws, min_col=first_col + 3, max_col=first_col + 2 + len(groups),
                     min_row=1, max_row=1 + n)
    chart.add_data(data, titles_from_data=True)
    chart.set_categories(Reference(ws, min_col=first_col, min_row=2, max_row=1 + n))
    for k, s in enumerate(chart.series):
        s.graphicalProperties.solidFill = style.hex_rgb(style.GROUPS[k % len(style.GROUPS)])
        s.graphicalProperties.line.solidFill = style.hex_rgb(style.GROUPS[k % len(style.GROUPS)])
    ws.add_chart(chart, f"{_col_letter(first_col + 4 + len(groups))}2")
    return True
