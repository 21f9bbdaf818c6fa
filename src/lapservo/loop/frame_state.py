"""What a frame's metrics need, captured before its physics, and the metrics made of it.

:class:`FrameState` holds the frame's own values (the live scene moves on with the physics), so
the metrics and the :class:`lapservo.loop.record.FrameRecord` can be made afterwards on any
thread (the observer thread of :mod:`lapservo.loop.pump`). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from lapservo.control.controllers import ControlOutput, Measurement
from lapservo.loop.frame_metrics import pose_metrics, rms_px, tracked_metrics

if TYPE_CHECKING:
    from lapservo.ik.result import IKResult
    from lapservo.loop.record import Episode
    from lapservo.loop.truth import TruthFrame

#: Per-frame series of the shaped feedback twist (oscillation check in lapservo.loop.health).
FEEDBACK_SERIES = ("fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s", "fb_wx_deg_s", "fb_wy_deg_s",
                   "fb_wz_deg_s")


def feedback_series(v: np.ndarray) -> dict:
    """The feedback twist (6,) (m/s, rad/s) as the FEEDBACK_SERIES values (mm/s, deg/s)."""
    vals = np.concatenate([v[:3] * 1e3, np.degrees(v[3:])])
    return {k: float(x) for k, x in zip(FEEDBACK_SERIES, vals, strict=True)}


@dataclass
class FrameState:
    """One frame at its time (before its physics): the rendered frame, the track used, the
    Measurement, the control output, the camera twist (6,), the joints q (6,) and speeds qd,
    the IK result, the camera and reference poses (4, 4), the simulated liver V_now (M, 3),
    the shaped feedback (6,), the estimate (None without an estimator), the tracked vertices'
    reference pixels (N, 2) (the Measurement's with tracked features) and the stage times."""

    index: int
    t_s: float
    frame: Any
    track: Any
    meas: Measurement
    out: ControlOutput
    twist: np.ndarray
    q: np.ndarray
    ik: IKResult
    T_cam: np.ndarray
    T_ref: np.ndarray
    V_now: np.ndarray
    qd: np.ndarray
    feedback: np.ndarray
    estimate: Any = None
    uv_ref_tracked: np.ndarray | None = None
    timings_ms: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.uv_ref_tracked is None:  # tracked features: the Measurement's own
            self.uv_ref_tracked = self.meas.uv_ref_px


def frame_metrics(s: FrameState, tf: TruthFrame, ep: Episode, q_lower: np.ndarray,
                  q_upper: np.ndarray, roi_mask: np.ndarray | None = None
                  ) -> tuple[dict, np.ndarray]:
    """(the frame's metrics, names as in metrics.json; the true pixels (N, 2) of the tracked
    vertices) from its state and its ground truth ``tf``; ``roi_mask`` (M,): the ROI, for the
    estimate's metrics (with an estimator)."""
    ids, track, out, twist, q = ep.vertex_ids, s.track, s.out, s.twist, s.q
    m = {"t_s": s.meas.t_s, "view_error_px": tf.view_error_px,
         "roi_view_error_px": tf.roi_view_error_px,
         "roi_visible_fraction": tf.roi_visible_fraction, "roi_motion_px": tf.roi_motion_px}
    m.update(tracked_metrics(track.uv_px, track.valid, tf.uv_px[ids], tf.visible[ids],
                             s.uv_ref_tracked, tf.both[ids], ep.roi_tracked))
    m.update(pose_metrics(s.T_cam, s.T_ref, tf.rcm_error_m))
    clearance_m = float(np.min(np.linalg.norm(s.V_now - s.T_cam[:3, 3], axis=1)))
    m.update(
        triangles_used=out.n_triangles,
        controller_fallback=float(out.case == "fallback"),
        **feedback_series(s.feedback),
        joint_speed_max_rad_s=float(np.abs(s.qd).max()),
        joint_limit_violation=float(
            np.any(q < q_lower - 1e-3) or np.any(q > q_upper + 1e-3)
        ),
        twist_lin_mm_s=float(np.linalg.norm(twist[:3]) * 1e3),
        twist_ang_deg_s=float(np.degrees(np.linalg.norm(twist[3:]))),
        scope_liver_clearance_mm=clearance_m * 1e3,
    )
    if s.estimate is not None:
        m.update(estimate_metrics(s.estimate, tf, ep, roi_mask))
    return m, tf.uv_px[ids]


def estimate_metrics(est: Any, tf: TruthFrame, ep: Episode, roi_mask: np.ndarray) -> dict:
    """The surface estimate against the truth (metrics.json names): RMS 3-D error (mm) over
    every surface vertex, over the ROI and over the ROI vertices the tracker does not follow
    (or follows but reports invalid this frame); the RMS pixel distance of the ROI's estimated
    projection from its true one over the ROI vertices truly visible (NaN when none)."""
    d = np.linalg.norm(np.asarray(est.V_world_m) - tf.P_world, axis=1) * 1e3
    roi = np.asarray(roi_mask, bool)
    followed = np.zeros(len(roi), bool)
    followed[ep.vertex_ids] = True
    untracked = roi & ~followed

    def rms(x):
        return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")

    vis = roi & tf.visible & np.isfinite(np.asarray(est.uv_px)).all(axis=1)
    return {
        "estimate_error_mm": rms(d),
        "estimate_roi_error_mm": rms(d[roi]),
        "estimate_roi_untracked_error_mm": rms(d[untracked]),
        "estimate_view_error_px": rms_px(np.asarray(est.uv_px)[vis] - tf.uv_px[vis]),
    }
