"""project_vertices: in front, in image, facing, not occluded (pure numpy)."""

import numpy as np
import pytest

from lapservo.camera import PinholeCamera
from lapservo.scene.ground_truth import project_vertices

CAM = PinholeCamera(320, 240, 45.0)


def test_projection_matches_pinhole_and_flags():
    T = np.eye(4)
    P = np.array([[0.0, 0.0, 0.1], [0.01, -0.02, 0.2], [0.0, 0.0, -0.1], [1.0, 0.0, 0.1]])
    uv, vis = project_vertices(P, T, CAM)
    np.testing.assert_allclose(uv[0], [CAM.cx, CAM.cy])
    np.testing.assert_allclose(uv[1], [CAM.fx * 0.05 + CAM.cx, CAM.fy * -0.1 + CAM.cy])
    assert vis.tolist() == [True, True, False, False]  # behind, outside the image
    assert np.isnan(uv[2]).all()


def test_pose_is_applied():
    # Camera 0.1 m above the origin looking down (OpenCV z = -world z).
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0, 0, 0.1]
    uv, vis = project_vertices(np.array([[0.01, 0.0, 0.0]]), T, CAM)
    assert vis[0]
    np.testing.assert_allclose(uv[0], [CAM.cx + CAM.fx * 0.1, CAM.cy])


def test_occlusion_with_depth_and_offset():
    T = np.eye(4)
    depth = np.full((240, 320), 0.10, np.float32)  # a wall at 100 mm
    P = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.1015], [0.0, 0.0, 0.12], [0.0, 0.0, 0.05]])
    _, vis = project_vertices(P, T, CAM, depth_m=depth, depth_tol_m=0.001, depth_tol_rel=0.0)
    assert vis.tolist() == [True, False, False, True]
    # The rendered surface sits one radius (1 mm) in front: allowed for by surface_offset_m.
    _, vis = project_vertices(P, T, CAM, depth_m=depth - 0.001, surface_offset_m=0.001,
                              depth_tol_m=0.0005, depth_tol_rel=0.0)
    assert vis.tolist() == [True, False, False, True]


def test_back_facing_not_visible():
    T = np.eye(4)
    P = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.1]])
    N = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])  # towards / away from the camera
    _, vis = project_vertices(P, T, CAM, normals_world=N)
    assert vis.tolist() == [True, False]


def test_bad_shapes():
    with pytest.raises(ValueError, match="P_world"):
        project_vertices(np.zeros((3, 2)), np.eye(4), CAM)
    with pytest.raises(ValueError, match="depth_m"):
        project_vertices(np.array([[0, 0, 0.1]]), np.eye(4), CAM, depth_m=np.zeros((10, 10)))
