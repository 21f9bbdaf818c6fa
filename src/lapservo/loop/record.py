"""What the closed loop produces: the per-episode setup and the frozen per-frame record."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from lapservo.control.controllers import ControlOutput
    from lapservo.ik.result import IKResult
    from lapservo.render import Frame

#: The loop's stages, in the order one frame runs them (``logging``: the observers, run by
#: :meth:`lapservo.loop.ClosedLoop.run`). Timings, the recording and metrics.json use this list.
STAGES = ("render", "track", "control", "ik", "metrics", "physics", "logging")


@dataclass(frozen=True)
class Episode:
    """Set at :meth:`ClosedLoop.reset`, fixed for the episode.

    vertex_ids (N,) tracked liver vertices; faces (T, 3) triangles over them (indices into the
    N); roi_tri (T,) ROI multipliers of the triangles; roi_tracked (N,) tracked vertices inside
    the ROI; uv0_px (N, 2) their pixels in the first frame; seed; info: the run description
    written to metrics.json (scene, controller, tracker, ...).
    """

    vertex_ids: np.ndarray
    faces: np.ndarray
    roi_tri: np.ndarray
    roi_tracked: np.ndarray
    uv0_px: np.ndarray
    seed: int
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FrameRecord:
    """One camera frame of the closed loop (N tracked vertices, T triangles).

    index, t_s: frame number and its time (s). uv_tracked_px (N, 2) / valid (N,): the track the
    controller used (after latency); uv_ref_px (N, 2): reference pixels IM0(t); uv_true_px
    (N, 2): ground-truth pixels of the same vertices. control: the controller's output (its
    ``twist`` is the feedback part); twist_cam (6,): the camera twist sent to the IK
    (feed-forward + shaped feedback; m/s, rad/s, camera frame); ik: the IK result;
    T_world_cam / T_world_ref (4, 4): camera and reference poses; metrics: this frame's metric
    values (names as in metrics.json); timings_ms: per-stage wall time of this frame; frame: the
    rendered :class:`lapservo.render.Frame`; liver_vertices_world (M, 3): the simulated liver;
    estimate: the estimator's ``SurfaceEstimate`` of the frame (None: no estimation stage).
    """

    index: int
    t_s: float
    uv_tracked_px: np.ndarray
    valid: np.ndarray
    uv_ref_px: np.ndarray
    uv_true_px: np.ndarray
    control: ControlOutput
    twist_cam: np.ndarray
    ik: IKResult
    T_world_cam: np.ndarray
    T_world_ref: np.ndarray
    metrics: dict
    timings_ms: dict
    frame: Frame | None = None
    liver_vertices_world: np.ndarray | None = None
    estimate: Any = None
