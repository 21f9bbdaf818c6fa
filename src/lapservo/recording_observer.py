"""The closed loop's Rerun recording as an observer (:class:`RecordingObserver`).

It reads only the frozen frame records and the loop's read-only view
(:class:`lapservo.loop.view.LoopView`), and changes nothing the loop computes. Rerun, MuJoCo and
the recorder are imported when a recording starts; this module imports neither.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from lapservo.loop.record import STAGES
from lapservo.loop.roi_features import controller_triangles_px
from lapservo.recording_events import EventLog, summary_markdown
from lapservo.recording_overlays import boundary_loops, error_arrows, project_px, strips_of
from lapservo.recording_style import BOUNDS, ROI_NOW, ROI_REFERENCE, SERIES_NAMES, legend_markdown

#: Developer diagnostics (joints, stage times) are logged every this many frames.
DIAG_EVERY = 3
#: The ROI's outline is drawn through about this many of its boundary vertices a loop.
OUTLINE_POINTS = 24


def _scenario(cfg: Any, info: dict) -> dict:
    """The scenario in a few numbers: the configured drivers, the episode's draw over them."""
    b, r = cfg.breathing, cfg.retraction
    out = {"breathing": (f"{1e3 * b.amplitude_m:.0f} mm at {b.rate_hz} Hz" if b.enabled
                         else "off")}
    out["retraction"] = (f"{r.region}, {1e3 * r.depth_m:.0f} mm, onset {r.start_s} s, ramp "
                         f"{r.ramp_s} s, hold {r.hold_s} s, release {r.release_s} s"
                         if r.enabled else "off")
    out["occluders"] = len(cfg.occluders)
    out.update({f"drawn {k}": v for k, v in (info.get("scenario") or {}).items()})
    return out


class RecordingObserver:
    """The Rerun recording ``path`` of the run (docs/recording.md): the static scene, then
    every frame (the liver mesh every ``recording.mesh_every``-th frame and its rigid motion
    in between, the image every ``recording.image_every``-th and its marks every
    ``recording.overlay_every``-th frame), the events as they happen, and at the end the
    summary (from ``metrics``, the run's :class:`lapservo.loop.observers.MetricsWriter`,
    ended before this observer)."""

    def __init__(self, path: Path, config_toml: str = "", provenance: dict | None = None,
                 on_error=None, metrics: Any = None) -> None:
        self.path = Path(path)
        self.config_toml = config_toml
        self.provenance = provenance or {}
        self.rec = None
        self.on_error = on_error  # called with a message when the recording fails
        self.metrics = metrics
        self.failed = False

    def _fail(self, what: str, e: BaseException) -> None:
        """The recording failed: stop recording, report it; the run and its metrics go on."""
        self.failed = True
        msg = f"recording.rrd: {what} failed ({type(e).__name__}: {e}); the recording stops there"
        if self.on_error is not None:
            self.on_error(msg)
        else:
            sys.stderr.write(msg + "\n")

    def on_start(self, loop: Any) -> None:
        try:
            self._start(loop)
        except Exception as e:  # noqa: BLE001 - the metrics must not be lost with it
            self._fail("starting the recording", e)

    def _start(self, loop: Any) -> None:
        import mujoco  # MuJoCo: the arm's kinematics, only when a recording is made

        # Rerun: only when a recording is made
        from lapservo.recording import RunRecorder, arm_parts, liver_texture
        from lapservo.recording_instruments import InstrumentPoses  # Rerun, as above
        from lapservo.recording_static import instrument_parts, log_arm_meshes  # Rerun

        cfg, ep, scene = loop.cfg, loop.episode, loop.scene
        rc = cfg.recording
        self.rec = RunRecorder(self.path, f"{cfg.name}-{ep.info['controller']}-seed{ep.seed}",
                               jpeg_quality=rc.jpeg_quality, flush_every_s=rc.flush_every_s,
                               mesh_every=rc.mesh_every)
        traj = loop.traj
        ref_path = np.array([traj.T_world_cam(t)[:3, 3] for t in np.arange(0, traj.duration_s, 0.05)])
        cam = loop.camera
        texcoords, texture = liver_texture(
            scene.model, scene.vert_offset, scene.liver.n_vertices, rc.texture_px,
            skin_name=None if scene.surface is None else scene.surface_object[1],
        )
        self.estimating = cfg.estimator.name != "none"
        self.rec.log_static(scene.liver.faces, loop.trocar_world, ref_path, cam.width,
                            cam.height, cam.fx, liver_texcoords=texcoords, liver_texture=texture,
                            liver_center=scene.liver_surface_vertices_world().mean(axis=0),
                            with_estimate=self.estimating,
                            image_plane_m=0.6 * cfg.placement.working_distance_m)
        self.arm = scene.arm
        # the arm's bodies at the frame time (the record's joints; the live data is one frame on)
        self.kin_data = mujoco.MjData(scene.model)
        poses = self._body_poses(loop, scene.arm.q(scene.data))
        parts = arm_parts(scene.model, scene.arm.prefix)
        self.rec.log_arm(parts, poses)
        # the shaft as a line only where no mesh of the scope draws it (the free camera)
        self.shaft_line = not any(g.endswith("shaft") for p in parts for g, *_ in p.meshes)
        self._t_max, self._steps, self._last = None, {}, None
        self.rec.log_steps(["controller_triangles_count", "controller_fallback_flag"])
        tools = instrument_parts(scene.model)
        self.tools = InstrumentPoses(scene.model, scene.drivers, tools)
        moved = {name for name, _d, _m in self.tools.items}  # a body without driver stays out
        log_arm_meshes(self.rec.rec, [p for p in tools if p.name in moved], None,
                       root="world/instruments")
        self.events = EventLog(self.tools.schedule(), cfg.health, loop.dt_frame)
        self.rec.log_series_names({k: v for k, v in SERIES_NAMES.items()
                                   if self.estimating or not k.startswith("estimate")})
        self._log_documents(loop)
        self._log_bounds(loop)
        # the ROI's outline, about OUTLINE_POINTS vertices a loop: enough for the eye, fewer bytes
        k = OUTLINE_POINTS
        self.roi_loops = [ids if len(ids) <= k + 1 else np.r_[ids[:-1:(len(ids) - 1) // k + 1],
                                                              ids[:1]]
                          for ids in boundary_loops(loop.faces, loop.truth.roi_mask)]
        self.scope_len = cfg.arm.scope_length_m
        self.image_every = rc.image_every
        self.overlay_every = rc.overlay_every

    def _log_documents(self, loop: Any) -> None:
        ep = loop.episode
        if self.config_toml:
            self.rec.log_text("run/config", self.config_toml)
        if self.provenance:
            self.rec.log_text("run/provenance", json.dumps(self.provenance, indent=1))
        if "scenario" in ep.info:  # the drawn [randomize] values of this episode
            self.rec.log_text("run/scenario", json.dumps(ep.info["scenario"], indent=1))
        self.scenario = _scenario(loop.cfg, ep.info)
        self.health = dataclasses.asdict(loop.cfg.health)

    def _log_bounds(self, loop: Any) -> None:
        """The health bounds as constant lines on their plots."""
        h, n, dt = loop.cfg.health, loop.n_frames, loop.dt_frame
        for panel, value in (
            ("rcm_error_mm", h.max_rcm_error_mm),
            ("pose_deviation_mm", h.max_pose_deviation_mm),
            ("view_error_px", h.max_roi_view_error_px),
            ("tracker_valid_fraction", h.min_tracker_valid_fraction),
            ("roi_visible_fraction", h.min_roi_visible_fraction),
        ):
            self.rec.log_constants(f"plots/{panel}/health_bound", value, n, dt, BOUNDS[panel])

    def on_frame(self, loop: Any, rec: Any) -> None:
        if self.failed or self.rec is None:
            return
        try:
            self._log(loop, rec)
            self._log_extras(loop, rec)
        except Exception as e:  # noqa: BLE001 - the metrics must not be lost with it
            self._fail(f"logging frame {rec.index}", e)

    def _body_poses(self, loop: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import mujoco  # MuJoCo: the arm's kinematics, only when a recording is made

        d = self.kin_data
        d.qpos[self.arm.qpos_adr] = q
        mujoco.mj_kinematics(loop.scene.model, d)
        return d.xpos, d.xquat

    def _log(self, loop: Any, rec: Any) -> None:
        out, m, T_cam = rec.control, rec.metrics, rec.T_world_cam
        shaft_axis = T_cam[:3, :3] @ loop.R_scope_cv.T[:, 2]
        used = out.used.any() if len(out.used) else False
        ov = rec.index % self.overlay_every == 0  # the 2-D overlays of the image this frame
        used = used and ov
        tw = rec.twist_cam
        scalars = {
            "view_error_px": [m["roi_view_error_px"], m["view_error_px"]],
            "roi_visible_fraction": m["roi_visible_fraction"],
            "pose_deviation_mm": m["pose_deviation_mm"],
            "pose_deviation_deg": m["pose_deviation_deg"],
            "rcm_error_mm": m["rcm_error_mm"],
            "tracker_error_px": m["tracker_error_px"],
            "tracker_valid_fraction": m["tracker_valid_fraction"],
            "twist_mm_s": list(tw[:3] * 1e3),
            "twist_deg_s": list(np.degrees(tw[3:])),
            "scenario_mm": self.tools.scenario_mm(rec.t_s),
        }
        # developer diagnostics every DIAG_EVERY-th frame: the joints then, the stage times'
        # worst over the frames since (a spike is kept)
        t_ms = np.array([rec.timings_ms.get(s, 0.0) for s in STAGES[:-1]])
        self._t_max = t_ms if self._t_max is None else np.maximum(self._t_max, t_ms)
        if rec.index % DIAG_EVERY == 0:
            scalars["joints_rad"] = list(rec.ik.q_start)
            scalars["timing_ms"], self._t_max = list(self._t_max), None
        steps = {"controller_triangles_count": float(out.n_triangles),
                 "controller_fallback_flag": float(out.case == "fallback")}
        for k, v in steps.items():  # held series: logged where they change (and at the end)
            if self._steps.get(k) != v:
                scalars[k] = self._steps[k] = v
        self._last = (rec.index, rec.t_s, steps)
        for key in ("all", "roi", "roi_untracked"):
            name = "estimate_error_mm" if key == "all" else f"estimate_{key}_error_mm"
            if name in m:
                scalars[f"estimate_error_mm/{key}"] = m[name]
        self.rec.log_frame(
            rec.index, rec.t_s,
            rec.liver_vertices_world,  # the mesh every recording.mesh_every-th frame
            T_cam,
            rec.frame.rgb if rec.index % self.image_every == 0 else None,
            rec.uv_tracked_px if ov else None,
            rec.valid if ov else None,
            rec.uv_ref_px if ov else None,
            rec.uv_true_px if ov else None,
            controller_triangles_px(rec, loop.episode.faces, loop.roi_features) if used else None,
            out.weights[out.used] if used else None,
            scalars,
            shaft_world=(np.array([T_cam[:3, 3], T_cam[:3, 3] - self.scope_len * shaft_axis])
                         if self.shaft_line else None),
            T_world_ref=rec.T_world_ref,
            body_poses=self._body_poses(loop, rec.ik.q_start),
        )

    def _log_extras(self, loop: Any, rec: Any) -> None:
        """The instruments, the events, the 3-D points on the liver, the ROI's outlines and
        error arrows, the estimate."""
        r, ep, i, t = self.rec, loop.episode, rec.index, rec.t_s
        poses = self.tools.poses(t)
        r.log_instruments(i, t, poses)
        r.log_events(self.events.frame(
            t, rec.metrics, rec.control.case, rec.control.info.get("reason"),
            {name: scale == 1.0 for name, _p, _q, scale in poses}))
        mesh = r.mesh_logged and rec.liver_vertices_world is not None
        ov = i % self.overlay_every == 0
        if not (mesh or ov):
            return
        P_now = loop.truth.surface_now(rec.liver_vertices_world)[0]
        roi = loop.truth.roi_mask
        if mesh:
            r.log_liver_points(i, t, P_now[roi], P_now[ep.vertex_ids], rec.valid)
        est = rec.estimate
        if mesh and est is not None:
            r.log_estimate(est.V_world_m, 1e3 * np.linalg.norm(est.V_world_m - P_now, axis=1))
        if not ov:
            return
        cam = loop.camera
        strips, classes = [], []
        for ids in self.roi_loops:
            for pts, T, cls in ((P_now, rec.T_world_cam, ROI_NOW),
                                (loop.V_rest, rec.T_world_ref, ROI_REFERENCE)):
                s = strips_of(project_px(pts[ids], T, cam.fx, cam.fy, cam.cx, cam.cy))
                strips += s
                classes += [cls] * len(s)
        keep = ep.roi_tracked & np.asarray(rec.valid, bool)
        est_uv = None
        if est is not None:
            est_uv = np.asarray(est.uv_px)[roi & np.asarray(est.visible, bool)]
        r.log_overlays(i, t, strips, classes, error_arrows(rec.uv_tracked_px, rec.uv_ref_px, keep),
                       est_uv)

    def on_end(self, loop: Any, error: BaseException | None) -> None:
        if self.rec is None:
            return
        try:
            if not self.failed:
                self._log_end(loop)
        except Exception as e:  # noqa: BLE001
            self._fail("writing the summary", e)
        try:
            # the buffered rows, then flush and the footer (rerun rrd verify); also after a
            # failed frame, Ctrl-C or SIGTERM
            self.rec.close()
        except Exception as e:  # noqa: BLE001
            self._fail("closing the recording", e)

    def _log_end(self, loop: Any) -> None:
        """The end's events (status, the final warnings) and the summary document."""
        if self._last is not None:  # the held series reach the last frame
            self.rec.log_scalars(*self._last)
        doc = dict(getattr(self.metrics, "doc", None) or {})
        if not doc:
            return
        status, warnings = doc.get("status", "?"), doc.get("warnings") or []
        events = [("INFO" if status == "ok" else "WARN",
                   f"run ended: status {status}, {len(warnings)} warning(s)")]
        events += [("WARN", f"health: {w}") for w in warnings]
        self.rec.log_events(events)
        self.rec.log_text("run/summary", summary_markdown(doc, self.scenario, self.health,
                                                          legend_markdown()), markdown=True)
