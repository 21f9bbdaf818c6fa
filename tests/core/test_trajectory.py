"""Reference paths through the trocar: geometry, feasibility checks, feed-forward twist."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.geometry import integrate_twist, pose_error, so3_exp
from lapservo.trajectory import PlanLimits, RCMFrame, RCMPose, Trajectory


def frame():
    R = so3_exp(np.array([2.5, 0.3, -0.2]))
    R_scope_cv = so3_exp(np.array([-np.radians(30), 0, 0]))
    return RCMFrame(np.array([0.5, 0.0, 0.3]), R, R_scope_cv)


def shaft_distance_to_trocar(fr, T):
    tip = T[:3, 3]
    axis = (T[:3, :3] @ fr.R_scope_cv.T)[:, 2]
    d = fr.trocar_world - tip
    return np.linalg.norm(d - (d @ axis) * axis)


@pytest.mark.parametrize("kind", ["hold", "sweep", "circle"])
def test_every_pose_passes_the_trocar(kind):
    fr = frame()
    tr = Trajectory(fr, kind, 10.0, RCMPose(0, 0, 0.1, 0.07), amplitude_m=0.015)
    for t in np.linspace(0, 10, 41):
        assert shaft_distance_to_trocar(fr, tr.T_world_cam(t)) < 1e-12


def test_sweep_is_a_straight_tip_path_and_circle_has_its_radius():
    fr = frame()
    home = RCMPose(0, 0, 0, 0.07)
    sw = Trajectory(fr, "sweep", 4.0, home, amplitude_m=0.02, direction_deg=30)
    tips = np.array([sw.T_world_cam(t)[:3, 3] for t in np.linspace(0, 4, 81)])
    c = tips - tips[0]
    _, s, _ = np.linalg.svd(c)
    assert s[1] < 1e-12 * s[0] + 1e-12
    assert np.linalg.norm(tips - tips[0], axis=1).max() == pytest.approx(0.02, rel=1e-6)
    np.testing.assert_allclose(tips[-1], tips[0], atol=1e-12)
    ci = Trajectory(fr, "circle", 4.0, home, amplitude_m=0.015)
    tips = np.array([ci.T_world_cam(t)[:3, 3] for t in np.linspace(0, 4, 81)])
    centre = tips[:-1].mean(axis=0)  # 80 evenly spaced samples of one period
    np.testing.assert_allclose(np.linalg.norm(tips[:-1] - centre, axis=1), 0.015, rtol=1e-3)


def test_pose_for_tip_roundtrip():
    fr = frame()
    p = RCMPose(0.2, -0.1, 0.3, 0.09)
    tip = fr.T_world_cam(p)[:3, 3]
    q = fr.pose_for_tip(tip, roll=0.3)
    np.testing.assert_allclose(q.as_array(), p.as_array(), atol=1e-12)


def test_feedforward_twist_integrates_to_the_path():
    fr = frame()
    tr = Trajectory(fr, "circle", 6.0, RCMPose(0, 0, 0, 0.07), amplitude_m=0.01)
    T = tr.T_world_cam(0.0)
    dt = 1e-3
    for k in range(3000):
        T = integrate_twist(T, tr.twist(k * dt + dt / 2, dt=dt / 2), dt)
    dtr, drot = pose_error(T, tr.T_world_cam(3.0))
    assert dtr < 1e-6 and drot < 1e-5


def test_plan_checks_name_the_violated_limit():
    fr = frame()
    fast = Trajectory(fr, "circle", 0.5, RCMPose(0, 0, 0, 0.07), amplitude_m=0.03)
    problems = fast.check(PlanLimits())
    assert any("pan speed" in p or "tilt speed" in p for p in problems)
    deep = Trajectory(fr, "hold", 1.0, RCMPose(0, 0, 0, 0.2))
    assert any("insertion depth" in p and "150" in p for p in deep.check(PlanLimits()))
    ok = Trajectory(fr, "sweep", 10.0, RCMPose(0, 0, 0, 0.07), amplitude_m=0.01)
    assert ok.check(PlanLimits()) == []


def test_waypoints_and_bad_input():
    fr = frame()
    wp = [[0, 0, 0, 0, 70], [2, 5, 0, 0, 80], [4, 5, -5, 10, 80]]
    tr = Trajectory(fr, "waypoints", 4.0, RCMPose(0, 0, 0, 0.07), waypoints=wp)
    np.testing.assert_allclose(tr.pose(2.0).as_array(), [np.radians(5), 0, 0, 0.08])
    np.testing.assert_allclose(
        tr.pose(9.0).as_array(), [np.radians(5), np.radians(-5), np.radians(10), 0.08]
    )
    with pytest.raises(ValueError, match="strictly increasing"):
        Trajectory(
            fr,
            "waypoints",
            4.0,
            RCMPose(0, 0, 0, 0.07),
            waypoints=[[0, 0, 0, 0, 70], [0, 1, 0, 0, 70]],
        )
    with pytest.raises(ValueError, match="not one of"):
        Trajectory(fr, "spiral", 4.0, RCMPose(0, 0, 0, 0.07))


def test_plan_speed_caps_come_from_the_trocar_module():
    from lapservo.trocar import ScopeSpeedCaps

    assert PlanLimits().speed_caps == ScopeSpeedCaps()
    assert PlanLimits(roll_speed_deg_s=10.0).speed_caps.roll_deg_s == 10.0
