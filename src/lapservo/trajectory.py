"""Reference camera trajectories gamma(s) through a trocar (remote centre of motion).

A laparoscope pivots about the trocar point ``c``. Its pose is given by four numbers
(:class:`RCMPose`): ``pan`` and ``tilt`` (rad) rotate the shaft about the trocar, ``roll`` (rad)
turns it about its own axis, ``depth_m`` is the insertion from the trocar to the tip (camera).

    R_world_scope = R_world_trocar @ Ry(pan) @ Rx(tilt) @ Rz(roll)
    tip           = c + depth_m * R_world_scope[:, 2]
    T_world_cam   = [R_world_scope @ R_scope_cv | tip]          (OpenCV camera axes)

``R_world_trocar`` is the scope frame at the home pose, so the home pose is ``RCMPose(0, 0, 0, d0)``.

Presets (the thesis's two path types, plus hold and waypoints):
- ``hold``: the home pose.
- ``sweep``: the tip moves on a straight segment in the plane normal to the home shaft, through the
  home tip (every point is reachable through the trocar: direction and depth follow from the tip).
- ``circle``: the tip moves on a circle of radius R in that plane, centred on the home tip.
- ``waypoints``: (t_s, pan_deg, tilt_deg, roll_deg, depth_mm) rows, smoothly interpolated.
Time runs over ``duration_s`` and the last pose is held after it. The straight sweep goes out and
back with a cosine profile (the camera starts and ends at rest); the circle starts and ends at the
home tip. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lapservo.geometry import make_T, se3_inv, se3_log
from lapservo.trocar import ScopeSpeedCaps

_CAPS = ScopeSpeedCaps()


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@dataclass(frozen=True)
class RCMPose:
    """Scope pose about the trocar: pan, tilt, roll (rad), insertion depth trocar -> tip (m)."""

    pan: float
    tilt: float
    roll: float
    depth_m: float

    def as_array(self) -> np.ndarray:
        return np.array([self.pan, self.tilt, self.roll, self.depth_m])


@dataclass(frozen=True)
class RCMFrame:
    """Geometry of the pivot: trocar point, home scope orientation, scope optics.

    Args:
        trocar_world: (3,) trocar point c (m).
        R_world_trocar: (3, 3) scope frame at the home pose (+z along the shaft, wrist -> tip).
        R_scope_cv: (3, 3) OpenCV camera frame in the scope frame (oblique optics).
    """

    trocar_world: np.ndarray
    R_world_trocar: np.ndarray
    R_scope_cv: np.ndarray

    @classmethod
    def from_home(
        cls, T_world_cam_home: np.ndarray, R_scope_cv: np.ndarray, trocar_world: np.ndarray
    ) -> RCMFrame:
        """Pivot frame from the home camera pose (OpenCV axes) and the trocar point."""
        R_world_scope = np.asarray(T_world_cam_home)[:3, :3] @ np.asarray(R_scope_cv).T
        return cls(np.asarray(trocar_world, float), R_world_scope, np.asarray(R_scope_cv, float))

    def R_world_scope(self, p: RCMPose) -> np.ndarray:
        return self.R_world_trocar @ _ry(p.pan) @ _rx(p.tilt) @ _rz(p.roll)

    def T_world_cam(self, p: RCMPose) -> np.ndarray:
        """(4, 4) camera pose (OpenCV axes) of an RCM pose."""
        R = self.R_world_scope(p)
        return make_T(R @ self.R_scope_cv, self.trocar_world + p.depth_m * R[:, 2])

    def pose_for_tip(self, tip_world: np.ndarray, roll: float = 0.0) -> RCMPose:
        """RCM pose whose tip is at ``tip_world`` (the shaft passes the trocar by construction)."""
        d = np.asarray(tip_world, float) - self.trocar_world
        depth = float(np.linalg.norm(d))
        if depth < 1e-9:
            raise ValueError("tip position coincides with the trocar point")
        u = self.R_world_trocar.T @ (d / depth)  # shaft direction in the trocar frame
        # u = Ry(pan) Rx(tilt) e_z = (cos(tilt) sin(pan), -sin(tilt), cos(tilt) cos(pan))
        tilt = float(np.arcsin(np.clip(-u[1], -1.0, 1.0)))
        pan = float(np.arctan2(u[0], u[2]))
        return RCMPose(pan, tilt, roll, depth)


@dataclass(frozen=True)
class PlanLimits:
    """Feasibility limits of a plan: LapGym's pan/tilt range +-40 deg, insertion 10-150 mm, and
    the scope speed caps of :class:`lapservo.trocar.ScopeSpeedCaps` (checked per RCM coordinate:
    pan, tilt, roll, insertion)."""

    pan_tilt_max_deg: float = 40.0
    depth_min_m: float = 0.010
    depth_max_m: float = 0.150
    pan_tilt_speed_deg_s: float = _CAPS.pan_tilt_deg_s
    roll_speed_deg_s: float = _CAPS.roll_deg_s
    insertion_speed_m_s: float = _CAPS.insertion_m_s

    @property
    def speed_caps(self) -> ScopeSpeedCaps:
        """These speed caps as a :class:`lapservo.trocar.ScopeSpeedCaps`."""
        return ScopeSpeedCaps(
            self.pan_tilt_speed_deg_s, self.roll_speed_deg_s, self.insertion_speed_m_s
        )


@dataclass
class Trajectory:
    """Time-parametrized reference gamma(t) in RCM coordinates.

    Args:
        frame: the pivot geometry.
        kind: ``hold`` | ``sweep`` | ``circle`` | ``waypoints``.
        duration_s: time for one pass (sweep out-and-back, one full circle); poses are held after.
        home: the home RCM pose.
        amplitude_m: length of the straight sweep / radius of the circle (tip motion, m).
        direction_deg: sweep direction in the plane normal to the home shaft (0 = trocar-frame x).
        waypoints: (K, 5) rows (t_s, pan_deg, tilt_deg, roll_deg, depth_mm), t strictly increasing.
    """

    frame: RCMFrame
    kind: str
    duration_s: float
    home: RCMPose
    amplitude_m: float = 0.01
    direction_deg: float = 0.0
    waypoints: np.ndarray | None = None
    _wp: np.ndarray | None = field(default=None, init=False, repr=False)

    KINDS = ("hold", "sweep", "circle", "waypoints")

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise ValueError(f"trajectory kind {self.kind!r} is not one of {self.KINDS}")
        if not self.duration_s > 0:
            raise ValueError(f"trajectory duration_s must be > 0, got {self.duration_s}")
        if self.kind == "waypoints":
            wp = np.asarray(self.waypoints, dtype=float)
            if wp.ndim != 2 or wp.shape[1] != 5 or wp.shape[0] < 2:
                raise ValueError(
                    "waypoints need >= 2 rows of (t_s, pan_deg, tilt_deg, roll_deg, depth_mm), "
                    f"got shape {wp.shape}"
                )
            if np.any(np.diff(wp[:, 0]) <= 0):
                raise ValueError("waypoint times must be strictly increasing")
            wp = wp.copy()
            wp[:, 1:4] = np.radians(wp[:, 1:4])
            wp[:, 4] /= 1000.0
            self._wp = wp

    def _plane_axes(self) -> tuple[np.ndarray, np.ndarray]:
        R = self.frame.R_world_trocar
        a = np.radians(self.direction_deg)
        return R @ np.array([np.cos(a), np.sin(a), 0.0]), R @ np.array([-np.sin(a), np.cos(a), 0.0])

    def pose(self, t_s: float) -> RCMPose:
        """RCM pose at time ``t_s`` (s >= 0)."""
        s = min(max(float(t_s) / self.duration_s, 0.0), 1.0)
        if self.kind == "hold":
            return self.home
        home_tip = self.frame.T_world_cam(self.home)[:3, 3]
        e1, e2 = self._plane_axes()
        if self.kind == "sweep":
            # Out to home + A e1 and back, cosine profile: zero velocity at both ends.
            off = self.amplitude_m * (0.5 - 0.5 * np.cos(2.0 * np.pi * s))
            return self.frame.pose_for_tip(home_tip + off * e1, roll=self.home.roll)
        if self.kind == "circle":
            # Circle through the home tip: centre at home_tip + R e1, start at the home tip.
            ph = 2.0 * np.pi * s
            p = home_tip + self.amplitude_m * ((1.0 - np.cos(ph)) * e1 + np.sin(ph) * e2)
            return self.frame.pose_for_tip(p, roll=self.home.roll)
        wp = self._wp
        t = min(max(float(t_s), wp[0, 0]), wp[-1, 0])
        k = int(np.clip(np.searchsorted(wp[:, 0], t, side="right") - 1, 0, len(wp) - 2))
        u = (t - wp[k, 0]) / (wp[k + 1, 0] - wp[k, 0])
        u = u * u * (3.0 - 2.0 * u)  # smoothstep: zero velocity at every waypoint
        q = (1.0 - u) * wp[k, 1:] + u * wp[k + 1, 1:]
        return RCMPose(*q)

    def T_world_cam(self, t_s: float) -> np.ndarray:
        """(4, 4) reference camera pose gamma(t) (OpenCV axes)."""
        return self.frame.T_world_cam(self.pose(t_s))

    def twist(self, t_s: float, dt: float = 1e-3) -> np.ndarray:
        """(6,) reference body twist at ``t_s`` in the reference camera frame (central difference)."""
        Ta = self.T_world_cam(max(t_s - dt, 0.0))
        Tb = self.T_world_cam(t_s + dt)
        h = (t_s + dt) - max(t_s - dt, 0.0)
        return se3_log(se3_inv(Ta) @ Tb) / h

    def check(self, limits: PlanLimits, dt: float = 0.02) -> list[str]:
        """Problems with this plan against ``limits`` (empty list if feasible), sampled every dt."""
        ts = np.arange(0.0, self.duration_s + dt / 2, dt)
        q = np.array([self.pose(t).as_array() for t in ts])
        problems = []
        lim = np.radians(limits.pan_tilt_max_deg)
        for i, name in ((0, "pan"), (1, "tilt")):
            worst = float(np.abs(q[:, i]).max())
            if worst > lim + 1e-9:
                problems.append(
                    f"{name} reaches {np.degrees(worst):.1f} deg, allowed +-{limits.pan_tilt_max_deg} deg"
                )
        if q[:, 3].min() < limits.depth_min_m - 1e-9 or q[:, 3].max() > limits.depth_max_m + 1e-9:
            problems.append(
                f"insertion depth spans [{q[:, 3].min() * 1e3:.1f}, {q[:, 3].max() * 1e3:.1f}] mm, "
                f"allowed [{limits.depth_min_m * 1e3:.0f}, {limits.depth_max_m * 1e3:.0f}] mm"
            )
        rate = np.abs(np.diff(q, axis=0)) / dt
        caps = (
            ("pan", 0, np.radians(limits.pan_tilt_speed_deg_s), "deg/s", np.degrees),
            ("tilt", 1, np.radians(limits.pan_tilt_speed_deg_s), "deg/s", np.degrees),
            ("roll", 2, np.radians(limits.roll_speed_deg_s), "deg/s", np.degrees),
            ("insertion", 3, limits.insertion_speed_m_s, "mm/s", lambda x: x * 1e3),
        )
        for name, i, cap, unit, conv in caps:
            if rate[:, i].max() > cap * 1.0001:
                problems.append(
                    f"{name} speed reaches {conv(rate[:, i].max()):.1f} {unit}, cap {conv(cap):.1f} {unit}"
                )
        return problems
