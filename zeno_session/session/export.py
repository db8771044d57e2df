"""scores.csv and session.xlsx, rebuilt from what is on disk in a session folder (SPEC §8).

scores.csv has one row per scored subject take; its leading columns are fixed (the study
reads them): `SCORE_COLUMNS`, i.e. the thesis Table 5.1 set (Type of Motion, Human Weight,
Weight Lifted, Speed, Theta, Gamma, Beta, Alpha) framed by session/subject/trial/take/used
and followed by the weighted score and timing; more columns follow. session.xlsx holds a
"Trials" sheet (the same rows), a "Session" sheet (session.json), an "Events" sheet and one
sheet per trial with the robot command and the subject's angles (takes in use).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from zeno_session.atomic import atomic_write_bytes, atomic_write_text
from zeno_session.errors import InputError
from zeno_session.session import store
from zeno_session.trajectory import JOINTS, read_angles_csv

#: the contract with the study (SPEC §9): these columns, in this order, lead scores.csv
SCORE_COLUMNS: tuple[str, ...] = (
    "session", "subject", "trial", "take", "used", "gesture", "hand", "Type of Motion",
    "Human Weight", "Weight Lifted", "Speed", "Theta", "Gamma", "Beta", "Alpha", "Weighted",
    "lag_s", "duration_ratio",
)
EXTRA_COLUMNS: tuple[str, ...] = (
    "amplitude", "goal", "robot_take", "trainer_take", "dmp_take", "score_take",
    "library_gesture", "library_version", "trainer_source", "subject_source", "normalize",
    "selected_joints", "alpha_per_step", "beta_per_step", "gamma_per_step", "theta_per_step",
    "scored", "app_version",
)
COLUMNS: tuple[str, ...] = SCORE_COLUMNS + EXTRA_COLUMNS
Progress = Callable[[float, float], None]


def _fmt(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else float(f"{v:.6g}")
    return v


def type_of_motion(gesture: str, hand: str) -> str:
    """Thesis Table 5.1's "Type of Motion": the hand's initial and the gesture ("R wave")."""
    return f"{'L' if hand == 'left' else 'R'} {gesture}".strip()


def score_rows(session_dir: str | os.PathLike[str], *,
               problems: list[str] | None = None) -> list[dict[str, Any]]:
    """One row per scored subject take (its latest score), trials and takes in order.

    A score take whose score.json cannot be read gives no row; it is described in
    `problems` (when a list is given) so the caller can say so instead of losing it silently.
    """
    folder = Path(session_dir)
    if not store.is_session_dir(folder):
        raise InputError(folder, f"not a session folder (no {store.SESSION_FILE})")
    info = store.read_json(folder / store.SESSION_FILE)
    rows: list[dict[str, Any]] = []
    for n, tdir in store.trial_dirs(folder):
        trial = store.read_json(tdir / store.TRIAL_FILE)
        used = trial.get("used", {})
        hand = trial.get("hand", "right")
        robot = {t.number: t for t in store.list_takes(tdir, "robot")}
        trainer = {t.number: t for t in store.list_takes(tdir, "trainer")}
        subjects = {t.number: t for t in store.list_takes(tdir, "subject")}
        dmps = {t.number: t for t in store.list_takes(tdir, "dmp")}
        latest: dict[int, store.TakeRecord] = {}
        for sc in store.list_takes(tdir, "score"):
            latest[int(sc.manifest.get("subject_take", 0))] = sc  # later takes win
        lib = trial.get("library") or {}
        for sn in sorted(latest):
            sc = latest[sn]
            try:
                doc = store.read_json(sc.file("score.json"))
            except InputError as exc:
                if problems is not None:
                    problems.append(f"trial {n} score take {sc.number}: no row ({exc})")
                continue
            score = doc.get("score", {})
            joints = score.get("joints", {})
            rt = robot.get(int(sc.manifest.get("robot_take", 0)))
            params = (rt.manifest.get("params") if rt else None) or {}
            dmp_take = rt.manifest.get("dmp_take") if rt else None
            dm = dmps.get(dmp_take) if dmp_take is not None else None
            tr_take = dm.manifest.get("trainer_take") if dm else None
            tr = trainer.get(tr_take) if tr_take is not None else None
            sub = subjects.get(sn)

            def jv(j: str, key: str, joints: dict = joints, hand: str = hand) -> Any:
                return (joints.get(f"{hand}_{j}") or {}).get(key)

            timing = score.get("timing") or {}
            row = {
                "session": info.get("session_id", folder.name),
                "subject": info.get("subject_code", ""),
                "trial": n, "take": sn, "used": int(used.get("subject") == sn),
                "gesture": trial.get("gesture", ""), "hand": hand,
                "Type of Motion": type_of_motion(trial.get("gesture", ""), hand),
                "Human Weight": trial.get("body_weight_lb"),
                "Weight Lifted": trial.get("weight_lb"),
                "Speed": params.get("tau"),
                "Theta": jv("theta", "dtw"), "Gamma": jv("gamma", "dtw"),
                "Beta": jv("beta", "dtw"), "Alpha": jv("alpha", "dtw"),
                "Weighted": score.get("weighted"),
                "lag_s": timing.get("lag_s"), "duration_ratio": timing.get("duration_ratio"),
                "amplitude": params.get("amplitude"),
                "goal": json.dumps(params.get("goal") or {}, sort_keys=True),
                "robot_take": rt.number if rt else None, "trainer_take": tr_take,
                "dmp_take": dmp_take, "score_take": sc.number,
                "library_gesture": lib.get("name"), "library_version": lib.get("version"),
                "trainer_source": (tr.manifest.get("source_name") if tr else None)
                or ((tr.manifest.get("library") or {}).get("name") if tr else None),
                "subject_source": sub.manifest.get("source_name") if sub else None,
                "normalize": (score.get("params") or {}).get("normalize"),
                "selected_joints": " ".join(score.get("selected_joints") or []),
                **{f"{j}_per_step": jv(j, "dtw_per_step") for j in JOINTS},
                "scored": sc.manifest.get("completed"),
                "app_version": (score.get("params") or {}).get("version")
                or info.get("app_version"),
            }
            rows.append(row)
    return rows


def format_scores_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in COLUMNS])
    return buf.getvalue()


def write_scores_csv(session_dir: str | os.PathLike[str]) -> Path:
    """Rebuild `<session>/scores.csv` atomically (no fsync: it is derived, `export` rebuilds it)."""
    folder = Path(session_dir)
    path = folder / "scores.csv"
    # derived from the folder (rebuilt by `export`), so atomic but not fsync'ed
    atomic_write_text(path, format_scores_csv(score_rows(folder)), fsync=False)
    return path


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.extend(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(d, list):
        out.append((prefix, json.dumps(d)))
    else:
        out.append((prefix, d))
    return out


def export_xlsx(session_dir: str | os.PathLike[str], path: str | os.PathLike[str] | None = None,
                *, progress: Progress | None = None,
                cancel: threading.Event | None = None,
                problems: list[str] | None = None) -> Path:
    """Write the session workbook (default `<session>/session.xlsx`) atomically.

    Damaged files inside the folder (an unreadable score or angles file) do not stop the
    export: what they would have given is left out, and each is described on a "Problems"
    sheet and appended to `problems` (when a list is given).
    """
    from openpyxl import Workbook

    folder = Path(session_dir)
    found: list[str] = []
    rows = score_rows(folder, problems=found)
    info = store.read_json(folder / store.SESSION_FILE)
    out = Path(path) if path is not None else folder / "session.xlsx"
    if out.suffix.lower() != ".xlsx":
        raise InputError(out, "the workbook name must end in .xlsx")
    trials = store.trial_dirs(folder)
    # read every trial's data before the (streaming, write-only) workbook is opened
    sheets = []
    for i, (n, tdir) in enumerate(trials):
        if cancel is not None and cancel.is_set():
            raise InputError(out, "export cancelled; nothing written")
        sheets.append(_trial_data(n, tdir, found))
        if progress:
            progress(i + 1, len(trials))
    wb = Workbook(write_only=True)
    ws = wb.create_sheet("Trials")
    ws.append(list(COLUMNS))
    for r in rows:
        ws.append([_fmt(r.get(c)) for c in COLUMNS])
    ws = wb.create_sheet("Session")
    ws.append(["key", "value"])
    for k, v in _flatten(info):
        ws.append([k, _fmt(v) if not isinstance(v, bool) else str(v)])
    ws = wb.create_sheet("Events")
    ws.append(["time", "action", "trial", "details"])
    for ev in store.read_events(folder):
        rest = {k: v for k, v in ev.items() if k not in ("time", "action", "trial")}
        ws.append([ev.get("time"), ev.get("action"), ev.get("trial"),
                   json.dumps(rest, ensure_ascii=False)[:32000]])
    for data in sheets:
        _trial_sheet(wb, *data)
    if found:
        ws = wb.create_sheet("Problems")
        ws.append(["problem"])
        for text in found:
            ws.append([text])
    buf = io.BytesIO()
    wb.save(buf)
    try:
        atomic_write_bytes(out, buf.getvalue(), fsync=out.parent.resolve() != folder.resolve())
    except OSError as exc:
        raise InputError(out, f"cannot write: {exc.strerror or exc}") from None
    if problems is not None:
        problems.extend(found)
    return out


def _trial_data(n: int, tdir: Path, problems: list[str]) -> tuple[int, dict[str, Any], list]:
    """A trial's header data and its (label, trajectory) blocks: robot command and subject
    angles of the takes in use; an unreadable file is left out and noted in `problems`."""
    trial = store.read_json(tdir / store.TRIAL_FILE)
    used = trial.get("used", {})
    blocks = []
    for step, fname, label in (("robot", "command.csv", "robot"),
                               ("subject", "angles.csv", "subject")):
        take = next((t for t in store.list_takes(tdir, step) if t.number == used.get(step)),
                    None)
        if take is None or not take.file(fname).is_file():
            continue
        try:
            traj = read_angles_csv(take.file(fname))
        except InputError as exc:
            problems.append(f"trial {n} {label} take {take.number}: left out ({exc})")
            continue
        if step == "subject" and trial.get("hand") in traj.arms:
            traj = traj.arm(trial["hand"])
        blocks.append((label, traj))
    return n, trial, blocks


def _trial_sheet(wb: Any, n: int, trial: dict[str, Any], blocks: list) -> None:
    """Robot command (take in use) and subject angles (take in use) side by side."""
    used = trial.get("used", {})
    ws = wb.create_sheet(f"Trial {n:03d}")
    ws.append([f"trial {n}", trial.get("gesture"), trial.get("hand"),
               f"load {trial.get('weight_lb')} lb", f"robot take {used.get('robot')}",
               f"subject take {used.get('subject')}"])
    header: list[Any] = []
    for label, traj in blocks:
        header += [f"{label} time_s", *(f"{label} {c}" for c in traj.columns), None]
    ws.append(header)
    n_rows = max((len(t) for _, t in blocks), default=0)
    for i in range(n_rows):
        row: list[Any] = []
        for _label, traj in blocks:
            if i < len(traj):
                row += [float(traj.time_s[i]), *(_fmt(float(x)) for x in traj.values[i]), None]
            else:
                row += [None] * (len(traj.columns) + 2)
        ws.append(row)
