"""The robot trajectories behind a session's scores, for `study --select-by-variance`.

Thesis §6.1.2/§6.2: the joints of the weighted DTW are chosen "by calculating the variance
of the joint angles through motion" — the *robot's* joint angles (the gesture shown), not
the DTW outcome, which would select on the result and bias the load tests. A session folder
holds, per scored take, the robot take it was scored against (`score.json`); this module
rebuilds the very series the scorer used — the robot's feedback over the motion, or the
command for a take never played (`session.robot_take.scored_series_of`) — and returns each
arm joint's variance (deg²) and range W_j (deg, thesis eq. 9) over it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from zeno_session.errors import InputError
from zeno_session.session import store
from zeno_session.session.records import SERIES_FILES, RobotTake, ScoreFile


@dataclass(frozen=True)
class RobotMotion:
    """One scored take's robot series: per arm joint (alpha..theta) variance and range."""

    variance: dict[str, float]
    range: dict[str, float]
    file: str


def robot_motion(session: Path, trial: int, score_take: int | None, robot_take: int | None,
                 hand: str, *, from_score: bool = True) -> RobotMotion:
    """The robot series a score take was computed against; InputError naming what is missing.

    A score.json written since the scorer records each joint's `robot_variance` with its
    `range` (both over the robot series as scored) gives them directly (`from_score`);
    otherwise — an older score, or `from_score=False` — the series is rebuilt from the robot
    take's files and measured here (about 1 ms per take).
    """
    from zeno_session.score import joint_range, robot_variances
    from zeno_session.trajectory import JOINTS, read_angles_csv

    trial_dir = store.trial_dir(session, trial)
    series = "command"
    if score_take is not None:
        doc_path = store.take_dir(trial_dir, "score", score_take) / store.SCORE_FILE
        try:
            doc = ScoreFile.read(doc_path, score=False)
        except InputError as exc:
            raise InputError(doc_path, f"unreadable ({exc.message})") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(doc_path, f"not a score this program wrote ({exc})") from None
        series = str(doc.robot_series or "command")
        robot_take = int(doc.robot_take if doc.robot_take is not None
                         else robot_take or 0) or robot_take
        recorded = _recorded(doc, hand) if from_score else None
        if recorded is not None:
            return RobotMotion(*recorded, str(doc_path))
    if robot_take is None:
        raise InputError(trial_dir, "no robot take recorded for this score")
    if series not in SERIES_FILES:
        raise InputError(trial_dir, f"unknown robot_series {series!r}")
    take = RobotTake(robot_take, store.take_dir(trial_dir, "robot", robot_take))
    path = take.series_file(series)
    if not path.is_file():
        raise InputError(path, "missing (the robot series this score was computed against)")
    if series == "command" and not take.feedback_file.is_file():
        traj = read_angles_csv(path)  # a dry run: the command as scored
    else:  # rebuilt exactly as the scorer did (feedback over the motion)
        from zeno_session.session.robot_take import scored_series_of

        scored = scored_series_of(take)
        if scored.kind != series:
            raise InputError(take.folder, f"scored against its {series}, but it now gives the "
                                          f"{scored.kind} (files changed since)")
        traj = scored.trajectory
    cols = [f"{hand}_{j}" for j in JOINTS]
    missing = [c for c in cols if c not in traj.columns]
    if missing:
        raise InputError(path, f"has no {', '.join(missing)}")
    values = {c.split("_", 1)[1]: traj.column(c) for c in cols}
    return RobotMotion(robot_variances(values),
                       {j: joint_range(v) for j, v in values.items()}, str(path))


def _recorded(doc: ScoreFile, hand: str) -> tuple[dict[str, float], dict[str, float]] | None:
    """(variances, ranges) per arm joint from a score.json's joints, or None if absent."""
    from zeno_session.trajectory import JOINTS

    if doc.score is None:
        return None
    var, rng = {}, {}
    for j in JOINTS:
        entry = doc.score.joints.get(f"{hand}_{j}")
        if entry is None:
            return None
        v, r = entry.robot_variance, entry.range
        if not isinstance(v, (int, float)) or not isinstance(r, (int, float)):
            return None
        var[j], rng[j] = float(v), float(r)
    return var, rng
