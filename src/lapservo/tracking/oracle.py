"""Ground-truth tracker: projects the simulated vertices, same interface as the image tracker.

Used for ablations ("what if tracking were perfect") and as the reference in the tracking
benchmark. The image position of a vertex is that of its *rendered* surface point: MuJoCo draws a
flex surface one flex radius in front of the simulated vertices along the vertex normal, and the
texture the image tracker follows sits there, so with mesh faces given the oracle projects
``P + surface_offset_m * n`` (measured on the liver scenes: KLT vs that projection agrees to a
median 0.14 px; vs the raw vertices 0.35 px, growing with the view change). Visibility comes from :func:`lapservo.scene.ground_truth.project_vertices`: in front of
the camera, inside the image, facing the camera (when faces are given) and not occluded in the
rendered depth map (when the frame has one). No mujoco import here: the simulated vertex
positions come from a callable, e.g. ``scene.liver_surface_vertices_world``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lapservo.scene.ground_truth import project_vertices, surface_points, vertex_normals  # noqa: F401 - here too
from lapservo.tracking.base import TrackResult, check_registration


class OracleTracker:
    """Perfect tracker from simulation state.

    Args:
        vertices_world_fn: callable returning the (M, 3) world positions of all mesh vertices
            at the current simulation state (metres).
        surface_offset_m: distance of the rendered surface in front of the simulated vertices
            along their normals (the flex radius): the projected point (when faces are given)
            and the depth occlusion test allow for it.
        use_depth: test occlusion against ``frame.depth_m``.
    """

    def __init__(
        self,
        vertices_world_fn: Callable[[], np.ndarray],
        surface_offset_m: float = 0.0,
        use_depth: bool = True,
    ) -> None:
        if not callable(vertices_world_fn):
            raise TypeError("vertices_world_fn must be a callable returning (M, 3) positions")
        self._fn = vertices_world_fn
        self.surface_offset_m = float(surface_offset_m)
        self.use_depth = bool(use_depth)
        self._ids: np.ndarray | None = None

    def register(
        self,
        frame: Any,
        vertex_ids: np.ndarray,
        uv0_px: np.ndarray | None = None,
        mesh_faces: np.ndarray | None = None,
    ) -> TrackResult:
        """Start reporting ``vertex_ids``; ``uv0_px`` is only checked for shape (may be None).

        ``mesh_faces`` (F, 3) enables the back-facing test through vertex normals.
        """
        V = self._vertices()
        ids = np.asarray(vertex_ids)
        uv0 = np.zeros((ids.size, 2)) if uv0_px is None else uv0_px
        self._ids, _, self._faces = check_registration(ids, uv0, mesh_faces, V.shape[0])
        return self.update(frame)

    @property
    def vertex_ids(self) -> np.ndarray:
        if self._ids is None:
            raise RuntimeError("OracleTracker used before register()")
        return self._ids.copy()

    def update(self, frame: Any) -> TrackResult:
        """Ground-truth projection of the registered vertices into ``frame``."""
        if self._ids is None:
            raise RuntimeError("OracleTracker.update() called before register()")
        V = self._vertices()
        P = V[self._ids]
        normals = None
        if self._faces is not None:
            normals = vertex_normals(V, self._faces)[self._ids]
            P = surface_points(P, normals, self.surface_offset_m)
        depth = getattr(frame, "depth_m", None) if self.use_depth else None
        uv, visible = project_vertices(
            P,
            frame.T_world_cam,
            frame.camera,
            depth_m=depth,
            surface_offset_m=self.surface_offset_m,
            normals_world=normals,
        )
        visible = np.asarray(visible, dtype=bool)
        return TrackResult(
            np.asarray(uv, dtype=float),
            visible,
            visible.astype(float),
            self._ids.copy(),
            int(getattr(frame, "index", -1)),
        )

    def _vertices(self) -> np.ndarray:
        V = np.asarray(self._fn(), dtype=float)
        if V.ndim != 2 or V.shape[1] != 3:
            raise ValueError(f"vertices_world_fn returned shape {V.shape}, expected (M, 3)")
        return V
