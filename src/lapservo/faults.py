"""A test hook: make the process fail at a named point, to test every moment of a run.

``LAPSERVO_FAULT="POINT=ACTION[,POINT=ACTION...]"`` (unset: every call here is a no-op that
reads one environment variable). The points are where :func:`fault_point` is called:

    build          the CLI, after the output folder checks, before the loop is built
    start          before the first frame (every observer started)
    frame:N        after frame N was observed (a signal then arrives while frame N + 1 steps)
    last_frame     after the last frame was observed
    metrics        a periodic metrics.json write, its temporary file written, before the rename
    metrics_final  the final metrics.json write, at the same place
    summary        the summary.png write, at the same place
    traceback      the traceback.txt write

The actions: ``SIGTERM``, ``SIGINT``, ``SIGHUP`` (the process sends itself the signal, once per
point), ``error`` (a RuntimeError), ``enospc`` (an ``OSError`` "No space left on device", at
every call: the disk stays full). Pure Python; imports nothing of lapservo.
"""

from __future__ import annotations

import errno
import os
import signal

ENV = "LAPSERVO_FAULT"
_fired: set[str] = set()


def fault_point(name: str) -> None:
    """Act on ``LAPSERVO_FAULT`` if it names ``name`` (see the module docstring)."""
    spec = os.environ.get(ENV)
    if not spec:
        return
    for item in spec.split(","):
        point, _, action = item.partition("=")
        if point.strip() != name:
            continue
        action = action.strip()
        if action in ("SIGTERM", "SIGINT", "SIGHUP"):
            if name not in _fired:
                _fired.add(name)
                os.kill(os.getpid(), getattr(signal, action))
        elif action == "error":
            raise RuntimeError(f"fault injected at {name} ({ENV})")
        elif action == "enospc":
            raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} (fault injected at {name})")
        else:
            raise ValueError(f"{ENV}: unknown action {action!r} for {name!r}; use SIGTERM, "
                             "SIGINT, SIGHUP, error or enospc")
