"""Benchmark: thesis DTW (`zeno_session.dtw`) side by side with dtaidistance's C code.

Run: /work/venv/bin/python benchmarks/bench_dtw.py [--wait-quiet SECONDS]
→ writes benchmarks/results/dtw.md. On a machine shared with other work, `--wait-quiet`
waits (at most SECONDS) before the batch timings until the CPUs are mostly idle, and the
table says how idle they were.

Like for like: dtaidistance `distance_fast(..., inner_dist="euclidean")` computes the same
thesis value (sum of |a_i - b_j| along the optimal path; its default is sqrt of the sum of
squares, a different number). Every value is checked against an exact reference
(dtw-python `step_pattern=symmetric1`, a full-matrix R port) before anything is timed.
JIT compile time is excluded from the timings (kernels are warmed up) and reported apart,
measured in a fresh process with an empty numba cache. The targets of issue 17 are checked in
the same run (each table says met / NOT met); timings depend on the machine's load, which is
printed at the start and the end.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "dtw.md"


def znorm_walk(rng: np.random.Generator, shape) -> np.ndarray:
    x = np.cumsum(rng.normal(size=shape), axis=-1)
    return (x - x.mean(axis=-1, keepdims=True)) / x.std(axis=-1, keepdims=True)


def best_of(fn, repeats: int, inner: int) -> tuple[float, float]:
    """(best, median) wall time per call over `repeats` rounds of `inner` calls (seconds)."""
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        ts.append((time.perf_counter() - t) / inner)
    return float(np.min(ts)), float(np.median(ts))


def wall(fn, repeats: int) -> tuple[float, float, float]:
    """(best wall, median wall, best CPU time of the process) of `fn()` over `repeats` runs."""
    ts, cpu = [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.min(ts)), float(np.median(ts)), float(np.min(cpu))


def met(ok: bool) -> str:
    return "met" if ok else "**NOT met**"


def row_sweep():
    """The row-by-row distance kernel the anti-diagonal one replaced, compiled here only to
    measure the choice: its recurrence as it was (a branch for `left`, which lets the CPU
    speculate past part of the add + min chain), with the shared point distance and band."""
    from numba import njit

    from zeno_session.dtw_kernels import point_dist, row_band

    @njit(nogil=True)
    def rows(x, y, lo, hi):
        n, m = x.shape[0], y.shape[0]
        prev = np.full(m + 1, np.inf)
        cur = np.full(m + 1, np.inf)
        prev[0] = 0.0
        for i in range(n):
            first, last, last_next = row_band(lo, hi, i, n, m)
            cur[first] = np.inf
            left = np.inf
            for j in range(first, last + 1):
                u, v = prev[j], prev[j + 1]
                mm = u if u < v else v
                if left < mm:
                    mm = left
                left = point_dist(x, i, y, j) + mm
                cur[j + 1] = left
            cur[last + 2:last_next + 2] = np.inf
            prev[0] = np.inf
            prev, cur = cur, prev
        return prev[m]

    return rows


_CHILD_COMPILE = r"""
import json, time, numpy as np
t0 = time.perf_counter()
from zeno_session import dtw
a, b = np.random.default_rng(0).normal(size=(2, 50))
times = {}
for name, fn in [("dtw_distance", lambda: dtw.dtw_distance(a, b)),
                 ("dtw_path", lambda: dtw.dtw_path(a, b)),
                 ("dtw_cost_matrix", lambda: dtw.dtw_cost_matrix(a, b)),
                 ("dtw_batch", lambda: dtw.dtw_batch(a[None], b[None])),
                 ("dtw_distance 2-D", lambda: dtw.dtw_distance(np.c_[a, b], np.c_[b, a])),
                 ("dtw_batch 3-D", lambda: dtw.dtw_batch(np.c_[a, b][None], np.c_[b, a][None]))]:
    t = time.perf_counter(); fn(); times[name] = time.perf_counter() - t
print(json.dumps(times))
"""

_CHILD_MEMORY = r"""
import json, sys, numpy as np
from zeno_session import dtw
kind = sys.argv[1]
rng = np.random.default_rng(0)
a, b = rng.normal(size=(2, 3000))
small = rng.normal(size=20)
dtw.dtw_distance(small, small); dtw.dtw_path(small, small); dtw.dtw_cost_matrix(small, small)

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])

with open("/proc/self/clear_refs", "w") as f:  # Linux: reset the peak RSS (VmHWM) to now
    f.write("5")
before = status("VmRSS:")
if kind == "distance":
    out = dtw.dtw_distance(a, b)
elif kind == "path":
    out = dtw.dtw_path(a, b)
else:
    out = dtw.dtw_cost_matrix(a, b)
print(json.dumps({"delta_kib": status("VmHWM:") - before}))
"""


def idle_cores(sample_s: float = 1.0) -> float:
    """How many cores were idle over the last `sample_s` seconds (from /proc/stat)."""
    def read() -> tuple[int, int]:
        with open("/proc/stat") as f:
            v = [int(t) for t in f.readline().split()[1:]]
        return v[3] + v[4], sum(v)  # idle + iowait, total

    i0, t0 = read()
    time.sleep(sample_s)
    i1, t1 = read()
    return (os.cpu_count() or 1) * (i1 - i0) / max(t1 - t0, 1)


def wait_quiet(limit_s: float, want: float) -> float:
    """Wait up to `limit_s` until at least `want` cores are idle; the idle cores last seen."""
    end = time.monotonic() + limit_s
    idle = idle_cores()
    while idle < want and time.monotonic() < end:
        idle = idle_cores()
    return idle


def child(code: str, *args: str, env: dict | None = None) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         check=True, env={**os.environ, **(env or {})})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wait-quiet", type=float, default=0.0, metavar="SECONDS",
                        help="before the batch timings, wait up to this long for idle CPUs")
    args = parser.parse_args(argv)

    import dtaidistance
    import dtw as dtwpy
    import numba
    from dtaidistance import dtw as dtai

    from zeno_session import dtw as z
    from zeno_session import dtw_kernels
    from zeno_session.atomic import atomic_write_text

    rng = np.random.default_rng(2015)
    lines: list[str] = []
    w = lines.append
    w("# DTW benchmark (thesis definition: sum of |a_i - b_j| along the optimal path)\n")
    w(f"Machine: {platform.processor() or platform.machine()}, {z.cores()} cores usable, "
      f"Python {platform.python_version()}, numba {numba.__version__}, dtaidistance "
      f"{dtaidistance.__version__} (C extension), dtw-python {dtwpy.__version__}. "
      f"Load average (1 min) at start: {os.getloadavg()[0]:.2f}.\n")
    w("Series: z-normalised Gaussian random walks. dtaidistance runs "
      "`distance_fast(a, b, inner_dist=\"euclidean\")` (its default `use_pruning=True`, "
      "PrunedDTW, exact); 'no pruning' is `use_pruning=False`. Times are the best and the "
      "median of several rounds, after warm-up.\n")

    # -- compile time (fresh cache) ----------------------------------------------------------
    with tempfile.TemporaryDirectory() as cache:
        cold = child(_CHILD_COMPILE, env={"NUMBA_CACHE_DIR": cache})
        warm = child(_CHILD_COMPILE, env={"NUMBA_CACHE_DIR": cache})
    w("## JIT compile time (first call in a new process; excluded from all timings below)\n")
    w("Both columns include importing numba in the first row's call.\n")
    w("| kernel | first call, empty cache | first call, cached |")
    w("|---|---|---|")
    for k in cold:
        w(f"| {k} | {cold[k]:.2f} s | {warm[k] * 1e3:.1f} ms |")
    w(f"| total | {sum(cold.values()):.2f} s | {sum(warm.values()) * 1e3:.1f} ms |")
    w("")

    # -- univariate lengths -------------------------------------------------------------------
    w("## Univariate, one pair per call\n")
    w("Ratio = zeno time / dtaidistance time (best of rounds); target ≤ 0.35× at n ≥ 300.\n")
    w("| n = m | zeno dtw_distance best / median | dtaidistance C (pruning) best / median "
      "| dtaidistance C (no pruning) | ratio | target | cells/s | zeno dtw_path "
      "| values equal |")
    w("|---|---|---|---|---|---|---|---|---|")
    ok_all = True
    ok_targets = True
    for n in (100, 300, 1000, 3000):
        a, b = znorm_walk(rng, n), znorm_walk(rng, n)
        ours = z.dtw_distance(a, b)
        ref = dtwpy.dtw(a, b, step_pattern=dtwpy.symmetric1, distance_only=True).distance
        theirs = dtai.distance_fast(a, b, inner_dist="euclidean")
        d_path, _ = z.dtw_path(a, b)
        equal = bool(np.isclose(ours, ref, rtol=1e-12) and np.isclose(theirs, ref, rtol=1e-12)
                     and np.isclose(d_path, ref, rtol=1e-12))
        ok_all &= equal
        inner = max(1, int(2e6 // (n * n)))
        t_z, m_z = best_of(lambda a=a, b=b: z.dtw_distance(a, b), 7, inner)
        t_d, m_d = best_of(lambda a=a, b=b: dtai.distance_fast(a, b, inner_dist="euclidean"),
                           7, inner)
        t_dn, _ = best_of(lambda a=a, b=b: dtai.distance_fast(a, b, inner_dist="euclidean",
                                                              use_pruning=False), 5, inner)
        t_p, _ = best_of(lambda a=a, b=b: z.dtw_path(a, b), 5, inner)
        ratio = t_z / t_d
        target = "(none)" if n < 300 else met(ratio <= 0.35)
        ok_targets &= n < 300 or ratio <= 0.35
        w(f"| {n} | {t_z * 1e3:.3f} / {m_z * 1e3:.3f} ms | {t_d * 1e3:.3f} / {m_d * 1e3:.3f} ms "
          f"| {t_dn * 1e3:.3f} ms | {ratio:.2f}× | {target} | {n * n / t_z / 1e9:.2f} G "
          f"| {t_p * 1e3:.3f} ms | {'yes' if equal else 'NO'} (ref {ref:.6f}) |")
    w("")

    # -- what a call costs before the kernel, and the kernel choice ----------------------------
    a1, b1 = rng.normal(size=1), rng.normal(size=1)
    e = z._NO_BAND
    t_call, _ = best_of(lambda: z.dtw_distance(a1, b1), 7, 20000)
    t_kern, _ = best_of(lambda: dtw_kernels.distance(a1, b1, e, e), 7, 20000)
    t_dcall, _ = best_of(lambda: dtai.distance_fast(a1, b1, inner_dist="euclidean"), 7, 5000)
    t_win, _ = best_of(lambda: z.dtw_distance(a1, b1, 0), 7, 5000)
    t_list, _ = best_of(lambda: z.dtw_distance([1.0], [2.0]), 7, 5000)
    w("## Per-call overhead (n = m = 1, so the DP itself is one cell)\n")
    w("| call | time per call |")
    w("|---|---|")
    w(f"| `dtw_distance(a, b)`, two 1-D float64 arrays (the fast path) | {t_call * 1e6:.2f} µs |")
    w(f"| the compiled kernel called directly (numba dispatch + its allocation) | "
      f"{t_kern * 1e6:.2f} µs |")
    w(f"| `dtw_distance(a, b, 0)` (window: converted and checked in Python) | "
      f"{t_win * 1e6:.2f} µs |")
    w(f"| `dtw_distance([1.0], [2.0])` (lists: converted and checked) | {t_list * 1e6:.2f} µs |")
    w(f"| dtaidistance `distance_fast` | {t_dcall * 1e6:.2f} µs |")
    w("")

    rows = row_sweep()
    w("## Kernel choice: anti-diagonal (the distance kernel) vs the row sweep it replaced\n")
    w("Same helpers, same values; best of rounds, one thread. `w` = Sakoe–Chiba window.\n")
    w("| n × m | w | anti-diagonal | row sweep | row / anti-diagonal |")
    w("|---|---|---|---|---|")
    for n, m, win in [(4, 4, None), (8, 8, None), (30, 30, None), (100, 100, None),
                      (300, 300, None), (10, 3000, None), (1000, 1000, None),
                      (300, 300, 10), (300, 300, 60), (1000, 1000, 30)]:
        a, b = rng.normal(size=n), rng.normal(size=m)
        lo, hi = z._bounds(n, m, win)
        want = rows(b, a, *z._bounds(m, n, win)) if m > n else rows(a, b, lo, hi)
        ok_all &= bool(np.isclose(dtw_kernels.distance(a, b, lo, hi), want, rtol=1e-12))
        inner = max(20, int(2e6 // (n * m)))
        t_w, _ = best_of(lambda a=a, b=b, lo=lo, hi=hi: dtw_kernels.distance(a, b, lo, hi),
                         5, inner)
        if m > n:  # the row sweep's inner loop over the shorter series (its O(min) layout)
            blo, bhi = z._bounds(m, n, win)
            t_r, _ = best_of(lambda a=a, b=b, lo=blo, hi=bhi: rows(b, a, lo, hi), 5, inner)
        else:
            t_r, _ = best_of(lambda a=a, b=b, lo=lo, hi=hi: rows(a, b, lo, hi), 5, inner)
        w(f"| {n} × {m} | {win if win is not None else '-'} | {t_w * 1e6:.2f} µs | "
          f"{t_r * 1e6:.2f} µs | {t_r / t_w:.2f}× |")
    w("")

    # -- batch of 5376 (56 subjects x 24 trials x 4 joints), length 300 -------------------------
    npairs, n = 5376, 300
    robot = znorm_walk(rng, (npairs, n))
    subject = robot + 0.3 * znorm_walk(rng, (npairs, n))  # similar series, as in a trial
    z.dtw_batch(robot[:8], subject[:8])
    batch = z.dtw_batch(robot, subject)
    serial = np.array([z.dtw_distance(x, y) for x, y in zip(robot, subject, strict=True)])
    theirs = np.array([dtai.distance_fast(x, y, inner_dist="euclidean")
                       for x, y in zip(robot, subject, strict=True)])
    idx = rng.choice(npairs, 20, replace=False)
    refs = np.array([dtwpy.dtw(robot[k], subject[k], step_pattern=dtwpy.symmetric1,
                               distance_only=True).distance for k in idx])
    equal = bool(np.allclose(batch, serial, rtol=1e-12) and np.allclose(batch, theirs, rtol=1e-12)
                 and np.allclose(batch[idx], refs, rtol=1e-12))
    ok_all &= equal
    idle = wait_quiet(args.wait_quiet, want=0.9 * z.cores()) if args.wait_quiet else None
    load_then = os.getloadavg()[0]
    b_best, b_med, b_cpu = wall(lambda: z.dtw_batch(robot, subject), 9)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    one_best, one_med, one_cpu = wall(lambda: z.dtw_batch(robot, subject), 5)
    numba.set_num_threads(threads)
    s_best, s_med, s_cpu = wall(lambda: [z.dtw_distance(x, y) for x, y in zip(robot, subject,
                                                                     strict=True)], 5)
    d_best, d_med, d_cpu = wall(lambda: [dtai.distance_fast(x, y, inner_dist="euclidean")
                                  for x, y in zip(robot, subject, strict=True)], 5)
    ok_batch = b_best <= 0.2
    ok_serial = s_best <= 0.8 * d_best
    ok_targets &= ok_batch and ok_serial
    w(f"## Batch: {npairs} pairs of length {n} (56 subjects × 24 trials × 4 joints)\n")
    w("Pairs: robot = random walk, subject = robot + 0.3 × another walk (similar series, "
      "which favours dtaidistance's pruning).\n")
    w("CPU = process CPU time summed over threads (what the run costs when the cores are not "
      "shared with other work; the wall times depend on the machine's load).\n")
    w(f"When the batch timings started: load average (1 min) {load_then:.2f}"
      + (f", {idle:.1f} of {os.cpu_count()} cores idle over the second before "
         f"(waited up to {args.wait_quiet:.0f} s for idle cores)" if idle is not None else "")
      + ".\n")
    w("| method | best wall | median wall | best CPU | target |")
    w("|---|---|---|---|---|")
    w(f"| zeno `dtw_batch` ({numba.get_num_threads()} threads, {z.cores()} cores) | "
      f"{b_best:.3f} s | {b_med:.3f} s | {b_cpu:.3f} s | ≤ 0.2 s wall: {met(ok_batch)} |")
    w(f"| zeno `dtw_batch` on 1 thread (`numba.set_num_threads(1)`) | {one_best:.3f} s | "
      f"{one_med:.3f} s | {one_cpu:.3f} s | (one core's share) |")
    w(f"| zeno `dtw_distance` serial Python loop | {s_best:.3f} s | {s_med:.3f} s | "
      f"{s_cpu:.3f} s | ≤ 0.8 × dtaidistance loop: {s_best / d_best:.2f}×, {met(ok_serial)} |")
    w(f"| dtaidistance `distance_fast` serial Python loop | {d_best:.3f} s | {d_med:.3f} s | "
      f"{d_cpu:.3f} s | (peer) |")
    w(f"\nAll {npairs} values equal (batch = serial = dtaidistance, 20 checked against "
      f"dtw-python symmetric1): {'yes' if equal else 'NO'}.\n")

    # -- memory --------------------------------------------------------------------------------
    mem = {k: child(_CHILD_MEMORY, k)["delta_kib"] for k in ("distance", "path", "cost_matrix")}
    w("## Memory for n = m = 3000 (peak RSS growth of a fresh process during one call)\n")
    w("| call | measured peak growth | what it holds |")
    w("|---|---|---|")
    w(f"| `dtw_distance` | {mem['distance']} KiB | three float64 anti-diagonals of min(n, m) + 2: "
      f"{3 * 3002 * 8 / 1024:.0f} KiB |")
    w(f"| `dtw_path` | {mem['path'] / 1024:.1f} MiB | one n×m uint8 step matrix "
      f"({3000 * 3000 / 2**20:.1f} MiB) + two rows + the path; no n×m float64 |")
    w(f"| `dtw_cost_matrix` | {mem['cost_matrix'] / 1024:.1f} MiB | the one n×m float64 "
      f"matrix it returns ({3000 * 3000 * 8 / 2**20:.1f} MiB) |")
    w("")
    w(f"Values equal to the exact reference everywhere: {'yes' if ok_all else 'NO'}. "
      f"Issue 17 targets all met in this run: {'yes' if ok_targets else 'no'}. "
      f"Load average (1 min) at the end: {os.getloadavg()[0]:.2f}.")
    text = "\n".join(lines) + "\n"
    OUT.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(OUT, text)
    print(text)
    return 0 if ok_all else 1


if __name__ == "__main__":
    raise SystemExit(main())
