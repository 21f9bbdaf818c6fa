"""One ground-truth view of a frame: the true projections, visibility and view metrics.

The loop's metrics, the environment's reward and termination (:meth:`lapservo.env.ViewHoldEnv.
view_now`) and the observers use this one computation::

    truth = GroundTruthView.of_scene(scene, camera, roi_region, R_scope_cv)
    tf = truth.frame(scene.liver_surface_vertices_world(), T_world_cam, T_world_ref, depth_m)
    tf.roi_view_error_px, tf.uv_px[ids], tf.visible

A vertex's true pixel is that of its rendered surface point (the vertex plus the flex radius
along its normal, :func:`lapservo.scene.ground_truth.surface_points`); it is visible when in
front, in the image, facing the camera and not occluded in the rendered depth. The reference is
the rest surface seen from gamma(t). Pure numpy (the scene is read only in :meth:`of_scene`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.loop.frame_metrics import rms_px, view_metrics
from lapservo.scene.ground_truth import VertexNormals, project_vertices, surface_points
from lapservo.trocar import rcm_error_m


@dataclass(frozen=True)
class TruthFrame:
    """The ground truth of one frame (M surface vertices).

    uv_px (M, 2) / visible (M,): true pixels and visibility now; uv_ref_px / visible_ref: the
    rest surface seen from the reference pose; both (M,): seen in both; view_error_px,
    roi_view_error_px: RMS pixel distance now vs reference over all / ROI vertices seen in both
    (NaN when none); roi_visible_fraction: visible ROI vertices; roi_in_view_fraction: ROI
    vertices projecting into the image (occlusion and facing ignored); rcm_error_m: the
    shaft's distance from the trocar (m); P_world (M, 3): the true rendered surface points;
    roi_motion_px: RMS pixel distance, seen from the reference pose, of the true ROI from the
    rest ROI over the vertices of roi_view_error_px (the organ's own motion: the ROI error the
    camera would have exactly on gamma(t); NaN when none).
    """

    uv_px: np.ndarray
    visible: np.ndarray
    uv_ref_px: np.ndarray
    visible_ref: np.ndarray
    both: np.ndarray
    view_error_px: float
    roi_view_error_px: float
    roi_visible_fraction: float
    roi_in_view_fraction: float
    rcm_error_m: float
    P_world: np.ndarray | None = None
    roi_motion_px: float = float("nan")


class GroundTruthView:
    """The ground truth of the liver surface seen by the scope camera.

    Args:
        faces: (F, 3) liver triangles; n_vertices: M.
        V_rest_world: (M, 3) rest vertices (world, m); surface_offset_m: the flex radius.
        roi_mask: (M,) bool region of interest.
        camera: intrinsics; R_scope_cv (3, 3): scope axes in the camera frame; trocar_world (3,).
    Attributes: V_rest (M, 3) rendered rest surface points, N_rest (M, 3) their normals.
    """

    def __init__(self, faces: np.ndarray, n_vertices: int, V_rest_world: np.ndarray,
                 surface_offset_m: float, roi_mask: np.ndarray, camera: PinholeCamera,
                 R_scope_cv: np.ndarray, trocar_world: np.ndarray) -> None:
        self.faces = np.asarray(faces)
        self.normals = VertexNormals(self.faces, n_vertices)
        self.surface_offset_m = float(surface_offset_m)
        self.V_rest = surface_points(V_rest_world, self.normals(V_rest_world), surface_offset_m)
        self.N_rest = self.normals(self.V_rest)
        self.roi_mask = np.asarray(roi_mask, bool)
        self.camera, self.R_scope_cv = camera, R_scope_cv
        self.trocar_world = np.asarray(trocar_world, float)
        for a in (self.V_rest, self.N_rest, self.roi_mask):
            a.flags.writeable = False

    @classmethod
    def of_scene(cls, scene: Any, camera: PinholeCamera, roi_region: str,
                 R_scope_cv: np.ndarray) -> GroundTruthView:
        """The view of a built scene (:class:`lapservo.scene.compose.Scene`) at rest."""
        liver = scene.liver
        roi = np.zeros(liver.n_vertices, bool)
        roi[scene.region(roi_region)] = True
        return cls(liver.faces, liver.n_vertices, liver.vertices, scene.liver_surface_offset_m,
                   roi, camera, R_scope_cv, scene.trocar_world)

    def surface_now(self, V_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, N) of simulated vertices ``V_now`` (M, 3, world): their rendered surface points
        P (M, 3) and their vertex normals N (M, 3)."""
        N = self.normals(V_now)
        return surface_points(V_now, N, self.surface_offset_m), N

    def rcm_error_m(self, T_world_cam: np.ndarray) -> float:
        """The shaft's distance from the trocar (m) at a camera pose."""
        return rcm_error_m(T_world_cam, self.R_scope_cv, self.trocar_world)

    def frame(self, V_now: np.ndarray, T_world_cam: np.ndarray, T_world_ref: np.ndarray,
              depth_m: np.ndarray | None) -> TruthFrame:
        """The ground truth of a frame: the simulated vertices ``V_now`` (M, 3, world), the
        camera and reference poses (4, 4) and the rendered depth (H, W) (None: no occlusion)."""
        cam, off, roi = self.camera, self.surface_offset_m, self.roi_mask
        P, N_now = self.surface_now(V_now)
        uv, vis = project_vertices(P, T_world_cam, cam, depth_m=depth_m, surface_offset_m=off,
                                   normals_world=N_now)
        uv_r, vis_r = project_vertices(self.V_rest, T_world_ref, cam, normals_world=self.N_rest)
        view = view_metrics(uv, vis, uv_r, vis_r, roi)
        uv_roi = uv[roi]
        in_img = np.isfinite(uv_roi).all(axis=1) & cam.in_image(np.nan_to_num(uv_roi, nan=-1.0))
        return TruthFrame(
            uv, vis, uv_r, vis_r, view["_both"], view["view_error_px"],
            view["roi_view_error_px"], float(np.mean(vis[roi])), float(np.mean(in_img)),
            self.rcm_error_m(T_world_cam), P,
            self._roi_motion_px(P, T_world_ref, uv_r, view["_both"]),
        )

    def _roi_motion_px(self, P: np.ndarray, T_world_ref: np.ndarray, uv_ref: np.ndarray,
                       both: np.ndarray) -> float:
        """The ROI's own motion (px): its true surface points P[roi] against the rest surface,
        both seen from the reference pose, over the ROI vertices of ``roi_view_error_px``
        (seen now and from the reference)."""
        roi = self.roi_mask & both
        P_ref = world_to_camera(T_world_ref, P[roi])
        front = P_ref[:, 2] > 1e-3
        return rms_px(self.camera.project(P_ref[front]) - uv_ref[roi][front])
