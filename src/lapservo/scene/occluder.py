"""Instruments that cross the view (``[[occluders]]``): built into the MJCF, moved as drivers.

Each occluder is a mocap body ``occluder_<i>`` holding a capsule shaft and a jaw at its tip
(no contacts: it hides the liver from the scope, in the RGB, depth and segmentation images, so
a tracker loses the points under it as a real tracker does). :class:`Occluder` places the tip
on its path (:meth:`lapservo.occluder_config.OccluderItem.tip_uv`, normalised coordinates of
the home view) at each step, and parks the body out of the abdomen outside its schedule.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lapservo.occluder_config import OccluderItem

#: Shaft and jaw colours (brushed steel, a darker jaw).
SHAFT_RGBA = (0.62, 0.64, 0.68, 1.0)
JAW_RGBA = (0.30, 0.31, 0.34, 1.0)
#: Where a parked instrument waits (world, m): far below the table, outside every view.
PARK_WORLD = (0.0, 0.0, -2.0)


def body_name(i: int) -> str:
    return f"occluder_{i}"


def add_occluder_bodies(worldbody, items: list[OccluderItem]) -> None:
    """One mocap body per item under ``worldbody`` (a dm_control mjcf element): the shaft along
    the body's +z from its origin (the tip), and the jaw around the tip."""
    for i, it in enumerate(items):
        body = worldbody.add("body", name=body_name(i), mocap=True, pos=list(PARK_WORLD))
        body.add("geom", name=f"{body_name(i)}_shaft", type="capsule",
                 fromto=[0.0, 0.0, it.radius_m, 0.0, 0.0, it.length_m], size=[it.radius_m],
                 rgba=list(SHAFT_RGBA), contype=0, conaffinity=0, group=0)
        body.add("geom", name=f"{body_name(i)}_jaw", type="ellipsoid",
                 pos=[0.0, 0.0, 0.9 * it.radius_m],
                 size=[1.2 * it.radius_m, 0.6 * it.radius_m, 2.2 * it.radius_m],
                 rgba=list(JAW_RGBA), contype=0, conaffinity=0, group=0)


def _quat_z_to(axis_world: np.ndarray) -> np.ndarray:
    """(4,) wxyz quaternion of a rotation taking +z to the unit vector ``axis_world``."""
    z = np.array([0.0, 0.0, 1.0])
    a = axis_world / np.linalg.norm(axis_world)
    c = float(z @ a)
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    v = np.cross(z, a)
    q = np.array([1.0 + c, *v])
    return q / np.linalg.norm(q)


class Occluder:
    """Driver of one ``[[occluders]]`` item: its tip on the path, in the world, each step.

    Args:
        item: the config item.
        mocap_id: the body's mocap index.
        T_world_cam_home: (4, 4) home camera pose (OpenCV axes): the path's frame.
        tan_half_fov: (tan(fovx / 2), tan(fovy / 2)) of the scope camera at the render size.
        working_distance_m: the liver's distance along the home optical axis.
    """

    def __init__(self, item: OccluderItem, mocap_id: int, T_world_cam_home: np.ndarray,
                 tan_half_fov: tuple[float, float], working_distance_m: float) -> None:
        self.mocap_id = int(mocap_id)
        self.T_home = np.asarray(T_world_cam_home, float).copy()
        self.tan_half = (float(tan_half_fov[0]), float(tan_half_fov[1]))
        self.working_distance_m = float(working_distance_m)
        self.configure_from(item)

    def configure_from(self, item: OccluderItem) -> None:
        """Drive the body along ``item``'s schedule and path from now on (an episode's draw;
        the shaft's radius and length are the compiled body's)."""
        self.item = item
        self.depth_m = float(item.depth_fraction * self.working_distance_m)
        axis_w = self.T_home[:3, :3] @ np.asarray(item.axis_cam, float)
        self.axis_world = axis_w / np.linalg.norm(axis_w)
        self.quat_world = _quat_z_to(self.axis_world)

    def tip_world(self, t_s: float) -> np.ndarray | None:
        """(3,) the tip's world position at ``t_s`` (None: parked)."""
        uv = self.item.tip_uv(t_s)
        if uv is None:
            return None
        d = self.depth_m
        p_cam = np.array([uv[0] * self.tan_half[0] * d, uv[1] * self.tan_half[1] * d, d])
        return self.T_home[:3, :3] @ p_cam + self.T_home[:3, 3]

    def apply(self, model, data, t_s: float) -> None:
        p = self.tip_world(t_s)
        if p is None:
            data.mocap_pos[self.mocap_id] = PARK_WORLD
            return
        data.mocap_pos[self.mocap_id] = p
        data.mocap_quat[self.mocap_id] = self.quat_world


def make_occluders(model, cfg, T_world_cam_home: np.ndarray, camera_name: str) -> list[Occluder]:
    """The :class:`Occluder` drivers of ``cfg.occluders`` on a compiled ``model`` (the camera's
    field of view at the render size gives the path's scale)."""
    if not cfg.occluders:
        return []
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
    tan_y = float(np.tan(np.radians(model.cam_fovy[cid]) / 2))
    tan_x = tan_y * cfg.render.width / cfg.render.height
    out = []
    for i, it in enumerate(cfg.occluders):
        mocap = int(model.body_mocapid[model.body(body_name(i)).id])
        out.append(Occluder(it, mocap, T_world_cam_home, (tan_x, tan_y),
                            cfg.placement.working_distance_m))
    return out
