"""SE(3)/SO(3) helpers and triangle-mesh geometry, pure numpy.

Twists are ``v = (vx, vy, vz, wx, wy, wz)``: linear velocity first, then angular, both expressed
in the moving frame (body twist). ``T_world_cam <- T_world_cam @ se3_exp(v * dt)``.
"""

from __future__ import annotations

import math

import numpy as np


def skew(w: np.ndarray) -> np.ndarray:
    """(3,) -> (3, 3) cross-product matrix, ``skew(a) @ b == cross(a, b)``."""
    wx, wy, wz = np.asarray(w, dtype=float)
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] -> rotation matrix (3, 3) (Rodrigues)."""
    w = np.asarray(w, dtype=float)
    th = float(np.linalg.norm(w))
    W = skew(w)
    if th < 1e-8:
        return np.eye(3) + W + 0.5 * W @ W
    return np.eye(3) + np.sin(th) / th * W + (1.0 - np.cos(th)) / th**2 * W @ W


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> rotation vector (3,) [rad], angle in [0, pi]."""
    R = np.asarray(R, dtype=float)
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = float(np.arccos(c))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-8:
        return 0.5 * v
    if np.pi - th < 1e-6:
        # Near pi: axis from the diagonal of (R + I) / 2 = a a^T.
        M = (R + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(M)))
        a = M[:, k] / np.sqrt(max(M[k, k], 1e-300))
        if v @ a < 0:
            a = -a
        return th * a / np.linalg.norm(a)
    return th / (2.0 * np.sin(th)) * v


def _left_jacobian(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    W = skew(w)
    if th < 1e-8:
        return np.eye(3) + 0.5 * W + W @ W / 6.0
    return np.eye(3) + (1.0 - np.cos(th)) / th**2 * W + (th - np.sin(th)) / th**3 * W @ W


def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Twist (6,) = (v, w) -> homogeneous transform (4, 4)."""
    xi = np.asarray(xi, dtype=float)
    if xi.shape != (6,):
        raise ValueError(f"twist must have shape (6,), got {xi.shape}")
    T = np.eye(4)
    T[:3, :3] = so3_exp(xi[3:])
    T[:3, 3] = _left_jacobian(xi[3:]) @ xi[:3]
    return T


def se3_log(T: np.ndarray) -> np.ndarray:
    """Homogeneous transform (4, 4) -> twist (6,) = (v, w) with ``se3_exp(se3_log(T)) == T``."""
    T = np.asarray(T, dtype=float)
    w = so3_log(T[:3, :3])
    v = np.linalg.solve(_left_jacobian(w), T[:3, 3])
    return np.concatenate([v, w])


def se3_inv(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (4, 4)."""
    T = np.asarray(T, dtype=float)
    Ti = np.eye(4)
    Ti[:3, :3] = T[:3, :3].T
    Ti[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return Ti


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """Build a (4, 4) transform from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def integrate_twist(T_world_cam: np.ndarray, v_cam: np.ndarray, dt: float) -> np.ndarray:
    """Move a frame by its own body twist ``v_cam`` (6,) for ``dt`` seconds: T @ exp(v dt)."""
    return np.asarray(T_world_cam, dtype=float) @ se3_exp(np.asarray(v_cam, dtype=float) * dt)


def adjoint(T: np.ndarray) -> np.ndarray:
    """(6, 6) adjoint of T_a_b mapping a twist (v, w) in frame b to frame a."""
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[:3, 3:] = skew(t) @ R
    A[3:, 3:] = R
    return A


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Distance between two poses: (translation in m, rotation angle in rad)."""
    dT = se3_inv(T_a) @ T_b
    return float(np.linalg.norm(dT[:3, 3])), float(np.linalg.norm(so3_log(dT[:3, :3])))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV-convention camera pose (4, 4) at ``eye`` with +z towards ``target``.

    The image "up" (-y) is aligned as well as possible with ``up``.
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    z /= np.linalg.norm(z)
    up = np.asarray(up, dtype=float)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.column_stack([x, y, z]), eye)


def triangle_areas_2d(xy: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed areas (T,) of triangles (T, 3) of 2-D vertices (N, 2).

    Positive when the vertex order is clockwise on screen with y down, i.e. the shoelace sum
    ``(x1-x0)(y2-y0) - (x2-x0)(y1-y0)`` over 2 is positive (the image-frame convention of
    docs/method.md conventions).
    """
    xy = np.asarray(xy, dtype=float)
    f = np.asarray(triangles)
    # Gathers on contiguous 1-D coordinate arrays are much faster than xy[f] for big meshes, and
    # in-place arithmetic avoids fresh temporaries (each one page-faults at 20k+ triangles).
    x = np.ascontiguousarray(xy[:, 0])
    y = np.ascontiguousarray(xy[:, 1])
    x0, x1, x2 = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    y0, y1, y2 = y[f[:, 0]], y[f[:, 1]], y[f[:, 2]]
    x1 -= x0
    x2 -= x0
    y1 -= y0
    y2 -= y0
    x1 *= y2
    y1 *= x2
    x1 -= y1
    x1 *= 0.5
    return x1


def triangle_areas_3d(P: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unsigned areas (T,) of 3-D triangles (T, 3) over vertices (N, 3)."""
    p = np.asarray(P, dtype=float)[np.asarray(triangles)]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def grid_mesh(n: int, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Square n x n grid in the z = 0 plane, centred at the origin.

    Returns vertices (n*n, 3) and triangles (2 (n-1)^2, 3), two per cell, each counter-clockwise
    seen from +z.
    """
    if n < 2:
        raise ValueError(f"grid needs n >= 2 points per side, got {n}")
    s = np.linspace(-size / 2.0, size / 2.0, n)
    X, Y = np.meshgrid(s, s, indexing="xy")
    V = np.column_stack([X.ravel(), Y.ravel(), np.zeros(n * n)])
    idx = np.arange(n * n).reshape(n, n)
    a = idx[:-1, :-1].ravel()
    b = idx[:-1, 1:].ravel()
    c = idx[1:, 1:].ravel()
    d = idx[1:, :-1].ravel()
    F = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return V, F


def spheres_outside_frustum(
    centers: np.ndarray,
    radii: np.ndarray,
    pos: np.ndarray,
    forward: np.ndarray,
    up: np.ndarray,
    window: tuple[float, float, float, float],
    near: float,
    far: float,
) -> np.ndarray:
    """Which spheres lie wholly outside a perspective view frustum (the render's culling test).

    Args:
        centers: (N, 3) sphere centres (world, m); radii: (N,) radii (m).
        pos, forward, up: (3,) the eye and its unit viewing and up directions (world).
        window: (left, right, bottom, top) of the image window on the near plane, in the
            eye's (right, up) axes at distance ``near`` (m), as OpenGL's ``glFrustum`` takes.
        near, far: clip distances along ``forward`` (m).
    Returns:
        (N,) bool: True where no point of the sphere is inside the frustum (it draws nothing):
        its centre is beyond one of the six planes by more than its radius. Conservative: a
        sphere outside only near an edge or corner of the frustum is kept.
    """
    fx, fy, fz = (float(v) for v in forward)
    ux, uy, uz = (float(v) for v in up)
    rx, ry, rz = fy * uz - fz * uy, fz * ux - fx * uz, fx * uy - fy * ux  # right = forward x up
    left, right, bottom, top = (float(v) for v in window)
    # outward normals in (right, up, forward) axes: the four side planes through the eye and
    # one window edge each, then the near and far planes; a sphere whose centre is beyond one
    # plane by more than its radius is outside (plain floats: 6 planes, one product for all)
    rows, offsets = [], []
    for a, b, c, off in ((near, 0.0, -right, 0.0), (-near, 0.0, left, 0.0), (0.0, near, -top, 0.0),
                         (0.0, -near, bottom, 0.0), (0.0, 0.0, -1.0, near), (0.0, 0.0, 1.0, -far)):
        k = 1.0 / math.sqrt(a * a + b * b + c * c)
        n = (k * (a * rx + b * ux + c * fx), k * (a * ry + b * uy + c * fy),
             k * (a * rz + b * uz + c * fz))
        rows.append(n)
        offsets.append(off - (n[0] * pos[0] + n[1] * pos[1] + n[2] * pos[2]))
    beyond = np.asarray(centers, float) @ np.array(rows).T
    beyond += np.array(offsets)
    return (beyond > np.asarray(radii, float)[:, None]).any(axis=1)
