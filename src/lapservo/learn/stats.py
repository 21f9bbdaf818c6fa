"""95 % t-intervals over seeds and paired differences (pure numpy and scipy).

An interval is given only when it means something: at least :data:`MIN_N` finite values and a
spread above zero; otherwise ``half`` is None and ``why`` says which.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lapservo.errors import InputError

MIN_N = 3


def interval95(values: Sequence[float]) -> dict:
    """``{"mean", "half", "n", "why"}``: the mean of the finite values and the half-width of
    their 95 % t-interval (None with ``why`` when n < 3 or the spread is zero)."""
    from scipy.stats import t  # scipy: deferred

    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    n = len(x)
    out = {"mean": float(x.mean()) if n else math.nan, "half": None, "n": n, "why": ""}
    if n < MIN_N:
        out["why"] = f"n = {n} < {MIN_N}: no interval"
    elif float(x.std(ddof=1)) == 0.0:
        out["why"] = "zero spread: no interval"
    else:
        out["half"] = float(t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return out


def paired(a: Sequence[float], b: Sequence[float]) -> dict:
    """:func:`interval95` of ``a_i - b_i`` over the pairs where both are finite."""
    if len(a) != len(b):
        raise InputError(f"paired: {len(a)} and {len(b)} values")
    return interval95([x - y for x, y in zip(a, b, strict=True)
                       if math.isfinite(x) and math.isfinite(y)])


def fmt(iv: dict, digits: int = 2) -> str:
    """``"m +- h"``, or ``"m (why)"`` when there is no interval."""
    m = f"{iv['mean']:.{digits}f}"
    return f"{m} +- {iv['half']:.{digits}f}" if iv["half"] is not None else f"{m} ({iv['why']})"
