"""The run-health verdict (lapservo.loop.health) bound by bound, written to kill the mutants
that survived scripts/mutation.sh (docs/reliability.md, "Mutation testing"): each bound warns
just above it and not at it, each warning names the series it read and its numbers, and the
status and exit code of every outcome."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lapservo.loop.health import (
    EXIT_DEGRADED,
    EXIT_FAILED,
    EXIT_OK,
    assess,
    exit_code,
    following_ratio,
    oscillation_warnings,
    status_of,
)
from lapservo.run_config import HealthSection

DT = 0.1  # s per frame: 10 frames = 1 s
H = HealthSection()


def _healthy(n: int = 20, **over) -> dict:
    s = {"t_s": list(np.arange(n) * DT)}
    for k in ("rcm_error_mm", "pose_deviation_mm", "roi_view_error_px", "joint_limit_violation",
              "controller_fallback", "fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s", "fb_wx_deg_s",
              "fb_wy_deg_s", "fb_wz_deg_s"):
        s[k] = [0.0] * n
    s["roi_visible_fraction"] = [1.0] * n
    s["tracker_valid_fraction"] = [1.0] * n
    s.update(over)
    return s


def _one(series: dict, h: HealthSection = H) -> str:
    w = assess(series, DT, h)
    assert len(w) == 1, w
    return w[0]


def test_a_healthy_run_and_a_run_without_frames():
    assert assess(_healthy(), DT, H) == []
    assert assess({"t_s": []}, DT, H) == ["no frame was run"]
    assert assess({}, DT, H) == ["no frame was run"]
    # one frame is a run: judged, not "no frame"
    assert assess(_healthy(1), DT, H) == []


def test_a_run_with_only_its_times_is_healthy():
    """Series the loop did not write (older metrics) count as nothing broken, without a numpy
    warning (an empty nanmax or nanmean)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert assess({"t_s": [0.0, 0.1, 0.2]}, DT, H) == []


def test_rcm_bound():
    at = _healthy(rcm_error_mm=[0.5] * 19 + [1.0])
    assert assess(at, DT, H) == []  # at the bound: not broken
    w = _one(_healthy(rcm_error_mm=[0.5] * 19 + [1.25]))
    assert w == "RCM (trocar) error reached 1.25 mm > health.max_rcm_error_mm = 1.0 mm"
    # NaN frames (no measurement) are skipped, not taken as a break
    assert assess(_healthy(rcm_error_mm=[float("nan")] * 20), DT, H) == []


def test_view_lost_bound_counts_frames_below_the_visible_share():
    """6 frames at exactly 0.3 visible (not lost) and 5 below: 0.5 s lost = the bound, ok; 6
    below: 0.6 s, warned with the frame counts and the ROI error's coverage."""
    vis = [1.0] * 9 + [0.3] * 6 + [0.1] * 5
    assert assess(_healthy(roi_visible_fraction=vis), DT, H) == []
    vis6 = [1.0] * 8 + [0.3] * 6 + [0.1] * 6
    roi = [1.0] * 14 + [float("nan")] * 6
    w = _one(_healthy(roi_visible_fraction=vis6, roi_view_error_px=roi))
    assert w == (
        "view of the ROI lost for 0.60 s (6 of 20 frames with less than 30% of the ROI in the "
        "image; the ROI error covers 14 of 20 frames); health.max_view_lost_s = 0.5 s"
    )
    nan_vis = [float("nan")] * 6 + [1.0] * 14  # no measurement counts as lost
    assert "lost for 0.60 s" in _one(_healthy(roi_visible_fraction=nan_vis))


def test_tracker_validity_bound():
    assert assess(_healthy(tracker_valid_fraction=[0.5] * 20), DT, H) == []
    w = _one(_healthy(tracker_valid_fraction=[0.4] * 20))
    assert w == (
        "tracker reported only 40% of its vertices valid on average < "
        "health.min_tracker_valid_fraction = 50%"
    )


def test_fallback_bound():
    assert assess(_healthy(controller_fallback=[1.0] * 2 + [0.0] * 18), DT, H) == []  # 10 %
    w = _one(_healthy(controller_fallback=[1.0] * 3 + [0.0] * 17))
    assert w == (
        "controller fell back (no feedback) in 3 of 20 frames (15%) > "
        "health.max_fallback_fraction = 10%"
    )


def test_pose_deviation_bound():
    assert assess(_healthy(pose_deviation_mm=[30.0] * 20), DT, H) == []
    w = _one(_healthy(pose_deviation_mm=[1.0] * 19 + [31.26]))
    assert w == (
        "camera deviated 31.3 mm from the reference path > health.max_pose_deviation_mm = 30.0 mm"
    )


def test_roi_error_bound_is_on_the_95th_percentile_of_the_frames_with_a_value():
    roi = [10.0] * 19 + [40.0]  # p95 = 38.5: ok although one frame is at 40
    assert assess(_healthy(roi_view_error_px=roi), DT, H) == []
    roi = [50.0] * 20
    assert _one(_healthy(roi_view_error_px=roi)) == (
        "ROI view error p95 50.0 px > health.max_roi_view_error_px = 40.0 px"
    )
    # NaN frames are left out of the percentile; all NaN: nothing to judge
    assert assess(_healthy(roi_view_error_px=[float("nan")] * 10 + [5.0] * 10), DT, H) == []
    assert assess(_healthy(roi_view_error_px=[float("nan")] * 20), DT, H) == []


@pytest.mark.parametrize("key,bound,unit,name", [
    ("fb_vz_mm_s", 10.0, "mm/s", "max_feedback_rms_mm_s"),
    ("fb_wx_deg_s", 6.0, "deg/s", "max_feedback_rms_deg_s"),
])
def test_feedback_rms_bounds_after_the_settle_time(key, bound, unit, name):
    """A constant |x| has RMS |x|: at the bound ok, above warned naming the component; frames in
    the first settle_s (10 frames) are not counted, NaNs are skipped."""
    n = 20
    at = [99.0] * 10 + [bound, -bound] * 5
    assert assess(_healthy(n, **{key: at}), DT, H) == []
    above = [0.0] * 10 + [bound * 1.5] * 9 + [float("nan")]
    w = _one(_healthy(n, **{key: above}))
    assert w == (
        f"oscillation or a gain too high: the feedback twist's {key[3:5]} has RMS "
        f"{bound * 1.5:.1f} {unit} > health.{name} = {bound} {unit}"
    )


def test_feedback_rms_names_the_worst_component():
    s = _healthy(fb_vx_mm_s=[0.0] * 10 + [12.0] * 10, fb_vy_mm_s=[0.0] * 10 + [20.0] * 10)
    assert "twist's vy has RMS 20.0 mm/s" in _one(s)


def test_joint_limit_bound():
    assert assess(_healthy(joint_limit_violation=[0.0] * 20), DT, H) == []
    w = _one(_healthy(joint_limit_violation=[1.0, 1.0] + [0.0] * 18))
    assert w == "a joint was outside its range in 2 frames > health.max_joint_limit_violations = 0"
    h1 = HealthSection(max_joint_limit_violations=2)
    assert assess(_healthy(joint_limit_violation=[1.0, 1.0] + [0.0] * 18), DT, h1) == []


def test_every_bound_broken_at_once_gives_one_warning_each_in_order():
    s = _healthy(
        rcm_error_mm=[2.0] * 20, roi_visible_fraction=[0.0] * 20, tracker_valid_fraction=[0.0] * 20,
        controller_fallback=[1.0] * 20, pose_deviation_mm=[50.0] * 20,
        roi_view_error_px=[90.0] * 20, fb_vx_mm_s=[20.0] * 20, fb_wy_deg_s=[20.0] * 20,
        joint_limit_violation=[1.0] * 20,
    )
    w = assess(s, DT, H)
    heads = ["RCM", "view of the ROI", "tracker", "controller fell", "camera deviated", "ROI view",
             "oscillation", "oscillation", "a joint"]
    assert len(w) == len(heads) and all(x.startswith(h) for x, h in zip(w, heads, strict=True))


def test_status_and_exit_code_of_every_outcome():
    assert status_of(True, None, []) == "ok"
    assert status_of(True, None, ["x"]) == "degraded"
    assert status_of(False, None, []) == "interrupted"
    assert status_of(True, RuntimeError("x"), []) == "failed"
    assert status_of(False, KeyboardInterrupt(), ["x"]) == "interrupted"
    assert (EXIT_OK, EXIT_FAILED, EXIT_DEGRADED) == (0, 1, 3)
    assert exit_code("ok") == 0 and exit_code("degraded") == 3 and exit_code("failed") == 1
    assert exit_code("interrupted", 15) == 143 and exit_code("interrupted") == 130
    assert exit_code("interrupted", None) == 130 and exit_code("anything else") == 1


def test_bounds_below_one_and_missing_series():
    """Bounds set below 1 (mm, s) judge the values themselves, not a floor of 1; a missing series
    counts as nothing broken even at a zero bound."""
    tight = HealthSection(max_rcm_error_mm=0.5, max_pose_deviation_mm=0.5, max_view_lost_s=0.0,
                          max_feedback_rms_mm_s=0.5, max_feedback_rms_deg_s=0.5)
    s = _healthy(rcm_error_mm=[0.2] * 20, pose_deviation_mm=[0.3] * 20)
    assert assess(s, DT, tight) == []
    assert assess({"t_s": [0.0, 0.1]}, DT, tight) == []


def test_the_roi_error_bound_is_the_95th_percentile_exactly():
    roi = [10.0] * 95 + [100.0] * 5  # p95 = 14.5, p96 = 100
    assert assess(_healthy(100, roi_view_error_px=roi), DT, H) == []
    assert assess(_healthy(roi_view_error_px=[40.0] * 20), DT, H) == []  # at the bound
    w = _one(_healthy(100, roi_view_error_px=[2.0 * k for k in range(100)]))
    assert w == "ROI view error p95 188.1 px > health.max_roi_view_error_px = 40.0 px"


def test_an_angular_component_is_judged_only_against_the_angular_bound():
    w = assess(_healthy(fb_wx_deg_s=[15.0] * 20), DT, H)
    assert w == ["oscillation or a gain too high: the feedback twist's wx has RMS 15.0 deg/s > "
                 "health.max_feedback_rms_deg_s = 6.0 deg/s"]


# --- following or oscillating (following_ratio and the oscillation check) --------------------


def _follow(err, motion) -> dict:
    return {"roi_view_error_px": list(err), "roi_motion_px": list(motion)}


def test_the_following_ratio_is_over_the_finite_pairs_after_the_settle_window():
    """settle_s = 1 s at 0.05 s a frame skips 20 frames (their huge values would dominate);
    a frame counts only where both the error and the motion are finite."""
    err = [100.0] * 20 + [3.0, 4.0, np.nan, 3.0]
    motion = [1.0] * 20 + [6.0, 8.0, 5.0, np.nan]
    assert following_ratio(_follow(err, motion), 0.05, 1.0) == pytest.approx(0.5, rel=1e-12)
    # one frame after the window is enough; a motion below 1 px is still a motion
    assert following_ratio(_follow([9.0] * 20 + [0.25], [9.0] * 20 + [0.5]), 0.05, 1.0) == 0.5
    # no settle window: every frame
    assert following_ratio(_follow([1.0, 3.0], [1.0, 3.0]), 0.05, 0.0) == 1.0


def test_the_following_ratio_is_nan_without_usable_pairs_and_inf_for_a_still_organ():
    assert np.isnan(following_ratio({"roi_view_error_px": [1.0] * 30}, 0.05, 1.0))  # no motion
    assert np.isnan(following_ratio({"roi_motion_px": [1.0] * 30}, 0.05, 1.0))  # no error
    assert np.isnan(following_ratio(_follow([1.0] * 30, [1.0] * 29), 0.05, 1.0))  # lengths
    assert np.isnan(following_ratio(_follow([1.0] * 20, [1.0] * 20), 0.05, 1.0))  # all settling
    assert np.isnan(following_ratio(_follow([np.nan] * 25, [1.0] * 25), 0.05, 1.0))
    assert following_ratio(_follow([1.0] * 25, [0.0] * 25), 0.05, 1.0) == float("inf")


def _twisting(err: float, motion: float, n: int = 40) -> dict:
    """A healthy run but for a feedback vz of RMS 20 mm/s (> 10), with constant errors."""
    return _healthy(n, roi_view_error_px=[err] * n, roi_motion_px=[motion] * n,
                    fb_vz_mm_s=[20.0] * n)


def test_a_ratio_at_its_bound_is_following_and_one_above_names_itself():
    h = HealthSection(max_following_ratio=0.5, settle_s=1.0)
    assert oscillation_warnings(_twisting(1.0, 2.0), DT, h) == []  # 0.5: a tie
    w = oscillation_warnings(_twisting(1.6, 2.0), DT, h)
    assert w == ["oscillation or a gain too high: the feedback twist's vz has RMS 20.0 mm/s > "
                 "health.max_feedback_rms_mm_s = 10.0 mm/s, and the ROI error is 0.80 of the "
                 "organ's own motion > health.max_following_ratio = 0.5 (not following it)"]
