"""The estimator interface: what goes in (what a robot has), what comes out (every vertex).

An estimator sees the rest surface once (:meth:`Estimator.reset`) and one
:class:`EstimatorInput` per frame: the camera pose from the arm's kinematics, the intrinsics,
the tracked pixels with their vertex ids and validity, optionally a depth image. It never sees
the simulator's state (no current vertex positions, flex nodes, forces or drivers); the package
imports nothing of the scene, the loop or the renderer (tests/estimation/test_structure.py).

Frames and units: world points in metres, the OpenCV camera frame of ``T_world_cam`` (x right,
y down, z forward), pixels (u, v) as :class:`lapservo.camera.PinholeCamera`. Pure numpy + scipy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from lapservo.camera import PinholeCamera
from lapservo.errors import EstimatorOutputError, InputError


@dataclass(frozen=True)
class RestSurface:
    """What the robot knows before the operation (M vertices, F triangles).

    V_world_m (M, 3) rest surface points in the world (the loop's ``V_rest``: rendered surface
    points); faces (F, 3) int triangles, counter-clockwise seen from outside; roi_mask (M,) bool.
    """

    V_world_m: np.ndarray
    faces: np.ndarray
    roi_mask: np.ndarray

    def __post_init__(self) -> None:
        V = np.asarray(self.V_world_m, dtype=float)
        F = np.asarray(self.faces)
        roi = np.asarray(self.roi_mask, dtype=bool)
        if V.ndim != 2 or V.shape[1] != 3 or len(V) < 4 or not np.isfinite(V).all():
            raise InputError(f"RestSurface.V_world_m must be finite (M >= 4, 3), got {V.shape}")
        if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0 or F.min() < 0 or F.max() >= len(V):
            raise InputError(
                f"RestSurface.faces must be (F, 3) vertex ids in [0, {len(V)}), got {F.shape}"
            )
        if roi.shape != (len(V),):
            raise InputError(f"RestSurface.roi_mask must be ({len(V)},) bool, got {roi.shape}")
        object.__setattr__(self, "V_world_m", V)
        object.__setattr__(self, "faces", F.astype(np.int64))
        object.__setattr__(self, "roi_mask", roi)


@dataclass(frozen=True)
class EstimatorInput:
    """One frame, what a real robot has (N tracked vertices).

    t_s frame time (s); T_world_cam (4, 4) camera pose from the arm's kinematics (OpenCV axes);
    camera the intrinsics; vertex_ids (N,) tracked vertex ids into the M; uv_px (N, 2) tracked
    pixels; valid (N,) bool; depth_m (H, W) metric depth along the optical axis, or None.
    """

    t_s: float
    T_world_cam: np.ndarray
    camera: PinholeCamera
    vertex_ids: np.ndarray
    uv_px: np.ndarray
    valid: np.ndarray
    depth_m: np.ndarray | None = None


@dataclass(frozen=True)
class SurfaceEstimate:
    """The estimate of every surface vertex this frame (M vertices).

    V_world_m (M, 3) positions (m); sigma_m (M,) 1-sigma uncertainty (m); uv_px (M, 2)
    projections in this frame's camera (NaN behind it); visible (M,) bool: in the image, in
    front of the camera, facing it; V_next_world_m (M, 3) one-frame-ahead prediction or None.
    """

    V_world_m: np.ndarray
    sigma_m: np.ndarray
    uv_px: np.ndarray
    visible: np.ndarray
    V_next_world_m: np.ndarray | None = None


@runtime_checkable
class Estimator(Protocol):
    """A surface estimator: ``reset`` once per episode, ``update`` once per frame."""

    def reset(self, rest: RestSurface, camera: PinholeCamera) -> None: ...

    def update(self, inp: EstimatorInput) -> SurfaceEstimate: ...


# ----------------------------------------------------------------------------- helpers


def check_input(inp: EstimatorInput, n_vertices: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids (N,) int, uv (N, 2), valid (N,) bool) of ``inp``, checked against M vertices.

    Raises InputError naming the field and what is allowed. Invalid or non-finite pixels are
    returned as not valid (their values are not used)."""
    ids = np.asarray(inp.vertex_ids)
    uv = np.asarray(inp.uv_px, dtype=float)
    valid = np.asarray(inp.valid, dtype=bool)
    n = ids.shape[0] if ids.ndim == 1 else -1
    if n < 0 or uv.shape != (n, 2) or valid.shape != (n,):
        raise InputError(
            f"EstimatorInput: vertex_ids (N,), uv_px (N, 2), valid (N,) expected, got "
            f"{ids.shape}, {uv.shape}, {valid.shape}"
        )
    if n and (ids.min() < 0 or ids.max() >= n_vertices):
        raise InputError(f"EstimatorInput.vertex_ids must be in [0, {n_vertices}), got "
                         f"[{ids.min()}, {ids.max()}]")
    T = np.asarray(inp.T_world_cam, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"EstimatorInput.T_world_cam must be a finite (4, 4) pose, got {T.shape}")
    valid = valid & np.isfinite(uv).all(axis=1)
    return ids.astype(np.int64), np.where(valid[:, None], uv, 0.0), valid


class NormalOperator:
    """Area-weighted vertex normals of a fixed triangulation, one sparse product per call."""

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        F = np.asarray(faces, dtype=np.int64)
        self.faces = F
        rows = F.ravel()
        cols = np.repeat(np.arange(len(F)), 3)
        self._A = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n_vertices, len(F)))
        self.last: np.ndarray | None = None  # the normals :func:`make_estimate` computed last
        self._F = tuple(np.ascontiguousarray(F[:, k]) for k in range(3))

    def __call__(self, V: np.ndarray) -> np.ndarray:
        """(M, 3) positions -> (M, 3) unit outward normals (zeros for isolated vertices)."""
        x, y, z = V[:, 0], V[:, 1], V[:, 2]
        F0, F1, F2 = self._F
        ax, ay, az = x[F0], y[F0], z[F0]
        e1x, e1y, e1z = x[F1] - ax, y[F1] - ay, z[F1] - az
        e2x, e2y, e2z = x[F2] - ax, y[F2] - ay, z[F2] - az
        n_f = np.stack([e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x], 1)
        n = self._A @ n_f
        nx, ny, nz = n[:, 0], n[:, 1], n[:, 2]
        n /= np.maximum(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)[:, None]
        return n


def project_all(
    V_world: np.ndarray, T_world_cam: np.ndarray, camera: PinholeCamera, min_depth_m: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """(uv (M, 2) px, NaN where Z <= min_depth_m; P_cam (M, 3) m) of world points."""
    T = np.asarray(T_world_cam, dtype=float)
    P = (np.asarray(V_world, dtype=float) - T[:3, 3]) @ T[:3, :3]
    front = P[:, 2] > min_depth_m
    Z = np.where(front, P[:, 2], 1.0)
    uv = np.stack([camera.fx * P[:, 0] / Z + camera.cx, camera.fy * P[:, 1] / Z + camera.cy], 1)
    uv[~front] = np.nan
    return uv, P


def visibility(
    uv: np.ndarray,
    P_cam: np.ndarray,
    normals_world: np.ndarray,
    T_world_cam: np.ndarray,
    camera: PinholeCamera,
    zbuffer_cell_px: float = 0.0,
    zbuffer_tol_m: float = 0.003,
    min_depth_m: float = 1e-3,
) -> np.ndarray:
    """(M,) bool: in the image, in front of the camera, facing it (``n . (c - P) > 0``) and, with
    ``zbuffer_cell_px > 0``, not behind another estimated vertex in a cell of that size by more
    than ``zbuffer_tol_m`` (a point-splat z-buffer of the estimate itself)."""
    front = P_cam[:, 2] > min_depth_m
    inside = front & camera.in_image(np.where(front[:, None], uv, -1.0))
    R = np.asarray(T_world_cam, dtype=float)[:3, :3]
    n_cam = normals_world @ R  # normals in the camera frame
    facing = np.einsum("ij,ij->i", n_cam, -P_cam) > 0.0
    vis = inside & facing
    if zbuffer_cell_px > 0 and vis.any():
        idx = np.flatnonzero(vis)
        cells = np.floor(uv[idx] / zbuffer_cell_px).astype(np.int64)
        ncol = int(camera.width / zbuffer_cell_px) + 2
        key = (cells[:, 1] + 1) * ncol + cells[:, 0] + 1
        zmin = np.full(key.max() + 1, np.inf)
        np.minimum.at(zmin, key, P_cam[idx, 2])
        vis[idx] = P_cam[idx, 2] <= zmin[key] + zbuffer_tol_m
    return vis


def check_estimate(est: SurfaceEstimate, n_vertices: int, plugin: str) -> SurfaceEstimate:
    """``est`` if its shapes are those of M vertices and its positions finite, else
    EstimatorOutputError naming ``plugin``."""
    M = n_vertices
    V = np.asarray(est.V_world_m)
    ok = (
        V.shape == (M, 3)
        and np.isfinite(V).all()
        and np.shape(est.sigma_m) == (M,)
        and np.shape(est.uv_px) == (M, 2)
        and np.shape(est.visible) == (M,)
        and (est.V_next_world_m is None or np.shape(est.V_next_world_m) == (M, 3))
    )
    if not ok:
        raise EstimatorOutputError(
            f"estimator {plugin} returned V {V.shape}, sigma {np.shape(est.sigma_m)}, uv "
            f"{np.shape(est.uv_px)}, visible {np.shape(est.visible)} for {M} vertices (finite "
            "(M, 3), (M,), (M, 2), (M,) expected)",
            plugin,
        )
    return est


def make_estimate(
    V_world: np.ndarray,
    sigma_m: np.ndarray,
    T_world_cam: np.ndarray,
    camera: PinholeCamera,
    normals: NormalOperator,
    zbuffer_cell_px: float = 0.0,
    V_next_world: np.ndarray | None = None,
) -> SurfaceEstimate:
    """A :class:`SurfaceEstimate` of positions V (M, 3): projections and visibility of the
    estimated surface itself (its own normals) in the camera ``T_world_cam``."""
    uv, P_cam = project_all(V_world, T_world_cam, camera)
    N = normals(V_world)
    vis = visibility(uv, P_cam, N, T_world_cam, camera, zbuffer_cell_px)
    normals.last = N  # the estimate's normals, for the next frame's data association
    return SurfaceEstimate(V_world, np.asarray(sigma_m, float), uv, vis, V_next_world)
