"""Study outputs: the XLSX workbook, the summary CSV, box plots and a text summary.

Every file goes through `zeno_session.atomic` (whole or not at all). The workbook has a
summary sheet like thesis Table 5.5 (verdict grid, then every test), one sheet per
gesture × hand with the sorted data (Tables 5.2–5.3) beside the cleaned data (Table 5.4),
a sheet of removed values, one of everything skipped or refused and one of the inputs.
Files written (the workbook, `--json`) name inputs by file name — a session's tables as
`<session folder>/scores.csv` — with their SHA-256, never by a path on this computer.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import textwrap
from pathlib import Path
from typing import cast

from zeno_session.atomic import atomic_open, atomic_write_bytes, atomic_write_text
from zeno_session.study.analysis import JointTable, StudyResult, load_label, subject_key

#: summary CSV / sheet columns, in order
SUMMARY_COLUMNS: tuple[str, ...] = (
    "gesture", "hand", "joint", "weight_lb", "n", "n_0", "mean", "mean_0", "mean_diff", "t",
    "df", "p", "effect_size", "verdict", "p_holm", "verdict_holm")


def _summary_values(row: dict[str, object]) -> list[object]:
    return [row[c] for c in SUMMARY_COLUMNS]


def _cell(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _finite(obj: object) -> object:
    """NaN/inf -> None, recursively, so the JSON is standard (no NaN tokens)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


class InputNames:
    """How the written reports name the study's inputs: a file by its name, a session's file
    as `<session folder>/<name>` (many sessions share `scores.csv`), a folder by its name;
    a name shared by two inputs gets ` (2)`, ` (3)`, ... The text the study keeps (paths as
    the user gave them, for the terminal) is rewritten with these names."""

    def __init__(self, result: StudyResult) -> None:
        sources = [*result.files, *(p.source for p in result.problems)]
        self.names: dict[str, str] = {}
        taken: set[str] = set()
        for src in dict.fromkeys(sources):
            base = _input_name(src)
            name, k = base, 2
            while name in taken:
                name, k = f"{base} ({k})", k + 1
            taken.add(name)
            self.names[src] = name
        # longest first, so a file is renamed before the folder it is in
        self._order = sorted((s for s in self.names if s != self.names[s]), key=len,
                             reverse=True)
        self.files = [(self.names[f], _sha256(f)) for f in dict.fromkeys(result.files)]

    def text(self, value: object) -> object:
        """`value` with every input path replaced by its name (text, lists, dicts)."""
        if isinstance(value, str):
            for src in self._order:
                if src in value:
                    value = value.replace(src, self.names[src])
            return value
        if isinstance(value, dict):
            return {k: self.text(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [self.text(v) for v in value]
        return value


def _input_name(source: str) -> str:
    p = Path(source)
    if p.name in ("scores.csv", "session.json") and p.parent.name:
        return f"{p.parent.name}/{p.name}"
    return p.name or source


def _sha256(path: str) -> str | None:
    from zeno_session.session.store import file_sha256

    try:
        return file_sha256(Path(path))
    except OSError:
        return None


def json_text(result: StudyResult, **extra: object) -> str:
    """The SPEC §10 `study --json` document (one line), with `extra` top-level keys; inputs
    are named by `InputNames`, and `input_files` lists each with its SHA-256."""
    names = InputNames(result)
    doc = cast(dict, names.text(result.to_json()))
    doc["input_files"] = [{"name": n, "sha256": h} for n, h in names.files]
    doc.update(extra)
    return json.dumps(_finite(doc), ensure_ascii=False, allow_nan=False)


def write_json(result: StudyResult, path: str | os.PathLike[str]) -> None:
    """The SPEC §10 study document written to `path` atomically."""
    atomic_write_text(path, json_text(result) + "\n")


def write_csv(result: StudyResult, path: str | os.PathLike[str]) -> None:
    """The summary (one row per test, Table 5.5 detail) as CSV; effect_size is Hedges' g."""
    with atomic_open(path, "w") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(SUMMARY_COLUMNS)
        for t in result.tests:
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v)
                        for v in map(_cell, _summary_values(t.to_json()))])


def _sheet_title(text: str, taken: set[str]) -> str:
    base = re.sub(r"[\[\]:*?/\\]", "_", text).strip("'")[:31] or "sheet"
    title, i = base, 2
    while title.lower() in taken:
        suffix = f" {i}"
        title, i = base[:31 - len(suffix)] + suffix, i + 1
    taken.add(title.lower())
    return title


def _verdict_grid(result: StudyResult) -> list[list[object]]:
    loads = sorted({t.weight_lb for t in result.tests})
    rows: list[list[object]] = [["Gesture", "Hand", "Joint",
                                 *(f"{load_label(w)} lb" for w in loads)]]
    cells: dict[tuple[str, str, str], dict[float, str]] = {}
    for t in result.tests:
        cells.setdefault((t.gesture, t.hand, t.joint), {})[t.weight_lb] = t.verdict
    for (g, h, j), by_load in cells.items():
        rows.append([g, h, j, *(by_load.get(w, "—") for w in loads)])
    return rows


def _group_sheet_rows(tables: list[JointTable]) -> list[list[object]]:
    g, h = tables[0].gesture, tables[0].hand
    subjects = sorted(set().union(*(t.subjects for t in tables)), key=subject_key)
    title: list[object] = [f"{g} ({h} hand): sorted data (thesis Tables 5.2–5.3) and, to the "
                           "right, cleaned data (Table 5.4: removed values left blank, "
                           "listed on the 'removed' sheet)"]
    blocks: list[object] = [""]
    heads: list[object] = ["weight lifted (lb)"]
    for kind in ("sorted", "cleaned"):
        for t in tables:
            blocks += [f"{t.joint} — {kind}"] + [""] * (len(t.loads) - 1) + [""]
            heads += [*t.loads, ""]
    rows: list[list[object]] = [title, blocks, heads]
    for s in subjects:
        row: list[object] = [s]
        for kind in ("sorted", "cleaned"):
            for t in tables:
                for w in t.loads:
                    v = t.values[w].get(s)
                    if kind == "cleaned" and (t.fences.get(w) is None
                                              or s in t.removed.get(w, set())):
                        v = None
                    row.append(v)
                row.append(None)
        rows.append(row)
    rows.append([])
    stats = {"n (cleaned)": lambda t, w: len(t.cleaned(w) or []),
             "Q1": lambda t, w: t.fences[w].q1 if t.fences.get(w) else None,
             "Q3": lambda t, w: t.fences[w].q3 if t.fences.get(w) else None,
             "low fence": lambda t, w: t.fences[w].low if t.fences.get(w) else None,
             "high fence": lambda t, w: t.fences[w].high if t.fences.get(w) else None,
             "mean (cleaned)": lambda t, w: (math.fsum(t.cleaned(w)) / len(t.cleaned(w))
                                             if t.cleaned(w) else None)}
    for label, fn in stats.items():
        row = [label]
        for t in tables:  # under the sorted blocks: nothing
            row += [None] * (len(t.loads) + 1)
        for t in tables:
            row += [fn(t, w) for w in t.loads] + [None]
        rows.append(row)
    return rows


def _add_mean_chart(ws: object, tables: list[JointTable], n_rows: int) -> None:
    """A native chart under a gesture × hand sheet's blocks: the cleaned mean DTW of each
    joint by load (x = the load cells of the cleaned blocks' header row, y = their "mean
    (cleaned)" row), so whether DTW grows with the load shows at a glance."""
    from openpyxl.chart import Reference, ScatterChart, Series

    chart = ScatterChart(scatterStyle="lineMarker")
    chart.title = f"{tables[0].gesture} ({tables[0].hand} hand): cleaned mean DTW by load"
    chart.x_axis.title = "load held (lb)"
    chart.y_axis.title = DTW_AXIS
    chart.x_axis.delete = chart.y_axis.delete = False  # openpyxl 3.1 hides axes otherwise
    chart.x_axis.axPos = "b"
    chart.legend.position = "b"
    chart.width, chart.height = 16.0, 8.0
    col = 2 + sum(len(t.loads) + 1 for t in tables)  # the first cleaned block's first column
    for t in tables:
        last = col + len(t.loads) - 1
        x = Reference(ws, min_col=col, max_col=last, min_row=3, max_row=3)
        y = Reference(ws, min_col=col, max_col=last, min_row=n_rows, max_row=n_rows)
        s = Series(y, x, title=t.joint)
        s.marker.symbol = "circle"
        chart.series.append(s)
        col = last + 2
    ws.add_chart(chart, f"B{n_rows + 2}")  # type: ignore[attr-defined]


def workbook_bytes(result: StudyResult) -> bytes:
    """The study workbook as XLSX bytes (openpyxl, write-only for large studies)."""
    from openpyxl import Workbook

    names = InputNames(result)
    wb = Workbook(write_only=True)
    taken: set[str] = set()
    ws = wb.create_sheet(_sheet_title("summary", taken))
    crit = next((t.critical_t for t in result.tests if t.critical_t is not None), None)
    rule = "uncorrected p" if crit is None else f"t > {crit:g}, the thesis' rejection region"
    ws.append([f"One-tailed Welch t-tests, H1: mean(load) > mean(0 lb), alpha = "
               f"{result.alpha:g}; verdicts as in thesis Table 5.5 ({rule}; "
               "Holm-corrected verdicts in the table below)"])
    for row in _verdict_grid(result):
        ws.append(row)
    ws.append([])
    ws.append([*SUMMARY_COLUMNS[:12], "hedges_g", *SUMMARY_COLUMNS[13:]])
    for t in result.tests:
        ws.append([_cell(v) for v in _summary_values(t.to_json())])
    for (g, h), tables in result.by_group().items():
        ws = wb.create_sheet(_sheet_title(f"{g} {h}", taken))
        ws.freeze_panes = "B4"  # subject column and the three header rows stay in view
        rows = _group_sheet_rows(tables)
        for row in rows:
            ws.append([_cell(v) for v in row])
        _add_mean_chart(ws, tables, len(rows))
    ws = wb.create_sheet(_sheet_title("removed", taken))
    ws.append(["gesture", "hand", "joint", "weight_lb", "subject", "dtw", "q1", "q3", "iqr",
               "low fence", "high fence", "n", "sources"])
    for r in result.removed:
        d = r.to_json()
        ws.append([*(_cell(d[k]) for k in ("gesture", "hand", "joint", "weight_lb", "subject",
                                            "dtw", "q1", "q3", "iqr", "low", "high", "n")),
                   names.text("; ".join(r.sources))])
    ws = wb.create_sheet(_sheet_title("skipped", taken))
    ws.append(["kind", "where", "rows", "column", "message"])
    for p in result.problems:
        ws.append(["input" if p.kind == "skipped" else p.kind, names.text(p.source),
                   ", ".join(map(str, p.rows)), p.column, names.text(p.message)])
    for f in result.refused:
        ws.append(["refused", f"{f.gesture} ({f.hand})",
                   None if f.weight_lb is None else f"{load_label(f.weight_lb)} lb",
                   f.joint, names.text(f.message)])
    ws = wb.create_sheet(_sheet_title("inputs", taken))
    ws.append(["file", "sha256"])
    for name, digest in names.files:
        ws.append([name, digest])
    buf = io.BytesIO()
    wb.save(buf)
    return buf.getvalue()


def write_xlsx(result: StudyResult, path: str | os.PathLike[str]) -> None:
    """Write the study workbook to `path` atomically."""
    atomic_write_bytes(path, workbook_bytes(result))


def _file_stem(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "gesture"


#: what a study's DTW values measure (the scores it reads are not labelled with their units)
DTW_AXIS = "DTW distance (score units)"
DTW_NOTE = ("Score units: DTW sums |robot − subject| along the warping path — in robot standard "
            "deviations with zeno-session's default scoring (normalize robot), in degrees with "
            "normalize none and in the thesis' own sheets.")


def load_tick(weight_lb: float) -> str:
    """A load as the thesis' tables name it: 0 lb is "no weight"."""
    return "no weight" if weight_lb == 0 else f"{load_label(weight_lb)} lb"


def group_figure(result: StudyResult, tables: list[JointTable]) -> object:
    """One gesture × hand's box plots (a matplotlib Figure): one panel per joint, cleaned DTW
    by load in the thesis' order (no weight, then the loads upwards), removed values as red
    crosses, and each load's one-tailed Welch test against no weight (t, df, p) over its box.
    """
    from matplotlib.figure import Figure

    g, h = tables[0].gesture, tables[0].hand
    tests = {(t.joint, t.weight_lb): t for t in result.tests if t.gesture == g and t.hand == h}
    fig = Figure(figsize=(3.4 * len(tables), 4.6))
    # fixed margins: a layout engine would draw every figure twice (slow for big studies)
    fig.subplots_adjust(left=0.9 / (3.4 * len(tables)), right=0.98, bottom=0.22,
                        top=0.7, wspace=0.32)
    axes = fig.subplots(1, len(tables), squeeze=False)[0]
    for ax, t in zip(axes, tables, strict=True):
        loads = sorted(t.loads)  # the thesis' order: 0 lb (the reference), 5, 10, 15
        data = [t.cleaned(w) or [] for w in loads]
        positions = list(range(1, len(loads) + 1))
        ax.boxplot(data, positions=positions, widths=0.6, showfliers=False)
        for pos, w in zip(positions, loads, strict=True):
            gone = [t.values[w][s] for s in t.removed.get(w, ())]
            if gone:
                ax.plot([pos] * len(gone), gone, "x", color="tab:red")
            test = tests.get((t.joint, w))
            if w == 0:
                label = "reference"
            elif test is None:
                label = "not tested"
            else:
                p = "p < 0.001" if test.p < 0.001 else f"p = {test.p:.3f}"
                label = (f"t = {test.t:.2f}\ndf = {test.df:.1f}\n{p}"
                         + (" *" if test.reject else ""))
            # over the box, above the panel (x in data, y in axes units): never on the data
            ax.text(pos, 1.02, label, ha="center", va="bottom", fontsize=6.5,
                    transform=ax.get_xaxis_transform(),
                    color="black" if test is not None and test.reject else "#666666")
        ax.set_xticks(positions, [load_tick(w) for w in loads], fontsize=8)
        ax.set_xlabel("load held (lb)")
        ax.set_title(t.joint, fontsize=10, pad=34)
    axes[0].set_ylabel(DTW_AXIS)
    width = int(3.4 * len(tables) * 15)  # characters of 9 pt text across the figure
    fig.suptitle(textwrap.fill(f"{g} ({h} hand): DTW by load. Over each box: the one-tailed "
                               f"Welch t-test of that load vs no weight (* p < "
                               f"{result.alpha:g}); × = removed by the IQR rule", width),
                 fontsize=9)
    fig.text(0.01, 0.012, textwrap.fill(DTW_NOTE, int(width * 1.35)), fontsize=6.5,
             color="#555555")
    return fig


def write_plots(result: StudyResult, folder: str | os.PathLike[str]) -> list[Path]:
    """One PNG per gesture × hand (`group_figure`): box plots of cleaned DTW by load."""
    import matplotlib

    matplotlib.use("Agg", force=False)

    out_dir = Path(folder)
    written: list[Path] = []
    names: set[str] = set()
    for (g, h), tables in result.by_group().items():
        fig = group_figure(result, tables)
        stem = _file_stem(f"{g}_{h}")
        while stem in names:
            stem += "_"
        names.add(stem)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=100)  # type: ignore[attr-defined]
        path = out_dir / f"{stem}.png"
        atomic_write_bytes(path, buf.getvalue())
        written.append(path)
    return written


def summary_text(result: StudyResult) -> str:
    """A short human summary: the verdict grid, and counts of removed/skipped/refused."""
    lines = [f"study: {len(result.files)} input file(s), {len(result.tests)} test(s) at "
             f"alpha = {result.alpha:g}"]
    grid = _verdict_grid(result)
    if len(grid) > 1:
        widths = [max(len(str(r[i])) for r in grid) for i in range(len(grid[0]))]
        for r in grid:
            lines.append("  " + "  ".join(str(v).ljust(wd) for v, wd in zip(r, widths,
                                                                           strict=True)))
    lines.append(f"removed by the IQR rule: {len(result.removed)} value(s)")
    for kind, shown, title in (("skipped", 10, "skipped input: {} problem(s)"),
                               ("averaged", 3, "averaged: {} cell group(s) with several "
                                               "values (the mean is used)")):
        found = [p for p in result.problems if p.kind == kind]
        if found:
            lines.append(title.format(len(found)))
            lines += [f"  {p.text()}" for p in found[:shown]]
            if len(found) > shown:
                lines.append(f"  … {len(found) - shown} more (see the 'skipped' sheet)")
    if result.refused:
        lines.append(f"refused: {len(result.refused)} step(s)")
        lines += [f"  {f.text()}" for f in result.refused[:10]]
        if len(result.refused) > 10:
            lines.append(f"  … {len(result.refused) - 10} more (see the 'skipped' sheet)")
    for s in result.selection:
        lines.append(f"weighted score of {s.gesture} ({s.hand}) from: "
                     f"{', '.join(s.selected)} (largest variance of the robot's joint "
                     "angles; eq. 10 weights)")
    return "\n".join(lines)
