"""This frame's metrics from the ground truth (names as in metrics.json)."""

from __future__ import annotations

import numpy as np

from lapservo.geometry import pose_error


def rms_px(d: np.ndarray) -> float:
    """Root-mean-square length of (K, 2) pixel differences (NaN when K = 0)."""
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else float("nan")


def view_metrics(
    uv_true_all: np.ndarray,
    vis_true_all: np.ndarray,
    uv_ref_all: np.ndarray,
    vis_ref_all: np.ndarray,
    roi_mask_all: np.ndarray,
) -> dict:
    """View errors over every liver vertex seen both now and from the reference (px):
    ``view_error_px`` over all of them, ``roi_view_error_px`` over those in the ROI."""
    both = vis_true_all & vis_ref_all
    roi_both = both & roi_mask_all
    return {
        "view_error_px": rms_px(uv_true_all[both] - uv_ref_all[both]),
        "roi_view_error_px": rms_px(uv_true_all[roi_both] - uv_ref_all[roi_both]),
        "_both": both,
    }


def tracked_metrics(
    uv_tracked: np.ndarray,
    valid: np.ndarray,
    uv_true: np.ndarray,
    vis_true: np.ndarray,
    uv_ref: np.ndarray,
    both: np.ndarray,
    roi_tracked: np.ndarray,
) -> dict:
    """Metrics of the tracked subset (N): the ROI error over the tracked ROI vertices seen now
    and from the reference, the tracker's error over its valid visible points, its valid share."""
    roi_tr = roi_tracked & both
    tv = valid & vis_true
    return {
        "roi_tracked_view_error_px": rms_px(uv_true[roi_tr] - uv_ref[roi_tr]),
        "tracker_error_px": rms_px(uv_tracked[tv] - uv_true[tv]),
        "tracker_valid_fraction": float(np.mean(valid)) if len(valid) else float("nan"),
    }


def pose_metrics(T_world_cam: np.ndarray, T_world_ref: np.ndarray, rcm_error_m: float) -> dict:
    d_m, d_rad = pose_error(T_world_cam, T_world_ref)
    return {
        "pose_deviation_mm": d_m * 1e3,
        "pose_deviation_deg": float(np.degrees(d_rad)),
        "rcm_error_mm": rcm_error_m * 1e3,
    }
