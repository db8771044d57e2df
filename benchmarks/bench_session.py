"""Session benchmarks (issue 5): `zeno-session run` wall time and the size of a 24-trial folder.

1. `zeno-session run --trainer <Kinect v2 wave> --subject <MSR Action3D wave> --fast` as a
   fresh process (what a user waits for), median of several runs, with the import time of
   the process alone (`python -c "import ..."`) measured beside it.
2. The same chain in one warm process: the bare pipeline (capture → fit → rollout → play on
   the simulated robot → capture → score, nothing written) side by side with the session
   engine doing the same and saving every step (atomic, fsync'ed), so the engine's own
   cost is visible.
3. A 24-trial session (thesis: 6 gestures × 4 loads) of Kinect recordings: folder size.

Writes benchmarks/results/session.md.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DATA = REPO.parent / "shared" / "data"
TRAINER = DATA / "labanotation-kinect-v2" / "Ges01_wavehand.csv"
SUBJECTS = sorted((DATA / "msr-action3d").glob("a01_s0*_e0*_skeleton3D.txt"))
OUT = REPO / "benchmarks" / "results" / "session.md"


def _cli(args: list[str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds user + sys) of one fresh `zeno-session` process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "zeno_session", *args], check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def bench_cli(runs: int = 5) -> dict[str, float]:
    walls, cpus = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(runs):
            wall, cpu = _cli(["run", "--trainer", str(TRAINER), "--subject", str(SUBJECTS[0]),
                              "--fast", "--out", f"{tmp}/s{i}", "--quiet"])
            walls.append(wall)
            cpus.append(cpu)
    imports = []
    for _ in range(3):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c",
                        "import zeno_session.cli.main, zeno_session.session, "
                        "zeno_session.capture, zeno_session.dmp, zeno_session.score, "
                        "zeno_session.robot, scipy.signal, pandas, openpyxl, numba"], check=True)
        imports.append(time.perf_counter() - t0)
    return {"median": statistics.median(walls), "min": min(walls), "max": max(walls),
            "cpu": statistics.median(cpus), "imports": statistics.median(imports), "runs": runs,
            "load": os.getloadavg()[0]}


def bench_warm(repeats: int = 5) -> dict[str, float]:
    from zeno_session.capture import angles_from_source
    from zeno_session.dmp import DMP
    from zeno_session.robot import SimulatedRobot, load_robot_config, play_trajectory
    from zeno_session.score import score_trial
    from zeno_session.session import Session

    cfg = load_robot_config()

    def bare() -> None:
        _, tr = angles_from_source(TRAINER)
        model = DMP.fit(tr.arm("right"))
        from zeno_session.adapt import RolloutParams, safe_command

        cmd, _, _, _ = safe_command(model, RolloutParams(), cfg)
        robot = SimulatedRobot(cfg)
        robot.connect()
        play_trajectory(robot, cmd, cfg, realtime=False)
        robot.close()
        _, sub = angles_from_source(SUBJECTS[0])
        score_trial(cmd, sub, arm="right")

    def engine(root: str) -> None:
        s = Session.create(root, "S01")
        t = s.new_trial("wave", "right", 0.0)
        t.capture_trainer(TRAINER)
        t.fit()
        t.rollout()
        t.replay(realtime=False)
        t.capture_subject(SUBJECTS[0])
        t.score()
        s.export_xlsx()

    with tempfile.TemporaryDirectory() as tmp:
        bare()
        engine(tmp)  # warm-up: JIT and imports
        b, e = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            bare()
            b.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            engine(tmp)
            e.append(time.perf_counter() - t0)
    return {"bare": statistics.median(b), "engine": statistics.median(e)}


def bench_size() -> dict[str, float]:
    from zeno_session.session import Session

    with tempfile.TemporaryDirectory() as tmp:
        s = Session.create(tmp, "S01")
        first = None
        t0 = time.perf_counter()
        for k in range(24):
            gesture = ("wave", "high_wave", "draw", "come_here", "lines", "wing")[k % 6]
            t = s.new_trial(gesture, "right" if k % 2 == 0 else "left", 5.0 * (k // 6), 150.0)
            if first is None:
                t.capture_trainer(TRAINER)
                t.fit()
                first = t
            else:
                t.reuse_trainer(first)
            t.rollout()
            t.replay(realtime=False)
            t.capture_subject(SUBJECTS[k % len(SUBJECTS)])
            t.score()
        s.export_xlsx()
        elapsed = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in Path(s.folder).rglob("*") if p.is_file())
        files = sum(1 for p in Path(s.folder).rglob("*") if p.is_file())
    return {"bytes": size, "files": files, "seconds": elapsed}


def main() -> None:
    if not TRAINER.is_file() or not SUBJECTS:
        sys.exit(f"needs the recordings in {DATA}")
    cli = bench_cli()
    warm = bench_warm()
    size = bench_size()
    cpus = os.cpu_count()
    lines = [
        "# Session benchmarks",
        "",
        f"Machine: {cpus} CPU(s), Python {sys.version.split()[0]}; trainer "
        f"`{TRAINER.name}` (Kinect v2), subject `{SUBJECTS[0].name}` (MSR Action3D), "
        f"simulated robot, `--fast`; load average {cli['load']:.1f} during the runs.",
        "",
        "| measure | value | target |",
        "|---|---|---|",
        f"| `zeno-session run` wall, fresh process (median of {cli['runs']}; min–max) | "
        f"{cli['median']:.2f} s ({cli['min']:.2f}–{cli['max']:.2f}) | ≤ 3 s |",
        f"| CPU time of that process (user + sys, median) | {cli['cpu']:.2f} s | |",
        f"| importing the package + every library the chain may load (numba, pandas, "
        f"scipy.signal, openpyxl), nothing run (wall, median of 3) | {cli['imports']:.2f} s | |",
        f"| bare pipeline in a warm process (nothing written) | {warm['bare'] * 1000:.0f} ms | |",
        f"| session engine, same chain, every step saved + xlsx (warm) | "
        f"{warm['engine'] * 1000:.0f} ms | |",
        f"| 24-trial session folder (Kinect recordings, every take kept) | "
        f"{size['bytes'] / 1e6:.2f} MB in {size['files']} files | < 20 MB |",
        f"| time to run those 24 trials (warm) | {size['seconds']:.1f} s | |",
        "",
    ]
    text = "\n".join(lines)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
