"""History screen: every trial of the open session, and the weighted score over trials."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal
from textual.screen import Screen
from textual.widgets import DataTable, Footer, Static

from zeno_session.tui.dialogs import estop_hint
from zeno_session.tui.plot import LinePlot, Series
from zeno_session.tui.step import guarded

if TYPE_CHECKING:
    from zeno_session.session.session import Session
    from zeno_session.tui.app import ZenoApp


def trial_rows(session: Session) -> list[dict[str, Any]]:
    """One dict per trial: number, gesture, hand, load, takes in use, score, last decision."""
    from zeno_session.session.summary import trial_summary

    rows = []
    for t in session.trials:
        sm = trial_summary(t)
        params = sm.params
        rows.append({"trial": sm.trial, "gesture": sm.gesture, "hand": sm.hand,
                     "weight_lb": sm.weight_lb, "status": sm.status, "weighted": sm.weighted,
                     "decision": sm.decision,
                     "tau": params.tau if params else None,
                     "amplitude": params.amplitude if params else None,
                     "range_scale": dict(params.range_scale) if params else {}})
    return rows


class HistoryScreen(Screen[None]):
    """All trials of this session (F2 from anywhere; escape goes back)."""

    HELP_TITLE = "Session history"
    HELP = ("Every trial of this session: gesture, hand, load, the take in use of each step "
            "(trainer, DMP, robot, subject, score), the weighted score and the decision on its "
            "proposal. The plot shows the weighted score over trials (lower is better). "
            "**escape** goes back to where you were.")
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape,f2", "close", "Back", tooltip="Back to the step you came from")]

    def compose(self) -> ComposeResult:
        with Horizontal(id="banner-row"):
            yield Static("", id="banner")
            yield estop_hint()
        yield DataTable(id="history", cursor_type="row", zebra_stripes=True)
        yield LinePlot("weighted score over trials", x_unit="", id="history-plot")
        yield Footer()

    @guarded
    def on_mount(self) -> None:
        session = cast("ZenoApp", self.app).session
        if session is None:  # F2 opens this screen only with a session open
            return
        self.query_one("#banner", Static).update(
            f"[reverse] History [/]  [b]{session.subject_code}[/b] · session "
            f"{session.session_id} · {session.folder}")
        table = self.query_one(DataTable)
        table.add_columns("trial", "gesture", "hand", "load lb", "takes T/D/R/S/Sc", "tau",
                          "amplitude", "range ×", "A_w", "decision")
        rows = trial_rows(session)
        for r in rows:
            takes = "/".join("-" if r["status"][s] is None else str(r["status"][s])
                             for s in ("trainer", "dmp", "robot", "subject", "score"))
            table.add_row(str(r["trial"]), r["gesture"], r["hand"], f"{r['weight_lb']:g}", takes,
                          "" if r["tau"] is None else f"{r['tau']:.3g}",
                          "" if r["amplitude"] is None else f"{r['amplitude']:.3g}",
                          " ".join(f"{k.split('_', 1)[-1]} {v:.2f}"
                                   for k, v in sorted(r["range_scale"].items())),
                          "" if r["weighted"] is None else f"{r['weighted']:.2f}",
                          r["decision"] or "")
        scored = [r for r in rows if r["weighted"] is not None]
        plot = self.query_one(LinePlot)
        if scored:
            x = np.array([r["trial"] for r in scored], float)
            y = np.array([r["weighted"] for r in scored], float)
            plot.set_series([Series("A_w", x, y, "green")])

    def action_close(self) -> None:
        self.app.pop_screen()
