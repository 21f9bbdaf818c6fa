"""Signals for the CLI's runs: SIGINT, SIGTERM and SIGHUP stop a run only where its outputs stay
true.

- Before a run starts (the scene being built): the signal is raised at once as
  :class:`RunInterrupted` (nothing has been written).
- While a run is :func:`deferred` (from the episode's reset to the last file written): the
  signal is noted, and :class:`FrameGate` raises it at the end of the frame being stepped (the
  loop then ends every observer: metrics.json says ``interrupted`` and the signal, the
  recording is finalised). A signal after the last frame, while metrics.json, summary.png and
  the recording are being written, lets them be finished; :func:`take_pending` then gives it to
  the CLI (exit 128 + N, metrics.json marked). A second signal is raised at once.
"""

from __future__ import annotations

import contextlib
import signal

from lapservo.faults import fault_point

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_state: dict = {"defer": False, "pending": None, "raised": False, "ran": False}


class RunInterrupted(KeyboardInterrupt):
    """SIGINT / SIGTERM / SIGHUP: ``signum`` and ``signal_name`` say which."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.signal_name = signal.Signals(signum).name
        super().__init__(self.signal_name)


def _handler(signum, frame) -> None:
    if _state["defer"] and _state["pending"] is None and not _state["raised"]:
        _state["pending"] = signum  # acted on at the end of the frame, or after the outputs
        return
    if _state["raised"]:
        return  # one interruption: let the outputs be finalised
    _state["raised"] = True
    raise RunInterrupted(signum)


def install() -> dict:
    """The CLI's handlers for SIGINT, SIGTERM and SIGHUP (main thread only); returns the
    previous ones (for :func:`restore`)."""
    _state.update(defer=False, pending=None, raised=False, ran=False)
    return {s: signal.signal(s, _handler) for s in SIGNALS}


def restore(previous: dict) -> None:
    """Put back the handlers :func:`install` replaced."""
    for s, h in previous.items():
        signal.signal(s, h)


@contextlib.contextmanager
def deferred():
    """Signals inside are noted, not raised (see the module docstring)."""
    _state.update(defer=True, pending=None, raised=False, ran=True)
    try:
        yield
    finally:
        _state["defer"] = False


def ran() -> bool:
    """True once a run entered :func:`deferred` (since :func:`install`)."""
    return bool(_state["ran"])


def take_pending() -> RunInterrupted | None:
    """The signal noted and not yet acted on (None: none), cleared."""
    s = _state["pending"]
    if s is None:  # cleared only when set: a signal noted meanwhile (main thread) is not lost
        return None
    _state["pending"] = None
    _state["raised"] = True
    return RunInterrupted(s)


def raise_pending() -> None:
    """Raise the noted signal as :class:`RunInterrupted`, if there is one."""
    e = take_pending()
    if e is not None:
        raise e


class FrameGate:
    """The observer that stops a run at a frame's end when a signal was noted (it goes last:
    every other observer has seen the frame). It also holds the test hook's run points
    (:mod:`lapservo.faults`)."""

    frames = 0  # frames every observer has seen

    def on_start(self, loop) -> None:
        self.frames = 0
        fault_point("start")

    def on_frame(self, loop, rec) -> None:
        self.frames = rec.index + 1
        raise_pending()
        fault_point(f"frame:{rec.index}")
        if rec.index + 1 >= loop.n_frames:
            fault_point("last_frame")

    def on_end(self, loop, error: BaseException | None) -> None:
        pass
