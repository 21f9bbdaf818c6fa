"""The arm's home pose: joint angles that put the scope through the home trocar.

:func:`home_qpos` solves (once per :class:`ArmConfig`, cached) for the joint angles that put the
scope tip ``home_insertion_depth_m`` past ``home_trocar_m`` along the configured lean, with the
camera's x axis horizontal, and keeps the best-conditioned of several solutions
(:func:`_scope_rate_conditioning`). :mod:`lapservo.scene.arm` re-exports it.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np

from lapservo.camera import T_world_cam_from_mujoco
from lapservo.geometry import skew
from lapservo.scene.arm_config import (
    CAM_SITE_NAME,
    CONTINUOUS_JOINTS,
    SHAFT_BASE_SITE_NAME,
    TIP_SITE_NAME,
    ArmConfig,
)
from lapservo.scene.arm_mjcf import _build, compile_mjcf, joint_ranges


def _cam_frame_world(model, data, site_id: int) -> np.ndarray:
    return T_world_cam_from_mujoco(data.site_xpos[site_id], data.site_xmat[site_id])


def _desired_home(cfg: ArmConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(trocar (3,), shaft axis (3,), desired camera x axis (3,)) in the arm frame."""
    t, az = math.radians(cfg.home_tilt_deg), math.radians(cfg.home_lean_azimuth_deg)
    axis = np.array([math.sin(t) * math.cos(az), math.sin(t) * math.sin(az), -math.cos(t)])
    # Camera x axis horizontal = normalize(axis x up) (defined for a vertical shaft too): the image
    # top (-y) then points up and along the lean. The oblique optics rotate about this x axis.
    x_cam = np.array([math.sin(az), -math.cos(az), 0.0])
    return np.asarray(cfg.home_trocar_m, dtype=float), axis, x_cam


#: Seeds for the home-pose solve, from a search over trocar placements, lean directions and
#: arm postures (random restarts) that maximized :func:`_scope_rate_conditioning`.
_HOME_SEEDS = (
    np.array([-2.75, 3.63, 1.42, -0.92, 1.41, 0.93]),
    np.array([-2.61, 3.75, 1.50, -1.08, 1.60, 2.03]),
    np.array([3.36, 3.54, 1.35, -0.74, 1.24, -0.83]),
    np.array([-2.62, 3.97, 1.45, -1.04, 1.32, 2.26]),
    np.array([0.12, 2.37, 4.73, 0.42, -1.33, -0.66]),
    np.array([0.25, 2.24, 4.41, 2.19, 1.38, -0.72]),
)


@functools.lru_cache(maxsize=32)
def _home_qpos_cached(cfg: ArmConfig) -> tuple[float, ...]:
    from scipy.optimize import least_squares  # deferred: scipy.optimize (~0.2 s to import)

    model = compile_mjcf(_build(cfg, None))
    data = mujoco.MjData(model)
    tip = model.site(TIP_SITE_NAME).id
    base = model.site(SHAFT_BASE_SITE_NAME).id
    cam = model.site(CAM_SITE_NAME).id
    c, axis, x_cam = _desired_home(cfg)
    tip_des = c + cfg.home_insertion_depth_m * axis

    def residual(q: np.ndarray) -> np.ndarray:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        R_scope = data.site_xmat[base].reshape(3, 3)
        T_cam = _cam_frame_world(model, data, cam)
        return np.concatenate(
            [10.0 * (data.site_xpos[tip] - tip_des), R_scope[:, 2] - axis, T_cam[:3, 0] - x_cam]
        )

    lo, hi = joint_ranges(cfg, np.zeros(6))
    margin = 0.25
    lo2, hi2 = np.full(6, -np.inf), np.full(6, np.inf)
    lo2[1:3], hi2[1:3] = lo[1:3] + margin, hi[1:3] - margin
    best: tuple[float, np.ndarray] | None = None
    for q0 in _HOME_SEEDS:
        sol = least_squares(residual, q0, bounds=(lo2, hi2), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.max(np.abs(sol.fun)) > 1e-7:
            continue
        q = sol.x.copy()
        for j in CONTINUOUS_JOINTS:  # wrap continuous joints into (-pi, pi]
            q[j - 1] = math.remainder(q[j - 1], 2.0 * math.pi)
        s = _scope_rate_conditioning(model, data, q, c)
        if best is None or s > best[0]:
            best = (s, q)
    if best is None:
        raise ValueError(
            f"ArmConfig: no home pose reaches home_trocar_m={cfg.home_trocar_m} with "
            f"home_tilt_deg={cfg.home_tilt_deg}, home_insertion_depth_m="
            f"{cfg.home_insertion_depth_m} inside the joint limits; move the trocar closer to "
            "the arm (0.35-0.65 m in x, 0.05-0.4 m in z worked) or reduce the tilt"
        )
    return tuple(float(x) for x in best[1])


def _scope_rate_conditioning(model, data, q: np.ndarray, trocar: np.ndarray) -> float:
    """Smallest singular value of the map from RCM-preserving joint speeds to the scope rates
    (pan, tilt, roll in rad/s; insertion in m/s scaled by 10, i.e. 0.1 m ~ 1 rad).

    Its inverse is the worst-case joint speed (rad/s) per unit scope rate: the larger, the
    further the pose is from the singularities that make the IK move the wrist fast.
    """
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    base = model.site(SHAFT_BASE_SITE_NAME).id
    R = data.site_xmat[base].reshape(3, 3)
    r = R.T @ (data.site_xpos[base] - trocar)
    jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jp, jr, base)
    J_v, J_w = R.T @ jp, R.T @ jr
    J_r = J_v + skew(r) @ J_w
    N = np.linalg.svd(J_r[:2])[2][2:].T
    A = np.vstack([J_w, 10.0 * J_r[2:3]]) @ N
    return float(np.linalg.svd(A, compute_uv=False)[-1])


def home_qpos(cfg: ArmConfig | None = None) -> np.ndarray:
    """(6,) home joint angles (rad) for ``cfg`` (solved once per config, then cached)."""
    return np.array(_home_qpos_cached(cfg or ArmConfig()))
