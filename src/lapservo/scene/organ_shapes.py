"""Concave organ surfaces generated in code, not star-shaped: test and demo organs for the
general soft-body build (:mod:`lapservo.scene.liver_flex`).

- :func:`notched_liver_mesh`: the generated liver with a deep umbilical fissure cut into its
  inferior border between the lobes (the hilum notch of a real liver).
- :func:`kidney_bean_mesh`: a kidney-like bean, an ellipsoid bent through 200 degrees with a
  dent (the renal hilum) on its concave side.

Both are closed, outward and embedded (no self-intersections): each is the unit sphere's
Fibonacci lattice mapped by an injective map, triangulated by the sphere's convex hull, like the
generated liver. Both return ``(vertices (N, 3) metres, faces (F, 3))`` in the liver frame's
axes; write them with trimesh to get a file for ``liver.source``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from lapservo.scene.liver import fibonacci_sphere, generate_liver_mesh


def _sphere(n: int) -> tuple[np.ndarray, np.ndarray]:
    S = fibonacci_sphere(n)
    F = np.asarray(ConvexHull(S).simplices, np.int64)
    e = np.cross(S[F[:, 1]] - S[F[:, 0]], S[F[:, 2]] - S[F[:, 0]])
    flip = np.einsum("ij,ij->i", e, S[F].mean(axis=1)) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return S, F


def notched_liver_mesh(n_vertices: int = 2000, depth: float = 1.2,
                       width: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """The generated liver (21 x 16 x 11 cm) with a fissure ``depth`` deep (unit-less, see
    :func:`lapservo.scene.liver.generate_liver_mesh`; 1.2 reaches ~70 % of the height at the
    notch). At 2,000 vertices the fissure is resolved without self-intersections; about a third
    of the vertices are hidden from the centre."""
    m = generate_liver_mesh(n_vertices, notch=depth, notch_width=width)
    return m.vertices.copy(), m.faces.copy()


def kidney_bean_mesh(n_vertices: int = 1200, size_m=(0.11, 0.06, 0.035),
                     bend_deg: float = 200.0) -> tuple[np.ndarray, np.ndarray]:
    """A kidney-like bean of bounding box ``size_m`` (adult kidney: 11 x 6 x 3.5 cm): an
    ellipsoid bent through ``bend_deg`` around +z, its concave side dented (the hilum). The
    bend is polar coordinates of a triangular map, hence injective; the centroid lies outside
    the organ."""
    S, F = _sphere(int(n_vertices))
    a, b, c = S.T
    half = np.radians(bend_deg) / 2.0
    R = 1.0
    hilum = 0.35 * np.exp(-((a / 0.35) ** 2))
    bb = np.where(b > 0, b * (1.0 - hilum), b)  # b > 0: the inner (concave) side
    rho = R - 0.45 * R * bb
    th = half * a
    z = 0.35 * R * c * (1.0 - 0.3 * a * a)
    V = np.column_stack([rho * np.sin(th), -(R - rho * np.cos(th)), z])
    V -= (V.min(axis=0) + V.max(axis=0)) / 2.0
    V *= np.asarray(size_m, float) / np.ptp(V, axis=0)
    # The map reverses orientation (the radius decreases with b): faces back outward.
    return V, F[:, [0, 2, 1]]
