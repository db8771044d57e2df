"""`zeno-session rollout`: roll a DMP model out to a SPEC §3 angle CSV (SPEC §4)."""

from __future__ import annotations

import argparse
import math


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("rollout", help="roll a DMP model out to an angle CSV (SPEC §4)",
                       description="Roll a DMP model out (re-timed, re-targeted, re-scaled) and "
                                   "write the SPEC §3 angle CSV; prints when it settled.")
    p.add_argument("model", metavar="MODEL.json", help="model written by `zeno-session fit`")
    p.add_argument("-o", "--output", metavar="OUT.csv", required=True, help="angle CSV to write")
    p.add_argument("--tau", default="1", help="time-scale factor (1 = as demonstrated, 2 = twice "
                                              "as slow)")
    p.add_argument("--amplitude", action="append", default=[], metavar="A|J=A",
                   help="weight scaling: a factor for all joints, or J=FACTOR (repeatable)")
    p.add_argument("--range-scale", action="append", default=[], metavar="J=R",
                   help="per-joint amplitude as a range: joint J's motion scaled about its "
                        "start by R, its end moving with it (repeatable; docs/dmp.md)")
    p.add_argument("--goal", action="append", default=[], metavar="J=DEG",
                   help="goal of joint J in degrees (repeatable)")
    p.add_argument("--start", action="append", default=[], metavar="J=DEG",
                   help="start of joint J in degrees (repeatable)")
    p.add_argument("--goal-change", default=None, metavar="T:J=DEG,...",
                   help="at T seconds into the rollout switch the goals of the named joints")
    p.add_argument("--dt", default=None, help="output step in seconds (default: the "
                                              "demonstration's step times tau)")
    p.add_argument("--settle-tol", default="0.1", help="settled when every joint is within "
                                                       "this many degrees (default 0.1)")
    p.add_argument("--max-time-factor", default="3", help="cap the run at this many times tau "
                                                          "x demonstration duration (default 3)")
    p.set_defaults(func=run)
    return p


def _joint(option: str, name: str, columns: tuple[str, ...]) -> str:
    """A full column name, or a bare joint (alpha) when the model has one arm."""
    from zeno_session.errors import InputError

    if name in columns:
        return name
    matches = [c for c in columns if c.split("_", 1)[-1] == name]
    if len(matches) == 1:
        return matches[0]
    raise InputError(option, f"the model has no joint {name!r} (joints: {', '.join(columns)})")


def _assignments(option: str, items: list[str], columns: tuple[str, ...]) -> dict[str, float]:
    """Parse J=VALUE items (each may hold several, comma separated)."""
    from zeno_session.errors import InputError

    out: dict[str, float] = {}
    for item in items:
        for part in item.split(","):
            name, sep, val = part.partition("=")
            if not sep or not name.strip():
                raise InputError(option, f"expected J=DEG, got {part!r}")
            try:
                num = float(val)
            except ValueError:
                raise InputError(option, f"not a number in {part!r}") from None
            if not math.isfinite(num):
                raise InputError(option, f"not a finite number in {part!r}")
            out[_joint(option, name.strip(), columns)] = num
    return out


#: DMP.rollout's parameter (`ParameterError.param`) -> the option that sets it
_OPTIONS = {"tau": "--tau", "dt": "--dt", "start": "--start", "goal": "--goal",
            "goal_change": "--goal-change", "amplitude": "--amplitude",
            "range_scale": "--range-scale",
            "settle_tol_deg": "--settle-tol", "max_time_factor": "--max-time-factor"}


def run(args: argparse.Namespace) -> int:
    from zeno_session.atomic import check_outputs
    from zeno_session.capture.readers import meta_path
    from zeno_session.cli.fit import number
    from zeno_session.dmp import DMP, ParameterError
    from zeno_session.errors import InputError
    from zeno_session.trajectory import COLUMNS, write_angles_csv

    tau = number("--tau", args.tau)
    dt = number("--dt", args.dt)
    mtf = number("--max-time-factor", args.max_time_factor)
    try:
        tol = float(args.settle_tol)
    except ValueError:
        raise InputError("--settle-tol", f"not a number: {args.settle_tol!r}") from None
    if not (math.isfinite(tol) and tol >= 0):
        raise InputError("--settle-tol", f"must be >= 0, not {args.settle_tol!r}")
    if mtf < 1:
        raise InputError("--max-time-factor", f"must be at least 1, not {args.max_time_factor!r}")
    check_outputs([("-o", args.output), ("-o", meta_path(args.output))], [args.model])
    model = DMP.load(args.model)
    cols = model.columns
    bad = [c for c in cols if c not in COLUMNS]
    if bad:
        raise InputError(args.model, f"joints {', '.join(bad)} are not SPEC §3 angle columns")
    amplitude: float | dict[str, float] = 1.0
    per_joint = [a for a in args.amplitude if "=" in a]
    for a in args.amplitude:
        if "=" not in a:
            try:
                amplitude = float(a)
            except ValueError:
                raise InputError("--amplitude", f"not a number: {a!r}") from None
            if not math.isfinite(amplitude):
                raise InputError("--amplitude", f"not a finite number: {a!r}")
    if per_joint:
        base = amplitude if isinstance(amplitude, float) else 1.0
        amplitude = {c: base for c in cols} | _assignments("--amplitude", per_joint, cols)
    goal = _assignments("--goal", args.goal, cols) or None
    scale = _assignments("--range-scale", args.range_scale, cols) or None
    start = _assignments("--start", args.start, cols) or None
    change = None
    if args.goal_change:
        when, sep, rest = args.goal_change.partition(":")
        if not sep:
            raise InputError("--goal-change", f"expected T:J=DEG,..., got {args.goal_change!r}")
        try:
            t_c = float(when)
        except ValueError:
            raise InputError("--goal-change", f"not a time in seconds: {when!r}") from None
        if not (math.isfinite(t_c) and t_c >= 0):
            raise InputError("--goal-change", f"time must be >= 0 s, not {when!r}")
        change = (t_c, _assignments("--goal-change", [rest], cols))
    try:
        ro = model.rollout(tau=tau, start=start, goal=goal, amplitude=amplitude,
                           goal_change=change, dt=dt, settle_tol_deg=tol, max_time_factor=mtf,
                           range_scale=scale)
    except ParameterError as exc:  # an option out of range: name it
        raise InputError(_OPTIONS.get(exc.param, args.model), str(exc)) from None
    except ValueError as exc:
        raise InputError(args.model, str(exc)) from None
    write_angles_csv(ro.trajectory, args.output)
    m = ro.meta
    when = (f"settled at {ro.settled_s:.2f} s (within {tol:g} deg)" if ro.settled_s is not None
            else f"NOT settled by the cap at {m['cap_s']:.2f} s (tolerance {tol:g} deg)")
    print(f"rollout: tau={tau:g} ({m['tau_s']:.2f} s), {len(ro.trajectory)} samples at "
          f"dt={m['dt']:.4g} s, {when} -> {args.output}")
    return 0
