"""Small driver for tracker tests on real rendered frames of the liver scene (free camera)."""

from __future__ import annotations

import mujoco
import numpy as np

from lapservo.camera import R_world_mj_from_cv
from lapservo.config import SceneConfig, from_dict
from lapservo.scene import build_scene
from lapservo.scene.laparoscope import mat_to_quat_wxyz
from lapservo.trajectory import RCMFrame, RCMPose, Trajectory


class SceneRun:
    """Liver scene with the mocap scope; optional camera circle, instrument sweep and
    retraction (``retraction``: a [retraction] table, enabled; the scene drives the probe)."""

    def __init__(
        self,
        breathing: bool,
        liver_vertices: int = 4000,
        width: int = 320,
        height: int = 240,
        circle_m: float = 0.0,
        circle_s: float = 20.0,
        retraction: dict | None = None,
    ) -> None:
        cfg_d = {
            "arm": {"kind": "free"},
            "liver": {"target_vertices": liver_vertices},
            "breathing": {"enabled": breathing},
            "render": {"width": width, "height": height},
        }
        if retraction is not None:
            cfg_d["retraction"] = {"enabled": True, **retraction}
        cfg = from_dict(SceneConfig, cfg_d)
        self.scene = sc = build_scene(cfg)
        self.m, self.d = sc.model, sc.data
        self.scope = int(sc.model.body_mocapid[sc.model.body("scope").id])
        self.probe = int(sc.model.body_mocapid[sc.model.body("probe").id])
        home = sc.home_pose
        frame = RCMFrame.from_home(home["T_world_cam"], np.eye(3), sc.trocar_world)
        kind = "circle" if circle_m > 0 else "hold"
        self.traj = Trajectory(
            frame,
            kind,
            circle_s,
            RCMPose(0.0, 0.0, 0.0, home["insertion_depth_m"]),
            amplitude_m=max(circle_m, 1e-3),
        )
        self.renderer = sc.renderer(width, height)
        self.steps = int(round((1.0 / 30.0) / sc.model.opt.timestep))
        self.index = 0
        self.probe_T: np.ndarray | None = None
        sc.reset()
        self._place()

    def _place(self) -> None:
        T = self.traj.T_world_cam(self.scene.time_s)
        self.d.mocap_pos[self.scope] = T[:3, 3]
        self.d.mocap_quat[self.scope] = mat_to_quat_wxyz(R_world_mj_from_cv(T[:3, :3]))
        if self.probe_T is not None:
            self.d.mocap_pos[self.probe] = self.probe_T[:3, 3]
            self.d.mocap_quat[self.probe] = mat_to_quat_wxyz(self.probe_T[:3, :3])
        mujoco.mj_forward(self.m, self.d)

    def instrument_at(self, lateral_m: float, depth_m: float = 0.06) -> None:
        """Hold the instrument between scope and liver: ``depth_m`` ahead of the camera,
        ``lateral_m`` along image x, shaft going up out of the image, paddle edge-on."""
        T_c = self.traj.T_world_cam(self.scene.time_s)
        x_c, y_c, z_c = T_c[:3, 0], T_c[:3, 1], T_c[:3, 2]
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x_c, z_c, -y_c])
        T[:3, 3] = T_c[:3, 3] + depth_m * z_c + lateral_m * x_c + 0.004 * y_c
        self.probe_T = T

    def render(self):
        self._place()
        return self.renderer.render(self.d, self.index)

    def advance(self):
        for _ in range(self.steps):
            T = self.traj.T_world_cam(self.scene.time_s)
            self.d.mocap_pos[self.scope] = T[:3, 3]
            self.d.mocap_quat[self.scope] = mat_to_quat_wxyz(R_world_mj_from_cv(T[:3, :3]))
            self.scene.step()
        self.index += 1
        return self.render()
