"""One trial of a session (SPEC §1, §8): its folder's state and typed access to its takes.

A `Trial` knows which take of each step is in use, which are stale (`stale_steps`), what
is due next, and loads the data of the takes in use; the steps themselves (capture, fit,
rollout, replay, score, propose) are functions in `session.steps`, which are also the
methods of the same names here (`trial.fit()` is `steps.fit(trial)`). Takes are read and
made as typed records (`session.records`); writes to trial.json go through the session's
lock.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zeno_session.adapt import Proposal, RolloutParams
from zeno_session.atomic import atomic_write_json
from zeno_session.errors import InputError
from zeno_session.session import robot_take as rt
from zeno_session.session import steps, store
from zeno_session.session.records import (
    Decision,
    DmpTake,
    RobotTake,
    ScoreTake,
    SubjectTake,
    TrainerTake,
    TrialSetup,
    typed_take,
)
from zeno_session.session.store import TakeRecord
from zeno_session.trajectory import AngleTrajectory, read_angles_csv

if TYPE_CHECKING:
    from zeno_session.session.records import _Take
    from zeno_session.session.session import Session

Progress = Callable[[float, float], None]


def stale_steps_of(used: dict[str, Any]) -> list[str]:
    """`Trial.stale_steps` of the typed takes in use (step -> take or None)."""

    def made_from(step: str, source: str) -> bool:
        t, src = used[step], used[source]
        return t is None or src is None or getattr(t, f"{source}_take") in (None, src.number)

    out = []
    if not made_from("dmp", "trainer"):
        out.append("dmp")
    if not made_from("robot", "dmp"):
        out.append("robot")
    if not (made_from("score", "subject") and made_from("score", "robot")):
        out.append("score")
    return out


class Trial:
    """One trial folder: takes of each step, which one is used, proposals and decisions."""

    def __init__(self, session: Session, number: int, folder: Path) -> None:
        self.session = session
        self.number = number
        self.folder = folder

    # state ----------------------------------------------------------------------------
    @property
    def data(self) -> dict[str, Any]:
        """trial.json as stored now."""
        return store.read_json(self.folder / store.TRIAL_FILE)

    @property
    def setup(self) -> TrialSetup:
        """trial.json as stored now, typed (`records.TrialSetup`)."""
        return TrialSetup.from_record(self.data)

    @property
    def gesture(self) -> str:
        return str(self.setup.gesture)

    @property
    def hand(self) -> str:
        return str(self.setup.hand)

    @property
    def weight_lb(self) -> float:
        return float(self.setup.weight_lb)  # type: ignore[arg-type]

    @property
    def body_weight_lb(self) -> float | None:
        v = self.setup.body_weight_lb
        return None if v is None else float(v)

    @property
    def planned_params(self) -> RolloutParams:
        """The rollout params this trial was set up with (ideal or an accepted proposal)."""
        return self.setup.rollout_params()

    def takes(self, step: str) -> list[TakeRecord]:
        """Complete takes of `step`, oldest first."""
        return store.list_takes(self.folder, step)

    def used_take(self, step: str) -> TakeRecord | None:
        """The take of `step` in use (the latest unless the operator chose another)."""
        n = self.setup.used_take(step)
        if n is None:
            return None
        for t in self.takes(step):
            if t.number == n:
                return t
        return None

    def _typed_used(self) -> dict[str, Any]:
        """Step -> the typed take in use (None = not done yet), trial.json read once."""
        setup = self.setup
        out: dict[str, Any] = {}
        for step in store.STEPS:
            n = setup.used_take(step)
            rec = None if n is None else next((t for t in self.takes(step) if t.number == n),
                                              None)
            out[step] = typed_take(rec)
        return out

    def status(self) -> dict[str, int | None]:
        """Step -> number of the take in use (None = not done yet)."""
        return {step: (t.number if t else None) for step, t in self._typed_used().items()}

    def stale_steps(self) -> list[str]:
        """Steps whose take in use was made from an input that is no longer the one in use.

        E.g. a trainer retake makes the DMP stale; a subject retake, or a new robot take,
        makes the score stale. Stale takes stay valid records; redo the step to refresh.
        """
        return stale_steps_of(self._typed_used())

    def score_is_current(self) -> bool:
        """True when a score take is in use and it compares the subject and robot takes
        now in use (else the score step is due again: `stale_steps`)."""
        return self.used_take("score") is not None and "score" not in self.stale_steps()

    def next_step(self) -> str | None:
        """What to do next: trainer, dmp, robot (rollout), replay, subject, score or None.

        A step is due when it has no take in use or its take is stale (`stale_steps`);
        "replay" is due while the robot take in use has not been played to the end.
        """
        used = self._typed_used()  # one reading of the folder for every step's answer
        stale = set(stale_steps_of(used))
        for step in ("trainer", "dmp", "robot"):
            if used[step] is None or step in stale:
                return step
        robot = used["robot"]
        if robot.status != rt.PLAYED:
            return "replay"
        for step in ("subject", "score"):
            if used[step] is None or step in stale:
                return step
        return None

    def robot_played(self) -> bool:
        """True when the robot take in use was played to the end or stopped (not faulted)."""
        t = self.robot_take()
        return bool(t and t.status in (rt.PLAYED, rt.STOPPED))

    def robot_fault(self) -> dict[str, Any] | None:
        """The fault of the robot take in use ({robot, message, ...}), or None."""
        return rt.fault_of(self.robot_take())

    def use_take(self, step: str, number: int) -> None:
        """Mark take `number` of `step` as the one in use (the others stay on disk)."""
        if not any(t.number == number for t in self.takes(step)):
            raise InputError(self.folder / step, f"no complete take {number}")
        self._set_used(step, number)
        self.session.log("take_selected", trial=self.number, step=step, take=number)

    # typed takes in use (None = that step not done yet) ---------------------------------
    def trainer_take(self) -> TrainerTake | None:
        return typed_take(self.used_take("trainer"))

    def dmp_take(self) -> DmpTake | None:
        return typed_take(self.used_take("dmp"))

    def robot_take(self) -> RobotTake | None:
        return typed_take(self.used_take("robot"))

    def subject_take(self) -> SubjectTake | None:
        return typed_take(self.used_take("subject"))

    def score_take(self) -> ScoreTake | None:
        return typed_take(self.used_take("score"))

    def typed_takes(self, step: str) -> list[Any]:
        """Complete takes of `step` as typed records, oldest first."""
        return [typed_take(t) for t in self.takes(step)]

    def decision_records(self) -> list[Decision]:
        """This trial's decisions as typed records, oldest first."""
        return [Decision.from_record(d) for d in self.decisions()]

    def last_decision(self) -> Decision | None:
        records = self.decision_records()
        return records[-1] if records else None

    def decisions(self) -> list[dict[str, Any]]:
        """Decision records of this trial, oldest first."""
        return store.decision_files(self.folder, "decision")

    def proposals(self) -> list[Proposal]:
        """Proposals made for this trial, oldest first."""
        out = []
        for d in store.decision_files(self.folder, "proposal"):
            try:
                out.append(Proposal.from_dict(d))
            except (KeyError, TypeError, ValueError):
                continue
        return out

    # loaded data ----------------------------------------------------------------------
    def trainer_angles(self) -> AngleTrajectory:
        return read_angles_csv(self._need("trainer").angles_file)

    def model(self) -> Any:
        """The DMP in use (`zeno_session.dmp.DMP`)."""
        from zeno_session.dmp import DMP

        return DMP.load(self._need("dmp").model_file)

    def command(self) -> AngleTrajectory:
        """The robot trajectory commanded (the rollout in use)."""
        return read_angles_csv(self._need("robot").command_file)

    def feedback(self) -> AngleTrajectory | None:
        """Present positions read back during replay (None before replay)."""
        p = self._need("robot").feedback_file
        return read_angles_csv(p) if p.is_file() else None

    def robot_series(self) -> Any:
        """The robot series a score of the robot take in use compares with the subject
        (`zeno_session.robot.series.RobotSeries`: feedback over the motion, or the command)."""
        return rt.scored_series_of(self._need("robot"))

    def subject_angles(self) -> AngleTrajectory:
        return read_angles_csv(self._need("subject").angles_file)

    def score_result(self) -> Any:
        """The `Score` in use (`zeno_session.score.Score`)."""
        return self._need("score").score()

    def preview(self, params: RolloutParams | None = None) -> tuple[AngleTrajectory, list[str]]:
        """Roll out the DMP in use with `params` (nothing saved) and list limit violations."""
        from zeno_session.adapt import check_params

        params = params or self.planned_params
        violations, traj = check_params(self.model(), params, self.session.robot_config,
                                        arm=self.hand)
        return traj, violations

    def played_params(self) -> RolloutParams | None:
        """The params of the robot take in use (what the robot ran or will run), if any."""
        take = self.robot_take()
        return take.rollout_params() if take is not None else None

    # steps: the functions of `session.steps`, each taking the trial first ---------------
    capture_trainer = steps.capture_trainer
    reuse_trainer = steps.reuse_trainer
    fit = steps.fit
    rollout = steps.rollout
    replay = steps.replay
    capture_subject = steps.capture_subject
    score = steps.score
    propose = steps.propose
    save_gesture = steps.save_gesture

    # internals ------------------------------------------------------------------------
    def _need(self, step: str) -> Any:
        """The typed take of `step` in use, or `InputError` (that step is not done yet)."""
        t = typed_take(self.used_take(step))
        if t is None:
            raise InputError(f"trial {self.number}", f"no {step} take yet (do that step first)")
        return t

    def _write_setup(self, setup: TrialSetup) -> None:
        atomic_write_json(self.folder / store.TRIAL_FILE, setup.to_manifest())

    def _update(self, **changes: Any) -> None:
        with self.session._lock:
            self._write_setup(replace(self.setup, **changes))

    def _set_used(self, step: str, number: int) -> None:
        with self.session._lock:
            self._write_setup(self.setup.using(step, number))

    def _finish(self, take: _Take) -> TakeRecord:
        """Write the take's manifest (the take is now complete) and mark it used."""
        manifest = store.complete_take(take.folder,
                                       take.stamped(store.now_iso()).to_manifest())
        self._set_used(take.STEP, take.number)
        return TakeRecord(take.STEP, take.number, take.folder, manifest)

    def _reconcile(self) -> None:
        """After a crash: a take completed but not yet marked used becomes the one in use."""
        setup = self.setup.reconciled({step: [t.number for t in self.takes(step)]
                                       for step in store.STEPS})
        if setup is not None:
            self._write_setup(setup)

    def _write_decision(self, record: dict[str, Any]) -> None:
        atomic_write_json(store.next_decision_file(self.folder, "decision")[0], record)
