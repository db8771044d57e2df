"""`zeno-session batch angles ROOT -o OUTDIR`: `angles` on every recording under ROOT (SPEC §12).

The work runs on Dask (`zeno_session.batch`); this module parses the options, draws the
progress bar on stderr and turns the report into the exit status: 0 nothing failed, 1 some
items failed (each listed with its one-line error), 2 bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, TextIO

from zeno_session.cli.options import add_processing_options, add_workers_options


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from zeno_session.batch import BATCH_FORMATS

    p = sub.add_parser(
        "batch", help="run a command over every recording under a folder, on Dask (SPEC §12)",
        description="Batch processing on Dask: a local cluster of worker processes, or an "
                    "existing Dask scheduler (see docs/batch.md).")
    tasks = p.add_subparsers(dest="task", metavar="TASK", parser_class=type(p))
    a = tasks.add_parser(
        "angles", help="`angles` on every skeleton file and video under ROOT",
        description="Every skeleton file and video under ROOT (recognised by content) -> "
                    "OUTDIR/<same path>.csv + .meta.json, and OUTDIR/batch.json. Re-running "
                    "skips items already made from the same bytes and settings.")
    a.add_argument("root", metavar="ROOT", help="folder of recordings (searched recursively)")
    a.add_argument("-o", "--output", required=True, metavar="OUTDIR",
                   help="folder for the angle CSVs and batch.json")
    add_workers_options(a, workers_help="local worker processes, one thread each (default: the "
                                         "cores)",
                        scheduler_help="an existing Dask scheduler, e.g. tcp://host:8786 (its "
                                       "workers need zeno-session installed)")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    add_processing_options(a, BATCH_FORMATS)
    a.set_defaults(func=run)
    tasks.required = True
    return p


class ProgressBar:
    """done / failed / remaining, rate and ETA on one line: redrawn in place on a terminal,
    else a line at most every `every_s` seconds (and the last one)."""

    def __init__(self, stream: TextIO, *, tty: bool | None = None, every_s: float = 10.0):
        self.stream = stream
        self.tty = stream.isatty() if tty is None else tty
        self.every_s = every_s
        self.t0 = time.perf_counter()
        self._last = -1e9
        self._width = 0

    def line(self, report: Any) -> str:
        finished = report.total - report.remaining
        elapsed = max(time.perf_counter() - self.t0, 1e-9)
        rate = finished / elapsed
        eta = f"{report.remaining / rate:.0f} s" if rate > 0 and report.remaining else "-"
        skipped = f", {len(report.skipped)} skipped" if report.skipped else ""
        return (f"batch: {finished}/{report.total} | {len(report.done)} done{skipped}, "
                f"{len(report.failed)} failed, {report.remaining} left | {rate:.2f} items/s | "
                f"ETA {eta}")

    def __call__(self, report: Any) -> None:
        now = time.perf_counter()
        text = self.line(report)
        if self.tty:
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
        elif now - self._last >= self.every_s or not report.remaining:
            self.stream.write(text + "\n")
            self._last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from zeno_session.batch import REPORT_NAME, AngleSettings, run_batch

    settings = AngleSettings(format=args.format, side=args.side, rate_hz=args.rate,
                             smooth=args.smooth, max_gap_s=args.max_gap)
    bar = None if args.quiet else ProgressBar(sys.stderr)
    try:
        report = run_batch(args.root, args.output, settings, workers=args.workers,
                           scheduler=args.scheduler, progress=bar)
    finally:
        if bar is not None:
            bar.close()
    for w in sorted(report.warnings):
        print(f"warning: {w}", file=sys.stderr)
    for f in sorted(report.failed, key=lambda f: f["source"]):
        print(f"failed: {f['error']}", file=sys.stderr)
    print(f"batch: {report.total} item(s): {len(report.done)} done, {len(report.skipped)} "
          f"skipped (up to date), {len(report.failed)} failed; {len(report.ignored)} file(s) "
          f"ignored (not recordings); {report.workers} worker(s), {report.elapsed_s:.1f} s; "
          f"{Path(args.output) / REPORT_NAME}", file=sys.stderr)
    return 1 if report.failed else 0
