"""One trial at a glance (`TrialSummary`), and the scores.csv column contract (SPEC §8, §9).

The history screen, the score screen and `zeno-session run`'s output line all show a trial
through `trial_summary`, so they say the same thing; scores.csv's columns are declared
here once (`export` writes the rows, the study reads the leading `SCORE_COLUMNS`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from zeno_session.adapt import RolloutParams

if TYPE_CHECKING:
    from zeno_session.score import Score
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
    weight_lb: float
    status: dict[str, int | None] = field(default_factory=dict)
    weighted: float | None = None
    score_current: bool = False
    subject_take: int | None = None
    robot_take: int | None = None
    params: RolloutParams | None = None
    decision: str | None = None

    @property
    def type_of_motion(self) -> str:
        return type_of_motion(self.gesture, self.hand)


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
    return TrialSummary(trial.number, trial.gesture, trial.hand, trial.weight_lb,
                        trial.status(), weighted, trial.score_is_current(),
                        take.subject_take if take else None, take.robot_take if take else None,
                        trial.played_params(), last.decision if last else None)


__all__ = ["COLUMNS", "EXTRA_COLUMNS", "SCORE_COLUMNS", "TrialSummary", "trial_summary",
           "type_of_motion"]
