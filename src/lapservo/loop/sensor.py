"""The sensing stage of the loop: render the scope image, track the liver vertices, delay.

    sensor.start_episode(frame0, ids, uv0, mesh_faces, seed)   # seed, register (and ship)
    frame, track = sensor.sense(k, data)                      # render + track + latency

Each frame is rendered from the scene's live data, tracked (here, or with ``run.pipeline`` in
the tracking process of :mod:`lapservo.tracking.remote`), checked
(:func:`lapservo.loop.checks.check_track`) and passed through the latency buffer: the
controller acts on the track of frame ``k - lag``.

``render_frames = False`` (the Gymnasium environment's fast state mode, for a tracker that reads
no image) renders nothing after frame 0: each frame is a :class:`lapservo.render.Frame` with the
camera pose, intrinsics and time but no pixels (``rgb``, ``depth_m``, ``seg`` None), so the
ground truth and the ``truth`` tracker test no occlusion in a depth image.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.camera import T_world_cam_from_mujoco
from lapservo.errors import ConfigError
from lapservo.loop.checks import check_track, plugin_call
from lapservo.loop.shaping import LatencyBuffer
from lapservo.loop.timing import StageTimer
from lapservo.plugins import plugin_name
from lapservo.tracking.base import is_image_only, seed_tracker
from lapservo.tracking.remote import TrackerProcess


class Sensor:
    """Render, track, latency; the pipeline's remote tracker.

    Args:
        renderer: the scene's renderer (:class:`lapservo.render.SceneRenderer`).
        tracker: the tracker plug-in (an initializer may swap it between episodes: ``tracker``
            is the one used).
        lag_frames: the controller's latency in frames.
        pipeline: track in a process of its own (``run.pipeline``).
        timer: the loop's stage timer (stages ``render`` and ``track``).
    """

    def __init__(self, renderer: Any, tracker: Any, lag_frames: int, pipeline: bool,
                 timer: StageTimer) -> None:
        self.renderer, self.tracker, self.pipeline, self.timer = renderer, tracker, pipeline, timer
        self.latency = LatencyBuffer(lag_frames)
        self.remote = None  # run.pipeline: the tracker's process, started at the first episode
        self.vertex_ids = np.zeros(0, np.int64)
        self.frame0 = None
        #: False: no render after frame 0, pixel-less frames (:meth:`pose_frame`)
        self.render_frames = True

    def check_pipeline(self, dt_frame: float, latency_s: float) -> None:
        """``run.pipeline`` needs a lag of one frame or more and a tracker that reads only its
        frame (the scene moves on while it tracks); ConfigError otherwise."""
        if self.latency.lag_frames < 1:
            raise ConfigError(
                f"key 'run.pipeline' = true needs key 'controller.latency_s' >= "
                f"{dt_frame:.3f} (one camera period: the controller acts on the track of an "
                f"earlier frame while this one is tracked); got {latency_s}"
            )
        if not is_image_only(self.tracker):
            raise ConfigError(
                f"key 'run.pipeline' = true needs a tracker that reads only its frame "
                f"(tracker.kind = 'klt', or a plug-in with image_only = True); "
                f"{plugin_name(self.tracker)!r} may read the live scene"
            )

    def render_first(self, data: Any) -> Any:
        """Frame 0, with the segmentation (only to choose the tracked vertices)."""
        self.drain()
        self.latency.clear()
        self.renderer.do_seg = True
        try:
            return self.renderer.render(data, index=0)
        finally:
            self.renderer.do_seg = False

    def start_episode(self, frame0: Any, vertex_ids: np.ndarray, uv0_px: np.ndarray,
                      mesh_faces: np.ndarray, seed: int) -> None:
        """Seed the tracker (:class:`lapservo.tracking.base.SeededTracker`), register it on
        frame 0 and, with the pipeline, ship it to the tracking process."""
        seed_tracker(self.tracker, seed)
        with plugin_call("tracker", self.tracker, "register", 0):
            self.tracker.register(frame0, vertex_ids, uv0_px, mesh_faces=mesh_faces)
        self.vertex_ids = np.asarray(vertex_ids)
        self.frame0 = frame0
        if self.pipeline:  # the registered tracker goes on in its own process
            if self.remote is None:
                self.remote = TrackerProcess()
            self.remote.load(self.tracker)

    def sense(self, k: int, data: Any) -> tuple[Any, Any]:
        """Render and track frame ``k``: (Frame, TrackResult after the latency buffer)."""
        timer = self.timer
        timer.start_frame()
        with timer("render"):
            if not self.render_frames:
                frame = self.pose_frame(k, data)
            else:
                frame = self.frame0 if k == 0 else self.renderer.render(data, index=k)
        if not self.pipeline:
            with timer("track"):
                with plugin_call("tracker", self.tracker, "update", k):
                    res = self.tracker.update(frame)
                track = self.latency.push(check_track(res, self.tracker, self.vertex_ids, k))
            return frame, track
        # frame k is tracked in the tracking process; the controller takes k - lag's
        used = self.latency.push(self.remote.submit(frame))
        with plugin_call("tracker", self.tracker, "update", max(0, k - self.latency.lag_frames)):
            track, dt = used.result()  # done meanwhile (lag >= 1; frame 0 waits for itself)
        check_track(track, self.tracker, self.vertex_ids, track.index)
        timer.frame_ms["track"] = dt * 1e3  # the tracking time of the track used
        timer.add("track", dt, new_frame=True)
        return frame, track

    def pose_frame(self, k: int, data: Any) -> Any:
        """Frame ``k`` without pixels: the camera pose (4, 4, OpenCV axes) read as the renderer
        reads it, the intrinsics, the time; ``rgb``, ``depth_m``, ``seg``, ``seg_liver`` None."""
        from lapservo.render import Frame  # mujoco (the renderer's module): only with a renderer

        r = self.renderer
        T = T_world_cam_from_mujoco(data.cam_xpos[r.cam_id], data.cam_xmat[r.cam_id])
        return Frame(rgb=None, depth_m=None, seg_liver=None, seg=None, camera=r.camera,
                     K=r.camera.K, T_world_cam=T, t_s=float(data.time), index=int(k))

    def drain(self) -> None:
        """Wait for the frames still being tracked (a reset or the end does not use them)."""
        if self.remote is not None:
            self.remote.drain()

    def close(self) -> None:
        """Stop the tracking process and free the renderer."""
        if self.remote is not None:
            self.remote.close()
            self.remote = None
        self.renderer.close()
