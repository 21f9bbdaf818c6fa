"""Stage timing: one context manager for every stage of the loop."""

from __future__ import annotations

import threading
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
        self._lock = threading.Lock()  # totals are also added from the observer thread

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
            with self._lock:
                self.total_s[stage] += dt
                self.count[stage] += 1

    def add(self, stage: str, dt_s: float, new_frame: bool = False) -> None:
        """Add wall time measured elsewhere (another thread) to the run's totals of a stage;
        ``new_frame``: it is the stage's whole time of one more frame (else more of a frame
        already counted)."""
        with self._lock:
            self.total_s[stage] += dt_s
            self.count[stage] += int(new_frame)

    def mean_ms(self) -> dict[str, float | None]:
        """Mean wall time per frame of each stage (ms; None if it never ran)."""
        return {
            s: (self.total_s[s] / self.count[s] * 1e3 if self.count[s] else None)
            for s in self.stages
        }

    def reset(self) -> None:
        self.__init__(self.stages)
