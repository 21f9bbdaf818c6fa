"""Stage timing: one context manager for every stage of the loop."""

from __future__ import annotations

import time
from contextlib import contextmanager


class StageTimer:
    """``with timer("render"): ...`` adds the wall time to that stage's frame entry.

    :meth:`start_frame` clears the frame's entries; :attr:`frame_ms` holds them (ms);
    :attr:`total_s` / :attr:`count` accumulate over the run (for the mean per stage).
    """

    def __init__(self, stages: tuple[str, ...]) -> None:
        self.stages = stages
        self.frame_ms: dict[str, float] = {}
        self.total_s = {s: 0.0 for s in stages}
        self.count = {s: 0 for s in stages}

    def start_frame(self) -> None:
        self.frame_ms = {}

    @contextmanager
    def __call__(self, stage: str):
        if stage not in self.total_s:
            raise KeyError(f"unknown stage {stage!r}; stages: {self.stages}")
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            self.frame_ms[stage] = self.frame_ms.get(stage, 0.0) + dt * 1e3
            self.total_s[stage] += dt
            self.count[stage] += 1

    def mean_ms(self) -> dict[str, float | None]:
        """Mean wall time per frame of each stage (ms; None if it never ran)."""
        return {
            s: (self.total_s[s] / self.count[s] * 1e3 if self.count[s] else None)
            for s in self.stages
        }

    def reset(self) -> None:
        self.__init__(self.stages)
