"""Benchmark: `zeno-session study` on 1,000 synthetic session folders × 24 trials.

Target (issue 7): ≤ 10 s wall on 2 cores, ≤ 500 MB peak memory. The folders follow the
session engine's scores.csv contract (6 gesture × hand pairs × 4 loads = 24 used takes a
session, plus ~10 % superseded retakes). Each run is a fresh child process (`python -m
zeno_session study ...`), so the time includes start-up and imports and the memory is the
child's peak RSS. Side by side, the peer: the same analysis written the obvious way with
pandas (read_csv per folder, concat, groupby) + numpy percentiles (weibull = QUARTILE.EXC)
+ scipy.stats.ttest_ind(equal_var=False, alternative="greater"); its t values are checked
against ours. Writes benchmarks/results/study.md.

    /work/venv/bin/python benchmarks/bench_study.py [--sessions 1000]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import random
import resource
import sys
import tempfile
import time
from pathlib import Path

HEADER = ["session", "subject", "trial", "take", "used", "gesture", "hand", "Type of Motion",
          "Human Weight", "Weight Lifted", "Speed", "Theta", "Gamma", "Beta", "Alpha",
          "Weighted", "lag_s", "duration_ratio"]
PAIRS = [(g, h) for h in ("right", "left") for g in ("wave", "tummy rub", "fist bump")]
LOADS = (0, 5, 10, 15)
RESULTS = Path(__file__).resolve().parent / "results" / "study.md"

PEER = r'''
import glob, json, sys, time
t0 = time.perf_counter()
import numpy as np, pandas as pd
from scipy import stats
frames = [pd.read_csv(p) for p in sorted(glob.glob(sys.argv[1] + "/*/scores.csv"))]
df = pd.concat(frames, ignore_index=True)
df = df[df["used"] == 1]
long = df.melt(id_vars=["subject", "gesture", "hand", "Weight Lifted"],
               value_vars=["Theta", "Gamma", "Beta", "Alpha", "Weighted"],
               var_name="joint", value_name="dtw").dropna(subset=["dtw"])
long["joint"] = long["joint"].str.lower()
long = long.groupby(["gesture", "hand", "joint", "Weight Lifted", "subject"],
                    as_index=False)["dtw"].mean()
def clean(s):
    q1, q3 = np.percentile(s, [25, 75], method="weibull")
    iqr = q3 - q1
    return s[(s >= q1 - 1.5 * iqr) & (s <= q3 + 1.5 * iqr)]
out = {}
for (g, h, j), grp in long.groupby(["gesture", "hand", "joint"]):
    cols = {w: clean(c["dtw"].to_numpy()) for w, c in grp.groupby("Weight Lifted")}
    for w, x in cols.items():
        if w == 0:
            continue
        r = stats.ttest_ind(x, cols[0], equal_var=False, alternative="greater")
        out[f"{g}|{h}|{j}|{float(w)}"] = [float(r.statistic), len(x), len(cols[0])]
print(json.dumps({"seconds": time.perf_counter() - t0, "tests": out}))
'''


def _robot_take(folder: Path, trial: int, take: int, hand: str, rng: random.Random,
                with_score: bool) -> None:
    """A robot command (4 s at 30 Hz, the hand's four joints) and the score.json naming it,
    as the session engine writes them; what `study --select-by-variance` reads (with
    `with_score`, score.json records each joint's robot range and variance, as the scorer
    does; without, the study measures them on command.csv)."""
    rdir = folder / f"trial_{trial:03d}" / "robot" / "take_01"
    sdir = folder / f"trial_{trial:03d}" / "score" / f"take_{take:02d}"
    rdir.mkdir(parents=True, exist_ok=True)
    sdir.mkdir(parents=True, exist_ok=True)
    amps = [rng.uniform(5, 60) for _ in range(4)]
    lines = [f"time_s,{hand}_alpha,{hand}_beta,{hand}_gamma,{hand}_theta"]
    bumps = [(1 - math.cos(2 * math.pi * i / 119)) / 2 for i in range(120)]
    for i, bump in enumerate(bumps):
        lines.append(f"{i / 30:.6f}," + ",".join(f"{a * bump:.4f}" for a in amps))
    (rdir / "command.csv").write_text("\n".join(lines) + "\n")
    mean = sum(bumps) / len(bumps)
    var = sum((b - mean) ** 2 for b in bumps) / len(bumps)
    joints = {f"{hand}_{j}": {"range": a, "robot_variance": a * a * var}
              for j, a in zip(("alpha", "beta", "gamma", "theta"), amps, strict=True)}
    doc = {"robot_take": 1, "robot_series": "command", "subject_take": take}
    if with_score:  # as the scorer writes it since it records robot_variance
        doc["score"] = {"joints": joints}
    (sdir / "score.json").write_text(json.dumps(doc))


def make_sessions(root: Path, n: int, seed: int = 11, robot: bool = False,
                  with_score: bool = True) -> int:
    """Write n session folders (with `robot`, each take's robot command and score.json too);
    returns the number of scores.csv rows written."""
    rng = random.Random(seed)
    rows_written = 0
    for s in range(1, n + 1):
        code = f"P{s:04d}"
        folder = root / f"2026-12-14_{code}"
        folder.mkdir(parents=True)
        (folder / "session.json").write_text(json.dumps({"subject_code": code}))
        with open(folder / "scores.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(HEADER + (["robot_take", "score_take"] if robot else []))
            trial = 0
            for load in LOADS:
                for g, h in PAIRS:
                    trial += 1
                    takes = 2 if rng.random() < 0.1 else 1
                    for take in range(1, takes + 1):
                        base = 40 + 1.5 * load * (0 if g == "tummy rub" else 1)
                        js = [max(0.0, rng.gauss(base + 10 * k, 8)) for k in range(4)]
                        if rng.random() < 0.01:
                            js[0] *= 6  # an outlier now and then
                        weighted = (js[0] + js[2]) / 2
                        w.writerow([folder.name, code, trial, take, int(take == takes), g, h,
                                    f"{h[0].upper()} {g}", 150, load, 30,
                                    *(f"{v:.5f}" for v in js), f"{weighted:.5f}", 0.12, 1.05]
                                   + ([1, take] if robot else []))
                        if robot and take == takes:
                            _robot_take(folder, trial, take, h, rng, with_score)
                        rows_written += 1
    return rows_written


def run_child(cmd: list[str]) -> tuple[float, float, float, str]:
    """Run cmd in a child; wall seconds, CPU seconds, peak RSS in MB of that child, stdout."""
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # child: exec with stdout to a pipe file
        with open(os.environ["BENCH_OUT"], "w") as out:
            os.dup2(out.fileno(), 1)
            os.execv(cmd[0], cmd)
    _, status, usage = os.wait4(pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"benchmark child failed: {' '.join(cmd)}")
    with open(os.environ["BENCH_OUT"]) as fh:
        return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, fh.read()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_study_") as tmp:
        tmpdir = Path(tmp)
        root = tmpdir / "sessions"
        t0 = time.perf_counter()
        rows = make_sessions(root, args.sessions)
        gen_s = time.perf_counter() - t0
        robot_root = tmpdir / "sessions_with_robot"  # the same scores + each robot take
        make_sessions(robot_root, args.sessions, robot=True)
        old_root = tmpdir / "sessions_old_scores"  # score.json without robot_variance
        make_sessions(old_root, args.sessions, robot=True, with_score=False)
        os.environ["BENCH_OUT"] = str(tmpdir / "stdout.txt")
        py = sys.executable
        variants = {
            "study → XLSX + CSV + --json": [py, "-m", "zeno_session", "study", str(root), "-o",
                                            str(tmpdir / "r.xlsx"), "--csv",
                                            str(tmpdir / "r.csv"), "--json"],
            "study → XLSX + CSV + PNG plots": [py, "-m", "zeno_session", "study", str(root),
                                               "-o", str(tmpdir / "r2.xlsx"), "--csv",
                                               str(tmpdir / "r2.csv"), "--plots",
                                               str(tmpdir / "png")],
            "study --select-by-variance (robot variances from score.json)": [
                py, "-m", "zeno_session", "study", str(robot_root), "-o",
                str(tmpdir / "r3.xlsx"), "--select-by-variance"],
            "study --select-by-variance (older scores: every robot take's CSV read)": [
                py, "-m", "zeno_session", "study", str(old_root), "-o",
                str(tmpdir / "r4.xlsx"), "--select-by-variance"],
            "peer: pandas + numpy + scipy (tests only)": [py, "-c", PEER, str(root)],
        }
        table = []
        outputs: dict[str, str] = {}
        for name, cmd in variants.items():
            best, cpu, peak = float("inf"), float("inf"), 0.0
            for _ in range(args.repeat):
                wall, used, rss, out = run_child(cmd)
                best, cpu, peak = min(best, wall), min(cpu, used), max(peak, rss)
                outputs[name] = out
            table.append((name, best, cpu, peak))
            print(f"{name}: {best:.2f} s wall, {cpu:.2f} s CPU, {peak:.0f} MB", flush=True)
        ours = json.loads(outputs["study → XLSX + CSV + --json"])
        peer = json.loads(outputs["peer: pandas + numpy + scipy (tests only)"])["tests"]
        worst = 0.0
        for t in ours["tests"]:
            key = f"{t['gesture']}|{t['hand']}|{t['joint']}|{t['weight_lb']}"
            pt, pn, pn0 = peer[key]
            assert (t["n"], t["n_0"]) == (pn, pn0), key
            worst = max(worst, abs(t["t"] - pt) / max(1.0, abs(pt)))
        assert len(ours["tests"]) == len(peer)
        xlsx_mb = (tmpdir / "r.xlsx").stat().st_size / 1e6
    lines = [
        f"# bench_study: {args.sessions:,} session folders × 24 trials",
        "",
        f"{args.sessions} session folders, {rows} scores.csv rows ({args.sessions * 24} used "
        f"takes × 5 scores = {args.sessions * 120} DTW values; ~10 % superseded retakes), "
        f"generated in {gen_s:.1f} s. {len(ours['tests'])} tests, {len(ours['removed'])} values "
        f"removed by the IQR rule; workbook {xlsx_mb:.1f} MB. Best of {args.repeat} runs, each a "
        f"fresh process (start-up and imports included); peak RSS of the child. "
        f"{os.cpu_count()} CPU(s), load average at the start {load:.1f} (other work on the "
        f"machine inflates wall time; CPU time is what the run itself used), Python "
        f"{sys.version.split()[0]}.",
        "",
        "| run | wall (s) | CPU (s) | peak RSS (MB) | target |",
        "|---|---:|---:|---:|---|",
    ]
    for name, wall, cpu, rss in table:
        target = "—" if name.startswith("peer") else ("≤ 10 s, ≤ 500 MB: "
                                                      + ("met" if wall <= 10 and rss <= 500
                                                         else "MISSED"))
        lines.append(f"| {name} | {wall:.2f} | {cpu:.2f} | {rss:.0f} | {target} |")
    lines += ["", f"Agreement with the peer: same n and n_0 in every test; largest relative "
              f"difference of t = {worst:.1e} (the peer does no reporting, workbook or "
              "plots)."]
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    raise SystemExit(main())
