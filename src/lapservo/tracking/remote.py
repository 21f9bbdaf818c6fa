"""A vertex tracker run in a child process, for the loop's pipeline (``run.pipeline``).

The child (a fresh ``python``, started once per loop) has an interpreter and a GIL of its own,
so frame k is tracked there while the loop's process steps the scene: control, IK and physics
of frame k and the render of frame k + 1. The tracker must read nothing but its frame's image (``image_only``, the KLT tracker);
it is registered in the loop's process as usual, then shipped, state and all, to the child,
which gives the same numbers bit for bit (the same code on the same inputs).

    remote = TrackerProcess()         # spawns the child (numpy, OpenCV, the tracker's module)
    remote.load(tracker)              # a registered tracker, pickled: its state lives there now
    pending = remote.submit(frame)    # frame.index, then frame.rgb as raw bytes
    track, dt_s = pending.result()    # (TrackResult, the child's update time); errors re-raised
    remote.close()

Results come back in the order the frames were sent. The child has a session of its own, so a
terminal's Ctrl-C reaches only the loop's process (which ends the run and closes it); it exits
when its socket closes, as when the loop's process goes away, SIGKILL included.
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ImageFrame:
    """What an image-only tracker is given in the child: the image and the frame counter."""

    rgb: np.ndarray
    index: int = -1


def _main() -> None:  # pragma: no cover - runs in the child process
    """The child: ``python -c "..._main()" FD CV_THREADS``, FD its end of the socket pair."""
    _serve(Connection(int(sys.argv[1])), int(sys.argv[2]))


def _serve(conn, cv_threads: int) -> None:  # pragma: no cover - runs in the child process
    """The child's loop: load / update / close messages from the loop's process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import cv2  # deferred: OpenCV, loaded in the child process only once it serves

    cv2.setNumThreads(cv_threads)
    tracker = None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        kind = msg[0]
        if kind == "close":
            return
        try:
            if kind == "load":
                try:
                    tracker = pickle.loads(msg[1])
                except Exception as e:  # noqa: BLE001 - said with what to do about it
                    raise RuntimeError(
                        f"the tracking process could not load the tracker ({type(e).__name__}: "
                        f"{e}); its class must be importable by name, from a module on the "
                        "import path (not defined in __main__ or in a notebook)") from None
                reply: Any = None
            elif kind == "update":  # the image follows as raw bytes
                index, shape, dtype = msg[1:]
                buf = bytearray(int(np.prod(shape)) * np.dtype(dtype).itemsize)
                conn.recv_bytes_into(buf)  # a fresh, writable image, as the loop's own
                rgb = np.frombuffer(buf, dtype=dtype).reshape(shape)
                t0 = time.perf_counter()
                track = tracker.update(ImageFrame(rgb, index))
                reply = (track, time.perf_counter() - t0)
            else:
                raise ValueError(f"unknown message {kind!r}")
            conn.send(("ok", reply))
        except BaseException as e:  # noqa: BLE001 - every error goes back to the loop
            try:
                conn.send(("error", e))
            except Exception:  # an error that does not pickle: its text
                conn.send(("error", RuntimeError(f"{type(e).__name__}: {e}")))


class Pending:
    """A frame sent to the child; :meth:`result` waits for it (and for the frames before)."""

    def __init__(self, owner: TrackerProcess) -> None:
        self._owner = owner
        self._done = False
        self._value: Any = None
        self._error: BaseException | None = None

    def result(self):
        """(TrackResult, update time s); the child's error re-raised."""
        self._owner._resolve(self)
        if self._error is not None:
            raise self._error
        return self._value


class TrackerProcess:
    """A child process that runs one tracker; see the module docstring."""

    def __init__(self) -> None:
        import cv2  # deferred: OpenCV (its thread count for the child; this module stays light)

        # A fresh interpreter (not multiprocessing's spawn, which re-runs the user's __main__),
        # with this one's import path; one socket pair for the messages.
        mine, theirs = socket.socketpair()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        code = "from lapservo.tracking.remote import _main; _main()"
        self._proc = subprocess.Popen(
            [sys.executable, "-c", code, str(theirs.fileno()), str(cv2.getNumThreads())],
            pass_fds=(theirs.fileno(),), env=env, start_new_session=True,
        )
        theirs.close()
        self._conn = Connection(mine.detach())
        self._unresolved: deque[Pending] = deque()

    def _recv(self):
        try:
            return self._conn.recv()
        except (EOFError, OSError) as e:
            raise RuntimeError(
                f"the tracker process ended (exit code {self._proc.poll()})") from e

    def _resolve(self, pending: Pending) -> None:
        while not pending._done:
            if not self._unresolved:
                raise RuntimeError("no reply is due from the tracker process")
            head = self._unresolved.popleft()
            kind, payload = self._recv()
            head._done = True
            if kind == "ok":
                head._value = payload
            else:
                head._error = payload

    def drain(self) -> None:
        """Wait for every frame sent (their results and errors are kept on their Pending)."""
        while self._unresolved:
            self._resolve(self._unresolved[-1])

    def load(self, tracker: Any) -> None:
        """Ship ``tracker`` (registered, pickled) to the child; the frames after use it."""
        self.drain()
        try:
            blob = pickle.dumps(tracker, protocol=pickle.HIGHEST_PROTOCOL)
        except (pickle.PicklingError, TypeError, AttributeError) as e:
            raise TypeError(
                f"the tracker {type(tracker).__name__} does not pickle, so it cannot run in a "
                f"process of its own (run.pipeline): {e}") from e
        self._conn.send(("load", blob))
        p = Pending(self)
        self._unresolved.append(p)
        p.result()

    def submit(self, frame: Any) -> Pending:
        """Send ``frame``'s image (a Frame or an (H, W, 3) uint8 array) to be tracked."""
        rgb = np.ascontiguousarray(getattr(frame, "rgb", frame))
        self._conn.send(("update", int(getattr(frame, "index", -1)), rgb.shape, rgb.dtype.str))
        self._conn.send_bytes(rgb.reshape(-1).data)  # unpickled: one copy into the socket
        p = Pending(self)
        self._unresolved.append(p)
        return p

    def close(self) -> None:
        """End the child (after the frames in flight)."""
        if self._proc is None:
            return
        try:
            self.drain()
            self._conn.send(("close",))
        except Exception:  # noqa: BLE001 - it may be gone already
            pass
        try:
            self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=5)
        self._conn.close()
        self._proc = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
