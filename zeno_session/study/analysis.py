"""The thesis' validation study (§5.1.2–5.1.4) over observations: sort, clean, test.

Sorting: per gesture × hand and per joint (the weighted score counts as a joint), a table
of subjects × loads (Tables 5.2–5.3). Cleaning: the IQR rule per load column (Table 5.4),
every removed value kept in a list. Testing: each load against 0 lb with a one-tailed
Welch t-test (Table 5.5), Holm's correction over all the tests of the run as an extra
column. A step that cannot run (n < 4 to clean, no 0 lb column, < 2 values to test) is
refused with a message and the rest of the study goes on.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

from zeno_session.errors import InputError
from zeno_session.study.inputs import ARM_JOINTS, JOINTS, Inputs, Observation, Problem
from zeno_session.study.stats import (
    Fences,
    TooFewValues,
    WelchResult,
    holm,
    iqr_fences,
    welch_greater,
)

_HAND_ORDER = {"right": 0, "left": 1}


@functools.lru_cache(maxsize=65536)
def subject_key(subject: str) -> tuple[object, ...]:
    """Natural sort key: `S2` before `S10` (cached: a study sorts the same codes often)."""
    return tuple(int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", subject))


def load_label(weight_lb: float) -> str:
    """`5` for 5.0 lb, `2.5` for 2.5 lb."""
    return f"{weight_lb:g}"


@dataclass(frozen=True)
class Removed:
    """A value the IQR rule took out of a column, with the fences that rejected it."""

    gesture: str
    hand: str
    joint: str
    weight_lb: float
    subject: str
    dtw: float
    fences: Fences
    sources: tuple[str, ...]

    def to_json(self) -> dict[str, object]:
        return {"gesture": self.gesture, "hand": self.hand, "joint": self.joint,
                "weight_lb": self.weight_lb, "subject": self.subject, "dtw": self.dtw,
                "q1": self.fences.q1, "q3": self.fences.q3, "iqr": self.fences.iqr,
                "low": self.fences.low, "high": self.fences.high, "n": self.fences.n,
                "sources": list(self.sources)}


@dataclass(frozen=True)
class Refusal:
    """A study step that did not run for one table or column, and why."""

    gesture: str
    hand: str
    joint: str
    weight_lb: float | None
    message: str

    def text(self) -> str:
        at = "" if self.weight_lb is None else f" at {load_label(self.weight_lb)} lb"
        return f"{self.gesture} ({self.hand}) {self.joint}{at}: {self.message}"

    def to_json(self) -> dict[str, object]:
        return {"gesture": self.gesture, "hand": self.hand, "joint": self.joint,
                "weight_lb": self.weight_lb, "message": self.message, "text": self.text()}


@dataclass
class JointTable:
    """Subjects × loads for one gesture × hand × joint, sorted and cleaned (Tables 5.2–5.4)."""

    gesture: str
    hand: str
    joint: str
    loads: list[float]
    subjects: list[str]
    #: load -> subject -> DTW (the sorted data; a missing cell is absent)
    values: dict[float, dict[str, float]]
    #: load -> the column's fences, or None when cleaning was refused (n < 4)
    fences: dict[float, Fences | None] = field(default_factory=dict)
    #: load -> subjects whose value the IQR rule removed
    removed: dict[float, set[str]] = field(default_factory=dict)

    def cleaned(self, load: float) -> list[float] | None:
        """The column after cleaning, in subject order; None when cleaning was refused."""
        if self.fences.get(load) is None:
            return None
        gone = self.removed.get(load, set())
        col = self.values[load]
        return [col[s] for s in self.subjects if s in col and s not in gone]


@dataclass(frozen=True)
class TestRow:
    """One Table 5.5 cell: load vs 0 lb for a gesture × hand × joint, one-tailed Welch."""

    gesture: str
    hand: str
    joint: str
    weight_lb: float
    welch: WelchResult
    p_holm: float
    alpha: float
    #: the thesis' decision (`--preset thesis`): reject when t > this; None: when p < alpha
    critical_t: float | None = None

    # the test's figures, read from the Welch result rather than copied
    n = property(lambda self: self.welch.n)
    n_0 = property(lambda self: self.welch.n_0)
    mean = property(lambda self: self.welch.mean)
    mean_0 = property(lambda self: self.welch.mean_0)
    mean_diff = property(lambda self: self.welch.mean_diff)
    t = property(lambda self: self.welch.t)
    df = property(lambda self: self.welch.df)
    p = property(lambda self: self.welch.p)
    effect_size = property(lambda self: self.welch.hedges_g)  # Hedges' g

    @property
    def reject(self) -> bool:
        if self.critical_t is not None:
            return self.t > self.critical_t
        return self.p < self.alpha

    @property
    def reject_holm(self) -> bool:
        return self.p_holm < self.alpha

    @property
    def verdict(self) -> str:
        return "Reject H0" if self.reject else "Not significant"

    @property
    def verdict_holm(self) -> str:
        return "Reject H0" if self.reject_holm else "Not significant"

    def to_json(self) -> dict[str, object]:
        return {"gesture": self.gesture, "hand": self.hand, "joint": self.joint,
                "weight_lb": self.weight_lb, "n": self.n, "n_0": self.n_0,
                "mean": self.mean, "mean_0": self.mean_0, "mean_diff": self.mean_diff,
                "t": self.t, "df": self.df, "p": self.p, "effect_size": self.effect_size,
                "effect_size_kind": "hedges_g", "reject": self.reject,
                "decision": (f"t > {self.critical_t:g}" if self.critical_t is not None
                             else f"p < {self.alpha:g}"),
                "verdict": self.verdict, "p_holm": self.p_holm,
                "reject_holm": self.reject_holm, "verdict_holm": self.verdict_holm}


@dataclass(frozen=True)
class Selection:
    """Joints chosen for a gesture × hand's weighted score by the robot's joint variance
    (mean over the rows, deg²)."""

    gesture: str
    hand: str
    variances: dict[str, float]
    selected: tuple[str, ...]

    def to_json(self) -> dict[str, object]:
        return {"gesture": self.gesture, "hand": self.hand, "variances": self.variances,
                "variance_of": "robot joint angles (deg²), mean over the scored takes",
                "selected_joints": list(self.selected),
                "weights": "eq. (10): W_j = max - min of each take's robot series"}


@dataclass
class StudyResult:
    """Everything the study found; the report writers read only this."""

    alpha: float
    tables: list[JointTable]
    tests: list[TestRow]
    removed: list[Removed]
    refused: list[Refusal]
    problems: list[Problem]
    selection: list[Selection]
    files: list[str]

    def by_group(self) -> dict[tuple[str, str], list[JointTable]]:
        """Tables per gesture × hand, in report order (right hand first, gestures A–Z)."""
        out: dict[tuple[str, str], list[JointTable]] = {}
        for t in self.tables:
            out.setdefault((t.gesture, t.hand), []).append(t)
        return out

    def to_json(self) -> dict[str, object]:
        """SPEC §10 `study --json`: tests and removed, plus what was skipped and refused."""
        return {"alpha": self.alpha,
                "tests": [t.to_json() for t in self.tests],
                "removed": [r.to_json() for r in self.removed],
                "skipped": [p.to_json() for p in self.problems],
                "refused": [r.to_json() for r in self.refused],
                "selection": [s.to_json() for s in self.selection],
                "inputs": list(self.files)}


def _cells(observations: Iterable[Observation], problems: list[Problem]
           ) -> dict[tuple[str, str, str], dict[float, dict[str, float]]]:
    """(gesture, hand, joint) -> load -> subject -> DTW; duplicates averaged and reported.

    Several values in one cell (e.g. two trials at one load) are averaged; one note per
    subject × gesture × hand × load and set of rows names every joint it concerns.
    """
    merged: dict[tuple, list[str]] = {}
    raw: dict[tuple[str, str, str], dict[float, dict[str, list[Observation]]]] = {}
    for o in observations:
        raw.setdefault((o.gesture, o.hand, o.joint), {}).setdefault(o.weight_lb, {}) \
            .setdefault(o.subject, []).append(o)
    cells: dict[tuple[str, str, str], dict[float, dict[str, float]]] = {}
    for key, by_load in raw.items():
        out_load: dict[float, dict[str, float]] = {}
        for load, by_subject in by_load.items():
            col: dict[str, float] = {}
            for subject, obs in by_subject.items():
                if len(obs) == 1:
                    col[subject] = obs[0].dtw
                    continue
                col[subject] = math.fsum(o.dtw for o in obs) / len(obs)
                joints, where = merged.setdefault(
                    (obs[0].source, subject, len(obs), key[0], key[1], load), ([], []))
                joints.append(key[2])
                where.extend(f"{o.source} row {o.row}" for o in obs
                             if f"{o.source} row {o.row}" not in where)
            out_load[load] = col
        cells[key] = out_load
    for (source, subject, count, gesture, hand, load), (joints, where) in merged.items():
        names = ", ".join(joints)
        problems.append(Problem(
            source, f"subject {subject} has {count} values for {gesture} ({hand}) at "
                    f"{load_label(load)} lb ({'; '.join(where)}); their mean is used",
            column=names,
            kind="averaged"))
    return cells


def select_by_variance(inputs: Inputs, keep: int = 2) -> tuple[list[Observation], list[Selection]]:
    """Thesis §6.1.2/§6.2: each gesture × hand's weighted score over the robot's most-moved joints.

    For each gesture × hand, each arm joint's variance of the **robot's** joint angles over
    the scored series (`inputs.robot`, read from the session folders), averaged over the
    rows; the `keep` joints of largest mean variance are kept (`score.select_by_variance`,
    ties to the earlier joint) — never by the DTW values, which would select on the outcome.
    Each row's weighted score is then rebuilt with eq. (10), `A_w = Σ W_j D_j / Σ W_j` over
    the kept joints, W_j the range of that row's robot series. Returns the observations with
    those weighted values in place of the recorded ones, and the selections.
    """
    from zeno_session.score import select_by_variance as pick

    by_row: dict[tuple[str, int], dict[str, Observation]] = {}
    for o in inputs.observations:
        by_row.setdefault((o.source, o.row), {})[o.joint] = o
    groups: dict[tuple[str, str], list[tuple[str, int]]] = {}
    for key, obs in by_row.items():
        first = next(iter(obs.values()))
        if key in inputs.robot:
            groups.setdefault((first.gesture, first.hand), []).append(key)
    chosen: list[Selection] = []
    rebuilt: list[Observation] = []
    for (gesture, hand), keys in sorted(groups.items(),
                                        key=lambda kv: (_HAND_ORDER[kv[0][1]], kv[0][0])):
        variances = {j: math.fsum(inputs.robot[k].variance[j] for k in keys) / len(keys)
                     for j in ARM_JOINTS}
        selected = tuple(pick(variances, keep=keep))
        for k in keys:
            obs, motion = by_row[k], inputs.robot[k]
            if not all(j in obs for j in selected):
                continue
            total = math.fsum(motion.range[j] for j in selected)
            if not total > 0:
                continue
            any_obs = obs[selected[0]]
            value = math.fsum(motion.range[j] * obs[j].dtw for j in selected) / total
            rebuilt.append(replace(any_obs, joint="weighted", dtw=value))
        chosen.append(Selection(gesture, hand, variances, selected))
    done = {(s.gesture, s.hand) for s in chosen}
    kept = [o for o in inputs.observations
            if not (o.joint == "weighted" and (o.gesture, o.hand) in done)]
    return kept + rebuilt, chosen


def sort_tables(cells: dict[tuple[str, str, str], dict[float, dict[str, float]]]
                ) -> list[JointTable]:
    """Subjects × loads tables (thesis §5.1.2), ordered by hand, gesture, then joint."""
    tables = []
    order = sorted(cells, key=lambda k: (_HAND_ORDER[k[1]], k[0], JOINTS.index(k[2])))
    for gesture, hand, joint in order:
        by_load = cells[(gesture, hand, joint)]
        if not by_load:
            continue
        subjects = sorted(set().union(*(c.keys() for c in by_load.values())), key=subject_key)
        tables.append(JointTable(gesture, hand, joint, sorted(by_load), subjects,
                                 {load: by_load[load] for load in sorted(by_load)}))
    return tables


def clean_table(table: JointTable, refused: list[Refusal], k: float = 1.5) -> list[Removed]:
    """Apply the IQR rule to each load column of `table` (thesis §5.1.3), in place."""
    removed = []
    for load in table.loads:
        col = table.values[load]
        try:
            fences = iqr_fences(list(col.values()), k=k)
        except TooFewValues as exc:
            table.fences[load] = None
            refused.append(Refusal(table.gesture, table.hand, table.joint, load,
                                   f"not cleaned and not tested: {exc}"))
            continue
        table.fences[load] = fences
        gone = {s for s, v in col.items() if fences.rejects(v)}
        table.removed[load] = gone
        for s in sorted(gone, key=subject_key):
            removed.append(Removed(table.gesture, table.hand, table.joint, load, s, col[s],
                                   fences, ()))
    return removed


def _missing_cells(tables: list[JointTable], observations: Sequence[Observation],
                   problems: list[Problem]) -> None:
    """Report subjects absent from a load column, naming the file(s) their other values are in."""
    gaps = [(t, load, [s for s in t.subjects if s not in t.values[load]])
            for t in tables for load in t.loads]
    gaps = [g for g in gaps if g[2]]
    if not gaps:
        return
    wanted = {(t.gesture, t.hand, s) for t, _, absent in gaps for s in absent}
    files: dict[tuple[str, str, str], str] = {}
    for o in observations:
        key = (o.gesture, o.hand, o.subject)
        if key in wanted and key not in files:
            files[key] = o.source
    for t, load, absent in gaps:
        by_file: dict[str, list[str]] = {}
        for s in absent:
            by_file.setdefault(files.get((t.gesture, t.hand, s), "?"), []).append(s)
        for source, subjects in by_file.items():
            shown = ", ".join(subjects[:20]) + (f" (+{len(subjects) - 20} more)"
                                                if len(subjects) > 20 else "")
            problems.append(Problem(
                source,
                f"{t.gesture} ({t.hand}): no value at {load_label(load)} lb for "
                f"subject{'s' if len(subjects) > 1 else ''} {shown} (missing cell); the "
                "column is analysed without them", column=t.joint))


def welch_table(table: JointTable, refused: list[Refusal]
                ) -> list[tuple[str, str, str, float, WelchResult]]:
    """Welch-test every load > 0 against 0 lb (thesis §5.1.4); returns raw results."""
    out: list[tuple[str, str, str, float, WelchResult]] = []
    others = [w for w in table.loads if w != 0.0]
    if 0.0 not in table.values:
        for w in others:
            refused.append(Refusal(table.gesture, table.hand, table.joint, w,
                                   "not tested: no 0 lb (baseline) column"))
        return out
    base = table.cleaned(0.0)
    for w in others:
        if base is None:
            refused.append(Refusal(table.gesture, table.hand, table.joint, w,
                                   "not tested: the 0 lb column could not be cleaned"))
            continue
        col = table.cleaned(w)
        if col is None:
            continue  # refusal already recorded by clean_table
        try:
            res = welch_greater(col, base)
        except TooFewValues as exc:
            refused.append(Refusal(table.gesture, table.hand, table.joint, w,
                                   f"not tested: {exc}"))
            continue
        out.append((table.gesture, table.hand, table.joint, w, res))
    return out


def analyse(inputs: Inputs, alpha: float = 0.05, *, select_variance: bool = False,
            keep_joints: int = 2, iqr_k: float = 1.5,
            critical_t: float | None = None) -> StudyResult:
    """Run the study on what `read_inputs` found: sort, clean, test, correct (Holm).

    `critical_t`: decide "Reject H0" by t > critical_t (the thesis' 1.645) instead of by
    p < alpha; the p-values and the Holm column are reported either way.
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), not {alpha}")
    problems = list(inputs.problems)
    observations: Sequence[Observation] = inputs.observations
    selection: list[Selection] = []
    if select_variance:
        if not inputs.robot:
            raise InputError(inputs.files[0] if inputs.files else "study",
                             "--select-by-variance needs the robot trajectories of the scored "
                             "takes, and none was found in the session folders")
        observations, selection = select_by_variance(inputs, keep=keep_joints)
    cells = _cells(observations, problems)
    tables = sort_tables(cells)
    refused: list[Refusal] = []
    removed: list[Removed] = []
    raw = []
    _missing_cells(tables, observations, problems)
    for table in tables:
        removed.extend(clean_table(table, refused, k=iqr_k))
        raw.extend(welch_table(table, refused))
    if removed:  # trace each removed value back to its file and row
        sources = _sources(observations,
                           {(r.gesture, r.hand, r.joint, r.weight_lb, r.subject) for r in removed})
        removed = [replace(r, sources=sources.get(
                       (r.gesture, r.hand, r.joint, r.weight_lb, r.subject), ()))
                   for r in removed]
    adjusted = holm([res.p for *_, res in raw])
    tests = [TestRow(g, h, j, w, res, p_adj, alpha, critical_t)
             for (g, h, j, w, res), p_adj in zip(raw, adjusted, strict=True)]
    return StudyResult(alpha, tables, tests, removed, refused, problems, selection,
                       list(inputs.files))


def _sources(observations: Sequence[Observation],
             wanted: set[tuple[str, str, str, float, str]]
             ) -> dict[tuple[str, str, str, float, str], tuple[str, ...]]:
    out: dict[tuple[str, str, str, float, str], list[str]] = {}
    for o in observations:
        key = (o.gesture, o.hand, o.joint, o.weight_lb, o.subject)
        if key in wanted:
            out.setdefault(key, []).append(f"{o.source}:{o.row}")
    return {k: tuple(v) for k, v in out.items()}
