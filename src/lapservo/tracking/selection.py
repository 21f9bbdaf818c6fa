"""Which vertices to track: a well-spread subset of the surface vertices visible in the reference.

:func:`select_vertices` projects the (rest) mesh into the reference frame, keeps the vertices
that are visible (in front, facing the camera, not occluded), away from the image border and
from the liver silhouette (a tracking window straddling the silhouette mixes two motions), and
on enough texture; then takes ``count`` of them by farthest-point sampling in the image, so the
triangles the controller builds on them cover the visible liver evenly. Deterministic.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from lapservo.scene.ground_truth import project_vertices
from lapservo.scene.liver import vertex_normals
from lapservo.tracking.oracle import surface_points


def farthest_point_subset(
    uv_px: np.ndarray, count: int, start_px: np.ndarray | None = None
) -> np.ndarray:
    """Greedy farthest-point sampling of ``count`` of the (M, 2) points -> (count,) indices.

    The first point is the one nearest ``start_px`` (default: the centroid). Returns all M
    indices (in sampling order) if ``count >= M``.
    """
    uv = np.asarray(uv_px, dtype=float)
    m = uv.shape[0]
    if count <= 0:
        raise ValueError(f"count must be >= 1, got {count}")
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    start = uv.mean(axis=0) if start_px is None else np.asarray(start_px, dtype=float)
    first = int(np.argmin(np.linalg.norm(uv - start, axis=1)))
    chosen = [first]
    d = np.linalg.norm(uv - uv[first], axis=1)
    for _ in range(min(count, m) - 1):
        nxt = int(np.argmax(d))
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(uv - uv[nxt], axis=1))
    return np.asarray(chosen, dtype=np.int64)


def texture_strength(gray: np.ndarray, uv_px: np.ndarray, win_px: int = 15) -> np.ndarray:
    """(M,) smallest eigenvalue of the structure tensor (Shi-Tomasi) at (M, 2) pixels.

    Larger means better conditioned for Lucas-Kanade.
    """
    ev = cv2.cornerMinEigenVal(gray, blockSize=max(3, win_px | 1), ksize=3)
    h, w = gray.shape
    iu = np.clip(np.rint(uv_px[:, 0]).astype(int), 0, w - 1)
    iv = np.clip(np.rint(uv_px[:, 1]).astype(int), 0, h - 1)
    return ev[iv, iu]


def select_vertices(
    vertices_world: np.ndarray,
    faces: np.ndarray,
    frame: Any,
    count: int,
    surface_offset_m: float = 0.0,
    border_px: float = 10.0,
    silhouette_margin_px: int = 8,
    min_texture_quantile: float = 0.1,
    candidate_ids: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Choose ``count`` well-spread, visible, trackable mesh vertices in the reference ``frame``.

    Args:
        vertices_world: (M, 3) world positions of the mesh vertices (metres) at the reference.
        faces: (F, 3) outward-oriented triangles (for the back-facing test).
        frame: the reference :class:`lapservo.render.Frame` (uses ``T_world_cam``, ``camera``,
            ``depth_m``, ``rgb`` and, when present, ``seg_liver``).
        count: number of vertices wanted (fewer are returned if fewer qualify).
        surface_offset_m: rendered surface offset in front of the vertices along their normals
            (flex radius); the returned ``uv0_px`` are those of the offset surface points.
        border_px: minimum distance to the image border.
        silhouette_margin_px: minimum distance to non-liver pixels of ``frame.seg_liver``.
        min_texture_quantile: drop this lower fraction of candidates by texture strength.
        candidate_ids: optional (K,) ids to choose from (e.g. a region); default all vertices.

    Returns:
        ``(vertex_ids (n,), uv0_px (n, 2))`` with n <= count, in sampling order.
    """
    V = np.asarray(vertices_world, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"vertices_world must be (M, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or F.size == 0 or F.min() < 0 or F.max() >= V.shape[0]:
        raise ValueError(f"faces must be (F, 3) indices into {V.shape[0]} vertices")
    if int(count) < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    ids = np.arange(V.shape[0]) if candidate_ids is None else np.asarray(candidate_ids, np.int64)
    if ids.size and (ids.min() < 0 or ids.max() >= V.shape[0]):
        raise ValueError(f"candidate_ids not in the mesh (0..{V.shape[0] - 1})")
    normals = vertex_normals(V, F)
    # Image positions of the rendered surface points (see oracle.py): what the KLT follows.
    uv, vis = project_vertices(
        surface_points(V[ids], normals[ids], surface_offset_m),
        frame.T_world_cam,
        frame.camera,
        depth_m=getattr(frame, "depth_m", None),
        surface_offset_m=surface_offset_m,
        normals_world=normals[ids],
    )
    uv = np.asarray(uv, dtype=float)
    ok = np.asarray(vis, dtype=bool) & frame.camera.in_image(uv, margin_px=border_px)
    seg = getattr(frame, "seg_liver", None)
    if seg is not None and silhouette_margin_px > 0:
        k = 2 * int(silhouette_margin_px) + 1
        inner = cv2.erode(np.asarray(seg, np.uint8), np.ones((k, k), np.uint8)) > 0
        h, w = inner.shape
        iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, w - 1)
        iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, h - 1)
        ok &= inner[iv, iu]
    idx = np.flatnonzero(ok)
    if idx.size and min_texture_quantile > 0:
        gray = cv2.cvtColor(np.asarray(frame.rgb), cv2.COLOR_RGB2GRAY)
        s = texture_strength(gray, uv[idx])
        idx = idx[s >= np.quantile(s, min_texture_quantile)]
    if idx.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    cam = frame.camera
    pick = idx[farthest_point_subset(uv[idx], int(count), np.array([cam.cx, cam.cy]))]
    return ids[pick], uv[pick]
