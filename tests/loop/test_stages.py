"""Each stage of the closed loop computes the right thing (not only that a run completes)."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.geometry import se3_exp, se3_inv
from lapservo.loop import ClosedLoop, LatencyBuffer, run_closed_loop
from lapservo.loop.plan import feedforward_twist
from lapservo.trocar import scope_rates
from tests.loop.conftest import make_cfg


class Recorder:
    """Observer that keeps every frame record."""

    def __init__(self):
        self.recs = []

    def on_start(self, loop):
        self.loop = loop

    def on_frame(self, loop, rec):
        self.recs.append(rec)

    def on_end(self, loop, error):
        pass


@pytest.mark.slow
def test_roi_metric_equals_a_recomputation_from_the_roi_ground_truth():
    from lapservo.scene.ground_truth import project_vertices
    from lapservo.scene.liver import vertex_normals
    from lapservo.tracking.oracle import surface_points

    obs = Recorder()
    cfg = make_cfg(0.6, "tracker.kind='truth'", plan={"kind": "circle", "duration_s": 4.0})
    run_closed_loop(cfg, observers=[obs])
    loop = obs.loop
    sc, cam, off = loop.scene, loop.camera, loop.scene.liver_surface_offset_m
    roi = sc.region(cfg.plan.roi_region)
    F = sc.liver.faces
    V0 = sc.liver.vertices
    P_rest = surface_points(V0, vertex_normals(V0, F), off)
    n_roi_only = 0
    for rec in obs.recs[1:]:
        V = rec.liver_vertices_world
        N = vertex_normals(V, F)
        uv, vis = project_vertices(surface_points(V, N, off), rec.T_world_cam, cam,
                                   depth_m=rec.frame.depth_m, surface_offset_m=off, normals_world=N)
        uv_r, vis_r = project_vertices(P_rest, rec.T_world_ref, cam,
                                       normals_world=vertex_normals(P_rest, F))
        sel = roi[vis[roi] & vis_r[roi]]
        d = uv[sel] - uv_r[sel]
        expect = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
        assert rec.metrics["roi_view_error_px"] == pytest.approx(expect, rel=1e-9, abs=1e-12)
        n_roi_only += abs(rec.metrics["view_error_px"] - expect) > 1e-3
    assert n_roi_only > 0  # the ROI error is not the all-vertex error


class Huge:
    """A controller that always asks for a huge feasible twist."""

    name = "huge"

    def reset(self):
        pass

    def compute(self, m):
        return m.basis @ np.array([2.0, -1.0, 3.0, 0.5])  # rad/s about the trocar, 0.5 m/s in


@pytest.mark.slow
def test_oversized_feedback_twist_comes_out_within_the_scope_caps_direction_kept():
    obs = Recorder()
    cfg = make_cfg(0.2, "tracker.kind='truth'", "controller.max_twist_change=[100.0, 100.0]")
    run_closed_loop(cfg, controller=Huge(), observers=[obs])
    caps = cfg.ik.speed_caps.as_si()
    loop = obs.loop
    for rec in obs.recs:
        ff = feedforward_twist(loop.traj, rec.t_s, loop.dt_frame, rec.T_world_cam)
        v_fb = rec.twist_cam - ff
        from lapservo.trocar import rcm_twist_basis

        shaft = rec.T_world_cam[:3, :3] @ loop.R_scope_cv.T[:, 2]
        B = rcm_twist_basis(rec.T_world_cam, loop.trocar_world, shaft)
        pt, roll, ins = scope_rates(v_fb, B)
        assert pt <= caps[0] * (1 + 1e-9) and abs(roll) <= caps[1] * (1 + 1e-9)
        assert abs(ins) <= caps[2] * (1 + 1e-9)
        assert max(pt / caps[0], abs(roll) / caps[1], abs(ins) / caps[2]) > 0.999  # at a cap
        asked = rec.control.twist
        cos = v_fb @ asked / (np.linalg.norm(v_fb) * np.linalg.norm(asked))
        assert cos > 1 - 1e-9  # direction kept


@pytest.mark.slow
def test_feedforward_moves_the_camera_with_the_reference_in_the_camera_frame():
    """Applied in the camera frame, the feed-forward moves the camera by the reference's world
    motion even when the camera is off the reference (a twist left in the reference frame
    would not)."""
    from lapservo.trajectory import RCMFrame, RCMPose, Trajectory

    T_home = np.eye(4)
    T_home[:3, 3] = [0.0, 0.0, 0.1]
    frame = RCMFrame.from_home(T_home, np.eye(3), np.array([0.0, 0.0, 0.0]))
    traj = Trajectory(frame, "circle", 4.0, RCMPose(0.0, 0.0, 0.0, 0.1), amplitude_m=0.01)
    dt = 1e-3
    for t in (0.3, 1.1, 2.5):
        T_cam = traj.T_world_cam(t) @ se3_exp(np.array([0.004, -0.003, 0.002, 0.1, -0.2, 0.15]))
        v = feedforward_twist(traj, t, dt, T_cam)
        moved = T_cam @ se3_exp(v * dt)
        world_motion = traj.T_world_cam(t + dt) @ se3_inv(traj.T_world_cam(t))
        np.testing.assert_allclose(moved, world_motion @ T_cam, atol=1e-7)


def test_the_reference_pose_is_evaluated_once_per_time_and_is_the_same():
    """The loop's gamma(t) memo: a frame needs gamma at t (twice) and t + dt; each time is
    evaluated once (t + dt is most often the next frame's t), the poses are the plan's own,
    read-only, and the feed-forward is the same bit for bit."""
    obs = Recorder()
    cfg = make_cfg(0.5, "tracker.kind='truth'", plan={"kind": "circle", "duration_s": 4.0})
    loop = ClosedLoop(cfg)
    try:
        traj, calls = loop.traj, []
        plain = type(traj).T_world_cam

        def counted(t):
            calls.append(t)
            return plain(traj, t)

        traj.T_world_cam = counted
        run_closed_loop(cfg, observers=[obs], loop=loop)
        n, dt = len(obs.recs), loop.dt_frame
        # each time once: the frames' t and t + dt (the next frame's t, but for a last bit in
        # about a quarter of the frames); 4 per frame without the memo
        times = {rec.t_s for rec in obs.recs} | {rec.t_s + dt for rec in obs.recs}
        assert n == 15 and sorted(calls) == sorted(times) and len(calls) < 2 * n
        for rec in obs.recs:
            np.testing.assert_array_equal(rec.T_world_ref, plain(traj, rec.t_s))
            assert not rec.T_world_ref.flags.writeable
            ff = feedforward_twist(traj, rec.t_s, loop.dt_frame, rec.T_world_cam)
            memo = feedforward_twist(traj, rec.t_s, loop.dt_frame, rec.T_world_cam, loop.reference.gamma)
            np.testing.assert_array_equal(ff, memo)
    finally:
        loop.close()


@pytest.mark.slow
def test_feedforward_keeps_an_open_loop_camera_on_a_circle_plan():
    obs = Recorder()
    cfg = make_cfg(2.0, "tracker.kind='truth'", "controller.name='open_loop'",
                   plan={"kind": "circle", "duration_s": 4.0, "amplitude_m": 0.005})
    res = run_closed_loop(cfg, observers=[obs])
    # the reference moves ~8 mm in 2 s; the arm stays within 0.5 mm / 0.3 deg of it
    travel = np.linalg.norm(obs.recs[-1].T_world_ref[:3, 3] - obs.recs[0].T_world_ref[:3, 3])
    assert travel > 0.004
    assert max(res.series["pose_deviation_mm"]) < 0.5
    assert max(res.series["pose_deviation_deg"]) < 0.3


class LoggingTracker:
    """Wraps the truth tracker and keeps every result it produced."""

    name = "logging_truth"

    @classmethod
    def from_config(cls, cfg, scene=None, surface_offset_m=0.0, **ctx):
        from lapservo.tracking.oracle import OracleTracker

        t = cls()
        t.inner = OracleTracker(scene.liver_surface_vertices_world, surface_offset_m)
        return t

    def register(self, frame, ids, uv0, mesh_faces=None):
        self.produced = []
        return self.inner.register(frame, ids, uv0, mesh_faces)

    def update(self, frame):
        r = self.inner.update(frame)
        self.produced.append(r)
        return r


@pytest.mark.parametrize("lag", [0, 3])
def test_latency_of_k_frames_uses_exactly_the_track_of_k_frames_earlier(lag):
    obs = Recorder()
    dt = 0.002 * round(1 / 30 / 0.002)
    cfg = make_cfg(0.5, f"controller.latency_s={lag * dt}",
                   plan={"kind": "circle", "duration_s": 4.0})
    with ClosedLoop(cfg, tracker=LoggingTracker) as loop:
        run_closed_loop(cfg, observers=[obs], loop=loop)
        produced = loop.tracker.produced
        assert loop.latency.lag_frames == lag
    for k, rec in enumerate(obs.recs):
        np.testing.assert_array_equal(rec.uv_tracked_px, produced[max(0, k - lag)].uv_px)
    assert not np.array_equal(produced[0].uv_px, produced[5].uv_px)  # the track does move


def test_latency_buffer_unit():
    b = LatencyBuffer(2)
    assert [b.push(i) for i in range(5)] == [0, 0, 0, 1, 2]
    b0 = LatencyBuffer(0)
    assert [b0.push(i) for i in range(3)] == [0, 1, 2]


def test_set_reaches_the_values_the_loop_uses():
    cfg = make_cfg(0.1, "controller.gain=3", "ik.rcm_cost=50", "tracker.klt.win_px=15",
                   "render.width=200", "render.height=150", "physics.timestep_s=0.0025",
                   "tracker.n_vertices=40", "arm.pedestal_height_m=0.32")
    with ClosedLoop(cfg) as loop:
        assert loop.controller.cfg.gain == 3.0
        assert loop.ik.cfg.rcm_cost == 50.0
        assert loop.tracker.config.win_px == 15
        assert (loop.camera.width, loop.camera.height) == (200, 150)
        assert loop.scene.model.opt.timestep == 0.0025
        assert loop.ik.arm_cfg.pedestal_height_m == 0.32
        ep = loop.reset()
        assert len(ep.vertex_ids) <= 40
