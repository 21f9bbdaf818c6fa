"""Run-level sections of the configuration tree: ``[plan]``, ``[run]``, ``[recording]``,
``[health]`` (``[estimator]``: :mod:`lapservo.estimation.config`).

They live in the same files as the scene sections (:mod:`lapservo.config` holds the tree and
its loader); each field carries its default, range and doc (:mod:`lapservo.schema`).
"""

from __future__ import annotations

from dataclasses import dataclass

from lapservo.schema import check_fields, param


@dataclass(frozen=True)
class PlanSection:
    """[plan]: the reference camera path gamma(t) about the trocar (lapservo.trajectory)."""

    kind: str = param("circle", choices=("hold", "sweep", "circle", "waypoints"))
    duration_s: float = param(
        10.0, range=(0.1, 1e5), doc="one pass (sweep out-and-back, one circle)"
    )
    amplitude_m: float = param(
        0.005, range=(0.0, 0.1), doc="sweep length / circle radius of the tip"
    )
    direction_deg: float = param(
        0.0, range=(-360.0, 360.0), doc="sweep direction about the shaft"
    )
    waypoints: list[list[float]] = param(
        [], doc="rows (t_s, pan_deg, tilt_deg, roll_deg, depth_mm) for kind = 'waypoints'"
    )
    roi_region: str = param("superior_medial", doc="liver region whose view must stay steady")
    roi_weight: float = param(4.0, range=(0.0, 1000.0), doc="painted weight of ROI triangles")
    min_visible_fraction: float = param(
        0.6, range=(0.0, 1.0), doc="plan refused if less of the ROI is in view at any time"
    )
    check_follow: bool = param(
        True, doc="refuse plans the arm cannot follow kinematically (IK dry run before the run)"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        for i, row in enumerate(self.waypoints):
            if len(row) != 5:
                raise ValueError(
                    f"key 'waypoints[{i}]' must have 5 numbers (t_s, pan_deg, tilt_deg, "
                    f"roll_deg, depth_mm), got {list(row)!r}"
                )
        if self.kind == "waypoints" and len(self.waypoints) < 2:
            raise ValueError("kind = 'waypoints' needs at least 2 rows in 'waypoints'")


@dataclass(frozen=True)
class RunSection:
    """[run]: run length and seed."""

    seconds: float = param(8.0, range=(0.1, 3600.0), doc="simulated time of a run")
    seed: int = param(
        0, range=(0, 2**31 - 1), doc="seed of the run's random streams (tracker noise, dropout)"
    )
    metrics_every_s: float = param(
        1.0, range=(0.1, 1e4), doc="metrics.json rewritten this often (sim time)"
    )
    observer_thread: bool = param(
        True,
        doc="compute each frame's metrics and feed the observers (metrics.json, recording, "
        "progress, callbacks) on a second thread, one frame behind the stepping, while the "
        "next frame's physics, render and tracking run: the same numbers, 11-18 % higher "
        "frame rate on 2 quiet cores (slower on an overloaded machine); callbacks then read "
        "the record, not the live loop; sweeps turn it off (one core per run)",
    )
    pipeline: bool = param(
        False,
        doc="track frame k on a thread of its own while frame k's control, IK and physics and "
        "frame k+1's render run; needs controller.latency_s of at least one camera period "
        "(the controller then acts on the track of an earlier frame, as it does without the "
        "pipeline at that latency: the same numbers, bit for bit) and an image-only tracker "
        "(klt); docs/benchmarks.md, 'Pipelined tracking'",
    )
    max_reset_attempts: int = param(
        1,
        range=(1, 1000),
        doc="scenario draws a reset tries when a draw cannot be applied (an unreachable start "
        "pose or plan, a stiffness the step cannot integrate); each retry draws the seed's "
        "next scenario; 1: the first failure is the reset's error",
    )


@dataclass(frozen=True)
class RecordingSection:
    """[recording]: the Rerun recording of a run (recording.rrd)."""

    enabled: bool = param(True, doc="write recording.rrd")
    image_every: int = param(1, range=(1, 1000), doc="log every k-th camera image")
    jpeg_quality: int = param(50, range=(10, 100), doc="JPEG quality of the logged images")
    overlay_every: int = param(
        3, range=(1, 1000),
        doc="log the image's 2-D overlays (tracked, reference, truth, triangles) every k-th frame",
    )
    mesh_every: int = param(
        30, range=(1, 1000),
        doc="log the liver mesh (positions, normals) every k-th frame, its rigid motion between",
    )
    flush_every_s: float = param(
        1.0, range=(0.0, 60.0),
        doc="transforms, point sets and series written every this much sim time (0: each frame)",
    )
    texture_px: int = param(
        256, range=(0, 4096), doc="side of the liver texture in the 3-D view (0: untextured)"
    )


@dataclass(frozen=True)
class HealthSection:
    """[health]: when a completed run is flagged as degraded (exit code 3, ``status:
    degraded`` and a warning per broken bound in metrics.json)."""

    max_rcm_error_mm: float = param(1.0, range=(0.0, 100.0), doc="trocar (RCM) error bound")
    min_roi_visible_fraction: float = param(
        0.3, range=(0.0, 1.0), doc="a frame with less of the ROI in the image has lost the view"
    )
    max_view_lost_s: float = param(
        0.5, range=(0.0, 1e4), doc="longest total time the view of the ROI may be lost"
    )
    min_tracker_valid_fraction: float = param(
        0.5, range=(0.0, 1.0), doc="smallest mean share of tracked vertices reported valid"
    )
    max_fallback_fraction: float = param(
        0.1, range=(0.0, 1.0), doc="largest share of frames where the controller fell back"
    )
    max_pose_deviation_mm: float = param(
        30.0, range=(0.0, 1000.0), doc="largest camera deviation from the reference path"
    )
    max_roi_view_error_px: float = param(
        40.0, range=(0.0, 1e4), doc="largest p95 of the ROI view error"
    )
    max_feedback_rms_mm_s: float = param(
        10.0,
        range=(0.0, 1e4),
        doc="oscillation / gain too high: largest RMS of a linear feedback-twist component "
        "(following breathing and a 22 mm retraction needs 1-5 mm/s)",
    )
    max_feedback_rms_deg_s: float = param(
        6.0,
        range=(0.0, 1e4),
        doc="the same for the angular components (1-4 deg/s on the packaged scenes)",
    )
    max_following_ratio: float = param(
        0.5,
        range=(0.0, 1e4),
        doc="a feedback twist above its bound is an oscillation only when the ROI error's RMS "
        "is more than this share of the organ's own motion (roi_motion_px): below it the loop "
        "follows the motion (lapservo.loop.health.oscillation_warnings)",
    )
    settle_s: float = param(
        1.0,
        range=(0.0, 1e4),
        doc="the oscillation check starts after this much time (the start transient is not "
        "an oscillation)",
    )
    max_joint_limit_violations: int = param(
        0, range=(0, 1_000_000), doc="frames allowed with a joint outside its range"
    )
