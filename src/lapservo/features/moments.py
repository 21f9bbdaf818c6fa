"""Image moments of polygons and the triangle moment features (area, centroid, orientation).

Thesis ch. 3, with the verified interaction matrices of docs/method.md conventions (Chaumette, IEEE T-RO 2004).
Moments are of the region enclosed by the polygon in normalized image coordinates. They do not depend
on the vertex order: a polygon whose shoelace area is negative is traversed in reverse, so callers
may pass either order (the mesh convention is a positive shoelace area with y down, i.e. clockwise on
screen).

The plane of a triangle is given as (A, B, C) with ``1/Z = A x + B y + C`` (camera frame).

Hardened inputs (docs/method.md, "Hardened math"): vertices, moments and planes must be finite;
the region must have a positive area (> :data:`MIN_AREA`); the plane must put the region in front
of the camera (1/Z > 0 on every vertex ray; (0, 0, 0), the plane at infinity, is refused); the
moment order is at most :data:`MAX_ORDER`. Anything else is a ValueError that names the argument.

Orientation of (near-)isotropic regions: alpha = 1/2 atan2(2 mu11, mu20 - mu02) is undefined when
the central second moments are isotropic (mu20 = mu02, mu11 = 0: an equilateral triangle, a
square, a disc). :func:`moment_anisotropy` measures it; below :data:`ISOTROPY_TOL` the alpha row
of :func:`moment_features_interaction_matrix` is **excluded**: it is returned as zeros, so the
control law ``-lambda L^+ e`` ignores the alpha error (a zero row of L gives a zero column of
L^+) and the rotation about the optical axis is left unobserved by that triangle, instead of a
row of ~1e14.
"""

from __future__ import annotations

from math import comb

import numpy as np

from lapservo.features._checks import (
    as_inverse_depth_plane,
    as_points2d,
    check_plane_in_front,
)

#: Regions smaller than this (normalized units^2, ~1e-6 px^2 at f = 1000 px) are degenerate.
MIN_AREA = 1e-18

#: Highest moment order :func:`polygon_moments` computes. The cost grows as order^4 (every
#: (p, q) with p + q <= order sums (p+1)(q+1) edge products): order 20 takes ~25 ms for a
#: triangle, order 200 minutes. Beyond ~100, pixel-unit moments overflow float64. The features
#: here need order <= 3 (an order-n moment's interaction row needs order n + 1), and the
#: moment-based servoing literature (Chaumette 2004, Tahri & Chaumette 2005) uses order <= 6.
MAX_ORDER = 20

#: Below this anisotropy (:func:`moment_anisotropy`) the orientation alpha is treated as undefined
#: and its interaction row is excluded (zeros). sqrt(1e-4) = 1e-2: the principal second moments
#: differ by less than 1 % of their sum, where alpha moves by up to 50x the relative error of the
#: moments (d alpha <= delta / (2 sqrt(r))), e.g. by ~1 rad for 1 px of noise on a 100 px triangle.
ISOTROPY_TOL = 1e-4


def _oriented(xy: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    a2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if not abs(a2) / 2.0 > MIN_AREA:
        raise ValueError(
            f"degenerate polygon: xy must enclose an area > {MIN_AREA:g}, got area {a2 / 2.0:.3g} "
            f"(vertices collinear or repeated): {xy.tolist()}"
        )
    return xy if a2 > 0 else xy[::-1]


def polygon_moments(xy: np.ndarray, order: int) -> np.ndarray:
    """Closed-form moments ``m_ij = integral of x^i y^j`` over a polygon, for all i + j <= order.

    Green's theorem over the edges (exact for any simple polygon, no sampling).

    Args:
        xy: (N, 2) polygon vertices, N >= 3 (normalized image coordinates, or pixels).
        order: highest total order i + j, an integer in [0, :data:`MAX_ORDER`].

    Returns:
        (order+1, order+1) array ``m[i, j]``; entries with i + j > order are 0.

    Raises:
        ValueError: non-finite vertices, fewer than 3, an area <= :data:`MIN_AREA`, or an order
            outside [0, MAX_ORDER].
    """
    xy = as_points2d(xy)
    if xy.shape[0] < 3:
        raise ValueError(f"a polygon needs at least 3 vertices, got {xy.shape[0]}")
    order = _check_order(order)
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


def _check_order(order) -> int:
    try:
        f = float(order)
        ok = not isinstance(order, (bool, str)) and f.is_integer() and 0 <= f <= MAX_ORDER
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(
            f"order must be an integer in [0, {MAX_ORDER}], got {order!r} (the cost grows as "
            f"order^4 and the features need order <= 3; see lapservo.features.moments.MAX_ORDER)"
        )
    return int(f)


def _check_moments(m, min_order: int, name: str = "m") -> np.ndarray:
    """A finite (n+1, n+1) moments array with n >= min_order and area m[0, 0] > MIN_AREA."""
    a = np.asarray(m, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(
            f"{name} must be a square (order+1, order+1) moments array as polygon_moments "
            f"returns, got shape {a.shape}"
        )
    if a.shape[0] - 1 < min_order:
        raise ValueError(
            f"{name} must hold moments of order >= {min_order}, got order {a.shape[0] - 1}"
        )
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite (no NaN or inf): non-finite moments")
    if not a[0, 0] > MIN_AREA:
        raise ValueError(
            f"{name}[0, 0] (the area) must be > {MIN_AREA:g} (a region of positive area), "
            f"got {a[0, 0]:.3g}"
        )
    if min_order >= 2:
        tr = (a[2, 0] - a[1, 0] ** 2 / a[0, 0]) + (a[0, 2] - a[0, 1] ** 2 / a[0, 0])
        if not tr > 0:
            raise ValueError(
                f"{name} is not the moments of a region: mu20 + mu02 = {tr:.3g} must be > 0 "
                f"(or the region is too small for its distance from the origin: rounding)"
            )
    return a


def _plane_at_centroid(m: np.ndarray, plane, name: str = "plane") -> np.ndarray:
    """Plane check when only moments are known: 1/Z > 0 at the centroid (necessary for a region
    in front of the camera; :func:`triangle_moment_interaction_matrix` checks every vertex)."""
    p = as_inverse_depth_plane(plane, name)
    check_plane_in_front(p, np.array([[m[1, 0] / m[0, 0], m[0, 1] / m[0, 0]]]), name, "centroid")
    return p


def moment_anisotropy(m: np.ndarray) -> float:
    """``r = ((mu20 - mu02)^2 + 4 mu11^2) / (mu20 + mu02)^2`` in [0, 1] from moments of order >= 2.

    0 for an isotropic region (an equilateral triangle, a square, a disc: the orientation alpha is
    undefined), 1 for a segment. ``sqrt(r) = (l1 - l2) / (l1 + l2)`` for the principal second
    moments l1 >= l2. Below :data:`ISOTROPY_TOL` the alpha row is excluded
    (:func:`moment_features_interaction_matrix`).
    """
    m = _check_moments(m, 2)
    a = m[0, 0]
    mu11 = m[1, 1] - m[1, 0] * m[0, 1] / a
    mu20 = m[2, 0] - m[1, 0] ** 2 / a
    mu02 = m[0, 2] - m[0, 1] ** 2 / a
    return float(((mu20 - mu02) ** 2 + 4.0 * mu11**2) / (mu20 + mu02) ** 2)


def _mom(m: np.ndarray, i: int, j: int) -> float:
    if i < 0 or j < 0:
        return 0.0
    return float(m[i, j])


def _L_mij(m: np.ndarray, i: int, j: int, A: float, B: float, C: float) -> np.ndarray:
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


def moment_interaction_matrix(m: np.ndarray, i: int, j: int, plane: np.ndarray) -> np.ndarray:
    """(6,) interaction row of the moment m_ij of a planar region.

    Args:
        m: moments array from :func:`polygon_moments` with order >= i + j + 1.
        i, j: moment indices (non-negative integers).
        plane: (A, B, C) of ``1/Z = A x + B y + C``: finite, not (0, 0, 0), and 1/Z > 0 at the
            centroid (the only point the moments give; the triangle function checks every vertex).
    """
    for nm, v in (("i", i), ("j", j)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{nm} must be a non-negative integer moment index, got {v!r}")
    m = _check_moments(m, 1)
    if m.shape[0] < i + j + 2:
        raise ValueError(
            f"m: need moments of order >= {i + j + 1} for L_m{i}{j}, have {m.shape[0] - 1}"
        )
    A, B, C = (float(v) for v in _plane_at_centroid(m, plane))
    return _L_mij(m, int(i), int(j), A, B, C)


def _check_triangle(xy: np.ndarray) -> np.ndarray:
    xy = as_points2d(xy)
    if xy.shape != (3, 2):
        raise ValueError(f"a triangle needs vertices xy of shape (3, 2), got {xy.shape}")
    return xy


def moment_features_from_moments(m: np.ndarray) -> np.ndarray:
    """(4,) ``[a, xg, yg, alpha]`` from moments of order >= 2 (finite, area > MIN_AREA).

    alpha = 1/2 atan2(2 mu11, mu20 - mu02) (radians), the orientation of the region's principal axis.
    For a (near-)isotropic region (:func:`moment_anisotropy` < :data:`ISOTROPY_TOL`) alpha is a
    finite number in [-pi/2, pi/2] that carries no information (rounding decides it); its
    interaction row is then zero, so the control law ignores it.
    """
    m = _check_moments(m, 2)
    a = m[0, 0]
    xg, yg = m[1, 0] / a, m[0, 1] / a
    mu11 = m[1, 1] - a * xg * yg
    mu20 = m[2, 0] - a * xg * xg
    mu02 = m[0, 2] - a * yg * yg
    return np.array([a, xg, yg, 0.5 * np.arctan2(2.0 * mu11, mu20 - mu02)])


def triangle_moment_features(xy: np.ndarray) -> np.ndarray:
    """(4,) moment features ``[a, xg, yg, alpha]`` of a triangle (normalized coordinates).

    a: area (normalized units^2), (xg, yg): centroid, alpha: orientation in radians (defined modulo
    pi; undefined for an isotropic region where mu20 = mu02 and mu11 = 0, e.g. an equilateral
    triangle: see :func:`moment_features_from_moments` and :func:`triangle_alpha_defined`).
    """
    return moment_features_from_moments(polygon_moments(_check_triangle(xy), 2))


def triangle_alpha_defined(xy: np.ndarray, isotropy_tol: float = ISOTROPY_TOL) -> bool:
    """Whether a triangle's orientation alpha is defined: ``moment_anisotropy >= isotropy_tol``
    (False for an equilateral triangle). Where False, the alpha row of
    :func:`triangle_moment_interaction_matrix` is zero."""
    return moment_anisotropy(polygon_moments(_check_triangle(xy), 2)) >= float(isotropy_tol)


def moment_features_interaction_matrix(
    m: np.ndarray, plane: np.ndarray, isotropy_tol: float = ISOTROPY_TOL
) -> np.ndarray:
    """(4, 6) interaction matrix of ``[a, xg, yg, alpha]`` from moments of order >= 3.

    Centroid and orientation rows follow from the L_mij by the chain rule (exact, no small-angle
    approximation): xg = m10/m00, mu_ij = central moments, alpha = 1/2 atan2(2 mu11, mu20 - mu02).

    Args:
        m: finite moments of order >= 3 with area m[0, 0] > MIN_AREA.
        plane: (A, B, C) of ``1/Z = A x + B y + C``: finite, not (0, 0, 0), 1/Z > 0 at the
            centroid.
        isotropy_tol: where :func:`moment_anisotropy` is below it, alpha is undefined and its row
            is **excluded**: returned as zeros (the shape stays (4, 6); a zero row of L contributes
            nothing to ``L^+ e``, so the alpha error is ignored). 0 turns the exclusion off
            except at exact isotropy (then rounding gives rows of ~1e14: not for control).
    """
    m = _check_moments(m, 3)
    A, B, C = (float(v) for v in _plane_at_centroid(m, plane))
    tol = float(isotropy_tol)
    if not (np.isfinite(tol) and 0.0 <= tol <= 1.0):
        raise ValueError(f"isotropy_tol must be in [0, 1], got {isotropy_tol!r}")
    L = {
        (i, j): _L_mij(m, i, j, A, B, C)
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
    if den > 0.0 and moment_anisotropy(m) >= tol:
        L_alpha = 0.5 * (X * 2.0 * L_mu11 - Y * (L_mu20 - L_mu02)) / den
    else:
        L_alpha = np.zeros(6)  # alpha undefined: row excluded (module docstring)
    return np.vstack([L_a, L_xg, L_yg, L_alpha])


def triangle_moment_interaction_matrix(
    xy: np.ndarray, plane: np.ndarray, isotropy_tol: float = ISOTROPY_TOL
) -> np.ndarray:
    """(4, 6) interaction matrix of a triangle's ``[a, xg, yg, alpha]``.

    Args:
        xy: (3, 2) finite normalized vertex coordinates enclosing an area > MIN_AREA.
        plane: (A, B, C) of the triangle's plane ``1/Z = A x + B y + C`` (camera frame), finite
            and in front of the camera: 1/Z > 0 at all three vertices (so Z > 0 over the whole
            triangle). (0, 0, 0), the plane at infinity, is refused.
        isotropy_tol: see :func:`moment_features_interaction_matrix`; the alpha row of a
            (near-)equilateral triangle is zeros.

    Raises:
        ValueError: naming ``xy``, ``plane`` or ``isotropy_tol`` and what is allowed.
    """
    xy = _check_triangle(xy)
    p = as_inverse_depth_plane(plane)
    check_plane_in_front(p, xy)
    return moment_features_interaction_matrix(polygon_moments(xy, 3), p, isotropy_tol)


def plane_from_points(P_cam: np.ndarray) -> np.ndarray:
    """(A, B, C) of ``1/Z = A x + B y + C`` for the plane through camera-frame points (N >= 3, 3).

    Exact for 3 points, least squares in (x, y, 1/Z) for more.
    """
    P = np.asarray(P_cam, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 3:
        raise ValueError(f"P_cam: need (N>=3, 3) camera-frame points, got {P.shape}")
    if not (np.isfinite(P).all() and (P[:, 2] > 0).all()):
        raise ValueError("P_cam: plane points must be finite and in front of the camera (Z > 0)")
    x, y, iz = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], 1.0 / P[:, 2]
    M = np.column_stack([x, y, np.ones_like(x)])
    sol, _, rank, _ = np.linalg.lstsq(M, iz, rcond=None)
    if rank < 3:
        raise ValueError(
            "P_cam: plane points project onto a line: plane seen edge-on or degenerate"
        )
    return sol
