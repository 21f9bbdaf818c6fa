"""Plane maps of the KLT tracker: homographies applied to pixels, their Jacobians and area
ratios, and closed-form 2x2 determinants."""

from __future__ import annotations

import numpy as np


def apply_homography(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(3, 3) homography applied to (N, 2) pixels."""
    p = np.asarray(uv, dtype=float) @ H[:2, :2].T + H[:2, 2]
    w = np.asarray(uv, dtype=float) @ H[2, :2] + H[2, 2]
    return p / w[:, None]


def homography_area_ratio(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N,) local area magnification det(dH/duv) of homography ``H`` at (N, 2) pixels."""
    w = np.asarray(uv, dtype=float) @ H[2, :2] + H[2, 2]
    return np.linalg.det(H) / w**3


def homography_jacobian(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, 2, 2) Jacobian d H(uv) / d uv of homography ``H`` at (N, 2) pixels."""
    uv = np.asarray(uv, dtype=float)
    w = uv @ H[2, :2] + H[2, 2]
    p = apply_homography(H, uv)
    return (H[None, :2, :2] - p[:, :, None] * H[None, 2, None, :2]) / w[:, None, None]


def det2(A: np.ndarray) -> np.ndarray:
    """(N,) determinants of (N, 2, 2) matrices (closed form; np.linalg.det is slower)."""
    return A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
