"""Where the scene's parts go: the liver placed in the scope's view, axis helpers.

Pure numpy: :func:`liver_pose_for_view` puts the target region's anterior centre on the home
camera's optical axis at the working distance (the liver supine, its cranial axis along the
image's up direction); :func:`_rot_z_to` orients the trocar and the probe.
"""

from __future__ import annotations

import numpy as np

from lapservo.scene.liver import LiverMesh


def _rot_z_to(d: np.ndarray) -> np.ndarray:
    """A rotation whose +z column is the unit vector ``d``."""
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def liver_pose_for_view(
    mesh: LiverMesh, T_world_cam: np.ndarray, working_distance_m: float, target_region: str
) -> np.ndarray:
    """(4, 4) T_world_liver putting the region's anterior centre on the optical axis.

    Liver +z = world +z (supine); liver +y = the image's up direction (-y_cv) projected on the
    horizontal plane.
    """
    R_cam = T_world_cam[:3, :3]
    up = -R_cam[:, 1]
    y = np.array([up[0], up[1], 0.0])
    if np.linalg.norm(y) < 1e-6:
        y = np.array([1.0, 0.0, 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])
    V = mesh.vertices
    c = V[mesh.regions[target_region]].mean(axis=0)
    ant = mesh.regions["anterior"]
    p_l = V[ant[np.argmin(np.linalg.norm(V[ant, :2] - c[:2], axis=1))]]
    p_w = T_world_cam[:3, 3] + working_distance_m * R_cam[:, 2]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p_w - R @ p_l
    return T
