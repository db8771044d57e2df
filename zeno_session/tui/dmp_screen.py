"""DMP screen: the demonstration against what the DMP learned, and the rollout parameters.

Editing tau, amplitude, goal or basis width re-plots the rollout live (in a worker, nothing
saved, nothing moves) and shows any robot-limit violation; F5 takes the parameters to the
robot replay (a new basis width is then learned as a new DMP take).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

from rich.markup import escape
from textual import on
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, VerticalScroll
from textual.widgets import Input, Label, Static

from zeno_session.tui.messages import DmpFitted, DmpLoaded, PreviewReady
from zeno_session.tui.step import JOINTS, JointPlots, StepScreen, guarded

PREVIEW_DELAY = 0.15  # seconds of quiet typing before the live re-plot


class DmpScreen(StepScreen):
    """Step 2: original vs learned per joint, fit error, parameter edits with live re-plot."""

    STEP = "DMP"
    HELP_TITLE = "DMP: learned movement and its parameters"
    HELP = (
        "Each plot shows the trainer's demonstration (original) and the DMP rollout with the "
        "parameters on the left (learned). The fit error is the RMSE of the tau = 1 rollout "
        "against the demonstration, per joint.\n\n"
        "- **tau**: time scale relative to the demonstration (2 = twice as slow).\n"
        "- **amplitude**: factor on the learned forcing term (movement size).\n"
        "- **goal**: end angle per joint, degrees (empty = as demonstrated).\n"
        "- **range ×**: per-joint range scale about the start (empty = 1): the joint's whole "
        "motion, end included, scaled (what adaptation proposes).\n"
        "- **width**: basis-function width h (a new value is learned again).\n\n"
        "Every edit re-plots at once; nothing is saved and nothing moves until **F5**. A "
        "rollout that would break a joint or speed limit is shown in red and cannot run.\n"
        "**F7** raises tau just enough for the robot's speed limits (a fast demonstration), "
        "**F6** resets to the trial's planned parameters, **F4** goes back to the trainer."
    )
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("f5", "accept", "To robot", tooltip="Use these parameters for the robot replay"),
        Binding("f6", "reset", "Reset", tooltip="Back to the trial's planned parameters"),
        Binding("f7", "slow", "Slow to limits",
                tooltip="Raise tau just enough for the robot's speed limits"),
        Binding("f4", "back", "Trainer", tooltip="Back to the trainer demonstration"),
    ]

    def body(self) -> ComposeResult:
        with Horizontal(id="dmp-body"):
            with VerticalScroll(id="dmp-params"):
                yield Label("Rollout parameters", classes="heading")
                for label, field in (("tau", "tau"), ("amplitude", "amplitude"),
                                     ("width h", "width")):
                    yield Horizontal(Label(label, classes="field-label"),
                                     Input(id=field, type="number", compact=True),
                                     classes="field")
                yield Label("goal (deg)", classes="heading")
                for j in JOINTS:
                    yield Horizontal(Label(j, classes="field-label"),
                                     Input(id=f"goal-{j}", type="number", compact=True,
                                           placeholder="as demonstrated"), classes="field")
                yield Label("range ×", classes="heading")
                for j in JOINTS:
                    yield Horizontal(Label(j, classes="field-label"),
                                     Input(id=f"range-{j}", type="number", compact=True,
                                           placeholder="1"), classes="field")
                yield Static("", id="fit-error")
            yield JointPlots(self.trial.hand, id="plots")

    @guarded
    def on_mount(self) -> None:
        self._timer: Any = None
        self._model: Any = None
        self._violations: list[str] = []
        self._learned_width: float | None = None
        self._note = ""
        self._note_tau: float | None = None
        self.load()

    def load(self) -> None:
        """Load the DMP in use and its fit error in a worker (the first rollout is slow)."""
        from zeno_session.tui.driver import slow_to_limits

        app = self.zapp
        trial = self.trial
        chosen = app.rollout_params or (app.pending_edit.params if app.pending_edit else None)
        self.status("loading the DMP …")

        def job(progress: Any, cancel: Any) -> DmpLoaded:
            model = trial.model()
            params, raised = chosen or trial.planned_params, None
            if chosen is None:
                # the planned pace may be faster than the servos allow (the bundled wave is):
                # start from the same movement slowed just enough, and say so (the engine's
                # rule gives None when a joint limit is broken: slowing down cannot fix that)
                fixed = slow_to_limits(trial, params, model=model)
                if fixed is not None and fixed.tau != params.tau:
                    raised, params = params.tau, fixed
            return DmpLoaded(model, model.fit_rmse_deg, params, raised)

        app.run_job("dmp-load", job, self)

    @guarded
    def on_dmp_loaded(self, event: DmpLoaded) -> None:
        """Fill the fields from the trial (or the proposal being edited) and draw."""
        app = self.zapp
        model, rmse, params, raised_from = (event.model, event.rmse, event.params,
                                            event.raised_from)
        self._model = model
        self._learned_width = float(model.params["width"])
        self._note = (f"tau raised from {raised_from:g} to {params.tau:.3g} so the servos' "
                      "speed limits hold (F6 resets) — " if raised_from is not None else "")
        self._note_tau = params.tau if raised_from is not None else None
        self._fill(params, model)
        self.query_one("#fit-error", Static).update(
            "fit error (RMSE):\n" + "\n".join(f"  {c.split('_', 1)[1]:>5}: {v:6.2f}°"
                                              for c, v in rmse.items()))
        if app.pending_edit is not None:
            self.status(f"editing proposal {app.pending_edit.id}: change the values, F5 to use")
        self.schedule_preview(0.0)

    def _fill(self, params: Any, model: Any) -> None:
        self.query_one("#tau", Input).value = f"{params.tau:g}"
        self.query_one("#amplitude", Input).value = f"{params.amplitude:g}"
        self.query_one("#width", Input).value = f"{float(model.params['width']):g}"
        hand = self.trial.hand
        for j in JOINTS:
            col = f"{hand}_{j}"
            g = params.goal.get(col)
            self.query_one(f"#goal-{j}", Input).value = "" if g is None else f"{g:g}"
            self.query_one(f"#goal-{j}", Input).placeholder = (
                f"{model.goal[col]:.1f} (demo)" if col in model.goal else "as demonstrated")
            r = params.range_scale.get(col)
            self.query_one(f"#range-{j}", Input).value = "" if r is None else f"{r:g}"

    # -- parameters ----------------------------------------------------------------------
    def params(self) -> tuple[Any, float]:
        """(RolloutParams, width) from the fields; ValueError names the bad field."""
        from zeno_session.adapt import RolloutParams

        def num(field: str, what: str) -> float:
            text = self.query_one(f"#{field}", Input).value.strip()
            try:
                v = float(text)
            except ValueError:
                raise ValueError(f"{what}: not a number ({text!r})") from None
            if not math.isfinite(v):
                raise ValueError(f"{what}: not a finite number")
            return v

        tau = num("tau", "tau")
        if tau <= 0:
            raise ValueError("tau must be > 0")
        amplitude = num("amplitude", "amplitude")
        width = num("width", "basis width")
        if width <= 0:
            raise ValueError("basis width must be > 0")
        if self._learned_width is not None and \
                self.query_one("#width", Input).value.strip() == f"{self._learned_width:g}":
            width = self._learned_width  # the field shows the learned width, rounded
        hand = self.trial.hand
        goal, scale = {}, {}
        for j in JOINTS:
            if self.query_one(f"#goal-{j}", Input).value.strip():
                goal[f"{hand}_{j}"] = num(f"goal-{j}", f"goal {j}")
            if self.query_one(f"#range-{j}", Input).value.strip():
                scale[f"{hand}_{j}"] = num(f"range-{j}", f"range {j}")
                if scale[f"{hand}_{j}"] < 0:
                    raise ValueError(f"range {j} must be >= 0")
        return RolloutParams(tau=tau, amplitude=amplitude, goal=goal, range_scale=scale), width

    @on(Input.Changed)
    def _changed(self, event: Input.Changed) -> None:
        self.schedule_preview(PREVIEW_DELAY)

    def schedule_preview(self, delay: float) -> None:
        if self._timer is not None:
            self._timer.stop()
        self._timer = self.set_timer(delay, self.run_preview) if delay else None
        if not delay:
            self.run_preview()

    def run_preview(self) -> None:
        """Roll out the current fields in a worker; the plots follow when it ends."""
        from zeno_session.tui.driver import preview, slow_to_limits

        if self._model is None:
            return
        try:
            params, width = self.params()
        except ValueError as exc:
            self.status(f"[b yellow]{escape(str(exc))}[/]")
            return
        trial, model = self.trial, self._model
        self._preview_seq = seq = getattr(self, "_preview_seq", 0) + 1

        def job(progress: Any, cancel: Any) -> PreviewReady:
            model_w, traj, violations = preview(trial, params, width, model=model)
            # F7 is offered when the engine's slow-down rule can make this rollout safe
            fixable = bool(violations) and slow_to_limits(trial, params, model=model_w) \
                is not None
            return PreviewReady(seq, params, width, model_w, traj, violations, fixable)

        self.zapp.run_job("preview", job, self)

    @guarded
    def on_preview_ready(self, event: PreviewReady) -> None:
        if event.seq != self._preview_seq:
            return  # an older edit's rollout finished late: the newer one will draw
        params, traj, violations = event.params, event.trajectory, event.violations
        self._violations = violations
        demo = event.model.demonstration
        self.query_one(JointPlots).show([(demo, "original", "cyan"),
                                         (traj, "learned", "magenta")])
        if violations:
            hint = " — [b]F7[/] slows it down to fit" if event.fixable else ""
            self.status("[b red]cannot run[/]: " + escape("; ".join(violations)) + hint)
        elif traj is not None:
            settle = traj.meta.get("settled_s")
            # the "tau raised" note holds only while tau is still the raised value
            noted = self._note_tau
            note = self._note if noted and abs(params.tau - noted) <= 1e-5 * noted else ""
            self.status(note + f"rollout {traj.duration:.2f} s"
                        + (f" (settled at {settle:.2f} s)" if settle else "")
                        + f", tau {params.tau:.3g}, amplitude {params.amplitude:.3g}, "
                        f"width {event.width:g} — within the robot limits; [b]F5[/] to use "
                        "(tab moves to a field to edit it)")

    @guarded
    def on_dmp_fitted(self, event: DmpFitted) -> None:  # F5 with a new basis width
        self.advance("robot")

    # -- actions -------------------------------------------------------------------------
    @guarded
    def action_accept(self) -> None:
        from zeno_session.errors import InputError

        app = self.zapp
        try:
            params, width = self.params()
        except ValueError as exc:
            self.status(f"[b red]{escape(str(exc))}[/]")
            return
        if self._violations:
            self.status("[b red]cannot run[/]: " + escape("; ".join(self._violations)))
            app.bell()
            return
        trial = self.trial
        if app.pending_edit is not None:
            try:
                self.session.decide(app.pending_edit, "edit", edited=params)
            except InputError as exc:
                app.show_error("Edited parameters refused", f"{exc.source}: {exc.message}")
                return
            app.pending_edit = None
        app.rollout_params = params
        dmp = trial.dmp_take()  # the DMP in use: the fields were filled from it
        if (dmp is not None and self._learned_width is not None
                and abs(width - self._learned_width) > 1e-12):
            fit = dataclasses.replace(dmp.fit_params(), width=width)
            self.status(f"learning the DMP again with width {width:g} …")
            app.run_job("refit", lambda p, c: trial.fit(fit, cancel=c), self,
                        done=lambda take, _cancelled: DmpFitted(take))
            return
        self.advance("robot")

    @guarded
    def action_slow(self) -> None:
        from zeno_session.tui.driver import slow_to_limits

        try:
            params, width = self.params()
        except ValueError as exc:
            self.status(f"[b red]{escape(str(exc))}[/]")
            return
        fixed = slow_to_limits(self.trial, params, width, model=self._model)
        if fixed is None:
            self.status("[b red]slowing down cannot fix this[/]: a joint limit is broken; "
                        "change amplitude or goal")
            return
        self.query_one("#tau", Input).value = f"{fixed.tau:.3g}"
        self.schedule_preview(0.0)

    @guarded
    def action_reset(self) -> None:
        app = self.zapp
        app.rollout_params = None
        self._note = ""
        if self._model is not None:
            self._fill(self.trial.planned_params, self._model)
        self.schedule_preview(0.0)

    def action_back(self) -> None:
        self.zapp.goto("trainer")
