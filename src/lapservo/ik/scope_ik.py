"""The facade: :class:`ScopeIK`, one mink QP per control period for the arm-held scope."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import mink
import numpy as np

from lapservo.camera import R_MJ_CV, R_world_mj_from_cv, T_world_cam_from_mujoco
from lapservo.geometry import make_T, se3_exp, se3_inv, se3_log
from lapservo.ik.config import IKConfig
from lapservo.ik.diagnose import diagnose
from lapservo.ik.limits import (
    InsertionDepthLimit,
    JointAccelerationLimit,
    KeepOutLimit,
    ScopeSpeedLimit,
)
from lapservo.ik.regions import Region
from lapservo.ik.result import IKResult
from lapservo.ik.tasks import RcmTask
from lapservo.scene.arm import (
    CAM_SITE_NAME,
    JOINT_NAMES,
    TIP_SITE_NAME,
    ArmConfig,
    build_arm_only_model,
    home_qpos,
    joint_ranges,
)
from lapservo.trocar import trocar_twist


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
        self._build_model()
        self._build_tasks()
        self._build_limits(keep_out, keep_out_offsets_m)
        self.n_accel_fallbacks = 0
        self._last_q_cmd: np.ndarray | None = None
        self._last_T_cmd: np.ndarray | None = None
        self._carry = np.zeros(6)

    # ------------------------------------------------------------------------- construction

    def _build_model(self) -> None:
        """The arm-only model with every joint limited (continuous joints: home +- span, as
        the actuators), and the mink configuration at home."""
        self.model = build_arm_only_model(self.arm_cfg)
        self.q_home = home_qpos(self.arm_cfg)
        lo, hi = joint_ranges(self.arm_cfg, self.q_home)
        for name, (a, b) in self.cfg.joint_range_override.items():
            i = JOINT_NAMES.index(name)
            lo[i], hi[i] = float(a), float(b)
        self.q_lower, self.q_upper = lo, hi
        self.model.jnt_limited[:] = 1
        self.model.jnt_range[:] = np.column_stack([lo, hi])
        self.configuration = mink.Configuration(self.model, self.q_home.copy())

    def _build_tasks(self) -> None:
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
        self.tasks = [self.rcm_task, self.cam_task, self.posture_task]

    def _build_limits(self, keep_out: Sequence[Region], offsets_m: Sequence[float]) -> None:
        c = self.cfg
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
            offsets_m,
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

    def _rcm_error_now(self) -> float:
        return float(np.linalg.norm(self.rcm_task.compute_error(self.configuration)))

    def rcm_error(self, q: np.ndarray) -> float:
        """Lateral distance (m) of the shaft axis from the trocar at ``q``."""
        self._update(q)
        return self._rcm_error_now()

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
        """:func:`lapservo.trocar.trocar_twist` at joint angles ``q`` (rotation about the
        trocar + insertion)."""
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
        T_start = self._T_world_cam()
        rcm_start = self._rcm_error_now()
        self._aim_camera(T_start, twist, dt)
        v = self._solve(q, dt)
        return self._commit(q, v, dt, T_start, rcm_start, t0)

    def _aim_camera(self, T_start: np.ndarray, twist: np.ndarray, dt: float) -> None:
        """Set the camera task's target: the pose this IK commanded last period (when
        continuing; else the measured one ``T_start``) moved by ``twist * dt``.

        Planning from the measured q but aiming from the commanded pose keeps the arm's
        tracking lag from adding up period after period. When continuing, the last period's
        linearization shortfall is added (bounded; caps and the trocar's refusals are not
        carried: they are not part of it).
        """
        if self._last_q_cmd is not None:
            T_from = self._last_T_cmd @ se3_exp(self._carry)
        else:
            T_from = T_start
        T_target_world = T_from @ se3_exp(twist * dt)
        T_target_cv = self.T_base_world @ T_target_world
        T_target_site = make_T(R_world_mj_from_cv(T_target_cv[:3, :3]), T_target_cv[:3, 3])
        self.cam_task.set_target(mink.SE3.from_matrix(T_target_site))

    def _solve(self, q: np.ndarray, dt: float) -> np.ndarray:
        """Joint speeds (6,) from the QP with every limit, the acceleration cap included.

        The acceleration cap may conflict with a position-type limit (joint range, depth,
        keep-out) that needs a hard stop: those win (solved again without the cap; counted in
        ``n_accel_fallbacks``). RuntimeError with :meth:`diagnose` when nothing is feasible.
        """
        conf, c = self.configuration, self.cfg
        try:
            return mink.solve_ik(
                conf,
                self.tasks,
                dt,
                solver=c.solver,
                damping=c.damping,
                limits=[*self.limits, self.accel_limit],
            )
        except mink.NoSolutionFound:
            self.n_accel_fallbacks += 1
        try:
            return mink.solve_ik(
                conf, self.tasks, dt, solver=c.solver, damping=c.damping, limits=self.limits
            )
        except mink.NoSolutionFound as exc:
            raise RuntimeError(
                "ScopeIK: no joint motion satisfies the limits at this q: " + self.diagnose(q)
            ) from exc

    def _commit(
        self,
        q: np.ndarray,
        v: np.ndarray,
        dt: float,
        T_start: np.ndarray,
        rcm_start: float,
        t0: float,
    ) -> IKResult:
        """Apply the speeds ``v`` solved at ``q``: remember the command (speed for the
        acceleration cap, pose to aim from, linearization shortfall to carry) and report."""
        conf = self.configuration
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
            rcm_error_m=self._rcm_error_now(),
            rcm_error_start_m=rcm_start,
            insertion_depth_m=self.depth_limit.depth(conf),
            T_world_cam=T_end,
            T_world_cam_start=T_start,
            twist_cam_realized=se3_log(se3_inv(T_start) @ T_end) / dt,
            scope_rates=rates,
            keep_out_distance_m=keep,
            solve_time_s=time.perf_counter() - t0,
        )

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

    # --------------------------------------------------------------------------- state, checks

    def diagnose(self, q: np.ndarray) -> str:
        """Which limits ``q`` violates (joint ranges, insertion depth, keep-out), as text."""
        return diagnose(self, q)

    def set_keep_out(self, regions: Sequence[Region]) -> None:
        """Replace the keep-out regions (world frame), e.g. each frame as the liver moves."""
        self.keep_out_world = tuple(regions)
        self.keep_out_limit.regions = tuple(r.transformed(self.T_base_world) for r in regions)
        if regions and self.keep_out_limit not in self.limits:
            self.limits.append(self.keep_out_limit)
        elif not regions and self.keep_out_limit in self.limits:
            self.limits.remove(self.keep_out_limit)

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
