"""Differential IK of the arm-held laparoscope through a trocar (mink on the arm-only model).

One control period: given the measured joint angles ``q`` and a commanded camera twist
``twist_cam`` (OpenCV camera frame, CONVENTIONS.md: ``T_world_cam <- T_world_cam @ exp(v dt)``),
:meth:`ScopeIK.step` solves one mink QP and returns joint targets plus the joint-speed
feed-forward for the position + velocity actuators of :mod:`lapservo.scene.arm`.

The QP (``dq`` over the 6 arm joints, ``v = dq / dt``):

- tasks (least squares): :class:`RcmTask` (trocar / remote centre of motion, heavy cost), a
  ``mink.FrameTask`` on the camera site whose target is the current camera pose moved by
  ``twist_cam * dt``, a tiny posture regularizer;
- limits (hard, linear inequalities): joint ranges (``mink.ConfigurationLimit``), joint speeds
  (``mink.VelocityLimit``), scope speed caps :class:`ScopeSpeedLimit` (20 deg/s pan/tilt, 30 deg/s
  roll, 35 mm/s insertion: LapGym's values, ../shared/PARAMETERS.md), the insertion-depth range
  :class:`InsertionDepthLimit` (10-150 mm, PARAMETERS.md) and :class:`KeepOutLimit` (tip and
  shaft points stay outside caller-given half-spaces / spheres, e.g. around the liver).

Twists that the trocar forbids (lateral camera translation without the matching rotation) are
realized in the least-squares sense: the camera gets the closest RCM-feasible motion. Use
:func:`trocar_twist` to build exactly feasible twists (rotation about the trocar + insertion).

Frames: everything the caller passes or gets back is in the world frame of the scene; the arm's
base frame (pedestal foot) sits at ``T_world_base``. Scope frame: origin at the shaft base site,
+z along the shaft towards the tip (lapservo.scene.laparoscope).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import mink
import mujoco
import numpy as np

from lapservo.camera import R_MJ_CV, R_world_mj_from_cv, T_world_cam_from_mujoco
from lapservo.geometry import make_T, se3_exp, se3_inv, se3_log, skew
from lapservo.scene.arm import (
    CAM_SITE_NAME,
    JOINT_NAMES,
    SCOPE_BODY_NAME,
    SHAFT_BASE_SITE_NAME,
    TIP_SITE_NAME,
    ArmConfig,
    build_arm_only_model,
    home_qpos,
    joint_ranges,
)

# --------------------------------------------------------------------------------------------
# Configuration


@dataclass(frozen=True)
class IKConfig:
    """Costs, gains and caps of :class:`ScopeIK` (SI units; speeds per second).

    Caps from ../shared/PARAMETERS.md ("Laparoscope and trocar"): pan/tilt 20 deg/s, roll
    30 deg/s, insertion 35 mm/s (LapGym), insertion depth 10-150 mm. Costs are relative: the RCM
    task (per metre of lateral error) outweighs the camera task (per metre and per radian /
    ``orientation_scale_m``) by ``rcm_cost / cam_position_cost`` = 1e3, so an infeasible twist
    leaks into the trocar at about 1e-6 of its size. The posture task (towards home) is only a
    regularizer and must stay tiny: at 1e-3 it pulled the camera 0.1 deg / 0.14 mm off an
    open-loop reference path within 3 s; at 1e-6 the drift is 0.017 deg / 0.04 mm.
    """

    pan_tilt_speed_max_deg_s: float = 20.0
    roll_speed_max_deg_s: float = 30.0
    insertion_speed_max_m_s: float = 0.035
    insertion_range_m: tuple[float, float] = (0.010, 0.150)
    rcm_cost: float = 1000.0
    rcm_gain: float = 1.0
    cam_position_cost: float = 1.0
    cam_orientation_cost: float = 0.1
    posture_cost: float = 1e-6
    damping: float = 1e-8
    joint_limit_gain: float = 0.5
    joint_limit_margin_rad: float = 0.02
    limit_gain: float = 0.5
    joint_accel_max_rad_s2: float = 3.0
    carry_max_m: float = 0.002
    carry_max_deg: float = 1.0
    keep_out_margin_m: float = 0.005
    keep_out_escape_speed_m_s: float = 0.01
    solver: str = "daqp"
    joint_range_override: dict = field(default_factory=dict, hash=False, compare=False)

    def __post_init__(self) -> None:
        def pos(key: str, hi: float = math.inf) -> None:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= hi:
                raise ValueError(f"IKConfig.{key} must be a number in (0, {hi}], got {v!r}")

        for key in ("pan_tilt_speed_max_deg_s", "roll_speed_max_deg_s"):
            pos(key, 360.0)
        pos("insertion_speed_max_m_s", 1.0)
        for key in ("rcm_cost", "cam_position_cost", "cam_orientation_cost", "posture_cost"):
            pos(key)
        for key in ("rcm_gain", "joint_limit_gain", "limit_gain"):
            pos(key, 1.0)
        pos("damping")
        pos("joint_accel_max_rad_s2", 1000.0)
        pos("carry_max_m", 0.05)
        pos("carry_max_deg", 30.0)
        pos("keep_out_margin_m", 0.1)
        pos("keep_out_escape_speed_m_s", 1.0)
        if not 0 <= self.joint_limit_margin_rad < 0.5:
            raise ValueError(
                f"IKConfig.joint_limit_margin_rad must be in [0, 0.5), "
                f"got {self.joint_limit_margin_rad!r}"
            )
        lo, hi = (float(x) for x in self.insertion_range_m)
        if not 0.0 <= lo < hi <= 0.5:
            raise ValueError(
                f"IKConfig.insertion_range_m must be (min, max) with 0 <= min < max <= 0.5 m, "
                f"got {self.insertion_range_m!r}"
            )
        object.__setattr__(self, "insertion_range_m", (lo, hi))
        for name, rng in self.joint_range_override.items():
            if name not in JOINT_NAMES or len(rng) != 2 or not rng[0] < rng[1]:
                raise ValueError(
                    f"IKConfig.joint_range_override[{name!r}] = {rng!r}: keys must be one of "
                    f"{JOINT_NAMES}, values (lo, hi) rad with lo < hi"
                )
        if self.solver not in __import__("qpsolvers").available_solvers:
            raise ValueError(
                f"IKConfig.solver {self.solver!r} is not installed; available: "
                f"{__import__('qpsolvers').available_solvers}"
            )


# --------------------------------------------------------------------------------------------
# Keep-out regions


@dataclass(frozen=True)
class HalfSpace:
    """Allowed side ``normal . (p - point) >= 0`` (world frame, metres). ``normal`` is unit."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """(distance to the boundary, positive when allowed; its gradient (3,))."""
        n = np.asarray(self.normal, float)
        n = n / np.linalg.norm(n)
        return float(n @ (np.asarray(p) - np.asarray(self.point, float))), n

    def transformed(self, T: np.ndarray) -> HalfSpace:
        """This region in another frame: ``T`` maps world points into that frame."""
        return HalfSpace(
            tuple(T[:3, :3] @ np.asarray(self.point, float) + T[:3, 3]),
            tuple(T[:3, :3] @ np.asarray(self.normal, float)),
        )


@dataclass(frozen=True)
class Sphere:
    """Forbidden ball ``|p - center| < radius`` (world frame, metres)."""

    center: tuple[float, float, float]
    radius: float

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        d = np.asarray(p) - np.asarray(self.center, float)
        r = float(np.linalg.norm(d))
        grad = d / r if r > 1e-12 else np.array([0.0, 0.0, 1.0])
        return r - float(self.radius), grad

    def transformed(self, T: np.ndarray) -> Sphere:
        return Sphere(tuple(T[:3, :3] @ np.asarray(self.center, float) + T[:3, 3]), self.radius)


@dataclass(frozen=True)
class Ellipsoid:
    """Forbidden ellipsoid ``|diag(1/radii) R^T (p - center)| < 1`` (world frame, metres).

    ``R`` (3, 3) holds the principal axes as columns. Signed distance used:
    ``phi = r_min (k - 1)`` with ``k`` that scaled norm: exact along the smallest axis and never
    more than the true distance outside (the norm grows at most ``1 / r_min`` per metre), so
    ``phi >= margin`` guarantees the true clearance; along the longest axis the scope stops up to
    ``r_max / r_min`` times the margin away.
    """

    center: tuple[float, float, float]
    radii: tuple[float, float, float]
    R: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def enclosing(cls, points: np.ndarray, pad_m: float = 0.0) -> Ellipsoid:
        """Smallest ellipsoid along the points' principal axes (PCA) that contains all of
        ``points`` (N, 3), grown by ``pad_m`` on every radius (e.g. around the liver)."""
        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 4:
            raise ValueError(f"points must be (N >= 4, 3), got shape {P.shape}")
        c = P.mean(axis=0)
        _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
        R = Vt.T
        if np.linalg.det(R) < 0:
            R[:, 2] *= -1
        local = (P - c) @ R
        half = np.abs(local).max(axis=0)
        k = np.linalg.norm(local / half, axis=1).max()  # scale that makes every point inside
        radii = half * k + float(pad_m)
        return cls(tuple(c), tuple(radii), tuple(map(tuple, R)))

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        R, r = np.asarray(self.R, float), np.asarray(self.radii, float)
        y = R.T @ (np.asarray(p) - np.asarray(self.center, float)) / r
        k = float(np.linalg.norm(y))
        r_min = float(r.min())
        if k < 1e-12:
            return -r_min, R[:, int(np.argmin(r))]
        grad = r_min * (R @ (y / r)) / k
        return r_min * (k - 1.0), grad

    def transformed(self, T: np.ndarray) -> Ellipsoid:
        R = T[:3, :3] @ np.asarray(self.R, float)
        c = T[:3, :3] @ np.asarray(self.center, float) + T[:3, 3]
        return Ellipsoid(tuple(c), self.radii, tuple(map(tuple, R)))


Region = HalfSpace | Sphere | Ellipsoid


# --------------------------------------------------------------------------------------------
# Trocar geometry shared by the task and the limits


def _shaft_state(configuration: mink.Configuration, trocar: np.ndarray):
    """Shaft frame quantities: r = R^T (p0 - c) (3,), body Jacobian of the shaft frame (6, nv),
    and the Jacobian of r (3, nv).

    p0, R: position / orientation of the shaft-base site (z along the shaft); c: trocar.
    ``d/dt r = v_b + skew(r) w_b`` with (v_b, w_b) the shaft frame's body twist.
    """
    model, data = configuration.model, configuration.data
    sid = model.site(SHAFT_BASE_SITE_NAME).id
    R = data.site_xmat[sid].reshape(3, 3)
    r = R.T @ (data.site_xpos[sid] - trocar)
    J_b = configuration.get_frame_jacobian(SHAFT_BASE_SITE_NAME, "site")
    J_r = J_b[:3] + skew(r) @ J_b[3:]
    return r, J_b, J_r


class RcmTask(mink.Task):
    """Remote centre of motion: the shaft passes through the trocar point ``c``.

    Error ``e = B (x - c)`` (2,), metres, with x the shaft-axis point nearest c and
    ``B = [x_s; y_s]`` the shaft frame's axes normal to the shaft, so
    ``e = (R^T (p0 - c))[:2]``. Jacobian ``(v_b + skew(r) w_b)[:2]`` (see :func:`_shaft_state`).
    """

    k = 2

    def __init__(self, trocar_base: np.ndarray, cost: float, gain: float = 1.0):
        super().__init__(cost=np.full(2, float(cost)), gain=gain)
        self.trocar = np.asarray(trocar_base, dtype=float).copy()

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        model, data = configuration.model, configuration.data
        sid = model.site(SHAFT_BASE_SITE_NAME).id
        R = data.site_xmat[sid].reshape(3, 3)
        return (R.T @ (data.site_xpos[sid] - self.trocar))[:2]

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return _shaft_state(configuration, self.trocar)[2][:2]


class ScopeSpeedLimit(mink.Limit):
    """Caps on the scope's motion about the trocar per control period.

    Shaft-frame body angular rates ``|w_x|, |w_y| <= pan_tilt`` (pan and tilt, each axis),
    ``|w_z| <= roll``, and the insertion rate ``|d r_z / dt| <= insertion`` (m/s).
    The QP sees the caps times ``headroom`` (0.97): the constraint is linear in dq, and the
    finite motion over one period differs from it at second order (measured up to 1.6 % at
    full pan + insertion), so the realized rates stay under the nominal caps.
    """

    headroom = 0.97

    def __init__(self, trocar_base: np.ndarray, pan_tilt: float, roll: float, insertion: float):
        self.trocar = np.asarray(trocar_base, dtype=float).copy()
        self.caps = np.array([pan_tilt, pan_tilt, roll, insertion], dtype=float) * self.headroom

    def rates_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """(4, nv): (pan rate, tilt rate, roll rate [rad/s], insertion rate [m/s]) per dq/dt."""
        _, J_b, J_r = _shaft_state(configuration, self.trocar)
        return np.vstack([J_b[3:6], J_r[2:3]])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        A = self.rates_jacobian(configuration)
        return mink.Constraint(G=np.vstack([A, -A]), h=np.tile(self.caps * dt, 2))


class InsertionDepthLimit(mink.Limit):
    """``d_min <= d <= d_max`` with d the trocar-to-tip distance along the shaft (metres).

    ``d = L_shaft + r_z`` (r from :func:`_shaft_state`), linearized with a gain (velocity
    damper): ``J_d dq <= g (d_max - d)`` and ``-J_d dq <= g (d - d_min)``.
    """

    def __init__(
        self,
        trocar_base,
        shaft_length_m: float,
        d_min: float,
        d_max: float,
        gain: float,
        recover_speed_m_s: float = 0.03,
    ):
        self.trocar = np.asarray(trocar_base, dtype=float).copy()
        self.L, self.d_min, self.d_max, self.gain = shaft_length_m, d_min, d_max, gain
        self.recover = recover_speed_m_s

    def depth(self, configuration: mink.Configuration) -> float:
        model, data = configuration.model, configuration.data
        sid = model.site(SHAFT_BASE_SITE_NAME).id
        R = data.site_xmat[sid].reshape(3, 3)
        return float(self.L + (R.T @ (data.site_xpos[sid] - self.trocar))[2])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        r, _, J_r = _shaft_state(configuration, self.trocar)
        d = self.L + r[2]
        J_d = J_r[2:3]
        h = np.array([self.gain * (self.d_max - d), self.gain * (d - self.d_min)])
        # Outside the range: come back at most at recover_speed (under the insertion speed
        # cap, so the QP stays feasible).
        h = np.maximum(h, -self.recover * dt)
        return mink.Constraint(G=np.vstack([J_d, -J_d]), h=h)


class JointAccelerationLimit(mink.Limit):
    """``|v - v_prev| <= a_max dt`` per joint, with ``v_prev`` the previous period's speed.

    Keeps the speed command continuous enough that the position + velocity actuators never
    saturate (a speed step of dv asks ``kd dv`` of torque at once); see docs/robot.md.
    """

    def __init__(self, nv: int, accel_max: np.ndarray):
        self.a_max = np.asarray(accel_max, dtype=float)
        self.v_prev = np.zeros(nv)
        self._G = np.vstack([np.eye(nv), -np.eye(nv)])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        del configuration
        up = (self.v_prev + self.a_max * dt) * dt
        down = -(self.v_prev - self.a_max * dt) * dt
        return mink.Constraint(G=self._G, h=np.concatenate([up, down]))


class KeepOutLimit(mink.Limit):
    """Points of the scope stay ``margin`` outside every region (velocity damper per pair).

    Points: the tip and shaft points ``tip - s a`` for ``s`` in ``offsets_m`` (a = shaft axis).
    Row per (point, region): ``-n^T J_p dq <= max(g (phi - margin), -escape dt)``; the floor
    bounds how fast an already-violating point is pushed out (keeps the QP feasible).
    """

    def __init__(
        self,
        regions: Sequence[Region],
        offsets_m: Sequence[float],
        margin_m: float,
        gain: float,
        escape_speed_m_s: float,
    ):
        self.regions = tuple(regions)
        self.offsets = tuple(float(s) for s in offsets_m)
        self.margin, self.gain, self.escape = margin_m, gain, escape_speed_m_s
        self._jp = None

    def points(self, configuration: mink.Configuration) -> np.ndarray:
        """(P, 3) checked points in the arm-base frame."""
        model, data = configuration.model, configuration.data
        tip = data.site_xpos[model.site(TIP_SITE_NAME).id]
        a = data.site_xmat[model.site(TIP_SITE_NAME).id].reshape(3, 3)[:, 2]
        return np.array([tip - s * a for s in self.offsets])

    def distances(self, configuration: mink.Configuration) -> np.ndarray:
        """(P, R) signed distances (m) of the points to the regions (positive = allowed)."""
        pts = self.points(configuration)
        return np.array([[reg.signed_distance(p)[0] for reg in self.regions] for p in pts])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        if not self.regions:
            return mink.Constraint()
        model, data = configuration.model, configuration.data
        body = model.body(SCOPE_BODY_NAME).id
        if self._jp is None:
            self._jp = np.zeros((3, model.nv))
        G, h = [], []
        for p in self.points(configuration):
            mujoco.mj_jac(model, data, self._jp, None, p, body)
            for reg in self.regions:
                phi, n = reg.signed_distance(p)
                G.append(-(n @ self._jp))
                h.append(max(self.gain * (phi - self.margin), -self.escape * dt))
        return mink.Constraint(G=np.array(G), h=np.array(h))


# --------------------------------------------------------------------------------------------
# Result and solver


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


def trocar_twist(
    T_world_cam: np.ndarray,
    trocar_world: np.ndarray,
    shaft_axis_world: np.ndarray,
    w_cam: np.ndarray,
    insertion_m_s: float = 0.0,
) -> np.ndarray:
    """Camera twist (6,) (OpenCV camera frame) that rotates the scope about the trocar point by
    the angular velocity ``w_cam`` (3,) rad/s (camera frame) and inserts it by
    ``insertion_m_s`` along the shaft: exactly feasible through the trocar, for all time.

    ``v = w x r + insertion a``, with r the camera origin relative to the trocar and a the shaft
    axis, both in the camera frame.
    """
    T = np.asarray(T_world_cam, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    r = R.T @ (p - np.asarray(trocar_world, dtype=float))
    a = R.T @ np.asarray(shaft_axis_world, dtype=float)
    w = np.asarray(w_cam, dtype=float)
    return np.concatenate([np.cross(w, r) + float(insertion_m_s) * a, w])


class ScopeIK:
    """mink differential IK of the laparoscope camera through a trocar.

    Stateful while a run continues (``q`` within ``RESET_JUMP_RAD`` of the previous ``q_cmd``):

    - the joint-acceleration cap starts from the previous period's speed command;
    - the twist moves the camera from the pose commanded last period (the IK's
      ``T_world_cam``), not from the measured one, so that the arm's tracking lag does not
      accumulate over a run (0.68 deg / 0.55 mm off an open-loop reference path after 3 s
      otherwise);
    - plus the last period's linearization shortfall (the camera motion the QP predicted,
      ``J dq``, minus the motion ``q_cmd`` really gives), clipped to ``carry_max_m`` /
      ``carry_max_deg``. Only this second-order part is carried: what the caps or the trocar
      refuse of a twist is dropped, never wound up.

    The linearization point and the trocar error are always the measured ``q``. A ``q`` further
    away (a new run, a plan check before the run) starts afresh; :meth:`reset` does so too.

    Args:
        arm_cfg: the arm (same config as the scene's arm).
        trocar_world: (3,) trocar point, world frame (m).
        ik_cfg: costs, caps and limits (:class:`IKConfig`).
        keep_out: regions (world frame) that the tip and the inserted shaft must not enter.
        keep_out_offsets_m: shaft points checked against ``keep_out``, as distances behind the tip.
        T_world_base: (4, 4) pose of the arm's base frame (pedestal foot) in the world.

    Joint vectors are ordered as :attr:`joint_names` (the arm's local names; in a scene, map
    them with ``lapservo.scene.arm.arm_handles``).
    """

    RESET_JUMP_RAD = 0.05

    def __init__(
        self,
        arm_cfg: ArmConfig | None,
        trocar_world: np.ndarray,
        ik_cfg: IKConfig | None = None,
        keep_out: Sequence[Region] = (),
        keep_out_offsets_m: Sequence[float] = (0.0, 0.01, 0.03),
        T_world_base: np.ndarray | None = None,
    ):
        self.arm_cfg = arm_cfg or ArmConfig()
        self.cfg = ik_cfg or IKConfig()
        self.T_world_base = np.eye(4) if T_world_base is None else np.asarray(T_world_base, float)
        self.T_base_world = se3_inv(self.T_world_base)
        trocar_world = np.asarray(trocar_world, dtype=float)
        if trocar_world.shape != (3,) or not np.isfinite(trocar_world).all():
            raise ValueError(f"trocar_world must be 3 finite numbers (m), got {trocar_world!r}")
        self.trocar_world = trocar_world.copy()
        self.trocar_base = self.T_base_world[:3, :3] @ trocar_world + self.T_base_world[:3, 3]

        self.model = build_arm_only_model(self.arm_cfg)
        self.q_home = home_qpos(self.arm_cfg)
        lo, hi = joint_ranges(self.arm_cfg, self.q_home)
        for name, (a, b) in self.cfg.joint_range_override.items():
            i = JOINT_NAMES.index(name)
            lo[i], hi[i] = float(a), float(b)
        self.q_lower, self.q_upper = lo, hi
        # The IK sees every joint as limited (continuous joints: home +- span, as the actuators).
        self.model.jnt_limited[:] = 1
        self.model.jnt_range[:] = np.column_stack([lo, hi])
        self.configuration = mink.Configuration(self.model, self.q_home.copy())

        c = self.cfg
        self.rcm_task = RcmTask(self.trocar_base, cost=c.rcm_cost, gain=c.rcm_gain)
        self.cam_task = mink.FrameTask(
            CAM_SITE_NAME,
            "site",
            position_cost=c.cam_position_cost,
            orientation_cost=c.cam_orientation_cost,
            gain=1.0,
        )
        self.posture_task = mink.PostureTask(self.model, cost=c.posture_cost)
        self.posture_task.set_target(self.q_home)
        # converge_to_trocar has only the RCM task besides: a firmer posture pull fixes its
        # 4-dimensional null space.
        self._converge_posture = mink.PostureTask(self.model, cost=1e-3)
        self._converge_posture.set_target(self.q_home)
        self.speed_limit = ScopeSpeedLimit(
            self.trocar_base,
            pan_tilt=math.radians(c.pan_tilt_speed_max_deg_s),
            roll=math.radians(c.roll_speed_max_deg_s),
            insertion=c.insertion_speed_max_m_s,
        )
        self.depth_limit = InsertionDepthLimit(
            self.trocar_base,
            self.arm_cfg.scope_length_m,
            *c.insertion_range_m,
            c.limit_gain,
            recover_speed_m_s=0.8 * c.insertion_speed_max_m_s,
        )
        self.keep_out_world = tuple(keep_out)
        self.keep_out_limit = KeepOutLimit(
            [r.transformed(self.T_base_world) for r in keep_out],
            keep_out_offsets_m,
            c.keep_out_margin_m,
            c.limit_gain,
            c.keep_out_escape_speed_m_s,
        )
        self.limits = [
            mink.ConfigurationLimit(
                self.model, gain=c.joint_limit_gain, min_distance_from_limits=0.0
            ),
            mink.VelocityLimit(
                self.model, dict(zip(JOINT_NAMES, self.arm_cfg.joint_speed_max(), strict=True))
            ),
            self.speed_limit,
            self.depth_limit,
        ]
        if keep_out:
            self.limits.append(self.keep_out_limit)
        self.accel_limit = JointAccelerationLimit(
            self.model.nv, np.full(self.model.nv, c.joint_accel_max_rad_s2)
        )
        self.n_accel_fallbacks = 0
        self._last_q_cmd: np.ndarray | None = None
        self._last_T_cmd: np.ndarray | None = None
        self._carry = np.zeros(6)
        self.tasks = [self.rcm_task, self.cam_task, self.posture_task]

    # ---------------------------------------------------------------- queries at a configuration

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    def _update(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.isfinite(q).all():
            raise ValueError(f"q must be 6 finite joint angles (rad), got {q!r}")
        self.configuration.update(q)

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """(4, 4) T_world_cam (OpenCV axes) at joint angles ``q``."""
        self._update(q)
        return self._T_world_cam()

    def _T_world_cam(self) -> np.ndarray:
        d, sid = self.configuration.data, self.model.site(CAM_SITE_NAME).id
        return self.T_world_base @ T_world_cam_from_mujoco(d.site_xpos[sid], d.site_xmat[sid])

    def rcm_error(self, q: np.ndarray) -> float:
        """Lateral distance (m) of the shaft axis from the trocar at ``q``."""
        self._update(q)
        return float(np.linalg.norm(self.rcm_task.compute_error(self.configuration)))

    def insertion_depth(self, q: np.ndarray) -> float:
        """Trocar-to-tip distance along the shaft (m) at ``q``."""
        self._update(q)
        return self.depth_limit.depth(self.configuration)

    def scope_geometry(self, q: np.ndarray) -> dict:
        """World-frame ``tip`` (3,), ``shaft_axis`` (3,), ``T_world_cam`` (4, 4) at ``q``."""
        self._update(q)
        d, m = self.configuration.data, self.model
        tid = m.site(TIP_SITE_NAME).id
        R, t = self.T_world_base[:3, :3], self.T_world_base[:3, 3]
        return {
            "tip": R @ d.site_xpos[tid] + t,
            "shaft_axis": R @ d.site_xmat[tid].reshape(3, 3)[:, 2],
            "T_world_cam": self._T_world_cam(),
        }

    def feasible_twist(self, q: np.ndarray, w_cam: np.ndarray, insertion_m_s: float = 0.0):
        """:func:`trocar_twist` at joint angles ``q`` (rotation about the trocar + insertion)."""
        g = self.scope_geometry(q)
        return trocar_twist(
            g["T_world_cam"], self.trocar_world, g["shaft_axis"], w_cam, insertion_m_s
        )

    # ---------------------------------------------------------------------------- the IK step

    def step(self, q: np.ndarray, twist_cam: np.ndarray, dt: float) -> IKResult:
        """One IK period of ``dt`` seconds from joint angles ``q`` (6,) towards the camera twist
        ``twist_cam`` (6,) = (vx, vy, vz [m/s], wx, wy, wz [rad/s]), OpenCV camera frame."""
        t0 = time.perf_counter()
        twist = np.asarray(twist_cam, dtype=float)
        if twist.shape != (6,) or not np.isfinite(twist).all():
            raise ValueError(f"twist_cam must be 6 finite numbers (m/s, rad/s), got {twist!r}")
        if not (isinstance(dt, (int, float)) and 0 < dt <= 1.0):
            raise ValueError(f"dt must be in (0, 1] s, got {dt!r}")
        q = np.asarray(q, dtype=float)
        self._update(q)
        if (
            self._last_q_cmd is not None
            and np.abs(q - self._last_q_cmd).max() > self.RESET_JUMP_RAD
        ):
            self.reset()  # not a continuation of the previous period: start the ramp from rest
        continuing = self._last_q_cmd is not None
        conf = self.configuration
        T_start = self._T_world_cam()
        rcm_start = float(np.linalg.norm(self.rcm_task.compute_error(conf)))
        # Camera target: the pose this IK commanded last period (when continuing; else the
        # measured one) moved by the twist. Planning from the measured q but aiming from the
        # commanded pose keeps the arm's tracking lag from adding up period after period.
        if continuing:
            # plus the last period's linearization shortfall (bounded; caps and the trocar's
            # refusals are not carried: they are not part of it)
            T_from = self._last_T_cmd @ se3_exp(self._carry)
        else:
            T_from = T_start
        T_target_world = T_from @ se3_exp(twist * dt)
        T_target_cv = self.T_base_world @ T_target_world
        T_target_site = make_T(R_world_mj_from_cv(T_target_cv[:3, :3]), T_target_cv[:3, 3])
        self.cam_task.set_target(mink.SE3.from_matrix(T_target_site))
        try:
            v = mink.solve_ik(
                conf,
                self.tasks,
                dt,
                solver=self.cfg.solver,
                damping=self.cfg.damping,
                limits=[*self.limits, self.accel_limit],
            )
        except mink.NoSolutionFound:
            # The acceleration cap conflicts with a position-type limit (joint range, depth,
            # keep-out) that needs a hard stop: those win; counted in n_accel_fallbacks.
            self.n_accel_fallbacks += 1
            try:
                v = mink.solve_ik(
                    conf,
                    self.tasks,
                    dt,
                    solver=self.cfg.solver,
                    damping=self.cfg.damping,
                    limits=self.limits,
                )
            except mink.NoSolutionFound as exc:
                raise RuntimeError(
                    "ScopeIK: no joint motion satisfies the limits at this q: " + self.diagnose(q)
                ) from exc
        self.accel_limit.v_prev = v.copy()
        rates = self.speed_limit.rates_jacobian(conf) @ v
        J_cam_site = conf.get_frame_jacobian(CAM_SITE_NAME, "site")  # body, MuJoCo axes
        q_cmd = conf.integrate(v, dt)
        self._last_q_cmd = q_cmd.copy()
        conf.update(q_cmd)
        T_end = self._T_world_cam()
        self._last_T_cmd = T_end.copy()
        # Linearization shortfall: the camera motion the QP predicted (J dq, at the measured q)
        # minus the one that q_cmd really gives; both OpenCV camera frame at the period start.
        xi_pred = np.concatenate([R_MJ_CV @ (J_cam_site[:3] @ v), R_MJ_CV @ (J_cam_site[3:] @ v)])
        xi_real = se3_log(se3_inv(T_start) @ T_end) / dt
        self._carry = self._bounded_carry((xi_pred - xi_real) * dt)
        keep = (
            float(self.keep_out_limit.distances(conf).min())
            if self.keep_out_limit.regions
            else math.inf
        )
        return IKResult(
            q_start=q.copy(),
            q_cmd=q_cmd,
            qd_cmd=v,
            dt=float(dt),
            rcm_error_m=float(np.linalg.norm(self.rcm_task.compute_error(conf))),
            rcm_error_start_m=rcm_start,
            insertion_depth_m=self.depth_limit.depth(conf),
            T_world_cam=T_end,
            T_world_cam_start=T_start,
            twist_cam_realized=se3_log(se3_inv(T_start) @ T_end) / dt,
            scope_rates=rates,
            keep_out_distance_m=keep,
            solve_time_s=time.perf_counter() - t0,
        )

    def diagnose(self, q: np.ndarray) -> str:
        """Which limits ``q`` violates (joint ranges, insertion depth, keep-out), as text."""
        self._update(q)
        out = []
        for i, name in enumerate(JOINT_NAMES):
            if not self.q_lower[i] <= q[i] <= self.q_upper[i]:
                out.append(
                    f"{name} = {q[i]:.3f} rad outside [{self.q_lower[i]:.3f}, "
                    f"{self.q_upper[i]:.3f}]"
                )
        d = self.depth_limit.depth(self.configuration)
        lo, hi = self.cfg.insertion_range_m
        if not lo <= d <= hi:
            out.append(f"insertion depth {d * 1e3:.1f} mm outside [{lo * 1e3:.0f}, {hi * 1e3:.0f}]")
        if self.keep_out_limit.regions:
            dist = self.keep_out_limit.distances(self.configuration).min()
            if dist < self.cfg.keep_out_margin_m:
                out.append(
                    f"scope {dist * 1e3:.1f} mm from a keep-out region (margin "
                    f"{self.cfg.keep_out_margin_m * 1e3:.0f} mm)"
                )
        rcm = float(np.linalg.norm(self.rcm_task.compute_error(self.configuration)))
        out.append(f"RCM error {rcm * 1e3:.2f} mm")
        return "; ".join(out)

    def set_keep_out(self, regions: Sequence[Region]) -> None:
        """Replace the keep-out regions (world frame), e.g. each frame as the liver moves."""
        self.keep_out_world = tuple(regions)
        self.keep_out_limit.regions = tuple(r.transformed(self.T_base_world) for r in regions)
        if regions and self.keep_out_limit not in self.limits:
            self.limits.append(self.keep_out_limit)
        elif not regions and self.keep_out_limit in self.limits:
            self.limits.remove(self.keep_out_limit)

    def _bounded_carry(self, xi: np.ndarray) -> np.ndarray:
        """Shortfall twist (6,) with its translation clipped to ``carry_max_m`` and its rotation
        to ``carry_max_deg``."""
        xi = np.asarray(xi, dtype=float).copy()
        for sl, cap in (
            (slice(0, 3), self.cfg.carry_max_m),
            (slice(3, 6), math.radians(self.cfg.carry_max_deg)),
        ):
            n = float(np.linalg.norm(xi[sl]))
            if n > cap:
                xi[sl] *= cap / n
        return xi

    def reset(self, qd: np.ndarray | None = None) -> None:
        """Forget the previous speed command (the acceleration cap starts from ``qd``, default
        rest). Call when the arm was moved by something else than this IK."""
        self.accel_limit.v_prev = np.zeros(6) if qd is None else np.asarray(qd, float).copy()
        self._last_q_cmd = None
        self._last_T_cmd = None
        self._carry = np.zeros(6)

    def converge_to_trocar(self, q: np.ndarray, dt: float = 1 / 30, steps: int = 60) -> np.ndarray:
        """Joint angles near ``q`` whose shaft passes the trocar: IK steps with a zero twist but
        the camera task off, so only the RCM and posture tasks (within all limits) act.

        Use once at start-up when the scene's trocar is not exactly on the home shaft.
        """
        saved = self.tasks
        self.tasks = [self.rcm_task, self._converge_posture]
        try:
            q = np.asarray(q, dtype=float).copy()
            for _ in range(steps):
                self._update(q)
                v = mink.solve_ik(
                    self.configuration,
                    self.tasks,
                    dt,
                    solver=self.cfg.solver,
                    damping=self.cfg.damping,
                    limits=self.limits,
                )
                q = self.configuration.integrate(v, dt)
        finally:
            self.tasks = saved
        return q
