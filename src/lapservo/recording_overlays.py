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


# ---------------------------------------------------------------- kept to the image's bounds
# The scope panel is pinned to the image, but the viewer widens it to the panel's aspect: a
# mark outside the image would be drawn in that margin, beside the picture. Marks are cut at
# the image's border instead (points dropped, segments clipped).

def inside_image(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(K,) bool: the pixels (K, 2) within the image of ``size`` (W, H), border included."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    w, h = float(size[0]), float(size[1])
    with np.errstate(invalid="ignore"):
        return (uv[:, 0] >= 0) & (uv[:, 0] <= w) & (uv[:, 1] >= 0) & (uv[:, 1] <= h)


def clip_segments(a: np.ndarray, b: np.ndarray, size: tuple[int, int]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segments a -> b ((K, 2) px each) cut to the image of ``size`` (W, H) (Liang-Barsky):
    (a', b', keep (K,)); a segment wholly outside (or with a non-finite end) is not kept."""
    a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
    d = b - a
    t0, t1 = np.zeros(len(a)), np.ones(len(a))
    keep = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    for p, q in ((-d[:, 0], a[:, 0]), (d[:, 0], float(size[0]) - a[:, 0]),
                 (-d[:, 1], a[:, 1]), (d[:, 1], float(size[1]) - a[:, 1])):
        par = p == 0
        keep &= ~(par & (q < 0))  # parallel to this border and outside it
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(par, 0.0, q / np.where(par, 1.0, p))
        t0 = np.where(~par & (p < 0), np.maximum(t0, r), t0)
        t1 = np.where(~par & (p > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return a + t0[:, None] * d, a + t1[:, None] * d, keep


def clip_strip(uv: np.ndarray, size: tuple[int, int]) -> list[np.ndarray]:
    """A line strip (k, 2) px cut to the image of ``size`` (W, H): the strips (each (j, 2),
    float32, j >= 2) of its parts inside."""
    uv = np.asarray(uv, float)
    if len(uv) < 2:
        return []
    if inside_image(uv, size).all():  # the usual case: nothing to cut
        return [uv.astype(np.float32)]
    a, b, keep = clip_segments(uv[:-1], uv[1:], size)
    idx = np.flatnonzero(keep)
    if not len(idx):
        return []
    start_cut = (a[idx] != uv[idx]).any(axis=1)
    end_cut = (b[idx] != uv[idx + 1]).any(axis=1)
    # a kept segment goes on the strip before it when it follows it, uncut at their joint
    joins = (np.diff(idx) == 1) & ~end_cut[:-1] & ~start_cut[1:]
    out = []
    for run in np.split(np.arange(len(idx)), np.flatnonzero(~joins) + 1):
        seg = idx[run]
        out.append(np.concatenate([a[seg[:1]], b[seg]]).astype(np.float32))
    return out


def clip_triangles(tri_uv: np.ndarray, colors: np.ndarray, size: tuple[int, int]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (T, 3, 2) px with colours (T, C) as closed strips cut to the image of
    ``size`` (W, H): (strips (S, 4, 2) float32, colours (S, C)). A triangle inside stays one
    closed strip; of one across the border, each edge's part inside becomes a strip of its
    own, padded to 4 points by repeating its end (one array for all: Rerun's fast path)."""
    tri = np.asarray(tri_uv, float).reshape(-1, 3, 2)
    colors = np.asarray(colors)
    closed = np.concatenate([tri, tri[:, :1]], axis=1)
    whole = inside_image(tri.reshape(-1, 2), size).reshape(len(tri), 3).all(axis=1)
    if whole.all():
        return closed.astype(np.float32), colors
    cut = closed[~whole]
    a, b, keep = clip_segments(cut[:, :3].reshape(-1, 2), cut[:, 1:].reshape(-1, 2), size)
    edges = np.stack([a[keep], b[keep], b[keep], b[keep]], axis=1)
    edge_colors = np.repeat(colors[~whole], 3, axis=0)[keep]
    return (np.concatenate([closed[whole], edges]).astype(np.float32),
            np.concatenate([colors[whole], edge_colors]))


def clip_arrows(origins: np.ndarray, vectors: np.ndarray, size: tuple[int, int]
                ) -> tuple[np.ndarray, np.ndarray]:
    """Arrows (origins (K, 2), vectors (K, 2) px) whose origin is in the image of ``size``,
    their tips cut at its border."""
    o, v = np.asarray(origins, float).reshape(-1, 2), np.asarray(vectors, float).reshape(-1, 2)
    if inside_image(np.r_[o, o + v], size).all():  # the usual case: nothing to cut
        return o.astype(np.float32), v.astype(np.float32)
    a, b, keep = clip_segments(o, o + v, size)
    keep &= inside_image(o, size)
    return a[keep].astype(np.float32), (b[keep] - a[keep]).astype(np.float32)
