"""Studies at scale: ``lapservo sweep`` on Ray, resumable, with statistics over seeds.

:mod:`~lapservo.sweep.spec` (what to run, one hashed run directory per resolved configuration),
:mod:`~lapservo.sweep.runner` (Ray tasks, retries, Ctrl-C), :mod:`~lapservo.sweep.stats`
(intervals, paired differences; pure numpy), :mod:`~lapservo.sweep.report` (results.csv,
summary.md, summary.png). Ray is the optional extra ``lapservo[sweep]``.
"""

from lapservo.sweep.spec import RunSpec, SweepSpec, expand, load_spec, parse_seeds, variant_sets
from lapservo.sweep.stats import Interval, mean_interval, paired_difference

__all__ = ["Interval", "RunSpec", "SweepSpec", "expand", "load_spec", "mean_interval",
           "paired_difference", "parse_seeds", "variant_sets"]
