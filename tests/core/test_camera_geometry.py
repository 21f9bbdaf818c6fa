"""Camera model, axis conversion and SE(3) helpers."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.camera import (
    PinholeCamera,
    R_world_cv_from_mj,
    T_world_cam_from_mujoco,
    world_to_camera,
)
from lapservo.geometry import (
    adjoint,
    integrate_twist,
    look_at,
    se3_exp,
    se3_inv,
    se3_log,
    so3_exp,
    so3_log,
    triangle_areas_2d,
)


def test_intrinsics_from_fovy():
    cam = PinholeCamera(320, 240, 45.0)
    assert cam.fy == pytest.approx(120.0 / np.tan(np.radians(22.5)))
    assert cam.fx == cam.fy and cam.cx == 159.5 and cam.cy == 119.5  # OpenCV pixel centres
    np.testing.assert_allclose(cam.K[:2, 2], [159.5, 119.5])
    cam2 = PinholeCamera.from_focal(640, 480, 1500.0)
    assert cam2.fy == pytest.approx(1500.0)


def test_pixel_normalized_roundtrip_and_projection():
    cam = PinholeCamera(640, 480, 60.0)
    uv = np.array([[0.0, 0.0], [319.5, 239.5], [639.0, 10.5]])
    np.testing.assert_allclose(cam.normalized_to_pixel(cam.pixel_to_normalized(uv)), uv)
    P = np.array([[0.0, 0.0, 1.0], [0.1, -0.05, 0.5]])
    uvp = cam.project(P)
    np.testing.assert_allclose(uvp[0], [319.5, 239.5])
    np.testing.assert_allclose(uvp[1], [319.5 + cam.fx * 0.2, 239.5 - cam.fy * 0.1])
    assert cam.in_image(uvp).all()


@pytest.mark.parametrize("Z", [0.0, -0.1])
def test_projection_rejects_points_at_or_behind_camera(Z):
    cam = PinholeCamera(320, 240, 45.0)
    with pytest.raises(ValueError, match="behind the camera"):
        cam.project(np.array([[0.0, 0.0, 1.0], [0.1, 0.2, Z]]))


def test_bad_camera_parameters():
    with pytest.raises(ValueError, match="fovy"):
        PinholeCamera(320, 240, 0.0)
    with pytest.raises(ValueError, match="positive"):
        PinholeCamera(0, 240, 45.0)


def test_mujoco_axes_conversion():
    # A MuJoCo camera looks along its -z with +y up: a point on its -z axis projects to the centre,
    # a point above it (+y_mj) projects above the centre (smaller v).
    R_mj = so3_exp(np.array([0.3, -0.2, 0.5]))
    pos = np.array([0.1, 0.2, 0.3])
    T = T_world_cam_from_mujoco(pos, R_mj.ravel())
    cam = PinholeCamera(320, 240, 45.0)
    p_front = pos + R_mj @ np.array([0, 0, -1.0])
    p_up = pos + R_mj @ np.array([0, 0.1, -1.0])
    uv = cam.project(world_to_camera(T, np.vstack([p_front, p_up])))
    np.testing.assert_allclose(uv[0], [159.5, 119.5], atol=1e-9)
    assert uv[1, 1] < 119.5 and abs(uv[1, 0] - 159.5) < 1e-9
    np.testing.assert_allclose(R_world_cv_from_mj(R_world_cv_from_mj(R_mj)), R_mj)


def test_se3_exp_log_roundtrip_and_integration():
    rng = np.random.default_rng(0)
    for _ in range(50):
        xi = rng.normal(size=6) * [0.5, 0.5, 0.5, 1.0, 1.0, 1.0]
        T = se3_exp(xi)
        np.testing.assert_allclose(se3_exp(se3_log(T)), T, atol=1e-10)
        np.testing.assert_allclose(se3_inv(T) @ T, np.eye(4), atol=1e-12)
    R = so3_exp(np.array([np.pi - 1e-7, 0, 0]))
    np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-6)
    # A body twist along +z moves the camera along its own optical axis.
    T0 = look_at([0, 0, 1], [0, 0, 0], up=[0, 1, 0])
    T1 = integrate_twist(T0, np.array([0, 0, 0.1, 0, 0, 0]), 1.0)
    np.testing.assert_allclose(T1[:3, 3], [0, 0, 0.9], atol=1e-12)
    # Adjoint maps body twists consistently: T exp(xi) = exp(Ad_T xi) T.
    xi = rng.normal(size=6) * 0.1
    T = se3_exp(rng.normal(size=6))
    np.testing.assert_allclose(T @ se3_exp(xi), se3_exp(adjoint(T) @ xi) @ T, atol=1e-10)


def test_triangle_area_sign_convention():
    # Clockwise on screen with y down = positive.
    xy = np.array([[0, 0], [1, 0], [0, 1]], dtype=float)
    assert triangle_areas_2d(xy, np.array([[0, 1, 2]]))[0] == pytest.approx(0.5)
    assert triangle_areas_2d(xy, np.array([[0, 2, 1]]))[0] == pytest.approx(-0.5)
