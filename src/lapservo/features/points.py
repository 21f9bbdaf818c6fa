"""Image points and triangles of points as visual features (thesis ch. 2, 4, 5).

Conventions (docs/method.md conventions): normalized coordinates x = X/Z, y = Y/Z in the OpenCV camera frame,
camera twist v = (vx, vy, vz, wx, wy, wz) in the camera frame, ds/dt = L v.
"""

from __future__ import annotations

import numpy as np

from lapservo.features._checks import as_depths, as_faces, as_points2d


def point_interaction_matrices(xy: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Per-point interaction matrices.

    Args:
        xy: (N, 2) normalized image coordinates.
        Z: (N,) depths in metres (> 0).

    Returns:
        (N, 2, 6) array; ``[k, 0]`` is the row of x_k, ``[k, 1]`` the row of y_k.
    """
    xy = as_points2d(xy)
    z = as_depths(Z, xy.shape[0])
    x, y = xy[:, 0], xy[:, 1]
    iz = 1.0 / z
    L = np.empty((xy.shape[0], 2, 6))
    L[:, 0, 0] = -iz
    L[:, 0, 1] = 0.0
    L[:, 0, 2] = x * iz
    L[:, 0, 3] = x * y
    L[:, 0, 4] = -(1.0 + x * x)
    L[:, 0, 5] = y
    L[:, 1, 0] = 0.0
    L[:, 1, 1] = -iz
    L[:, 1, 2] = y * iz
    L[:, 1, 3] = 1.0 + y * y
    L[:, 1, 4] = -x * y
    L[:, 1, 5] = -x
    return L


def point_interaction_matrix(xy: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Stacked interaction matrix of N image points.

    Args:
        xy: (N, 2) normalized image coordinates.
        Z: (N,) depths in metres (> 0).

    Returns:
        (2N, 6) matrix, rows x1, y1, x2, y2, ...
    """
    L = point_interaction_matrices(xy, Z)
    return L.reshape(-1, 6)


def triangle_point_features(xy: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Point features of every triangle: (T, 6) rows ``[x1, y1, x2, y2, x3, y3]``.

    Args:
        xy: (N, 2) image coordinates of the mesh vertices (normalized or pixels).
        faces: (T, 3) vertex indices.
    """
    xy = as_points2d(xy)
    f = as_faces(faces, xy.shape[0])
    return xy[f].reshape(f.shape[0], 6)


def triangle_point_interaction_matrices(
    xy: np.ndarray, Z: np.ndarray, faces: np.ndarray
) -> np.ndarray:
    """(T, 6, 6) interaction matrices of the triangles' point features.

    Computed once per vertex and gathered per triangle (triangles share vertices), so the cost is
    O(N) matrix builds plus an O(T) gather, with no Python loop.

    Args:
        xy: (N, 2) normalized coordinates of the mesh vertices.
        Z: (N,) vertex depths in metres (> 0 for every vertex that a face uses).
        faces: (T, 3) vertex indices.
    """
    xy = as_points2d(xy)
    f = as_faces(faces, xy.shape[0])
    Lv = point_interaction_matrices(xy, Z)
    return Lv[f].reshape(f.shape[0], 6, 6)
