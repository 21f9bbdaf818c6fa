"""Trocar (remote centre of motion) geometry of the laparoscope: the one place for it.

The shaft passes through the trocar point ``c``; of the six camera motions it allows four:
rotations about ``c`` (pan, tilt about axes normal to the shaft, roll about the shaft) and
insertion along the shaft. Twists are the camera's own velocity in its OpenCV frame,
``(vx, vy, vz [m/s], wx, wy, wz [rad/s])``, applied as ``T_world_cam <- T_world_cam @ exp(v dt)``
(docs/method.md conventions).

- :class:`ScopeSpeedCaps`: the scope speed caps (LapGym's values), the single source of them for
  the IK, the plan checks and the closed loop;
- :func:`rcm_twist_basis`: (6, 4) basis of the allowed twists; :func:`trocar_twist`: one of them
  from an angular velocity and an insertion speed;
- :func:`rcm_error_m`: lateral distance of the shaft axis from the trocar;
- :func:`scope_rates` / :func:`cap_scope_speed`: pan/tilt, roll and insertion rates of a twist,
  and a twist scaled down to respect the caps.

Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lapservo.geometry import skew


@dataclass(frozen=True)
class ScopeSpeedCaps:
    """Speed caps of the scope's motion about the trocar (LapGym's values).

    pan_tilt_deg_s: rotation about the axes normal to the shaft (deg/s); roll_deg_s: rotation
    about the shaft (deg/s); insertion_m_s: speed along the shaft (m/s).
    """

    pan_tilt_deg_s: float = 20.0
    roll_deg_s: float = 30.0
    insertion_m_s: float = 0.035

    def __post_init__(self) -> None:
        for key in ("pan_tilt_deg_s", "roll_deg_s", "insertion_m_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < math.inf:
                raise ValueError(f"ScopeSpeedCaps.{key} must be a finite number > 0, got {v!r}")

    def as_si(self) -> tuple[float, float, float]:
        """(pan/tilt rad/s, roll rad/s, insertion m/s)."""
        return (
            math.radians(self.pan_tilt_deg_s),
            math.radians(self.roll_deg_s),
            float(self.insertion_m_s),
        )


def rcm_twist_basis(
    T_world_cam: np.ndarray, trocar_world: np.ndarray, shaft_axis_world: np.ndarray
) -> np.ndarray:
    """(6, 4) basis of the camera twists allowed by a trocar (remote centre of motion).

    Columns: rotations about the trocar point (3, camera-frame angular velocity w, with the linear
    part ``w x r``, r = camera origin minus trocar) and insertion along the shaft (1, the unit
    shaft axis in the camera frame). Any ``B @ u`` keeps the shaft through the trocar to first
    order; ``B @ (w, s)`` equals :func:`trocar_twist` ``(w, s)`` for a unit axis.
    """
    T = np.asarray(T_world_cam, dtype=float)
    R = T[:3, :3]
    r = R.T @ (T[:3, 3] - np.asarray(trocar_world, dtype=float))
    a = R.T @ np.asarray(shaft_axis_world, dtype=float)
    a = a / np.linalg.norm(a)
    B = np.zeros((6, 4))
    B[:3, :3] = -skew(r)  # w x r = -r x w
    B[3:, :3] = np.eye(3)
    B[:3, 3] = a
    return B


def trocar_twist(
    T_world_cam: np.ndarray,
    trocar_world: np.ndarray,
    shaft_axis_world: np.ndarray,
    w_cam: np.ndarray,
    insertion_m_s: float = 0.0,
) -> np.ndarray:
    """Camera twist (6,) (OpenCV camera frame) that rotates the scope about the trocar point by
    the angular velocity ``w_cam`` (3,) rad/s (camera frame) and inserts it by
    ``insertion_m_s`` along the shaft.

    ``v = w x r + insertion a``, with r the camera origin relative to the trocar and a the shaft
    axis, both in the camera frame (``shaft_axis_world`` is used as given: pass a unit vector);
    ``B @ (w, insertion)`` of :func:`rcm_twist_basis`. The instantaneous motion keeps the shaft
    on the trocar exactly. Held constant over a finite time it still does when there is no
    insertion or ``w`` is along the shaft; a constant body twist that tilts and inserts at once
    leaves the trocar at second order in time (r changes while ``w x r`` stays frozen), so
    rebuild it every period.
    """
    T = np.asarray(T_world_cam, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    r = R.T @ (p - np.asarray(trocar_world, dtype=float))
    a = R.T @ np.asarray(shaft_axis_world, dtype=float)
    w = np.asarray(w_cam, dtype=float)
    return np.concatenate([np.cross(w, r) + float(insertion_m_s) * a, w])


def rcm_error_m(T_world_cam: np.ndarray, R_scope_cv: np.ndarray, trocar_world: np.ndarray) -> float:
    """Lateral distance (m) of the shaft axis from the trocar point.

    The shaft axis is the scope frame's +z through the camera origin (the tip);
    ``R_scope_cv`` (3, 3) is the camera frame in the scope frame (oblique optics,
    ``lapservo.scene.laparoscope.R_scope_cv``).
    """
    T = np.asarray(T_world_cam, dtype=float)
    axis = (T[:3, :3] @ np.asarray(R_scope_cv, dtype=float).T)[:, 2]
    d = np.asarray(trocar_world, dtype=float) - T[:3, 3]
    return float(np.linalg.norm(d - (d @ axis) * axis))


def scope_rates(twist_cam: np.ndarray, B: np.ndarray) -> tuple[float, float, float]:
    """(pan/tilt rad/s, roll rad/s, insertion m/s) of a camera twist about the trocar.

    ``B``: :func:`rcm_twist_basis` at the current pose (its last column is the unit shaft axis
    in the camera frame). The twist is written as ``B u`` in the least-squares sense
    (``u = (w_cam, insertion)``; exact for a feasible twist); roll is the component of ``w_cam``
    along the shaft (signed), pan/tilt the norm of the rest (>= 0), insertion is signed
    (> 0 deeper).
    """
    B = np.asarray(B, dtype=float)
    u = np.linalg.lstsq(B, np.asarray(twist_cam, dtype=float), rcond=None)[0]  # (w_cam, insertion)
    a = B[:3, 3]
    w_roll = float(u[:3] @ a)
    w_pan_tilt = float(np.linalg.norm(u[:3] - w_roll * a))
    return w_pan_tilt, w_roll, float(u[3])


def cap_scope_speed(
    twist_cam: np.ndarray, B: np.ndarray, caps: ScopeSpeedCaps | Sequence[float]
) -> np.ndarray:
    """``twist_cam`` scaled down (direction kept) so that its :func:`scope_rates` respect the
    caps; a twist already within them is returned unchanged (as a new array).

    ``caps``: a :class:`ScopeSpeedCaps`, or (pan/tilt rad/s, roll rad/s, insertion m/s). The
    pan/tilt cap bounds the norm of the rotation normal to the shaft (stricter than a cap per
    axis, as the IK's limit uses).
    """
    c = caps.as_si() if isinstance(caps, ScopeSpeedCaps) else tuple(float(x) for x in caps)
    if len(c) != 3 or not all(x > 0 for x in c):
        raise ValueError(f"caps must be 3 positive numbers (rad/s, rad/s, m/s), got {caps!r}")
    v = np.asarray(twist_cam, dtype=float)
    pan_tilt, roll, insertion = scope_rates(v, B)
    ratio = max(pan_tilt / c[0], abs(roll) / c[1], abs(insertion) / c[2], 1.0)
    return v / ratio
