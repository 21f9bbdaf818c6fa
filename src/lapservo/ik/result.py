"""What one IK period returns (:class:`IKResult`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.scene.arm_config import JOINT_NAMES


@dataclass(frozen=True)
class IKResult:
    """One IK period. Angles rad, speeds rad/s, lengths m; poses are world frame, OpenCV axes.

    ``q_cmd`` is the joint target at the end of the period and ``qd_cmd`` the constant speed
    that reaches it from ``q_start``; drive the actuators with :meth:`q_target_at` (position)
    and ``qd_cmd`` (velocity feed-forward) at every physics step of the period.
    """

    q_start: np.ndarray
    q_cmd: np.ndarray
    qd_cmd: np.ndarray
    dt: float
    rcm_error_m: float
    rcm_error_start_m: float
    insertion_depth_m: float
    T_world_cam: np.ndarray
    T_world_cam_start: np.ndarray
    twist_cam_realized: np.ndarray
    scope_rates: np.ndarray
    keep_out_distance_m: float
    solve_time_s: float
    joint_names: tuple[str, ...] = JOINT_NAMES

    def q_target_at(self, t_since_start_s: float) -> np.ndarray:
        """(6,) position target at ``t`` seconds into the period (linear, clamped to [0, dt])."""
        t = min(max(float(t_since_start_s), 0.0), self.dt)
        return self.q_start + self.qd_cmd * t

    def q_targets_at(self, t_since_start_s: np.ndarray) -> np.ndarray:
        """(n, 6) :meth:`q_target_at` at each of (n,) times, the same numbers in one array."""
        t = np.minimum(np.maximum(np.asarray(t_since_start_s, float), 0.0), self.dt)
        return self.q_start[None, :] + self.qd_cmd[None, :] * t[:, None]
