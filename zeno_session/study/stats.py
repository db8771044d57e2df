"""The statistics of the thesis' validation study (§5.1.3–5.1.4) as small pure functions.

Quartiles at the (n+1)/4 and 3(n+1)/4 positions of the sorted values, linearly
interpolated (thesis eq. 11–12, Excel's QUARTILE.EXC), the 1.5·IQR fences (eq. 13), the
one-tailed Welch two-sample t-test of eq. 17 with the Welch–Satterthwaite df, Hedges' g
and Holm's step-down correction. Plain Python floats in and out; only the t distribution
comes from scipy (imported when first needed).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

#: fewest values a column may have to be cleaned with the IQR rule
MIN_IQR_N = 4


class TooFewValues(ValueError):
    """A step of the study refused because a column holds too few values."""


def quantile_exc(sorted_values: Sequence[float], position: float) -> float:
    """Value at the 1-based `position` of ascending `sorted_values`, interpolating linearly.

    `position` 2.5 is halfway between the 2nd and the 3rd value (Excel QUARTILE.EXC).
    """
    n = len(sorted_values)
    if not 1.0 <= position <= n:
        raise TooFewValues(f"position {position:g} lies outside 1..{n}")
    k = math.floor(position)
    frac = position - k
    low = sorted_values[k - 1]
    if frac == 0.0:
        return float(low)
    return float(low + frac * (sorted_values[k] - low))


def quartiles_exc(values: Sequence[float]) -> tuple[float, float]:
    """Q1 and Q3 at the (n+1)/4 and 3(n+1)/4 positions (thesis eq. 11–12); n ≥ 4 needed."""
    n = len(values)
    if n < MIN_IQR_N:
        raise TooFewValues(f"only {n} value{'s' if n != 1 else ''}; the IQR rule needs at "
                           f"least {MIN_IQR_N}")
    ordered = sorted(float(v) for v in values)
    return quantile_exc(ordered, (n + 1) / 4), quantile_exc(ordered, 3 * (n + 1) / 4)


@dataclass(frozen=True)
class Fences:
    """The IQR rule's quartiles and fences for one column (thesis eq. 11–13)."""

    n: int
    q1: float
    q3: float
    k: float = 1.5

    # derived once per Fences (cached: `rejects` runs once for every value of a column)
    @functools.cached_property
    def iqr(self) -> float:
        return self.q3 - self.q1

    @functools.cached_property
    def low(self) -> float:
        return self.q1 - self.k * self.iqr

    @functools.cached_property
    def high(self) -> float:
        return self.q3 + self.k * self.iqr

    def rejects(self, value: float) -> bool:
        """True for a value strictly below the low fence or strictly above the high one."""
        return value < self.low or value > self.high


def iqr_fences(values: Sequence[float], k: float = 1.5) -> Fences:
    """Fences Q1 − k·IQR and Q3 + k·IQR of `values`; raises TooFewValues when n < 4."""
    q1, q3 = quartiles_exc(values)
    return Fences(n=len(values), q1=q1, q3=q3, k=k)


def mean_var(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample variance (n − 1 in the denominator) in two passes (stable)."""
    n = len(values)
    if n and min(values) == max(values):
        return float(values[0]), 0.0 if n > 1 else math.nan  # exact, no rounding residue
    m = math.fsum(values) / n
    var = math.fsum((v - m) ** 2 for v in values) / (n - 1) if n > 1 else math.nan
    return m, var


@dataclass(frozen=True)
class WelchResult:
    """One-tailed Welch test of H1: mean(x) > mean(x0) (thesis eq. 17)."""

    n: int
    n_0: int
    mean: float
    mean_0: float
    t: float
    df: float
    p: float
    hedges_g: float

    @property
    def mean_diff(self) -> float:
        return self.mean - self.mean_0


def welch_df(var: float, n: int, var_0: float, n_0: int) -> float:
    """Welch–Satterthwaite degrees of freedom of two samples' variances and sizes."""
    a, b = var / n, var_0 / n_0
    wa, wb = a / (a + b), b / (a + b)  # shares of the squared standard error (no underflow)
    return 1.0 / (wa * wa / (n - 1) + wb * wb / (n_0 - 1))


def hedges_g(mean: float, var: float, n: int, mean_0: float, var_0: float, n_0: int) -> float:
    """Hedges' g: the pooled-SD standardised mean difference times J = 1 − 3/(4(n+n0) − 9)."""
    pooled = math.sqrt(((n - 1) * var + (n_0 - 1) * var_0) / (n + n_0 - 2))
    if pooled == 0.0:
        return math.nan
    return (mean - mean_0) / pooled * (1.0 - 3.0 / (4.0 * (n + n_0) - 9.0))


def welch_greater(x: Sequence[float], x0: Sequence[float]) -> WelchResult:
    """One-tailed Welch two-sample t-test, H1: mean(x) > mean(x0); p from the t distribution.

    Needs at least two values per group and not both groups constant (else TooFewValues).
    """
    n, n_0 = len(x), len(x0)
    if n < 2 or n_0 < 2:
        raise TooFewValues(f"the t-test needs at least 2 values per group (have {n} and {n_0})")
    m, v = mean_var(x)
    m0, v0 = mean_var(x0)
    se2 = v / n + v0 / n_0
    if se2 == 0.0:
        raise TooFewValues("both groups are constant; the t statistic is undefined")
    t = (m - m0) / math.sqrt(se2)
    df = welch_df(v, n, v0, n_0)
    from scipy.special import stdtr  # the t CDF; deferred so importing the study is light

    p = float(stdtr(df, -t))  # P(T > t) = P(T < −t)
    return WelchResult(n=n, n_0=n_0, mean=m, mean_0=m0, t=t, df=df, p=p,
                       hedges_g=hedges_g(m, v, n, m0, v0, n_0))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm step-down adjusted p-values (same order as given; NaN stays NaN, not counted)."""
    idx = [i for i, p in enumerate(pvalues) if not math.isnan(p)]
    idx.sort(key=lambda i: pvalues[i])
    m = len(idx)
    out = [math.nan] * len(pvalues)
    running = 0.0
    for rank, i in enumerate(idx):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        out[i] = running
    return out
