"""The tracked vertex subset of an episode and the triangles the controllers use over it."""

from __future__ import annotations

import numpy as np

from lapservo.geometry import triangle_areas_2d


def select_tracked(
    V: np.ndarray,
    F: np.ndarray,
    frame0,
    roi_ids: np.ndarray,
    n_vertices: int,
    roi_fraction: float,
    surface_offset_m: float,
) -> np.ndarray:
    """Tracked vertex ids: ``roi_fraction`` of the ``n_vertices`` budget well spread over the
    region of interest, the rest well spread over the whole visible liver (no duplicates)."""
    # OpenCV: the tracker's selection module
    from lapservo.tracking.selection import select_vertices

    n_roi = int(round(roi_fraction * n_vertices))
    ids_roi = np.zeros(0, np.int64)
    if n_roi > 0:
        ids_roi, _ = select_vertices(
            V,
            F,
            frame0,
            n_roi,
            surface_offset_m=surface_offset_m,
            candidate_ids=roi_ids,
            silhouette_margin_px=3,
        )
    rest = np.setdiff1d(np.arange(len(V)), ids_roi)
    ids_all, _ = select_vertices(
        V, F, frame0, n_vertices - len(ids_roi), surface_offset_m=surface_offset_m, candidate_ids=rest
    )
    return np.concatenate([ids_roi, ids_all]).astype(np.int64)


def subset_triangles(ids: np.ndarray, uv0: np.ndarray, V_rest: np.ndarray) -> np.ndarray:
    """Triangles (T, 3) over the tracked subset (indices into ``ids``): Delaunay in the reference
    image, without long edges (3-D edge > 2.5x the median), positive area in the image."""
    from scipy.spatial import Delaunay  # SciPy

    if len(ids) < 3:
        return np.zeros((0, 3), dtype=np.int64)
    tri = Delaunay(uv0).simplices.astype(np.int64)
    P = V_rest[ids]
    e = np.stack(
        [np.linalg.norm(P[tri[:, i]] - P[tri[:, (i + 1) % 3]], axis=1) for i in range(3)], axis=1
    )
    tri = tri[e.max(axis=1) <= 2.5 * np.median(e)]
    a = triangle_areas_2d(uv0, tri)
    tri[a < 0] = tri[a < 0][:, ::-1]
    return np.ascontiguousarray(tri)
