"""Straight lines (rho, theta) as visual features (thesis ch. 2, verified forms of docs/method.md conventions).

An image line is ``x cos(theta) + y sin(theta) = rho`` in normalized coordinates. ``(rho, theta)`` and
``(-rho, theta + pi)`` are the same line: :func:`line_error` wraps the theta error into [-pi, pi).
"""

from __future__ import annotations

import numpy as np

from lapservo.features._checks import as_finite


def line_features(X1: np.ndarray, X2: np.ndarray) -> tuple[float, float]:
    """(rho, theta) of the image of the 3-D line through camera-frame points X1, X2 (metres).

    The line's normal in the image is the first two components of ``X1 x X2`` (the normal of the
    plane through the optical centre and the line), so the orientation follows the point order:
    swapping X1 and X2 gives ``(-rho, theta + pi)``.

    Raises:
        ValueError: if a point is not in front of the camera, is not finite, or the two points
            project to the same image point (the line passes through the optical centre).
    """
    X1 = as_finite(X1, "X1 (line point)", (3,))
    X2 = as_finite(X2, "X2 (line point)", (3,))
    if X1[2] <= 0 or X2[2] <= 0:
        raise ValueError(
            f"line points must be in front of the camera (Z > 0), got Z = {X1[2]}, {X2[2]}"
        )
    N = np.cross(X1, X2)
    nn = float(np.hypot(N[0], N[1]))
    if nn < 1e-12 * max(1.0, float(np.linalg.norm(X1) * np.linalg.norm(X2))):
        raise ValueError("degenerate line: both points project to the same image point")
    # N . (x, y, 1) = 0  ->  x N0/nn + y N1/nn = -N2/nn
    theta = float(np.arctan2(N[1], N[0]))
    rho = float(-N[2] / nn)
    return rho, theta


def line_interaction_matrix(rho: float, theta: float, plane: np.ndarray) -> np.ndarray:
    """(2, 6) interaction matrix of a line, rows rho, theta.

    Args:
        rho, theta: the line's image parameters (normalized coordinates, radians).
        plane: (A, B, C, D) of any plane ``A X + B Y + C Z + D = 0`` (camera frame, metres) that
            contains the 3-D line and does not pass through the optical centre (D != 0).

    Raises:
        ValueError: non-finite rho, theta or plane, a plane of another shape, a zero normal
            (A, B, C) or D = 0.
    """
    rho = float(as_finite(rho, "rho", (1,))[0])
    theta = float(as_finite(theta, "theta", (1,))[0])
    A, B, C, D = (float(v) for v in as_finite(plane, "plane (A, B, C, D)", (4,)))
    if not (A or B or C):
        raise ValueError("plane (A, B, C, D) has a zero normal (A, B, C) = 0: not a plane")
    if abs(D) < 1e-12:
        raise ValueError(
            "plane (A, B, C, D) passes through the optical centre (D = 0): choose another plane "
            "containing the line (allowed: |D| >= 1e-12)"
        )
    ct, st = np.cos(theta), np.sin(theta)
    lr = (C + rho * (A * ct + B * st)) / D
    lt = (A * st - B * ct) / D
    r2 = 1.0 + rho * rho
    return np.array(
        [
            [lr * ct, lr * st, -lr * rho, r2 * st, -r2 * ct, 0.0],
            [lt * ct, lt * st, -lt * rho, -rho * ct, -rho * st, -1.0],
        ]
    )


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (rad) into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def line_error(s: np.ndarray, s_star: np.ndarray) -> np.ndarray:
    """Error ``s - s*`` of stacked (rho, theta) features (2K,), theta differences wrapped."""
    s = as_finite(s, "s (line features)")
    s_star = as_finite(s_star, "s_star (desired line features)")
    if s.ndim != 1 or s.shape != s_star.shape or s.size % 2:
        raise ValueError(
            f"s and s_star must be (2K,) stacked (rho, theta), same shape; got {s.shape} and "
            f"{s_star.shape}"
        )
    e = s - s_star
    e[1::2] = wrap_angle(e[1::2])
    return e


def plane_through_points(P: np.ndarray) -> np.ndarray:
    """(A, B, C, D) with ``A X + B Y + C Z + D = 0`` through >= 3 camera-frame points (N, 3).

    Least-squares fit (smallest singular vector of the centred points), unit normal.
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 3:
        raise ValueError(f"P: need (N>=3, 3) points for a plane, got {P.shape}")
    P = as_finite(P, "P (plane points)")
    c = P.mean(axis=0)
    _, s, Vt = np.linalg.svd(P - c)
    if s[1] < 1e-12 * max(1.0, s[0]):
        raise ValueError("points are collinear: no unique plane")
    n = Vt[-1]
    return np.concatenate([n, [-n @ c]])
