"""Geometry of the scope image's extra marks: the ROI's outline and the error arrows. Pure numpy.

The outline is the ROI's boundary on the mesh (the edges of ROI triangles that only one ROI
triangle has), chained into closed loops once per episode (:func:`boundary_loops`), then
projected each overlay frame: where the surface is now (the true outline) and where the rest
surface appears from the reference pose gamma(t) (the reference outline).
"""

from __future__ import annotations

import numpy as np


def boundary_loops(faces: np.ndarray, mask: np.ndarray, min_len: int = 4) -> list[np.ndarray]:
    """Closed vertex loops (each (k + 1,) ids, the first repeated last) around the region of
    the (F, 3) ``faces`` whose three corners are in ``mask`` (M,); loops shorter than
    ``min_len`` vertices are left out."""
    F = np.asarray(faces)
    F = F[np.asarray(mask, bool)[F].all(axis=1)]
    if not len(F):
        return []
    E = np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1)
    uniq, count = np.unique(E, axis=0, return_counts=True)
    edges = uniq[count == 1]
    nbr: dict[int, list[int]] = {}
    for a, b in edges:
        nbr.setdefault(int(a), []).append(int(b))
        nbr.setdefault(int(b), []).append(int(a))
    seen: set[tuple[int, int]] = set()
    loops = []
    for a0, b0 in edges:
        a0, b0 = int(a0), int(b0)
        if (a0, b0) in seen:
            continue
        loop, prev, cur = [a0], a0, b0
        seen.update({(a0, b0), (b0, a0)})
        while cur != a0 and len(loop) <= len(edges):
            loop.append(cur)
            nxt = next((n for n in nbr[cur] if n != prev and (cur, n) not in seen), None)
            if nxt is None:
                break
            seen.update({(cur, nxt), (nxt, cur)})
            prev, cur = cur, nxt
        if len(loop) >= min_len:
            loops.append(np.array(loop + [a0]))
    return loops


def project_px(P_world: np.ndarray, T_world_cam: np.ndarray, fx: float, fy: float, cx: float,
               cy: float, near_m: float = 1e-3) -> np.ndarray:
    """(K, 2) pixels of world points (K, 3) seen from ``T_world_cam`` (OpenCV axes); NaN for
    points nearer than ``near_m`` or behind the camera."""
    T = np.asarray(T_world_cam, float)
    P = (np.asarray(P_world, float) - T[:3, 3]) @ T[:3, :3]
    Z = P[:, 2]
    ok = Z > near_m
    uv = np.full((len(P), 2), np.nan)
    uv[ok, 0] = fx * P[ok, 0] / Z[ok] + cx
    uv[ok, 1] = fy * P[ok, 1] / Z[ok] + cy
    return uv


def strips_of(uv: np.ndarray) -> list[np.ndarray]:
    """A projected loop (k, 2) cut into strips of finite points (NaN breaks it)."""
    ok = np.isfinite(uv).all(axis=1)
    out, start = [], None
    for i, good in enumerate(np.r_[ok, False]):
        if good and start is None:
            start = i
        elif not good and start is not None:
            if i - start >= 2:
                out.append(np.asarray(uv[start:i], np.float32))
            start = None
    return out


def error_arrows(uv_tracked: np.ndarray, uv_ref: np.ndarray, keep: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(origins (K, 2), vectors (K, 2)) px from the tracked to the reference pixels of the
    vertices ``keep`` (N,) with both finite."""
    a, b = np.asarray(uv_tracked, float), np.asarray(uv_ref, float)
    k = np.asarray(keep, bool) & np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    return a[k].astype(np.float32), (b[k] - a[k]).astype(np.float32)
