"""The fast state mode of ``ViewHold-v0``: no render when nothing reads the image.

The env renders nothing after frame 0 (:attr:`lapservo.loop.sensor.Sensor.render_frames`) when
the observation holds no image key, the tracker is the ``truth`` oracle (with or without the
noise and dropout wrapper), no estimator reads the depth image and the controller's depth is
not read from it (``controller.depth != "image"``). The frames then carry no depth, so the
``truth`` tracker's validity and the ground truth (reward, metrics) test no occlusion in a depth
image: a vertex is visible when in front of the camera, in the image and facing it. The pixels
are the same (docs/env.md#the-fast-state-mode).

:class:`TruthMemo` keeps the loop's last ground-truth frame: the env's reward reads frame k + 1's
ground truth, and the loop's metrics of the next step read the same frame again.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.errors import InputError
from lapservo.tracking.noise import NoisyTracker
from lapservo.tracking.oracle import OracleTracker


def blockers(loop: Any, obs_keys: tuple[str, ...], image_keys: tuple[str, ...]) -> list[str]:
    """Why the loop must render (empty: it need not): an image key, a tracker other than the
    ``truth`` oracle, an estimator that reads depth, ``controller.depth = "image"``."""
    why = [f"observation key {k!r}" for k in obs_keys if k in image_keys]
    tr = loop.tracker
    inner = tr.inner if isinstance(tr, NoisyTracker) else tr
    if not isinstance(inner, OracleTracker):
        why.append(f"tracker {type(inner).__name__} (only 'truth' needs no image)")
    est = loop.estimator.estimator
    if est is not None and getattr(est, "use_depth", not type(est).__module__.startswith(
            "lapservo.estimation")):
        why.append(f"estimator {type(est).__name__} (reads the depth image)")
    if loop.cfg.controller.depth == "image":
        why.append("controller.depth = 'image'")
    return why


def apply_fast_mode(loop: Any, fast: bool | None, obs_keys: tuple[str, ...],
                    image_keys: tuple[str, ...]) -> bool:
    """Switch the loop's rendering off where allowed; returns whether it is off. ``fast``:
    None (when allowed), False (always render), True (InputError naming what needs an image)."""
    why = blockers(loop, obs_keys, image_keys)
    if fast is True and why:
        raise InputError(f"ViewHoldEnv: fast = True, but {'; '.join(why)} needs a rendered "
                         f"image; allowed: fast = None or False, or state keys with the "
                         f"'truth' tracker")
    on = fast is not False and not why
    loop.sensor.render_frames = not on
    if on:
        loop.truth = TruthMemo(loop.truth)
    return on


class TruthMemo:
    """A :class:`lapservo.loop.truth.GroundTruthView` that answers a repeated ``frame`` call
    (the same arrays, equal values) from its last result; everything else is the view's."""

    def __init__(self, view: Any) -> None:
        self.view = view
        self._key: tuple | None = None
        self._tf = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.view, name)

    def frame(self, V_now: np.ndarray, T_world_cam: np.ndarray, T_world_ref: np.ndarray,
              depth_m: np.ndarray | None) -> Any:
        key = self._key
        if (key is not None and depth_m is None and key[3] is None
                and np.array_equal(key[0], V_now) and np.array_equal(key[1], T_world_cam)
                and np.array_equal(key[2], T_world_ref)):
            return self._tf
        tf = self.view.frame(V_now, T_world_cam, T_world_ref, depth_m)
        self._key = (np.array(V_now, copy=True), np.array(T_world_cam, copy=True),
                     np.array(T_world_ref, copy=True), depth_m)
        self._tf = tf
        return tf
