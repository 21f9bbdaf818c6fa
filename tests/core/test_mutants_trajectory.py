"""Behaviour of lapservo.trajectory that its mutants changed unseen (docs/reliability.md,
"Mutation testing"): the rotations' sense, the pose for a tip straight across the frame, the
presets' shape (start, direction, roll, hold after the end), the waypoints' segments and
smoothstep, the twist's difference, and every refusal and message of ``check`` at its bound."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.geometry import se3_inv, se3_log, so3_exp
from lapservo.trajectory import PlanLimits, RCMFrame, RCMPose, Trajectory

R_FRAME = so3_exp(np.array([2.5, 0.3, -0.2]))
R_CV = so3_exp(np.array([-np.radians(30), 0, 0]))
TROCAR = np.array([0.5, 0.0, 0.3])


def frame(R=R_FRAME):
    return RCMFrame(TROCAR, R, R_CV)


def tip(tr, t):
    return tr.T_world_cam(t)[:3, 3]


def wp_plan(rows, duration=None):
    rows = np.asarray(rows, float)
    return Trajectory(frame(), "waypoints", duration or float(rows[-1, 0]), RCMPose(0, 0, 0, 0.07),
                      waypoints=rows)


# ---------------------------------------------------------------- the pivot's geometry

def test_roll_turns_the_camera_about_the_shaft_counter_clockwise():
    fr = RCMFrame(TROCAR, np.eye(3), np.eye(3))
    a = 0.3
    R = fr.R_world_scope(RCMPose(0, 0, a, 0.07))
    np.testing.assert_allclose(R @ [1, 0, 0], [np.cos(a), np.sin(a), 0], atol=1e-15)
    np.testing.assert_allclose(R @ [0, 1, 0], [-np.sin(a), np.cos(a), 0], atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)  # a rotation


def test_the_frame_keeps_float_arrays_of_integer_input():
    T = np.eye(4)
    fr = RCMFrame.from_home(T, np.eye(3, dtype=int), np.array([1, 0, 0]))
    assert fr.trocar_world.dtype == np.float64 and fr.R_scope_cv.dtype == np.float64


def test_the_pose_for_a_tip_has_no_roll_unless_asked():
    fr = frame()
    p = fr.pose_for_tip(TROCAR + 0.05 * R_FRAME[:, 2])
    assert p.roll == 0.0 and abs(p.depth_m - 0.05) < 1e-15
    assert fr.pose_for_tip(TROCAR + 0.05 * R_FRAME[:, 2], roll=0.4).roll == 0.4
    with pytest.raises(ValueError, match="^tip position coincides with the trocar point$"):
        fr.pose_for_tip(TROCAR)


@pytest.mark.parametrize(("w", "sign"), [([-0.28, 1.29, 1.01], 1.0), ([0.0, 0.45, 0.47], -1.0)])
def test_a_tip_straight_across_the_frame_gets_a_finite_tilt(w, sign):
    """The shaft along the trocar frame's +-y: rounding puts |u_y| at 1 + 2e-16, which arcsin
    takes only once clipped to [-1, 1]."""
    R = so3_exp(np.array(w))
    tip_world = TROCAR + sign * 0.05 * R[:, 1]
    d = tip_world - TROCAR
    assert abs((R.T @ (d / np.linalg.norm(d)))[1]) > 1.0  # the rounding this is about
    p = RCMFrame(TROCAR, R, R_CV).pose_for_tip(tip_world)
    assert p.tilt == -sign * np.pi / 2


# ---------------------------------------------------------------- the presets

def test_a_sweep_starts_at_home_goes_out_along_its_direction_and_holds_after():
    fr = frame()
    home = RCMPose(0, 0, 0.25, 0.07)
    sw = Trajectory(fr, "sweep", 4.0, home, amplitude_m=0.02, direction_deg=0.0)
    h = tip(sw, 0.0)
    np.testing.assert_allclose(h, fr.T_world_cam(home)[:3, 3], atol=1e-15)
    np.testing.assert_allclose(tip(sw, 2.0), h + 0.02 * R_FRAME[:, 0], atol=1e-12)  # out: +x
    np.testing.assert_allclose(tip(sw, 4.0), h, atol=1e-12)  # and back
    np.testing.assert_allclose(tip(sw, 6.0), tip(sw, 4.0), atol=0)  # held after the end
    assert all(sw.pose(t).roll == 0.25 for t in (0.5, 2.0, 3.0))  # the home roll kept


def test_a_circle_runs_counter_clockwise_from_home_in_its_plane():
    fr = frame()
    home = RCMPose(0, 0, -0.2, 0.07)
    A = 0.015
    c = Trajectory(fr, "circle", 8.0, home, amplitude_m=A, direction_deg=30.0)
    h = tip(c, 0.0)
    a = np.radians(30.0)
    e1 = R_FRAME @ [np.cos(a), np.sin(a), 0]
    e2 = R_FRAME @ [-np.sin(a), np.cos(a), 0]
    np.testing.assert_allclose(tip(c, 2.0), h + A * (e1 + e2), atol=1e-12)  # a quarter
    np.testing.assert_allclose(tip(c, 4.0), h + 2 * A * e1, atol=1e-12)  # the far side
    centre = h + A * e1
    for t in np.linspace(0, 8, 17):
        assert abs(np.linalg.norm(tip(c, t) - centre) - A) < 1e-12  # its radius
    assert c.pose(3.0).roll == -0.2
    np.testing.assert_allclose(tip(c, 9.0), h, atol=1e-12)  # held at home after the end


# ---------------------------------------------------------------- waypoints

def test_waypoints_interpolate_each_segment_with_a_smoothstep():
    rows = [[0.0, 20.0, 0.0, 0.0, 70.0], [0.4, 0.0, 10.0, 0.0, 80.0],
            [1.0, -10.0, -5.0, 30.0, 60.0]]
    tr = wp_plan(rows)
    r = np.array(rows)
    q = lambda row: np.r_[np.radians(row[1:4]), row[4] / 1e3]  # noqa: E731
    for k in range(2):  # midpoints: u = 0.5, the smoothstep's 0.5 too
        t = 0.5 * (r[k, 0] + r[k + 1, 0])
        np.testing.assert_allclose(tr.pose(t).as_array(), 0.5 * (q(r[k]) + q(r[k + 1])),
                                   atol=1e-15)
    # a quarter into the second segment: smoothstep(0.25) = 0.15625
    t = 0.4 + 0.25 * 0.6
    np.testing.assert_allclose(tr.pose(t).as_array(),
                               q(r[1]) + 0.15625 * (q(r[2]) - q(r[1])), atol=1e-15)
    np.testing.assert_allclose(tr.pose(0.1).as_array(),  # early in the first segment
                               q(r[0]) + (0.25**2 * 2.5) * (q(r[1]) - q(r[0])), atol=1e-15)
    for k, t in enumerate(r[:, 0]):  # at the waypoints, and held outside them
        np.testing.assert_allclose(tr.pose(t).as_array(), q(r[k]), atol=1e-15)
    np.testing.assert_allclose(tr.pose(-1.0).as_array(), q(r[0]), atol=0)
    np.testing.assert_allclose(tr.pose(5.0).as_array(), q(r[-1]), atol=0)


def test_waypoints_are_refused_with_their_shape_or_order():
    ok = [[0.0, 0, 0, 0, 70], [0.5, 0, 0, 0, 70], [0.9, 0, 0, 0, 70]]  # steps under a second
    wp_plan(ok)
    for bad in ([[0, 0, 0, 0], [1, 0, 0, 0], [2, 0, 0, 0]], [[0, 0, 0, 0, 70]],
                [0, 0, 0, 0, 70]):
        with pytest.raises(ValueError, match=r"^waypoints need >= 2 rows of \(t_s, pan_deg, "
                           r"tilt_deg, roll_deg, depth_mm\), got shape"):
            wp_plan(bad, duration=1.0)
    with pytest.raises(ValueError, match="^waypoint times must be strictly increasing$"):
        wp_plan([[0, 0, 0, 0, 70], [0, 0, 0, 0, 70]], duration=1.0)
    with pytest.raises(ValueError, match=r"^trajectory duration_s must be > 0, got 0"):
        Trajectory(frame(), "hold", 0.0, RCMPose(0, 0, 0, 0.07))


def test_the_twist_is_the_poses_derivative():
    tr = Trajectory(frame(), "circle", 4.0, RCMPose(0, 0, 0, 0.07), amplitude_m=0.02)
    for t in (0.7, 1.9, 3.1):
        h = 1e-6
        want = se3_log(se3_inv(tr.T_world_cam(t)) @ tr.T_world_cam(t + h)) / h
        np.testing.assert_allclose(tr.twist(t), want, rtol=1e-4, atol=1e-7)


# ---------------------------------------------------------------- check()

def test_check_names_each_angle_beyond_its_range():
    assert wp_plan([[0, 0, 0, 0, 70], [40, 40, 0, 0, 70]]).check(PlanLimits()) == []  # at it
    pan = wp_plan([[0, 0, 0, 0, 70], [40, 45, 0, 0, 70]]).check(PlanLimits())
    assert pan == ["pan reaches 45.0 deg, allowed +-40.0 deg"]
    tilt = wp_plan([[0, 0, 0, 0, 70], [40, 0, -45, 0, 70]]).check(PlanLimits())
    assert tilt == ["tilt reaches 45.0 deg, allowed +-40.0 deg"]


def test_check_names_the_depth_beyond_its_range_at_the_last_instant_too():
    lim = PlanLimits(insertion_speed_m_s=1.0)  # only the depth's range here
    assert wp_plan([[0, 0, 0, 0, 10], [1, 0, 0, 0, 150]]).check(lim) == []  # both bounds
    assert wp_plan([[0, 0, 0, 0, 5], [1, 0, 0, 0, 100]]).check(lim) == [
        "insertion depth spans [5.0, 100.0] mm, allowed [10, 150] mm"]
    # only the end's sample is beyond (the one before is at 149.94 mm)
    assert wp_plan([[0, 0, 0, 0, 100], [1, 0, 0, 0, 150.001]]).check(lim) == [
        "insertion depth spans [100.0, 150.0] mm, allowed [10, 150] mm"]


@pytest.mark.parametrize(("col", "delta", "name", "unit"), [
    (1, 10.0, "pan", "deg/s"), (2, 10.0, "tilt", "deg/s"), (3, 20.0, "roll", "deg/s"),
    (4, 25.0, "insertion", "mm/s")])
def test_check_names_each_speed_beyond_its_cap(col, delta, name, unit):
    """A smoothstep over 0.5 s peaks at 1.5x its mean speed: above each cap alone."""
    row0, row1 = [0.0, 0, 0, 0, 70], [0.5, 0, 0, 0, 70]
    row1[col] += delta
    probs = wp_plan([row0, row1]).check(PlanLimits())
    peak = np.max(np.abs(np.diff([wp_plan([row0, row1]).pose(t).as_array()[col - 1]
                                  for t in np.arange(0, 0.51, 0.02)]))) / 0.02
    shown = np.degrees(peak) if unit == "deg/s" else peak * 1e3
    cap = {"pan": 20.0, "tilt": 20.0, "roll": 30.0, "insertion": 35.0}[name]
    assert probs == [f"{name} speed reaches {shown:.1f} {unit}, cap {cap:.1f} {unit}"]
    assert shown > 1.4 * cap  # well beyond: 1.5x the mean speed 2 delta / s


def test_check_allows_a_speed_just_under_its_cap():
    rows = [[0.0, 0, 0, 0, 70], [0.5, 0, 0, 0, 80]]
    q = np.array([wp_plan(rows).pose(t).depth_m for t in np.arange(0, 0.51, 0.02)])
    peak = np.abs(np.diff(q)).max() / 0.02
    assert wp_plan(rows).check(PlanLimits(insertion_speed_m_s=peak * 1.00005)) == []
    assert wp_plan(rows).check(PlanLimits(insertion_speed_m_s=peak * 0.9998)) != []


def test_check_prints_metres_as_millimetres():
    """Limits whose millimetres sit just under a rounding step: a factor of 1.001 would show."""
    lim = PlanLimits(depth_min_m=0.60045, depth_max_m=0.90045, insertion_speed_m_s=5.0)
    assert wp_plan([[0, 0, 0, 0, 70], [1, 0, 0, 0, 70]]).check(lim) == [
        "insertion depth spans [70.0, 70.0] mm, allowed [600, 900] mm"]
    lim = PlanLimits(depth_max_m=1.0, insertion_speed_m_s=0.90045)
    assert wp_plan([[0, 0, 0, 0, 70], [0.5, 0, 0, 0, 570]]).check(lim) == [
        "insertion speed reaches 1499.2 mm/s, cap 900.4 mm/s"]  # 900.45 in binary: 900.4
