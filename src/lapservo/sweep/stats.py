"""Statistics over seeds: means with 95 % intervals and paired differences. Pure numpy.

Intervals are Student-t intervals of the mean (two-sided 95 %) over the seeds; a paired
difference is computed seed by seed (the same scenario for both controllers) and gets the same
interval, so that scenario-to-scenario spread cancels.

An interval is given only where the data can carry one: at least :data:`MIN_N` values with a
spread. With fewer values, or with values that are all the same (zero variance: the seeds drew
the same scenario, or a metric that cannot vary), ``lo`` and ``hi`` are None, ``reason`` says
why, and :meth:`Interval.excludes_zero` is False, so the report never marks such a difference
as significant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Two-sided 95 % Student-t quantiles t_{0.975, df} for df = 1..30 (then the normal 1.96).
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)

#: The fewest values an interval is given for (with 2 the t-interval is 12.7 standard errors
#: wide and the spread estimate itself is one difference: no basis for a claim).
MIN_N = 3
#: Values whose spread (max - min) is at most this fraction of their magnitude count as equal
#: (bit-identical runs give exactly 0; the tolerance covers rounding in a difference).
ZERO_SPREAD_RTOL = 1e-12


def t975(df: int) -> float:
    """Two-sided 95 % quantile of Student's t with ``df`` degrees of freedom."""
    if df < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {df}")
    return _T975[df - 1] if df <= len(_T975) else 1.96 + 2.4 / df  # close above 30


@dataclass(frozen=True)
class Interval:
    """mean, 95 % interval [lo, hi] (None when the data cannot carry one: ``reason`` says why),
    n values, sample std (nan when n < 2)."""

    mean: float
    lo: float | None
    hi: float | None
    n: int
    std: float
    reason: str = ""

    def excludes_zero(self) -> bool:
        """True only for a real interval (n >= MIN_N, a spread) that excludes 0."""
        return self.lo is not None and self.hi is not None and (self.lo > 0 or self.hi < 0)

    def fmt(self, digits: int = 2) -> str:
        if self.lo is None:
            return f"{self.mean:.{digits}f} ({self.reason or f'n={self.n}'})"
        return f"{self.mean:.{digits}f} [{self.lo:.{digits}f}, {self.hi:.{digits}f}]"


def mean_interval(values) -> Interval:
    """Mean and 95 % t-interval of the finite ``values`` (no interval for n < MIN_N or zero
    spread)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(x.size)
    if n == 0:
        return Interval(float("nan"), None, None, 0, float("nan"), "n=0")
    m = float(x.mean())
    s = float(x.std(ddof=1)) if n >= 2 else float("nan")
    if n < MIN_N:
        return Interval(m, None, None, n, s, f"n={n}, no interval below {MIN_N}")
    if float(np.ptp(x)) <= ZERO_SPREAD_RTOL * float(np.abs(x).max()):
        return Interval(m, None, None, n, 0.0, f"n={n}, all equal: no spread")
    h = t975(n - 1) * s / math.sqrt(n)
    return Interval(m, m - h, m + h, n, s)


def paired_difference(a: dict, b: dict) -> Interval:
    """Interval of ``a[seed] - b[seed]`` over the seeds both have (finite values)."""
    seeds = sorted(set(a) & set(b))
    d = [a[s] - b[s] for s in seeds
         if a[s] is not None and b[s] is not None and math.isfinite(a[s]) and math.isfinite(b[s])]
    return mean_interval(d)
