"""The observer pump: reset, step to the end, and feed every frame record to the observers.

    frames = run_observed(loop, observers, seed)

Observers get the :class:`lapservo.loop.view.LoopView` of the loop and each frozen
:class:`lapservo.loop.record.FrameRecord` (``on_start(view)``, ``on_frame(view, rec)``,
``on_end(view, error)``; a plain callable is called as ``f(rec)``). With ``run.observer_thread``
frame k's metrics and observers run on a second thread while frame k + 1 is stepped (one frame
in flight: the order and the memory bounded). A failing frame still ends every observer
(``on_end`` with the error) and re-raises.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from lapservo.loop.observers import as_observer


def run_observed(loop: Any, observers=(), seed: int | None = None) -> int:
    """Reset ``loop`` (a :class:`lapservo.loop.ClosedLoop`), then step until ``run.seconds``,
    feeding every record to ``observers``. Returns the number of frames stepped."""
    obs = [as_observer(o) for o in observers]
    loop.reset(seed)
    view = loop.view
    for o in obs:
        o.on_start(view)

    def observe(state) -> None:  # the frame's metrics, then the observers
        rec = loop.record(state)
        t0 = time.perf_counter()
        for o in obs:
            o.on_frame(view, rec)
        loop.timer.add("logging", time.perf_counter() - t0, new_frame=True)

    pool = None
    if loop.cfg.run.observer_thread:
        pool = ThreadPoolExecutor(1, thread_name_prefix="lapservo-observers")
        switch = sys.getswitchinterval()
        sys.setswitchinterval(2e-4)  # the stepping gets the GIL back soon after a C call
    pending = None
    loop.t_start = time.perf_counter()  # wall clock of the stepping (observers set up)
    error: BaseException | None = None
    try:
        while not loop.done:
            state = loop.step_state()
            if pool is None:
                observe(state)
                continue
            if pending is not None:
                pending.result()  # frame k - 1 observed (re-raises its error here)
            pending = pool.submit(observe, state)
        last, pending = pending, None
        if last is not None:
            last.result()  # the last frame observed (re-raises its error)
    except BaseException as e:
        error = e
        raise
    finally:
        if pending is not None:  # the frame in flight is observed before the end
            try:
                pending.result()
            except BaseException as e:  # noqa: BLE001 - the first error is the one raised
                error = error or e
        if pool is not None:
            pool.shutdown(wait=True)
            sys.setswitchinterval(switch)
        _end(obs, view, error)
    return loop.k


def _end(obs: list, view: Any, error: BaseException | None) -> None:
    """Every observer ended (the recording finalised) whatever fails; an observer's own error
    is raised when the run itself did not fail."""
    end_error: BaseException | None = None
    for o in obs:
        try:
            o.on_end(view, error)
        except Exception as e:  # noqa: BLE001 - re-raised below unless the run failed
            end_error = end_error or e
    if end_error is not None and error is None:
        raise end_error
