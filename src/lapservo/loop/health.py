"""Run health: the ``status`` and ``warnings`` of metrics.json, from the per-frame series and
the ``[health]`` bounds. Pure numpy.

status: ``ok`` (completed, no bound broken), ``degraded`` (completed, some bound broken: one
warning each), ``failed`` (an error stopped the run), ``interrupted`` (a signal or Ctrl-C).
"""

from __future__ import annotations

import numpy as np

from lapservo.run_config import HealthSection

#: Process exit codes of ``lapservo run`` (README, "Exit codes").
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_DEGRADED = 0, 1, 2, 3


def _arr(series: dict, key: str) -> np.ndarray:
    return np.asarray(series.get(key, []), dtype=float)


def assess(series: dict, dt_frame: float, h: HealthSection) -> list[str]:
    """One warning string per broken ``[health]`` bound (empty: healthy)."""
    warn: list[str] = []
    n = len(series.get("t_s", []))
    if n == 0:
        return ["no frame was run"]
    rcm = _arr(series, "rcm_error_mm")
    if np.nanmax(rcm, initial=0.0) > h.max_rcm_error_mm:
        warn.append(
            f"RCM (trocar) error reached {np.nanmax(rcm):.2f} mm > health.max_rcm_error_mm = "
            f"{h.max_rcm_error_mm} mm"
        )
    vis = _arr(series, "roi_visible_fraction")
    lost = int(np.sum(~(vis >= h.min_roi_visible_fraction))) if vis.size else 0
    if lost * dt_frame > h.max_view_lost_s:
        roi = _arr(series, "roi_view_error_px")
        warn.append(
            f"view of the ROI lost for {lost * dt_frame:.2f} s ({lost} of {n} frames with less "
            f"than {h.min_roi_visible_fraction:.0%} of the ROI in the image; the ROI error "
            f"covers {int(np.isfinite(roi).sum())} of {n} frames); health.max_view_lost_s = "
            f"{h.max_view_lost_s} s"
        )
    valid = _arr(series, "tracker_valid_fraction")
    if valid.size and np.nanmean(valid) < h.min_tracker_valid_fraction:
        warn.append(
            f"tracker reported only {np.nanmean(valid):.0%} of its vertices valid on average < "
            f"health.min_tracker_valid_fraction = {h.min_tracker_valid_fraction:.0%}"
        )
    fb = _arr(series, "controller_fallback")
    if fb.size and np.nanmean(fb) > h.max_fallback_fraction:
        warn.append(
            f"controller fell back (no feedback) in {int(np.nansum(fb))} of {n} frames "
            f"({np.nanmean(fb):.0%}) > health.max_fallback_fraction = {h.max_fallback_fraction:.0%}"
        )
    pose = _arr(series, "pose_deviation_mm")
    if np.nanmax(pose, initial=0.0) > h.max_pose_deviation_mm:
        warn.append(
            f"camera deviated {np.nanmax(pose):.1f} mm from the reference path > "
            f"health.max_pose_deviation_mm = {h.max_pose_deviation_mm} mm"
        )
    roi = _arr(series, "roi_view_error_px")
    if np.isfinite(roi).any() and np.nanpercentile(roi, 95) > h.max_roi_view_error_px:
        warn.append(
            f"ROI view error p95 {np.nanpercentile(roi, 95):.1f} px > "
            f"health.max_roi_view_error_px = {h.max_roi_view_error_px} px"
        )
    warn += oscillation_warnings(series, dt_frame, h)
    jl = int(np.nansum(_arr(series, "joint_limit_violation")))
    if jl > h.max_joint_limit_violations:
        warn.append(
            f"a joint was outside its range in {jl} frames > health.max_joint_limit_violations "
            f"= {h.max_joint_limit_violations}"
        )
    return warn


#: Series of the feedback twist components (mm/s, deg/s), written by the closed loop.
_FB = ("fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s", "fb_wx_deg_s", "fb_wy_deg_s", "fb_wz_deg_s")


def following_ratio(series: dict, dt_frame: float, settle_s: float) -> float:
    """RMS of the ROI view error over RMS of the ROI's own motion (``roi_motion_px``, the error
    the camera would have on gamma(t)) after ``settle_s``, over the frames where both are
    finite: below 1 the feedback attenuates the organ's motion, above 1 it amplifies it.
    NaN without the motion series (series written before it); inf for a still organ."""
    skip = int(round(settle_s / dt_frame))
    err, motion = _arr(series, "roi_view_error_px")[skip:], _arr(series, "roi_motion_px")[skip:]
    if motion.size != err.size or motion.size == 0:
        return float("nan")
    both = np.isfinite(err) & np.isfinite(motion)
    if not both.any():
        return float("nan")
    e, m = _rms(err[both]), _rms(motion[both])
    return e / m if m > 0 else float("inf")


def oscillation_warnings(series: dict, dt_frame: float, h: HealthSection) -> list[str]:
    """The oscillation check: a feedback-twist component whose RMS after ``settle_s`` is above
    its bound, while the loop does not follow the organ: the ROI error is more than
    ``health.max_following_ratio`` of the organ's own motion (:func:`following_ratio`; NaN,
    no motion series: flagged on the RMS alone). Following fast breathing needs a large twist
    that removes most of the motion (ratio 0.2-0.4 on harsh); a limit cycle's twist leaves
    0.7-1.6 of it (docs/reliability.md, "Oscillation or following")."""
    skip = int(round(h.settle_s / dt_frame))
    ratio = following_ratio(series, dt_frame, h.settle_s)
    if ratio <= h.max_following_ratio:  # False for NaN: flagged on the RMS alone
        return []
    why = "" if np.isnan(ratio) else (
        f", and the ROI error is {ratio:.2f} of the organ's own motion > "
        f"health.max_following_ratio = {h.max_following_ratio} (not following it)")
    warn = []
    for keys, bound, unit, name in (
        (_FB[:3], h.max_feedback_rms_mm_s, "mm/s", "max_feedback_rms_mm_s"),
        (_FB[3:], h.max_feedback_rms_deg_s, "deg/s", "max_feedback_rms_deg_s"),
    ):
        rms = {k: _rms(_arr(series, k)[skip:]) for k in keys}
        worst = max(rms, key=rms.get)
        if rms[worst] > bound:
            warn.append(
                f"oscillation or a gain too high: the feedback twist's {worst[3:5]} has RMS "
                f"{rms[worst]:.1f} {unit} > health.{name} = {bound} {unit}{why}"
            )
    return warn


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def status_of(completed: bool, error: BaseException | None, warnings: list[str]) -> str:
    """ok | degraded | failed | interrupted."""
    if error is not None:
        return "interrupted" if isinstance(error, KeyboardInterrupt) else "failed"
    if not completed:
        return "interrupted"
    return "degraded" if warnings else "ok"


def exit_code(status: str, signum: int | None = None) -> int:
    """The process exit code of a run with this status (interrupted: 128 + the signal)."""
    if status == "ok":
        return EXIT_OK
    if status == "degraded":
        return EXIT_DEGRADED
    if status == "interrupted":
        return 128 + (signum or 2)
    return EXIT_FAILED
