"""The session's PDF for the clinician's file (SPEC §13), drawn with matplotlib (Agg, lazily).

Pages: a summary (subject code, dates, gestures, hands, loads, the weighted score per trial
as a chart, every proposal and what the operator decided), then one page per trial (robot
vs subject per joint, the per-joint DTW and range table, timing, the robot's parameters,
the proposal and the decision). Robot and subject keep one colour each throughout
(`report.style`). The text names nobody: the subject code is the only identifier.
"""

from __future__ import annotations

import io
import math
import textwrap
from typing import TYPE_CHECKING, Any

from zeno_session import __version__
from zeno_session.report import style
from zeno_session.report.model import SessionReport, TrialReport, problems_of
from zeno_session.trajectory import JOINT_PLAIN_NAMES, JOINTS, AngleTrajectory, arm_columns

if TYPE_CHECKING:
    from zeno_session.session.records import Decision

#: page sizes in inches (portrait)
PAPER: dict[str, tuple[float, float]] = {"a4": (8.27, 11.69), "letter": (8.5, 11.0)}
#: where the proposals table starts on the summary page (under the chart) and on a
#: continuation page; rows that do not fit above the footer go on the next page
SUMMARY_TABLE_Y = 0.405
CONTINUED_TABLE_Y = 0.89
_RC = {"pdf.fonttype": 42, "font.family": "DejaVu Sans", "font.size": 8.5,
       "axes.titlesize": 9.5, "axes.labelsize": 8.5, "xtick.labelsize": 8, "ytick.labelsize": 8,
       "legend.fontsize": 8, "axes.spines.top": False, "axes.spines.right": False,
       "axes.grid": True, "grid.alpha": 0.3, "grid.linewidth": 0.5, "lines.linewidth": 1.3}
_LEFT = 0.08
#: height of one 8.5 pt text line on an A4/Letter page, as a fraction of the page
_LINE = 0.0135
#: nothing is drawn below this (the footer line)
_BOTTOM = 0.05
_WIDTH = 0.84


def _num(v: Any, spec: str = ".2f", unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{format(float(v), spec)}{unit}"


def when(iso: str) -> str:
    """"2026-12-16T15:42:20.813Z" -> "2026-12-16 15:42 UTC" ("" stays "")."""
    if len(iso) < 16:
        return iso
    return f"{iso[:10]} {iso[11:16]}" + (" UTC" if iso.endswith("Z") else "")


def _params_text(p: Any) -> str:
    if p is None:
        return "—"
    goal = ", ".join(f"{k.split('_', 1)[-1]} {v:.1f}°" for k, v in sorted(p.goal.items()))
    ranges = ", ".join(f"{k.split('_', 1)[-1]} ×{v:.2f}"
                       for k, v in sorted(p.range_scale.items())
                       if abs(v - 1.0) > 1e-9)
    return (f"tau {p.tau:.3g}, amplitude {p.amplitude:.3g}" + (f", goal {goal}" if goal else "")
            + (f", range {ranges}" if ranges else ""))


def _change(old: float, new: float) -> str:
    return f"{old:.3g} → {new:.3g}" if abs(new - old) > 1e-9 else f"{new:.3g} (kept)"


def decision_text(d: Decision | None) -> str:
    """What the operator decided, in words (notes are left out: free text can name people)."""
    if d is None:
        return "not decided"
    kind = d.decision or "?"
    params = d.rollout_params() if kind == "edit" else None
    if params is not None:
        return f"edited to {_params_text(params)}"
    return {"accept": "accepted", "reject": "rejected (parameters kept)"}.get(kind, kind)


def _unwrapped_like(subject: AngleTrajectory, robot: AngleTrajectory | None,
                    cols: tuple[str, ...]) -> AngleTrajectory:
    """The subject's angles as the scorer compared them (unwrapped, whole turns matched)."""
    from zeno_session.score import unwrapped_arm

    if not all(c in subject.columns for c in cols):
        return subject
    ref = robot if robot is not None and all(c in robot.columns for c in cols) else None
    return unwrapped_arm(subject, cols, "subject", reference=ref)[0]


# -- pages ---------------------------------------------------------------------------------
def _header(fig: Any, title: str, subtitle: str, page: int, pages: int, code: str) -> None:
    fig.text(_LEFT, 0.955, title, fontsize=15, weight="bold", va="top")
    fig.text(_LEFT, 0.925, subtitle, fontsize=9.5, color="#333333", va="top")
    fig.text(_LEFT, 0.025, f"zeno-session {__version__} · subject {code}", fontsize=7,
             color="#666666")
    fig.text(_LEFT + _WIDTH, 0.025, f"page {page} of {pages}", fontsize=7, color="#666666",
             ha="right")
    fig.add_artist(_rule(fig, 0.912))


def _rule(fig: Any, y: float) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([_LEFT, _LEFT + _WIDTH], [y, y], transform=fig.transFigure, color="#999999",
                  linewidth=0.6)


def _facts(fig: Any, y: float, rows: list[tuple[str, str]], *, key_w: float = 0.17,
           max_lines: int = 6, small: bool = False) -> float:
    """Key/value lines from `y` down (each value at most `max_lines` lines, so a page never
    overflows; a cut value ends in "…"); `small` sets long paragraphs a point smaller.
    Returns the y below the last line."""
    wrap, line, size = (108, _LINE * 0.89, 7.6) if small else (96, _LINE, 8.5)
    for key, value in rows:
        lines = textwrap.wrap(value, wrap, max_lines=max_lines, placeholder=" …") or [""]
        fig.text(_LEFT, y, key, weight="bold", va="top")
        fig.text(_LEFT + key_w, y, "\n".join(lines), va="top", linespacing=1.3, fontsize=size)
        y -= line * len(lines) + 0.004
    return y


def _section(fig: Any, y: float, title: str) -> float:
    fig.text(_LEFT, y, title, fontsize=10.5, weight="bold", va="top")
    return y - 0.022


def _table(fig: Any, y: float, header: list[str], rows: list[list[str]],
           widths: list[float], *, row_h: float = 0.018) -> float:
    """A plain ruled table from `y` down (cells wrapped to their width); returns the y below."""
    x = [_LEFT + sum(widths[:i]) * _WIDTH for i in range(len(widths))]
    for i, h in enumerate(header):
        fig.text(x[i] + 0.004, y, h, weight="bold", va="top", fontsize=8)
    y -= row_h
    fig.add_artist(_rule(fig, y + 0.003))
    for r, row in enumerate(rows):
        cells = _cells(row, widths)
        h = _row_height(cells, row_h)
        if r % 2:
            from matplotlib.patches import Rectangle

            fig.add_artist(Rectangle((_LEFT, y - h + 0.003), _WIDTH, h,
                                     transform=fig.transFigure, color="#f2f2f2", zorder=-1,
                                     linewidth=0))
        for i, c in enumerate(cells):
            fig.text(x[i] + 0.004, y - 0.002, "\n".join(c), va="top", fontsize=8,
                     linespacing=1.25)
        y -= h
    return y


def _cells(row: list[str], widths: list[float]) -> list[list[str]]:
    """Each cell's text wrapped to its column (about 4.6 pt per character at 8 pt)."""
    chars = [max(int(w * _WIDTH * 8.27 * 72 / 4.6), 4) for w in widths]
    return [textwrap.wrap(str(c), chars[i]) or [""] for i, c in enumerate(row)]


def _row_height(cells: list[list[str]], row_h: float = 0.018) -> float:
    return row_h + (max(len(c) for c in cells) - 1) * 0.0122


def paginate(rows: list[list[str]], widths: list[float], first_y: float, next_y: float,
             row_h: float = 0.018) -> list[list[list[str]]]:
    """`rows` cut into pages: as many as fit above the footer from `first_y` (the summary
    page), then from `next_y` on each continuation page (the header takes one row)."""
    pages: list[list[list[str]]] = [[]]
    room = first_y - row_h - _BOTTOM
    for row in rows:
        h = _row_height(_cells(row, widths), row_h)
        if h > room and pages[-1]:
            pages.append([])
            room = next_y - row_h - _BOTTOM
        pages[-1].append(row)
        room -= h
    return pages


def _set_of(values: list[str]) -> str:
    seen: list[str] = []
    for v in values:
        if v not in seen:
            seen.append(v)
    return ", ".join(seen) or "—"


def _group(t: TrialReport) -> str:
    load = "" if t.weight_lb is None else f", {t.weight_lb:g} lb"
    return f"{t.gesture} ({t.hand[:1].upper()}){load}"


def _score_chart(ax: Any, report: SessionReport) -> None:
    """A bar per trial: its weighted score, coloured by gesture × hand × load."""
    groups: list[str] = []
    for t in report.trials:
        if _group(t) not in groups:
            groups.append(_group(t))
    colour = {g: style.GROUPS[i % len(style.GROUPS)] for i, g in enumerate(groups)}
    xs = [t.number for t in report.trials]
    for g in groups:
        pts = [(t.number, t.score.weighted) for t in report.trials
               if _group(t) == g and t.score is not None]
        if pts:
            bars = ax.bar([p[0] for p in pts], [p[1] for p in pts], width=0.6,
                          color=colour[g], label=g)
            many = len(report.trials) > 12  # narrow bars: the labels stand upright
            ax.bar_label(bars, fmt="%.1f", fontsize=6.5 if many else 7.5, padding=2,
                         rotation=90 if many else 0)
    for t in report.trials:
        if t.score is None:
            ax.text(t.number, 0, "not scored", rotation=90, ha="center", va="bottom",
                    fontsize=7, color="#666666")
    ax.set_xticks(xs, [str(x) for x in xs] if len(xs) <= 30 else None)
    if xs:
        ax.set_xlim(min(xs) - 0.7, max(xs) + 0.7)
    ax.set_xlabel("trial")
    units = {t.score.params.get("normalize") or report.normalize for t in report.scored}
    unit = style.dtw_unit(next(iter(units), None)) if len(units) <= 1 else "units differ"
    ax.set_ylabel(f"weighted score A_w\n(DTW, {unit})")
    ax.set_title("Weighted score per trial (lower = closer imitation)", loc="left")
    ax.grid(axis="x", visible=False)
    ax.margins(y=0.15)
    if not report.scored:
        ax.text(0.5, 0.5, "no trial has been scored yet", transform=ax.transAxes, ha="center",
                color="#666666")
    elif ax.get_legend_handles_labels()[0]:
        ax.legend(title="gesture (hand), load", loc="upper left", bbox_to_anchor=(1.0, 1.0),
                  frameon=False, fontsize=7.5, title_fontsize=7.5)


def _proposal_rows(report: SessionReport) -> list[list[str]]:
    rows = []
    for t in report.trials:
        if not t.proposals:
            rows.append([str(t.number), "—", "no proposal", "", "", "", ""])
        for p in t.proposals:
            goal = ", ".join(f"{k.split('_', 1)[-1]} {v:.1f}°"
                             for k, v in sorted(p.params.goal.items())
                             if k not in p.previous.goal
                             or abs(v - p.previous.goal[k]) > 1e-9) or "kept"
            ranges = ", ".join(f"{k.split('_', 1)[-1]} ×{v:.2f}"
                               for k, v in sorted(p.params.range_scale.items())
                               if abs(v - p.previous.range_scale.get(k, 1.0)) > 1e-9)
            goal += f"; range {ranges}" if ranges else ""
            rows.append([str(t.number), p.id, f"{p.status} ({p.phase})",
                         _change(p.previous.tau, p.params.tau),
                         _change(p.previous.amplitude, p.params.amplitude), goal,
                         decision_text(t.decision_for(p))])
    return rows


_PROPOSAL_HEAD = ["trial", "proposal", "status", "tau", "amplitude", "goal; range",
                  "decision"]
_PROPOSAL_W = [0.06, 0.09, 0.14, 0.14, 0.13, 0.2, 0.24]


def _summary_page(fig: Any, report: SessionReport, rows: list[list[str]], pages: int) -> None:
    trials = report.trials
    dates = sorted(d for d in (t.created for t in trials) if d)
    span = when(report.created)
    if dates and when(dates[-1])[:10] != when(report.created)[:10]:
        span += f" (last trial {when(dates[-1])})"
    _header(fig, "Imitation session report", f"Subject {report.subject_code}", 1, pages,
            report.subject_code)
    scored = report.scored
    facts = [("Subject code", report.subject_code), ("Session started", span),
             ("Trials", f"{len(trials)} ({len(scored)} scored)"),
             ("Gestures", _set_of([t.gesture for t in trials])),
             ("Hands", _set_of([t.hand for t in trials])),
             ("Loads", _set_of([f"{t.weight_lb:g} lb" for t in trials
                                if t.weight_lb is not None]))]
    if scored:
        best = min(scored, key=lambda t: t.score.weighted)
        facts.append(("Closest imitation", f"trial {best.number} (A_w "
                                           f"{best.score.weighted:.2f}, {best.label})"))
    _facts(fig, 0.895, facts)  # at most 7 lines: they end above the chart
    ax = fig.add_axes([_LEFT + 0.06, 0.485, _WIDTH - 0.28, 0.235])
    _score_chart(ax, report)
    _section(fig, SUMMARY_TABLE_Y + 0.022, "Proposals and the operator's decisions")
    _table(fig, SUMMARY_TABLE_Y, _PROPOSAL_HEAD, rows, _PROPOSAL_W)


def _continued_page(fig: Any, report: SessionReport, rows: list[list[str]], page: int,
                    pages: int) -> None:
    _header(fig, "Proposals and decisions (continued)", f"Subject {report.subject_code}",
            page, pages, report.subject_code)
    _table(fig, CONTINUED_TABLE_Y, _PROPOSAL_HEAD, rows, _PROPOSAL_W)


def _joint_axes(fig: Any, t: TrialReport, top: float, height: float) -> None:
    """Robot (commanded, measured) vs subject, one panel per joint of the active arm."""
    cols = arm_columns(t.hand) if t.hand in ("right", "left") else ()
    subject = _unwrapped_like(t.subject, t.command, cols) if t.subject is not None else None
    layers = [x for x in (t.command, t.feedback, subject) if x is not None and len(x)]
    if not layers:
        fig.text(_LEFT, top - 0.02, "No robot or subject angles were recorded in this trial.",
                 va="top", color="#666666")
        return
    w, h, gap_x, gap_y = (_WIDTH - 0.09) / 2, (height - 0.06) / 2, 0.09, 0.06
    for k, j in enumerate(JOINTS):
        r, c = divmod(k, 2)
        ax = fig.add_axes([_LEFT + 0.05 + c * (w + gap_x), top - (r + 1) * h - r * gap_y, w, h])
        col = f"{t.hand}_{j}"
        for traj, label, colour, ls in ((t.command, "robot (commanded)", style.ROBOT, "-"),
                                        (t.feedback, "robot (measured)", style.ROBOT_PRESENT,
                                         "--"),
                                        (subject, "subject", style.SUBJECT, "-")):
            if traj is not None and col in traj.columns and len(traj):
                ax.plot(traj.time_s - traj.time_s[0], traj.column(col), ls, color=colour,
                        label=label, linewidth=1.0 if ls == "--" else 1.4)
        ax.set_title(f"{JOINT_PLAIN_NAMES[j]} ({j})", loc="left")
        ax.set_xlabel("time from the start of the take (s)")
        ax.set_ylabel("angle (°)")
        if k == 0 and ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.12), ncol=3, frameon=False)


def _trial_page(fig: Any, report: SessionReport, t: TrialReport, page: int, pages: int) -> None:
    taken = ", ".join(f"{s} take {n}" + (f" of {t.n_takes[s]}" if t.n_takes[s] > 1 else "")
                      for s, n in t.takes.items() if n is not None and s != "dmp")
    _header(fig, f"Trial {t.number}: {t.label}",
            f"{when(t.created)} · {taken or 'no takes'}", page, pages, report.subject_code)
    _joint_axes(fig, t, 0.855, 0.325)
    y = 0.47 if t.command is not None or t.subject is not None else 0.8
    unit = style.dtw_unit(t.score.params.get("normalize") if t.score else report.normalize)
    y = _section(fig, y, f"Score (DTW distances in {unit}; ranges in degrees)")
    if t.score is None:
        y = _facts(fig, y, [("", "not scored" if t.takes.get("score") is None
                             else "the score of this trial cannot be read")])
    else:
        sc = t.score
        rows = []
        for j in JOINTS:
            js = sc.joints.get(f"{t.hand}_{j}")
            if js is None:
                continue
            rows.append([f"{JOINT_PLAIN_NAMES[j]} ({j})", _num(js.dtw, ".1f"),
                         _num(js.dtw_per_step, ".3f"), _num(js.range, ".1f", "°"),
                         _num(js.subject_range, ".1f", "°"), _num(js.amplitude_ratio, ".2f"),
                         "yes" if f"{t.hand}_{j}" in sc.selected_joints else "no"])
        y = _table(fig, y, ["joint", "DTW", "DTW per step", "robot range",
                            "subject range", "amplitude ratio", "in A_w"], rows,
                   [0.27, 0.09, 0.13, 0.13, 0.13, 0.15, 0.1])
        tm = sc.timing
        y = _facts(fig, y - 0.008, [
            ("Weighted score", f"A_w = {sc.weighted:.2f} ({unit}; robot-range weighted mean "
                               "of the joints marked 'in A_w')"),
            ("Compared with", {"feedback": "the robot's measured positions over the motion",
                               "command": "the robot's command"}.get(
                                   t.scored_against, t.scored_against or "the robot's command")),
            ("Timing", f"onset lag {_num(tm.get('lag_s'), '+.2f', ' s')} (subject − robot) · "
                       f"duration ratio {_num(tm.get('duration_ratio'))} (subject / robot) · "
                       f"robot moves {_num(tm.get('robot_onset_s'), '.1f')}–"
                       f"{_num(tm.get('robot_offset_s'), '.1f', ' s')}, subject "
                       f"{_num(tm.get('subject_onset_s'), '.1f')}–"
                       f"{_num(tm.get('subject_offset_s'), '.1f', ' s')}")])
    y = _section(fig, y - 0.006, "Robot")
    facts = [("Parameters run", _params_text(t.params))]
    if t.requested is not None and t.params is not None and t.requested != t.params:
        facts.append(("Requested", _params_text(t.requested)))
    if t.limit_notes:
        facts.append(("Limits", " ".join(t.limit_notes)))
    msg = t.robot_message
    if msg.lower().startswith(t.robot_status.lower()):  # "played: played 247 frames"
        msg = msg[len(t.robot_status):].lstrip(" :,")
    status = t.robot_status + (f": {msg}" if msg else "")
    facts.append(("Playback", status or "—"))
    if t.library:
        facts.append(("Gesture", f"library gesture {t.library}"))
    y = _facts(fig, y, facts, max_lines=3, small=True)
    y = _section(fig, y - 0.006, "Proposal for the next trial and decision")
    if not t.proposals:
        y = _facts(fig, y, [("", "no proposal was made")])
    shown = t.proposals[-2:]
    for k, p in enumerate(shown):
        d = t.decision_for(p)
        y = _facts(fig, y, [(f"Proposal {p.id}",
                             f"{p.status} ({p.phase}): {_params_text(p.params)}")])
        # the reasons get the room left above the footer (problems and the decisions after)
        room = (y - _BOTTOM) / (len(shown) - k) - (1.3 + bool(t.problems)) * _LINE
        y = _facts(fig, y, [("Why", p.reason)], max_lines=max(int(room / _LINE / 0.89), 1),
                   small=True)
        y = _facts(fig, y, [("Decision", decision_text(d)
                             + (f" ({when(str(d.time))})" if d else ""))])
    if t.problems:
        _facts(fig, y - 0.006, [("Not shown", "; ".join(t.problems))], max_lines=2, small=True)


def pdf_bytes(report: SessionReport, paper: str = "a4") -> bytes:
    """The whole report as PDF bytes (matplotlib's Agg/PDF backends, no pyplot state)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    size = PAPER[paper]
    rows = _proposal_rows(report)
    chunks = paginate(rows, _PROPOSAL_W, SUMMARY_TABLE_Y, CONTINUED_TABLE_Y)
    pages = len(chunks) + len(report.trials)
    buf = io.BytesIO()
    meta = {"Title": f"Imitation session report, subject {report.subject_code}",
            "Subject": "zeno-session report (SPEC §13)", "Author": "",
            "Creator": f"zeno-session {__version__}", "Keywords": report.subject_code}
    with matplotlib.rc_context(_RC), PdfPages(buf, metadata=meta) as pdf:
        for i, chunk in enumerate(chunks):
            fig = Figure(figsize=size)
            if i == 0:
                _summary_page(fig, report, chunk, pages)
                if report.problems or any(t.problems for t in report.trials):
                    fig.text(_LEFT, 0.05, textwrap.fill(
                        "Some files could not be read and are left out: "
                        + "; ".join(problems_of(report)), 130), fontsize=7, color="#aa0000")
            else:
                _continued_page(fig, report, chunk, i + 1, pages)
            pdf.savefig(fig)
        for k, t in enumerate(report.trials):
            fig = Figure(figsize=size)
            _trial_page(fig, report, t, len(chunks) + k + 1, pages)
            pdf.savefig(fig)
    return buf.getvalue()

