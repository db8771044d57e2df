"""Benchmark: thesis DTW (`zeno_session.dtw`) side by side with dtaidistance's C code.

Run: /work/venv/bin/python benchmarks/bench_dtw.py  → writes benchmarks/results/dtw.md

Like for like: dtaidistance `distance_fast(..., inner_dist="euclidean")` computes the same
thesis value (sum of |a_i - b_j| along the optimal path; its default is sqrt of the sum of
squares, a different number). Every value is checked against an exact reference
(dtw-python `step_pattern=symmetric1`, a full-matrix R port) before anything is timed.
JIT compile time is excluded from the timings (kernels are warmed up) and reported apart,
measured in a fresh process with an empty numba cache.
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


def best_of(fn, repeats: int, inner: int) -> float:
    """Best wall time per call over `repeats` rounds of `inner` calls (seconds)."""
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(inner):
            fn()
        best = min(best, (time.perf_counter() - t) / inner)
    return best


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


_CHILD_COMPILE = r"""
import json, time, numpy as np
t0 = time.perf_counter()
from zeno_session import dtw
a, b = np.random.default_rng(0).normal(size=(2, 50))
times = {}
for name, fn in [("dtw_distance", lambda: dtw.dtw_distance(a, b)),
                 ("dtw_path", lambda: dtw.dtw_path(a, b)),
                 ("dtw_batch", lambda: dtw.dtw_batch(a[None], b[None])),
                 ("dtw_distance 2-D", lambda: dtw.dtw_distance(np.c_[a, b], np.c_[b, a]))]:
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


def child(code: str, *args: str, env: dict | None = None) -> dict:
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                         check=True, env={**os.environ, **(env or {})})
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    import dtaidistance
    import dtw as dtwpy
    import numba
    from dtaidistance import dtw as dtai

    from zeno_session import dtw as z
    from zeno_session.atomic import atomic_write_text

    rng = np.random.default_rng(2015)
    lines: list[str] = []
    w = lines.append
    w("# DTW benchmark (thesis definition: sum of |a_i - b_j| along the optimal path)\n")
    w(f"Machine: {platform.processor() or platform.machine()}, {z.cores()} cores usable, "
      f"Python {platform.python_version()}, numba {numba.__version__}, dtaidistance "
      f"{dtaidistance.__version__} (C extension), dtw-python {dtwpy.__version__}. "
      f"Load average at start: {os.getloadavg()[0]:.2f}.\n")
    w("Series: z-normalised Gaussian random walks. dtaidistance runs "
      "`distance_fast(a, b, inner_dist=\"euclidean\")` (its default `use_pruning=True`, "
      "PrunedDTW, exact); 'no pruning' is `use_pruning=False`. Times are the best of several "
      "rounds, after warm-up.\n")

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
    w("")

    # -- univariate lengths -------------------------------------------------------------------
    w("## Univariate, one pair per call\n")
    w("| n = m | zeno dtw_distance | dtaidistance C (pruning) | dtaidistance C (no pruning) "
      "| speed-up vs dtaidistance | zeno dtw_path | path / distance | values equal |")
    w("|---|---|---|---|---|---|---|---|")
    ok_all = True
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
        t_z = best_of(lambda a=a, b=b: z.dtw_distance(a, b), 5, inner)
        t_d = best_of(lambda a=a, b=b: dtai.distance_fast(a, b, inner_dist="euclidean"), 5, inner)
        t_dn = best_of(lambda a=a, b=b: dtai.distance_fast(a, b, inner_dist="euclidean",
                                                           use_pruning=False), 5, inner)
        t_p = best_of(lambda a=a, b=b: z.dtw_path(a, b), 5, inner)
        w(f"| {n} | {t_z * 1e3:.3f} ms | {t_d * 1e3:.3f} ms | {t_dn * 1e3:.3f} ms | "
          f"{t_d / t_z:.2f}× | {t_p * 1e3:.3f} ms | {t_p / t_z:.2f}× | "
          f"{'yes' if equal else 'NO'} (ref {ref:.6f}) |")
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
    b_best, b_med, b_cpu = wall(lambda: z.dtw_batch(robot, subject), 7)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    one_best, one_med, one_cpu = wall(lambda: z.dtw_batch(robot, subject), 5)
    numba.set_num_threads(threads)
    s_best, s_med, s_cpu = wall(lambda: [z.dtw_distance(x, y) for x, y in zip(robot, subject,
                                                                     strict=True)], 3)
    d_best, d_med, d_cpu = wall(lambda: [dtai.distance_fast(x, y, inner_dist="euclidean")
                                  for x, y in zip(robot, subject, strict=True)], 3)
    w(f"## Batch: {npairs} pairs of length {n} (56 subjects × 24 trials × 4 joints)\n")
    w("Pairs: robot = random walk, subject = robot + 0.3 × another walk (similar series, "
      "which favours dtaidistance's pruning).\n")
    w("CPU = process CPU time summed over threads (what the run costs when the cores are not "
      "shared with other work; the wall times depend on the machine's load).\n")
    w("| method | best wall | median wall | best CPU | target |")
    w("|---|---|---|---|---|")
    w(f"| zeno `dtw_batch` ({z.cores()} cores, 8 pairs per SIMD block) | {b_best:.3f} s | "
      f"{b_med:.3f} s | {b_cpu:.3f} s | < 0.4 s wall |")
    w(f"| zeno `dtw_batch` on 1 thread (`numba.set_num_threads(1)`) | {one_best:.3f} s | "
      f"{one_med:.3f} s | {one_cpu:.3f} s | (one core's share) |")
    w(f"| zeno `dtw_distance` serial Python loop | {s_best:.3f} s | {s_med:.3f} s | "
      f"{s_cpu:.3f} s | ≤ dtaidistance loop |")
    w(f"| dtaidistance `distance_fast` serial Python loop | {d_best:.3f} s | {d_med:.3f} s | "
      f"{d_cpu:.3f} s | (peer) |")
    w(f"\nAll {npairs} values equal (batch = serial = dtaidistance, 20 checked against "
      f"dtw-python symmetric1): {'yes' if equal else 'NO'}.\n")

    # -- memory --------------------------------------------------------------------------------
    mem = {k: child(_CHILD_MEMORY, k)["delta_kib"] for k in ("distance", "path", "cost_matrix")}
    w("## Memory for n = m = 3000 (peak RSS growth of a fresh process during one call)\n")
    w("| call | measured peak growth | what it holds |")
    w("|---|---|---|")
    w(f"| `dtw_distance` | {mem['distance']} KiB | two float64 rows of min(n, m) + 1: "
      f"{2 * 3001 * 8 / 1024:.0f} KiB |")
    w(f"| `dtw_path` | {mem['path'] / 1024:.1f} MiB | one n×m uint8 step matrix "
      f"({3000 * 3000 / 2**20:.1f} MiB) + two rows + the path; no n×m float64 |")
    w(f"| `dtw_cost_matrix` | {mem['cost_matrix'] / 1024:.1f} MiB | the one n×m float64 "
      f"matrix it returns ({3000 * 3000 * 8 / 2**20:.1f} MiB) |")
    w("")
    w(f"Values equal to the exact reference everywhere: {'yes' if ok_all else 'NO'}.")
    text = "\n".join(lines) + "\n"
    OUT.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(OUT, text)
    print(text)
    return 0 if ok_all else 1


if __name__ == "__main__":
    raise SystemExit(main())
