"""The ``estimate`` observation key: the estimated ROI surface of the loop's estimator stage.

``estimate`` (R, 4) float32, R the ROI's vertex count (``plan.roi_region`` of the liver mesh, in
vertex-id order): per ROI vertex of the frame's :class:`lapservo.estimation.base.SurfaceEstimate`,
its pixel normalized to the image, ``(u - W/2) / (W/2)`` and ``(v - H/2) / (H/2)`` (clipped to
+-5), its depth along the optical axis in the current camera (m, clipped to [0, 10]), and 1
where the estimate sees it (in front, in the image, facing the camera), else 0; a vertex behind
the camera is (0, 0, 0, 0). It needs an estimator (``[estimator] name`` other than ``none``,
e.g. ``deform``); ``deform_depth`` reads the depth image, so the env renders (docs/env.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from lapservo.errors import InputError

#: Normalized pixels are clipped to +- this; depths to [0, DEPTH_CLIP_M].
PIXEL_CLIP = 5.0
DEPTH_CLIP_M = 10.0


def roi_size(cfg: Any) -> int:
    """R: the number of ROI vertices of the scene's liver mesh (the mesh is loaded, not the
    MuJoCo model built); InputError without an estimator."""
    if cfg.estimator.name == "none":
        raise InputError("ViewHoldEnv: observation key 'estimate' needs a surface estimator; "
                         "key 'estimator.name' = 'none'; allowed: rest, rigid, deform, "
                         "deform_depth or 'package.module:Class'")
    from lapservo.scene.compose import load_liver_mesh  # mujoco (the scene's module)

    regions = load_liver_mesh(cfg, log=lambda *a, **kw: None).regions
    return int(len(regions[cfg.plan.roi_region]))


def estimate_space(R: int) -> spaces.Box:
    """The Box of the ``estimate`` key for R ROI vertices."""
    lo = np.tile(np.array([-PIXEL_CLIP, -PIXEL_CLIP, 0.0, 0.0], np.float32), (R, 1))
    hi = np.tile(np.array([PIXEL_CLIP, PIXEL_CLIP, DEPTH_CLIP_M, 1.0], np.float32), (R, 1))
    return spaces.Box(lo, hi, (R, 4), np.float32)


class EstimateTap:
    """The loop's :class:`lapservo.loop.estimate.EstimatorStage`, keeping the last estimate
    (``last``: (frame index, SurfaceEstimate)); everything else is the stage's."""

    def __init__(self, stage: Any, loop: Any) -> None:
        self.stage, self.loop = stage, loop
        self.last: tuple[int, Any] | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stage, name)

    def update(self, *args: Any, **kwargs: Any) -> Any:
        est = self.stage.update(*args, **kwargs)
        self.last = (self.loop.k, est)
        return est


def observe_estimate(loop: Any, tap: EstimateTap, R: int) -> np.ndarray:
    """The ``estimate`` key (R, 4) float32 of the loop's current frame."""
    loop.measurement()  # runs the estimator stage for this frame (cached)
    out = np.zeros((R, 4), np.float32)
    if tap.last is None or tap.last[0] != loop.k or tap.last[1] is None:
        return out
    est = tap.last[1]
    roi = np.flatnonzero(loop.truth.roi_mask)
    if roi.size != R:
        raise InputError(f"ViewHoldEnv: the ROI has {roi.size} vertices, the 'estimate' space {R}")
    cam = loop.camera
    half = np.array([cam.width / 2.0, cam.height / 2.0])
    uv = np.asarray(est.uv_px, float)[roi]
    T = loop.scene.T_world_cam()
    Z = ((np.asarray(est.V_world_m, float)[roi] - T[:3, 3]) @ T[:3, :3])[:, 2]
    ok = np.isfinite(uv).all(axis=1) & (Z > 0)
    out[ok, :2] = np.clip((uv[ok] - half) / half, -PIXEL_CLIP, PIXEL_CLIP)
    out[ok, 2] = np.clip(Z[ok], 0.0, DEPTH_CLIP_M)
    out[:, 3] = ok & np.asarray(est.visible, bool)[roi]
    return out
