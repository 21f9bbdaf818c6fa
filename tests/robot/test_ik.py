"""mink IK through the trocar: Jacobians, realized twists, RCM, caps, limits, real dynamics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from lapservo.geometry import integrate_twist, make_T, pose_error, so3_exp, so3_log
from lapservo.ik import (
    Ellipsoid,
    HalfSpace,
    IKConfig,
    KeepOutLimit,
    RcmTask,
    ScopeIK,
    ScopeSpeedLimit,
    Sphere,
    trocar_twist,
)
from lapservo.scene.arm import (
    SHAFT_BASE_SITE_NAME,
    ArmConfig,
    arm_handles,
    build_arm,
    build_arm_only_model,
    home_qpos,
    home_scope_pose,
)

DT = 1.0 / 30.0
NO_ACCEL_CAP = IKConfig(joint_accel_max_rad_s2=1000.0)


def make_ik(scope_type: str = "30deg", ik_cfg: IKConfig | None = None, **kw) -> ScopeIK:
    cfg = ArmConfig(scope_type=scope_type)
    return ScopeIK(cfg, home_scope_pose(cfg)["trocar_world"], ik_cfg, **kw)


def random_qs(ik: ScopeIK, n: int, seed: int = 0, spread: float = 0.3) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [ik.q_home + rng.uniform(-spread, spread, 6) for _ in range(n)]


def fd_jacobian(f, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(q.size):
        dq = np.zeros_like(q)
        dq[i] = h
        cols.append((f(q + dq) - f(q - dq)) / (2 * h))
    return np.column_stack(cols)


# ------------------------------------------------------------------------------------ Jacobians


@pytest.mark.parametrize("scope_type", ["0deg", "30deg"])
def test_rcm_task_jacobian_matches_finite_differences(scope_type):
    ik = make_ik(scope_type)
    conf = ik.configuration
    # a trocar off the shaft too, so that the error is not zero
    for trocar in (ik.trocar_base, ik.trocar_base + [0.01, -0.02, 0.015]):
        task = RcmTask(trocar, cost=1.0)

        def err(q, task=task):
            conf.update(q)
            return task.compute_error(conf)

        for q in random_qs(ik, 4):
            conf.update(q)
            J = task.compute_jacobian(conf)
            J_fd = fd_jacobian(err, q)
            assert np.abs(J - J_fd).max() < 1e-7 * max(1.0, np.abs(J).max())


def test_rcm_error_is_lateral_distance_to_trocar():
    ik = make_ik()
    conf = ik.configuration
    for q in random_qs(ik, 5, seed=3):
        conf.update(q)
        sid = ik.model.site(SHAFT_BASE_SITE_NAME).id
        p0 = conf.data.site_xpos[sid]
        a = conf.data.site_xmat[sid].reshape(3, 3)[:, 2]
        d = ik.trocar_base - p0
        lateral = np.linalg.norm(d - (d @ a) * a)
        assert np.linalg.norm(ik.rcm_task.compute_error(conf)) == pytest.approx(lateral, rel=1e-9)


def test_scope_rates_and_depth_jacobians_match_finite_differences():
    ik = make_ik()
    conf = ik.configuration
    lim: ScopeSpeedLimit = ik.speed_limit
    sid = ik.model.site(SHAFT_BASE_SITE_NAME).id
    for q0 in random_qs(ik, 3, seed=1):
        conf.update(q0)
        A = lim.rates_jacobian(conf)
        R0 = conf.data.site_xmat[sid].reshape(3, 3).copy()

        def rot(q, R0=R0):  # body rotation vector of the shaft frame relative to q0
            conf.update(q)
            return so3_log(R0.T @ conf.data.site_xmat[sid].reshape(3, 3))

        def depth(q):
            conf.update(q)
            return np.array([ik.depth_limit.depth(conf)])

        np.testing.assert_allclose(A[:3], fd_jacobian(rot, q0), atol=1e-7)
        np.testing.assert_allclose(A[3:], fd_jacobian(depth, q0), atol=1e-7)


def test_keep_out_rows_match_finite_differences():
    ik = make_ik()
    conf = ik.configuration
    R = so3_exp([0.3, -0.2, 0.5])
    regions = [
        Sphere((0.35, 0.1, 0.15), 0.05),
        HalfSpace((0.3, 0.0, 0.1), (0.1, 0.2, 1.0)),
        Ellipsoid((0.36, 0.05, 0.12), (0.11, 0.08, 0.05), tuple(map(tuple, R))),
    ]
    lim = KeepOutLimit(regions, (0.0, 0.02), margin_m=0.0, gain=1.0, escape_speed_m_s=1e9)
    for q0 in random_qs(ik, 3, seed=2):
        conf.update(q0)
        G = lim.compute_qp_inequalities(conf, DT).G

        def dist(q):
            conf.update(q)
            return lim.distances(conf).reshape(-1)

        # row = -d(distance)/dq (point-major, region-minor)
        np.testing.assert_allclose(-G, fd_jacobian(dist, q0), atol=1e-7)


# ------------------------------------------------------------------------- realized twists


def run_kinematic(ik: ScopeIK, twist_fn, n: int, q0=None):
    """Integrate q with the IK output (no dynamics); returns q list and IK results."""
    q = ik.q_home.copy() if q0 is None else q0
    results = []
    for k in range(n):
        res = ik.step(q, twist_fn(q, k), DT)
        results.append(res)
        q = res.q_cmd
    return q, results


MOTIONS = {
    "pan": ((0.25, 0.0, 0.0), 0.0),
    "tilt": ((0.0, -0.25, 0.0), 0.0),
    "roll_optical": ((0.0, 0.0, 0.4), 0.0),
    "insert": ((0.0, 0.0, 0.0), 0.02),
    "retract": ((0.0, 0.0, 0.0), -0.02),
    "pan_tilt_roll": ((0.15, 0.15, -0.2), 0.0),
}


@pytest.mark.parametrize("scope_type", ["0deg", "30deg"])
@pytest.mark.parametrize("motion", sorted(MOTIONS))
def test_feasible_twist_is_realized_with_rcm_held(scope_type, motion):
    """Constant trocar-feasible twist for 20 periods (0.67 s): the camera ends where
    integrating the commanded twist puts it (< 0.5 mm, < 0.3 deg); RCM < 1 mm throughout."""
    ik = make_ik(scope_type, NO_ACCEL_CAP)
    w, ins = MOTIONS[motion]
    twist0 = ik.feasible_twist(ik.q_home, np.array(w), ins)
    T_expected = ik.camera_pose(ik.q_home)
    _, results = run_kinematic(ik, lambda q, k: twist0, 20)
    for _ in results:
        T_expected = integrate_twist(T_expected, twist0, DT)
    dp, dr = pose_error(T_expected, results[-1].T_world_cam)
    moved = pose_error(results[0].T_world_cam_start, T_expected)
    assert moved[0] > 0.005 or moved[1] > 0.05  # it really moved (>= 5 mm or 3 deg)
    assert dp < 5e-4 and math.degrees(dr) < 0.3
    assert max(r.rcm_error_m for r in results) < 1e-3
    for r in results:
        assert np.all(r.q_cmd >= ik.q_lower) and np.all(r.q_cmd <= ik.q_upper)


def test_trocar_twist_keeps_the_trocar_on_the_shaft_for_all_time():
    """The helper's twist, integrated exactly (no IK), keeps the trocar on the shaft axis."""
    pose = home_scope_pose(ArmConfig())
    T, c, a = pose["T_world_cam"], pose["trocar_world"], pose["shaft_axis_world"]
    tw = trocar_twist(T, c, a, [0.3, -0.2, 0.5], 0.0)
    R_cam_shaft = T[:3, :3].T @ a  # shaft axis is fixed in the camera frame
    for t in np.linspace(0.0, 2.0, 9):
        Tt = integrate_twist(T, tw, t)
        a_t = Tt[:3, :3] @ R_cam_shaft
        d = c - Tt[:3, 3]
        assert np.linalg.norm(d - (d @ a_t) * a_t) < 1e-9


def test_infeasible_lateral_twist_is_projected_and_rcm_holds():
    ik = make_ik("0deg", NO_ACCEL_CAP)
    twist = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])  # pure sideways camera translation
    _, results = run_kinematic(ik, lambda q, k: twist, 30)
    assert max(r.rcm_error_m for r in results) < 1e-3
    # the camera still moves the commanded way (the feasible part: tilting about the trocar)
    disp = results[-1].T_world_cam[:3, 3] - results[0].T_world_cam_start[:3, 3]
    x_cam = results[0].T_world_cam_start[:3, 0]
    assert disp @ x_cam > 0.005


# ------------------------------------------------------------------------------ caps, limits


def test_scope_speed_caps_hold():
    ik = make_ik()
    cfg = ik.cfg
    sid = ik.model.site(SHAFT_BASE_SITE_NAME).id
    fast = [
        ((2.0, 0.0, 0.0), 0.0),
        ((0.0, 2.0, 0.0), 0.0),
        ((0.0, 0.0, 3.0), 0.0),
        ((0.0, 0.0, 0.0), 0.3),
        ((1.0, -1.0, 2.0), -0.2),
    ]
    for w, ins in fast:
        ik.reset()
        q = ik.q_home.copy()
        for _ in range(15):
            res = ik.step(q, ik.feasible_twist(q, np.array(w), ins), DT)
            # independent check from the poses at both ends of the period
            ik.configuration.update(res.q_start)
            R0 = ik.configuration.data.site_xmat[sid].reshape(3, 3).copy()
            ik.configuration.update(res.q_cmd)
            R1 = ik.configuration.data.site_xmat[sid].reshape(3, 3).copy()
            w_b = so3_log(R0.T @ R1) / DT
            speed_ins = (ik.insertion_depth(res.q_cmd) - ik.insertion_depth(res.q_start)) / DT
            tol = 1.0 + 1e-6
            assert np.abs(w_b[:2]).max() <= math.radians(cfg.pan_tilt_speed_max_deg_s) * tol
            assert abs(w_b[2]) <= math.radians(cfg.roll_speed_max_deg_s) * tol
            assert abs(speed_ins) <= cfg.insertion_speed_max_m_s * tol
            assert res.rcm_error_m < 1e-3
            assert np.all(np.abs(res.qd_cmd) <= ik.arm_cfg.joint_speed_max() * tol)
            q = res.q_cmd
        # and the caps were actually reached (a test that cannot fail is no test)
        assert np.abs(res.scope_rates).max() > 0.9 * min(
            math.radians(cfg.pan_tilt_speed_max_deg_s), cfg.insertion_speed_max_m_s
        )


def test_insertion_depth_range_holds():
    ik = make_ik()
    lo, hi = ik.cfg.insertion_range_m
    for ins, bound in ((0.035, hi), (-0.035, lo)):
        ik.reset()
        q = ik.q_home.copy()
        depths = []
        for _ in range(150):  # 5 s at the insertion cap covers the whole range
            res = ik.step(q, ik.feasible_twist(q, np.zeros(3), ins), DT)
            q = res.q_cmd
            depths.append(res.insertion_depth_m)
            assert res.rcm_error_m < 1e-3
        depths = np.array(depths)
        assert depths.max() <= hi + 1e-4 and depths.min() >= lo - 1e-4
        assert abs(depths[-1] - bound) < 2e-3  # it got there and stopped


def test_joint_range_override_holds_and_rcm_survives():
    base = make_ik()
    q1 = base.q_home[0]
    ik = make_ik(ik_cfg=IKConfig(joint_range_override={"joint_1": (q1 - 0.02, q1 + 0.02)}))
    free_q, _ = run_kinematic(base, lambda q, k: base.feasible_twist(q, [0.3, 0.0, 0.0]), 30)
    assert abs(free_q[0] - q1) > 0.03  # this motion does move joint 1 past the override
    _, results = run_kinematic(ik, lambda q, k: ik.feasible_twist(q, [0.3, 0.0, 0.0]), 30)
    for r in results:
        assert q1 - 0.02 - 1e-6 <= r.q_cmd[0] <= q1 + 0.02 + 1e-6
        assert r.rcm_error_m < 1e-3


@pytest.mark.parametrize("kind", ["plane", "sphere", "ellipsoid"])
def test_keep_out_region_stops_the_tip(kind):
    pose = home_scope_pose(ArmConfig())
    tip, a = pose["tip_world"], pose["shaft_axis_world"]
    if kind == "plane":
        region = HalfSpace(tuple(tip + 0.02 * a), tuple(-a))  # 20 mm ahead of the tip
    elif kind == "sphere":
        region = Sphere(tuple(tip + 0.05 * a), 0.03)
    else:  # a flat liver-like ellipsoid whose top is 25 mm ahead of the tip
        region = Ellipsoid(tuple(tip + 0.055 * a), (0.1, 0.07, 0.03),
                           tuple(map(tuple, home_scope_pose(ArmConfig())["T_world_cam"][:3, :3])))
    margin = IKConfig().keep_out_margin_m
    for with_limit in (True, False):
        ik = make_ik(keep_out=[region] if with_limit else [])
        q = ik.q_home.copy()
        dmin = np.inf
        for _ in range(60):  # insert at 35 mm/s for 2 s: would go 70 mm deeper
            res = ik.step(q, ik.feasible_twist(q, np.zeros(3), 0.035), DT)
            q = res.q_cmd
            dmin = min(dmin, region.signed_distance(ik.scope_geometry(q)["tip"])[0])
            assert res.rcm_error_m < 1e-3
        if with_limit:
            assert dmin >= margin - 5e-4
        else:
            assert dmin < 0.0  # without the limit the tip does enter


def test_enclosing_ellipsoid_contains_the_points_and_is_tight():
    rng = np.random.default_rng(4)
    R = so3_exp([0.4, 0.1, -0.7])
    P = (rng.normal(size=(500, 3)) * [0.08, 0.05, 0.03]) @ R.T + [0.3, 0.1, 0.1]
    ell = Ellipsoid.enclosing(P)
    d = np.array([ell.signed_distance(p)[0] for p in P])
    assert d.max() <= 1e-9 and d.max() > -1e-6  # all inside, one on the surface
    # the conservative distance never exceeds the true one: a point 20 mm out along the
    # longest axis reads less than 20 mm
    axis = np.asarray(ell.R)[:, int(np.argmax(ell.radii))]
    p_out = np.asarray(ell.center) + (max(ell.radii) + 0.02) * axis
    assert 0.0 < ell.signed_distance(p_out)[0] <= 0.02 + 1e-12
    grown = Ellipsoid.enclosing(P, pad_m=0.01)
    assert np.allclose(np.asarray(grown.radii) - np.asarray(ell.radii), 0.01)


def test_keep_out_regions_can_be_replaced_per_frame():
    ik = make_ik()
    tip, a = ik.scope_geometry(ik.q_home)["tip"], ik.scope_geometry(ik.q_home)["shaft_axis"]
    ik.set_keep_out([HalfSpace(tuple(tip + 0.015 * a), tuple(-a))])
    q = ik.q_home.copy()
    for _ in range(30):
        q = ik.step(q, ik.feasible_twist(q, np.zeros(3), 0.035), DT).q_cmd
    d_plane = ik.insertion_depth(q) - ik.insertion_depth(ik.q_home)
    assert d_plane < 0.015 - ik.cfg.keep_out_margin_m + 5e-4
    ik.set_keep_out([])  # removed: insertion continues
    for _ in range(10):
        q = ik.step(q, ik.feasible_twist(q, np.zeros(3), 0.035), DT).q_cmd
    assert ik.insertion_depth(q) - ik.insertion_depth(ik.q_home) > d_plane + 0.005


def test_acceleration_cap_smooths_a_step_command():
    ik = make_ik()
    a_max = ik.cfg.joint_accel_max_rad_s2
    twist_fn = lambda q, k: ik.feasible_twist(q, [0.0, 0.3, 0.0])  # noqa: E731
    _, results = run_kinematic(ik, twist_fn, 20)
    prev = np.zeros(6)
    for r in results:
        assert np.abs(r.qd_cmd - prev).max() <= a_max * DT * (1 + 1e-6)
        prev = r.qd_cmd
    # after the ramp the commanded twist is realized
    tw = results[-1].twist_cam_realized
    expect = ik.feasible_twist(results[-1].q_start, [0.0, 0.3, 0.0])
    np.testing.assert_allclose(tw, expect, atol=0.03 * np.abs(expect).max())


def test_a_new_run_restarts_the_acceleration_ramp_from_rest():
    """A plan check (or an earlier run) leaves the IK moving; restarting at home must not
    inherit that speed."""
    ik = make_ik()
    a_max = ik.cfg.joint_accel_max_rad_s2
    q_end, results = run_kinematic(ik, lambda q, k: ik.feasible_twist(q, [0.3, 0.0, 0.0]), 30)
    assert np.abs(results[-1].qd_cmd).max() > 3 * a_max * DT
    res = ik.step(ik.q_home, ik.feasible_twist(ik.q_home, [-0.3, 0.0, 0.0]), DT)
    assert np.abs(res.qd_cmd).max() <= a_max * DT * (1 + 1e-6)
    # a continuation (measured q close to the last command) keeps the ramp
    res2 = ik.step(res.q_cmd + 1e-3, ik.feasible_twist(res.q_cmd, [-0.3, 0.0, 0.0]), DT)
    assert np.abs(res2.qd_cmd - res.qd_cmd).max() <= a_max * DT * (1 + 1e-6)
    assert np.abs(res2.qd_cmd).max() > a_max * DT * 1.5


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ((np.zeros(5), np.zeros(6), DT), "q must be 6"),
        ((None, np.array([0, 0, np.nan, 0, 0, 0]), DT), "twist_cam"),
        ((None, np.zeros(6), 0.0), "dt must be"),
    ],
)
def test_bad_step_input_is_a_clear_error(args, needle):
    ik = make_ik()
    q, tw, dt = args
    with pytest.raises(ValueError, match=needle):
        ik.step(ik.q_home if q is None else q, tw, dt)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"pan_tilt_speed_max_deg_s": -1.0}, "pan_tilt_speed_max_deg_s"),
        ({"insertion_range_m": (0.2, 0.1)}, "insertion_range_m"),
        ({"joint_range_override": {"joint_9": (0, 1)}}, "joint_range_override"),
        ({"solver": "nope"}, "solver"),
    ],
)
def test_bad_ik_config_names_the_key(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        IKConfig(**kwargs)


def test_converge_to_trocar_fixes_an_offset_trocar():
    cfg = ArmConfig()
    pose = home_scope_pose(cfg)
    c = pose["trocar_world"] + np.array([0.004, -0.003, 0.0])
    ik = ScopeIK(cfg, c)
    assert ik.rcm_error(ik.q_home) > 3e-3
    q = ik.converge_to_trocar(ik.q_home)
    assert ik.rcm_error(q) < 1e-5


# --------------------------------------------------------------------------- real dynamics


def survey_twist(ik: ScopeIK, q: np.ndarray, t: float, amp_deg: float = 15.0) -> np.ndarray:
    """Circular survey about the trocar with a slow roll and in/out breathing of the depth."""
    w = math.radians(amp_deg) * np.array(
        [math.sin(2 * math.pi * 0.25 * t), math.cos(2 * math.pi * 0.25 * t), 0.3]
    )
    return ik.feasible_twist(q, w, 0.01 * math.cos(t))


@pytest.mark.parametrize(("scope_type", "timestep_s"), [("30deg", 0.001), ("0deg", 0.002)])
def test_simulated_arm_tracks_ik_with_rcm_under_1mm(scope_type, timestep_s):
    """MuJoCo simulation of the arm-only model driven by the position + velocity actuators from
    the IK at 30 Hz (measured q fed back): RCM < 1 mm at every physics step over 4 s, joints
    inside their ranges, camera within 1 mm / 0.5 deg of the IK's prediction."""
    cfg = ArmConfig(scope_type=scope_type)
    ik = ScopeIK(cfg, home_scope_pose(cfg)["trocar_world"])
    model = build_arm_only_model(cfg, timestep_s=timestep_s)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    h = arm_handles(model)
    n_sub = round(DT / timestep_s)
    rcm, pose_dev = [], []
    T_start = h.T_world_cam(data)
    T_open_loop = T_start.copy()  # where the commanded twists, integrated, lead
    for k in range(120):
        q = h.q(data)
        twist = survey_twist(ik, q, k * DT) * min(1.0, k / 15)  # 0.5 s ramp: within the
        T_open_loop = integrate_twist(T_open_loop, twist, DT)  # acceleration cap
        res = ik.step(q, twist, DT)
        for i in range(n_sub):
            h.set_command(data, res.q_target_at((i + 1) * timestep_s), res.qd_cmd)
            assert np.array_equal(res.q_targets_at(np.arange(1, n_sub + 1) * timestep_s)[i],
                                  res.q_target_at((i + 1) * timestep_s))  # the loop's form
            mujoco.mj_step(model, data)
            rcm.append(ik.rcm_error(h.q(data)))
            assert np.all(h.q(data) > ik.q_lower) and np.all(h.q(data) < ik.q_upper)
        dp, dr = pose_error(h.T_world_cam(data), res.T_world_cam)
        pose_dev.append((dp, dr))
    assert np.isfinite(data.qpos).all()
    assert max(rcm) < 1e-3
    pose_dev = np.array(pose_dev)
    assert pose_dev[:, 0].max() < 1e-3 and np.degrees(pose_dev[:, 1].max()) < 0.5
    # the survey really moved the camera, and neither the arm's tracking lag nor the IK's
    # linearization added up over the 120 periods: the camera ends where the integrated
    # commands say (1.1 mm / 0.46 deg off when the IK aimed from the measured pose)
    moved_m, moved_rad = pose_error(T_start, T_open_loop)
    assert moved_m > 0.005 and np.degrees(moved_rad) > 5.0
    dp, dr = pose_error(h.T_world_cam(data), T_open_loop)
    assert dp < 5e-4 and np.degrees(dr) < 0.1


def test_joint_mapping_drives_a_scene_model():
    """IK output mapped by name into a scene-like model (other dofs first, arm attached at an
    offset): the scene camera lands where the IK says, in world coordinates."""
    cfg = ArmConfig()
    T_world_base = make_T(so3_exp([0.0, 0.0, 0.3]), [0.2, -0.1, 0.05])
    world = mjcf.RootElement(model="scene")
    body = world.worldbody.add("body", name="box", pos=[1.5, 0.0, 0.2])
    body.add("freejoint")
    body.add("geom", type="box", size=[0.05, 0.05, 0.05])
    mount = world.worldbody.add(
        "site", name="mount", pos=T_world_base[:3, 3], quat=[math.cos(0.15), 0, 0, math.sin(0.15)]
    )
    mount.attach(build_arm(cfg, keyframe=False))
    model = mujoco.MjModel.from_xml_string(world.to_xml_string(), assets=world.get_assets())
    model.opt.timestep = 0.001
    data = mujoco.MjData(model)
    h = arm_handles(model)
    h.set_q(data, home_qpos(cfg))
    mujoco.mj_forward(model, data)
    pose = home_scope_pose(cfg, T_world_base)
    ik = ScopeIK(cfg, pose["trocar_world"], T_world_base=T_world_base)
    np.testing.assert_allclose(ik.camera_pose(h.q(data)), h.T_world_cam(data), atol=1e-9)
    for k in range(30):
        q = h.q(data)
        res = ik.step(q, survey_twist(ik, q, k * DT), DT)
        for i in range(33):
            h.set_command(data, res.q_target_at((i + 1) * 0.001), res.qd_cmd)
            mujoco.mj_step(model, data)
    dp, _ = pose_error(h.T_world_cam(data), res.T_world_cam)
    assert dp < 1e-3
    assert ik.rcm_error(h.q(data)) < 1e-3


def test_starting_outside_the_insertion_range_recovers_within_the_caps():
    """Home is 70 mm deep; a range of 80-150 mm must pull it in at <= the insertion cap."""
    ik = make_ik(ik_cfg=IKConfig(insertion_range_m=(0.08, 0.15)))
    q = ik.q_home.copy()
    for _ in range(30):
        res = ik.step(q, np.zeros(6), DT)
        assert abs(res.scope_rates[3]) <= ik.cfg.insertion_speed_max_m_s * (1 + 1e-6)
        assert res.rcm_error_m < 1e-3
        q = res.q_cmd
    assert ik.insertion_depth(q) >= 0.08 - 1e-4


def test_diagnose_names_the_violated_limits():
    ik = make_ik(ik_cfg=IKConfig(insertion_range_m=(0.08, 0.15)))
    assert "insertion depth 70.0 mm" in ik.diagnose(ik.q_home)
    assert "joint_" not in ik.diagnose(ik.q_home)
    q = ik.q_home.copy()
    q[1] = 0.5  # joint_2 below its range
    assert "joint_2 = 0.500 rad" in ik.diagnose(q)
