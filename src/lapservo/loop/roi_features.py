"""The ROI's own mesh as the controller's features (``controller.features = "estimated"``).

With a surface estimate every ROI vertex has a position each frame, tracked or not (on the
silhouette, under an instrument), so the controller can servo on the whole region the surgeon
looks at: its points are the ROI vertices visible in the estimate, its triangles the mesh's own
ROI faces (every corner in the ROI), wound so that a face turned to the camera has a positive
image area (the orientation the controllers' area weights and usable-triangle test expect).
``"estimated_view"`` takes every face of the mesh instead (the whole surface the estimate sees),
with the multipliers the tracked mesh's triangles get (``plan.roi_weight`` in the ROI, 1 out).
Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.control.weights import roi_weights
from lapservo.errors import ConfigError
from lapservo.geometry import triangle_areas_2d

#: The ``controller.features`` values that servo on the surface estimate.
ESTIMATED = ("estimated", "estimated_view")


@dataclass(frozen=True)
class RoiFeatures:
    """R ROI vertices and T triangles over them.

    vertex_ids (R,) into the M surface vertices; faces (T, 3) indices into the R, positive
    image area when facing the camera; roi_tri (T,) the triangles' ROI multipliers (all 1:
    every triangle is in the ROI)."""

    vertex_ids: np.ndarray
    faces: np.ndarray
    roi_tri: np.ndarray


def roi_features(faces_all: np.ndarray, roi_mask: np.ndarray, V_world: np.ndarray,
                 T_world_cam: np.ndarray, camera: PinholeCamera,
                 roi_weight: float | None = None) -> RoiFeatures:
    """The ROI's faces of the surface mesh ``faces_all`` (F, 3) with every corner in
    ``roi_mask`` (M,), re-indexed, wound from the view ``T_world_cam`` (4, 4) of the surface
    points ``V_world`` (M, 3): the faces turned to that camera decide the image orientation of
    the mesh's winding (one sign for the whole outward-wound surface).

    ``roi_weight`` given: every face of the mesh instead (the whole surface the estimate sees,
    ``controller.features = "estimated_view"``), each with the multiplier the tracked mesh's
    triangles get (the mean over its corners of ``roi_weight`` in the ROI, 1 outside)."""
    F = np.asarray(faces_all, np.int64)
    roi = np.asarray(roi_mask, bool)
    Fr = F[roi[F].all(axis=1)] if roi_weight is None else F
    if len(Fr) == 0:
        raise ValueError("the region of interest has no triangle of the mesh (all 3 corners in it)")
    ids = np.unique(Fr)
    local = np.full(len(roi), -1, np.int64)
    local[ids] = np.arange(len(ids))
    faces = local[Fr]
    P = world_to_camera(T_world_cam, np.asarray(V_world, float)[ids])
    n = np.cross(P[faces[:, 1]] - P[faces[:, 0]], P[faces[:, 2]] - P[faces[:, 0]])
    facing = np.einsum("ij,ij->i", n, -P[faces].mean(axis=1)) > 0  # outward normal to the eye
    a = triangle_areas_2d(camera.project(P), faces)
    sign = np.sign(np.median(a[facing])) if facing.any() else 1.0
    if sign < 0:
        faces = faces[:, ::-1].copy()
    if roi_weight is None:
        return RoiFeatures(ids, faces, np.ones(len(faces)))
    return RoiFeatures(ids, faces, roi_weights(faces, np.where(roi[ids], float(roi_weight), 1.0)))


def roi_features_for(cfg, truth, T_world_cam_home: np.ndarray,
                     camera: PinholeCamera) -> RoiFeatures | None:
    """The features of a loop's ground-truth view ``truth`` (its faces, ROI mask and rest
    surface points) for the scene configuration ``cfg``: the ROI's mesh with
    ``controller.features = "estimated"``, the whole surface painted with ``plan.roi_weight``
    with ``"estimated_view"``, else None."""
    features = cfg.controller.features
    if features not in ESTIMATED:
        return None
    w = cfg.plan.roi_weight if features == "estimated_view" else None
    return roi_features(truth.faces, truth.roi_mask, truth.V_rest, T_world_cam_home, camera, w)


def check_features(controller_cfg, has_estimator: bool) -> None:
    """``controller.features = "estimated"``, ``controller.depth = "estimate"`` and
    ``controller.feedforward = "prediction"`` need a surface estimator: a ConfigError naming
    the keys otherwise. With estimated features the depths are the estimate's, so
    ``controller.depth = "image"`` (which would be ignored) is refused too."""
    for key, value, needs in (("features", controller_cfg.features, ESTIMATED),
                              ("depth", controller_cfg.depth, ("estimate",)),
                              ("feedforward", controller_cfg.feedforward, ("prediction",))):
        if value in needs and not has_estimator:
            raise ConfigError(
                f"key 'controller.{key}' = {value!r} needs a surface estimator: set key "
                f"'estimator.name' (rest, rigid, deform, deform_depth or 'module:Class'), "
                f"it is 'none'"
            )
    if controller_cfg.features in ESTIMATED and controller_cfg.depth == "image":
        raise ConfigError(
            "key 'controller.depth' = 'image' is not used with controller.features = "
            f"{controller_cfg.features!r}: the ROI's depths are then the estimate's (an "
            "estimator that reads the depth image: estimator.name = 'deform_depth'); leave "
            "controller.depth at 'model' or set 'estimate'"
        )


def controller_triangles_px(rec, faces_tracked: np.ndarray, roi: RoiFeatures | None) -> np.ndarray:
    """(U, 3, 2) pixels of the triangles the controller used in the frame record ``rec``: the
    tracked triangles ``faces_tracked`` at the tracked pixels, or with ``roi`` (estimated
    features) the ROI mesh's at the estimate's pixels."""
    used = rec.control.used
    if roi is None or rec.estimate is None:
        return rec.uv_tracked_px[faces_tracked[used]]
    return np.asarray(rec.estimate.uv_px)[roi.vertex_ids][roi.faces[used]]
