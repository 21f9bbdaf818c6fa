"""Image moments of polygons and the triangle moment features (area, centroid, orientation).

Thesis ch. 3, with the verified interaction matrices of docs/method.md conventions (Chaumette, IEEE T-RO 2004).
Moments are of the region enclosed by the polygon in normalized image coordinates. They do not depend
on the vertex order: a polygon whose shoelace area is negative is traversed in reverse, so callers
may pass either order (the mesh convention is a positive shoelace area with y down, i.e. clockwise on
screen).

The plane of a triangle is given as (A, B, C) with ``1/Z = A x + B y + C`` (camera frame).
"""

from __future__ import annotations

from math import comb

import numpy as np

from lapservo.features._checks import as_points2d

#: Regions smaller than this (normalized units^2, ~1e-6 px^2 at f = 1000 px) are degenerate.
MIN_AREA = 1e-18


def _oriented(xy: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    a2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if not abs(a2) / 2.0 > MIN_AREA:
        raise ValueError(
            f"degenerate polygon: area {a2 / 2.0:.3g} (vertices collinear or repeated): {xy.tolist()}"
        )
    return xy if a2 > 0 else xy[::-1]


def polygon_moments(xy: np.ndarray, order: int) -> np.ndarray:
    """Closed-form moments ``m_ij = integral of x^i y^j`` over a polygon, for all i + j <= order.

    Green's theorem over the edges (exact for any simple polygon, no sampling).

    Args:
        xy: (N, 2) polygon vertices, N >= 3 (normalized image coordinates, or pixels).
        order: highest total order i + j (>= 0).

    Returns:
        (order+1, order+1) array ``m[i, j]``; entries with i + j > order are 0.
    """
    xy = as_points2d(xy)
    if xy.shape[0] < 3:
        raise ValueError(f"a polygon needs at least 3 vertices, got {xy.shape[0]}")
    if int(order) != order or order < 0:
        raise ValueError(f"order must be a non-negative integer, got {order}")
    order = int(order)
    xy = _oriented(xy)
    x0, y0 = xy[:, 0], xy[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    c = x0 * y1 - x1 * y0
    # Powers of the edge endpoints, (order+1, N).
    px0 = x0[None, :] ** np.arange(order + 1)[:, None]
    px1 = x1[None, :] ** np.arange(order + 1)[:, None]
    py0 = y0[None, :] ** np.arange(order + 1)[:, None]
    py1 = y1[None, :] ** np.arange(order + 1)[:, None]
    m = np.zeros((order + 1, order + 1))
    for p in range(order + 1):
        for q in range(order + 1 - p):
            acc = np.zeros_like(c)
            for i in range(p + 1):
                for j in range(q + 1):
                    k = comb(i + j, i) * comb(p + q - i - j, q - j)
                    acc += k * px0[p - i] * px1[i] * py0[q - j] * py1[j]
            m[p, q] = float(np.sum(c * acc)) / ((p + q + 2) * (p + q + 1) * comb(p + q, p))
    return m


def _mom(m: np.ndarray, i: int, j: int) -> float:
    if i < 0 or j < 0:
        return 0.0
    return float(m[i, j])


def moment_interaction_matrix(m: np.ndarray, i: int, j: int, plane: np.ndarray) -> np.ndarray:
    """(6,) interaction row of the moment m_ij of a planar region.

    Args:
        m: moments array from :func:`polygon_moments` with order >= i + j + 1.
        i, j: moment indices.
        plane: (A, B, C) of ``1/Z = A x + B y + C``.
    """
    if m.shape[0] < i + j + 2:
        raise ValueError(
            f"need moments of order >= {i + j + 1} for L_m{i}{j}, have {m.shape[0] - 1}"
        )
    A, B, C = (float(v) for v in np.asarray(plane, dtype=float).reshape(3))
    M = lambda a, b: _mom(m, a, b)  # noqa: E731
    n = i + j + 3
    mij = M(i, j)
    return np.array(
        [
            -i * (A * mij + B * M(i - 1, j + 1) + C * M(i - 1, j)) - A * mij,
            -j * (A * M(i + 1, j - 1) + B * mij + C * M(i, j - 1)) - B * mij,
            n * (A * M(i + 1, j) + B * M(i, j + 1) + C * mij) - C * mij,
            n * M(i, j + 1) + j * M(i, j - 1),
            -n * M(i + 1, j) - i * M(i - 1, j),
            i * M(i - 1, j + 1) - j * M(i + 1, j - 1),
        ]
    )


def _check_triangle(xy: np.ndarray) -> np.ndarray:
    xy = as_points2d(xy)
    if xy.shape != (3, 2):
        raise ValueError(f"a triangle needs vertices of shape (3, 2), got {xy.shape}")
    return xy


def moment_features_from_moments(m: np.ndarray) -> np.ndarray:
    """(4,) ``[a, xg, yg, alpha]`` from moments of order >= 2.

    alpha = 1/2 atan2(2 mu11, mu20 - mu02) (radians), the orientation of the region's principal axis.
    """
    a = m[0, 0]
    xg, yg = m[1, 0] / a, m[0, 1] / a
    mu11 = m[1, 1] - a * xg * yg
    mu20 = m[2, 0] - a * xg * xg
    mu02 = m[0, 2] - a * yg * yg
    return np.array([a, xg, yg, 0.5 * np.arctan2(2.0 * mu11, mu20 - mu02)])


def triangle_moment_features(xy: np.ndarray) -> np.ndarray:
    """(4,) moment features ``[a, xg, yg, alpha]`` of a triangle (normalized coordinates).

    a: area (normalized units^2), (xg, yg): centroid, alpha: orientation in radians (defined modulo
    pi; ill-conditioned for an isotropic region where mu20 = mu02 and mu11 = 0).
    """
    return moment_features_from_moments(polygon_moments(_check_triangle(xy), 2))


def moment_features_interaction_matrix(m: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """(4, 6) interaction matrix of ``[a, xg, yg, alpha]`` from moments of order >= 3.

    Centroid and orientation rows follow from the L_mij by the chain rule (exact, no small-angle
    approximation): xg = m10/m00, mu_ij = central moments, alpha = 1/2 atan2(2 mu11, mu20 - mu02).
    """
    L = {
        (i, j): moment_interaction_matrix(m, i, j, plane)
        for (i, j) in [(0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (0, 2)]
    }
    a = m[0, 0]
    xg, yg = m[1, 0] / a, m[0, 1] / a
    L_a = L[0, 0]
    L_xg = (L[1, 0] - xg * L_a) / a
    L_yg = (L[0, 1] - yg * L_a) / a
    # mu11 = m11 - m10 m01 / m00, mu20 = m20 - m10^2 / m00, mu02 = m02 - m01^2 / m00.
    L_mu11 = L[1, 1] - (m[1, 0] * L[0, 1] + m[0, 1] * L[1, 0]) / a + m[1, 0] * m[0, 1] * L_a / a**2
    L_mu20 = L[2, 0] - 2 * m[1, 0] * L[1, 0] / a + m[1, 0] ** 2 * L_a / a**2
    L_mu02 = L[0, 2] - 2 * m[0, 1] * L[0, 1] / a + m[0, 1] ** 2 * L_a / a**2
    mu11 = m[1, 1] - m[1, 0] * m[0, 1] / a
    X = (m[2, 0] - m[1, 0] ** 2 / a) - (m[0, 2] - m[0, 1] ** 2 / a)
    Y = 2.0 * mu11
    den = X * X + Y * Y
    if den < 1e-300:
        raise ValueError("orientation undefined: region is isotropic (mu20 = mu02, mu11 = 0)")
    L_alpha = 0.5 * (X * 2.0 * L_mu11 - Y * (L_mu20 - L_mu02)) / den
    return np.vstack([L_a, L_xg, L_yg, L_alpha])


def triangle_moment_interaction_matrix(xy: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """(4, 6) interaction matrix of a triangle's ``[a, xg, yg, alpha]``.

    Args:
        xy: (3, 2) normalized vertex coordinates.
        plane: (A, B, C) of the triangle's plane ``1/Z = A x + B y + C`` (camera frame).
    """
    plane = np.asarray(plane, dtype=float).reshape(3)
    if not np.isfinite(plane).all():
        raise ValueError(f"plane must be finite, got {plane}")
    return moment_features_interaction_matrix(polygon_moments(_check_triangle(xy), 3), plane)


def plane_from_points(P_cam: np.ndarray) -> np.ndarray:
    """(A, B, C) of ``1/Z = A x + B y + C`` for the plane through camera-frame points (N >= 3, 3).

    Exact for 3 points, least squares in (x, y, 1/Z) for more.
    """
    P = np.asarray(P_cam, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 3:
        raise ValueError(f"need (N>=3, 3) camera-frame points, got {P.shape}")
    if not (np.isfinite(P).all() and (P[:, 2] > 0).all()):
        raise ValueError("plane points must be finite and in front of the camera (Z > 0)")
    x, y, iz = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], 1.0 / P[:, 2]
    M = np.column_stack([x, y, np.ones_like(x)])
    sol, _, rank, _ = np.linalg.lstsq(M, iz, rcond=None)
    if rank < 3:
        raise ValueError("plane points project onto a line: plane seen edge-on or degenerate")
    return sol
