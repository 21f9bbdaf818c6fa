"""The free camera: a mocap-held scope that replaces the arm (``arm.kind = "free"``).

Body ``scope``, camera ``scope_camera``, site ``scope_camera_site``, at a home pose like the
robot's (its default trocar, a 30 deg tilt); move it through ``Scene.data.mocap_pos/quat``.
"""

from __future__ import annotations

import numpy as np

from lapservo.camera import R_world_mj_from_cv
from lapservo.config import SceneConfig
from lapservo.scene.laparoscope import mat_to_quat_wxyz

FREE_CAMERA_NAME = "scope_camera"
FREE_CAM_SITE_NAME = "scope_camera_site"


def _free_home_pose(cfg: SceneConfig) -> dict:
    """Home pose of the mocap camera: the robot's default trocar and a 30 deg tilt (no arm)."""
    trocar = np.array([0.50, 0.0, 0.30])
    tilt = np.radians(30.0)
    axis = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    depth = cfg.arm.home_insertion_depth_m
    tip = trocar + depth * axis
    # OpenCV camera: z along the shaft, image x horizontal (-y world), image top away from robot.
    z = axis
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = tip
    return {
        "T_world_cam": T,
        "tip_world": tip,
        "shaft_axis_world": axis,
        "trocar_world": trocar,
        "insertion_depth_m": depth,
        "optical_axis_world": z.copy(),
        "qpos": None,
    }


def add_free_scope(root, T_world_cam: np.ndarray) -> None:
    """Add the mocap-held scope (body ``scope``: camera, site, tip light, shaft) to ``root``
    at ``T_world_cam`` (4x4, OpenCV axes)."""
    R_mj = R_world_mj_from_cv(T_world_cam[:3, :3])
    scope = root.worldbody.add(
        "body",
        name="scope",
        mocap=True,
        pos=T_world_cam[:3, 3].tolist(),
        quat=mat_to_quat_wxyz(R_mj),
    )
    scope.add("camera", name=FREE_CAMERA_NAME, fovy=45.0)
    scope.add("site", name=FREE_CAM_SITE_NAME, size=[0.003], group=3)
    scope.add(
        "light",
        name="tip_light",
        pos=[0, 0, 0],
        dir=[0, 0, -1],
        mode="fixed",
        directional=False,
        diffuse=[0.9, 0.85, 0.8],
        specular=[0.3, 0.3, 0.3],
        attenuation=[1.0, 0.0, 0.0],
        cutoff=60,
        exponent=2,
        castshadow=False,
    )
    scope.add(
        "geom",
        name="shaft",
        type="cylinder",
        fromto=[0, 0, 0.0, 0, 0, 0.33],
        size=[0.005],
        rgba=[0.2, 0.2, 0.22, 1],
        contype=0,
        conaffinity=0,
    )
