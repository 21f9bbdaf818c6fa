"""Input validation shared by the feature modules (clear errors for degenerate input)."""

from __future__ import annotations

import numpy as np


def as_points2d(xy: np.ndarray, name: str = "xy") -> np.ndarray:
    """Validate (N, 2) finite float array."""
    a = np.asarray(xy, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {a.shape}")
    if not np.isfinite(a).all():
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        raise ValueError(f"{name} has non-finite rows at indices {bad[:10].tolist()}")
    return a


def as_depths(Z: np.ndarray, n: int, name: str = "Z") -> np.ndarray:
    """Validate (n,) finite, strictly positive depths in metres."""
    z = np.asarray(Z, dtype=float).reshape(-1)
    if z.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {np.shape(Z)}")
    bad = ~(np.isfinite(z) & (z > 0))
    if bad.any():
        idx = np.flatnonzero(bad)
        raise ValueError(
            f"{name} must be finite and > 0 (points in front of the camera); "
            f"bad at indices {idx[:10].tolist()}, values {z[idx[:3]].tolist()}"
        )
    return z


def as_faces(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Validate (T, 3) integer vertex indices in [0, n_vertices)."""
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"faces must have shape (T, 3), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be integer vertex indices, got dtype {f.dtype}")
    if f.size and (f.min() < 0 or f.max() >= n_vertices):
        raise ValueError(
            f"faces index vertices in [{f.min()}, {f.max()}], allowed [0, {n_vertices - 1}]"
        )
    return f
