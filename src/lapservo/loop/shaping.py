"""What the loop does to measurements and twists between the tracker, the controller and the
IK: latency, image depth, the feedback twist's speed caps and rate limit. Pure numpy."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from lapservo.trocar import ScopeSpeedCaps, cap_scope_speed


class LatencyBuffer:
    """The controller sees the track of ``lag_frames`` frames earlier (the first track until
    that many frames have passed)."""

    def __init__(self, lag_frames: int) -> None:
        if lag_frames < 0:
            raise ValueError(f"lag_frames must be >= 0, got {lag_frames}")
        self.lag_frames = int(lag_frames)
        self._buf: deque = deque(maxlen=self.lag_frames + 1)

    def push(self, item: Any) -> Any:
        """Add this frame's track; return the one the controller uses now."""
        self._buf.append(item)
        return self._buf[0]

    def items(self) -> list:
        """What the buffer holds, oldest first."""
        return list(self._buf)

    def clear(self) -> None:
        self._buf.clear()


def depth_from_image(frame, uv_px: np.ndarray, fallback_m: np.ndarray) -> np.ndarray:
    """(N,) depths read from ``frame.depth_m`` at the nearest pixels of ``uv_px``; ``fallback_m``
    where the image has none (off the liver, outside (1 mm, 1 m))."""
    h, w = frame.depth_m.shape
    iu = np.clip(np.rint(uv_px[:, 0]).astype(int), 0, w - 1)
    iv = np.clip(np.rint(uv_px[:, 1]).astype(int), 0, h - 1)
    z = frame.depth_m[iv, iu].astype(float)
    ok = np.isfinite(z) & (z > 1e-3) & (z < 1.0)
    return np.where(ok, z, fallback_m)


def rate_limit(
    v: np.ndarray, v_prev: np.ndarray, max_change: tuple[float, float], dt: float
) -> np.ndarray:
    """``v`` moved towards from ``v_prev`` by at most ``max_change`` (m/s^2, rad/s^2) x ``dt`` in
    its linear and angular parts (no jumps in the commanded twist)."""
    d = v - v_prev
    out = v.copy()
    for sl, cap in ((slice(0, 3), max_change[0] * dt), (slice(3, 6), max_change[1] * dt)):
        n = float(np.linalg.norm(d[sl]))
        if n > cap:
            out[sl] = v_prev[sl] + d[sl] * (cap / n)
    return out


class TwistShaper:
    """Feedback twist -> within the scope speed caps (direction kept) -> rate-limited."""

    def __init__(self, caps: ScopeSpeedCaps, max_change: tuple[float, float], dt: float) -> None:
        self.caps, self.max_change, self.dt = caps, max_change, dt
        self._prev = np.zeros(6)

    def reset(self) -> None:
        self._prev = np.zeros(6)

    @property
    def last(self) -> np.ndarray:
        """(6,) the feedback twist of the last call, as sent (m/s, rad/s)."""
        return self._prev

    def __call__(self, v_fb: np.ndarray, B_rcm: np.ndarray) -> np.ndarray:
        v = cap_scope_speed(v_fb, B_rcm, self.caps)
        v = rate_limit(v, self._prev, self.max_change, self.dt)
        self._prev = v
        return v
