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


def as_finite(a, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``a`` as a finite float array (of ``shape`` if given); ValueError naming ``name``."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array, got {a!r}") from exc
    if shape is not None and arr.shape != shape:
        # A vector given as a (1, n) or (n, 1) array is accepted, as numpy's reshape would.
        if arr.size != int(np.prod(shape)):
            raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
        arr = arr.reshape(shape)
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (no NaN or inf), got {arr.tolist()}")
    return arr


def as_inverse_depth_plane(plane, name: str = "plane") -> np.ndarray:
    """(3,) finite (A, B, C) of ``1/Z = A x + B y + C`` that is not the plane at infinity."""
    p = as_finite(plane, name, (3,))
    if not p.any():
        raise ValueError(
            f"{name} = (0, 0, 0) is the plane at infinity (1/Z = 0 on every ray, no finite depth); "
            f"allowed: (A, B, C) with 1/Z = A x + B y + C > 0 at every vertex of the region"
        )
    return p


def check_plane_in_front(
    plane: np.ndarray, xy: np.ndarray, name: str = "plane", where: str = "vertex"
) -> np.ndarray:
    """The plane's inverse depth ``1/Z = A x + B y + C`` (N,) on the rays ``(x, y, 1)`` of ``xy``;
    ValueError unless it is > 0 on every ray (the region lies in front of the camera).

    1/Z is affine in (x, y), so > 0 at the vertices means > 0 over their convex hull: the whole
    region is in front of the camera.
    """
    iz = plane[0] * xy[:, 0] + plane[1] * xy[:, 1] + plane[2]
    bad = ~(iz > 0.0)
    if bad.any():
        idx = np.flatnonzero(bad)
        raise ValueError(
            f"{name} (A, B, C) = {plane.tolist()} puts the region behind the camera or at "
            f"infinity: 1/Z = A x + B y + C must be > 0 at every {where} (depth Z > 0 along its "
            f"ray), got 1/Z = {iz[idx[:3]].tolist()} at {where} {idx[:10].tolist()}"
        )
    return iz
