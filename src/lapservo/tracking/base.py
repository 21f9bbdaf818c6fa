"""Tracker interface, result type and input validation shared by all vertex trackers.

A tracker is registered once on a reference frame with the ids of the mesh vertices to follow and
their pixel positions there, then called once per frame:

    tracker.register(frame, vertex_ids, uv0_px, mesh_faces=faces)
    result = tracker.update(frame)          # -> TrackResult

Optional capabilities are declared by protocols here too: :class:`SeededTracker` (``set_seed``,
called once per episode) and :class:`ImageOnlyTracker` (``image_only = True``: may run in the
pipeline's tracking process).

``frame`` is a :class:`lapservo.render.Frame` (only ``rgb`` is required by the image tracker;
the oracle also reads ``T_world_cam``, ``camera`` and ``depth_m``). A bare (H, W, 3) uint8 array
is accepted where only the image is needed. Pixels are (u, v) = (column, row), OpenCV convention,
origin at the centre of the top-left pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class TrackResult:
    """Per-vertex output of one tracker update (N tracked vertices).

    Attributes:
        uv_px: (N, 2) float64 pixel positions (u, v). For invalid vertices this is the tracker's
            prediction (e.g. from tracked neighbours), not a measurement.
        valid: (N,) bool, True where the position is a measurement the tracker trusts.
        confidence: (N,) float64 in [0, 1]; 0 for invalid vertices.
        vertex_ids: (N,) int64 mesh vertex ids, in registration order.
        index: frame counter of the frame this result belongs to (-1 if unknown).
    """

    uv_px: np.ndarray
    valid: np.ndarray
    confidence: np.ndarray
    vertex_ids: np.ndarray
    index: int = -1

    def __post_init__(self) -> None:
        n = np.asarray(self.vertex_ids).shape[0]
        shapes = {
            "uv_px": (np.asarray(self.uv_px).shape, (n, 2)),
            "valid": (np.asarray(self.valid).shape, (n,)),
            "confidence": (np.asarray(self.confidence).shape, (n,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"TrackResult.{name} has shape {got}, expected {want}")

    @property
    def n(self) -> int:
        """Number of tracked vertices."""
        return int(np.asarray(self.vertex_ids).shape[0])

    @property
    def valid_fraction(self) -> float:
        """Fraction of tracked vertices reported valid."""
        return float(np.mean(self.valid)) if self.n else 0.0


@runtime_checkable
class VertexTracker(Protocol):
    """What every tracker (image-based or ground truth) provides."""

    def register(
        self,
        frame: Any,
        vertex_ids: np.ndarray,
        uv0_px: np.ndarray,
        mesh_faces: np.ndarray | None = None,
    ) -> TrackResult: ...

    def update(self, frame: Any) -> TrackResult: ...


# Optional capabilities: a tracker declares them by having the member; the loop asks through
# these protocols (isinstance), never by probing names.


@runtime_checkable
class SeededTracker(Protocol):
    """A tracker with a random stream of its own, seeded once per episode before it is
    registered (the noise wrapper; a user tracker with dropout of its own)."""

    def set_seed(self, seed: int) -> None: ...


@runtime_checkable
class ImageOnlyTracker(Protocol):
    """A tracker that reads nothing but its frame's image (``image_only = True``: the KLT
    tracker), so it may run in a process of its own (``run.pipeline``)."""

    image_only: bool


def is_image_only(tracker: Any) -> bool:
    """True when ``tracker`` declares ``image_only = True`` (:class:`ImageOnlyTracker`)."""
    return isinstance(tracker, ImageOnlyTracker) and bool(tracker.image_only)


def seed_tracker(tracker: Any, seed: int) -> None:
    """``tracker.set_seed(seed)`` when it is a :class:`SeededTracker` (else nothing)."""
    if isinstance(tracker, SeededTracker):
        tracker.set_seed(int(seed))


def frame_rgb(frame: Any, expected_hw: tuple[int, int] | None = None) -> np.ndarray:
    """The (H, W, 3) uint8 image of ``frame`` (a Frame or a bare array), validated.

    Raises:
        TypeError: wrong type or dtype.
        ValueError: empty image, wrong number of channels, or size different from
            ``expected_hw`` (the size the tracker was registered with).
    """
    rgb = getattr(frame, "rgb", frame)
    if not isinstance(rgb, np.ndarray):
        raise TypeError(
            f"frame.rgb must be a numpy array (H, W, 3) uint8, got {type(rgb).__name__}"
        )
    if rgb.size == 0:
        raise ValueError(f"frame.rgb is empty (shape {rgb.shape}); expected (H, W, 3) uint8")
    if rgb.dtype != np.uint8:
        raise TypeError(f"frame.rgb must have dtype uint8, got {rgb.dtype} (shape {rgb.shape})")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"frame.rgb must have shape (H, W, 3), got {rgb.shape}")
    if expected_hw is not None and rgb.shape[:2] != tuple(expected_hw):
        raise ValueError(
            f"frame.rgb is {rgb.shape[1]}x{rgb.shape[0]} (WxH) but the tracker was registered "
            f"on {expected_hw[1]}x{expected_hw[0]} images; re-register for a new resolution"
        )
    return rgb


def check_registration(
    vertex_ids: np.ndarray,
    uv0_px: np.ndarray,
    mesh_faces: np.ndarray | None,
    n_mesh_vertices: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Validate and normalise registration inputs.

    Args:
        vertex_ids: (N,) integer mesh vertex ids, unique, non-negative.
        uv0_px: (N, 2) finite pixel positions in the reference frame.
        mesh_faces: optional (F, 3) integer triangles over the full mesh.
        n_mesh_vertices: number of mesh vertices if known (else ``mesh_faces.max() + 1``).

    Returns:
        ``(vertex_ids int64 (N,), uv0_px float64 (N, 2), mesh_faces int64 (F, 3) or None)``.

    Raises:
        ValueError: with the offending key and values.
    """
    ids = np.asarray(vertex_ids)
    if ids.ndim != 1 or ids.size == 0:
        raise ValueError(f"vertex_ids must be a non-empty 1-D array, got shape {ids.shape}")
    if not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"vertex_ids must be integers, got dtype {ids.dtype}")
    ids = ids.astype(np.int64)
    if (ids < 0).any():
        raise ValueError(f"vertex_ids must be >= 0, got {ids[ids < 0][:10].tolist()}")
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        raise ValueError(f"vertex_ids must be unique, repeated: {uniq[counts > 1][:10].tolist()}")
    uv0 = np.asarray(uv0_px, dtype=float)
    if uv0.shape != (ids.size, 2):
        raise ValueError(
            f"uv0_px must have shape ({ids.size}, 2) to match vertex_ids, got {uv0.shape}"
        )
    if not np.isfinite(uv0).all():
        raise ValueError(
            f"uv0_px has non-finite rows {np.flatnonzero(~np.isfinite(uv0).all(1))[:10]}"
        )
    faces = None
    if mesh_faces is not None:
        faces = np.asarray(mesh_faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.size == 0:
            raise ValueError(f"mesh_faces must have shape (F, 3), got {faces.shape}")
        if not np.issubdtype(faces.dtype, np.integer):
            raise ValueError(f"mesh_faces must be integers, got dtype {faces.dtype}")
        faces = faces.astype(np.int64)
        if (faces < 0).any():
            raise ValueError("mesh_faces contains negative vertex indices")
        if n_mesh_vertices is None:
            n_mesh_vertices = int(faces.max()) + 1
    if n_mesh_vertices is not None:
        bad = ids >= n_mesh_vertices
        if bad.any():
            raise ValueError(
                f"vertex_ids not in the mesh (which has {n_mesh_vertices} vertices, ids "
                f"0..{n_mesh_vertices - 1}): {ids[bad][:10].tolist()}"
            )
        if faces is not None:
            used = np.zeros(n_mesh_vertices, dtype=bool)
            used[faces.ravel()] = True
            orphan = ~used[ids]
            if orphan.any():
                raise ValueError(
                    f"vertex_ids not referenced by any mesh face: {ids[orphan][:10].tolist()}"
                )
    return ids, uv0, faces
