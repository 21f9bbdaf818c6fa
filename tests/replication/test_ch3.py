"""Ch. 3 (triangle moments vs lines, 4 DoF, multiple triangles)."""

import numpy as np

from lapservo.kinematic import CH3_TRIANGLE_0, CH3_TRIANGLE_1, rigid_transform
from lapservo.replicate import ch3


def test_one_triangle_moments_and_lines_converge_exactly_without_noise():
    for kind in ("moments", "lines"):
        task = ch3.TriangleTask(CH3_TRIANGLE_0, kind)
        tr = ch3.servo_triangles([task], [None], ch3.thesis_start(), max_iter=150, stop=1e-6)
        assert tr.converged, kind
        assert tr.metrics["err_px"][-1] < 0.05, kind
        assert tr.metrics["err_px"][0] > 400


def test_one_triangle_with_3px_noise_stays_within_noise_level():
    task = ch3.TriangleTask(CH3_TRIANGLE_0, "moments")
    tr = ch3.servo_triangles([task], [None], ch3.thesis_start(), sigma_px=3.0, seed=0,
                             max_iter=120, stop=None)
    steady = tr.metrics["err_px"][-30:]
    assert steady.mean() < 3.0


def test_two_triangles_with_different_motions_stacked_and_averaged_both_settle():
    tasks = [ch3.TriangleTask(P, "moments") for P in (CH3_TRIANGLE_0, CH3_TRIANGLE_1)]
    moved = [rigid_transform(P, ch3._motion(*ch3.MOTIONS[i]))
             for i, P in enumerate((CH3_TRIANGLE_0, CH3_TRIANGLE_1))]
    final = {}
    for fusion in ("stacked", "averaged"):
        tr = ch3.servo_triangles(tasks, moved, ch3.thesis_start(), fusion=fusion, max_iter=600,
                                 stop=ch3.STOP, stop_change=1e-6)
        assert tr.stop_reason == "stalled" and tr.n_iter < 200, fusion  # thesis: ~150
        final[fusion] = tr.metrics["err_px"][-1]
        assert final[fusion] < tr.metrics["err_px"][0]
    # Where we differ from the thesis: the stacked LS solution ends with the smaller error.
    assert final["stacked"] <= final["averaged"]


def test_moment_alpha_error_is_wrapped_modulo_pi():
    e = ch3.moment_error(np.array([1.0, 0.0, 0.0, np.pi / 2 - 0.01]),
                         np.array([1.0, 0.0, 0.0, -np.pi / 2 + 0.01]))
    np.testing.assert_allclose(e[3], -0.02, atol=1e-12)


def test_vertex_order_of_moved_triangles_follows_the_reference():
    task = ch3.TriangleTask(CH3_TRIANGLE_0, "moments")
    assert (task.perm == [0, 2, 1]).all()  # p0 is clockwise in the image as the thesis lists it
    tr = ch3.servo_triangles([task], [CH3_TRIANGLE_0], ch3.thesis_start(), max_iter=150,
                             stop=1e-6)
    assert tr.metrics["err_px"][-1] < 0.05  # same vertices, same order: exact convergence


def test_deformed_triangle_moments_match_but_shape_cannot():
    P_def = CH3_TRIANGLE_0.copy()
    P_def[1, 2] -= 0.5
    task = ch3.TriangleTask(CH3_TRIANGLE_0, "moments")
    tr = ch3.servo_triangles([task], [P_def], ch3.thesis_start(), max_iter=600, stop=ch3.STOP,
                             stop_change=1e-6)
    assert tr.converged
    assert tr.metrics["err_px"][-1] > 100  # 4 moments matched, vertices are not
    assert np.all(np.diff(tr.mean_abs_error) <= 1e-12)


def test_triangle_task_matrices_match_finite_differences():
    """The desired-pose L of moments and of the three edge lines, against finite differences."""
    from lapservo.geometry import se3_exp
    from lapservo.kinematic import project_points

    rng = np.random.default_rng(5)
    P = np.array([[0.3, 0.2, 2.0], [-0.4, 0.1, 2.3], [0.1, -0.5, 1.8]])  # tilted plane
    for kind in ("moments", "lines"):
        task = ch3.TriangleTask(P, kind)
        for _ in range(3):
            v = rng.normal(size=6)
            h = 1e-7
            ep = task.error(project_points(se3_exp(v * h), task.P_ref)[0])
            em = task.error(project_points(se3_exp(-v * h), task.P_ref)[0])
            fd = (ep - em) / (2 * h)
            np.testing.assert_allclose(task.L_star @ v, fd, rtol=1e-5,
                                       atol=1e-6 * np.abs(fd).max(), err_msg=kind)
