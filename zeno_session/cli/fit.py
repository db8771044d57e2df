"""`zeno-session fit`: learn a DMP model from an angle CSV (SPEC §4) and save it as JSON."""

from __future__ import annotations

import argparse
import math


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("fit", help="learn a DMP model from an angle CSV (SPEC §4)",
                       description="Learn a DMP (thesis eq. 5, Pastor form) from a SPEC §3 angle "
                                   "CSV; prints the reproduction RMSE per joint.")
    p.add_argument("angles", metavar="ANGLES.csv", help="demonstration (SPEC §3 angle CSV)")
    p.add_argument("-o", "--output", metavar="MODEL.json", required=True, help="model file")
    p.add_argument("--n-basis", default="25", help="basis functions N (default 25)")
    p.add_argument("--alpha", default=None, help="phase constant (default 1; ln 100 for "
                                                  "--phase exponential)")
    p.add_argument("--K", dest="K", default="100", help="spring constant (default 100)")
    p.add_argument("--D", dest="D", default=None, help="damping (default 2*sqrt(K))")
    p.add_argument("--phase", choices=("linear", "exponential"), default="linear")
    p.add_argument("--width", default=None,
                   help="basis width h (default 4 ln2 (N-1)^2, Gaussians cross at half height)")
    p.add_argument("--method", choices=("forcing", "trajectory"), default="forcing",
                   help="forcing: thesis eq. (6) least squares (default); trajectory: least "
                        "squares on the rollout (smaller reproduction error)")
    p.set_defaults(func=run)
    return p


def number(option: str, text: str | None, *, integer: bool = False) -> float | int | None:
    """Parse an option's number; InputError naming the option when it is not one."""
    from zeno_session.errors import InputError

    if text is None:
        return None
    try:
        val = int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise InputError(option, f"not {kind}: {text!r}") from None
    if not math.isfinite(val) or val <= 0:
        raise InputError(option, f"must be a positive number, not {text!r}")
    return val


#: DMP.fit's parameter (`ParameterError.param`) -> the option that sets it
_OPTIONS = {"n_basis": "--n-basis", "alpha": "--alpha", "K": "--K", "D": "--D",
            "width": "--width", "phase": "--phase", "method": "--method"}


def run(args: argparse.Namespace) -> int:
    from zeno_session.atomic import check_outputs
    from zeno_session.capture.readers import meta_path
    from zeno_session.dmp import DMP, ParameterError
    from zeno_session.errors import InputError
    from zeno_session.trajectory import read_angles_csv

    opts = {"n_basis": number("--n-basis", args.n_basis, integer=True),
            "alpha": number("--alpha", args.alpha), "K": number("--K", args.K),
            "D": number("--D", args.D), "width": number("--width", args.width),
            "phase": args.phase, "method": args.method}
    check_outputs([("-o", args.output)], [args.angles, meta_path(args.angles)])
    traj = read_angles_csv(args.angles)
    try:
        model = DMP.fit(traj, **opts)
        rmse = model.fit_rmse_deg  # the reproduction rollout: may refuse the parameters too
    except InputError as exc:
        raise InputError(args.angles, exc.message) from None
    except ParameterError as exc:  # a parameter DMP.fit refuses: name its option
        raise InputError(_OPTIONS.get(exc.param, args.angles), str(exc)) from None
    except ValueError as exc:
        raise InputError(args.angles, str(exc)) from None
    model.save(args.output)
    p = model.params
    demo = model.meta.get("demo", {})
    filled = demo.get("filled_samples") or {}
    fill_note = (f"; NaN filled: {', '.join(f'{c} {n}' for c, n in filled.items())}"
                 if filled else "")
    print(f"fit: {len(model.columns)} joints, {len(model.demo_time_s)} samples at "
          f"{1 / model.dt:.3g} Hz ({model.duration:.2f} s), N={p['n_basis']} "
          f"alpha={p['alpha']:.3g} K={p['K']:.3g} D={p['D']:.3g} {p['phase']} "
          f"h={p['width']:.4g} {p['method']}; RMSE deg: "
          + ", ".join(f"{c} {e:.2f}" for c, e in rmse.items())
          + f"{fill_note} -> {args.output}")
    return 0
