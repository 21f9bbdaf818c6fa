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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.camera import world_to_camera
from lapservo.config import ConfigError, SceneConfig
from lapservo.control.controllers import ControlOutput, Measurement, make_controller
from lapservo.geometry import triangle_areas_2d
from lapservo.loop.frame_metrics import pose_metrics, tracked_metrics, view_metrics
from lapservo.loop.plan import PlanError, check_plan, feedforward_twist, make_trajectory
from lapservo.loop.record import STAGES, Episode, FrameRecord
from lapservo.loop.shaping import LatencyBuffer, TwistShaper, depth_from_image
from lapservo.loop.subset import select_tracked, subset_triangles
from lapservo.loop.timing import StageTimer
from lapservo.plugins import is_import_path, load_object, plugin_name
from lapservo.tracking.noise import NoisyTracker
from lapservo.trocar import ScopeSpeedCaps, rcm_error_m, rcm_twist_basis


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
        self.timer = StageTimer(STAGES)
        self._rest_geometry()
        self.episode: Episode | None = None
        self.k = 0
        self.n_frames = int(round(cfg.run.seconds / self.dt_frame))

    # ------------------------------------------------------------------ episode

    def _rest_geometry(self) -> None:
        """Rendered surface points of the rest liver (vertex + flex radius along the normal):
        the points a tracker actually sees, and the reference IM0(t) is made of."""
        from lapservo.scene.liver import vertex_normals
        from lapservo.tracking.oracle import surface_points

        liver = self.scene.liver
        off = self.scene.liver_surface_offset_m
        self.V_rest = surface_points(liver.vertices, vertex_normals(liver.vertices, liver.faces), off)
        self.N_rest = vertex_normals(self.V_rest, liver.faces)
        self.roi_mask_all = np.zeros(len(self.V_rest), bool)
        self.roi_mask_all[self.scene.region(self.cfg.plan.roi_region)] = True

    def reset(self, seed: int | None = None) -> Episode:
        """Back to t = 0 (liver at rest, arm at home, IK/controller/tracker state cleared) without
        rebuilding the model; choose the tracked vertices and register the tracker.

        ``seed`` (None: ``cfg.run.seed``) seeds the run's random streams (tracker noise and
        dropout)."""
        cfg = self.cfg
        seed = cfg.run.seed if seed is None else int(seed)
        self.scene.reset()
        self.ik.reset()
        self.controller.reset()
        self.shaper.reset()
        self.latency.clear()
        self.timer.reset()
        self.renderer.do_seg = True  # segmentation only to choose the vertices
        frame0 = self.renderer.render(self.scene.data, index=0)
        self.renderer.do_seg = False
        ids = select_tracked(
            self.scene.liver.vertices,
            self.scene.liver.faces,
            frame0,
            self.scene.region(cfg.plan.roi_region),
            cfg.tracker.n_vertices,
            cfg.tracker.roi_fraction,
            self.scene.liver_surface_offset_m,
        )
        if len(ids) < 6:
            raise PlanError(f"only {len(ids)} liver vertices are trackable in the home view (need >= 6)")
        uv0 = self.camera.project(world_to_camera(frame0.T_world_cam, self.V_rest[ids]))
        faces = subset_triangles(ids, uv0, self.V_rest)
        roi_tracked = self.roi_mask_all[ids]
        paint = np.where(roi_tracked, cfg.plan.roi_weight, 1.0)
        if hasattr(self.tracker, "set_seed"):
            self.tracker.set_seed(seed)
        self.tracker.register(frame0, ids, uv0, mesh_faces=self.scene.liver.faces)
        self._frame0 = frame0
        self.k = 0
        self.episode = Episode(ids, faces, paint[faces].mean(axis=1), roi_tracked, uv0, seed,
                               self._describe(ids, faces, seed))
        return self.episode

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

    def step(self) -> FrameRecord:
        """One camera frame: every stage in order, then the physics up to the next frame."""
        if self.episode is None:
            raise RuntimeError("ClosedLoop.step() before reset()")
        _ep, k, timer = self.episode, self.k, self.timer
        t = k * self.dt_frame
        timer.start_frame()
        with timer("render"):
            frame = self._frame0 if k == 0 else self.renderer.render(self.scene.data, index=k)
        with timer("track"):
            track = self.latency.push(self.tracker.update(frame))
        with timer("control"):
            T_cam, T_ref = self.scene.T_world_cam(), self.traj.T_world_cam(t)
            meas, B_rcm = self._measure(t, frame, track, T_cam, T_ref)
            out = self._control(meas)
            twist = feedforward_twist(self.traj, t, self.dt_frame, T_cam) + self.shaper(
                out.twist, B_rcm
            )
        with timer("ik"):
            q = self.scene.arm.q(self.scene.data)
            ik = self.ik.step(q, twist, self.dt_frame)
        with timer("metrics"):
            V_now = self.scene.liver_surface_vertices_world()
            metrics, uv_true = self._metrics(frame, track, meas, out, twist, q, T_cam, T_ref, V_now)
        with timer("physics"):
            self._advance(ik)
        self.k += 1
        return FrameRecord(
            k, t, track.uv_px, track.valid, meas.uv_ref_px, uv_true, out, twist, ik, T_cam,
            T_ref, metrics, dict(timer.frame_ms), frame, V_now,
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

    def _metrics(self, frame, track, meas, out, twist, q, T_cam, T_ref, V_now):
        """This frame's metrics from the ground truth, at the frame time (before its physics)."""
        from lapservo.scene.ground_truth import project_vertices
        from lapservo.scene.liver import vertex_normals
        from lapservo.tracking.oracle import surface_points

        ep, off = self.episode, self.scene.liver_surface_offset_m
        N_now = vertex_normals(V_now, self.scene.liver.faces)
        uv_gt, vis_gt = project_vertices(
            surface_points(V_now, N_now, off), T_cam, self.camera,
            depth_m=frame.depth_m, surface_offset_m=off, normals_world=N_now,
        )
        uv_r, vis_r = project_vertices(self.V_rest, T_ref, self.camera, normals_world=self.N_rest)
        view = view_metrics(uv_gt, vis_gt, uv_r, vis_r, self.roi_mask_all)
        ids = ep.vertex_ids
        m = {"t_s": meas.t_s, "view_error_px": view["view_error_px"],
             "roi_view_error_px": view["roi_view_error_px"]}
        m.update(tracked_metrics(track.uv_px, track.valid, uv_gt[ids], vis_gt[ids],
                                 meas.uv_ref_px, view["_both"][ids], ep.roi_tracked))
        m.update(pose_metrics(T_cam, T_ref, rcm_error_m(T_cam, self.R_scope_cv, self.trocar_world)))
        qd = self.scene.arm.qd(self.scene.data)
        clearance_m = float(np.min(np.linalg.norm(V_now - T_cam[:3, 3], axis=1)))
        m.update(
            triangles_used=out.n_triangles,
            controller_fallback=float(out.case == "fallback"),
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
        for j in range(self.n_sub):
            scene.step(ik.q_target_at((j + 1) * dt), ik.qd_cmd)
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
        error: BaseException | None = None
        try:
            while not self.done:
                rec = self.step()
                with self.timer("logging"):
                    for o in obs:
                        o.on_frame(self, rec)
        except BaseException as e:
            error = e
            raise
        finally:
            for o in obs:
                o.on_end(self, error)
        return self.k

    def close(self) -> None:
        """Free the renderer (the loop cannot step afterwards)."""
        self.renderer.close()

    def __enter__(self) -> ClosedLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
