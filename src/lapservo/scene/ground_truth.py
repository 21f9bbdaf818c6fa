"""Ground-truth geometry of the liver surface (pure numpy): vertex normals, the rendered surface
points, and their image positions with visibility.

The one home of :func:`vertex_normals` / :class:`VertexNormals`, :func:`surface_points` and
:func:`project_vertices` (also importable from :mod:`lapservo.scene.liver` and
:mod:`lapservo.tracking.oracle`, where they were); the loop's
:class:`lapservo.loop.truth.GroundTruthView` puts them together per frame.

A vertex is visible when it is in front of the camera, inside the image, facing the camera (when
normals are given) and, when a rendered depth image is given, not occluded: its depth along the
optical axis is at most the rendered depth at its pixel plus a tolerance. The rendered flex
surface sits about one flex radius in front of the flex vertices (docs/method.md pitfalls), so the tolerance
is ``surface_offset_m + depth_tol_m + depth_tol_rel * Z``.
"""

from __future__ import annotations

import numpy as np

from lapservo.camera import PinholeCamera, world_to_camera


def surface_points(
    P_world: np.ndarray, normals_world: np.ndarray, surface_offset_m: float
) -> np.ndarray:
    """(N, 3) rendered surface points ``P + offset * n`` of vertices P (N, 3), unit normals n."""
    return np.asarray(P_world, float) + float(surface_offset_m) * np.asarray(normals_world, float)


def _face_normals(V: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x, y, z of 2 * area * unit normal of every face, each (F,); ``idx`` = ``faces.T.ravel()``
    (corner 0 of every face, then corner 1, then corner 2)."""
    P = np.take(np.ascontiguousarray(V.T), idx, axis=1).reshape(3, 3, -1)  # (axis, corner, F)
    a = P[:, 1] - P[:, 0]
    b = P[:, 2] - P[:, 0]
    return a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(N, 3) unit area-weighted vertex normals of a triangle mesh (outward if faces are)."""
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    # Coordinates as rows (contiguous gathers), 2 * area * unit normal of each face, then each
    # vertex sums its faces' normals: one bincount per axis over the corners 0, 1, 2 in turn
    # (np.add.at's order, so the same sums; ~10x faster at 24k faces).
    idx = F.T.ravel()
    fn = _face_normals(V, idx)
    n = np.empty_like(V)
    for c in range(3):
        n[:, c] = np.bincount(idx, weights=np.tile(fn[c], 3), minlength=len(V))
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.maximum(norm, 1e-30)


class VertexNormals:
    """:func:`vertex_normals` for one face array, its corner-to-vertex sums as one sparse
    product built once: ``VertexNormals(faces)(vertices)`` equals ``vertex_normals(vertices,
    faces)`` bit for bit (each vertex sums the same face normals in the same order) in 0.65x
    the time at 24k faces (tests/scene/test_liver.py). For a mesh whose faces do not change."""

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        from scipy.sparse import csr_matrix  # SciPy: only when a VertexNormals is built

        F = np.asarray(faces, dtype=np.int64)
        self.n_faces = len(F)
        self._idx = F.T.ravel()  # corner 0 of every face, then corner 1, then corner 2
        m = len(self._idx)
        self._A = csr_matrix((np.ones(m), (self._idx, np.arange(m))), shape=(int(n_vertices), m))
        self._A.sort_indices()  # each row's corners in that order: bincount's order
        self._fn = np.empty((m, 3))

    def __call__(self, vertices: np.ndarray) -> np.ndarray:
        """(N, 3) unit vertex normals of ``vertices`` (N, 3) on these faces."""
        nf, fn = self.n_faces, self._fn
        for c, fc in enumerate(_face_normals(np.asarray(vertices, dtype=float), self._idx)):
            fn[:nf, c] = fc
        fn[nf:2 * nf] = fn[:nf]
        fn[2 * nf:] = fn[:nf]
        n = self._A @ fn
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.maximum(norm, 1e-30)




def project_vertices(
    P_world: np.ndarray,
    T_world_cam: np.ndarray,
    camera: PinholeCamera,
    depth_m: np.ndarray | None = None,
    surface_offset_m: float = 0.0,
    normals_world: np.ndarray | None = None,
    near_m: float = 0.002,
    depth_tol_m: float = 0.002,
    depth_tol_rel: float = 0.01,
    margin_px: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points into the image and flag the visible ones.

    Args:
        P_world: (N, 3) points, metres, world frame.
        T_world_cam: (4, 4) camera pose, OpenCV axes.
        camera: intrinsics.
        depth_m: optional (H, W) rendered metric depth along the optical axis.
        surface_offset_m: how far the rendered surface sits in front of the points (flex radius).
        normals_world: optional (N, 3) outward normals; back-facing points are not visible.
        near_m: points closer than this (camera Z) are not visible (MuJoCo near clip 2 mm).
        depth_tol_m, depth_tol_rel: occlusion tolerance, absolute (m) and relative to Z.
        margin_px: shrink the image by this many pixels for the in-image test.

    Returns:
        uv_px: (N, 2) pixel coordinates (NaN for points at or behind ``near_m``).
        visible: (N,) bool.
    """
    P = np.asarray(P_world, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"P_world must have shape (N, 3), got {P.shape}")
    P_cam = world_to_camera(T_world_cam, P)
    Z = P_cam[:, 2]
    front = np.isfinite(P_cam).all(axis=1) & (Z > near_m)
    # camera.project and camera.in_image, inlined (the same operations, fewer temporaries:
    # this runs on every mesh vertex twice a frame)
    Pf = P_cam[front]
    uv = np.full((len(P), 2), np.nan)
    u = camera.fx * (Pf[:, 0] / Pf[:, 2]) + camera.cx
    v = camera.fy * (Pf[:, 1] / Pf[:, 2]) + camera.cy
    uv[front, 0] = u
    uv[front, 1] = v
    m = float(margin_px)
    visible = front.copy()
    visible[front] = (u >= m) & (u <= camera.width - 1 - m) & (v >= m) & (v <= camera.height - 1 - m)
    if normals_world is not None:
        N = np.asarray(normals_world, dtype=float)
        if N.shape != P.shape:
            raise ValueError(f"normals_world must have shape {P.shape}, got {N.shape}")
        to_cam = np.asarray(T_world_cam, dtype=float)[:3, 3] - P
        visible &= np.einsum("ij,ij->i", N, to_cam) > 0.0
    if depth_m is not None:
        D = np.asarray(depth_m)
        if D.shape != (camera.height, camera.width):
            raise ValueError(
                f"depth_m must have shape {(camera.height, camera.width)}, got {D.shape}"
            )
        idx = np.flatnonzero(visible)
        u = np.clip(np.rint(uv[idx, 0]).astype(int), 0, camera.width - 1)
        v = np.clip(np.rint(uv[idx, 1]).astype(int), 0, camera.height - 1)
        d_img = D[v, u].astype(float)
        tol = surface_offset_m + depth_tol_m + depth_tol_rel * Z[idx]
        visible[idx] = Z[idx] <= d_img + tol
    return uv, visible
