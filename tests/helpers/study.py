"""Synthetic study inputs: session folders per the engine's scores.csv contract, long tables,
and the thesis' own Tables 5.2/5.3 (typed from the thesis text) as a long table."""

from __future__ import annotations

import csv
import json
from pathlib import Path

SCORE_HEADER = ["session", "subject", "trial", "take", "used", "gesture", "hand",
                "Type of Motion", "Human Weight", "Weight Lifted", "Speed", "Theta", "Gamma",
                "Beta", "Alpha", "Weighted", "lag_s", "duration_ratio"]


def write_session(folder: Path, code: str, takes: list[dict[str, object]]) -> Path:
    """A session folder per the engine's contract: session.json + scores.csv (one row a take).

    Each take dict gives gesture, hand, load, joints {Theta..Weighted: value|""}, and
    optionally used (default 1) and robot (an AngleTrajectory: written as the trial's robot
    command, with the score take's score.json pointing at it).
    """
    from zeno_session.trajectory import write_angles_csv

    folder.mkdir(parents=True)
    (folder / "session.json").write_text(json.dumps({"subject_code": code, "operator": "t"}))
    with open(folder / "scores.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*SCORE_HEADER, "extra", "robot_take", "score_take"])
        for i, take in enumerate(takes, start=1):
            j = take["joints"]
            w.writerow([folder.name, code, i, 1, take.get("used", 1), take["gesture"],
                        take["hand"], f"{take['hand'][0].upper()} {take['gesture']}", 150,
                        take["load"], 30, j.get("Theta", ""), j.get("Gamma", ""),
                        j.get("Beta", ""), j.get("Alpha", ""), j.get("Weighted", ""), 0.1,
                        1.0, "x", 1, 1])
            if take.get("robot") is not None:
                trial = folder / f"trial_{i:03d}"
                (trial / "robot" / "take_01").mkdir(parents=True)
                (trial / "score" / "take_01").mkdir(parents=True)
                write_angles_csv(take["robot"], trial / "robot" / "take_01" / "command.csv",
                                 write_meta=False)
                (trial / "score" / "take_01" / "score.json").write_text(json.dumps(
                    {"robot_take": 1, "robot_series": "command", "subject_take": 1}))
    return folder


def write_long(path: Path, rows: list[tuple[object, ...]] | list[list[object]]) -> Path:
    """A long table (subject, gesture, hand, weight_lb, joint, dtw), one row a value."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["subject", "gesture", "hand", "weight_lb", "joint", "dtw"])
        w.writerows(rows)
    return path


def study_sessions(root: Path, n: int = 6) -> Path:
    """n session folders (contract of the session engine), tummy rub, right hand, 0/5/10 lb."""
    for s in range(1, n + 1):
        folder = root / f"sess_{s}"
        folder.mkdir(parents=True)
        (folder / "session.json").write_text(json.dumps({"subject_code": f"K{s}"}))
        with open(folder / "scores.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(SCORE_HEADER)
            for t, load in enumerate((0, 5, 10), start=1):
                v = 20 + s + 3 * load + (s % 3)
                w.writerow([folder.name, f"K{s}", t, 1, 1, "tummy rub", "right", "R Tummy Rub",
                            140, load, 30, v, v + 1, v * 2, v / 2, v * 1.5, 0.2, 1.1])
    return root


# Thesis Table 5.3 (= Table 5.4 before cleaning): weighted DTW, left-hand fist bump,
# subjects 1–15, loads 0, 5, 10, 15 lb, typed from the thesis text.
TABLE_5_3 = [
    (54.08613, 68.64466, 40.56976, 72.14034), (31.19171, 40.81682, 44.42366, 65.896),
    (27.78762, 31.21612, 52.96732, 28.5686), (28.8792, 60.20399, 51.71011, 53.71894),
    (58.31141, 62.01287, 41.9411, 40.35882), (59.88418, 60.93008, 65.76842, 65.72475),
    (35.99444, 57.45825, 43.95732, 59.68432), (33.1959, 46.4773, 42.82166, 43.72914),
    (34.29835, 32.9339, 67.47913, 80.79222), (28.72829, 69.95811, 35.42698, 46.20269),
    (61.57486, 63.68365, 47.52114, 49.36075), (35.09508, 45.52151, 57.16369, 67.15715),
    (72.86421, 86.1781, 78.46126, 82.39858), (53.43329, 62.18842, 58.46194, 53.67367),
    (55.12059, 57.73593, 42.79794, 54.21049),
]
# Thesis Table 5.2: theta DTW, left-hand fist bump, subjects 1–10.
TABLE_5_2 = [
    (52.09961, 72.27189, 99.8377, 120.95605), (26.17904, 37.684, 89.94013, 134.65111),
    (24.00378, 26.33574, 109.83631, 121.90624), (26.83442, 62.7048, 92.42335, 157.17472),
    (55.40129, 57.47536, 85.14302, 36.82573), (30.82194, 62.51631, 78.56004, 105.57343),
    (34.05075, 54.99555, 38.25065, 455.93224), (27.77337, 53.44356, 37.65265, 99.95701),
    (29.9949, 66.50887, 105.16471, 108.48554), (25.01447, 70.90899, 82.46578, 102.72097),
]
LOADS = (0, 5, 10, 15)


def thesis_long_table(path: Path) -> Path:
    rows = []
    for i, vals in enumerate(TABLE_5_3, start=1):
        rows += [(f"subject {i}", "fist bump", "left", w, "weighted", v)
                 for w, v in zip(LOADS, vals, strict=True)]
    for i, vals in enumerate(TABLE_5_2, start=1):
        rows += [(f"subject {i}", "fist bump", "left", w, "theta", v)
                 for w, v in zip(LOADS, vals, strict=True)]
    return write_long(path, rows)

