"""Benchmark: `batch angles` on Dask over the shared KARD videos and Kinect files (issue 16).

Targets: on 2 cores, 2 local workers take <= 0.6x the wall time of 1 worker; the engine's
per-item overhead against a bare `angles` call; peak memory per worker (the worker process
and its MediaPipe children); and a run against a `dask scheduler` + `dask worker
--nworkers 2` started here on 127.0.0.1. Each run writes a fresh OUTDIR (nothing skipped);
a last run on a finished OUTDIR measures the resume check (everything skipped).

The 1- and 2-worker runs alternate (1, 2, 1, 2, ...; `--repeat` pairs) so that a change of
the machine's load hits both; each run records the 1-min load average before and after it
and the CPU its workers and their MediaPipe children used (CPU s / wall s = the cores it got).
Run it without `nice` (a niced run measures the other users, not the batch).

    /work/venv/bin/python benchmarks/bench_batch.py [--videos 8] [--repeat 2] [--skip-cli]

About 3-4 minutes on an idle 2-core machine with the defaults (estimated; 6-9 minutes at
load 4-19). Writes
benchmarks/results/batch.md and prints the 2-worker / 1-worker ratio on its last line.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "data"
RESULTS = REPO / "benchmarks" / "results" / "batch.md"
KINECT = ("labanotation-kinect-v2", "msrc-12", "utkinect-action3d")
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)}


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def load1() -> float:
    return os.getloadavg()[0]


def build_tree(root: Path, videos: int) -> list[Path]:
    files = []
    for folder in KINECT:
        for p in sorted((SHARED / folder).iterdir()):
            if p.is_file() and not p.name.startswith(".") and p.suffix != ".md":
                files.append(p)
    files += sorted((SHARED / "kard-rgb-video").glob("*.mp4"))[:videos]
    for p in files:
        dest = root / p.parent.name / p.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(p, dest)
    return files


def worker_cpu(client) -> float:
    """CPU seconds used so far by every worker and the children it reaped (MediaPipe)."""
    def cpu() -> float:
        import resource

        own = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    return sum(client.run(cpu).values())


def worker_peaks(client) -> dict[str, dict[str, float]]:
    """Each worker's peak RSS (MB) and its largest child's (the MediaPipe processes)."""
    def peaks() -> dict[str, float]:
        import resource

        own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        return {"worker_mb": own, "largest_child_mb": kids}

    return client.run(peaks)


def timed_batch(client, root: Path, out: Path) -> dict:
    from zeno_session.batch import run_batch

    la = load1()
    cpu0 = worker_cpu(client)
    t0 = time.perf_counter()
    report = run_batch(root, out, client=client)
    wall = time.perf_counter() - t0
    cpu = worker_cpu(client) - cpu0
    assert not report.failed, report.failed
    items = report.results
    return {"wall_s": wall, "load_before": la, "load_after": load1(), "items": len(items),
            "cpu_s": cpu,
            "done": len(report.done), "skipped": len(report.skipped),
            "task_s": sum(r.seconds for r in items), "peaks": worker_peaks(client),
            "by_source": {r.source: r.seconds for r in items}}


def local_run(workers: int, root: Path, out: Path) -> dict:
    from zeno_session.batch import dask_client

    t0 = time.perf_counter()
    with dask_client(workers=workers) as (client, _):
        start = time.perf_counter() - t0
        res = timed_batch(client, root, out)
    res["cluster_start_s"] = start
    res["total_s"] = time.perf_counter() - t0
    return res


def scheduler_run(root: Path, out: Path, tmp: Path) -> dict:
    from distributed import Client

    sched_file = tmp / "scheduler.json"
    base = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*base, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)]
    try:
        end = time.monotonic() + 60
        while not (sched_file.is_file() and sched_file.stat().st_size):
            if time.monotonic() > end:
                raise RuntimeError("the scheduler did not start in 60 s")
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen(
            [*base, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
             "--host", "127.0.0.1", "--local-directory", str(tmp / "w")],
            env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True))
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=120)
            res = timed_batch(client, root, out)
        res["address"] = address
        return res
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(15)


def bare_calls(root: Path, tmp: Path, sources: list[str]) -> dict[str, float]:
    """Seconds of `angles` on each item in this process (imports warmed first): the work a
    batch item does, without the engine."""
    from zeno_session.capture import angles_from_source, drop_untracked_arms
    from zeno_session.trajectory import write_angles_csv

    out = {}
    for s in sources:
        t0 = time.perf_counter()
        _, traj = angles_from_source(root / s)
        traj, _ = drop_untracked_arms(traj)
        write_angles_csv(traj, tmp / "bare.csv")
        out[s] = time.perf_counter() - t0
    return out


def cli_calls(root: Path, tmp: Path, sources: list[str]) -> float:
    """Mean wall time of one `zeno-session angles FILE` process (the shell loop's cost)."""
    total = 0.0
    for s in sources:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "zeno_session", "angles", str(root / s), "-o",
                        str(tmp / "cli.csv")], env=ENV, check=True, capture_output=True)
        total += time.perf_counter() - t0
    return total / len(sources)


def row(name: str, r: dict) -> str:
    start = f"{r['cluster_start_s']:.1f} s" if "cluster_start_s" in r else "–"
    return (f"| {name} | {r['wall_s']:.1f} s | {r['cpu_s'] / r['wall_s']:.2f} | {start} | "
            f"{r['load_before']:.1f} → {r['load_after']:.1f} | {fmt_peaks(r['peaks'])} |")


def fmt_peaks(peaks: dict[str, dict[str, float]]) -> str:
    return "; ".join(f"{v['worker_mb']:.0f} MB (largest child {v['largest_child_mb']:.0f} MB)"
                     for v in peaks.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--videos", type=int, default=8, help="KARD videos in the tree (of 36)")
    ap.add_argument("--repeat", type=int, default=2, help="pairs of 1- and 2-worker runs")
    ap.add_argument("--skip-cli", action="store_true", help="no `angles` subprocess loop")
    args = ap.parse_args(argv)
    if not (SHARED / "README.md").is_file():
        print(f"needs the shared recordings at {SHARED}", file=sys.stderr)
        return 2
    sys.path.insert(0, str(REPO))
    from zeno_session.batch import default_workers, threads_per_worker

    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as t:
        tmp = Path(t)
        root = tmp / "root"
        files = build_tree(root, args.videos)
        n_video = sum(1 for f in files if f.suffix == ".mp4")
        print(f"tree: {len(files)} files ({n_video} videos); {uptime()}", flush=True)
        lines_uptime = [uptime()]
        ones, twos = [], []
        for k in range(max(1, args.repeat)):
            for n, runs in ((1, ones), (2, twos)):
                runs.append(local_run(n, root, tmp / f"out{n}_{k}"))
                r = runs[-1]
                print(f"{n} worker(s), run {k + 1}: {r['wall_s']:.1f} s (load "
                      f"{r['load_before']:.1f} -> {r['load_after']:.1f})", flush=True)
        lines_uptime.append(uptime())
        ext = scheduler_run(root, tmp / "out_ext", tmp)
        print(f"scheduler + 2 workers: {ext['wall_s']:.1f} s", flush=True)
        resume = local_run(2, root, tmp / "out2_0")
        lines_uptime.append(uptime())
        sources = sorted(ones[0]["by_source"])
        skel = [s for s in sources if not s.endswith(".mp4")]
        vids = [s for s in sources if s.endswith(".mp4")]
        sample = skel[:: max(1, len(skel) // 4)][:4] + vids[:2]
        bare = bare_calls(root, tmp, sample)
        cli = None if args.skip_cli else cli_calls(root, tmp, skel[:3] + vids[:1])
        lines_uptime.append(uptime())
        first = tmp / "out1_0"
        for other in [tmp / f"out{n}_{k}" for n in (1, 2) for k in range(len(ones))] + \
                [tmp / "out_ext"]:
            for csv in first.rglob("*.csv"):
                assert csv.read_bytes() == (other / csv.relative_to(first)).read_bytes(), csv
    total_s = time.perf_counter() - t_start
    pairs = [b["wall_s"] / a["wall_s"] for a, b in zip(ones, twos, strict=True)]
    best = min(b["wall_s"] for b in twos) / min(a["wall_s"] for a in ones)
    one = ones[0]
    n = len(sources)
    outside = (one["wall_s"] - one["task_s"]) / n  # scheduling, transfer, batch.json
    inside = resume["task_s"] / n  # a skipped item's task: the hash and the meta check
    bare_mean = sum(bare.values()) / len(bare)
    task_mean = sum(one["by_source"][s] for s in sample) / len(sample)
    cli_text = "–" if cli is None else f"{cli:.1f} s"
    loads = [r["load_before"] for r in ones + twos] + [r["load_after"] for r in ones + twos]
    cores = default_workers()
    loaded = max(loads) > 2.5
    verdict = ("met" if best <= 0.6 else "missed") + (
        " — but the machine was loaded (1-min load average above 2.5 on 2 cores during the "
        "runs): the second worker competed with other users' processes, so this is not a "
        "fair measurement of the target" if loaded else "")
    run_rows = "\n".join(
        [row(f"LocalCluster, 1 worker, run {k + 1}", r) for k, r in enumerate(ones)]
        + [row(f"LocalCluster, 2 workers, run {k + 1}", r) for k, r in enumerate(twos)])
    text = f"""# batch angles on Dask (benchmarks/bench_batch.py)

Tree: {len(files)} files from ../shared/data: {len(files) - n_video} Kinect skeleton files
({', '.join(KINECT)}) and {n_video} KARD RGB videos (640x480, ~6 s each). Fresh OUTDIR per run;
1- and 2-worker runs alternate. Every output of every run is byte-identical (checked).
Thread cap per worker (`threads_per_worker`, cores // workers): 1 worker {threads_per_worker(1)},
2 workers {threads_per_worker(2)} ({cores} cores). Whole benchmark: {total_s:.0f} s.

| run | wall (engine) | cores used | cluster start | load 1-min before → after | peak RSS |
|---|---|---|---|---|---|
{run_rows}
{row("`dask scheduler` + `dask worker --nworkers 2` on 127.0.0.1", ext)}
{row(f"resume, 2 workers (all {resume['skipped']} skipped: hash + meta check)", resume)}

- 2 workers / 1 worker, each pair (run k of each, adjacent in time):
  {', '.join(f'**{p:.2f}**' for p in pairs)}; best 2-worker wall / best 1-worker wall:
  **{best:.2f}** (target <= 0.60): {verdict}.
- Per-item engine overhead, 1 worker (run 1): outside the tasks (scheduling, result transfer,
  `batch.json`) (wall − Σ task time) / items = ({one['wall_s']:.1f} − {one['task_s']:.1f}) / {n}
  = **{outside * 1000:.0f} ms**; inside a task (SHA-256 of the source, resume check; what a
  skipped item costs in the resume run) **{inside * 1000:.0f} ms**. For scale: {len(sample)}
  items ({len(sample) - len(vids[:2])} skeleton files, {len(vids[:2])} videos) as bare
  in-process `angles` calls average {bare_mean * 1000:.0f} ms, the same items as batch tasks
  {task_mean * 1000:.0f} ms (measured at different moments, under their own load). The
  cluster start ({one['cluster_start_s']:.1f} s) is paid once per batch.
- A bare `zeno-session angles FILE` process (the shell loop) costs
  {cli_text} on average over 3 skeleton files and 1 video (interpreter start, imports, the work).
- Cores used: CPU seconds of the workers and of the MediaPipe children they reaped during
  the run, over its wall time (how much of the 2 cores the batch got).
- Peak memory: the worker processes' own peak RSS; in parentheses the largest child process
  each worker reaped (for a worker that ran a video: its MediaPipe child, one per video; in
  the resume run, which starts none, Python's own helper process).

Load (`uptime`) during the runs:

{chr(10).join('    ' + u for u in lines_uptime)}
"""
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(text)
    print(text)
    print(f"RATIO 2 workers / 1 worker: best {best:.2f}, pairs "
          f"{' '.join(f'{p:.2f}' for p in pairs)} (target <= 0.60; load "
          f"{min(loads):.1f}-{max(loads):.1f}; {total_s:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
