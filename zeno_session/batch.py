"""Batch processing on Dask (SPEC §12): `angles` over every recording under a folder.

The driver (`run_batch`) scans ROOT, decides which files are items (content detection, as
`angles` does), sends one task per item to a Dask cluster — a `LocalCluster` of single-thread
worker processes, or an existing scheduler — and records each outcome in `batch.json` as
results arrive. The task (`run_item`) runs on a worker: it hashes the source, skips an item
whose output was made from the same bytes and settings, else runs the same
`angles_from_source` the `angles` command runs and writes the CSV and its `.meta.json`
atomically. A video is one item (one MediaPipe child, one landmarker, never split).

`dask_client` and `map_in_order` are the same engine for other fan-outs (`study --workers`).
Dask and the capture modules are imported when used, not with this module.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from zeno_session.errors import InputError

#: the report the driver writes in OUTDIR (not an item output: those end in .csv/.meta.json)
REPORT_NAME = "batch.json"
#: seconds between two rewrites of batch.json while a batch runs (always written at the end)
REPORT_EVERY_S = 1.0
#: how long connecting to an existing scheduler may take
CONNECT_TIMEOUT_S = 20.0
#: formats a batch item can be read as (a camera is not a file)
BATCH_FORMATS = ("auto", "kinect2", "msrc12", "msr3d", "utkinect", "generic", "video")

#: the thread-pool sizes a batch worker caps at its share of the cores (threads_per_worker):
#: BLAS/OpenMP/numba in numpy and the kernels, OpenCV's parallel_for pool (the colour
#: conversion) and its FFmpeg decoder threads, in the worker and in each video's MediaPipe
#: child. MediaPipe's own inference already runs on one thread (its default); the two
#: threads of its graph executor (one per online CPU, no setting in the Tasks API) take turns
#: on one frame at a time. `angles` alone sets none of these.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMBA_NUM_THREADS",
                    "OPENCV_FOR_THREADS_NUM", "OPENCV_FFMPEG_THREADS")
#: heavy modules each worker process imports once (counted so a test can prove "once")
_WORKER_STATE: dict[str, Any] = {"imports": 0}


@dataclass(frozen=True)
class AngleSettings:
    """The `angles` options applied to every item; recorded in each output's meta."""

    format: str = "auto"
    side: str = "both"
    rate_hz: float | None = 30.0
    smooth: str = "none"
    max_gap_s: float = 0.3

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Item:
    """One recording to process: `source` relative to ROOT, absolute `path` and `output`."""

    source: str
    path: str
    output: str


@dataclass(frozen=True)
class ItemResult:
    """What a worker did with an item: status done | skipped | failed (with its error)."""

    source: str
    status: str
    error: str | None = None
    seconds: float = 0.0
    worker_pid: int = 0
    worker_imports: int = 0
    warnings: tuple[str, ...] = ()


@dataclass
class BatchReport:
    """`batch.json`: sources relative to ROOT, sorted; elapsed wall time of this run."""

    done: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[dict[str, str]] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    workers: int = 0
    scheduler: str = ""
    elapsed_s: float = 0.0
    total: int = 0
    results: list[ItemResult] = field(default_factory=list)

    def add(self, result: ItemResult) -> None:
        self.results.append(result)
        self.warnings.extend(result.warnings)
        if result.status == "done":
            self.done.append(result.source)
        elif result.status == "skipped":
            self.skipped.append(result.source)
        else:
            self.failed.append({"source": result.source, "error": result.error or "failed"})

    @property
    def remaining(self) -> int:
        return self.total - len(self.done) - len(self.skipped) - len(self.failed)

    def to_json(self) -> dict[str, Any]:
        return {"done": sorted(self.done), "skipped": sorted(self.skipped),
                "failed": sorted(self.failed, key=lambda f: f["source"]),
                "ignored": sorted(self.ignored), "warnings": sorted(self.warnings),
                "workers": self.workers,
                "scheduler": self.scheduler, "elapsed_s": round(self.elapsed_s, 3),
                "remaining": self.remaining}


Progress = Callable[[BatchReport], Any]


# -- scanning (driver) ---------------------------------------------------------------------------
def output_for(outdir: Path, rel: Path) -> Path:
    """OUTDIR/<rel with its suffix replaced by .csv>."""
    return outdir / rel.with_suffix(".csv")


def scan(root: str | os.PathLike[str], outdir: str | os.PathLike[str]
         ) -> tuple[list[Item], list[str], list[ItemResult]]:
    """(items, ignored sources, failed results) under `root`, sorted by relative path.

    A file is an item when content detection recognises it (a skeleton format or a video);
    one it does not recognise (README, image, an angle CSV) is ignored; one that cannot be
    read, or whose output would be another item's output or a file of ROOT, fails. Hidden
    files and folders, and `outdir` when it lies inside `root`, are not scanned.
    """
    from zeno_session.capture.readers import detect_format

    root_p, out_p = Path(root).resolve(), Path(outdir).resolve()
    files: list[Path] = []
    for dirpath, dirs, names in os.walk(root_p):
        here = Path(dirpath)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and (here / d).resolve() != out_p)
        files.extend(here / n for n in sorted(names) if not n.startswith("."))
    inputs = {_identity(f) for f in files}
    items: list[Item] = []
    ignored: list[str] = []
    failed: list[ItemResult] = []
    claimed: dict[Path, str] = {}
    for f in files:
        rel = f.relative_to(root_p)
        source = rel.as_posix()
        try:
            with open(f, "rb") as fh:
                fh.read(1)
        except OSError as exc:
            failed.append(ItemResult(source, "failed", f"{source}: cannot read: "
                                                       f"{exc.strerror or exc}"))
            continue
        try:
            detect_format(f)
        except InputError:
            ignored.append(source)
            continue
        out = output_for(out_p, rel)
        clash = _output_clash(out, inputs, claimed)
        if clash:
            failed.append(ItemResult(source, "failed", f"{source}: {clash}"))
            continue
        claimed[out] = source
        items.append(Item(source, str(f), str(out)))
    return items, ignored, failed


def _identity(path: Path) -> tuple[str, tuple[int, int] | None]:
    try:
        st = os.stat(path)
        return os.path.realpath(path), (st.st_dev, st.st_ino)
    except OSError:
        return os.path.realpath(path), None


def _output_clash(out: Path, inputs: set[Any], claimed: dict[Path, str]) -> str | None:
    """Why `out` (or its sidecar) must not be written, or None."""
    from zeno_session.capture.readers import meta_path

    for target in (out, meta_path(out)):
        if target in claimed:
            return (f"its output {target.name} is also the output of {claimed[target]} "
                    "(same name, another suffix); rename one")
        ident = _identity(target)
        if any(ident[0] == p or (ident[1] is not None and ident[1] == i) for p, i in inputs):
            return f"its output {target} is a file under ROOT; the batch never overwrites an input"
    return None


# -- the task (worker) ---------------------------------------------------------------------------
def _engine() -> dict[str, Any]:
    """The heavy modules a task needs, imported once per worker process."""
    if "angles_from_source" not in _WORKER_STATE:
        from zeno_session.atomic import output_set
        from zeno_session.capture import (
            angles_from_source,
            drop_untracked_arms,
            untracked_arm_warning,
        )
        from zeno_session.trajectory import write_angles_csv

        _WORKER_STATE.update(angles_from_source=angles_from_source, output_set=output_set,
                             write_angles_csv=write_angles_csv,
                             drop_untracked_arms=drop_untracked_arms,
                             untracked_arm_warning=untracked_arm_warning)
        _WORKER_STATE["engine"] = engine_versions()
        _WORKER_STATE["imports"] += 1
    return _WORKER_STATE


def engine_versions() -> dict[str, str | None]:
    """The versions that make the numbers (a new pose model is a new mediapipe): an output
    made by other versions is redone, not skipped."""
    from importlib.metadata import PackageNotFoundError, version

    from zeno_session import __version__

    try:
        mediapipe = version("mediapipe")
    except PackageNotFoundError:
        mediapipe = None
    return {"zeno_session": __version__, "mediapipe": mediapipe}


def file_sha256(path: str | os.PathLike[str]) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def batch_meta(output: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The `batch` record of an output's sidecar (source hash and settings), or None."""
    from zeno_session.capture.readers import meta_path

    out = Path(output)
    if not out.is_file():
        return None
    try:
        doc = json.loads(meta_path(out).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    rec = doc.get("batch") if isinstance(doc, dict) else None
    return rec if isinstance(rec, dict) else None


def run_item(item: Item, settings: AngleSettings) -> ItemResult:
    """Process one item on a worker (never raises for bad input: the error is the result)."""
    t0 = time.perf_counter()
    state = _engine()
    pid = os.getpid()

    def result(status: str, error: str | None = None) -> ItemResult:
        return ItemResult(item.source, status, error, time.perf_counter() - t0, pid,
                          state["imports"])

    try:
        digest = file_sha256(item.path)
        record = {"source": item.source, "source_sha256": digest,
                  "settings": settings.to_json(), "engine": state["engine"]}
        previous = batch_meta(item.output)
        if previous is not None and all(previous.get(k) == record[k]
                                        for k in ("source_sha256", "settings", "engine")):
            return result("skipped")
        _, traj = state["angles_from_source"](
            item.path, settings.format, side=settings.side, rate_hz=settings.rate_hz,
            smooth=settings.smooth, max_gap_s=settings.max_gap_s)
        traj, untracked = state["drop_untracked_arms"](traj)  # as `angles` does
        warnings = tuple(f"{item.source}: {state['untracked_arm_warning'](a)}" for a in untracked)
        with state["output_set"]():  # the CSV and its sidecar land together or not at all
            state["write_angles_csv"](traj.with_meta(batch=record), item.output)
    except InputError as exc:
        where = item.source if exc.source in (item.path, str(Path(item.path))) else exc.source
        return result("failed", f"{where}: {exc.message}")
    except OSError as exc:
        return result("failed", f"{exc.filename or item.source}: {exc.strerror or exc}")
    except Exception as exc:  # a bug or a dying MediaPipe child: this item fails, not the batch
        return result("failed", f"{item.source}: {type(exc).__name__}: {exc}")
    return dataclasses.replace(result("done"), warnings=warnings)


# -- the cluster ---------------------------------------------------------------------------------
def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """One worker's share of the cores: cores // workers, at least 1."""
    return max(1, (cores or default_workers()) // max(1, workers))


def thread_env(threads: int, environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """THREAD_VARIABLES set to at most `threads` (a smaller value already in `environ` is
    kept), for a worker and the processes it starts (the MediaPipe child of each video)."""
    environ = os.environ if environ is None else environ
    env = {}
    for name in THREAD_VARIABLES:
        try:
            given = int(environ.get(name, ""))
        except ValueError:
            given = 0
        env[name] = str(given if 1 <= given <= threads else threads)
    return env


def cap_threads(threads: int) -> None:
    """Cap this worker process at `threads`: the variables for the libraries it loads from
    now on and for its child processes; OpenCV's pool at once if it is already loaded."""
    os.environ.update(thread_env(threads))
    cv2 = sys.modules.get("cv2")
    if cv2 is not None and hasattr(cv2, "setNumThreads"):
        cv2.setNumThreads(min(threads, cv2.getNumThreads()))


def workers_by_host(client: Any) -> dict[str, int]:
    """How many workers of the cluster share each host (their threads share its cores)."""
    from zeno_session.batch_plugin import host_of

    counts: dict[str, int] = {}
    for address in client.scheduler_info(n_workers=-1).get("workers", {}):
        host = host_of(address)
        counts[host] = counts.get(host, 0) + 1
    return counts


def prepare_worker(workers_on_host: int) -> None:
    """What a batch worker does when it joins: cap its threads at its share of the host's
    cores, then import the engine (once per worker process, not once per item)."""
    cap_threads(threads_per_worker(workers_on_host))
    _engine()


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None
                ) -> Iterator[tuple[Any, str]]:
    """(Client, scheduler label): a LocalCluster of `workers` single-thread processes on
    127.0.0.1, or a connection to the existing `scheduler`; always closed on exit."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(scheduler, f"cannot connect to the Dask scheduler: {exc}") from None
        try:
            yield client, scheduler
        finally:
            client.close()
        return
    n = workers or default_workers()
    if n < 1:
        raise ValueError("workers must be >= 1")
    # one thread per process: MediaPipe is not shared between threads; the libraries' own
    # pools capped at the worker's share of the cores from the start (see THREAD_VARIABLES);
    # the dashboard on any free port (its default 8787 may be taken by another batch)
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      env=thread_env(threads_per_worker(n)),
                      dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client, "local"


def worker_count(client: Any) -> int:
    return len(client.scheduler_info(n_workers=-1).get("workers", {}))


def map_in_order(client: Any, func: Callable[..., Any], items: Sequence[Any],
                 *args: Any) -> list[Any]:
    """`[func(x, *args) for x in items]` on the cluster, results in the order of `items`;
    an exception of a task is raised here, as the serial loop would raise it."""
    if not items:
        return []
    futures = client.map(func, list(items), *[[a] * len(items) for a in args], pure=False)
    return list(client.gather(futures))


# -- the driver ----------------------------------------------------------------------------------
def check_dirs(root: str | os.PathLike[str], outdir: str | os.PathLike[str]) -> None:
    """InputError (exit 2) unless ROOT is a folder and OUTDIR a writable folder not ROOT."""
    from zeno_session.atomic import check_writable

    root_p, out_p = Path(root), Path(outdir)
    if not root_p.is_dir():
        raise InputError(root_p, "no such folder" if not root_p.exists() else
                         "is a file, not a folder of recordings")
    if out_p.exists() and out_p.resolve() == root_p.resolve():
        raise InputError(out_p, "-o is ROOT itself; the outputs would sit among (and could "
                                "overwrite) the inputs: give another folder")
    check_writable(out_p, folder=True)


def run_batch(root: str | os.PathLike[str], outdir: str | os.PathLike[str],
              settings: AngleSettings | None = None, *, workers: int | None = None,
              scheduler: str | None = None, client: Any = None,
              progress: Progress | None = None) -> BatchReport:
    """Run `angles` on every item under `root` into `outdir`; `batch.json` kept up to date.

    Uses `client` when given, else starts (and closes) a cluster through `dask_client`.
    """
    from zeno_session.atomic import atomic_write_json

    settings = settings or AngleSettings()
    if settings.format not in BATCH_FORMATS:
        raise InputError(settings.format, f"--format must be one of {', '.join(BATCH_FORMATS)}")
    check_dirs(root, outdir)
    t0 = time.perf_counter()
    out_p = Path(outdir)
    items, ignored, failed = scan(root, out_p)  # reads only: nothing written before the cluster
    report = BatchReport(ignored=ignored, total=len(items) + len(failed))
    for r in failed:
        report.add(r)
    report_path = out_p / REPORT_NAME
    last_write = 0.0

    def write(force: bool = False) -> None:
        nonlocal last_write
        now = time.perf_counter()
        report.elapsed_s = now - t0
        if force or now - last_write >= REPORT_EVERY_S:
            atomic_write_json(report_path, report.to_json())
            last_write = now

    with contextlib.ExitStack() as stack:
        if client is None:  # a scheduler that does not answer: exit 2, OUTDIR untouched
            client, label = stack.enter_context(dask_client(workers, scheduler))
        else:
            label = scheduler or client.scheduler.address
        report.scheduler = str(label)
        report.workers = worker_count(client)
        out_p.mkdir(parents=True, exist_ok=True)
        for item in items:
            _remove_stale_temporaries(Path(item.output))
        stack.callback(write, True)  # batch.json as it stands however the run ends (Ctrl-C)
        write(force=True)
        if progress:
            progress(report)
        if items:
            from distributed import as_completed

            from zeno_session.batch_plugin import WorkerSetup

            with contextlib.suppress(Exception):  # an old scheduler without plugins: lazy then
                client.register_plugin(WorkerSetup(prepare_worker, workers_by_host(client)))
            futures = client.map(run_item, items, [settings] * len(items), pure=False)
            by_key = {f.key: it for f, it in zip(futures, items, strict=True)}
            try:
                for future in as_completed(futures):
                    report.add(_outcome(future, by_key[future.key]))
                    write()
                    if progress:
                        progress(report)
            finally:
                for f in futures:
                    f.cancel()
    return report


def _outcome(future: Any, item: Item) -> ItemResult:
    """The task's ItemResult, or a failed one when the task itself died (a killed worker)."""
    if future.status == "finished":
        return future.result()
    exc = future.exception()
    return ItemResult(item.source, "failed", f"{item.source}: not run to its end on a worker "
                                             f"({type(exc).__name__}: {exc}); a worker that "
                                             "died, or one without zeno-session installed")


def _remove_stale_temporaries(output: Path) -> None:
    """Temporary files a killed batch left beside `output` (atomic writes never landed)."""
    from zeno_session.capture.readers import meta_path

    for target in (output, meta_path(output)):
        if target.parent.is_dir():
            for tmp in target.parent.glob(f".{target.name}.*.tmp"):
                with contextlib.suppress(OSError):
                    tmp.unlink()
