"""One trial at a glance (`TrialSummary`), and the scores.csv column contract (SPEC §8, §9).

The history screen, the score screen and `zeno-session run`'s output line all show a trial
through `trial_summary`, so they say the same thing; scores.csv's columns are declared
here once, and so is what each row holds (`score_row`, from a trial's `TrialSummary` and
the typed takes behind one score: `export` writes the rows, the study reads the leading
`SCORE_COLUMNS`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from zeno_session.adapt import RolloutParams
from zeno_session.trajectory import JOINTS

if TYPE_CHECKING:
    from zeno_session.score import Score
    from zeno_session.session.records import (
        DmpTake,
        RobotTake,
        ScoreFile,
        ScoreTake,
        SubjectTake,
        TrainerTake,
        TrialSetup,
    )
    from zeno_session.session.trial import Trial

#: the contract with the study (SPEC §9): these columns, in this order, lead scores.csv
SCORE_COLUMNS: tuple[str, ...] = (
    "session", "subject", "trial", "take", "used", "gesture", "hand", "Type of Motion",
    "Human Weight", "Weight Lifted", "Speed", "Theta", "Gamma", "Beta", "Alpha", "Weighted",
    "lag_s", "duration_ratio",
)
EXTRA_COLUMNS: tuple[str, ...] = (
    "amplitude", "goal", "range_scale", "robot_take", "trainer_take", "dmp_take", "score_take",
    "library_gesture", "library_version", "trainer_source", "subject_source", "normalize",
    "robot_series", "selected_joints", "alpha_per_step", "beta_per_step", "gamma_per_step",
    "theta_per_step", "scored", "app_version",
)
COLUMNS: tuple[str, ...] = SCORE_COLUMNS + EXTRA_COLUMNS


def type_of_motion(gesture: str, hand: str) -> str:
    """Thesis Table 5.1's "Type of Motion": the hand's initial and the gesture ("R wave")."""
    return f"{'L' if hand == 'left' else 'R'} {gesture}".strip()


@dataclass(frozen=True)
class TrialSummary:
    """What a screen or a report line says about one trial: set-up, takes in use, the
    score in use (and whether it is current), the params the robot ran, the last decision."""

    trial: int
    gesture: str
    hand: str
    weight_lb: float | None
    status: dict[str, int | None] = field(default_factory=dict)
    weighted: float | None = None
    score_current: bool = False
    subject_take: int | None = None
    robot_take: int | None = None
    params: RolloutParams | None = None
    decision: str | None = None
    body_weight_lb: float | None = None
    library: Mapping[str, Any] | None = None  # {name, version, ...} of a library gesture

    @property
    def type_of_motion(self) -> str:
        return type_of_motion(self.gesture, self.hand)


def setup_summary(number: int, setup: TrialSetup) -> TrialSummary:
    """The set-up part of a trial's summary, from its trial.json alone (what a folder
    export knows of a trial without opening it as a session; as recorded, unconverted)."""
    return TrialSummary(number, setup.gesture if setup.gesture is not None else "",
                        setup.hand if setup.hand is not None else "right", setup.weight_lb,
                        body_weight_lb=setup.body_weight_lb, library=setup.library)


def trial_summary(trial: Trial, score: Score | None = None) -> TrialSummary:
    """The summary of `trial` now (`score`: the score in use, if the caller has it loaded;
    a score that cannot be read leaves `weighted` None)."""
    take = trial.score_take()
    weighted = None
    if score is not None:
        weighted = float(score.weighted)
    elif take is not None:
        try:
            weighted = float(take.score().weighted)
        except Exception:  # a damaged score.json: the summary says "no score", not an error
            weighted = None
    last = trial.last_decision()
    setup = trial.setup
    return TrialSummary(trial.number, trial.gesture, trial.hand, trial.weight_lb,
                        trial.status(), weighted, trial.score_is_current(),
                        take.subject_take if take else None, take.robot_take if take else None,
                        trial.played_params(), last.decision if last else None,
                        setup.body_weight_lb, setup.library)


def score_row(session: Mapping[str, Any], trial: TrialSummary, score: ScoreTake,
              doc: ScoreFile, *, used: bool, robot: RobotTake | None = None,
              dmp: DmpTake | None = None, trainer: TrainerTake | None = None,
              subject: SubjectTake | None = None) -> dict[str, Any]:
    """One scores.csv row (`COLUMNS` -> value): a score take with its score.json (`doc`),
    the takes it was made from and the trial's summary; `session`: session id, subject code
    and app version (`session`, `subject`, `app_version`). `used`: the subject take is the
    one in use."""
    sc, hand = doc.score, trial.hand
    params = (robot.params if robot else None) or {}

    def jv(j: str, key: str) -> Any:
        return getattr(sc.joints.get(f"{hand}_{j}"), key, None)

    timing = sc.timing or {}
    lib = trial.library or {}
    return {
        "session": session["session"], "subject": session["subject"],
        "trial": trial.trial, "take": score.number_of("subject"), "used": int(used),
        "gesture": trial.gesture, "hand": hand, "Type of Motion": trial.type_of_motion,
        "Human Weight": trial.body_weight_lb, "Weight Lifted": trial.weight_lb,
        "Speed": params.get("tau"),
        "Theta": jv("theta", "dtw"), "Gamma": jv("gamma", "dtw"),
        "Beta": jv("beta", "dtw"), "Alpha": jv("alpha", "dtw"),
        "Weighted": sc.weighted,
        "lag_s": timing.get("lag_s"), "duration_ratio": timing.get("duration_ratio"),
        "amplitude": params.get("amplitude"),
        "goal": json.dumps(params.get("goal") or {}, sort_keys=True),
        "range_scale": json.dumps(params.get("range_scale") or {}, sort_keys=True),
        "robot_take": robot.number if robot else None,
        "trainer_take": dmp.trainer_take if dmp else None,
        "dmp_take": robot.dmp_take if robot else None, "score_take": score.number,
        "library_gesture": lib.get("name"), "library_version": lib.get("version"),
        "trainer_source": trainer.source_label if trainer else None,
        "subject_source": subject.source_name if subject else None,
        "normalize": (sc.params or {}).get("normalize"),
        "robot_series": doc.robot_series,
        "selected_joints": " ".join(sc.selected_joints or []),
        **{f"{j}_per_step": jv(j, "dtw_per_step") for j in JOINTS},
        "scored": score.completed,
        "app_version": (sc.params or {}).get("version") or session["app_version"],
    }


__all__ = ["COLUMNS", "EXTRA_COLUMNS", "SCORE_COLUMNS", "TrialSummary", "score_row",
           "setup_summary", "trial_summary", "type_of_motion"]
