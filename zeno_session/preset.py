"""`--preset thesis`: every choice set to what the thesis states, and what it leaves open named.

Used by `score`, `run` and `study`. A choice the thesis states is fixed by the preset (an
option that contradicts it is refused, naming the passage); a choice it leaves open keeps
our documented default (or the option given) and is listed with the value used, so a
reader comparing numbers with the thesis sees exactly where ours are our own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

#: the one-tailed rejection region the thesis uses (§5.1.4: "t statistic score rejection
#: region is > 1.645", the large-sample critical value at alpha = 0.05)
THESIS_CRITICAL_T = 1.645


@dataclass(frozen=True)
class Preset:
    """A named set of choices: `stated` (fixed, with the source) and `open` (left open)."""

    name: str
    stated: dict[str, tuple[Any, str]] = field(default_factory=dict)
    open: dict[str, tuple[Any, str]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record: {name, stated: {k: {value, source}}, open: {k: {value, why}}}."""
        return {"name": self.name,
                "stated": {k: {"value": v, "source": s} for k, (v, s) in self.stated.items()},
                "open": {k: {"value": v, "note": s} for k, (v, s) in self.open.items()}}

    def text(self) -> str:
        """Lines for a person: what is as the thesis states, what it leaves open."""
        lines = [f"preset {self.name}: as the thesis states —"]
        lines += [f"  {k} = {_fmt(v)} ({s})" for k, (v, s) in self.stated.items()]
        lines.append("  left open by the thesis (our choice, shown so it can be changed) —")
        lines += [f"  {k} = {_fmt(v)} ({s})" for k, (v, s) in self.open.items()]
        return "\n".join(lines)


def _fmt(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return ",".join(str(x) for x in v)
    return "none" if v is None else str(v)


_SCORE_STATED: dict[str, tuple[Any, str]] = {
    "joints": (["beta", "theta"], "§4.2.2: 'this weighted average is taken only for the beta "
                                  "and the theta angles'"),
    "dtw": ("D(i,j) = |a_i - b_j| + min(D(i-1,j-1), D(i-1,j), D(i,j-1)), distance D(n,m) "
            "(symmetric1)", "eq. (7)-(8)"),
    "window": (None, "eq. (7)-(8): no warping window"),
    "weights": ("W_j = max - min of the robot's trajectory of joint j", "eq. (9)-(10)"),
}


def score_open(normalize: str, rate_hz: float) -> dict[str, tuple[Any, str]]:
    """The scoring choices the thesis leaves open, with the values in use."""
    return {
        "normalize": (normalize, "§4.2.1 says the angles 'are first normalized' but never how; "
                                 "Table 5.1's 13-280 are neither degrees nor reproducible"),
        "rate_hz": (rate_hz, "the sampling of the two series before DTW is not stated (a DTW "
                             "sum grows with the sample count)"),
        "missing samples": ("gaps <= 0.3 s filled, > 20 % missing refused",
                            "tracking loss is not discussed"),
        "robot series": ("in a session: the feedback over the motion, first goal to the DMP "
                         "phase end (robot/series.py; the command for a dry run)",
                         "Fig. B.2 reads the motor feedback; the span compared is not stated"),
    }


def thesis_score(normalize: str = "robot", rate_hz: float = 30.0) -> Preset:
    """`score --preset thesis`."""
    return Preset("thesis", dict(_SCORE_STATED), score_open(normalize, rate_hz))


def thesis_run(normalize: str, rate_hz: float, adapt: bool) -> Preset:
    """`run --preset thesis`: the scoring choices plus the DMP of Table 3.1."""
    stated = {**_SCORE_STATED,
              "dmp": ("N = 25, alpha = 1, K = 100, D = 2 sqrt(K), linear phase, closed-form "
                      "fit of eq. (6)", "Table 3.1, §3.1.4, §3.2.5")}
    open_ = {**score_open(normalize, rate_hz),
             "basis width": ("4 ln 2 (N - 1)^2 = 1597", "Table 3.1 gives none (docs/dmp.md)"),
             "smoothing": ("none", "not stated")}
    if adapt:
        open_["adaptation"] = ("this tool's rules (docs/session.md)",
                               "the thesis leaves adaptation to future work (§6.2)")
    return Preset("thesis", stated, open_)


def thesis_study(alpha: float) -> Preset:
    """`study --preset thesis`."""
    return Preset("thesis", {
        "iqr": ("Q1, Q3 at the (n+1)/4 and 3(n+1)/4 positions, fences 1.5 IQR",
                "eq. (11)-(13)"),
        "test": ("one-tailed two-sample t of eq. (17) (Welch's statistic), each load vs 0 lb",
                 "§5.1.4, eq. (14)-(17)"),
        "alpha": (alpha, "§5.1.4: 'a confidence bound of 95 %'"),
        "decision": (f"Reject H0 when t > {THESIS_CRITICAL_T}", "§5.1.4: 'rejection region "
                                                                 "is > 1.645'"),
        "weighted joints": (["beta", "theta"], "§4.2.2 (as recorded in the sessions' "
                                               "Weighted column)"),
    }, {
        "degrees of freedom": ("Welch-Satterthwaite (p column)", "the thesis uses the "
                               "large-sample 1.645 and reports no p or df"),
        "multiple tests": ("Holm column, extra", "the thesis corrects nothing"),
        "averaging repeats": ("mean of a subject's values in one cell", "one trial per cell in "
                              "the thesis"),
    })


def check_stated(option: str, given: Any, wanted: Any, source: str) -> None:
    """Refuse an option value `given` that contradicts what `--preset thesis` fixes
    (`wanted`, stated in `source`) with an InputError naming the option."""
    from zeno_session.errors import InputError

    same = given == wanted or (isinstance(given, float) and isinstance(wanted, float)
                               and math.isclose(given, wanted))
    if not same:
        raise InputError(option, f"--preset thesis sets {_fmt(wanted)} ({source}); drop "
                                 f"{option} or the preset")
