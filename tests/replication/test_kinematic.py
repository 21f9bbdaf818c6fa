"""Free camera, deformations, noise and the servo loop of lapservo.kinematic."""

import numpy as np
import pytest

from lapservo.geometry import look_at, se3_exp
from lapservo.kinematic import (
    FreeCamera,
    add_pixel_noise,
    gaussian_bump_z,
    nearest_vertices,
    project_points,
    region_displacement,
    run_servo,
    thesis_grid,
)


def test_free_camera_integrates_body_twist_with_se3_exp():
    cam = FreeCamera(np.eye(4))
    v = np.array([0.1, -0.2, 0.3, 0.05, -0.02, 0.4])
    cam.step(v, 0.5)
    cam.step(v, 0.5)
    np.testing.assert_allclose(cam.T_world_cam, se3_exp(v), atol=1e-12)
    assert cam.positions_m.shape == (3, 3)


def test_project_points_matches_pinhole_and_rejects_points_behind():
    T = look_at(np.array([0.0, 0.0, 2.0]), np.zeros(3), up=np.array([0.0, 1.0, 0.0]))
    xy, Z = project_points(T, np.array([[0.2, 0.0, 0.0], [0.0, 0.4, 0.0]]))
    np.testing.assert_allclose(Z, [2.0, 2.0])
    np.testing.assert_allclose(xy, [[0.1, 0.0], [0.0, -0.2]], atol=1e-12)  # image y is down
    with pytest.raises(ValueError, match="behind the camera"):
        project_points(T, np.array([[0.0, 0.0, 3.0]]))


def test_grid_bump_matches_thesis_sizes():
    V, F = thesis_grid()
    assert V.shape == (121, 3) and F.shape == (200, 3)
    assert np.ptp(V[:, 0]) == pytest.approx(1.0)
    Vb = gaussian_bump_z(V, 0.5, 0.2)
    assert Vb[:, 2].max() == pytest.approx(0.5)
    np.testing.assert_array_equal(Vb[:, :2], V[:, :2])


def test_region_displacement_pins_and_profiles():
    rng = np.random.default_rng(0)
    V = rng.uniform(-0.1, 0.1, size=(400, 3))
    moving = nearest_vertices(V, np.zeros(3), 50)
    pinned = nearest_vertices(V, np.array([0.1, 0.1, 0.1]), 30)
    d = np.array([0.0, 0.0, 0.006])
    Vu, fu = region_displacement(V, moving, d, pinned_ids=pinned, profile="uniform", blend_m=0.02)
    np.testing.assert_allclose(Vu[moving] - V[moving], np.tile(d, (50, 1)), atol=1e-15)
    np.testing.assert_array_equal(Vu[pinned], V[pinned])
    assert ((fu >= 0) & (fu <= 1)).all()
    Vs, fs = region_displacement(V, moving, d * 22 / 6, profile="smooth")
    assert np.linalg.norm(Vs - V, axis=1).max() <= 0.022 + 1e-12
    assert fs[moving].max() > 0.9 and (fs[np.setdiff1d(np.arange(400), moving)] == 0).all()
    with pytest.raises(ValueError, match="profile"):
        region_displacement(V, moving, d, profile="cubic")


def test_pixel_noise_has_the_requested_std_in_pixels():
    rng = np.random.default_rng(1)
    xy = np.zeros((20000, 2))
    noisy = add_pixel_noise(xy, 3.0, 1500.0, rng)
    assert np.std(noisy * 1500.0) == pytest.approx(3.0, rel=0.03)
    np.testing.assert_array_equal(add_pixel_noise(xy, 0.0, 1500.0, rng), xy)


def test_run_servo_converges_and_reports_lost_points():
    target = np.array([0.3, -0.1, 0.2])

    def ctrl(T, k):
        e = T[:3, 3] - target
        return np.concatenate([-(T[:3, :3].T @ e), np.zeros(3)]), e, {"n": float(k)}

    tr = run_servo(np.eye(4), ctrl, dt_s=0.5, max_iter=200, stop_mean_abs_error=1e-6)
    assert tr.converged and tr.n_iter < 40
    np.testing.assert_allclose(tr.poses[-1][:3, 3], target, atol=1e-5)

    def lost(T, k):
        raise ValueError("point behind the camera")

    assert run_servo(np.eye(4), lost, dt_s=1.0, max_iter=5).stop_reason == "lost"
