"""The session engine: SPEC §1 steps of each trial, saved as they complete (SPEC §8).

`Session` is one folder (see `store`); a `Trial` runs trainer capture -> DMP fit -> robot
rollout and replay -> subject capture -> score -> proposal, each call adding a numbered
*take* of its step (a retake adds, never overwrites) and marking it as the one in use.
The CLI (`zeno-session run`) and the Textual app drive exactly these calls. Long steps take
`progress(done, total)` and a `cancel`/`stop_event` (threading.Event); nothing here touches
a UI. A session object is meant to be driven by one thread at a time (the app runs one
worker per step); writes are serialised by a lock all the same.

Typical use::

    s = Session.create(root, "S01", operator="RB")
    t = s.new_trial("wave", hand="right", weight_lb=0)
    t.capture_trainer("wave.csv")          # or t.capture_trainer(gesture_name="wave")
    t.fit(); t.rollout(); t.replay(realtime=False)
    t.capture_subject("subject.csv"); t.score()
    p = t.propose(); s.decide(p, "accept")  # the next trial starts from the accepted params
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zeno_session import __version__
from zeno_session.adapt import AdaptConfig, DictFields, Proposal, RolloutParams
from zeno_session.atomic import atomic_write_json
from zeno_session.errors import InputError
from zeno_session.session import robot_take as rt
from zeno_session.session import store
from zeno_session.session.codes import validate_operator, validate_subject_code
from zeno_session.session.store import TakeRecord
from zeno_session.trajectory import ARMS, AngleTrajectory, read_angles_csv, write_angles_csv

Progress = Callable[[float, float], None]
DECISIONS = ("accept", "edit", "reject")


# -- parameters -------------------------------------------------------------------------
@dataclass(frozen=True)
class CaptureSettings(DictFields):
    """How a recording becomes angles (SPEC §2): passed to `angles_from_source`."""

    format: str = "auto"
    side: str = "both"
    rate_hz: float = 30.0
    smooth: str = "none"
    max_gap_s: float = 0.3


@dataclass(frozen=True)
class FitParams(DictFields):
    """DMP fit parameters (SPEC §4, thesis Table 3.1 defaults).

    `alpha=None` lets `DMP.fit` pick the phase's default (1 for the thesis' linear phase,
    ln 100 for the exponential one); `method` is the closed-form fit (`forcing` = thesis eq. 6).
    """

    n_basis: int = 25
    alpha: float | None = None
    K: float = 100.0
    D: float | None = None
    phase: str = "linear"
    width: float | None = None
    method: str = "forcing"


@dataclass(frozen=True)
class ScoreParams(DictFields):
    """Scorer parameters (SPEC §5); None means the scorer's documented default.

    `joints` defaults to beta and theta (thesis §4.2.2, `score.DEFAULT_JOINTS`).
    """

    joints: str | tuple[str, ...] = ("beta", "theta")
    normalize: str | None = None
    window: int | None = None

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        if isinstance(self.joints, tuple):
            d["joints"] = list(self.joints)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> ScoreParams:
        d = dict(d or {})
        if isinstance(d.get("joints"), list):
            d["joints"] = tuple(d["joints"])
        return super().from_dict(d)


@dataclass(frozen=True)
class SessionSummary:
    """One line of `Session.list`: enough to pick a session to reopen."""

    folder: Path
    session_id: str
    subject_code: str
    operator: str
    created: str
    n_trials: int


def _check_cancel(cancel: threading.Event | None, what: str) -> None:
    if cancel is not None and cancel.is_set():
        raise InputError(what, "cancelled by the operator")


def _rename_arm(traj: AngleTrajectory, src: str, dst: str) -> AngleTrajectory:
    """One arm's four columns, renamed to the other arm (SPEC §3 angles are mirror-symmetric)."""
    one = traj.arm(src)
    if src == dst:
        return one
    return AngleTrajectory(one.time_s, tuple(c.replace(src, dst, 1) for c in one.columns),
                           one.values, {**one.meta, "arm_from": src, "arm_to": dst})


# -- session ------------------------------------------------------------------------------
class Session:
    """One session folder: session.json, events.jsonl, trials, scores.csv, session.xlsx."""

    def __init__(self, folder: Path, info: dict[str, Any]) -> None:
        """Use `Session.create` or `Session.open`."""
        self.folder = Path(folder)
        self.info = info
        self._lock = threading.RLock()
        self._robot_config: Any = None
        self._port: str | None = None  # the port as given to `create` (the folder has its name)

    # construction ---------------------------------------------------------------------
    @classmethod
    def create(cls, root: str | os.PathLike[str] | None, subject_code: str, *, operator: str = "",
               robot: str = "sim", port: str | None = None, baud: int | None = None,
               robot_config: str | os.PathLike[str] | None = None,
               capture: CaptureSettings | None = None, score: ScoreParams | None = None,
               adapt: AdaptConfig | None = None, note: str = "",
               folder: str | os.PathLike[str] | None = None) -> Session:
        """Make a new session folder `<root>/<YYYYmmdd-HHMMSS>_<code>` and write session.json.

        `root` None means `paths.sessions_dir()`; `folder` names the exact folder instead
        (it must not exist, or be empty). The robot config is loaded and validated now and
        stored whole in session.json, so the folder records what limits were in force.
        """
        from zeno_session.paths import sessions_dir
        from zeno_session.robot.config import load_robot_config

        code = validate_subject_code(subject_code)
        operator = validate_operator(operator)
        if robot not in ("sim", "serial"):
            raise InputError("robot", f"must be 'sim' or 'serial', not {robot!r}")
        root_path = Path(root) if root is not None else sessions_dir()
        cfg = load_robot_config(robot_config)
        created = store.now_iso()
        stamp = created[:19].replace("-", "").replace(":", "").replace("T", "-")
        if folder is not None:
            folder = Path(folder)
            if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
                raise InputError(folder, "exists and is not an empty folder")
            folder.mkdir(parents=True, exist_ok=True)
        else:
            root_path.mkdir(parents=True, exist_ok=True)
            base = f"{stamp}_{code}"
            folder = root_path / base
            k = 1
            while True:
                try:
                    folder.mkdir()
                    break
                except FileExistsError:
                    k += 1
                    folder = root_path / f"{base}-{k}"
        info = {
            "format_version": store.FORMAT_VERSION,
            "session_id": folder.name,
            "subject_code": code,
            "operator": operator,
            "created": created,
            "app_version": __version__,
            "robot": {"kind": robot, "port": store.port_name(port or cfg.bus.port),
                      "baud": int(baud or cfg.bus.baud), "config": _config_named(cfg)},
            "capture": (capture or CaptureSettings()).to_dict(),
            "score": (score or ScoreParams()).to_dict(),
            "adapt": (adapt or AdaptConfig()).to_dict(),
            "note": note,
        }
        atomic_write_json(folder / store.SESSION_FILE, info)
        s = cls(folder, info)
        s._robot_config = cfg
        s._port = port or cfg.bus.port
        s.log("session_created", subject_code=code, operator=operator, robot=robot)
        return s

    @classmethod
    def open(cls, folder: str | os.PathLike[str]) -> Session:
        """Reopen a session folder (e.g. after a crash): completed takes are all there.

        Stale temporary files of interrupted writes are removed; take folders that never got
        their manifest are left in place, ignored, and reported in the `session_reopened` event.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(folder, "no such session folder")
        if not store.is_session_dir(folder):
            raise InputError(folder, f"not a session folder (no {store.SESSION_FILE})")
        info = store.read_json(folder / store.SESSION_FILE)
        store.check_format(folder / store.SESSION_FILE, info)
        for key in ("subject_code", "robot"):
            if key not in info:
                raise InputError(folder / store.SESSION_FILE, f"has no {key!r}")
        s = cls(folder, info)
        removed = store.remove_stale_temp_files(folder)
        incomplete = [str(p.relative_to(folder)) for _n, tdir in store.trial_dirs(folder)
                      for step in store.STEPS for p in store.incomplete_takes(tdir, step)]
        for t in s.trials:
            t._reconcile()
        s.log("session_reopened", removed_temp_files=len(removed), incomplete_takes=incomplete)
        return s

    @staticmethod
    def list(root: str | os.PathLike[str] | None = None) -> list[SessionSummary]:
        """The session folders under `root` (default `paths.sessions_dir()`), oldest first."""
        from zeno_session.paths import sessions_dir

        root_path = Path(root) if root is not None else sessions_dir()
        out: list[SessionSummary] = []
        if not root_path.is_dir():
            return out
        for child in sorted(root_path.iterdir()):
            if not child.is_dir() or not store.is_session_dir(child):
                continue
            try:
                info = store.read_json(child / store.SESSION_FILE)
            except InputError:
                continue
            out.append(SessionSummary(child, str(info.get("session_id", child.name)),
                                      str(info.get("subject_code", "")),
                                      str(info.get("operator", "")), str(info.get("created", "")),
                                      len(store.trial_dirs(child))))
        return sorted(out, key=lambda s: (s.created, s.session_id))

    # properties -----------------------------------------------------------------------
    @property
    def subject_code(self) -> str:
        return str(self.info["subject_code"])

    @property
    def session_id(self) -> str:
        return str(self.info.get("session_id", self.folder.name))

    @property
    def capture_settings(self) -> CaptureSettings:
        return CaptureSettings.from_dict(self.info.get("capture"))

    @property
    def score_params(self) -> ScoreParams:
        return ScoreParams.from_dict(self.info.get("score"))

    @property
    def adapt_config(self) -> AdaptConfig:
        return AdaptConfig.from_dict(self.info.get("adapt"))

    @property
    def robot_config(self) -> Any:
        """The `RobotConfig` recorded in session.json (limits in force for this session)."""
        if self._robot_config is None:
            from zeno_session.robot.config import parse_robot_config

            raw = dict(self.info["robot"]["config"])
            src = raw.pop("source", "session.json")
            self._robot_config = parse_robot_config(_config_as_toml_data(raw), src)
        return self._robot_config

    @property
    def trials(self) -> list[Trial]:
        """All trials, in order."""
        return [Trial(self, n, d) for n, d in store.trial_dirs(self.folder)]

    def trial(self, number: int) -> Trial:
        """Trial `number` (1-based)."""
        for t in self.trials:
            if t.number == number:
                return t
        raise InputError(self.folder, f"no trial {number}")

    # events ---------------------------------------------------------------------------
    def log(self, action: str, **data: Any) -> dict[str, Any]:
        """Append an operator/engine action to events.jsonl (timestamped, fsync'ed)."""
        with self._lock:
            return store.append_event(self.folder, action, **data)

    def events(self) -> list[dict[str, Any]]:
        """Every logged event, oldest first."""
        return store.read_events(self.folder)

    def add_note(self, text: str, trial: int | None = None) -> None:
        """A free-text operator note (the only place a real name could ever be typed)."""
        self.log("note", text=str(text), trial=trial)

    # trials ---------------------------------------------------------------------------
    def new_trial(self, gesture: str, hand: str = "right", weight_lb: float = 0.0,
                  body_weight_lb: float | None = None, *, params: RolloutParams | None = None,
                  note: str = "") -> Trial:
        """Start a trial; its rollout params default to the last accepted proposal.

        The params come from `params` if given, else from the last accepted/edited proposal
        for the same gesture and hand in this session, else the ideal (tau 1, amplitude 1).
        """
        gesture = validate_gesture(gesture)
        if hand not in ARMS:
            raise InputError("hand", f"must be right or left, not {hand!r}")
        weight = validate_weight_lb("weight_lb", weight_lb)
        body = (None if body_weight_lb is None
                else validate_weight_lb("body_weight_lb", body_weight_lb, body=True))
        if params is not None:
            planned, origin = params, {"kind": "given"}
        else:
            planned, origin = self.next_params(gesture, hand)
        with self._lock:
            n, folder = store.new_trial_dir(self.folder)
            data = {"format_version": store.FORMAT_VERSION, "trial": n, "gesture": gesture,
                    "hand": hand, "weight_lb": weight, "body_weight_lb": body,
                    "created": store.now_iso(), "planned_params": planned.to_dict(),
                    "params_origin": origin, "library": None,
                    "used": {step: None for step in store.STEPS},
                    "known_takes": {step: [] for step in store.STEPS}, "note": note}
            atomic_write_json(folder / store.TRIAL_FILE, data)
        self.log("trial_created", trial=n, gesture=gesture, hand=hand, weight_lb=weight,
                 body_weight_lb=body, planned_params=planned.to_dict(), params_origin=origin)
        return Trial(self, n, folder)

    def next_params(self, gesture: str, hand: str) -> tuple[RolloutParams, dict[str, Any]]:
        """The params the next trial of (gesture, hand) should start from, and where from.

        The most recent of these, for trials of the same gesture and hand, decides: an
        accepted or edited proposal (its params), a rejected one (the params the robot ran in
        the trial it was made for), or a trial created since (the params its robot ran, else
        its planned ones, are carried forward). "Ran" means the robot take in use, whose
        params include any slow-down the limit policy applied. With none of these: the ideal
        (tau 1, amplitude 1, demonstrated goal).
        """
        best: tuple[str, int, RolloutParams, dict[str, Any]] | None = None
        for t in self.trials:
            data = t.data
            if data.get("gesture") != gesture or data.get("hand") != hand:
                continue
            planned = t.played_params() or RolloutParams.from_dict(data.get("planned_params"))
            events = [(str(data.get("created", "")), 0, planned,
                       {"kind": "carried", "trial": t.number})]
            for k, d in enumerate(t.decisions(), start=1):
                if d.get("decision") in ("accept", "edit") and d.get("params"):
                    events.append((str(d.get("time", "")), k, RolloutParams.from_dict(d["params"]),
                                   {"kind": "decision", "trial": t.number,
                                    "proposal": d.get("proposal_id"),
                                    "decision": d["decision"]}))
                elif d.get("decision") == "reject":
                    events.append((str(d.get("time", "")), k, planned,
                                   {"kind": "decision", "trial": t.number,
                                    "proposal": d.get("proposal_id"), "decision": "reject"}))
            for ev in events:
                if best is None or (ev[0], ev[1]) >= (best[0], best[1]):
                    best = ev
        if best is None:
            return RolloutParams(), {"kind": "ideal"}
        return best[2], best[3]

    def decide(self, proposal: Proposal, decision: str, edited: RolloutParams | None = None, *,
               note: str = "") -> dict[str, Any]:
        """Record the operator's accept / edit / reject of a proposal (trial folder + events).

        "edit" needs `edited` params, which are checked against the robot limits first; an
        unsafe edit raises `InputError` (and is logged as refused). Accepting a refused
        proposal is refused the same way. Returns the decision record.
        """
        if decision not in DECISIONS:
            raise InputError("decision", f"must be one of {', '.join(DECISIONS)}, not {decision!r}")
        trial = self.trial(int(proposal.trial))
        params: RolloutParams | None
        check: dict[str, Any] | None = None
        if decision == "reject":
            params = None
        elif decision == "accept":
            if proposal.status == "refused":
                self.log("decision_refused", trial=trial.number, proposal_id=proposal.id,
                         decision=decision, reason="; ".join(proposal.violations))
                raise InputError("proposal", "refused proposals cannot be accepted: "
                                             + "; ".join(proposal.violations))
            params = proposal.params
        else:
            if edited is None:
                raise InputError("decision", "'edit' needs the edited parameters")
            from zeno_session.adapt import check_params

            violations, _preview = check_params(trial.model(), edited, self.robot_config,
                                               arm=trial.hand)
            check = {"violations": violations}
            if violations:
                self.log("decision_refused", trial=trial.number, proposal_id=proposal.id,
                         decision=decision, params=edited.to_dict(), reason="; ".join(violations))
                raise InputError("edited parameters", "break the robot limits: "
                                 + "; ".join(violations))
            params = edited
        record = {"proposal_id": proposal.id, "trial": trial.number, "decision": decision,
                  "params": params.to_dict() if params else None,
                  "proposed": proposal.params.to_dict(), "proposal_status": proposal.status,
                  "time": store.now_iso(), "note": note}
        if check is not None:
            record["check"] = check
        with self._lock:
            trial._write_decision(record)
        self.log("decision", trial=trial.number, proposal_id=proposal.id, decision=decision,
                 params=record["params"], note=note)
        return record

    # robot ----------------------------------------------------------------------------
    def make_robot(self) -> Any:
        """The robot this session was created for (simulated, or serial on its port/baud)."""
        from zeno_session.robot.loop import RobotProcess

        r = self.info["robot"]
        if r.get("kind") == "serial":  # the control loop runs in its own process
            port = self._port or store.port_path(r.get("port"))  # reopened: found by name
            return RobotProcess(self.robot_config, "serial", port, int(r.get("baud")))
        return RobotProcess(self.robot_config, "sim")

    # outputs --------------------------------------------------------------------------
    def write_scores_csv(self) -> Path:
        """Rebuild scores.csv (one row per scored subject take) from the folder, atomically."""
        from zeno_session.session.export import write_scores_csv

        with self._lock:
            return write_scores_csv(self.folder)

    def export_xlsx(self, path: str | os.PathLike[str] | None = None, *,
                    progress: Progress | None = None,
                    cancel: threading.Event | None = None) -> Path:
        """Write session.xlsx (default inside the folder) from what is on disk."""
        from zeno_session.session.export import export_xlsx

        out = export_xlsx(self.folder, path, progress=progress, cancel=cancel)
        inside = out.resolve().parent == self.folder.resolve()
        self.log("exported", path=out.name, inside_folder=inside)  # a name only, no path
        return out

    def write_report(self, path: str | os.PathLike[str] | None = None) -> Path:
        """Write the PDF report (SPEC §13; default `report.pdf` inside the folder)."""
        from zeno_session.report import write_report

        out = write_report(self.folder, path)
        self.log("report_written", path=out.name,
                 inside_folder=out.resolve().parent == self.folder.resolve())
        return out


# -- trial --------------------------------------------------------------------------------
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
        from zeno_session.score import Score

        return Score.from_dict(store.read_json(self._need("score").file("score.json"))["score"])

    # steps ----------------------------------------------------------------------------
    def capture_trainer(self, source: str | os.PathLike[str] | int | None = None, *,
                        gesture_name: str | None = None, version: int | None = None,
                        library: str | os.PathLike[str] | None = None,
                        settings: CaptureSettings | None = None, arm: str | None = None,
                        progress: Progress | None = None,
                        cancel: threading.Event | None = None,
                        stop: threading.Event | None = None) -> TakeRecord:
        """Trainer demonstration: from a recording `source`, or a library `gesture_name`.

        `cancel` abandons the capture (nothing saved); `stop` ends a live camera recording
        and keeps the frames so far.

        A recording, video or camera ("camera:N") goes through `capture.angles_from_source`
        (skeleton + angles saved).
        A library gesture (`version` None = newest; `library` None = the user library, then
        the bundled one) copies its angles and DMP model in and records name + version; its
        model becomes this trial's DMP take, so no fit is needed. `arm` is the trainer's arm
        to learn from (default: the gesture's recorded hand, else the trial's hand).
        """
        if (source is None) == (gesture_name is None):
            raise InputError("trainer", "give either a recording source or a gesture name")
        if gesture_name is not None:
            return self._trainer_from_library(gesture_name, version, library, arm)
        settings = settings or self.session.capture_settings
        take = self._capture("trainer", source, settings, progress, cancel,
                             extra={"arm": arm or self.hand}, stop=stop)
        self.session.log("trainer_captured", trial=self.number, take=take.number,
                         source=take.manifest["source_name"], sha256=take.manifest.get("sha256"))
        return take

    def reuse_trainer(self, other: Trial) -> TakeRecord:
        """Use another trial's trainer demonstration and DMP (no re-recording, no refit)."""
        src_trainer = other._need("trainer")
        src_dmp = other._need("dmp")
        n, folder = store.new_take_dir(self.folder, "trainer")
        for name in ("angles.csv", "angles.meta.json"):
            if src_trainer.file(name).is_file():
                shutil.copyfile(src_trainer.file(name), folder / name)
        manifest = {"step": "trainer", "take": n, "kind": "reused",
                    "from": {"trial": other.number, "take": src_trainer.number},
                    "arm": src_trainer.manifest.get("arm", other.hand),
                    "library": src_trainer.manifest.get("library")}
        for k in ("source", "source_name", "sha256", "format"):
            if k in src_trainer.manifest:
                manifest[k] = src_trainer.manifest[k]
        take = self._finish("trainer", folder, n, manifest)
        if manifest["library"]:
            self._update(library=manifest["library"])
        dn, dfolder = store.new_take_dir(self.folder, "dmp")
        shutil.copyfile(src_dmp.file("model.json"), dfolder / "model.json")
        dm = {**{k: v for k, v in src_dmp.manifest.items()
                 if k not in ("take", "completed", "format_version")},
              "take": dn, "trainer_take": n,
              "from": {"trial": other.number, "take": src_dmp.number}}
        dm["arm_to"] = self.hand
        if src_dmp.manifest.get("arm_to") not in (None, self.hand):
            # the model was learned for the other arm: the angles are mirror-symmetric
            # (SPEC §3), so learn it again for this trial's arm from the copied angles
            shutil.rmtree(dfolder)
            self.fit(FitParams.from_dict(src_dmp.manifest.get("params")))
        else:
            self._finish("dmp", dfolder, dn, dm)
        self.session.log("trainer_reused", trial=self.number, take=n, from_trial=other.number)
        return take

    def fit(self, params: FitParams | None = None, *, progress: Progress | None = None,
            cancel: threading.Event | None = None) -> TakeRecord:
        """Learn the DMP from the trainer take in use (one arm, renamed to the trial's hand)."""
        from zeno_session.dmp import DMP

        params = params or FitParams()
        trainer = self._need("trainer")
        arm_from = trainer.manifest.get("arm") or self.hand
        traj = read_angles_csv(trainer.file("angles.csv"))
        if arm_from not in traj.arms:
            raise InputError(trainer.file("angles.csv"), f"has no {arm_from} arm to learn from")
        traj = _rename_arm(traj, arm_from, self.hand)
        _check_cancel(cancel, "fit")
        model = DMP.fit(traj, **params.to_dict())
        n, folder = store.new_take_dir(self.folder, "dmp")
        model.save(folder / "model.json")
        take = self._finish("dmp", folder, n, {"step": "dmp", "take": n, "kind": "fit",
                                              "trainer_take": trainer.number,
                                              "params": params.to_dict(), "arm_from": arm_from,
                                              "arm_to": self.hand})
        if progress:
            progress(1, 1)
        self.session.log("dmp_fitted", trial=self.number, take=n, trainer_take=trainer.number,
                         params=params.to_dict())
        return take

    def preview(self, params: RolloutParams | None = None) -> tuple[AngleTrajectory, list[str]]:
        """Roll out the DMP in use with `params` (nothing saved) and list limit violations."""
        from zeno_session.adapt import check_params

        params = params or self.planned_params
        violations, traj = check_params(self.model(), params, self.session.robot_config,
                                        arm=self.hand)
        return traj, violations

    def played_params(self) -> RolloutParams | None:
        """The params of the robot take in use (what the robot ran or will run), if any."""
        take = self.used_take("robot")
        if take is None or not take.manifest.get("params"):
            return None
        return RolloutParams.from_dict(take.manifest["params"])

    def rollout(self, params: RolloutParams | None = None, *,
                time_stretch: bool = True) -> TakeRecord:
        """Roll out the DMP into the robot command (a new robot take, not yet played).

        `params` None = the trial's planned params. Limit policy (`adapt.safe_command`, the
        player's): positions past a joint limit are clamped to it and noted; a joint faster
        than its max speed makes the rollout refused (`InputError`, logged) unless
        `time_stretch`, which enlarges tau just enough (the params recorded are the ones run).
        """
        from zeno_session.adapt import safe_command

        requested = params or self.planned_params
        dmp_take = self._need("dmp")
        model = self.model()
        command, params, notes, refusals = safe_command(model, requested,
                                                        self.session.robot_config,
                                                        time_stretch=time_stretch)
        if refusals:
            self.session.log("rollout_refused", trial=self.number, params=requested.to_dict(),
                             violations=refusals)
            raise InputError(f"trial {self.number} rollout",
                             "refused, it breaks the robot limits: " + "; ".join(refusals))
        n, folder = store.new_take_dir(self.folder, "robot")
        write_angles_csv(command, folder / "command.csv")
        manifest = {"step": "robot", "take": n, "status": "planned", "dmp_take": dmp_take.number,
                    "params": params.to_dict(), "requested_params": requested.to_dict(),
                    "limit_notes": notes, "duration_s": command.duration,
                    "settled_s": command.meta.get("settled_s")}
        take = self._finish("robot", folder, n, manifest)
        self.session.log("rollout", trial=self.number, take=n, params=params.to_dict(),
                         requested_params=requested.to_dict(), limit_notes=notes,
                         dmp_take=dmp_take.number)
        return take

    def replay(self, robot: Any = None, *, progress: Progress | None = None,
               stop_event: threading.Event | None = None, realtime: bool = True,
               rate_hz: float | None = None) -> TakeRecord:
        """Play the robot take in use on `robot` (a connected robot; default: the session's).

        `progress`, `stop_event` and `realtime` are passed to `robot.loop.play` (the loop
        process of the session's robot, or a given robot in this process; progress(frame,
        frames, commanded, present)). Writes sent.csv (frames streamed),
        feedback.csv (present positions) and playback.json into the take; a take that was
        already played is replayed as a new robot take with the same command. A playback
        the player refuses raises `InputError` (logged); a stop or fault is recorded.
        """
        from zeno_session.robot.loop import ReplayLogs, play

        take = self._need("robot")
        if take.manifest.get("status") != "planned":
            n, folder = store.new_take_dir(self.folder, "robot")
            shutil.copyfile(take.file("command.csv"), folder / "command.csv")
            if take.file("command.meta.json").is_file():
                shutil.copyfile(take.file("command.meta.json"), folder / "command.meta.json")
            m = {k: v for k, v in take.manifest.items()
                 if k in ("dmp_take", "params", "duration_s", "settled_s")}
            take = self._finish("robot", folder, n, {"step": "robot", "take": n,
                                                    "status": "planned", "retake_of": take.number,
                                                    **m})
        command = read_angles_csv(take.file("command.csv"))
        own = robot is None
        if own:
            robot = self.session.make_robot()
            robot.connect()
        self.session.log("replay_started", trial=self.number, take=take.number,
                         realtime=realtime)
        robot_name = getattr(robot, "robot_name", type(robot).__name__)
        # the loop writes sent.csv, feedback.csv and playback.json as soon as the replay ends,
        # even if this process is gone by then
        logs = ReplayLogs(take.folder / "sent.csv", take.folder / "feedback.csv",
                          take.folder / "playback.json",
                          {"realtime": realtime, "robot": robot_name}, skip_empty=True)
        try:
            result = play(robot, command, self.session.robot_config, rate_hz=rate_hz,
                          realtime=realtime, progress=progress, stop_event=stop_event,
                          logs=logs)
            # connect-time notes and alarms of servos the gesture does not move stay with the take
            warnings = [*result.warnings, *robot.warnings,
                        *(rt.outside_alarms(robot, command.columns)
                          if result.status != "refused" else [])]
        finally:
            if own:
                robot.close()
        playback = {"status": result.status, "message": result.message, "realtime": realtime,
                    "rate_hz": result.rate_hz, "warnings": warnings,
                    "stretch_factor": result.stretch_factor, "timing": result.timing.to_dict(),
                    "robot": robot_name, "time": store.now_iso()}
        if result.status == "refused":
            self.session.log("replay_refused", trial=self.number, take=take.number,
                             message=result.message)
            raise InputError(f"trial {self.number} replay", f"refused: {result.message}")
        atomic_write_json(take.folder / "playback.json", playback)
        manifest = {**take.manifest, "status": rt.take_status(result.status),
                    "playback_status": result.status, "playback_message": result.message,
                    "played": store.now_iso(), "realtime": realtime, "warnings": warnings,
                    "fault": rt.fault_record(result.status, result.message, robot)}
        store.complete_take(take.folder, manifest)
        self.session.log("replay_finished", trial=self.number, take=take.number,
                         status=result.status, message=result.message,
                         fault=manifest["fault"], warnings=warnings)
        return store.TakeRecord("robot", take.number, take.folder, manifest)

    def capture_subject(self, source: str | os.PathLike[str] | int, *,
                        settings: CaptureSettings | None = None,
                        progress: Progress | None = None,
                        cancel: threading.Event | None = None,
                        stop: threading.Event | None = None) -> TakeRecord:
        """The subject's imitation: skeleton + angles from `source` (a new subject take).

        `source` is a recording, a video, or a camera (`"camera:N"` or an int index); `stop`
        ends a live camera recording and keeps the frames so far.
        """
        settings = settings or self.session.capture_settings
        take = self._capture("subject", source, settings, progress, cancel, extra={}, stop=stop)
        self.session.log("subject_captured", trial=self.number, take=take.number,
                         source=take.manifest["source_name"], sha256=take.manifest.get("sha256"))
        return take

    def score(self, params: ScoreParams | None = None) -> TakeRecord:
        """Score the subject take in use against what the robot did (a new score take).

        The robot series is the robot take's feedback over the motion, or its command when
        it has none (`robot_series()`, SPEC §5); score.json says which. Rebuilds scores.csv.
        """
        from zeno_session.score import score_trial

        params = params or self.session.score_params
        robot_take = self._need("robot")
        rt.refuse_faulted(self.number, robot_take, "score")
        subject_take = self._need("subject")
        series = rt.scored_series_of(robot_take)
        robot = series.trajectory
        subject = read_angles_csv(subject_take.file("angles.csv"))
        if self.hand not in subject.arms:
            raise InputError(subject_take.file("angles.csv"), f"has no {self.hand} arm")
        kw: dict[str, Any] = {"arm": self.hand, "joints": params.joints}
        if params.normalize is not None:
            kw["normalize"] = params.normalize
        if params.window is not None:
            kw["window"] = params.window
        result = score_trial(robot, subject, robot_name=str(robot_take.file(
            f"{series.kind}.csv")), subject_name=str(subject_take.file("angles.csv")), **kw)
        result = dataclasses.replace(result, params={**result.params,
                                                     "robot_series": series.kind})
        n, folder = store.new_take_dir(self.folder, "score")
        atomic_write_json(folder / "score.json", {"score": result.to_dict(),
                                                  "subject_take": subject_take.number,
                                                  "robot_take": robot_take.number,
                                                  "robot_series": series.kind,
                                                  "robot": series.to_dict()})
        take = self._finish("score", folder, n, {"step": "score", "take": n,
                                                "subject_take": subject_take.number,
                                                "robot_take": robot_take.number,
                                                "robot_series": series.kind,
                                                "params": params.to_dict(),
                                                "weighted": result.weighted})
        self.session.write_scores_csv()
        self.session.log("scored", trial=self.number, take=n, subject_take=subject_take.number,
                         robot_take=robot_take.number, weighted=result.weighted)
        return take

    def propose(self, config: AdaptConfig | None = None) -> Proposal:
        """SPEC §6 proposal for the next trial from this trial's score (saved + logged)."""
        from zeno_session.adapt import propose

        config = config or self.session.adapt_config
        robot_take = self._need("robot")
        rt.refuse_faulted(self.number, robot_take, "propose from it")
        current = RolloutParams.from_dict(robot_take.manifest.get("params"))
        history = [t.score_result() for t in self.session.trials
                   if t.number < self.number and t.gesture == self.gesture
                   and t.hand == self.hand and t.used_take("score")]
        proposal = propose(self.score_result(), current, self.model(),
                           self.session.robot_config, config=config, arm=self.hand,
                           history=history, trial=self.number,
                           subject_end=_end_pose(self.subject_angles(), self.hand),
                           robot_end=_end_pose(self.command(), self.hand))
        with self.session._lock:
            d, k = self._next_record("proposal")
            proposal = proposal.with_id(f"{self.number}-{k}")
            atomic_write_json(d / f"proposal_{k:02d}.json", proposal.to_dict())
            if proposal.preview is not None:
                write_angles_csv(proposal.preview, d / f"proposal_{k:02d}_preview.csv",
                                 write_meta=False)
        self.session.log("proposal", trial=self.number, proposal_id=proposal.id,
                         status=proposal.status, phase=proposal.phase,
                         params=proposal.params.to_dict(), reasons=proposal.reasons)
        return proposal

    def save_gesture(self, name: str, *, library: str | os.PathLike[str] | None = None,
                     description: str = "") -> Any:
        """Save this trial's trainer take + DMP as a named library gesture (new version)."""
        from zeno_session.session.library import save_gesture_from_trial

        info = save_gesture_from_trial(self, name, library=library, description=description)
        self.session.log("gesture_saved", trial=self.number, name=info.name,
                         version=info.version, library=info.folder.parent.parent.name)
        return info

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

    def _capture(self, step: str, source: str | os.PathLike[str] | int,
                 settings: CaptureSettings, progress: Progress | None,
                 cancel: threading.Event | None, extra: dict[str, Any],
                 stop: threading.Event | None = None) -> TakeRecord:
        from zeno_session.capture import angles_from_source, camera_index, write_skeleton_csv

        cam = camera_index(source)
        src: Path | None = None
        if cam is None:
            src = Path(source)  # type: ignore[arg-type]
            if not src.exists():
                raise InputError(src, "no such file")
        skeleton, angles = angles_from_source(src if src is not None else cam, settings.format,
                                              side=settings.side, rate_hz=settings.rate_hz,
                                              smooth=settings.smooth,
                                              max_gap_s=settings.max_gap_s, progress=progress,
                                              cancel=cancel, stop=stop)
        _check_cancel(cancel, str(source))
        if src is not None:  # the folder keeps the file's name and hash, never its path
            skeleton = dataclasses.replace(skeleton, meta=_path_to_name(skeleton.meta, src))
            angles = AngleTrajectory(angles.time_s, angles.columns, angles.values,
                                     _path_to_name(angles.meta, src))
        n, folder = store.new_take_dir(self.folder, step)
        write_skeleton_csv(skeleton, folder / "skeleton.csv")
        write_angles_csv(angles, folder / "angles.csv")
        manifest = {"step": step, "take": n, "kind": "recording" if cam is None else "camera",
                    "source": src.name if src is not None else f"camera:{cam}",
                    "source_name": src.name if src is not None else f"camera:{cam}",
                    "sha256": store.file_sha256(src) if src is not None and src.is_file() else None,
                    "format": skeleton.meta.get("format"), "settings": settings.to_dict(),
                    "frames": len(angles), "duration_s": angles.duration,
                    "nan_fraction": angles.nan_fraction(), **extra}
        return self._finish(step, folder, n, manifest)

    def _trainer_from_library(self, name: str, version: int | None,
                              library: str | os.PathLike[str] | None,
                              arm: str | None) -> TakeRecord:
        from zeno_session.session.library import find_gesture

        g = find_gesture(name, version=version, library=library)
        n, folder = store.new_take_dir(self.folder, "trainer")
        shutil.copyfile(g.folder / "angles.csv", folder / "angles.csv")
        # the gesture's folder relative to its library: an absolute path could name a person
        lib = {"name": g.name, "version": g.version, "folder": f"{g.name}/{g.folder.name}",
               "bundled": g.bundled}
        arm_from = arm or g.hand or self.hand
        take = self._finish("trainer", folder, n, {"step": "trainer", "take": n,
                                                  "kind": "library", "library": lib,
                                                  "arm": arm_from,
                                                  "provenance": g.provenance})
        self._update(library=lib)
        if arm_from == self.hand and g.hand == self.hand:
            dn, dfolder = store.new_take_dir(self.folder, "dmp")
            shutil.copyfile(g.folder / "model.json", dfolder / "model.json")
            self._finish("dmp", dfolder, dn, {"step": "dmp", "take": dn, "kind": "library",
                                              "trainer_take": n, "library": lib,
                                              "params": g.fit_params, "arm_from": g.hand,
                                              "arm_to": self.hand})
        else:
            self.fit(FitParams.from_dict(g.fit_params))
        self.session.log("trainer_from_library", trial=self.number, take=n, name=g.name,
                         version=g.version)
        return take


# -- helpers ------------------------------------------------------------------------------
def _end_pose(traj: AngleTrajectory, arm: str, fraction: float = 0.1) -> dict[str, float]:
    """Median of each joint over the last `fraction` of the samples (the pose it ended in)."""
    import numpy as np

    if arm not in traj.arms or not len(traj):
        return {}
    one = traj.arm(arm)
    k = max(1, round(len(one) * fraction))
    tail = one.values[-k:]
    out = {}
    for j, c in enumerate(one.columns):
        col = tail[:, j][np.isfinite(tail[:, j])]
        if col.size:
            out[c] = float(np.median(col))
    return out


def _path_to_name(obj: Any, path: Path) -> Any:
    """`obj` (metadata) with every string naming `path` replaced by the file's name alone.

    Full paths can carry a person's name (a home folder, a folder per patient); the session
    folder keeps only the recording's file name and its SHA-256 (SPEC §8 pseudonyms).
    """
    spelled = {str(path), os.fspath(path.absolute())}
    with contextlib.suppress(OSError):
        spelled.add(str(path.resolve()))
    if isinstance(obj, dict):
        return {k: _path_to_name(v, path) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return type(obj)(_path_to_name(v, path) for v in obj)
    if isinstance(obj, str) and obj in spelled:
        return path.name
    return obj


def validate_gesture(gesture: str, *, source: str = "gesture") -> str:
    """A trial's gesture name, stripped: one line, 1-64 characters, no slashes."""
    gesture = str(gesture).strip()
    if not gesture or len(gesture) > 64 or any(ch in gesture for ch in "\r\n\t/\\"):
        raise InputError(source, f"{gesture!r}: give a one-line name (at most 64 "
                                 "characters, no slashes)")
    return gesture


def validate_weight_lb(name: str, value: Any, *, body: bool = False) -> float:
    """A weight in lb: a load lifted from 0 up to 10000, or (`body`) a body weight above 0;
    `name` is the option or field named in the error."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(name, f"not a number: {value!r}") from None
    if body and not (v > 0 and v < 1e4):
        raise InputError(name, f"a body weight must be above 0 and below 10000 lb, not "
                               f"{value!r}")
    if not (v >= 0 and v < 1e4):
        raise InputError(name, f"must be between 0 and 10000 lb, not {value!r}")
    return v


def _config_named(cfg: Any) -> dict[str, Any]:
    """The robot config as stored in session.json: whole, its source as a file name only."""
    d = cfg.to_dict()
    if isinstance(d.get("source"), str):
        d["source"] = Path(d["source"]).name
    return d


def _config_as_toml_data(raw: dict[str, Any]) -> dict[str, Any]:
    """RobotConfig.to_dict() output back into the TOML document shape parse_robot_config takes."""
    bus = {k: v for k, v in (raw.get("bus") or {}).items() if v is not None}
    return {"bus": bus, "joints": raw.get("joints", {}), "groups": raw.get("groups", {})}


__all__ = ["CaptureSettings", "FitParams", "ScoreParams", "Session", "SessionSummary", "Trial"]
