"""The closed loop as an object that steps: the one place that knows the stage order.

    loop = ClosedLoop(cfg)                 # builds the scene, renderer, IK, plan once
    episode = loop.reset(seed=0)           # back to t = 0 without rebuilding
    while not loop.done:
        rec = loop.step()                  # one camera frame -> FrameRecord

Each frame (``render.fps_hz``; physics runs at its own step in between) runs five stages:

    sense (render, track, latency)        lapservo.loop.sensor.Sensor
    estimate (the whole surface; none)    lapservo.loop.estimate.EstimatorStage
    reference (gamma(t), Measurement)     lapservo.loop.reference.Reference
    control (the controller's twist)      the controller plug-in
    act (feed-forward, caps, IK, physics) lapservo.loop.actuator.Actuator

then the frame's metrics from the ground truth (:class:`lapservo.loop.truth.GroundTruthView`).
``reset`` runs the episode initializers (:mod:`lapservo.loop.initializers`). Metrics files, the
Rerun recording, progress and user callbacks are observers of the records
(:mod:`lapservo.loop.observers`), fed by :meth:`ClosedLoop.run` (:mod:`lapservo.loop.pump`)
with a read-only :class:`lapservo.loop.view.LoopView`. With ``run.pipeline`` the tracker runs in
a process of its own (:mod:`lapservo.tracking.remote`); the controller acts on the track of frame
k - lag (``controller.latency_s`` >= one frame), as without the pipeline.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from lapservo.config import ConfigError, SceneConfig
from lapservo.control.controllers import ControlOutput, Measurement, make_controller
from lapservo.control.weights import roi_weights
from lapservo.errors import ResetNeeded
from lapservo.loop.actuator import Actuator
from lapservo.loop.checks import control_output, external_output, plugin_call
from lapservo.loop.episode_start import choose_vertices, describe_episode, liver_starts_off_rest
from lapservo.loop.estimate import EstimatorStage
from lapservo.loop.frame_state import FrameState, frame_metrics
from lapservo.loop.initializers import initialize_episode, standard_initializers
from lapservo.loop.plan import check_plan, make_trajectory
from lapservo.loop.pump import run_observed
from lapservo.loop.record import STAGES, Episode, FrameRecord
from lapservo.loop.reference import Reference
from lapservo.loop.roi_features import check_features, roi_features_for
from lapservo.loop.sensor import Sensor
from lapservo.loop.shaping import TwistShaper
from lapservo.loop.timing import StageTimer
from lapservo.loop.truth import GroundTruthView
from lapservo.loop.view import LoopView
from lapservo.plugins import is_import_path, load_object
from lapservo.scene.laparoscope import R_scope_cv
from lapservo.tracking.registry import make_tracker


class ClosedLoop:
    """One closed-loop experiment, built once from the resolved configuration.

    Args:
        cfg: the configuration tree (:class:`lapservo.config.SceneConfig`).
        controller: a controller object, class, registered name or ``"module:Class"``
            (None: ``cfg.controller.name``); see :mod:`lapservo.control.controllers`.
        tracker: the same for the tracker (None: ``cfg.tracker.kind``); see
            :mod:`lapservo.tracking.registry`.
        scene: an already built scene of ``cfg`` to reuse (None: built here).
        estimator: the same for the surface estimator (None: ``cfg.estimator.name``;
            ``"none"``: no estimation stage).
    Raises:
        ConfigError for a scene without an arm, PlanError for an infeasible plan.
    """

    def __init__(self, cfg: SceneConfig, controller: Any = None, tracker: Any = None,
                 scene=None, estimator: Any = None):
        from lapservo.ik import HalfSpace, ScopeIK  # MuJoCo and mink: the scene's layer
        from lapservo.scene import build_scene

        if cfg.arm.kind != "jaco":
            raise ConfigError("the closed loop needs arm.kind = 'jaco' (the free camera has no IK)")
        self.cfg = cfg
        # plug-ins first: a bad import path fails before the scene is built
        self.controller = make_controller(controller, cfg.controller)
        self.estimator = EstimatorStage(cfg.estimator.name if estimator is None else estimator,
                                        cfg.estimator)
        check_features(cfg.controller, self.estimator.active)
        spec = cfg.tracker.kind if tracker is None else tracker
        if isinstance(spec, str) and is_import_path(spec):
            spec = load_object(spec, "tracker")
        self.scene = scene or build_scene(cfg)
        self.scene.reset()
        renderer = self.scene.renderer()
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
            traj = make_trajectory(self.scene, cfg.plan)
            self.camera = renderer.render(self.scene.data, index=0).camera
            check_plan(self.scene, traj, cfg.plan, self.camera, self.ik, cfg.run.seconds)
            tracker_obj = make_tracker(spec, cfg.tracker, scene=self.scene,
                                       surface_offset_m=self.scene.liver_surface_offset_m)
            self.timer = StageTimer(STAGES)
            lag = int(round(cfg.controller.latency_s / self.dt_frame))
            self.sensor = Sensor(renderer, tracker_obj, lag, cfg.run.pipeline, self.timer)
            if cfg.run.pipeline:
                self.sensor.check_pipeline(self.dt_frame, cfg.controller.latency_s)
        except BaseException:
            renderer.close()
            raise
        self.caps = cfg.ik.speed_caps  # the one source of the scope caps
        self.truth = GroundTruthView.of_scene(self.scene, self.camera, cfg.plan.roi_region,
                                              self.R_scope_cv)
        self.reference = Reference(traj, self.camera, self.truth.V_rest, self.R_scope_cv,
                                   self.trocar_world, self.dt_frame, cfg.controller,
                                   self.truth.roi_mask)
        self.reference.roi = roi_features_for(cfg, self.truth, home_T, self.camera)
        shaper = TwistShaper(self.caps, cfg.controller.max_twist_change, self.dt_frame)
        self.actuator = Actuator(self.scene, self.ik, shaper, self.n_sub, self.dt_frame)
        self.initializers = standard_initializers(cfg, self.scene, self.ik, self.camera,
                                                  self.sensor, self.reference)
        self.view = LoopView(self)
        self.scenario, self.episode_cfg = None, cfg
        self.episode: Episode | None = None
        self.k, self.t_start = 0, None
        self._sensed: tuple | None = None
        self._meas: tuple | None = None
        self.n_frames = int(round(cfg.run.seconds / self.dt_frame))

    traj = property(lambda self: self.reference.traj, doc="the episode's plan gamma(t)")
    tracker = property(lambda self: self.sensor.tracker, doc="the tracker in use")
    latency = property(lambda self: self.sensor.latency, doc="the track's latency buffer")

    # ------------------------------------------------------------------ episode

    def reset(self, seed: int | None = None) -> Episode:
        """Back to t = 0 (liver at rest, arm at home, IK/controller/tracker state cleared) without
        rebuilding the model; choose the tracked vertices and register the tracker.

        ``seed`` (None: ``cfg.run.seed``) seeds the run's random streams (tracker noise and
        dropout). With ``[randomize] enabled`` it draws the episode's scenario and applies it
        through the episode initializers (:mod:`lapservo.loop.initializers`), drawing again up
        to ``run.max_reset_attempts`` times when a draw cannot be applied; the drawn values are
        in ``episode.info["scenario"]``, :attr:`scenario` and :attr:`episode_cfg`."""
        cfg = self.cfg
        seed = cfg.run.seed if seed is None else int(seed)
        self.episode = None
        draw = initialize_episode(cfg, seed, self.initializers, self._reset_state)
        self.scenario = None if draw is None else draw.scenario
        self.episode_cfg = cfg if draw is None else draw.cfg
        moved = draw is not None and liver_starts_off_rest(self.scene.drivers)
        with plugin_call("controller", self.controller, "reset", 0):
            self.controller.reset()
        self.actuator.reset()
        self.timer.reset()
        self._sensed = self._meas = None
        self.reference.reset()
        frame0 = self.sensor.render_first(self.scene.data)
        ids, uv0, faces = choose_vertices(self.scene, self.cfg, self.truth, self.camera, frame0,
                                          moved)
        self.sensor.start_episode(frame0, ids, uv0, self.scene.liver.faces, seed)
        self.estimator.reset(self.truth.V_rest, self.truth.faces, self.truth.roi_mask, self.camera)
        self.k = 0
        info = describe_episode(self, ids, faces, seed)
        if draw is not None:
            info["plan"] = self.episode_cfg.plan.kind
            info["scenario"] = draw.scenario.as_dict()
            if draw.attempt:
                info["scenario_draw"] = draw.attempt + 1
        roi_tracked = self.truth.roi_mask[ids]
        paint = np.where(roi_tracked, cfg.plan.roi_weight, 1.0)
        self.episode = Episode(ids, faces, roi_weights(faces, paint), roi_tracked, uv0, seed, info)
        return self.episode

    def _reset_state(self) -> None:
        """Physics state to t = 0 (liver at rest, arm at home) and the IK's state cleared."""
        self.scene.reset()
        self.ik.reset()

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
            raise ResetNeeded("ClosedLoop.sense() before reset()")
        if self._sensed is None or self._sensed[0] != self.k:
            frame, track = self.sensor.sense(self.k, self.scene.data)
            self._sensed, self._meas = (self.k, frame, track), None
        return self._sensed[1], self._sensed[2]

    def measurement(self, tracked_reference: bool = False) -> Measurement | np.ndarray:
        """The controller's :class:`Measurement` of frame ``k`` (calls :meth:`sense`), what a
        policy acting through ``step(action_twist=...)`` sees; cached for that step.
        ``tracked_reference``: the tracked vertices' reference pixels (N, 2) instead."""
        frame, track = self.sense()
        if self._meas is None:
            self._meas = self._estimate_and_measure(self.k * self.dt_frame, frame, track)
        return self._meas[5] if tracked_reference else self._meas[2]

    def _estimate_and_measure(self, t: float, frame, track) -> tuple:
        """The stages estimate and reference: (T_cam, T_ref, Measurement, B_rcm, estimate, the
        tracked vertices' reference pixels)."""
        T_cam, T_ref = self.scene.T_world_cam(), self.reference.gamma(t)
        est = self.estimator.update(t, T_cam, self.camera, track, frame, self.k)
        meas, B_rcm, uv_ref = self.reference.measure(t, frame, track, T_cam, T_ref,
                                                     self.episode, est)
        return T_cam, T_ref, meas, B_rcm, est, uv_ref

    def step(self, action_twist: Any = None) -> FrameRecord:
        """One camera frame: every stage in order, then the physics up to the next frame.

        ``action_twist``: None (the controller acts), or an external feedback for this frame
        instead of the controller's output: a (6,) camera twist (m/s, rad/s, camera frame) or a
        :class:`ControlOutput`. The loop treats it as the controller's twist (speed caps, rate
        limit, plus the reference feed-forward). Decide it from :meth:`sense` /
        :meth:`measurement` of this frame (the Gymnasium environment does)."""
        return self.record(self.step_state(action_twist))

    def step_state(self, action_twist: Any = None) -> FrameState:
        """:meth:`step` up to its metrics: the five stages, and what its metrics need."""
        if self.episode is None:
            raise ResetNeeded("ClosedLoop.step() before reset()")
        k, timer, act = self.k, self.timer, self.actuator
        t = k * self.dt_frame
        frame, track = self.sense()  # 1. sense
        with timer("control"):
            T_cam, T_ref, meas, B_rcm, est, uv_ref = (  # 2. estimate, 3. reference
                self._meas or self._estimate_and_measure(t, frame, track))
            self._sensed = self._meas = None
            out = self._control(meas, action_twist)  # 4. control
            twist = act.twist(self.traj, t, T_cam, out.twist, B_rcm, self.reference.gamma,
                              self.reference.feedforward(est, T_cam, B_rcm))
        with timer("ik"):  # 5. act: the IK, then the physics
            q, ik = act.solve(twist)
        with timer("metrics"):  # what the metrics need of this frame's live state
            state = FrameState(k, t, frame, track, meas, out, twist, q, ik, T_cam, T_ref,
                               self.scene.liver_surface_vertices_world(),
                               self.scene.arm.qd(self.scene.data), act.shaper.last.copy(), est,
                               uv_ref)
        with timer("physics"):
            act.advance(ik)
        self.k += 1
        state.timings_ms = dict(timer.frame_ms)
        return state

    def _control(self, meas: Measurement, action: Any) -> ControlOutput:
        """The controller's output (checked), or an external feedback for this frame
        (``step(action_twist=...)``; case ``external`` for a bare twist)."""
        if action is None:
            with plugin_call("controller", self.controller, "compute", self.k):
                out = self.controller.compute(meas)
            return control_output(out, self.controller, len(meas.faces), self.k)
        return external_output(action, len(meas.faces))

    def record(self, s: FrameState) -> FrameRecord:
        """Frame ``s.index``'s metrics from its state (no live state: any thread, any time after
        :meth:`step_state`), as its :class:`FrameRecord`."""
        t0 = time.perf_counter()
        tf = self.truth.frame(s.V_now, s.T_cam, s.T_ref, s.frame.depth_m)
        metrics, uv_true = frame_metrics(s, tf, self.episode, self.ik.q_lower, self.ik.q_upper,
                                         self.truth.roi_mask)
        dt = time.perf_counter() - t0
        self.timer.add("metrics", dt)
        timings = dict(s.timings_ms)
        timings["metrics"] = timings.get("metrics", 0.0) + dt * 1e3
        tr = s.track
        return FrameRecord(
            s.index, s.t_s, tr.uv_px, tr.valid, s.uv_ref_tracked, uv_true, s.out, s.twist, s.ik,
            s.T_cam, s.T_ref, metrics, timings, s.frame, s.V_now, s.estimate,
        )

    # ------------------------------------------------------------------ driving

    def run(self, observers=(), seed: int | None = None) -> int:
        """Reset, then step until ``run.seconds``, feeding every record to ``observers``
        (objects with optional ``on_start(view)``, ``on_frame(view, rec)``,
        ``on_end(view, error)``, ``view`` the loop's :class:`LoopView`; a plain callable is
        called as ``f(rec)``); :func:`lapservo.loop.pump.run_observed`. Returns the number of
        frames stepped (results live in the observers, e.g.
        :meth:`lapservo.loop.observers.MetricsWriter.result`)."""
        return run_observed(self, observers, seed)

    def close(self) -> None:
        """Free the renderer and the tracking process (the loop cannot step afterwards)."""
        self.sensor.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
