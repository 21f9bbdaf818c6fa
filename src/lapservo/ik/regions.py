"""Keep-out regions for :class:`lapservo.ik.KeepOutLimit`: half-spaces, balls, ellipsoids.

Each region gives a signed distance (positive on the allowed side) and its gradient, and can be
re-expressed in another frame. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HalfSpace:
    """Allowed side ``normal . (p - point) >= 0`` (world frame, metres). ``normal`` is unit."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        """(distance to the boundary, positive when allowed; its gradient (3,))."""
        n = np.asarray(self.normal, float)
        n = n / np.linalg.norm(n)
        return float(n @ (np.asarray(p) - np.asarray(self.point, float))), n

    def transformed(self, T: np.ndarray) -> HalfSpace:
        """This region in another frame: ``T`` maps world points into that frame."""
        return HalfSpace(
            tuple(T[:3, :3] @ np.asarray(self.point, float) + T[:3, 3]),
            tuple(T[:3, :3] @ np.asarray(self.normal, float)),
        )


@dataclass(frozen=True)
class Sphere:
    """Forbidden ball ``|p - center| < radius`` (world frame, metres)."""

    center: tuple[float, float, float]
    radius: float

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        d = np.asarray(p) - np.asarray(self.center, float)
        r = float(np.linalg.norm(d))
        grad = d / r if r > 1e-12 else np.array([0.0, 0.0, 1.0])
        return r - float(self.radius), grad

    def transformed(self, T: np.ndarray) -> Sphere:
        return Sphere(tuple(T[:3, :3] @ np.asarray(self.center, float) + T[:3, 3]), self.radius)


@dataclass(frozen=True)
class Ellipsoid:
    """Forbidden ellipsoid ``|diag(1/radii) R^T (p - center)| < 1`` (world frame, metres).

    ``R`` (3, 3) holds the principal axes as columns. Signed distance used:
    ``phi = r_min (k - 1)`` with ``k`` that scaled norm: exact along the smallest axis and never
    more than the true distance outside (the norm grows at most ``1 / r_min`` per metre), so
    ``phi >= margin`` guarantees the true clearance; along the longest axis the scope stops up to
    ``r_max / r_min`` times the margin away.
    """

    center: tuple[float, float, float]
    radii: tuple[float, float, float]
    R: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def enclosing(cls, points: np.ndarray, pad_m: float = 0.0) -> Ellipsoid:
        """Smallest ellipsoid along the points' principal axes (PCA) that contains all of
        ``points`` (N, 3), grown by ``pad_m`` on every radius (e.g. around the liver)."""
        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 4:
            raise ValueError(f"points must be (N >= 4, 3), got shape {P.shape}")
        c = P.mean(axis=0)
        _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
        R = Vt.T
        if np.linalg.det(R) < 0:
            R[:, 2] *= -1
        local = (P - c) @ R
        half = np.abs(local).max(axis=0)
        k = np.linalg.norm(local / half, axis=1).max()  # scale that makes every point inside
        radii = half * k + float(pad_m)
        return cls(tuple(c), tuple(radii), tuple(map(tuple, R)))

    def signed_distance(self, p: np.ndarray) -> tuple[float, np.ndarray]:
        R, r = np.asarray(self.R, float), np.asarray(self.radii, float)
        y = R.T @ (np.asarray(p) - np.asarray(self.center, float)) / r
        k = float(np.linalg.norm(y))
        r_min = float(r.min())
        if k < 1e-12:
            return -r_min, R[:, int(np.argmin(r))]
        grad = r_min * (R @ (y / r)) / k
        return r_min * (k - 1.0), grad

    def transformed(self, T: np.ndarray) -> Ellipsoid:
        R = T[:3, :3] @ np.asarray(self.R, float)
        c = T[:3, :3] @ np.asarray(self.center, float) + T[:3, 3]
        return Ellipsoid(tuple(c), self.radii, tuple(map(tuple, R)))


Region = HalfSpace | Sphere | Ellipsoid
