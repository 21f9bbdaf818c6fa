"""Off-screen rendering from a named MuJoCo camera: RGB, metric depth and segmentation.

``SceneRenderer(model, width, height, camera_name).render(data) -> Frame``. One
``mujoco.Renderer`` draws the same scene three times (RGB, depth, segmentation). The intrinsics
come from the camera's ``fovy`` (``lapservo.camera.PinholeCamera``) and the pose is converted to
OpenCV axes by ``lapservo.camera.T_world_cam_from_mujoco`` (the only axis conversion).

``Frame.seg_liver`` marks pixels of the flex named ``liver_flex_name`` (default "liver").
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lapservo.camera import PinholeCamera, T_world_cam_from_mujoco


@dataclass(frozen=True)
class Frame:
    """One rendered camera frame.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth_m: (H, W) float32, metric depth along the optical axis (metres).
        seg_liver: (H, W) bool, pixels showing the liver.
        seg: (H, W, 2) int32, MuJoCo segmentation (object id, object type); -1 for background.
        camera: intrinsics.
        K: (3, 3) intrinsic matrix (pixels).
        T_world_cam: (4, 4) camera pose, OpenCV axes (x right, y down, z forward).
        t_s: simulation time of the frame (s).
        index: frame counter.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    seg_liver: np.ndarray
    seg: np.ndarray
    camera: PinholeCamera
    K: np.ndarray
    T_world_cam: np.ndarray
    t_s: float
    index: int


class SceneRenderer:
    """Render RGB + depth + segmentation Frames from one camera of ``model``.

    Args:
        model: compiled ``mujoco.MjModel``; its off-screen buffer (``vis.global.offwidth/
            offheight``) must be at least width x height.
        width, height: image size (pixels).
        camera_name: MuJoCo camera name (full, with any attach prefix).
        liver_flex_name: flex whose pixels form ``Frame.seg_liver``.
        depth / segmentation: set False to skip those passes (their arrays are then zeros).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        camera_name: str,
        liver_flex_name: str = "liver",
        depth: bool = True,
        segmentation: bool = True,
    ) -> None:
        self.model = model
        self.width, self.height = int(width), int(height)
        self.cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if self.cam_id < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ValueError(f"camera {camera_name!r} not in the model; cameras: {names}")
        ow, oh = model.vis.global_.offwidth, model.vis.global_.offheight
        if self.width > ow or self.height > oh:
            raise ValueError(
                f"render size {self.width}x{self.height} exceeds the model's off-screen buffer "
                f"{ow}x{oh}; raise <visual><global offwidth offheight> in the model"
            )
        self.camera_name = camera_name
        self.camera = PinholeCamera(self.width, self.height, float(model.cam_fovy[self.cam_id]))
        self.liver_flex_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, liver_flex_name)
        self.do_depth, self.do_seg = bool(depth), bool(segmentation)
        self._r = mujoco.Renderer(model, self.height, self.width)

    def render(self, data: mujoco.MjData, index: int = 0) -> Frame:
        """Render the current state of ``data`` (call after mj_step/mj_forward)."""
        r = self._r
        r.update_scene(data, camera=self.cam_id)
        rgb = r.render().copy()
        H, W = self.height, self.width
        if self.do_depth:
            r.enable_depth_rendering()
            depth = r.render().astype(np.float32, copy=True)
            r.disable_depth_rendering()
        else:
            depth = np.zeros((H, W), np.float32)
        if self.do_seg:
            r.enable_segmentation_rendering()
            seg = r.render().astype(np.int32, copy=True)
            r.disable_segmentation_rendering()
        else:
            seg = np.full((H, W, 2), -1, np.int32)
        if self.liver_flex_id >= 0:
            seg_liver = (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_FLEX)) & (
                seg[..., 0] == self.liver_flex_id
            )
        else:
            seg_liver = np.zeros((H, W), bool)
        T = T_world_cam_from_mujoco(data.cam_xpos[self.cam_id], data.cam_xmat[self.cam_id])
        return Frame(
            rgb=rgb,
            depth_m=depth,
            seg_liver=seg_liver,
            seg=seg,
            camera=self.camera,
            K=self.camera.K,
            T_world_cam=T,
            t_s=float(data.time),
            index=int(index),
        )

    def close(self) -> None:
        if self._r is not None:
            self._r.close()
            self._r = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
