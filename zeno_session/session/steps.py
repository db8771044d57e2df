"""The six steps of a trial (SPEC §1), each a function of a `Trial`, saved as it completes.

Capture (trainer or subject: a recording, a video, a camera, or a library gesture), fit
(the DMP), rollout (the robot command, limit policy applied), replay (on the robot),
score and propose. Each step reads the takes in use through the trial, writes a new
numbered take (never overwriting) and logs what it did; `Trial`'s methods of the same
names call these. Long steps take `progress(done, total)` and a cancel/stop Event.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from zeno_session.adapt import AdaptConfig, Proposal, RolloutParams
from zeno_session.atomic import atomic_write_json
from zeno_session.errors import InputError
from zeno_session.session import robot_take as rt
from zeno_session.session import store
from zeno_session.session.records import (
    DmpTake,
    Playback,
    RobotTake,
    ScoreFile,
    ScoreTake,
    SubjectTake,
    TrainerTake,
    gesture_ref,
)
from zeno_session.session.store import (
    ANGLES_FILE,
    COMMAND_FILE,
    MODEL_FILE,
    SKELETON_FILE,
    TakeRecord,
)
from zeno_session.trajectory import AngleTrajectory, read_angles_csv, write_angles_csv

if TYPE_CHECKING:
    from zeno_session.capture import CaptureSettings
    from zeno_session.dmp import FitParams
    from zeno_session.score import ScoreParams
    from zeno_session.session.trial import Trial

Progress = Callable[[float, float], None]


def capture_trainer(trial: Trial, source: str | os.PathLike[str] | int | None = None, *,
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
        return _trainer_from_library(trial, gesture_name, version, library, arm)
    settings = settings or trial.session.capture_settings
    take, typed = _capture(trial, TrainerTake, source, settings, progress, cancel, stop,
                           arm=arm or trial.hand)
    trial.session.log("trainer_captured", trial=trial.number, take=take.number,
                     source=typed.source_name, sha256=typed.sha256)
    return take


def reuse_trainer(trial: Trial, other: Trial) -> TakeRecord:
    """Use another trial's trainer demonstration and DMP (no re-recording, no refit)."""
    src_trainer: TrainerTake = other._need("trainer")
    src_dmp: DmpTake = other._need("dmp")
    n, folder = store.new_take_dir(trial.folder, "trainer")
    for name in (ANGLES_FILE, store.meta_file(ANGLES_FILE)):
        if src_trainer.file(name).is_file():
            shutil.copyfile(src_trainer.file(name), folder / name)
    reused = src_trainer.reused_as(n, folder, other.number, other.hand)
    take = trial._finish(reused)
    if reused.library:
        trial._update(library=reused.library)
    dn, dfolder = store.new_take_dir(trial.folder, "dmp")
    shutil.copyfile(src_dmp.model_file, dfolder / MODEL_FILE)
    if src_dmp.arm_to not in (None, trial.hand):
        # the model was learned for the other arm: the angles are mirror-symmetric
        # (SPEC §3), so learn it again for this trial's arm from the copied angles
        shutil.rmtree(dfolder)
        fit(trial, src_dmp.fit_params())
    else:
        trial._finish(src_dmp.copied_as(dn, dfolder, n, other.number, trial.hand))
    trial.session.log("trainer_reused", trial=trial.number, take=n, from_trial=other.number)
    return take


def fit(trial: Trial, params: FitParams | None = None, *, progress: Progress | None = None,
        cancel: threading.Event | None = None) -> TakeRecord:
    """Learn the DMP from the trainer take in use (one arm, renamed to the trial's hand)."""
    from zeno_session.dmp import DMP, FitParams

    params = params or FitParams()
    trainer: TrainerTake = trial._need("trainer")
    arm_from = trainer.arm or trial.hand
    traj = read_angles_csv(trainer.angles_file)
    if arm_from not in traj.arms:
        raise InputError(trainer.angles_file, f"has no {arm_from} arm to learn from")
    traj = _rename_arm(traj, arm_from, trial.hand)
    _check_cancel(cancel, "fit")
    model = DMP.fit(traj, **params.to_dict())
    n, folder = store.new_take_dir(trial.folder, "dmp")
    model.save(folder / MODEL_FILE)
    take = trial._finish(DmpTake.new(n, folder, kind="fit", trainer_take=trainer.number,
                                     params=params.to_dict(), arm_from=arm_from,
                                     arm_to=trial.hand))
    if progress:
        progress(1, 1)
    trial.session.log("dmp_fitted", trial=trial.number, take=n, trainer_take=trainer.number,
                     params=params.to_dict())
    return take


def rollout(trial: Trial, params: RolloutParams | None = None, *,
            time_stretch: bool = True) -> TakeRecord:
    """Roll out the DMP into the robot command (a new robot take, not yet played).

    `params` None = the trial's planned params. Limit policy (`adapt.safe_command`, the
    player's): positions past a joint limit are clamped to it and noted; a joint faster
    than its max speed makes the rollout refused (`InputError`, logged) unless
    `time_stretch`, which enlarges tau just enough (the params recorded are the ones run).
    """
    from zeno_session.adapt import safe_command

    requested = params or trial.planned_params
    dmp_take: DmpTake = trial._need("dmp")
    model = trial.model()
    command, params, notes, refusals = safe_command(model, requested,
                                                    trial.session.robot_config,
                                                    time_stretch=time_stretch)
    if refusals:
        trial.session.log("rollout_refused", trial=trial.number, params=requested.to_dict(),
                         violations=refusals)
        raise InputError(f"trial {trial.number} rollout",
                         "refused, it breaks the robot limits: " + "; ".join(refusals))
    n, folder = store.new_take_dir(trial.folder, "robot")
    write_angles_csv(command, folder / COMMAND_FILE)
    take = trial._finish(RobotTake.new(n, folder, status="planned", dmp_take=dmp_take.number,
                                       params=params.to_dict(),
                                       requested_params=requested.to_dict(), limit_notes=notes,
                                       duration_s=command.duration,
                                       settled_s=command.meta.get("settled_s")))
    trial.session.log("rollout", trial=trial.number, take=n, params=params.to_dict(),
                     requested_params=requested.to_dict(), limit_notes=notes,
                     dmp_take=dmp_take.number)
    return take


def replay(trial: Trial, robot: Any = None, *, progress: Progress | None = None,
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

    take: RobotTake = trial._need("robot")
    if take.status != "planned":
        n, folder = store.new_take_dir(trial.folder, "robot")
        for name in (COMMAND_FILE, store.meta_file(COMMAND_FILE)):
            if name == COMMAND_FILE or take.file(name).is_file():
                shutil.copyfile(take.file(name), folder / name)
        take = RobotTake.from_record(trial._finish(take.retake_as(n, folder)))
    command = read_angles_csv(take.command_file)
    own = robot is None
    if own:
        robot = trial.session.make_robot()
        robot.connect()
    trial.session.log("replay_started", trial=trial.number, take=take.number,
                      realtime=realtime)
    robot_name = getattr(robot, "robot_name", type(robot).__name__)
    # the loop writes sent.csv, feedback.csv and playback.json as soon as the replay ends,
    # even if this process is gone by then
    logs = ReplayLogs(take.sent_file, take.feedback_file, take.file(store.PLAYBACK_FILE),
                      Playback.log_meta(realtime, robot_name), skip_empty=True)
    try:
        result = play(robot, command, trial.session.robot_config, rate_hz=rate_hz,
                      realtime=realtime, progress=progress, stop_event=stop_event,
                      logs=logs)
        # connect-time notes and alarms of servos the gesture does not move stay with the take
        warnings = [*result.warnings, *robot.warnings,
                    *(rt.outside_alarms(robot, command.columns)
                      if result.status != "refused" else [])]
    finally:
        if own:
            robot.close()
    playback = Playback(result.status, result.message, realtime, result.rate_hz, warnings,
                        result.stretch_factor, result.timing.to_dict(), robot_name,
                        store.now_iso())
    if result.status == "refused":
        trial.session.log("replay_refused", trial=trial.number, take=take.number,
                         message=result.message)
        raise InputError(f"trial {trial.number} replay", f"refused: {result.message}")
    atomic_write_json(take.file(store.PLAYBACK_FILE), playback.to_manifest())
    played = take.played_as(rt.take_status(result.status), result.status, result.message,
                            store.now_iso(), realtime, warnings,
                            rt.fault_record(result.status, result.message, robot))
    manifest = played.to_manifest()
    store.complete_take(take.folder, manifest)
    trial.session.log("replay_finished", trial=trial.number, take=take.number,
                     status=result.status, message=result.message,
                     fault=played.fault, warnings=warnings)
    return store.TakeRecord("robot", take.number, take.folder, manifest)


def capture_subject(trial: Trial, source: str | os.PathLike[str] | int, *,
                    settings: CaptureSettings | None = None,
                    progress: Progress | None = None,
                    cancel: threading.Event | None = None,
                    stop: threading.Event | None = None) -> TakeRecord:
    """The subject's imitation: skeleton + angles from `source` (a new subject take).

    `source` is a recording, a video, or a camera (`"camera:N"` or an int index); `stop`
    ends a live camera recording and keeps the frames so far.
    """
    settings = settings or trial.session.capture_settings
    take, typed = _capture(trial, SubjectTake, source, settings, progress, cancel, stop)
    trial.session.log("subject_captured", trial=trial.number, take=take.number,
                     source=typed.source_name, sha256=typed.sha256)
    return take


def score(trial: Trial, params: ScoreParams | None = None) -> TakeRecord:
    """Score the subject take in use against what the robot did (a new score take).

    The robot series is the robot take's feedback over the motion, or its command when
    it has none (`robot_series()`, SPEC §5); score.json says which. Rebuilds scores.csv.
    """
    from zeno_session.score import score_trial

    params = params or trial.session.score_params
    robot_take: RobotTake = trial._need("robot")
    rt.refuse_faulted(trial.number, robot_take, "score")
    subject_take: SubjectTake = trial._need("subject")
    series = rt.scored_series_of(robot_take)
    robot = series.trajectory
    subject = read_angles_csv(subject_take.angles_file)
    if trial.hand not in subject.arms:
        raise InputError(subject_take.angles_file, f"has no {trial.hand} arm")
    kw: dict[str, Any] = {"arm": trial.hand, **params.kwargs()}
    result = score_trial(robot, subject, robot_name=str(robot_take.series_file(series.kind)),
                         subject_name=str(subject_take.angles_file), **kw)
    result = dataclasses.replace(result, params={**result.params,
                                                 "robot_series": series.kind})
    n, folder = store.new_take_dir(trial.folder, "score")
    take = ScoreTake.new(n, folder, subject_take=subject_take.number,
                         robot_take=robot_take.number, robot_series=series.kind,
                         params=params.to_dict(), weighted=result.weighted)
    atomic_write_json(take.score_file, ScoreFile(result, subject_take.number, robot_take.number,
                                                 series.kind, series.to_dict()).to_manifest())
    take = trial._finish(take)
    trial.session.write_scores_csv()
    trial.session.log("scored", trial=trial.number, take=n, subject_take=subject_take.number,
                     robot_take=robot_take.number, weighted=result.weighted)
    return take


def propose(trial: Trial, config: AdaptConfig | None = None) -> Proposal:
    """SPEC §6 proposal for the next trial from this trial's score (saved + logged)."""
    from zeno_session.adapt import propose

    config = config or trial.session.adapt_config
    robot_take: RobotTake = trial._need("robot")
    rt.refuse_faulted(trial.number, robot_take, "propose from it")
    current = robot_take.rollout_params() or RolloutParams()
    history = [t.score_result() for t in trial.session.trials
               if t.number < trial.number and t.gesture == trial.gesture
               and t.hand == trial.hand and t.used_take("score")]
    proposal = propose(trial.score_result(), current, trial.model(),
                       trial.session.robot_config, config=config, arm=trial.hand,
                       history=history, trial=trial.number,
                       subject_end=_end_pose(trial.subject_angles(), trial.hand),
                       robot_end=_end_pose(trial.command(), trial.hand))
    with trial.session._lock:
        path, k = store.next_decision_file(trial.folder, "proposal")
        proposal = proposal.with_id(f"{trial.number}-{k}")
        atomic_write_json(path, proposal.to_dict())
        if proposal.preview is not None:
            write_angles_csv(proposal.preview, store.preview_file(path), write_meta=False)
    trial.session.log("proposal", trial=trial.number, proposal_id=proposal.id,
                     status=proposal.status, phase=proposal.phase,
                     params=proposal.params.to_dict(), reasons=proposal.reasons)
    return proposal


def save_gesture(trial: Trial, name: str, *, library: str | os.PathLike[str] | None = None,
                 description: str = "") -> Any:
    """Save this trial's trainer take + DMP as a named library gesture (new version)."""
    from zeno_session.session.library import save_gesture_from_trial

    info = save_gesture_from_trial(trial, name, library=library, description=description)
    trial.session.log("gesture_saved", trial=trial.number, name=info.name,
                     version=info.version, library=info.folder.parent.parent.name)
    return info


def _capture(trial: Trial, take_type: type[TrainerTake] | type[SubjectTake],
             source: str | os.PathLike[str] | int, settings: CaptureSettings,
             progress: Progress | None, cancel: threading.Event | None,
             stop: threading.Event | None, **more: Any) -> tuple[TakeRecord, Any]:
    """A capture of `source` as a new take of `take_type`'s step (`more`: its own fields); the
    take as stored and as typed."""
    from zeno_session.capture import angles_from_source, camera_index, write_skeleton_csv

    cam = camera_index(source)
    src: Path | None = None
    if cam is None:
        src = Path(source)  # type: ignore[arg-type]
        if not src.exists():
            raise InputError(src, "no such file")
    skeleton, angles = angles_from_source(src if src is not None else cam, settings.format,
                                          **settings.kwargs(), progress=progress,
                                          cancel=cancel, stop=stop)
    _check_cancel(cancel, str(source))
    if src is not None:  # the folder keeps the file's name and hash, never its path
        skeleton = dataclasses.replace(skeleton, meta=_path_to_name(skeleton.meta, src))
        angles = AngleTrajectory(angles.time_s, angles.columns, angles.values,
                                 _path_to_name(angles.meta, src))
    n, folder = store.new_take_dir(trial.folder, take_type.STEP)
    write_skeleton_csv(skeleton, folder / SKELETON_FILE)
    write_angles_csv(angles, folder / ANGLES_FILE)
    name = src.name if src is not None else f"camera:{cam}"
    take = take_type.new(n, folder, kind="recording" if cam is None else "camera", source=name,
                    source_name=name,
                    sha256=store.file_sha256(src) if src is not None and src.is_file() else None,
                    format=skeleton.meta.get("format"), settings=settings.to_dict(),
                    frames=len(angles), duration_s=angles.duration,
                    nan_fraction=angles.nan_fraction(), **more)
    return trial._finish(take), take


def _trainer_from_library(trial: Trial, name: str, version: int | None,
                          library: str | os.PathLike[str] | None,
                          arm: str | None) -> TakeRecord:
    from zeno_session.session.library import find_gesture

    g = find_gesture(name, version=version, library=library)
    n, folder = store.new_take_dir(trial.folder, "trainer")
    shutil.copyfile(g.folder / ANGLES_FILE, folder / ANGLES_FILE)
    # the gesture's folder relative to its library: an absolute path could name a person
    lib = gesture_ref(g.name, g.version, f"{g.name}/{g.folder.name}", g.bundled)
    arm_from = arm or g.hand or trial.hand
    take = trial._finish(TrainerTake.new(n, folder, kind="library", library=lib, arm=arm_from,
                                         provenance=g.provenance))
    trial._update(library=lib)
    if arm_from == trial.hand and g.hand == trial.hand:
        dn, dfolder = store.new_take_dir(trial.folder, "dmp")
        shutil.copyfile(g.folder / MODEL_FILE, dfolder / MODEL_FILE)
        trial._finish(DmpTake.new(dn, dfolder, kind="library", trainer_take=n, library=lib,
                                  params=g.fit_params, arm_from=g.hand, arm_to=trial.hand))
    else:
        from zeno_session.dmp import FitParams

        fit(trial, FitParams.from_dict(g.fit_params))
    trial.session.log("trainer_from_library", trial=trial.number, take=n, name=g.name,
                     version=g.version)
    return take


# -- helpers ------------------------------------------------------------------------------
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
