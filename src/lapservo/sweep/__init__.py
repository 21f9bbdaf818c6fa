"""Studies at scale: ``lapservo sweep`` on Ray, resumable, with statistics over seeds.

:mod:`~lapservo.sweep.spec` (what to run, one hashed run directory per resolved configuration),
:mod:`~lapservo.sweep.runner` (Ray tasks, retries, Ctrl-C), :mod:`~lapservo.sweep.stats`
(intervals, paired differences; pure numpy), :mod:`~lapservo.sweep.report` (results.csv,
summary.md, summary.png). Ray is the optional extra ``lapservo[sweep]``.

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.sweep.spec": [
        "RunSpec", "SweepSpec", "expand", "load_spec", "parse_seeds", "variant_sets",
    ],
    "lapservo.sweep.stats": ["Interval", "mean_interval", "paired_difference"],
})
