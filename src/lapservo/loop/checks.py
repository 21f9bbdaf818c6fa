"""Per-frame checks of the plug-ins' outputs, and their own failures named as theirs.

A controller's twist must be 6 finite numbers (:class:`ControllerOutputError`); a tracker's
result must have the registered vertex ids in order, the shapes (N, 2) / (N,) / (N,) and
confidences in [0, 1] (:class:`TrackerOutputError`); an exception raised inside a plug-in's
``compute`` / ``update`` is re-raised as :class:`PluginFailure` (chained: ``__cause__`` holds it).
Each names the plug-in's class and the frame. Pure numpy.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any

import numpy as np

from lapservo.control.controllers import ControlOutput
from lapservo.errors import (
    ControllerOutputError,
    InputError,
    LapservoError,
    PluginFailure,
    TrackerOutputError,
)
from lapservo.plugins import plugin_name
from lapservo.tracking.base import TrackResult
from lapservo.tracking.noise import NoisyTracker


def _unwrapped(obj: Any) -> Any:
    """The tracker inside lapservo's noise wrapper (the plug-in the user gave), else ``obj``."""
    return obj.inner if isinstance(obj, NoisyTracker) else obj


def plugin_class(obj: Any) -> str:
    """``module:Class`` of a plug-in object (of the tracker inside the noise wrapper)."""
    cls = type(_unwrapped(obj))
    return f"{cls.__module__}:{cls.__qualname__}"


def _label(kind: str, obj: Any) -> str:
    """``kind 'name' (module:Class)``, or ``kind module:Class`` for an unnamed plug-in."""
    cls, name = plugin_class(obj), plugin_name(_unwrapped(obj))
    return f"{kind} {cls}" if name == cls else f"{kind} {name!r} ({cls})"


@contextmanager
def plugin_call(kind: str, plugin: Any, method: str, frame: int):
    """Run a plug-in's call; its own exception (not one of lapservo's, nor an interruption)
    comes out as :class:`PluginFailure` naming ``kind``, the class and the frame."""
    try:
        yield
    except LapservoError:
        raise
    except Exception as e:
        raise PluginFailure(
            f"{_label(kind, plugin)}: {method}() raised at frame {frame}: "
            f"{type(e).__name__}: {e}", plugin=plugin_class(plugin),
        ) from e


def control_output(out: Any, controller: Any, n_faces: int, frame: int) -> ControlOutput:
    """A controller's return value as a :class:`ControlOutput` with 6 finite numbers as its
    twist, else :class:`ControllerOutputError` naming the class."""
    who, name = _label("controller", controller), plugin_class(controller)
    if not isinstance(out, ControlOutput):
        try:
            v = np.asarray(out, dtype=float)
        except (TypeError, ValueError):  # numpy's answer to a value that is not numbers
            v = None
        if v is None or v.size != 6 or not np.isfinite(v).all():
            raise ControllerOutputError(
                f"{who} returned {out!r} at frame {frame}: a controller must return "
                "6 finite numbers (m/s, rad/s, camera frame) or a ControlOutput", plugin=name)
        return ControlOutput.from_twist(v, n_faces)
    tw = np.asarray(out.twist)
    if tw.shape != (6,) or not np.isfinite(tw).all():
        raise ControllerOutputError(
            f"{who} returned a non-finite or mis-shaped twist {out.twist!r} at "
            f"frame {frame} (expected 6 finite numbers)", plugin=name)
    return out


def external_output(action: Any, n_faces: int) -> ControlOutput:
    """An external feedback for a frame (``ClosedLoop.step(action_twist=...)``): a
    :class:`ControlOutput`, or a bare (6,) twist (m/s, rad/s) wrapped as case ``external``;
    InputError unless 6 finite numbers."""
    v = action.twist if isinstance(action, ControlOutput) else np.asarray(action, float)
    if v.shape != (6,) or not np.isfinite(v).all():
        raise InputError(
            f"the external feedback twist must be 6 finite numbers (m/s, rad/s), got {v!r}")
    if isinstance(action, ControlOutput):
        return action
    return ControlOutput.from_twist(v, n_faces, case="external")


def check_track(res: Any, tracker: Any, vertex_ids: np.ndarray, frame: int) -> Any:
    """``res`` when it is a :class:`TrackResult` of the registered ``vertex_ids`` (in order)
    with confidences in [0, 1]; else :class:`TrackerOutputError` naming the class."""
    who, name = _label("tracker", tracker), plugin_class(tracker)

    def bad(what: str) -> TrackerOutputError:
        return TrackerOutputError(f"{who} at frame {frame}: {what}", plugin=name)

    if not isinstance(res, TrackResult):
        raise bad(f"update() returned {type(res).__name__}, not a TrackResult")
    n = len(vertex_ids)
    ids = np.asarray(res.vertex_ids)
    if ids.shape != (n,) or not np.array_equal(ids, vertex_ids):
        raise bad(f"vertex_ids {ids[:10].tolist()}... are not the {n} registered ones "
                  f"{np.asarray(vertex_ids)[:10].tolist()}... (in registration order)")
    conf = np.asarray(res.confidence, dtype=float)
    if not ((conf >= 0.0) & (conf <= 1.0)).all():
        out = conf[~((conf >= 0.0) & (conf <= 1.0))]
        raise bad(f"confidences must be in [0, 1], got {out[:5].tolist()}")
    return res
