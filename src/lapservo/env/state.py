"""The scope's state keys of ``ViewHold-v0``: trocar coordinates, their rates, the plan time.

``trocar`` (4,) float32: the scope's pan, tilt (about the trocar, from the home shaft), roll
(about the shaft) and insertion depth (trocar -> tip), normalized: pan and tilt / 40 deg (the
plan limits' range), roll / 180 deg, insertion (depth - 80 mm) / 70 mm (10-150 mm -> [-1, 1]).
``trocar_rate`` (4,) float32: their change over the last frame / dt, over the speed caps (pan and
tilt / 20 deg/s, roll / 30 deg/s, insertion / 35 mm/s; the rate of an RCM coordinate, not of the
scope axes the ``trocar`` action turns about); zeros at frame 0. ``plan_time`` (1,) float32: the
frame's time over the episode length, in [0, 1]. Pure numpy (docs/env.md).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

#: The scope state keys of this module.
STATE_KEYS = ("trocar", "trocar_rate", "plan_time")
#: Normalization of (pan rad, tilt rad, roll rad, insertion m): centre and half range.
TROCAR_CENTRE = np.array([0.0, 0.0, 0.0, 0.080])
TROCAR_HALF = np.array([math.radians(40.0), math.radians(40.0), math.pi, 0.070])
#: The normalized values are clipped to +- this.
STATE_LIMIT = 10.0


def state_spaces() -> dict[str, spaces.Box]:
    """The Box spaces of :data:`STATE_KEYS`."""
    lim = STATE_LIMIT
    return {
        "trocar": spaces.Box(-lim, lim, (4,), np.float32),
        "trocar_rate": spaces.Box(-lim, lim, (4,), np.float32),
        "plan_time": spaces.Box(0.0, 1.0, (1,), np.float32),
    }


def trocar_coordinates(T_world_cam: np.ndarray, rcm_frame: Any) -> np.ndarray:
    """(pan rad, tilt rad, roll rad, insertion m) (4,) of a camera pose (4, 4, OpenCV axes)
    about the trocar of ``rcm_frame`` (:class:`lapservo.trajectory.RCMFrame`): the inverse of
    ``rcm_frame.T_world_cam`` for a pose whose shaft passes the trocar."""
    T = np.asarray(T_world_cam, float)
    R_ws = T[:3, :3] @ rcm_frame.R_scope_cv.T
    d = T[:3, 3] - rcm_frame.trocar_world
    depth = float(np.linalg.norm(d))
    u = rcm_frame.R_world_trocar.T @ (d / max(depth, 1e-12))
    tilt = math.asin(float(np.clip(-u[1], -1.0, 1.0)))
    pan = math.atan2(u[0], u[2])
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    R_pt = np.array([[cp, sp * st, sp * ct], [0.0, ct, -st], [-sp, cp * st, cp * ct]])  # Ry Rx
    Rz = R_pt.T @ rcm_frame.R_world_trocar.T @ R_ws
    return np.array([pan, tilt, math.atan2(Rz[1, 0], Rz[0, 0]), depth])


class ScopeState:
    """The state keys of the loop's current frame, with the last frame's coordinates for the
    rates. Args: caps: the scope speed caps (:class:`lapservo.trocar.ScopeSpeedCaps`)."""

    def __init__(self, caps: Any) -> None:
        pt, roll, ins = caps.as_si()
        self.rate_scale = np.array([pt, pt, roll, ins])
        self._last: tuple[int, np.ndarray] | None = None

    def observe(self, loop: Any, keys: tuple[str, ...]) -> dict:
        """The asked-for keys of :data:`STATE_KEYS` at frame ``loop.k``."""
        x = trocar_coordinates(loop.scene.T_world_cam(), loop.traj.frame)
        k = loop.k
        rate = np.zeros(4)
        if k > 0 and self._last is not None and self._last[0] == k - 1:
            dx = x - self._last[1]
            dx[2] = (dx[2] + math.pi) % (2 * math.pi) - math.pi  # roll wraps
            rate = dx / loop.dt_frame / self.rate_scale
        self._last = (k, x)
        lim = STATE_LIMIT
        out = {}
        if "trocar" in keys:
            out["trocar"] = np.clip((x - TROCAR_CENTRE) / TROCAR_HALF, -lim, lim).astype(np.float32)
        if "trocar_rate" in keys:
            out["trocar_rate"] = np.clip(rate, -lim, lim).astype(np.float32)
        if "plan_time" in keys:
            frac = k / max(loop.n_frames, 1)
            out["plan_time"] = np.array([min(max(frac, 0.0), 1.0)], np.float32)
        return out
