"""The robot: dm_control's Kinova Jaco on a pedestal, holding a laparoscope, with actuators.

:func:`build_arm` returns a ``dm_control.mjcf.RootElement`` (model name ``jaco_arm``) that the
scene attaches to its world; :func:`build_arm_only_model` compiles the same element on its own
(no liver, no patient) for the IK.

Arm frame ("base" below): origin at the foot of the pedestal on the floor, z up; the Jaco base
sits on top of the pedestal at ``(0, 0, pedestal_height_m)``. The home pose leans the scope
sideways (+y by default), see :class:`ArmConfig` (defined in :mod:`lapservo.scene.arm_config`,
re-exported here).

Stable names, local to the arm model (the scene adds its attach prefix, ``jaco_arm/`` with
dm_control's default; use :func:`arm_handles` to resolve them in any model):

- joints ``joint_1`` ... ``joint_6`` (1, 4, 5, 6 are continuous in the dm_control model)
- position actuators ``pos_1`` ... ``pos_6`` (ctrl = target joint angle, rad)
- velocity actuators ``vel_1`` ... ``vel_6`` (ctrl = feed-forward joint speed, rad/s)
- keyframe ``home``
- pedestal geom ``pedestal``
- scope (see :mod:`lapservo.scene.laparoscope`): body ``laparoscope/scope``, geoms
  ``laparoscope/shaft``, ``laparoscope/head``, sites ``laparoscope/shaft_base``,
  ``laparoscope/shaft_mid``, ``laparoscope/tip``, ``laparoscope/camera_site``, camera
  ``laparoscope/camera``, light ``laparoscope/tip_light``.

Control: each joint gets ``tau = kp (q_cmd - q) + kd (qd_cmd - qd)`` from a position actuator
(``kp``) and a velocity actuator (``kd``); the IK sends both (position with velocity
feed-forward, see docs/method.md pitfalls: position actuators alone let the trocar point drift by mm).
Gravity is compensated (body ``gravcomp``), so the actuators only fight friction and inertia.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np

from lapservo.camera import T_world_cam_from_mujoco
from lapservo.scene.arm_config import ArmConfig
from lapservo.scene.laparoscope import build_laparoscope

ARM_MODEL_NAME = "jaco_arm"
JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 7))
POS_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"pos_{i}" for i in range(1, 7))
VEL_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"vel_{i}" for i in range(1, 7))
HOME_KEY = "home"
SCOPE_PREFIX = "laparoscope/"
CAMERA_NAME = SCOPE_PREFIX + "camera"
CAM_SITE_NAME = SCOPE_PREFIX + "camera_site"
TIP_SITE_NAME = SCOPE_PREFIX + "tip"
SHAFT_BASE_SITE_NAME = SCOPE_PREFIX + "shaft_base"
SHAFT_GEOM_NAME = SCOPE_PREFIX + "shaft"
SCOPE_BODY_NAME = SCOPE_PREFIX + "scope"

#: Joints without limits in dm_control's jaco_arm.xml (1-based numbers).
CONTINUOUS_JOINTS = (1, 4, 5, 6)


def _jaco_xml_path() -> str:
    import dm_control

    return os.path.join(
        os.path.dirname(dm_control.__file__), "third_party", "kinova", "jaco_arm.xml"
    )


# --------------------------------------------------------------------------------------------
# Builders


def _build(cfg: ArmConfig, home_q: np.ndarray | None, keyframe: bool = True):
    """The arm MJCF; ``home_q`` None -> no keyframe, continuous-joint ranges around 0."""
    from dm_control import mjcf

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


def build_arm(cfg: ArmConfig | None = None, keyframe: bool = True):
    """Jaco + pedestal + laparoscope + actuators + ``home`` keyframe, as an mjcf RootElement.

    The scene attaches it (``attachment_frame = world.attach(build_arm(cfg))``); the base frame
    is the pedestal foot. Compile a stand-alone copy with :func:`build_arm_only_model`.

    Keyframes are positional in MuJoCo and dm_control does not remap them on attach: the
    ``jaco_arm/home`` key of a composed scene is only right if the arm's joints come first. In a
    scene, pass ``keyframe=False`` and set the pose with
    ``arm_handles(model).set_q(data, home_qpos(cfg))``.
    """
    cfg = cfg or ArmConfig()
    return _build(cfg, home_qpos(cfg), keyframe=keyframe)


def compile_mjcf(root, timestep_s: float | None = None):
    """Compile an mjcf RootElement to ``mujoco.MjModel`` (with its assets)."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), assets=root.get_assets())
    if timestep_s is not None:
        model.opt.timestep = float(timestep_s)
    return model


def build_arm_only_model(cfg: ArmConfig | None = None, timestep_s: float | None = None):
    """The arm of :func:`build_arm` compiled alone (``mujoco.MjModel``): for IK and arm tests."""
    return compile_mjcf(build_arm(cfg or ArmConfig()), timestep_s)


# --------------------------------------------------------------------------------------------
# Home pose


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
    import mujoco
    from scipy.optimize import least_squares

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
    import mujoco

    from lapservo.geometry import skew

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


def home_scope_pose(cfg: ArmConfig | None = None, T_world_base: np.ndarray | None = None) -> dict:
    """Scope pose at the home keyframe, with the arm's base frame (pedestal foot) at
    ``T_world_base`` (4x4, default the world origin).

    Returns a dict with ``T_world_cam`` (4x4, OpenCV axes), ``tip_world`` (3,),
    ``shaft_axis_world`` (3,) unit, wrist -> tip), ``trocar_world`` (3,) (the home trocar point on
    the shaft axis), ``insertion_depth_m`` (trocar -> tip along the shaft), ``optical_axis_world``
    (3,), ``qpos`` (6,).
    """
    import mujoco

    cfg = cfg or ArmConfig()
    T = np.eye(4) if T_world_base is None else np.asarray(T_world_base, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_base must be 4x4, got shape {T.shape}")
    model = build_arm_only_model(cfg)
    data = mujoco.MjData(model)
    q = home_qpos(cfg)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    T_base_cam = _cam_frame_world(model, data, model.site(CAM_SITE_NAME).id)
    tip = data.site_xpos[model.site(TIP_SITE_NAME).id].copy()
    axis = data.site_xmat[model.site(SHAFT_BASE_SITE_NAME).id].reshape(3, 3)[:, 2].copy()
    trocar = tip - cfg.home_insertion_depth_m * axis
    T_world_cam = T @ T_base_cam
    return {
        "T_world_cam": T_world_cam,
        "tip_world": T[:3, :3] @ tip + T[:3, 3],
        "shaft_axis_world": T[:3, :3] @ axis,
        "trocar_world": T[:3, :3] @ trocar + T[:3, 3],
        "insertion_depth_m": float(cfg.home_insertion_depth_m),
        "optical_axis_world": T_world_cam[:3, 2].copy(),
        "qpos": q,
    }


# --------------------------------------------------------------------------------------------
# Name resolution in any model that contains the arm


@dataclass(frozen=True)
class ArmHandles:
    """Indices of the arm's joints/actuators/sites in a compiled model (arm-only or scene).

    ``prefix`` is what the containing model put before the local names ("" in the arm-only
    model, "jaco_arm/" in a scene that attached :func:`build_arm`).
    """

    prefix: str
    joint_ids: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    pos_actuator_ids: np.ndarray
    vel_actuator_ids: np.ndarray
    camera_id: int
    cam_site_id: int
    tip_site_id: int
    shaft_base_site_id: int
    shaft_geom_id: int

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.prefix + n for n in JOINT_NAMES)

    @property
    def camera_name(self) -> str:
        return self.prefix + CAMERA_NAME

    @property
    def cam_site_name(self) -> str:
        return self.prefix + CAM_SITE_NAME

    def q(self, data) -> np.ndarray:
        """(6,) arm joint angles (rad)."""
        return data.qpos[self.qpos_adr].copy()

    def qd(self, data) -> np.ndarray:
        """(6,) arm joint speeds (rad/s)."""
        return data.qvel[self.dof_adr].copy()

    def set_q(self, data, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Write joint angles (and speeds, default zero) into ``data``; also sets the command."""
        q = np.asarray(q, dtype=float)
        qd = np.zeros(6) if qd is None else np.asarray(qd, dtype=float)
        data.qpos[self.qpos_adr] = q
        data.qvel[self.dof_adr] = qd
        self.set_command(data, q, qd)

    def set_command(self, data, q_cmd: np.ndarray, qd_cmd: np.ndarray | None = None) -> None:
        """Position targets (rad) and velocity feed-forward (rad/s, default 0) to the actuators."""
        data.ctrl[self.pos_actuator_ids] = np.asarray(q_cmd, dtype=float)
        data.ctrl[self.vel_actuator_ids] = 0.0 if qd_cmd is None else np.asarray(qd_cmd, float)

    def T_world_cam(self, data) -> np.ndarray:
        """(4, 4) camera pose, OpenCV axes, from the camera site."""
        return T_world_cam_from_mujoco(
            data.site_xpos[self.cam_site_id], data.site_xmat[self.cam_site_id]
        )


def _detect_prefix(model) -> str:
    import mujoco

    hits = []
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if name == "joint_1" or name.endswith("/joint_1"):
            hits.append(name[: -len("joint_1")])
    if len(hits) != 1:
        raise ValueError(
            f"cannot find exactly one Jaco arm in the model (joints named '*joint_1': {hits}); "
            "pass prefix= explicitly"
        )
    return hits[0]


def arm_handles(model, prefix: str | None = None) -> ArmHandles:
    """Resolve the arm's stable names in ``model`` (prefix auto-detected when None)."""
    import mujoco

    prefix = _detect_prefix(model) if prefix is None else prefix

    def ident(kind, name: str) -> int:
        i = mujoco.mj_name2id(model, kind, prefix + name)
        if i < 0:
            raise ValueError(f"model has no {kind.name[6:].lower()} named {prefix + name!r}")
        return int(i)

    J = mujoco.mjtObj
    joint_ids = np.array([ident(J.mjOBJ_JOINT, n) for n in JOINT_NAMES])
    return ArmHandles(
        prefix=prefix,
        joint_ids=joint_ids,
        qpos_adr=model.jnt_qposadr[joint_ids].copy(),
        dof_adr=model.jnt_dofadr[joint_ids].copy(),
        pos_actuator_ids=np.array([ident(J.mjOBJ_ACTUATOR, n) for n in POS_ACTUATOR_NAMES]),
        vel_actuator_ids=np.array([ident(J.mjOBJ_ACTUATOR, n) for n in VEL_ACTUATOR_NAMES]),
        camera_id=ident(J.mjOBJ_CAMERA, CAMERA_NAME),
        cam_site_id=ident(J.mjOBJ_SITE, CAM_SITE_NAME),
        tip_site_id=ident(J.mjOBJ_SITE, TIP_SITE_NAME),
        shaft_base_site_id=ident(J.mjOBJ_SITE, SHAFT_BASE_SITE_NAME),
        shaft_geom_id=ident(J.mjOBJ_GEOM, SHAFT_GEOM_NAME),
    )
