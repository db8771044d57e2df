"""Score screen: per-joint DTW, weighted score, timing, robot vs subject, and the proposal.

The operator decides on the adaptation proposal here (accept / edit / reject, logged by the
engine), and chooses what comes next: retake the subject, replay, next trial, another
gesture or load, export.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from rich.markup import escape
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import DataTable, Input, Label, Select, Static

from zeno_session.tui.messages import Exported, ReportWritten, Scored
from zeno_session.tui.setup import LOADS, gesture_options
from zeno_session.tui.step import JointPlots, StepScreen, guarded

if TYPE_CHECKING:
    from zeno_session.adapt import Proposal


def _fmt(v: Any, spec: str = ".2f") -> str:
    return "—" if v is None else format(float(v), spec)


class NextTrialScreen(ModalScreen[tuple[str, str, float] | None]):
    """Ask for the next trial's gesture, hand and load (enter confirms, escape cancels)."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape", "cancel", "Cancel"), Binding("f5", "ok", "Start trial")]

    def __init__(self, gesture: str, hand: str, weight: float, bundled: list[str]) -> None:
        super().__init__()
        self._g, self._h, self._w = gesture, hand, weight
        self._options = gesture_options(bundled)

    def compose(self) -> ComposeResult:
        known = [v for _, v in self._options]
        loads = [v for _, v in LOADS]
        w = f"{self._w:g}"
        with Vertical(id="next-box"):
            yield Label("[b]Next trial[/]: gesture, hand and load")
            yield Label("tab / shift+tab move, enter opens a list · [b]F5[/] starts · "
                        "[b]escape[/] cancels", classes="hint")
            yield Label("Gesture")
            yield Select(self._options, value=self._g if self._g in known else "custom",
                         allow_blank=False, id="gesture")
            yield Input(self._g if self._g not in known else "", placeholder="custom gesture",
                        id="gesture-custom")
            yield Label("Hand")
            yield Select((("Right", "right"), ("Left", "left")), value=self._h,
                         allow_blank=False, id="hand")
            yield Label("Load")
            yield Select(LOADS, value=w if w in loads else "custom", allow_blank=False, id="load")
            yield Input("" if w in loads else w, placeholder="weight in lb", id="load-custom")
            yield Static("", id="next-status")

    def on_mount(self) -> None:
        self._show_custom()

    def on_select_changed(self, event: Select.Changed) -> None:
        self._show_custom()

    def _show_custom(self) -> None:
        """The free-text fields show only while their list says "custom"."""
        for select, field in (("#gesture", "#gesture-custom"), ("#load", "#load-custom")):
            custom = str(self.query_one(select, Select).value) == "custom"
            self.query_one(field, Input).display = custom

    def action_ok(self) -> None:
        gesture = str(self.query_one("#gesture", Select).value)
        if gesture == "custom":
            gesture = self.query_one("#gesture-custom", Input).value.strip()
        load = str(self.query_one("#load", Select).value)
        if load == "custom":
            load = self.query_one("#load-custom", Input).value.strip()
        try:
            weight = float(load)
        except ValueError:
            self.query_one("#next-status", Static).update(f"not a weight: {load!r}")
            return
        if not gesture:
            self.query_one("#next-status", Static).update("type the custom gesture's name")
            return
        self.dismiss((gesture, str(self.query_one("#hand", Select).value), weight))

    def action_cancel(self) -> None:
        self.dismiss(None)


class ScoreScreen(StepScreen):
    """Step 5: how well the subject imitated the robot, and what to do next."""

    STEP = "Score"
    HELP_TITLE = "Score and adaptation"
    HELP = (
        "The table gives, per joint of the active arm, the thesis DTW distance between what "
        "the robot did (its feedback, present positions, over the motion: first goal to the "
        "end of the gesture; the command when the take has no feedback) and the subject's "
        "angles, the cost per warping step, the "
        "robot's range (the joint's weight) and the subject's amplitude ratio; the weighted "
        "score A_w combines the selected joints (lower is better). Timing: onset lag and "
        "duration ratio from the warping path.\n\n"
        "The proposal is the next trial's DMP parameters, with the reason:\n"
        "- **a** accept · **e** edit (opens the DMP screen with the proposal) · **r** reject.\n\n"
        "Then: **s** retake the subject · **p** replay the robot · **n** next trial (same "
        "gesture and load, with the accepted parameters) · **g** another gesture or load · "
        "**o** export the session workbook and its PDF report · **d** the PDF report only · "
        "**F2** the session's history."
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("a", "accept", "Accept", tooltip="Accept the proposal for the next trial"),
        Binding("e", "edit", "Edit", tooltip="Edit the proposal on the DMP screen"),
        Binding("r", "reject", "Reject", tooltip="Reject the proposal (keep the parameters)"),
        Binding("s", "retake", "Retake subject", tooltip="Capture the subject again"),
        Binding("p", "replay", "Replay", tooltip="Play the robot again"),
        Binding("n", "next", "Next trial", tooltip="Next trial, same gesture and load"),
        Binding("g", "other", "Gesture/load", tooltip="Next trial with another gesture or load"),
        Binding("o", "export", "Export", tooltip="Write session.xlsx and report.pdf"),
        Binding("d", "report", "PDF report", tooltip="Write the session's report.pdf"),
    ]
    JOB = "score"

    def body(self) -> ComposeResult:
        with Horizontal(id="score-top"):
            with Vertical(id="score-left"):
                yield DataTable(id="score-table", cursor_type="row", zebra_stripes=True)
                yield Static("", id="score-summary")
            with VerticalScroll(id="proposal-box"):
                yield Static("", id="proposal")
        yield JointPlots(self.trial.hand, id="plots")

    @guarded
    def on_mount(self) -> None:
        self.proposal: Proposal | None = None
        self.decided: str | None = None
        trial = self.trial
        subject = trial.used_take("subject")
        fault, robot = trial.robot_fault(), trial.robot_take()
        # a faulted take is never scored: offer the robot retake
        if fault is not None and robot is not None:
            self.status(f"[b red]robot take {robot.number} ended with a "
                        f"fault[/] ({escape(str(fault['robot']))}: "
                        f"{escape(str(fault['message']))}) — it is not scored; [b]p[/] retakes "
                        "the robot step")
            return
        if subject is None:
            self.status("no subject take yet: press [b]s[/] to capture the subject")
            return
        if not trial.score_is_current():  # the engine decides what is stale
            self.status("scoring …")
            self.zapp.run_job(self.JOB, self.zapp.driver.score_job(trial), self,
                              done=lambda scored, _cancelled: Scored(scored.take,
                                                                     scored.proposal))
        else:
            proposals = trial.proposals()
            self.proposal = proposals[-1] if proposals else None
            last = trial.last_decision()
            if last is not None and self.proposal and last.proposal_id == self.proposal.id:
                self.decided = last.decision
            self.show()

    @guarded
    def on_scored(self, event: Scored) -> None:
        self.proposal = event.proposal
        self.decided = None
        self.show()

    def on_exported(self, event: Exported) -> None:
        self.status(f"exported [b]{escape(event.workbook.name)}[/] and "
                    f"[b]{escape(event.report.name)}[/] into the session folder (scores.csv is "
                    "there too)")

    def on_report_written(self, event: ReportWritten) -> None:
        self.status(f"wrote the PDF report [b]{escape(event.report.name)}[/] into the "
                    "session folder")

    @guarded
    def show(self) -> None:
        """Fill the table, summary, proposal and plots from the score take in use."""
        trial = self.trial
        from zeno_session.session.summary import trial_summary

        take = trial.score_take()
        if take is None:
            return
        try:
            sc = take.score()
        except Exception:
            # the modal (guarded) says what is wrong; the screen says what can be done
            self.status(f"[b red]score take {take.number} cannot be read[/] — [b]s[/] captures "
                        "the subject again (a new take is scored) · [b]p[/] replays the robot")
            raise
        table = self.query_one("#score-table", DataTable)
        table.clear(columns=True)
        table.add_columns("joint", "DTW", "per step", "robot range", "amp. ratio", "used")
        for col, j in sc.joints.items():
            # the arm is in the banner: a short joint name keeps the table narrow (80 columns)
            table.add_row(col.split("_", 1)[-1], _fmt(j.dtw, ".1f"), _fmt(j.dtw_per_step),
                          _fmt(j.range, ".1f"), _fmt(j.amplitude_ratio),
                          "✔" if col in sc.selected_joints else "", key=col)
        timing = sc.timing
        kind = str(sc.params.get("robot_series") or "command")
        self.query_one("#score-summary", Static).update(
            f"weighted score A_w = [b]{_fmt(sc.weighted, '.2f')}[/] over "
            f"{', '.join(c.split('_', 1)[1] for c in sc.selected_joints)}\n"
            f"onset lag {_fmt(timing.get('lag_s'))} s · duration ratio "
            f"{_fmt(timing.get('duration_ratio'))} (subject / robot) · robot series: "
            f"[b]{escape(kind)}[/]")
        self.show_proposal()
        series = trial.robot_series()
        layers = [(series.trajectory, f"robot ({series.kind})", "cyan"),
                  (trial.subject_angles(), "subject", "green")]
        self.query_one(JointPlots).show(layers)
        sm = trial_summary(trial, sc)
        self.status(f"trial {sm.trial}: subject take {sm.subject_take} "
                    f"vs robot take {sm.robot_take} — decide on the proposal "
                    "(a/e/r), then n next trial")

    def show_proposal(self) -> None:
        p = self.proposal
        box = self.query_one("#proposal", Static)
        if p is None:
            box.update("no proposal")
            return
        goal = ", ".join(f"{k.split('_', 1)[1]} {v:.1f}°" for k, v in p.params.goal.items())
        ranges = ", ".join(f"{k.split('_', 1)[1]} ×{v:.2f}"
                           for k, v in p.params.range_scale.items())
        refused = p.status == "refused"
        if self.decided:
            decided = f"[b]decision: {self.decided}[/]"
        elif refused:  # the engine refuses to accept it: say so before the operator tries
            decided = ("[b red]breaks the robot limits, cannot be accepted[/]: [b]r[/] reject "
                       "(keep the parameters) · [b]e[/] edit")
        else:
            decided = "[b]a[/] accept · [b]e[/] edit · [b]r[/] reject"
        text = (f"[b]Proposal {escape(p.id)}[/] ({escape(p.status)}, {escape(p.phase)})  "
                f"{decided}\n"
                f"tau {p.previous.tau:.3g} → [b]{p.params.tau:.3g}[/] · amplitude "
                f"{p.previous.amplitude:.3g} → [b]{p.params.amplitude:.3g}[/]"
                + (f"\nrange: {escape(ranges)}" if ranges else "")
                + (f"\ngoal: {escape(goal)}" if goal else ""))
        if p.violations:
            text += "\n[b red]limits:[/] " + escape("; ".join(p.violations))
        box.update(text + f"\n\n{escape(p.reason)}")

    # -- decisions -------------------------------------------------------------------------
    def _decide(self, decision: str) -> None:
        from zeno_session.errors import InputError

        app = self.zapp
        if self.proposal is None:
            self.status("no proposal to decide on yet")
            return
        try:
            self.session.decide(self.proposal, decision)
        except InputError as exc:
            app.show_error("Decision refused", f"{exc.source}: {exc.message}")
            return
        self.decided = decision
        self.show_proposal()
        self.status(f"proposal {decision}ed — [b]n[/] next trial · [b]g[/] other gesture/load"
                    if decision != "reject" else
                    "proposal rejected — the next trial keeps the current parameters")

    def action_accept(self) -> None:
        self._decide("accept")

    def action_reject(self) -> None:
        self._decide("reject")

    @guarded
    def action_edit(self) -> None:
        if self.proposal is None:
            self.status("no proposal to edit yet")
            return
        app, t = self.zapp, self.trial
        # the edited parameters are for the next trial of this gesture: open it now
        app.new_trial(t.gesture, t.hand, t.weight_lb,
                      reuse_trainer=True, pending_edit=self.proposal)

    # -- what next -------------------------------------------------------------------------
    def action_retake(self) -> None:
        self.zapp.goto("subject")

    def action_replay(self) -> None:
        self.zapp.goto("robot")

    @guarded
    def action_next(self) -> None:
        t = self.trial
        self.zapp.new_trial(t.gesture, t.hand, t.weight_lb, reuse_trainer=True)

    @guarded
    def action_other(self) -> None:
        t = self.trial

        def chosen(result: tuple[str, str, float] | None) -> None:
            if result is None:
                return
            gesture, hand, weight = result
            same = gesture == t.gesture
            if not same:
                kind, source = self.zapp.driver.default_trainer(gesture)
                self.zapp.trainer_source = (kind, source)
                self.zapp.subject_source = ("file", self.zapp.driver.default_subject(gesture))
            self.zapp.new_trial(gesture, hand, weight, reuse_trainer=same)

        self.app.push_screen(NextTrialScreen(t.gesture, t.hand, t.weight_lb,
                                             self.zapp.driver.bundled_gestures()), chosen)

    def action_export(self) -> None:
        self.status("exporting the session workbook and the PDF report …")
        self.zapp.run_job("export", self.zapp.driver.export_job(self.session), self,
                          done=lambda files, _cancelled: Exported(files.workbook, files.report))

    def action_report(self) -> None:
        self.status("writing the PDF report …")
        self.zapp.run_job("report", self.zapp.driver.report_job(self.session), self,
                          done=lambda report, _cancelled: ReportWritten(report))
