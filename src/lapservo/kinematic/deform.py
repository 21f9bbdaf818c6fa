"""Analytic deformations and measurement noise for the kinematic thesis experiments (pure numpy).

Every function returns new arrays (inputs are never modified). Positions are in metres; the
thesis's own numbers (0.5 m bump, 250 mm polygon shear, 6 mm / 22 mm liver displacements) are the
defaults of the chapter modules in :mod:`lapservo.replicate`, not of these functions.
"""

from __future__ import annotations

import numpy as np


def _points(V: np.ndarray, name: str = "vertices") -> np.ndarray:
    V = np.asarray(V, dtype=float)
    if V.ndim != 2 or V.shape[1] != 3 or not np.isfinite(V).all():
        raise ValueError(f"{name} must be a finite (N, 3) array in metres, got shape {V.shape}")
    return V


def gaussian_bump_z(
    V: np.ndarray,
    height_m: float,
    sigma_m: float,
    center_xy_m: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Raise a planar mesh into a Gaussian hill along +z (thesis ch. 4-5 "bump").

    ``z += height_m * exp(-r^2 / (2 sigma_m^2))`` with r the distance in (x, y) to
    ``center_xy_m``; the top of the hill moves by exactly ``height_m``.

    Args:
        V: (N, 3) vertices [m]. height_m: peak displacement [m]. sigma_m: hill width [m] (> 0).
    """
    V = _points(V)
    if not sigma_m > 0:
        raise ValueError(f"sigma_m must be > 0 m, got {sigma_m}")
    r2 = (V[:, 0] - center_xy_m[0]) ** 2 + (V[:, 1] - center_xy_m[1]) ** 2
    out = V.copy()
    out[:, 2] += float(height_m) * np.exp(-r2 / (2.0 * sigma_m**2))
    return out


def rigid_transform(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N, 3) points mapped by a (4, 4) rigid transform: ``R p + t``."""
    V = _points(V)
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"expected a (4, 4) transform, got shape {T.shape}")
    return V @ T[:3, :3].T + T[:3, 3]


def affine_deformation(
    V: np.ndarray, M: np.ndarray, origin_m: np.ndarray | None = None
) -> np.ndarray:
    """Non-rigid affine map of thesis appendix A.3: ``P' = o + M (P - o)``.

    ``M`` (3, 3) is the thesis's T(t) = [[Sx, tau_x, delta_x], [tau_y, Sy, delta_y],
    [delta_z, tau_z, Sz]] (stretches on the diagonal, shears off it); ``o`` (3,) the fixed point.
    """
    V = _points(V)
    M = np.asarray(M, dtype=float)
    if M.shape != (3, 3) or not np.isfinite(M).all():
        raise ValueError(f"affine matrix must be a finite (3, 3) array, got shape {M.shape}")
    o = np.zeros(3) if origin_m is None else np.asarray(origin_m, dtype=float).reshape(3)
    return o + (V - o) @ M.T


def nearest_vertices(V: np.ndarray, center_m: np.ndarray, count: int) -> np.ndarray:
    """Ids (count,) of the ``count`` vertices closest to ``center_m`` (3,), nearest first."""
    V = _points(V)
    if not 1 <= int(count) <= V.shape[0]:
        raise ValueError(f"count must be in [1, {V.shape[0]}], got {count}")
    d = np.linalg.norm(V - np.asarray(center_m, dtype=float).reshape(3), axis=1)
    return np.argsort(d, kind="stable")[: int(count)]


def region_displacement(
    V: np.ndarray,
    moving_ids: np.ndarray,
    displacement_m: np.ndarray,
    *,
    pinned_ids: np.ndarray | None = None,
    profile: str = "uniform",
    blend_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Displace a region of a mesh (the thesis's liver deformations, ch. 5.8.2).

    Profiles:
      - ``"uniform"`` (the thesis's "linear" deformation): every moving vertex moves by
        ``displacement_m``; vertices within ``blend_m`` of the region follow with a factor
        decreasing linearly to 0 with their distance to it, so no triangle tears.
      - ``"smooth"`` (the thesis's "non-linear" deformation): factor ``(1 - (r/r_max)^2)^2`` with r
        the distance to the moving vertex nearest the region's centroid and r_max the farthest
        moving vertex, so that vertex moves by the full ``displacement_m`` and the rim by ~0.

    Pinned vertices (the thesis's fixed lower posterior part) never move.

    Args:
        V: (N, 3) rest vertices [m]. moving_ids: (K,) vertex ids. displacement_m: (3,) [m].

    Returns:
        (deformed vertices (N, 3), per-vertex factor (N,) in [0, 1]).
    """
    V = _points(V)
    ids = np.asarray(moving_ids, dtype=int).reshape(-1)
    if ids.size == 0 or ids.min() < 0 or ids.max() >= V.shape[0]:
        raise ValueError(f"moving_ids must be non-empty vertex ids in [0, {V.shape[0]})")
    d = np.asarray(displacement_m, dtype=float).reshape(3)
    factor = np.zeros(V.shape[0])
    if profile == "uniform":
        factor[ids] = 1.0
        if blend_m > 0:
            others = np.setdiff1d(np.arange(V.shape[0]), ids)
            # Distance of each other vertex to the nearest moving vertex (chunked to bound memory).
            dist = np.empty(others.size)
            for k in range(0, others.size, 2048):
                chunk = V[others[k : k + 2048]]
                dist[k : k + 2048] = np.sqrt(
                    ((chunk[:, None, :] - V[ids][None, :, :]) ** 2).sum(-1).min(axis=1)
                )
            factor[others] = np.clip(1.0 - dist / blend_m, 0.0, 1.0)
    elif profile == "smooth":
        c = V[ids].mean(axis=0)
        c = V[ids[np.argmin(np.linalg.norm(V[ids] - c, axis=1))]]  # peak on a vertex
        r = np.linalg.norm(V[ids] - c, axis=1)
        r_max = max(float(r.max()), 1e-12)
        factor[ids] = (1.0 - np.clip(r / r_max, 0.0, 1.0) ** 2) ** 2
    else:
        raise ValueError(f"profile must be 'uniform' or 'smooth', got {profile!r}")
    if pinned_ids is not None:
        factor[np.asarray(pinned_ids, dtype=int)] = 0.0
    return V + factor[:, None] * d, factor


def add_pixel_noise(
    xy: np.ndarray, sigma_px: float, f_px: float, rng: np.random.Generator
) -> np.ndarray:
    """Add centred Gaussian image noise of ``sigma_px`` pixels to normalized coordinates (N, 2)."""
    xy = np.asarray(xy, dtype=float)
    if sigma_px < 0 or not f_px > 0:
        raise ValueError(f"need sigma_px >= 0 and f_px > 0, got {sigma_px}, {f_px}")
    if sigma_px == 0:
        return xy.copy()
    return xy + rng.normal(0.0, sigma_px / f_px, size=xy.shape)
