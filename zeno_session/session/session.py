"""A session (SPEC §8): one folder of trials, and the session-wide steps around them.

`Session` creates or reopens the folder (crash recovery: stale temp files removed, takes
completed but not marked used are taken into use), starts trials (their rollout params
carried from the last decision, `next_params`), records the operator's decisions, builds
the robot it was created for and writes scores.csv, session.xlsx and the PDF report. The
CLI (`zeno-session run`) and the Textual app drive exactly these calls; each trial's steps
are `Trial` methods (`session.trial`, `session.steps`). Nothing here touches a UI.

Typical use::

    s = Session.create(root, "S01", operator="RB")
    t = s.new_trial("wave", hand="right", weight_lb=0)
    t.capture_trainer("wave.csv")          # or t.capture_trainer(gesture_name="wave")
    t.fit(); t.rollout(); t.replay(realtime=False)
    t.capture_subject("subject.csv"); t.score()
    p = t.propose(); s.decide(p, "accept")  # the next trial starts from the accepted params
"""

from __future__ import annotations

import builtins
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zeno_session import __version__
from zeno_session.adapt import AdaptConfig, Proposal, RolloutParams
from zeno_session.atomic import atomic_write_json
from zeno_session.errors import InputError
from zeno_session.session import store
from zeno_session.session.codes import (
    validate_gesture,
    validate_operator,
    validate_subject_code,
    validate_weight_lb,
)
from zeno_session.session.records import Decision
from zeno_session.session.trial import Trial
from zeno_session.trajectory import ARMS

if TYPE_CHECKING:
    from zeno_session.capture import CaptureSettings
    from zeno_session.score import ScoreParams

Progress = Callable[[float, float], None]
DECISIONS = ("accept", "edit", "reject")


@dataclass(frozen=True)
class SessionSummary:
    """One line of `Session.list`: enough to pick a session to reopen."""

    folder: Path
    session_id: str
    subject_code: str
    operator: str
    created: str
    n_trials: int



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
        from zeno_session.capture import CaptureSettings
        from zeno_session.paths import sessions_dir
        from zeno_session.robot.config import load_robot_config
        from zeno_session.score import ScoreParams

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
        from zeno_session.capture import CaptureSettings

        return CaptureSettings.from_dict(self.info.get("capture"))

    @property
    def score_params(self) -> ScoreParams:
        from zeno_session.score import ScoreParams

        return ScoreParams.from_dict(self.info.get("score"))

    @property
    def adapt_config(self) -> AdaptConfig:
        """session.json's adapt settings; `InputError` naming the file when one is unusable."""
        raw = self.info.get("adapt")
        if raw is not None and not isinstance(raw, dict):
            raise InputError(self.folder / store.SESSION_FILE,
                             f"'adapt' must be an object of settings, not {raw!r}")
        try:
            return AdaptConfig.from_dict(raw)
        except ValueError as exc:
            raise InputError(self.folder / store.SESSION_FILE, str(exc)) from None

    @property
    def robot_config(self) -> Any:
        """The `RobotConfig` recorded in session.json (limits in force for this session)."""
        if self._robot_config is None:
            from zeno_session.robot.config import parse_robot_config

            raw = dict(self.info["robot"]["config"])
            src = raw.pop("source", store.SESSION_FILE)
            self._robot_config = parse_robot_config(_config_as_toml_data(raw), src)
        return self._robot_config

    @property
    def trials(self) -> builtins.list[Trial]:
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

    def events(self) -> builtins.list[dict[str, Any]]:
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
            setup = store.TrialSetup(store.FORMAT_VERSION, n, gesture, hand, weight, body,
                                     store.now_iso(), planned.to_dict(), origin, None,
                                     {step: None for step in store.STEPS},
                                     {step: [] for step in store.STEPS}, note)
            atomic_write_json(folder / store.TRIAL_FILE, setup.to_manifest())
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
            setup = t.setup
            if setup.gesture != gesture or setup.hand != hand:
                continue
            planned = t.played_params() or setup.rollout_params()
            events = [(str(setup.created or ""), 0, planned,
                       {"kind": "carried", "trial": t.number})]
            for k, d in enumerate(t.decision_records(), start=1):
                ran = d.rollout_params() if d.decision in ("accept", "edit") else None
                if ran is not None or d.decision == "reject":
                    events.append((str(d.time or ""), k, ran or planned,
                                   {"kind": "decision", "trial": t.number,
                                    "proposal": d.proposal_id, "decision": d.decision}))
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
        record = Decision(proposal.id, trial.number, decision,
                          params.to_dict() if params else None, proposal.params.to_dict(),
                          proposal.status, store.now_iso(), note, check).to_manifest()
        with self._lock:
            trial._write_decision(record)
        self.log("decision", trial=trial.number, proposal_id=proposal.id, decision=decision,
                 params=params.to_dict() if params else None, note=note)
        return record

    # robot ----------------------------------------------------------------------------
    def make_robot(self) -> Any:
        """The robot this session was created for (simulated, or serial on its port/baud)."""
        from zeno_session.robot.factory import RobotSpec, open_robot

        r = self.info["robot"]
        if r.get("kind") == "serial":  # the control loop runs in its own process
            port = self._port or store.port_path(r.get("port"))  # reopened: found by name
            return open_robot(RobotSpec("serial", port, int(r.get("baud"))), self.robot_config)
        return open_robot(RobotSpec("sim"), self.robot_config)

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
