"""The closed loop: the one place that knows the stage order.

Each camera frame (``render.fps_hz``; physics runs at its own step in between):

    render -> track -> reference IM0(t) -> controller -> twist = feed-forward + feedback
           -> mink IK through the trocar -> position + velocity commands -> physics steps

Metrics and the Rerun recording are fed as side channels. A run that fails midway still leaves
``metrics.json`` (``completed: false`` and the error) and a readable ``recording.rrd`` of every
finished frame; ``metrics.json`` is also rewritten every ``run.metrics_every_s`` of sim time, so a
killed process leaves the metrics up to that point.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.config import ConfigError, SceneConfig
from lapservo.control.servo import ServoConfig, ServoMeasurement, servo_step
from lapservo.control.weighted_ls import rcm_twist_basis
from lapservo.geometry import adjoint, pose_error, se3_inv, se3_log, triangle_areas_2d
from lapservo.metrics import MetricsLog
from lapservo.run_config import RunConfig
from lapservo.trajectory import PlanLimits, RCMFrame, RCMPose, Trajectory

STAGES = ("physics", "render", "track", "control", "ik", "logging")


class PlanError(ValueError):
    """The reference plan is infeasible; the message says which limit and by how much."""


@dataclass
class RunResult:
    """What a run produced: the metrics document and where its files are."""

    metrics: dict
    out_dir: Path | None
    frames: int
    completed: bool
    error: str | None = None
    series: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- plan and subset


def make_trajectory(scene, run_cfg: RunConfig) -> Trajectory:
    """gamma(t) about the scene's trocar, starting at the home pose."""
    from lapservo.scene.laparoscope import R_scope_cv

    home = scene.home_pose
    frame = RCMFrame.from_home(
        home["T_world_cam"], R_scope_cv(scene.cfg.arm.scope_type), scene.trocar_world
    )
    p = run_cfg.plan
    return Trajectory(
        frame,
        p.kind,
        p.duration_s,
        RCMPose(0.0, 0.0, 0.0, float(home["insertion_depth_m"])),
        amplitude_m=p.amplitude_m,
        direction_deg=p.direction_deg,
        waypoints=np.asarray(p.waypoints, float) if p.kind == "waypoints" else None,
    )


def check_plan(scene, traj: Trajectory, run_cfg: RunConfig, camera: PinholeCamera, ik=None) -> None:
    """Refuse infeasible plans before the run (PlanError naming the limit).

    Checks the RCM limits and speed caps of :class:`PlanLimits`, that the ROI stays in view from
    gamma(t), and, given an IK, that the arm can follow gamma(t) kinematically within joint limits.
    """
    problems = traj.check(PlanLimits())
    roi = scene.region(run_cfg.plan.roi_region)
    V = scene.liver.vertices[roi]
    ts = np.arange(0.0, traj.duration_s + 1e-9, 0.1)
    worst = 1.0
    for t in ts:
        P = world_to_camera(traj.T_world_cam(t), V)
        front = P[:, 2] > 1e-3
        uv = np.full((len(V), 2), -1.0)
        uv[front] = camera.project(P[front])
        frac = float(np.mean(front & camera.in_image(uv)))
        worst = min(worst, frac)
    if worst < run_cfg.plan.min_visible_fraction:
        problems.append(
            f"the ROI '{run_cfg.plan.roi_region}' leaves the view: only {worst:.0%} of it in the image "
            f"at worst, plan.min_visible_fraction = {run_cfg.plan.min_visible_fraction:.0%}"
        )
    if ik is not None and not problems:
        q = scene.home_q.copy()
        dt = 0.05
        for t in np.arange(0.0, traj.duration_s, dt):
            T_cam = ik.camera_pose(q)
            v = _feedforward(traj, t, dt, T_cam) + 2.0 * _pose_twist(T_cam, traj.T_world_cam(t))
            res = ik.step(q, v, dt)
            q = res.q_cmd
            d_m, d_rad = pose_error(res.T_world_cam, traj.T_world_cam(t + dt))
            if d_m > 0.003 or d_rad > np.radians(2.0):
                problems.append(
                    f"the arm cannot follow the plan at t = {t:.2f} s: {d_m * 1e3:.1f} mm / "
                    f"{np.degrees(d_rad):.1f} deg from gamma(t) (joint limits or speed caps)"
                )
                break
            if res.rcm_error_m > 1e-3:
                problems.append(f"RCM error {res.rcm_error_m * 1e3:.2f} mm > 1 mm at t = {t:.2f} s")
                break
    if problems:
        raise PlanError("infeasible plan: " + "; ".join(problems))


def _pose_twist(T_from: np.ndarray, T_to: np.ndarray) -> np.ndarray:
    return se3_log(se3_inv(T_from) @ T_to)


def _feedforward(traj: Trajectory, t: float, dt: float, T_cam: np.ndarray) -> np.ndarray:
    """Reference twist over [t, t + dt], expressed in the current camera frame."""
    v_ref = _pose_twist(traj.T_world_cam(t), traj.T_world_cam(t + dt)) / dt
    return adjoint(se3_inv(T_cam) @ traj.T_world_cam(t)) @ v_ref


def _select_tracked(scene, frame0, run_cfg: RunConfig, select_vertices, off: float) -> np.ndarray:
    """Tracked vertex ids: ``tracker.roi_fraction`` of the budget well spread over the region of
    interest, the rest well spread over the whole visible liver (duplicates removed)."""
    n = run_cfg.tracker.n_vertices
    n_roi = int(round(run_cfg.tracker.roi_fraction * n))
    V, F = scene.liver.vertices, scene.liver.faces
    roi = scene.region(run_cfg.plan.roi_region)
    ids_roi = np.zeros(0, np.int64)
    if n_roi > 0:
        ids_roi, _ = select_vertices(
            V, F, frame0, n_roi, surface_offset_m=off, candidate_ids=roi, silhouette_margin_px=3
        )
    rest = np.setdiff1d(np.arange(len(V)), ids_roi)
    ids_all, _ = select_vertices(
        V, F, frame0, n - len(ids_roi), surface_offset_m=off, candidate_ids=rest
    )
    return np.concatenate([ids_roi, ids_all]).astype(np.int64)


def subset_triangles(ids: np.ndarray, uv0: np.ndarray, V_rest: np.ndarray) -> np.ndarray:
    """Triangles (T, 3) over the tracked subset (indices into ``ids``): Delaunay in the reference
    image, without long edges (3-D edge > 2.5x the median), positive area in the image."""
    from scipy.spatial import Delaunay

    if len(ids) < 3:
        return np.zeros((0, 3), dtype=np.int64)
    tri = Delaunay(uv0).simplices.astype(np.int64)
    P = V_rest[ids]
    e = np.stack(
        [np.linalg.norm(P[tri[:, i]] - P[tri[:, (i + 1) % 3]], axis=1) for i in range(3)], axis=1
    )
    tri = tri[e.max(axis=1) <= 2.5 * np.median(e)]
    a = triangle_areas_2d(uv0, tri)
    tri[a < 0] = tri[a < 0][:, ::-1]
    return np.ascontiguousarray(tri)


# --------------------------------------------------------------------------- the loop


def _depth_from_image(frame, uv: np.ndarray, fallback: np.ndarray, offset_m: float) -> np.ndarray:
    h, w = frame.depth_m.shape
    iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
    iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
    z = frame.depth_m[iv, iu].astype(float) + offset_m
    ok = np.isfinite(z) & (z > 1e-3) & (z < 1.0)
    return np.where(ok, z, fallback)


def _rate_limit(v: np.ndarray, v_prev: np.ndarray, max_change: tuple[float, float], dt: float):
    d = v - v_prev
    out = v.copy()
    for sl, cap in ((slice(0, 3), max_change[0] * dt), (slice(3, 6), max_change[1] * dt)):
        n = float(np.linalg.norm(d[sl]))
        if n > cap:
            out[sl] = v_prev[sl] + d[sl] * (cap / n)
    return out


def _cap_scope_speed(v: np.ndarray, B: np.ndarray, caps) -> np.ndarray:
    """Scale a feedback twist down so its pan/tilt, roll and insertion rates respect the scope
    speed caps (rad/s, rad/s, m/s); the direction is kept. ``B``: the trocar twist basis
    (:func:`rcm_twist_basis`), whose last column is the shaft axis in the camera frame."""
    u = np.linalg.lstsq(B, v, rcond=None)[0]  # (w_cam (3,), insertion)
    a = B[:3, 3]
    w_roll = float(u[:3] @ a)
    w_pan_tilt = float(np.linalg.norm(u[:3] - w_roll * a))
    ratio = max(w_pan_tilt / caps[0], abs(w_roll) / caps[1], abs(u[3]) / caps[2], 1.0)
    return v / ratio


def _rcm_error_m(T_world_cam: np.ndarray, R_scope_cv: np.ndarray, trocar: np.ndarray) -> float:
    axis = (T_world_cam[:3, :3] @ R_scope_cv.T)[:, 2]
    d = trocar - T_world_cam[:3, 3]
    return float(np.linalg.norm(d - (d @ axis) * axis))


def _rms(d: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else float("nan")


def run_closed_loop(
    scene_cfg: SceneConfig,
    run_cfg: RunConfig,
    out_dir: Path | None,
    progress: bool = False,
    scene=None,
    on_frame=None,
) -> RunResult:
    """Run one closed-loop experiment; writes ``metrics.json``, ``recording.rrd``, ``summary.png``
    into ``out_dir`` (None: nothing written, metrics returned only).

    ``on_frame(d)``, if given, is called after every frame with a dict: ``frame`` (render.Frame),
    ``track`` (TrackResult used by the controller), ``uv_ref`` (reference pixels of the tracked
    vertices), ``uv_truth`` (their ground truth), ``faces``, ``servo`` (ServoOutput), ``twist``
    (6,), ``ik`` (IKResult) and ``metrics`` (this frame's values).
    """
    from lapservo.ik import HalfSpace, ScopeIK
    from lapservo.scene import build_scene
    from lapservo.scene.compose import _arm_config
    from lapservo.scene.ground_truth import project_vertices
    from lapservo.scene.laparoscope import R_scope_cv
    from lapservo.scene.liver import vertex_normals
    from lapservo.tracking import KLTTracker, OracleTracker
    from lapservo.tracking.noise import NoiseConfig, NoisyTracker
    from lapservo.tracking.oracle import surface_points
    from lapservo.tracking.selection import select_vertices

    if scene_cfg.arm.kind != "jaco":
        raise ConfigError("the closed loop needs arm.kind = 'jaco' (the free camera has no IK)")
    rc, cc = run_cfg.run, run_cfg.controller
    out_dir = Path(out_dir) if out_dir is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    scene = scene or build_scene(scene_cfg)
    scene.reset()
    model, data = scene.model, scene.data
    renderer = scene.renderer()
    fps = scene_cfg.render.fps_hz
    dt_frame = 1.0 / fps
    n_sub = max(1, int(round(dt_frame / model.opt.timestep)))
    dt_frame = n_sub * model.opt.timestep
    R_sc = R_scope_cv(scene_cfg.arm.scope_type)
    scope_len = _arm_config(scene_cfg).scope_length_m
    trocar = np.asarray(scene.trocar_world, float)

    # --- IK with a keep-out plane between the scope and the liver
    home_T = scene.home_pose["T_world_cam"]
    axis = home_T[:3, :3] @ R_sc.T[:, 2]
    wd = scene_cfg.placement.working_distance_m
    keep_out = [HalfSpace(tuple(home_T[:3, 3] + (wd - 0.03) * axis), tuple(-axis))]
    ik = ScopeIK(_arm_config(scene_cfg), trocar, keep_out=keep_out)

    traj = make_trajectory(scene, run_cfg)
    frame0 = renderer.render(data, index=0)
    camera = frame0.camera
    try:
        check_plan(scene, traj, run_cfg, camera, ik)
    except PlanError:
        renderer.close()
        raise

    # --- tracked subset, triangles, ROI. All image positions are of the rendered surface points
    # (vertex + flex radius along the normal), the points a tracker actually sees.
    off = scene.liver_surface_offset_m
    F_mesh = scene.liver.faces
    V_rest = surface_points(scene.liver.vertices, vertex_normals(scene.liver.vertices, F_mesh), off)
    N_rest = vertex_normals(V_rest, F_mesh)
    ids = _select_tracked(scene, frame0, run_cfg, select_vertices, off)
    uv0 = camera.project(world_to_camera(frame0.T_world_cam, V_rest[ids]))
    renderer.do_seg = False  # segmentation is only needed to choose the vertices
    if len(ids) < 6:
        renderer.close()
        raise PlanError(
            f"only {len(ids)} liver vertices are trackable in the home view (need >= 6)"
        )
    faces = subset_triangles(ids, uv0, V_rest)
    roi_ids = scene.region(run_cfg.plan.roi_region)
    paint = np.where(np.isin(ids, roi_ids), run_cfg.plan.roi_weight, 1.0)
    roi_tri = paint[faces].mean(axis=1)
    roi_mask_all = np.zeros(len(V_rest), bool)
    roi_mask_all[roi_ids] = True
    roi_tracked = np.isin(ids, roi_ids)

    if run_cfg.tracker.kind == "klt":
        tracker = KLTTracker()
    else:
        tracker = OracleTracker(scene.liver_surface_vertices_world, scene.liver_surface_offset_m)
    if run_cfg.tracker.dropout > 0 or cc.pixel_noise_px > 0:
        tracker = NoisyTracker(
            tracker,
            NoiseConfig(
                sigma_px=cc.pixel_noise_px, dropout_prob=run_cfg.tracker.dropout, seed=rc.seed
            ),
        )
    tracker.register(frame0, ids, uv0, mesh_faces=F_mesh)
    servo_cfg = ServoConfig(
        name=cc.name,
        gain=cc.gain,
        interaction=cc.interaction,
        thesis_floor_px2=cc.thesis_floor_px2,
        deformation_floor=cc.deformation_floor,
        min_triangles=cc.min_triangles,
        weight_smoothing=cc.weight_smoothing,
    )
    servo_state: dict = {}
    lim = PlanLimits()
    speed_caps = (
        np.radians(lim.pan_tilt_speed_deg_s),
        np.radians(lim.roll_speed_deg_s),
        lim.insertion_speed_m_s,
    )
    lag = int(round(cc.latency_s * fps))
    delayed: deque = deque(maxlen=lag + 1)

    recorder = None
    if out_dir is not None and rc.record:
        from lapservo.recording import RunRecorder

        recorder = RunRecorder(
            out_dir / "recording.rrd", f"{scene_cfg.name}-{cc.name}-seed{rc.seed}"
        )
        ref_path = np.array(
            [traj.T_world_cam(t)[:3, 3] for t in np.arange(0, traj.duration_s, 0.05)]
        )
        recorder.log_static(F_mesh, trocar, ref_path, camera.width, camera.height, camera.fx)
        recorder.log_series_names(
            {
                "twist": ["vx mm/s", "vy mm/s", "vz mm/s", "wx deg/s", "wy deg/s", "wz deg/s"],
                "joints": [f"q{i + 1} rad" for i in range(6)],
                "timing_ms": list(STAGES[:-1]),
            }
        )

    log = MetricsLog()
    n_frames = int(round(rc.seconds / dt_frame))
    info = {
        "scene": scene_cfg.name,
        "controller": cc.name,
        "tracker": run_cfg.tracker.kind,
        "seed": rc.seed,
        "plan": run_cfg.plan.kind,
        "seconds": rc.seconds,
        "fps_hz": 1.0 / dt_frame,
        "physics_dt_s": model.opt.timestep,
        "resolution": [camera.width, camera.height],
        "n_tracked": int(len(ids)),
        "n_triangles": int(len(faces)),
        "roi_region": run_cfg.plan.roi_region,
    }
    fallbacks = 0
    fallback_reasons: dict[str, int] = {}
    v_fb_prev = np.zeros(6)
    q_lo, q_hi = ik.q_lower, ik.q_upper
    joint_limit_violations = 0
    min_clearance = np.inf
    wall0 = time.perf_counter()
    completed, error, k = False, None, 0
    next_metrics_t = rc.metrics_every_s
    frame = frame0

    def write_metrics(final: bool) -> dict:
        wall = time.perf_counter() - wall0
        sim = k * dt_frame
        extra = dict(info)
        extra.update(
            completed=completed and final,
            error=error,
            frames=k,
            sim_time_s=sim,
            wall_time_s=wall,
            real_time_factor=(sim / wall if wall > 0 else None),
            controller_fallbacks=fallbacks,
            controller_fallback_reasons=dict(fallback_reasons),
            joint_limit_violations=joint_limit_violations,
            min_scope_liver_clearance_mm=(
                min_clearance * 1e3 if np.isfinite(min_clearance) else None
            ),
            stage_time_ms={
                s: (float(np.nanmean(log.series.get(f"t_{s}_ms", [np.nan])))) for s in STAGES
            },
        )
        if out_dir is None:
            return {**extra, **log.summary()}
        return log.write(out_dir / "metrics.json", extra, series=final)

    try:
        for k in range(n_frames):
            t = k * dt_frame
            tm = {}
            c0 = time.perf_counter()
            if k > 0:
                frame = renderer.render(data, index=k)
            c1 = time.perf_counter()
            tm["render"] = c1 - c0
            tr = tracker.update(frame) if k > 0 else tracker.update(frame0)
            delayed.append(tr)
            tr_used = delayed[0]
            c2 = time.perf_counter()
            tm["track"] = c2 - c1

            # --- reference and measurement
            T_cam = scene.T_world_cam()
            T_ref = traj.T_world_cam(t)
            P_ref = world_to_camera(T_ref, V_rest[ids])
            uv_ref = camera.project(P_ref)
            Z_model = world_to_camera(T_cam, V_rest[ids])[:, 2]
            Z = (
                Z_model
                if cc.depth == "model"
                else _depth_from_image(frame, tr_used.uv_px, Z_model, 0.0)
            )
            meas = ServoMeasurement(
                uv_px=tr_used.uv_px,
                valid=tr_used.valid,
                Z_m=Z,
                uv_ref_px=uv_ref,
                Z_ref_m=P_ref[:, 2],
                faces=faces,
                area_ref_px2=triangle_areas_2d(uv_ref, faces),
                roi=roi_tri,
            )
            shaft_axis = T_cam[:3, :3] @ R_sc.T[:, 2]
            B_rcm = rcm_twist_basis(T_cam, trocar, shaft_axis)
            basis = B_rcm if cc.rcm_subspace else None
            out = servo_step(servo_cfg, meas, camera, basis=basis, state=servo_state)
            if out.case == "fallback":
                fallbacks += 1
                reason = out.info.get("reason", "?")
                fallback_reasons[reason] = fallback_reasons.get(reason, 0) + 1
            v_fb = _cap_scope_speed(out.twist, B_rcm, speed_caps)
            v_fb = _rate_limit(v_fb, v_fb_prev, cc.max_twist_change, dt_frame)
            v_fb_prev = v_fb
            v = _feedforward(traj, t, dt_frame, T_cam) + v_fb
            c3 = time.perf_counter()
            tm["control"] = c3 - c2

            q = scene.arm.q(data)
            res = ik.step(q, v, dt_frame)
            c4 = time.perf_counter()
            tm["ik"] = c4 - c3

            # --- metrics at the frame time (before the physics of this period)
            V_now = scene.liver_surface_vertices_world()
            N_now = vertex_normals(V_now, F_mesh)
            uv_gt, vis_gt = project_vertices(
                surface_points(V_now, N_now, off),
                T_cam,
                camera,
                depth_m=frame.depth_m,
                surface_offset_m=off,
                normals_world=N_now,
            )
            uv_r_all, vis_r = project_vertices(V_rest, T_ref, camera, normals_world=N_rest)
            both = vis_gt & vis_r
            # ROI vertices the tracker follows (the silhouette part of the ROI has no texture
            # context and is not tracked): what the controller can actually hold still.
            roi_tr = roi_tracked & both[ids]
            roi_both = both & roi_mask_all
            d_m, d_rad = pose_error(T_cam, T_ref)
            rcm = _rcm_error_m(T_cam, R_sc, trocar)
            uv_gt_ids = uv_gt[ids]
            tv = tr_used.valid & vis_gt[ids]
            clearance = float(np.min(np.linalg.norm(V_now - T_cam[:3, 3], axis=1)))
            min_clearance = min(min_clearance, clearance)
            qd = scene.arm.qd(data)
            if np.any(q < q_lo - 1e-3) or np.any(q > q_hi + 1e-3):
                joint_limit_violations += 1
            log.add(
                t_s=t,
                view_error_px=_rms(uv_gt[both] - uv_r_all[both]),
                roi_view_error_px=_rms(uv_gt[roi_both] - uv_r_all[roi_both]),
                roi_tracked_view_error_px=_rms(uv_gt_ids[roi_tr] - uv_ref[roi_tr]),
                pose_deviation_mm=d_m * 1e3,
                pose_deviation_deg=np.degrees(d_rad),
                rcm_error_mm=rcm * 1e3,
                tracker_error_px=_rms(tr_used.uv_px[tv] - uv_gt_ids[tv]),
                tracker_valid_fraction=float(np.mean(tr_used.valid)),
                triangles_used=out.n_triangles,
                joint_speed_max_rad_s=float(np.abs(qd).max()),
                twist_lin_mm_s=float(np.linalg.norm(v[:3]) * 1e3),
                twist_ang_deg_s=float(np.degrees(np.linalg.norm(v[3:]))),
                scope_liver_clearance_mm=clearance * 1e3,
            )

            # --- physics for one camera period
            c5 = time.perf_counter()
            dt_phys = model.opt.timestep
            for j in range(n_sub):
                scene.step(res.q_target_at((j + 1) * dt_phys), res.qd_cmd)
            if not np.isfinite(data.qpos).all():
                raise FloatingPointError(
                    f"simulation diverged (NaN in qpos) at t = {data.time:.3f} s"
                )
            c6 = time.perf_counter()
            tm["physics"] = c6 - c5

            if recorder is not None:
                tri_uv = tr_used.uv_px[faces[out.used]] if out.used.any() else None
                recorder.log_frame(
                    k,
                    t,
                    V_now,
                    T_cam,
                    frame.rgb if k % rc.image_every == 0 else None,
                    tr_used.uv_px,
                    tr_used.valid,
                    uv_ref,
                    uv_gt_ids,
                    tri_uv,
                    out.weights[out.used] if out.used.any() else None,
                    {
                        "view_error_px/roi": log.series["roi_view_error_px"][-1],
                        "view_error_px/all": log.series["view_error_px"][-1],
                        "pose_deviation/mm": d_m * 1e3,
                        "pose_deviation/deg": np.degrees(d_rad),
                        "rcm_error_mm": rcm * 1e3,
                        "controller/triangles_used": float(out.n_triangles),
                        "controller/fallback": float(out.case == "fallback"),
                        "tracker/valid_fraction": float(np.mean(tr_used.valid)),
                        "twist": [*(v[:3] * 1e3), *np.degrees(v[3:])],
                        "joints": list(q),
                        "timing_ms": [tm.get(s, 0.0) * 1e3 for s in STAGES[:-1]],
                    },
                    shaft_world=np.array([T_cam[:3, 3], T_cam[:3, 3] - scope_len * shaft_axis]),
                    T_world_ref=T_ref,
                )
            if on_frame is not None:
                on_frame(
                    {
                        "frame": frame,
                        "track": tr_used,
                        "uv_ref": uv_ref,
                        "uv_truth": uv_gt_ids,
                        "faces": faces,
                        "servo": out,
                        "twist": v,
                        "ik": res,
                        "metrics": {key: val[-1] for key, val in log.series.items()},
                    }
                )
            tm["logging"] = time.perf_counter() - c6
            log.add(**{f"t_{s}_ms": tm.get(s, 0.0) * 1e3 for s in STAGES})
            if out_dir is not None and t + dt_frame >= next_metrics_t:
                next_metrics_t += rc.metrics_every_s
                write_metrics(final=False)
            if progress and ((k + 1) % max(1, n_frames // 25) == 0 or k + 1 == n_frames):
                _progress(k + 1, n_frames, log)
        k = n_frames
        completed = True
    except Exception as e:  # a failed run still leaves its metrics and recording
        error = f"{type(e).__name__}: {e}"
        raise
    finally:
        if progress:
            sys.stderr.write("\n")
        metrics = write_metrics(final=True)
        if recorder is not None:
            recorder.close()
        renderer.close()
        if out_dir is not None and k > 1:
            try:
                from lapservo.summary import summary_figure

                summary_figure(log.series, info, out_dir / "summary.png")
            except Exception as fig_err:  # noqa: BLE001 - a figure must not hide the run's error
                sys.stderr.write(f"summary.png not written: {fig_err}\n")
    return RunResult(metrics, out_dir, k, completed, error, log.series)


def _progress(k: int, n: int, log: MetricsLog) -> None:
    w = 30
    f = int(w * k / n)
    roi = log.series["roi_view_error_px"][-1]
    rcm = log.series["rcm_error_mm"][-1]
    sys.stderr.write(
        f"\r[{'#' * f}{'.' * (w - f)}] {k}/{n} frames  roi err {roi:6.2f} px  rcm {rcm:5.3f} mm"
    )
    sys.stderr.flush()


def with_overrides(run_cfg: RunConfig, **kw) -> RunConfig:
    """Copy of ``run_cfg`` with ``controller=``, ``tracker=``, ``seconds=``, ``seed=``, ``record=``
    overrides (None = keep)."""
    c, tr, r = run_cfg.controller, run_cfg.tracker, run_cfg.run
    if kw.get("controller") is not None:
        c = dataclasses.replace(c, name=kw["controller"])
    if kw.get("tracker") is not None:
        tr = dataclasses.replace(tr, kind=kw["tracker"])
    for key in ("seconds", "seed", "record"):
        if kw.get(key) is not None:
            r = dataclasses.replace(r, **{key: kw[key]})
    return dataclasses.replace(run_cfg, controller=c, tracker=tr, run=r)
