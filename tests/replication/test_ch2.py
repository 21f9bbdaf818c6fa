"""Ch. 2 (four lines, three L choices): what the thesis claims and where we differ."""

import numpy as np
import pytest

from lapservo.kinematic import CH2_PLANE_M, ch2_lines_m
from lapservo.replicate import ch2
from lapservo.replicate._common import pose_offset


@pytest.mark.parametrize("mode", ch2.MODES)
def test_line_servo_converges_from_5_deg_for_every_L_choice(mode):
    lines = ch2_lines_m()
    tr = ch2.servo_lines(ch2._rot_z(5.0), lines, lines, mode, ch2.GAIN, 3000, CH2_PLANE_M,
                         CH2_PLANE_M)
    assert tr.converged and tr.n_iter < 2000  # thesis: slow, ~2000 iterations at lambda 0.001
    t_err, r_err = pose_offset(np.eye(4), tr.poses[-1])
    assert t_err < 1e-9 and r_err < 1.2  # the thesis's 0.01 stop leaves ~1.1 deg


def test_gain_limit_is_the_discrete_time_bound_2():
    lines = ch2_lines_m()
    ok = ch2.servo_lines(ch2._rot_z(5.0), lines, lines, "mean", 1.9, 400, CH2_PLANE_M, CH2_PLANE_M)
    bad = ch2.servo_lines(ch2._rot_z(5.0), lines, lines, "mean", 2.1, 400, CH2_PLANE_M,
                          CH2_PLANE_M)
    assert ok.converged and not bad.converged


def test_large_rotation_about_optical_axis_still_converges():
    """The thesis says convergence fails past 10 deg; about the optical axis it does not."""
    lines = ch2_lines_m()
    tr = ch2.servo_lines(ch2._rot_z(90.0), lines, lines, "current", 0.1, 600, CH2_PLANE_M,
                         CH2_PLANE_M, stop=1e-5)
    assert tr.converged
    assert pose_offset(np.eye(4), tr.poses[-1])[1] < 0.01


def test_nonrigid_polygon_reduces_but_cannot_cancel_the_error():
    P0, P1 = ch2.nonrigid_polygon()
    assert 1000 * np.linalg.norm(P1 - P0, axis=1).max() == pytest.approx(256, abs=10)
    lines0, lines1 = ch2._poly_lines(P0), ch2._poly_lines(P1)
    tr = ch2.servo_lines(ch2._rot_z(5.0), lines0, lines1, "current", 0.01, 1500, None, None,
                         stop=ch2.STOP, stop_change=1e-9)
    e = tr.mean_abs_error
    assert e[-1] < 0.5 * e[0]
    assert e[-1] > ch2.STOP  # a rigid camera cannot undo the shear


def _random_pose(rng, scale_t=0.002, scale_r=0.05):
    from lapservo.geometry import se3_exp

    return se3_exp(np.concatenate([rng.normal(0, scale_t, 3), rng.normal(0, scale_r, 3)]))


def test_line_state_matches_finite_differences_with_either_plane():
    """L of the four lines (object plane moved into the camera frame, or a plane built from each
    line alone) predicts the feature change of a small camera twist."""
    from lapservo.features import line_error
    from lapservo.geometry import se3_exp

    rng = np.random.default_rng(3)
    lines = ch2_lines_m()
    for _ in range(5):
        T = _random_pose(rng)
        s0, L_obj = ch2.line_state(T, lines, CH2_PLANE_M)
        _, L_own = ch2.line_state(T, lines, None)
        np.testing.assert_allclose(L_own, L_obj, rtol=1e-9, atol=1e-9)
        v = rng.normal(size=6)
        h = 1e-7
        sp, _ = ch2.line_state(T @ se3_exp(v * h), lines, CH2_PLANE_M)
        sm, _ = ch2.line_state(T @ se3_exp(-v * h), lines, CH2_PLANE_M)
        fd = line_error(sp, sm) / (2 * h)
        np.testing.assert_allclose(L_obj @ v, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_backward_basin_mean_beats_current_at_300mm():
    """Thesis: fails beyond 300 mm. Ours: L = current fails 300 mm back, L = mean converges."""
    lines = ch2_lines_m()
    T0 = ch2._rot_z(5.0)
    T0[2, 3] = -0.3
    res = {}
    for mode in ("current", "mean"):
        tr = ch2.servo_lines(T0, lines, lines, mode, 0.1, 600, CH2_PLANE_M, CH2_PLANE_M,
                             stop=1e-5)
        res[mode] = tr.converged and pose_offset(np.eye(4), tr.poses[-1])[0] < 1e-4
    assert res == {"current": False, "mean": True}
