"""Neighbourhoods of tracked vertices, from the mesh topology (or the reference image).

The tracker checks that neighbouring vertices move coherently and re-predicts lost vertices from
their neighbours, so it needs, for each tracked vertex, a few *tracked* neighbours. The tracked
vertices are a sparse subset of the mesh, so mesh one-rings rarely contain other tracked vertices.
:func:`tracked_neighbours` uses a graph Voronoi partition instead: each mesh vertex is labelled
with its nearest tracked vertex (breadth-first, in mesh edges), and two tracked vertices are
neighbours when their cells touch. This is the mesh analogue of a Delaunay graph and never links
vertices across a fold that is far apart on the surface. Pure numpy + OpenCV.
"""

from __future__ import annotations

from collections import deque

import cv2
import numpy as np


def _vertex_adjacency(faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Undirected edge lists per vertex for (F, 3) triangles."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.concatenate([e, e[:, ::-1]])
    e = np.unique(e, axis=0)
    order = np.argsort(e[:, 0], kind="stable")
    e = e[order]
    splits = np.searchsorted(e[:, 0], np.arange(n_vertices + 1))
    return [e[splits[i] : splits[i + 1], 1] for i in range(n_vertices)]


def voronoi_neighbours(vertex_ids: np.ndarray, faces: np.ndarray) -> list[set[int]]:
    """Graph-Voronoi adjacency of ``vertex_ids`` (N,) on the mesh ``faces`` (F, 3).

    Returns a list of N sets of indices *into vertex_ids* (not mesh ids).
    """
    n_mesh = int(max(faces.max(), vertex_ids.max())) + 1
    adj = _vertex_adjacency(faces, n_mesh)
    label = np.full(n_mesh, -1, dtype=np.int64)
    queue: deque[int] = deque()
    for k, v in enumerate(vertex_ids):
        label[v] = k
        queue.append(int(v))
    while queue:
        v = queue.popleft()
        lv = label[v]
        for w in adj[v]:
            if label[w] < 0:
                label[w] = lv
                queue.append(int(w))
    nbrs: list[set[int]] = [set() for _ in range(len(vertex_ids))]
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    la, lb = label[e[:, 0]], label[e[:, 1]]
    cross = (la != lb) & (la >= 0) & (lb >= 0)
    for a, b in zip(la[cross].tolist(), lb[cross].tolist(), strict=True):
        nbrs[a].add(b)
        nbrs[b].add(a)
    return nbrs


def delaunay_neighbours(uv_px: np.ndarray) -> list[set[int]]:
    """Delaunay adjacency of (N, 2) image points (OpenCV Subdiv2D), indices into ``uv_px``."""
    uv = np.asarray(uv_px, dtype=np.float64)
    n = uv.shape[0]
    nbrs: list[set[int]] = [set() for _ in range(n)]
    if n < 2:
        return nbrs
    lo = uv.min(axis=0) - 10.0
    hi = uv.max(axis=0) + 10.0
    sub = cv2.Subdiv2D((float(lo[0]), float(lo[1]), float(hi[0] - lo[0]), float(hi[1] - lo[1])))
    key = {}
    for k, (u, v) in enumerate(uv):
        sub.insert((float(u), float(v)))
        key.setdefault((round(float(np.float32(u)), 3), round(float(np.float32(v)), 3)), k)
    for tri in sub.getTriangleList():
        ks = [
            key.get((round(float(tri[2 * i]), 3), round(float(tri[2 * i + 1]), 3)))
            for i in range(3)
        ]
        for i in range(3):
            a_, b_ = ks[i], ks[(i + 1) % 3]
            if a_ is not None and b_ is not None and a_ != b_:
                nbrs[a_].add(b_)
                nbrs[b_].add(a_)
    return nbrs


def tracked_neighbours(
    vertex_ids: np.ndarray,
    uv0_px: np.ndarray,
    faces: np.ndarray | None = None,
    max_neighbours: int = 8,
    min_neighbours: int = 4,
    max_edge_factor: float = 3.0,
) -> np.ndarray:
    """Neighbour table (N, max_neighbours) of indices into the tracked set, -1 padded.

    Args:
        vertex_ids: (N,) mesh ids of the tracked vertices.
        uv0_px: (N, 2) their pixel positions in the reference frame.
        faces: (F, 3) mesh triangles; None -> Delaunay graph of ``uv0_px``.
        max_neighbours: table width; the nearest (in the reference image) are kept.
        min_neighbours: vertices with fewer graph neighbours get their nearest image
            neighbours added (local-affine fits need at least 3).
        max_edge_factor: graph edges longer, in the reference image, than this many times the
            median edge length are dropped (cells meeting behind the silhouette).
    """
    uv0 = np.asarray(uv0_px, dtype=float)
    n = uv0.shape[0]
    if faces is not None:
        sets = voronoi_neighbours(np.asarray(vertex_ids, dtype=np.int64), faces)
    else:
        sets = delaunay_neighbours(uv0)
    lengths = [np.linalg.norm(uv0[list(s)] - uv0[i], axis=1) for i, s in enumerate(sets) if s]
    med = float(np.median(np.concatenate(lengths))) if lengths else 1.0
    table = np.full((n, max_neighbours), -1, dtype=np.int64)
    d_all = np.linalg.norm(uv0[:, None, :] - uv0[None, :, :], axis=2) if n <= 4000 else None
    for i in range(n):
        cand = np.array(sorted(sets[i]), dtype=np.int64)
        if cand.size:
            d = np.linalg.norm(uv0[cand] - uv0[i], axis=1)
            keep = d <= max_edge_factor * med
            cand, d = cand[keep], d[keep]
            cand = cand[np.argsort(d, kind="stable")]
        if cand.size < min_neighbours and n > 1:
            d_i = d_all[i] if d_all is not None else np.linalg.norm(uv0 - uv0[i], axis=1)
            order = np.argsort(d_i, kind="stable")
            extra = [j for j in order[1 : min_neighbours + 1 + cand.size] if j not in set(cand)]
            cand = np.concatenate([cand, np.array(extra, dtype=np.int64)])[
                : max(min_neighbours, cand.size)
            ]
        cand = cand[:max_neighbours]
        table[i, : cand.size] = cand
    return table
