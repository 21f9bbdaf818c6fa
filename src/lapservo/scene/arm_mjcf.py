"""The arm's MJCF: dm_control's Jaco on a pedestal with the laparoscope and actuators.

:func:`lapservo.scene.arm.build_arm` is the public entry point (it adds the solved home pose);
this module holds the element builder :func:`_build`, the joint bounds and the compiler, which
the home-pose solve (:mod:`lapservo.scene.arm_home`) uses too.
"""

from __future__ import annotations

import os

import dm_control
import mujoco
import numpy as np
from dm_control import mjcf

from lapservo.scene.arm_config import (
    ARM_MODEL_NAME,
    HOME_KEY,
    JOINT_NAMES,
    POS_ACTUATOR_NAMES,
    VEL_ACTUATOR_NAMES,
    ArmConfig,
)
from lapservo.scene.laparoscope import build_laparoscope


def _jaco_xml_path() -> str:
    return os.path.join(
        os.path.dirname(dm_control.__file__), "third_party", "kinova", "jaco_arm.xml"
    )


# --------------------------------------------------------------------------------------------
# Builders


def _build(cfg: ArmConfig, home_q: np.ndarray | None, keyframe: bool = True):
    """The arm MJCF; ``home_q`` None -> no keyframe, continuous-joint ranges around 0."""
    root = mjcf.from_path(_jaco_xml_path())
    root.model = ARM_MODEL_NAME
    h = cfg.pedestal_height_m
    root.find("body", "b_base").pos = [0.0, 0.0, h]
    root.worldbody.add(
        "geom",
        name="pedestal",
        type="cylinder",
        size=[cfg.pedestal_radius_m, max(h, 1e-3) / 2.0],
        pos=[0.0, 0.0, max(h, 1e-3) / 2.0],
        rgba=[0.3, 0.3, 0.32, 1.0],
        contype=0,
        conaffinity=0,
    )
    scope = build_laparoscope(
        scope_type=cfg.scope_type,
        shaft_length_m=cfg.scope_length_m,
        shaft_diameter_m=cfg.scope_diameter_m,
        head_length_m=cfg.head_length_m,
        fovy_deg=cfg.camera_fovy_deg,
        tip_light=cfg.tip_light,
    )
    for g in scope.find_all("geom"):
        g.contype = cfg.scope_contype
        g.conaffinity = cfg.scope_conaffinity
    root.find("site", "wristsite").attach(scope)
    if cfg.gravcomp:
        # Passive gravity compensation on every arm and scope body (attachment frames excluded).
        for body in root.find_all("body"):
            if type(body).__name__ != "_AttachmentFrame":
                body.gravcomp = 1.0

    centre = np.zeros(6) if home_q is None else np.asarray(home_q, dtype=float)
    lo, hi = joint_ranges(cfg, centre)
    kp, kd, vmax = cfg.kp(), cfg.kd(), cfg.joint_speed_max()
    for i, name in enumerate(JOINT_NAMES):
        joint = root.find("joint", name)
        tmax = cfg.torque_max_large_nm if i < 3 else cfg.torque_max_small_nm
        joint.actuatorfrclimited = "true"
        joint.actuatorfrcrange = [-tmax, tmax]
        root.actuator.add(
            "position",
            name=POS_ACTUATOR_NAMES[i],
            joint=joint,
            kp=float(kp[i]),
            ctrllimited="true",
            ctrlrange=[float(lo[i]), float(hi[i])],
        )
        root.actuator.add(
            "velocity",
            name=VEL_ACTUATOR_NAMES[i],
            joint=joint,
            kv=float(kd[i]),
            ctrllimited="true",
            ctrlrange=[-float(vmax[i]), float(vmax[i])],
        )
    if home_q is not None and keyframe:
        root.keyframe.add(
            "key",
            name=HOME_KEY,
            qpos=[float(x) for x in home_q],
            ctrl=[float(x) for pair in zip(home_q, np.zeros(6), strict=True) for x in pair],
        )
    return root


def joint_ranges(cfg: ArmConfig, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(6,) lower/upper joint bounds (rad): the model's limits for joints 2 and 3, and
    ``centre +- continuous_joint_span_rad`` for the continuous joints 1, 4, 5, 6.

    The IK and the position actuators' ctrlrange use these bounds.
    """
    lo = np.asarray(centre, dtype=float) - cfg.continuous_joint_span_rad
    hi = np.asarray(centre, dtype=float) + cfg.continuous_joint_span_rad
    lo[1], hi[1] = 0.820305, 5.462881  # jaco_arm.xml joint_2 range
    lo[2], hi[2] = 0.331613, 5.951573  # jaco_arm.xml joint_3 range
    return lo, hi


def compile_mjcf(root, timestep_s: float | None = None):
    """Compile an mjcf RootElement to ``mujoco.MjModel`` (with its assets)."""
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    if timestep_s is not None:
        model.opt.timestep = float(timestep_s)
    return model
