"""The reference stage of the loop: the plan's pose gamma(t) and the controller's Measurement.

    ref = Reference(traj, camera, V_rest, R_scope_cv, trocar_world, dt_frame, controller_cfg)
    T_ref = ref.gamma(t)                                   # (4, 4), read-only, memoised
    meas, B_rcm, uv_ref_tracked = ref.measure(t, frame, track, T_cam, T_ref, episode)

The Measurement holds the tracked pixels and depths, the reference pixels IM0(t) and depths of
the rest surface seen from gamma(t), the triangles, the ROI multipliers and the trocar's
feasible-twist basis. Pure numpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.control.controllers import Measurement
from lapservo.geometry import triangle_areas_2d
from lapservo.loop.prediction import prediction_twist
from lapservo.loop.roi_features import ESTIMATED
from lapservo.loop.shaping import depth_from_image
from lapservo.trocar import rcm_twist_basis


class Reference:
    """gamma(t) with its memo, and the frame's :class:`Measurement`.

    Args:
        traj: the plan (:class:`lapservo.trajectory.Trajectory`); ``traj`` may be replaced
            between episodes (the plan initializer does), which clears the memo.
        camera: intrinsics; V_rest (M, 3): rendered rest surface points (world, m);
        R_scope_cv (3, 3): scope axes in the camera frame; trocar_world (3,);
        dt_frame: the camera period (s); controller_cfg: ``[controller]`` (``depth``,
            ``rcm_subspace``, ``feedforward``); roi_mask (M,): the ROI, for the prediction's
            feed-forward.
    """

    #: gamma(t) values kept: the last frame's t and t + dt, and this one's.
    MEMO_SIZE = 4

    def __init__(self, traj: Any, camera: PinholeCamera, V_rest: np.ndarray,
                 R_scope_cv: np.ndarray, trocar_world: np.ndarray, dt_frame: float,
                 controller_cfg: Any, roi_mask: np.ndarray | None = None) -> None:
        self.traj, self.camera, self.V_rest = traj, camera, V_rest
        self.roi_mask = roi_mask
        self.R_scope_cv, self.trocar_world = R_scope_cv, trocar_world
        self.dt_frame, self.cc = dt_frame, controller_cfg
        self._gamma_of: Any = None
        self._memo: dict[float, np.ndarray] = {}
        #: the ROI's own mesh (:class:`lapservo.loop.roi_features.RoiFeatures`), set by the loop
        #: when ``controller.features = "estimated"``
        self.roi: Any = None

    def reset(self) -> None:
        """A new episode: gamma(t) evaluated afresh."""
        self._gamma_of = None

    def gamma(self, t: float) -> np.ndarray:
        """The plan's reference pose gamma(t) (4, 4), read-only, each t evaluated once: a frame
        asks for its t twice and for t + dt once, and t + dt is most often the next frame's t
        to the bit (a pure function of t: the same numbers, a third of the evaluations)."""
        if self._gamma_of is not self.traj:
            self._gamma_of, self._memo = self.traj, {}
        T = self._memo.get(t)
        if T is None:
            if len(self._memo) >= self.MEMO_SIZE:
                self._memo.clear()
            T = self.traj.T_world_cam(t)
            T.flags.writeable = False
            self._memo[t] = T
        return T

    def rcm_basis(self, T_cam: np.ndarray) -> np.ndarray:
        """(6, 4) the trocar's feasible camera twists at the camera pose ``T_cam``."""
        shaft_axis = T_cam[:3, :3] @ self.R_scope_cv.T[:, 2]
        return rcm_twist_basis(T_cam, self.trocar_world, shaft_axis)

    def feedforward(self, estimate: Any, T_cam: np.ndarray, B_rcm: np.ndarray
                    ) -> np.ndarray | None:
        """(6,) the prediction's feed-forward twist (``controller.feedforward = "prediction"``:
        :func:`lapservo.loop.prediction.prediction_twist` over the ROI vertices the estimate
        sees), or None (``"none"``)."""
        if self.cc.feedforward != "prediction" or estimate is None:
            return None
        idx = np.flatnonzero(np.asarray(self.roi_mask, bool) & np.asarray(estimate.visible, bool))
        return prediction_twist(estimate.V_world_m, estimate.V_next_world_m, idx, T_cam,
                                B_rcm if self.cc.rcm_subspace else None, self.dt_frame)

    def measure(self, t: float, frame: Any, track: Any, T_cam: np.ndarray, T_ref: np.ndarray,
                episode: Any, estimate: Any = None
                ) -> tuple[Measurement, np.ndarray, np.ndarray]:
        """The controller's input at time ``t``, the trocar basis B_rcm (6, 4) and the
        reference pixels (N, 2) of the tracked vertices (the Measurement's own with tracked
        features).

        ``estimate``: the estimator's :class:`SurfaceEstimate` of the frame (None: no estimator
        stage). ``controller.features = "estimated"`` servoes on every ROI vertex visible in it
        (:mod:`lapservo.loop.roi_features`); ``controller.depth = "estimate"`` takes the tracked
        vertices' depths from it."""
        ids, cc = episode.vertex_ids, self.cc
        P_ref = world_to_camera(T_ref, self.V_rest[ids])
        uv_ref = self.camera.project(P_ref)
        B_rcm = self.rcm_basis(T_cam)
        if cc.features in ESTIMATED:
            return self._measure_estimated(t, T_cam, T_ref, estimate, B_rcm), B_rcm, uv_ref
        Z_model = world_to_camera(T_cam, self.V_rest[ids])[:, 2]
        if cc.depth == "model":
            Z = Z_model
        elif cc.depth == "estimate":
            Z = world_to_camera(T_cam, estimate.V_world_m[ids])[:, 2]
        else:
            Z = depth_from_image(frame, track.uv_px, Z_model)
        meas = self._measurement(t, track.uv_px, track.valid, Z, uv_ref, P_ref, episode.faces,
                                 episode.roi_tri, B_rcm)
        return meas, B_rcm, uv_ref

    def _measure_estimated(self, t: float, T_cam: np.ndarray, T_ref: np.ndarray, estimate: Any,
                           B_rcm: np.ndarray) -> Measurement:
        """The Measurement over the ROI's own mesh: the estimated vertices' pixels and depths
        where the estimate sees them, the rest surface's from gamma(t) as the reference."""
        rf = self.roi
        ids = rf.vertex_ids
        P_ref = world_to_camera(T_ref, self.V_rest[ids])
        uv_ref = self.camera.project(P_ref)
        Z = world_to_camera(T_cam, estimate.V_world_m[ids])[:, 2]
        valid = np.asarray(estimate.visible, bool)[ids] & (Z > 0)
        return self._measurement(t, np.asarray(estimate.uv_px)[ids], valid, Z, uv_ref, P_ref,
                                 rf.faces, rf.roi_tri, B_rcm)

    def _measurement(self, t: float, uv: np.ndarray, valid: np.ndarray, Z: np.ndarray,
                     uv_ref: np.ndarray, P_ref: np.ndarray, faces: np.ndarray, roi: np.ndarray,
                     B_rcm: np.ndarray) -> Measurement:
        """The :class:`Measurement` of points (uv, valid, Z) against their reference (uv_ref,
        P_ref in the reference camera) over ``faces`` with the ROI multipliers ``roi``."""
        return Measurement(
            uv_px=uv,
            valid=valid,
            Z_m=Z,
            uv_ref_px=uv_ref,
            Z_ref_m=P_ref[:, 2],
            faces=faces,
            area_ref_px2=triangle_areas_2d(uv_ref, faces),
            roi=roi,
            camera=self.camera,
            basis=B_rcm if self.cc.rcm_subspace else None,
            t_s=t,
            dt_s=self.dt_frame,
        )
