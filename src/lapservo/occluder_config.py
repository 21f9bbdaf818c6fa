"""``[[occluders]]``: instrument shafts that cross the scope's view on a schedule.

Each item is a capsule shaft (``radius_m``, ``length_m``) with a jaw at its tip, moved as a
mocap body (no contact: it hides the liver, it does not push it). Its tip follows a
piecewise-linear path through the waypoints ``(path_u[i], path_v[i])``, given in normalised
image coordinates of the *home* view (-1 .. 1 from the left / top edge to the right / bottom
edge; beyond +-1 is outside the image), at ``depth_fraction`` of the working distance in front
of the camera. The waypoints are spaced evenly in time from ``start_s`` to ``end_s`` (repeat
one to hold there); before and after, the instrument is parked out of the abdomen. The shaft
runs from the tip along ``axis_cam`` (home camera frame, OpenCV axes: x right, y down, z
forward), towards its own port. Pure: no MuJoCo here (:mod:`lapservo.scene.occluder` builds
and drives it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.schema import ConfigError, _f, section


@section
@dataclass(frozen=True)
class OccluderItem:
    """[[occluders]]: an instrument shaft crossing the view (a capsule with a jaw at its tip)."""

    start_s: float = _f(2.0, range=(0.0, 1e6), doc="the tip enters at the first waypoint (s)")
    end_s: float = _f(5.0, range=(0.0, 1e6), doc="the tip leaves at the last waypoint (s)")
    path_u: tuple[float, ...] = _f(
        (-1.4, -0.1, -0.1, 1.4), range=(-10.0, 10.0),
        doc="waypoints' horizontal image coordinates (-1 left edge, 1 right edge)",
    )
    path_v: tuple[float, ...] = _f(
        (0.1, 0.1, 0.1, 0.1), range=(-10.0, 10.0),
        doc="waypoints' vertical image coordinates (-1 top edge, 1 bottom edge)",
    )
    depth_fraction: float = _f(
        0.6, range=(0.05, 0.95), doc="tip depth as a fraction of the working distance"
    )
    axis_cam: tuple[float, float, float] = _f(
        (0.0, -0.55, -0.45), range=(-1.0, 1.0), length=3,
        doc="shaft direction from the tip, home camera frame (OpenCV axes)",
    )
    radius_m: float = _f(0.005, range=(0.001, 0.02), doc="shaft radius (a 10 mm instrument)")
    length_m: float = _f(0.25, range=(0.02, 1.0), doc="shaft length from the tip")

    def check(self, key: str, src: str = "<config>") -> None:
        """Cross-key checks (ConfigError naming ``key``, e.g. ``occluders[0]``)."""
        if self.end_s <= self.start_s:
            raise ConfigError(f"{src}: key '{key}.end_s' = {self.end_s} must be > start_s "
                              f"({self.start_s})")
        if len(self.path_u) != len(self.path_v) or len(self.path_u) < 2:
            raise ConfigError(
                f"{src}: keys '{key}.path_u' and '{key}.path_v' must be lists of the same length "
                f">= 2 (waypoints); got {len(self.path_u)} and {len(self.path_v)}"
            )
        if not np.linalg.norm(self.axis_cam) > 1e-6:
            raise ConfigError(f"{src}: key '{key}.axis_cam' = {list(self.axis_cam)} must not be 0")

    def tip_uv(self, t_s: float) -> tuple[float, float] | None:
        """The tip's normalised image coordinates at ``t_s`` (None: parked, out of the
        abdomen)."""
        if not self.start_s <= t_s <= self.end_s:
            return None
        s = (t_s - self.start_s) / (self.end_s - self.start_s) * (len(self.path_u) - 1)
        i = min(int(s), len(self.path_u) - 2)
        f = s - i
        u = (1 - f) * self.path_u[i] + f * self.path_u[i + 1]
        v = (1 - f) * self.path_v[i] + f * self.path_v[i + 1]
        return float(u), float(v)
