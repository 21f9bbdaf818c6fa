"""Off-screen rendering from a named MuJoCo camera: RGB, metric depth and segmentation.

``SceneRenderer(model, width, height, camera_name).render(data) -> Frame``. RGB and depth come
from ONE pass: ``mjr_render`` once, then ``mjr_readPixels`` into both buffers, the depth
linearised from the z-buffer with the model's clip planes (``vis.map.znear/zfar *
stat.extent``, the same formula as ``mujoco.Renderer``): the same pixels as the former
separate RGB and depth passes (bit-identical RGB, depth within 1e-5). With multisampling
(``vis.quality.offsamples`` > 0, ``[render] msaa_samples``) the RGB pass's resolved z-buffer
holds one sample's depth, not the pixel centre's (0.3 % off on slanted surfaces, another
surface at silhouettes), so the depth is then drawn in its own pass as before. The depth is
read only when asked (``depth=True``); segmentation is another pass (ID colours), drawn only
when ``segmentation``/``do_seg`` is set (the closed loop sets it for the vertex selection at
reset).
Geoms whose bounding sphere lies wholly outside the view frustum are not drawn (``cull``,
``[render] cull_outside_view``): the arm and the trocar outside the abdomen, about a
quarter of the render time at 320x240, for the same pixels (a geom outside the frustum draws
none). It is off by itself where such a geom could still show: a light that casts shadows, a
reflective material, a stereo or non-perspective camera.
The intrinsics come from the camera's ``fovy`` (``lapservo.camera.PinholeCamera``) and the pose
is converted to OpenCV axes by ``lapservo.camera.T_world_cam_from_mujoco`` (the only axis
conversion).

``Frame.seg_liver`` marks pixels of the flex named ``liver_flex_name`` (default "liver").
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lapservo.camera import PinholeCamera, T_world_cam_from_mujoco
from lapservo.geometry import spheres_outside_frustum


@dataclass(frozen=True)
class Frame:
    """One rendered camera frame.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth_m: (H, W) float32, metric depth along the optical axis (metres); zeros when the
            renderer does not read depth.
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


def linear_depth(zbuf: np.ndarray, model: mujoco.MjModel, orthographic: bool = False) -> np.ndarray:
    """(H, W) float32 z-buffer values (``mjDEPTH_ZEROFAR``: 1 at the near plane, 0 at the far
    plane) -> metric depth along the optical axis (float32 metres). The formula of
    ``mujoco.Renderer``'s depth pass, evaluated in float32 (within 1e-5 relative of its float64
    evaluation; a quarter of the time)."""
    extent = model.stat.extent
    near = np.float32(model.vis.map.znear * extent)
    far = np.float32(model.vis.map.zfar * extent)
    z = np.asarray(zbuf, np.float32)
    if orthographic:
        return far - z * (far - near)
    c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
    d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
    out = np.add(z, c, dtype=np.float32)
    return np.divide(d, out, out=out)


class SceneRenderer:
    """Render RGB + depth + segmentation Frames from one camera of ``model``.

    Args:
        model: compiled ``mujoco.MjModel``; its off-screen buffer (``vis.global.offwidth/
            offheight``) must be at least width x height.
        width, height: image size (pixels).
        camera_name: MuJoCo camera name (full, with any attach prefix).
        liver_flex_name: flex whose pixels form ``Frame.seg_liver``.
        liver_object: (MuJoCo object type, name) whose pixels form ``Frame.seg_liver``
            instead (a decoupled liver's skin); overrides ``liver_flex_name``.
        depth: read the depth (from the same pass as RGB); False: ``depth_m`` is zeros.
        segmentation: draw the segmentation pass; False: ``seg`` is -1 and ``seg_liver`` False.
            Both can be switched per frame through ``do_depth`` / ``do_seg``.
        cull: skip the geoms wholly outside the view frustum (the same image); ignored where
            the model has shadow-casting lights or reflective materials (:attr:`cull`).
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
        max_geom: int = 10000,
        liver_object: tuple[int, str] | None = None,
        cull: bool = True,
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
        obj_type, obj_name = liver_object or (int(mujoco.mjtObj.mjOBJ_FLEX), liver_flex_name)
        self.liver_obj_type = int(obj_type)
        self.liver_flex_id = mujoco.mj_name2id(model, self.liver_obj_type, obj_name)
        self.do_depth, self.do_seg = bool(depth), bool(segmentation)
        #: depth from the RGB pass (no multisampling), else a pass of its own
        self.one_pass = int(model.vis.quality.offsamples) == 0
        #: frustum culling of geoms on: asked for, and nothing outside the view can show in it
        #: (no shadow-casting light, no reflective material)
        self.cull = bool(cull) and not (
            np.any(model.light_castshadow) or np.any(model.mat_reflectance > 0)
        )
        #: geoms left out of the last frame drawn by the culling
        self.n_culled = 0
        # bounding spheres about geom_xpos with a margin; planes (rbound 0: infinite) never culled
        rb = np.asarray(model.geom_rbound, float)
        self._cull_radius = np.where(rb > 0, rb * 1.01 + 1e-4, np.inf)
        self._scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = self.cam_id
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._gl = mujoco.GLContext(self.width, self.height) if hasattr(mujoco, "GLContext") else None
        self._ctx = None
        try:
            if self._gl is not None:
                self._gl.make_current()
            self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
            self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        except BaseException:
            self.close()
            raise
        # flipped (OpenGL rows run bottom-up) into these on every frame
        self._rgb_gl = np.empty((self.height, self.width, 3), np.uint8)
        self._z_gl = np.empty((self.height, self.width), np.float32)

    def render(self, data: mujoco.MjData, index: int = 0) -> Frame:
        """Render the current state of ``data`` (call after mj_step/mj_forward)."""
        if self._ctx is None:
            raise RuntimeError("SceneRenderer.render() after close()")
        if self._gl is not None:
            self._gl.make_current()
        H, W, scn = self.height, self.width, self._scene
        mujoco.mjv_updateScene(
            self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL.value, scn
        )
        self.n_culled = self._cull_outside_view(data) if self.cull else 0
        mujoco.mjr_render(self._rect, scn, self._ctx)
        if self.do_depth and self.one_pass:
            mujoco.mjr_readPixels(self._rgb_gl, self._z_gl, self._rect, self._ctx)
        else:
            mujoco.mjr_readPixels(self._rgb_gl, None, self._rect, self._ctx)
        rgb = self._rgb_gl[::-1].copy()
        if self.do_depth:
            if not self.one_pass:
                self._flat_pass(self._z_gl, depth=True)
            depth = linear_depth(self._z_gl[::-1], self.model, bool(scn.camera[0].orthographic))
        else:
            depth = np.zeros((H, W), np.float32)
        if self.do_seg:
            seg = self._segmentation()
        else:
            seg = np.full((H, W, 2), -1, np.int32)
        if self.liver_flex_id >= 0 and self.do_seg:
            seg_liver = (seg[..., 1] == self.liver_obj_type) & (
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

    def _cull_outside_view(self, data: mujoco.MjData) -> int:
        """Mark the updated scene's geoms wholly outside the view frustum as not drawn
        (``mjGEOM_NONE``); returns how many. The frustum is the one ``mjr_render`` draws with:
        the two eyes' average camera, its near-plane window widened to the viewport's aspect."""
        scn = self._scene
        if scn.stereo != mujoco.mjtStereo.mjSTEREO_NONE:
            return 0
        cam = mujoco.mjv_averageCamera(scn.camera[0], scn.camera[1])
        if cam.orthographic or cam.projection != 0 or cam.distortion.any():
            return 0
        half_w = 0.5 * self.width / self.height * (cam.frustum_top - cam.frustum_bottom)
        window = (cam.frustum_center - half_w, cam.frustum_center + half_w,
                  cam.frustum_bottom, cam.frustum_top)
        out = spheres_outside_frustum(data.geom_xpos, self._cull_radius, cam.pos, cam.forward,
                                      cam.up, window, cam.frustum_near, cam.frustum_far)
        if not out.any():
            return 0
        n, geom_type = 0, int(mujoco.mjtObj.mjOBJ_GEOM)
        for g in scn.geoms[: scn.ngeom]:
            if g.objtype == geom_type and out[g.objid]:
                g.type = mujoco.mjtGeom.mjGEOM_NONE
                n += 1
        return n

    def _flat_pass(self, out: np.ndarray, depth: bool) -> None:
        """Draw the scene already updated with flat ID colours (no multisampling, no lighting)
        and read the z-buffer (``depth``) or the colours into ``out``."""
        scn = self._scene
        flags = scn.flags.copy()
        try:
            scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
            scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
            mujoco.mjr_render(self._rect, scn, self._ctx)
            if depth:
                mujoco.mjr_readPixels(None, out, self._rect, self._ctx)
            else:
                mujoco.mjr_readPixels(out, None, self._rect, self._ctx)
        finally:
            np.copyto(scn.flags, flags)

    def _segmentation(self) -> np.ndarray:
        """The ID-colour pass of the scene already updated: (H, W, 2) int32 (object id, type)."""
        scn = self._scene
        ids = np.empty((self.height, self.width, 3), np.uint8)
        self._flat_pass(ids, depth=False)
        ids = ids[::-1].astype(np.uint32)
        segid = ids[..., 0] + (ids[..., 1] << 8) + (ids[..., 2] << 16)
        table = np.full((scn.ngeom + 1, 2), -1, np.int32)  # segid 0: background
        for g in scn.geoms[: scn.ngeom]:
            if g.segid != -1:
                table[g.segid + 1] = (g.objid, g.objtype)
        return table[segid]

    def close(self) -> None:
        ctx, gl = getattr(self, "_ctx", None), getattr(self, "_gl", None)
        self._ctx = self._gl = None
        if ctx is not None:
            if gl is not None:
                with gl.as_current():
                    ctx.free()
            else:
                ctx.free()
        if gl is not None:
            gl.free()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
