"""One trial of a session (SPEC §1, §8): its folder's state and typed access to its takes.

A `Trial` knows which take of each step is in use, which are stale (`stale_steps`), what
is due next, and loads the data of the takes in use; the steps themselves (capture, fit,
rollout, replay, score, propose) are functions in `session.steps`, called by the methods
of the same names here. Writes to trial.json go through the session's lock.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zeno_session.adapt import AdaptConfig, Proposal, RolloutParams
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
    typed_take,
)
from zeno_session.session.store import TakeRecord
from zeno_session.trajectory import AngleTrajectory, read_angles_csv

if TYPE_CHECKING:
    from zeno_session.capture import CaptureSettings
    from zeno_session.dmp import FitParams
    from zeno_session.score import ScoreParams
    from zeno_session.session.session import Session

Progress = Callable[[float, float], None]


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
    def gesture(self) -> str:
        return str(self.data["gesture"])

    @property
    def hand(self) -> str:
        return str(self.data["hand"])

    @property
    def weight_lb(self) -> float:
        return float(self.data["weight_lb"])

    @property
    def body_weight_lb(self) -> float | None:
        v = self.data.get("body_weight_lb")
        return None if v is None else float(v)

    @property
    def planned_params(self) -> RolloutParams:
        """The rollout params this trial was set up with (ideal or an accepted proposal)."""
        return RolloutParams.from_dict(self.data.get("planned_params"))

    def takes(self, step: str) -> list[TakeRecord]:
        """Complete takes of `step`, oldest first."""
        return store.list_takes(self.folder, step)

    def used_take(self, step: str) -> TakeRecord | None:
        """The take of `step` in use (the latest unless the operator chose another)."""
        n = self.data["used"].get(step)
        if n is None:
            return None
        for t in self.takes(step):
            if t.number == n:
                return t
        return None

    def status(self) -> dict[str, int | None]:
        """Step -> number of the take in use (None = not done yet)."""
        return {step: (t.number if (t := self.used_take(step)) else None) for step in store.STEPS}

    def stale_steps(self) -> list[str]:
        """Steps whose take in use was made from an input that is no longer the one in use.

        E.g. a trainer retake makes the DMP stale; a subject retake, or a new robot take,
        makes the score stale. Stale takes stay valid records; redo the step to refresh.
        """
        used = {step: self.used_take(step) for step in store.STEPS}
        out = []

        def made_from(step: str, key: str, source: str) -> bool:
            t, src = used[step], used[source]
            return t is None or src is None or t.manifest.get(key) in (None, src.number)

        if not made_from("dmp", "trainer_take", "trainer"):
            out.append("dmp")
        if not made_from("robot", "dmp_take", "dmp"):
            out.append("robot")
        if not (made_from("score", "subject_take", "subject")
                and made_from("score", "robot_take", "robot")):
            out.append("score")
        return out

    def score_is_current(self) -> bool:
        """True when a score take is in use and it compares the subject and robot takes
        now in use (else the score step is due again: `stale_steps`)."""
        return self.used_take("score") is not None and "score" not in self.stale_steps()

    def next_step(self) -> str | None:
        """What to do next: trainer, dmp, robot (rollout), replay, subject, score or None.

        A step is due when it has no take in use or its take is stale (`stale_steps`);
        "replay" is due while the robot take in use has not been played to the end.
        """
        st = self.status()
        stale = set(self.stale_steps())
        for step in ("trainer", "dmp", "robot"):
            if st[step] is None or step in stale:
                return step
        robot = self.used_take("robot")
        if robot is None or robot.manifest.get("status") != "played":
            return "replay"
        for step in ("subject", "score"):
            if st[step] is None or step in stale:
                return step
        return None

    def robot_played(self) -> bool:
        """True when the robot take in use was played to the end or stopped (not faulted)."""
        t = self.used_take("robot")
        return bool(t and t.manifest.get("status") in (rt.PLAYED, rt.STOPPED))

    def robot_fault(self) -> dict[str, Any] | None:
        """The fault of the robot take in use ({robot, message, ...}), or None."""
        return rt.fault_of(self.used_take("robot"))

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
        d = self.folder / "decisions"
        if not d.is_dir():
            return []
        out = []
        for p in sorted(d.glob("decision_*.json")):
            try:
                out.append(store.read_json(p))
            except InputError:
                continue
        return out

    def proposals(self) -> list[Proposal]:
        """Proposals made for this trial, oldest first."""
        d = self.folder / "decisions"
        if not d.is_dir():
            return []
        out = []
        for p in sorted(d.glob("proposal_*.json")):
            try:
                out.append(Proposal.from_dict(store.read_json(p)))
            except (InputError, KeyError, TypeError, ValueError):
                continue
        return out

    # loaded data ----------------------------------------------------------------------
    def trainer_angles(self) -> AngleTrajectory:
        return read_angles_csv(self._need("trainer").file("angles.csv"))

    def model(self) -> Any:
        """The DMP in use (`zeno_session.dmp.DMP`)."""
        from zeno_session.dmp import DMP

        return DMP.load(self._need("dmp").file("model.json"))

    def command(self) -> AngleTrajectory:
        """The robot trajectory commanded (the rollout in use)."""
        return read_angles_csv(self._need("robot").file("command.csv"))

    def feedback(self) -> AngleTrajectory | None:
        """Present positions read back during replay (None before replay)."""
        p = self._need("robot").file("feedback.csv")
        return read_angles_csv(p) if p.is_file() else None

    def robot_series(self) -> Any:
        """The robot series a score of the robot take in use compares with the subject
        (`zeno_session.robot.series.RobotSeries`: feedback over the motion, or the command)."""
        return rt.scored_series_of(self._need("robot"))

    def subject_angles(self) -> AngleTrajectory:
        return read_angles_csv(self._need("subject").file("angles.csv"))

    def score_result(self) -> Any:
        """The `Score` in use (`zeno_session.score.Score`)."""
        return ScoreTake.from_record(self._need("score")).score()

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

    # steps (zeno_session.session.steps does the work) ---------------------------------
    def capture_trainer(self, source: str | os.PathLike[str] | int | None = None, *,
                        gesture_name: str | None = None, version: int | None = None,
                        library: str | os.PathLike[str] | None = None,
                        settings: CaptureSettings | None = None, arm: str | None = None,
                        progress: Progress | None = None,
                        cancel: threading.Event | None = None,
                        stop: threading.Event | None = None) -> TakeRecord:
        """Trainer demonstration from a recording or a library gesture (`steps.capture_trainer`)."""
        return steps.capture_trainer(self, source, gesture_name=gesture_name, version=version,
                                     library=library, settings=settings, arm=arm,
                                     progress=progress, cancel=cancel, stop=stop)

    def reuse_trainer(self, other: Trial) -> TakeRecord:
        """Use another trial's trainer take and DMP (`steps.reuse_trainer`)."""
        return steps.reuse_trainer(self, other)

    def fit(self, params: FitParams | None = None, *, progress: Progress | None = None,
            cancel: threading.Event | None = None) -> TakeRecord:
        """Learn the DMP from the trainer take in use (`steps.fit`)."""
        return steps.fit(self, params, progress=progress, cancel=cancel)

    def rollout(self, params: RolloutParams | None = None, *,
                time_stretch: bool = True) -> TakeRecord:
        """Roll out the DMP into a new robot take, limit policy applied (`steps.rollout`)."""
        return steps.rollout(self, params, time_stretch=time_stretch)

    def replay(self, robot: Any = None, *, progress: Progress | None = None,
               stop_event: threading.Event | None = None, realtime: bool = True,
               rate_hz: float | None = None) -> TakeRecord:
        """Play the robot take in use on `robot` (default: the session's; `steps.replay`)."""
        return steps.replay(self, robot, progress=progress, stop_event=stop_event,
                            realtime=realtime, rate_hz=rate_hz)

    def capture_subject(self, source: str | os.PathLike[str] | int, *,
                        settings: CaptureSettings | None = None,
                        progress: Progress | None = None,
                        cancel: threading.Event | None = None,
                        stop: threading.Event | None = None) -> TakeRecord:
        """The subject's imitation as a new subject take (`steps.capture_subject`)."""
        return steps.capture_subject(self, source, settings=settings, progress=progress,
                                     cancel=cancel, stop=stop)

    def score(self, params: ScoreParams | None = None) -> TakeRecord:
        """Score the subject take in use against the robot take (`steps.score`)."""
        return steps.score(self, params)

    def propose(self, config: AdaptConfig | None = None) -> Proposal:
        """SPEC §6 proposal for the next trial from this trial's score (`steps.propose`)."""
        return steps.propose(self, config)

    def save_gesture(self, name: str, *, library: str | os.PathLike[str] | None = None,
                     description: str = "") -> Any:
        """Save this trial's trainer take + DMP as a library gesture (`steps.save_gesture`)."""
        return steps.save_gesture(self, name, library=library, description=description)

    # internals ------------------------------------------------------------------------
    def _need(self, step: str) -> TakeRecord:
        t = self.used_take(step)
        if t is None:
            raise InputError(f"trial {self.number}", f"no {step} take yet (do that step first)")
        return t

    def _update(self, **changes: Any) -> None:
        with self.session._lock:
            data = self.data
            data.update(changes)
            atomic_write_json(self.folder / store.TRIAL_FILE, data)

    def _set_used(self, step: str, number: int) -> None:
        with self.session._lock:
            data = self.data
            data["used"][step] = number
            known = data.setdefault("known_takes", {}).setdefault(step, [])
            if number not in known:
                known.append(number)
            atomic_write_json(self.folder / store.TRIAL_FILE, data)

    def _finish(self, step: str, folder: Path, n: int, manifest: dict[str, Any]) -> TakeRecord:
        """Write the manifest (the take is now complete) and mark it used."""
        manifest = store.complete_take(folder, {"created": store.now_iso(), **manifest})
        self._set_used(step, n)
        return TakeRecord(step, n, folder, manifest)

    def _reconcile(self) -> None:
        """After a crash: a take completed but not yet marked used becomes the one in use."""
        data = self.data
        changed = False
        for step in store.STEPS:
            known = set(data.setdefault("known_takes", {}).setdefault(step, []))
            for t in self.takes(step):
                if t.number not in known:
                    data["known_takes"][step].append(t.number)
                    data["used"][step] = t.number
                    changed = True
        if changed:
            atomic_write_json(self.folder / store.TRIAL_FILE, data)

    def _next_record(self, kind: str) -> tuple[Path, int]:
        """The decisions folder (made if needed) and the next free number of a `kind` file."""
        d = self.folder / "decisions"
        d.mkdir(exist_ok=True)
        k = len(list(d.glob(f"{kind}_*.json"))) + 1
        while (d / f"{kind}_{k:02d}.json").exists():
            k += 1
        return d, k

    def _write_decision(self, record: dict[str, Any]) -> None:
        d, k = self._next_record("decision")
        atomic_write_json(d / f"decision_{k:02d}.json", record)
