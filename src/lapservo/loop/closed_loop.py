"""The closed loop as an object that steps: the one place that knows the stage order.

    loop = ClosedLoop(cfg)                 # builds the scene, renderer, IK, plan once
    episode = loop.reset(seed=0)           # back to t = 0 without rebuilding
    while not loop.done:
        rec = loop.step()                  # one camera frame -> FrameRecord

Each frame (``render.fps_hz``; physics runs at its own step in between):

    render -> track -> reference IM0(t) -> controller -> twist = feed-forward + shaped feedback
           -> mink IK through the trocar -> this frame's metrics -> physics steps

Metrics files, the Rerun recording, progress and user callbacks are observers of the records
(:mod:`lapservo.loop.observers`); :meth:`ClosedLoop.run` drives them.

The physics of a frame is one GIL-free MuJoCo call (:meth:`lapservo.scene.compose.Scene.
step_many`), so the observer thread (``run.observer_thread``) runs meanwhile. With
``run.pipeline`` the tracker runs in a process of its own (:mod:`lapservo.tracking.remote`):
frame k is tracked there while this process controls, moves and renders; the controller acts
on the track of frame k - lag (``controller.latency_s`` >= one frame), as without the pipeline.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lapservo.camera import world_to_camera
from lapservo.config import ConfigError, SceneConfig
from lapservo.control.controllers import ControlOutput, Measurement, make_controller
from lapservo.geometry import triangle_areas_2d
from lapservo.loop.frame_metrics import pose_metrics, tracked_metrics, view_metrics
from lapservo.loop.initializers import initialize_episode, standard_initializers
from lapservo.loop.plan import PlanError, check_plan, feedforward_twist, make_trajectory
from lapservo.loop.record import STAGES, Episode, FrameRecord
from lapservo.loop.shaping import LatencyBuffer, TwistShaper, depth_from_image
from lapservo.loop.subset import select_tracked, subset_triangles
from lapservo.loop.timing import StageTimer
from lapservo.plugins import is_import_path, load_object, plugin_name
from lapservo.tracking.noise import NoisyTracker
from lapservo.trocar import ScopeSpeedCaps, rcm_error_m, rcm_twist_basis

#: Per-frame series of the shaped feedback twist (oscillation check in lapservo.loop.health).
FEEDBACK_SERIES = ("fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s", "fb_wx_deg_s", "fb_wy_deg_s",
                   "fb_wz_deg_s")


def _feedback_series(v: np.ndarray) -> dict:
    vals = np.concatenate([v[:3] * 1e3, np.degrees(v[3:])])
    return {k: float(x) for k, x in zip(FEEDBACK_SERIES, vals, strict=True)}


@dataclass
class _FrameState:
    """What a frame's metrics need, captured before its physics (see ClosedLoop._record)."""

    index: int
    t_s: float
    frame: Any
    track: Any
    meas: Measurement
    out: ControlOutput
    twist: np.ndarray
    q: np.ndarray
    ik: Any
    T_cam: np.ndarray
    T_ref: np.ndarray
    V_now: np.ndarray
    qd: np.ndarray
    feedback: np.ndarray
    timings_ms: dict = field(default_factory=dict)


class ClosedLoop:
    """One closed-loop experiment, built once from the resolved configuration.

    Args:
        cfg: the configuration tree (:class:`lapservo.config.SceneConfig`).
        controller: a controller object, class, registered name or ``"module:Class"``
            (None: ``cfg.controller.name``); see :mod:`lapservo.control.controllers`.
        tracker: the same for the tracker (None: ``cfg.tracker.kind``); see
            :mod:`lapservo.tracking.registry`.
        scene: an already built scene of ``cfg`` to reuse (None: built here).
    Raises:
        ConfigError for a scene without an arm, PlanError for an infeasible plan.
    """

    def __init__(self, cfg: SceneConfig, controller: Any = None, tracker: Any = None, scene=None):
        from lapservo.ik import HalfSpace, ScopeIK
        from lapservo.scene import build_scene
        from lapservo.scene.laparoscope import R_scope_cv
        from lapservo.tracking.registry import make_tracker

        if cfg.arm.kind != "jaco":
            raise ConfigError("the closed loop needs arm.kind = 'jaco' (the free camera has no IK)")
        self.cfg = cfg
        # plug-ins first: a bad import path fails before the scene is built
        self.controller = make_controller(controller, cfg.controller)
        spec = cfg.tracker.kind if tracker is None else tracker
        if isinstance(spec, str) and is_import_path(spec):
            spec = load_object(spec, "tracker")
        self.scene = scene or build_scene(cfg)
        self.scene.reset()
        self.renderer = self.scene.renderer()
        try:
            model = self.scene.model
            self.n_sub = max(1, int(round(1.0 / cfg.render.fps_hz / model.opt.timestep)))
            self.dt_frame = self.n_sub * model.opt.timestep
            self.R_scope_cv = R_scope_cv(cfg.arm.scope_type)
            self.trocar_world = np.asarray(self.scene.trocar_world, float)
            home_T = self.scene.home_pose["T_world_cam"]
            axis = home_T[:3, :3] @ self.R_scope_cv.T[:, 2]
            wd = cfg.placement.working_distance_m
            # keep-out plane 30 mm short of the liver surface in the home view
            keep_out = [HalfSpace(tuple(home_T[:3, 3] + (wd - 0.03) * axis), tuple(-axis))]
            self.ik = ScopeIK(cfg.arm, self.trocar_world, ik_cfg=cfg.ik, keep_out=keep_out)
            self.traj = make_trajectory(self.scene, cfg.plan)
            self.camera = self.renderer.render(self.scene.data, index=0).camera
            check_plan(self.scene, self.traj, cfg.plan, self.camera, self.ik)
            self.tracker = make_tracker(
                spec,
                cfg.tracker,
                scene=self.scene,
                surface_offset_m=self.scene.liver_surface_offset_m,
            )
        except BaseException:
            self.renderer.close()
            raise
        self.caps: ScopeSpeedCaps = cfg.ik.speed_caps  # the one source of the scope caps
        self.shaper = TwistShaper(self.caps, cfg.controller.max_twist_change, self.dt_frame)
        self.latency = LatencyBuffer(int(round(cfg.controller.latency_s / self.dt_frame)))
        self._remote = None  # run.pipeline: the tracker's process (lapservo.tracking.remote)
        self._gamma_of, self._gamma_memo = None, {}  # _gamma's memo, for self.traj
        if cfg.run.pipeline:
            self._check_pipeline()
        self.timer = StageTimer(STAGES)
        self._rest_geometry()
        self.initializers = standard_initializers(cfg, self.scene, self.ik, self.camera, self, self)
        self.scenario, self.episode_cfg = None, cfg
        self.episode: Episode | None = None
        self.k = 0
        self.n_frames = int(round(cfg.run.seconds / self.dt_frame))

    def _check_pipeline(self) -> None:
        """``run.pipeline`` needs a lag of one frame or more and a tracker that reads only its
        frame (the scene moves on while it tracks)."""
        if self.latency.lag_frames < 1:
            self.renderer.close()
            raise ConfigError(
                f"key 'run.pipeline' = true needs key 'controller.latency_s' >= "
                f"{self.dt_frame:.3f} (one camera period: the controller acts on the track of an "
                f"earlier frame while this one is tracked); got {self.cfg.controller.latency_s}"
            )
        if not getattr(self.tracker, "image_only", False):
            self.renderer.close()
            raise ConfigError(
                f"key 'run.pipeline' = true needs a tracker that reads only its frame "
                f"(tracker.kind = 'klt', or a plug-in with image_only = True); "
                f"{plugin_name(self.tracker)!r} may read the live scene"
            )

    def _drain_tracking(self) -> None:
        """Wait for the frames still being tracked (a reset or the end does not use them)."""
        if self._remote is not None:
            self._remote.drain()

    # ------------------------------------------------------------------ episode

    def _rest_geometry(self) -> None:
        """Rendered surface points of the rest liver (vertex + flex radius along the normal):
        the points a tracker actually sees, and the reference IM0(t) is made of."""
        from lapservo.scene.liver import VertexNormals
        from lapservo.tracking.oracle import surface_points

        liver = self.scene.liver
        self._normals = VertexNormals(liver.faces, liver.n_vertices)  # also the metrics', per frame
        off = self.scene.liver_surface_offset_m
        self.V_rest = surface_points(liver.vertices, self._normals(liver.vertices), off)
        self.N_rest = self._normals(self.V_rest)
        self.roi_mask_all = np.zeros(len(self.V_rest), bool)
        self.roi_mask_all[self.scene.region(self.cfg.plan.roi_region)] = True

    def reset(self, seed: int | None = None) -> Episode:
        """Back to t = 0 (liver at rest, arm at home, IK/controller/tracker state cleared) without
        rebuilding the model; choose the tracked vertices and register the tracker.

        ``seed`` (None: ``cfg.run.seed``) seeds the run's random streams (tracker noise and
        dropout). With ``[randomize] enabled`` it also draws the episode's scenario
        (:func:`lapservo.scenario.draw`) and applies it to the built model, still without
        rebuilding it: the drivers' parameters (breathing amplitude, rate and phase; retraction
        on/off, onset, depth and region; region forces), the liver's stiffness in the compiled
        flex, the tracker's noise and dropout, the reference plan (rebuilt and checked when it
        changes) and the camera's start pose about the trocar (the arm's joints through the
        IK). The drawn values are in ``episode.info["scenario"]`` (and so in metrics.json);
        :attr:`scenario` and :attr:`episode_cfg` (the tree with the drawn values) hold them
        until the next reset."""
        cfg = self.cfg
        seed = cfg.run.seed if seed is None else int(seed)
        self.episode = None
        draw = initialize_episode(cfg, seed, self.initializers, self._reset_state)
        scenario = None if draw is None else draw.scenario
        self.scenario, self.episode_cfg = scenario, (cfg if draw is None else draw.cfg)
        moved = scenario is not None and self._liver_starts_off_rest()
        self.controller.reset()
        self.shaper.reset()
        self._drain_tracking()
        self.latency.clear()
        self.timer.reset()
        self._sensed = self._meas = None
        self._gamma_of = None  # gamma(t) evaluated afresh each episode
        self.renderer.do_seg = True  # segmentation only to choose the vertices
        frame0 = self.renderer.render(self.scene.data, index=0)
        self.renderer.do_seg = False
        V_sel, V_surf = self.scene.liver.vertices, self.V_rest
        if moved:  # the liver base starts off its rest pose (breathing phase)
            V_sel, V_surf = self._surface_now()
        ids = select_tracked(
            V_sel,
            self.scene.liver.faces,
            frame0,
            self.scene.region(cfg.plan.roi_region),
            cfg.tracker.n_vertices,
            cfg.tracker.roi_fraction,
            self.scene.liver_surface_offset_m,
        )
        if len(ids) < 6:
            raise PlanError(f"only {len(ids)} liver vertices are trackable in the home view (need >= 6)")
        uv0 = self.camera.project(world_to_camera(frame0.T_world_cam, V_surf[ids]))
        faces = subset_triangles(ids, uv0, self.V_rest)
        roi_tracked = self.roi_mask_all[ids]
        paint = np.where(roi_tracked, cfg.plan.roi_weight, 1.0)
        if hasattr(self.tracker, "set_seed"):
            self.tracker.set_seed(seed)
        self.tracker.register(frame0, ids, uv0, mesh_faces=self.scene.liver.faces)
        if self.cfg.run.pipeline:  # the registered tracker goes on in its own process
            if self._remote is None:
                from lapservo.tracking.remote import TrackerProcess

                self._remote = TrackerProcess()
            self._remote.load(self.tracker)
        self._frame0 = frame0
        self.k = 0
        info = self._describe(ids, faces, seed)
        if scenario is not None:
            info["plan"] = self.episode_cfg.plan.kind
            info["scenario"] = scenario.as_dict()
            if draw.attempt:
                info["scenario_draw"] = draw.attempt + 1
        self.episode = Episode(ids, faces, paint[faces].mean(axis=1), roi_tracked, uv0, seed, info)
        return self.episode

    # ------------------------------------------------------------------ episode start

    def _reset_state(self) -> None:
        """Physics state to t = 0 (liver at rest, arm at home) and the IK's state cleared."""
        self.scene.reset()
        self.ik.reset()

    def _liver_starts_off_rest(self) -> bool:
        """True when a driver starts the liver off its rest pose (a breathing phase)."""
        from lapservo.scene.deform import Breathing

        return any(isinstance(d, Breathing) and d.starts_off_rest for d in self.scene.drivers)

    def _surface_now(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices, rendered surface points) of the liver as it is now (world)."""
        from lapservo.scene.liver import vertex_normals
        from lapservo.tracking.oracle import surface_points

        V = self.scene.liver_surface_vertices_world()
        F = self.scene.liver.faces
        return V, surface_points(V, vertex_normals(V, F), self.scene.liver_surface_offset_m)

    def _describe(self, ids, faces, seed) -> dict:
        cfg = self.cfg
        return {
            "scene": cfg.name,
            "controller": plugin_name(self.controller),
            "tracker": plugin_name(
                self.tracker.inner if isinstance(self.tracker, NoisyTracker) else self.tracker
            ),
            "seed": seed,
            "plan": cfg.plan.kind,
            "seconds": cfg.run.seconds,
            "fps_hz": 1.0 / self.dt_frame,
            "physics_dt_s": self.scene.model.opt.timestep,
            "resolution": [self.camera.width, self.camera.height],
            "n_tracked": int(len(ids)),
            "n_triangles": int(len(faces)),
            "roi_region": cfg.plan.roi_region,
        }

    @property
    def done(self) -> bool:
        """True once ``run.seconds`` of frames have been stepped."""
        return self.k >= self.n_frames

    # ------------------------------------------------------------------ one frame

    def sense(self):
        """Render and track frame ``k`` (the stages ``render`` and ``track``) before
        :meth:`step` acts on it: what an external agent observes first (the Gymnasium
        environment, :mod:`lapservo.env`). Cached: a second call, and the following
        :meth:`step`, use the same frame. Returns (Frame, TrackResult after the latency
        buffer)."""
        if self.episode is None:
            raise RuntimeError("ClosedLoop.sense() before reset()")
        k = self.k
        if self._sensed is None or self._sensed[0] != k:
            timer = self.timer
            timer.start_frame()
            with timer("render"):
                frame = self._frame0 if k == 0 else self.renderer.render(self.scene.data, index=k)
            if not self.cfg.run.pipeline:
                with timer("track"):
                    track = self.latency.push(self.tracker.update(frame))
            else:  # frame k is tracked in the tracking process; the controller takes k - lag's
                used = self.latency.push(self._remote.submit(frame))
                track, dt = used.result()  # done meanwhile (lag >= 1; frame 0 waits for itself)
                timer.frame_ms["track"] = dt * 1e3  # the tracking time of the track used
                timer.add("track", dt, new_frame=True)
            self._sensed, self._meas = (k, frame, track), None
        return self._sensed[1], self._sensed[2]

    def measurement(self) -> Measurement:
        """The controller's :class:`Measurement` of frame ``k`` (calls :meth:`sense`), what a
        policy acting through ``step(action_twist=...)`` sees; cached for that step."""
        frame, track = self.sense()
        if self._meas is None:
            t = self.k * self.dt_frame
            T_cam, T_ref = self.scene.T_world_cam(), self._gamma(t)
            self._meas = (T_cam, T_ref, *self._measure(t, frame, track, T_cam, T_ref))
        return self._meas[2]

    def step(self, action_twist: Any = None) -> FrameRecord:
        """One camera frame: every stage in order, then the physics up to the next frame.

        ``action_twist``: None (the controller acts), or an external feedback for this frame
        instead of the controller's output: a (6,) camera twist (m/s, rad/s, camera frame) or a
        :class:`ControlOutput`. The loop treats it as the controller's twist (speed caps, rate
        limit, plus the reference feed-forward). Decide it from :meth:`sense` /
        :meth:`measurement` of this frame (the Gymnasium environment does)."""
        return self._record(self._step_state(action_twist))

    def _step_state(self, action_twist: Any = None) -> _FrameState:
        """:meth:`step` up to its metrics: the stages, the physics, and what the metrics of the
        frame need (the frame's live state is gone afterwards)."""
        if self.episode is None:
            raise RuntimeError("ClosedLoop.step() before reset()")
        _ep, k, timer = self.episode, self.k, self.timer
        t = k * self.dt_frame
        frame, track = self.sense()
        with timer("control"):
            if self._meas is None:
                T_cam, T_ref = self.scene.T_world_cam(), self._gamma(t)
                meas, B_rcm = self._measure(t, frame, track, T_cam, T_ref)
            else:
                T_cam, T_ref, meas, B_rcm = self._meas
            self._sensed = self._meas = None
            out = self._control(meas) if action_twist is None else self._external(action_twist, meas)
            twist = feedforward_twist(self.traj, t, self.dt_frame, T_cam, self._gamma) + self.shaper(
                out.twist, B_rcm
            )
        with timer("ik"):
            q = self.scene.arm.q(self.scene.data)
            ik = self.ik.step(q, twist, self.dt_frame)
        with timer("metrics"):  # what the metrics need of this frame's live state
            state = _FrameState(k, t, frame, track, meas, out, twist, q, ik, T_cam, T_ref,
                                self.scene.liver_surface_vertices_world(),
                                self.scene.arm.qd(self.scene.data), self.shaper.last.copy())
        with timer("physics"):
            self._advance(ik)
        self.k += 1
        state.timings_ms = dict(timer.frame_ms)
        return state

    def _gamma(self, t: float) -> np.ndarray:
        """The plan's reference pose gamma(t) (4, 4), read-only, each t evaluated once: a frame
        asks for its t twice and for t + dt once, and t + dt is most often the next frame's t
        to the bit (a pure function of t: the same numbers, a third of the evaluations)."""
        if self._gamma_of is not self.traj:
            self._gamma_of, self._gamma_memo = self.traj, {}
        T = self._gamma_memo.get(t)
        if T is None:
            if len(self._gamma_memo) >= 4:  # the last frame's t and t + dt, and this one's
                self._gamma_memo.clear()
            T = self.traj.T_world_cam(t)
            T.flags.writeable = False
            self._gamma_memo[t] = T
        return T

    def _record(self, s: _FrameState) -> FrameRecord:
        """Frame ``s.index``'s metrics from its state (no live state: any thread, any time after
        :meth:`_step_state`), as its :class:`FrameRecord`."""
        t0 = time.perf_counter()
        metrics, uv_true = self._metrics(s)
        dt = time.perf_counter() - t0
        self.timer.add("metrics", dt)
        timings = dict(s.timings_ms)
        timings["metrics"] = timings.get("metrics", 0.0) + dt * 1e3
        tr = s.track
        return FrameRecord(
            s.index, s.t_s, tr.uv_px, tr.valid, s.meas.uv_ref_px, uv_true, s.out, s.twist, s.ik,
            s.T_cam, s.T_ref, metrics, timings, s.frame, s.V_now,
        )

    def _measure(self, t, frame, track, T_cam, T_ref) -> tuple[Measurement, np.ndarray]:
        """The controller's input: tracked pixels and depths, reference pixels and depths from
        gamma(t), the triangles, the ROI multipliers and the trocar's feasible-twist basis."""
        ep, cc = self.episode, self.cfg.controller
        P_ref = world_to_camera(T_ref, self.V_rest[ep.vertex_ids])
        uv_ref = self.camera.project(P_ref)
        Z_model = world_to_camera(T_cam, self.V_rest[ep.vertex_ids])[:, 2]
        Z = Z_model if cc.depth == "model" else depth_from_image(frame, track.uv_px, Z_model)
        shaft_axis = T_cam[:3, :3] @ self.R_scope_cv.T[:, 2]
        B_rcm = rcm_twist_basis(T_cam, self.trocar_world, shaft_axis)
        meas = Measurement(
            uv_px=track.uv_px,
            valid=track.valid,
            Z_m=Z,
            uv_ref_px=uv_ref,
            Z_ref_m=P_ref[:, 2],
            faces=ep.faces,
            area_ref_px2=triangle_areas_2d(uv_ref, ep.faces),
            roi=ep.roi_tri,
            camera=self.camera,
            basis=B_rcm if cc.rcm_subspace else None,
            t_s=t,
            dt_s=self.dt_frame,
        )
        return meas, B_rcm

    def _external(self, action: Any, meas: Measurement) -> ControlOutput:
        """An external feedback for this frame (``step(action_twist=...)``) as a ControlOutput
        (case ``external`` for a bare twist)."""
        v = action.twist if isinstance(action, ControlOutput) else np.asarray(action, float)
        if v.shape != (6,) or not np.isfinite(v).all():
            raise ValueError(
                f"the external feedback twist must be 6 finite numbers (m/s, rad/s), got {v!r}"
            )
        if isinstance(action, ControlOutput):
            return action
        return ControlOutput.from_twist(v, len(meas.faces), case="external")

    def _control(self, meas: Measurement) -> ControlOutput:
        out = self.controller.compute(meas)
        if not isinstance(out, ControlOutput):
            out = ControlOutput.from_twist(out, len(meas.faces))
        if out.twist.shape != (6,) or not np.isfinite(out.twist).all():
            raise FloatingPointError(
                f"controller {plugin_name(self.controller)} returned a non-finite twist "
                f"{out.twist!r} at frame {self.k}"
            )
        return out

    def _metrics(self, s: _FrameState):
        """A frame's metrics from the ground truth, at the frame time (before its physics)."""
        from lapservo.scene.ground_truth import project_vertices
        from lapservo.tracking.oracle import surface_points

        frame, track, meas, out, twist, q = s.frame, s.track, s.meas, s.out, s.twist, s.q
        T_cam, T_ref, V_now = s.T_cam, s.T_ref, s.V_now
        ep, off = self.episode, self.scene.liver_surface_offset_m
        N_now = self._normals(V_now)
        uv_gt, vis_gt = project_vertices(
            surface_points(V_now, N_now, off), T_cam, self.camera,
            depth_m=frame.depth_m, surface_offset_m=off, normals_world=N_now,
        )
        uv_r, vis_r = project_vertices(self.V_rest, T_ref, self.camera, normals_world=self.N_rest)
        view = view_metrics(uv_gt, vis_gt, uv_r, vis_r, self.roi_mask_all)
        ids = ep.vertex_ids
        m = {"t_s": meas.t_s, "view_error_px": view["view_error_px"],
             "roi_view_error_px": view["roi_view_error_px"],
             "roi_visible_fraction": float(np.mean(vis_gt[self.roi_mask_all]))}
        m.update(tracked_metrics(track.uv_px, track.valid, uv_gt[ids], vis_gt[ids],
                                 meas.uv_ref_px, view["_both"][ids], ep.roi_tracked))
        m.update(pose_metrics(T_cam, T_ref, rcm_error_m(T_cam, self.R_scope_cv, self.trocar_world)))
        qd = s.qd
        clearance_m = float(np.min(np.linalg.norm(V_now - T_cam[:3, 3], axis=1)))
        m.update(
            triangles_used=out.n_triangles,
            controller_fallback=float(out.case == "fallback"),
            **_feedback_series(s.feedback),
            joint_speed_max_rad_s=float(np.abs(qd).max()),
            joint_limit_violation=float(
                np.any(q < self.ik.q_lower - 1e-3) or np.any(q > self.ik.q_upper + 1e-3)
            ),
            twist_lin_mm_s=float(np.linalg.norm(twist[:3]) * 1e3),
            twist_ang_deg_s=float(np.degrees(np.linalg.norm(twist[3:]))),
            scope_liver_clearance_mm=clearance_m * 1e3,
        )
        return m, uv_gt[ids]

    def _advance(self, ik) -> None:
        """Physics for one camera period, the arm driven along the IK's joint ramp."""
        scene, dt = self.scene, self.scene.model.opt.timestep
        q_targets = ik.q_targets_at(np.arange(1, self.n_sub + 1) * dt)
        scene.step_many(q_targets, ik.qd_cmd)  # one GIL-free call: the observers run meanwhile
        if not np.isfinite(scene.data.qpos).all():
            raise FloatingPointError(f"simulation diverged (NaN in qpos) at t = {scene.data.time:.3f} s")

    # ------------------------------------------------------------------ driving

    def run(self, observers=(), seed: int | None = None):
        """Reset, then step until ``run.seconds``, feeding every record to ``observers``
        (objects with optional ``on_start(loop)``, ``on_frame(loop, rec)``,
        ``on_end(loop, error)``; a plain callable is called as ``f(rec)``).

        Returns the number of frames stepped (results live in the observers, e.g.
        :meth:`lapservo.loop.observers.MetricsWriter.result`). A failing frame still ends every
        observer (``on_end`` with the error) and re-raises.
        """
        from lapservo.loop.observers import as_observer

        obs = [as_observer(o) for o in observers]
        self.reset(seed)
        for o in obs:
            o.on_start(self)

        def observe(state: _FrameState) -> None:  # the frame's metrics, then the observers
            rec = self._record(state)
            t0 = time.perf_counter()
            for o in obs:
                o.on_frame(self, rec)
            self.timer.add("logging", time.perf_counter() - t0, new_frame=True)

        # With run.observer_thread, frame k's metrics and observers run on a second thread
        # while frame k + 1 is stepped (one frame in flight: the order and the memory bounded).
        pool = None
        if self.cfg.run.observer_thread:
            from concurrent.futures import ThreadPoolExecutor

            pool = ThreadPoolExecutor(1, thread_name_prefix="lapservo-observers")
            switch = sys.getswitchinterval()
            sys.setswitchinterval(2e-4)  # the stepping gets the GIL back soon after a C call
        pending = None
        self.t_start = time.perf_counter()  # wall clock of the stepping (observers set up)
        error: BaseException | None = None
        try:
            while not self.done:
                state = self._step_state()
                if pool is None:
                    observe(state)
                    continue
                if pending is not None:
                    pending.result()  # frame k - 1 observed (re-raises its error here)
                pending = pool.submit(observe, state)
            last, pending = pending, None
            if last is not None:
                last.result()  # the last frame observed (re-raises its error)
        except BaseException as e:
            error = e
            raise
        finally:
            if pending is not None:  # the frame in flight is observed before the end
                try:
                    pending.result()
                except BaseException as e:  # noqa: BLE001 - the first error is the one raised
                    error = error or e
            if pool is not None:
                pool.shutdown(wait=True)
                sys.setswitchinterval(switch)
            end_error: BaseException | None = None
            for o in obs:  # every observer is ended (the recording finalised) whatever fails
                try:
                    o.on_end(self, error)
                except Exception as e:  # noqa: BLE001 - re-raised below unless the run failed
                    end_error = end_error or e
            if end_error is not None and error is None:
                raise end_error
        return self.k

    def close(self) -> None:
        """Free the renderer and the tracking process (the loop cannot step afterwards)."""
        if self._remote is not None:
            self._remote.close()
            self._remote = None
        self.renderer.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
