"""`zeno-session study`: the thesis validation study over sessions or long tables (SPEC §9)."""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import sys
from pathlib import Path

from zeno_session.atomic import check_writable
from zeno_session.cli.options import add_workers_options
from zeno_session.errors import InputError


def _loads(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of numbers: {text!r}") from None
    if not values or not all(v >= 0 and math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"loads must be finite numbers ≥ 0: {text!r}")
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"each load once, not {text!r}")
    if 0.0 not in values or len(values) < 2:
        raise argparse.ArgumentTypeError(f"give 0 (the baseline each load is tested against) "
                                         f"and at least one more load, not {text!r}")
    return values


def _alpha(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"alpha must lie strictly between 0 and 1: {text}")
    return value


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "study", help="the thesis validation study over sessions (SPEC §9)",
        description="The thesis' validation study (chapter 5): per gesture × hand × joint, "
                    "subjects × loads tables, IQR cleaning (QUARTILE.EXC positions, 1.5·IQR "
                    "fences), one-tailed Welch t-tests of each load > 0 lb, Holm column. "
                    "INPUT: session folders, folders of session folders, or long tables "
                    "(CSV/XLSX: subject,gesture,hand,weight_lb,joint,dtw).")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="session folder, sessions root, or long table CSV/XLSX")
    p.add_argument("-o", "--output", required=True, metavar="REPORT.xlsx",
                   help="the study workbook to write")
    p.add_argument("--json", action="store_true",
                   help="print the summary as one JSON document (SPEC §10) on stdout")
    p.add_argument("--alpha", type=_alpha, default=None, help="significance level (0.05)")
    p.add_argument("--csv", metavar="PATH", help="also write the summary as CSV")
    p.add_argument("--plots", metavar="DIR", help="also write box plots (PNG) into DIR")
    p.add_argument("--select-by-variance", action="store_true",
                   help="rebuild each weighted score (eq. 10) from the arm joints with the "
                        "largest variance of the ROBOT's joint angles per gesture × hand, read "
                        "from the session folders (thesis §6.1.2/§6.2; never by the DTW "
                        "values; a long table cannot give it; see docs/study.md)")
    p.add_argument("--keep-joints", type=int, default=2, choices=(1, 2, 3, 4),
                   help="joints kept by --select-by-variance (2, as the thesis' beta+theta)")
    p.add_argument("--loads", type=_loads, metavar="LB,LB,...",
                   help="the known loads, e.g. 0,5,10,15; rows at other loads are skipped")
    p.add_argument("--preset", choices=("thesis",),
                   help="thesis: its IQR rule, one-tailed test of eq. (17) at alpha 0.05 "
                        "decided by t > 1.645, beta+theta weighted scores; what it leaves "
                        "open is named in the output")
    add_workers_options(p, workers_help="read the session folders in parallel on N local Dask "
                                         "worker processes (same results as the serial read; "
                                         "docs/batch.md)",
                        scheduler_help="read them on an existing Dask scheduler's workers "
                                       "instead")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from zeno_session.atomic import check_outputs, output_set
    from zeno_session.study import run_study, summary_text, write_csv, write_plots, write_xlsx

    out = Path(args.output)
    if out.suffix.lower() != ".xlsx" and not out.is_dir():
        raise InputError(out, "the report name must end in .xlsx")
    files = [Path(p) for p in args.inputs if not Path(p).is_dir()]
    folders = [Path(p) for p in args.inputs if Path(p).is_dir()]
    check_outputs([("-o", out), ("--csv", args.csv)], files, folders=folders)
    if args.plots:
        check_writable(args.plots, folder=True)
    preset = None
    critical_t = None
    if args.preset == "thesis":
        from zeno_session.preset import THESIS_CRITICAL_T, check_stated, thesis_study

        preset = thesis_study(0.05)
        check_stated("--alpha", 0.05 if args.alpha is None else args.alpha, 0.05,
                     preset.stated["alpha"][1])
        check_stated("--select-by-variance", args.select_by_variance, False,
                     "§4.2.2: the weighted score is over beta and theta; the variance "
                     "selection is its future work, §6.2")
        critical_t = THESIS_CRITICAL_T
    alpha = 0.05 if args.alpha is None else args.alpha
    with contextlib.ExitStack() as stack:
        mapper = None
        if args.workers or args.scheduler:
            from zeno_session.batch import dask_client, map_in_order

            client, _ = stack.enter_context(dask_client(args.workers, args.scheduler))
            mapper = functools.partial(map_in_order, client)
        result = run_study(args.inputs, alpha=alpha, select_by_variance=args.select_by_variance,
                           keep_joints=args.keep_joints, loads=args.loads,
                           critical_t=critical_t, mapper=mapper)
    with output_set():  # the workbook, the CSV and the plots land together, or none of them
        write_xlsx(result, args.output)
        if args.csv:
            write_csv(result, args.csv)
        plots = write_plots(result, args.plots) if args.plots else []
    if args.json:
        from zeno_session.study.report import json_text

        outputs = {"xlsx": args.output, "csv": args.csv, "plots": [str(p) for p in plots]}
        extra = {"preset": preset.to_dict()} if preset is not None else {}
        sys.stdout.write(json_text(result, outputs=outputs, **extra) + "\n")
    else:
        print(summary_text(result))
        if preset is not None:
            print(preset.text())
        print(f"wrote {args.output}" + (f", {args.csv}" if args.csv else "")
              + (f", {len(plots)} plot(s) in {args.plots}" if args.plots else ""))
    return 0
