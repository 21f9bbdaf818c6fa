"""Thesis ch. 5's objects and camera paths: the ch. 4 hill grid, the procedural liver with the
"linear" (6 mm) and "non-linear" (22 mm) deformations, straight and circular paths.

Pure numpy; :mod:`lapservo.replicate.ch5` re-exports these names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.geometry import look_at
from lapservo.kinematic import nearest_vertices, region_displacement
from lapservo.replicate.ch4 import grid_scene, hill_triangles
from lapservo.scene.liver import generate_liver_mesh

#: Liver experiments (ours where the thesis is silent): camera 0.25 m above the liver centre
#: looking along -z (posterior), straight path over 0.16 m of the transverse axis, circle of radius
#: 0.08 m (the thesis's "R = 1" is in its mesh's unstated unit; we scale it to the liver).
LIVER_HEIGHT_M = 0.25
LIVER_STRAIGHT_HALF_M = 0.08
LIVER_CIRCLE_R_M = 0.08
#: Thesis 5.8.2: 6 mm "linear" and 22 mm "non-linear" (825 of 12,226 vertices) along z.
LINEAR_MM = 6.0
NONLINEAR_MM = 22.0
NONLINEAR_VERTICES_OF_12226 = 825


@dataclass
class Scene5:
    """A ch. 5 object: rest and deformed vertices (N, 3), faces (T, 3), a region of interest
    (T,) bool (the hill top / the deformed liver part) and per-triangle deformation (T,) in m."""

    name: str
    V: np.ndarray
    V_def: np.ndarray
    F: np.ndarray
    roi: np.ndarray
    deformation_m: np.ndarray

def bump_scene() -> Scene5:
    V, V_def, F, _ = grid_scene()
    d = np.linalg.norm(V_def - V, axis=1)[F].mean(axis=1)
    return Scene5("bump", V, V_def, F, hill_triangles(V, F), d)

def liver_scene(kind: str, n_vertices: int = 12226, seed: int = 0) -> Scene5:
    """The liver with the thesis's "linear" (6 mm) or "non-linear" (22 mm) deformation along +z."""
    mesh = generate_liver_mesh(n_vertices, seed=seed)
    V, F = mesh.vertices, mesh.faces
    sm = mesh.regions["superior_medial"]
    pinned = mesh.regions["posterior_inferior"]
    if kind == "linear":
        V_def, factor = region_displacement(
            V, sm, [0, 0, LINEAR_MM / 1000.0], pinned_ids=pinned, profile="uniform", blend_m=0.015
        )
    elif kind == "nonlinear":
        count = max(10, round(NONLINEAR_VERTICES_OF_12226 * V.shape[0] / 12226))
        ids = nearest_vertices(V, V[sm].mean(axis=0), count)
        ids = np.setdiff1d(ids, pinned)
        V_def, factor = region_displacement(
            V, ids, [0, 0, NONLINEAR_MM / 1000.0], pinned_ids=pinned, profile="smooth"
        )
    else:
        raise ValueError(f"liver deformation must be 'linear' or 'nonlinear', got {kind!r}")
    d = np.linalg.norm(V_def - V, axis=1)[F].mean(axis=1)
    return Scene5(f"liver_{kind}", V, V_def, F, d > 0.1 * d.max(), d)

def straight_path(x_half_m: float, height_m: float, n: int) -> np.ndarray:
    """(n, 4, 4) poses on x in [-x_half, x_half] at (y = 0, z = height), looking along -z."""
    return np.array(
        [
            look_at(
                np.array([x, 0.0, height_m]), np.array([x, 0.0, 0.0]), up=np.array([0.0, 1.0, 0.0])
            )
            for x in np.linspace(-x_half_m, x_half_m, n)
        ]
    )

def circle_path(R_m: float, height_m: float, n: int) -> np.ndarray:
    """(n, 4, 4) poses on the circle (R cos t, R sin t, height), t in [0, 2 pi), looking along -z."""
    out = []
    for t in np.linspace(0.0, 2 * np.pi, n, endpoint=False):
        p = np.array([R_m * np.cos(t), R_m * np.sin(t), height_m])
        out.append(look_at(p, p - np.array([0.0, 0.0, 1.0]), up=np.array([0.0, 1.0, 0.0])))
    return np.array(out)

def front_facing(V: np.ndarray, F: np.ndarray, cam_pos: np.ndarray) -> np.ndarray:
    """(T,) bool: outward normal points towards the camera (back-face culling)."""
    p = V[F]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    return np.einsum("ij,ij->i", n, cam_pos - p.mean(axis=1)) > 0
