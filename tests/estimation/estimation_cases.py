"""Synthetic cases for the estimator tests: the project's generated liver, a bend and a push,
a pinhole camera ~120 mm away at 320x240, ~80 tracked vertices (tests may import scene code)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.estimation.base import (
    EstimatorInput,
    NormalOperator,
    RestSurface,
    project_all,
    visibility,
)
from lapservo.geometry import look_at, so3_exp
from lapservo.scene.liver import generate_liver_mesh

CAMERA = PinholeCamera(320, 240, 45.0)


@dataclass
class Case:
    rest: RestSurface
    T_world_cam: np.ndarray
    V_true: np.ndarray        # (M, 3) deformed surface
    ids: np.ndarray           # (N,) tracked vertex ids
    uv: np.ndarray            # (N, 2) their exact projections
    visible: np.ndarray       # (M,) true visibility
    untracked: np.ndarray     # (U,) visible vertices near the view centre that are not tracked
    depth_m: np.ndarray       # (H, W) z-depth image of the deformed surface (splatted)


_MESH: dict = {}


def rest_surface(n_vertices: int = 1500) -> tuple[RestSurface, np.ndarray]:
    """(rest surface of the generated liver, the ROI centre's outward normal)."""
    if n_vertices not in _MESH:
        mesh = generate_liver_mesh(n_vertices, seed=0)
        roi = np.zeros(mesh.n_vertices, bool)
        roi[mesh.regions["superior_medial"]] = True
        _MESH[n_vertices] = (RestSurface(mesh.vertices, mesh.faces, roi), mesh.vertex_normals())
    rest, normals = _MESH[n_vertices]
    return rest, normals


def camera_pose(rest: RestSurface, normals: np.ndarray, distance_m: float = 0.12) -> np.ndarray:
    """A camera ``distance_m`` from the ROI centre along its mean normal, slightly oblique."""
    roi = rest.roi_mask
    p0 = rest.V_world_m[roi].mean(axis=0)
    n0 = normals[roi].mean(axis=0)
    n0 /= np.linalg.norm(n0)
    eye = p0 + distance_m * (so3_exp([0.15, -0.1, 0.0]) @ n0)
    return look_at(eye, p0, up=(0.0, 1.0, 0.0))


def push(V: np.ndarray, centre: np.ndarray, direction: np.ndarray, depth_m: float, radius_m: float):
    """(M, 3) V pushed by ``depth_m`` along ``direction`` with a Gaussian profile of ``radius_m``."""
    w = np.exp(-np.sum((V - centre) ** 2, axis=1) / (2 * radius_m**2))
    return V + depth_m * w[:, None] * (direction / np.linalg.norm(direction))


def bend(V: np.ndarray, x0: float, angle_rad: float, width_m: float = 0.04):
    """(M, 3) V with the part beyond x = x0 bent about the y axis through x0 (smooth blend)."""
    s = np.clip((V[:, 0] - x0) / width_m, 0.0, 1.0)
    s = s * s * (3 - 2 * s)
    out = V.copy()
    pivot = np.array([x0, 0.0, 0.0])
    for i in np.flatnonzero(s > 0):
        out[i] = so3_exp([0.0, angle_rad * s[i], 0.0]) @ (V[i] - pivot) + pivot
    return out


def rigid(V: np.ndarray, w=(0.02, -0.03, 0.015), t=(0.004, -0.006, 0.003)):
    """(M, 3) V rotated by exp(w) about its centroid and translated by t (m)."""
    c = V.mean(axis=0)
    return (V - c) @ so3_exp(w).T + c + np.asarray(t)


def splat_depth(V: np.ndarray, T: np.ndarray, camera: PinholeCamera, vis: np.ndarray, faces):
    """(H, W) z-depth image of the visible triangles, rasterised at their pixel centres."""
    uv, P = project_all(V, T, camera)
    D = np.full((camera.height, camera.width), np.inf)
    jj, ii = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    for f in faces[vis[faces].any(axis=1)]:
        a, b, c = uv[f]
        if not np.isfinite(uv[f]).all():
            continue
        lo = np.floor(np.minimum(np.minimum(a, b), c)).astype(int)
        hi = np.ceil(np.maximum(np.maximum(a, b), c)).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [camera.width - 1, camera.height - 1])
        if (hi < lo).any():
            continue
        px = jj[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1].astype(float)
        py = ii[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1].astype(float)
        m = np.array([[b[0] - a[0], c[0] - a[0]], [b[1] - a[1], c[1] - a[1]]])
        det = np.linalg.det(m)
        if abs(det) < 1e-12:
            continue
        inv = np.linalg.inv(m)
        l1 = inv[0, 0] * (px - a[0]) + inv[0, 1] * (py - a[1])
        l2 = inv[1, 0] * (px - a[0]) + inv[1, 1] * (py - a[1])
        inside = (l1 >= 0) & (l2 >= 0) & (l1 + l2 <= 1)
        # perspective-correct depth: interpolate 1/Z
        iz = (1 - l1 - l2) / P[f[0], 2] + l1 / P[f[1], 2] + l2 / P[f[2], 2]
        z = np.where(inside, 1.0 / iz, np.inf)
        sub = D[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
        np.minimum(sub, z, out=sub)
    D[~np.isfinite(D)] = 0.0
    return D


def make_case(kind: str = "push", n_vertices: int = 1500, n_tracked: int = 80, seed: int = 0,
              distance_m: float = 0.12, with_depth: bool = False) -> Case:
    """A deformed liver seen by the camera: ``kind`` 'rigid', 'push', 'bend' or 'push+bend'
    (each non-rigid one with a small rigid motion on top)."""
    rest, normals = rest_surface(n_vertices)
    V0 = rest.V_world_m
    T = camera_pose(rest, normals, distance_m)
    roi = rest.roi_mask
    V = V0.copy()
    if "push" in kind:
        p0 = V0[roi].mean(axis=0)
        V = push(V, p0, -normals[roi].mean(axis=0), 0.015, 0.03)
    if "bend" in kind:
        V = bend(V, 0.02, 0.25)
    V = rigid(V)
    nrm = NormalOperator(rest.faces, len(V))
    uv, P = project_all(V, T, CAMERA)
    vis = visibility(uv, P, nrm(V), T, CAMERA, zbuffer_cell_px=4.0, zbuffer_tol_m=0.003)
    rng = np.random.default_rng(seed)
    # tracked: the visible vertices away from the image border, as the tracker's selection
    inner = vis & CAMERA.in_image(np.where(vis[:, None], uv, -1.0), margin_px=12.0)
    cand = np.flatnonzero(inner)
    ids = np.sort(rng.choice(cand, size=min(n_tracked, cand.size), replace=False))
    untracked = np.setdiff1d(np.flatnonzero(vis), ids)
    D = splat_depth(V, T, CAMERA, vis, rest.faces) if with_depth else None
    return Case(rest, T, V, ids, uv[ids], vis, untracked, D)


def frame(case: Case, t_s: float = 0.0, uv: np.ndarray | None = None, depth: bool = False):
    """The case's EstimatorInput at time ``t_s`` (``uv``: noisy pixels instead of exact)."""
    return EstimatorInput(t_s, case.T_world_cam, CAMERA, case.ids,
                          case.uv if uv is None else uv, np.ones(len(case.ids), bool),
                          case.depth_m if depth else None)


def rms_mm(A: np.ndarray, B: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((A - B) ** 2, axis=1))) * 1e3)
