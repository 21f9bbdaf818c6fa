"""Rerun recording of a closed-loop run: static data once, per-frame data on two timelines.

Entity layout (all 3-D data in world coordinates, metres):
    world/liver              Mesh3D, the deforming liver surface (topology logged statically)
    world/trocar             Points3D, the remote centre of motion
    world/reference_path     LineStrips3D, planned camera positions gamma(t) (static)
    world/camera_path        LineStrips3D, actual camera positions so far
    world/scope              LineStrips3D, the laparoscope shaft (10 mm thick)
    world/reference_camera   Points3D, the reference camera position gamma(t)
    world/camera             Transform3D (OpenCV axes) + Pinhole: the scope camera and its frustum
    world/camera/image       the rendered image (JPEG), with child point sets:
        .../tracked          tracked vertices (green valid, red invalid)
        .../reference        reference projections IM0(t)
        .../truth            ground-truth projections of the tracked vertices
        .../triangles        triangle outlines coloured by controller weight (blue low, yellow high)
    plots/...                Scalars: view error, pose deviation, twist, RCM error, joints, timings
Timelines: ``frame`` (sequence) and ``sim_time`` (seconds).

The stream uses ``ChunkBatcherConfig.LOW_LATENCY()`` so that every finished frame is on disk even if
the process is killed (docs/method.md pitfalls); ``rerun rrd merge`` adds a missing footer if needed.
This module is a side channel: no math module imports it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb


def blueprint() -> rrb.Blueprint:
    """Default layout: 3-D scene | camera image | time series."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin="world"),
            rrb.Vertical(
                rrb.Spatial2DView(name="scope image", origin="world/camera/image"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="view error [px]", origin="plots/view_error_px"),
                    rrb.TimeSeriesView(name="pose deviation", origin="plots/pose_deviation"),
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="RCM error [mm]", origin="plots/rcm_error_mm"),
                    rrb.TimeSeriesView(name="twist", origin="plots/twist"),
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="joints [rad]", origin="plots/joints"),
                    rrb.TimeSeriesView(name="stage time [ms]", origin="plots/timing_ms"),
                ),
                row_shares=[3, 1, 1, 1],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def _weight_colors(w: np.ndarray) -> np.ndarray:
    """(T,) weights -> (T, 3) uint8 colours, blue (low) to yellow (high), by rank-free scaling."""
    w = np.asarray(w, dtype=float)
    top = float(np.percentile(w, 95)) if w.size and w.max() > 0 else 1.0
    u = np.clip(w / max(top, 1e-12), 0.0, 1.0)
    return np.stack([255 * u, 200 * u + 40, 255 * (1 - u)], axis=1).astype(np.uint8)


class RunRecorder:
    """Writes one run to ``path`` (``.rrd``).

    Args:
        path: output file.
        recording_id: stable id (e.g. scene name + seed) so reruns are comparable.
        jpeg_quality: image compression (1-100).
    """

    def __init__(self, path: Path, recording_id: str, jpeg_quality: int = 80) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(
            "lapservo",
            recording_id=recording_id,
            batcher_config=rr.ChunkBatcherConfig.LOW_LATENCY(),
        )
        self.rec.save(str(self.path), default_blueprint=blueprint())
        self.jpeg_quality = int(jpeg_quality)
        self._cam_path: list[np.ndarray] = []

    def log_static(
        self,
        liver_faces: np.ndarray,
        trocar_world: np.ndarray,
        reference_positions: np.ndarray,
        width: int,
        height: int,
        f_px: float,
    ) -> None:
        """Topology, trocar, the planned camera path and the intrinsics (once)."""
        r = self.rec
        r.log(
            "world/liver",
            rr.Mesh3D.from_fields(
                triangle_indices=np.asarray(liver_faces, dtype=np.uint32),
                albedo_factor=[200, 110, 100],
            ),
            static=True,
        )
        r.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        r.log(
            "world/trocar",
            rr.Points3D([trocar_world], radii=0.003, colors=[[255, 120, 0]], labels=["trocar"]),
            static=True,
        )
        r.log(
            "world/reference_path",
            rr.LineStrips3D(
                [np.asarray(reference_positions)], colors=[[0, 200, 255]], radii=0.0008
            ),
            static=True,
        )
        r.log(
            "world/camera",
            rr.Pinhole(
                focal_length=float(f_px),  # a numpy scalar would be dropped (docs/method.md pitfalls)
                width=int(width),
                height=int(height),
                camera_xyz=rr.ViewCoordinates.RDF,  # OpenCV axes
                image_plane_distance=0.02,
            ),
            static=True,
        )

    def log_frame(
        self,
        index: int,
        t_s: float,
        liver_vertices_world: np.ndarray,
        T_world_cam: np.ndarray,
        rgb: np.ndarray | None,
        uv_tracked: np.ndarray,
        valid: np.ndarray,
        uv_reference: np.ndarray,
        uv_truth: np.ndarray,
        tri_uv: np.ndarray | None,
        tri_weights: np.ndarray | None,
        scalars: dict[str, float],
        shaft_world: np.ndarray | None = None,
        T_world_ref: np.ndarray | None = None,
    ) -> None:
        """One camera frame. ``scalars`` maps 'group/name' -> value, or a group name -> list of
        values (one entity, several series: one call instead of one per series), under plots/;
        ``shaft_world`` (2, 3) is the scope shaft (tip, back end); ``T_world_ref`` the reference
        camera pose gamma(t)."""
        r = self.rec
        r.set_time("frame", sequence=int(index))
        r.set_time("sim_time", duration=float(t_s))
        # Topology and colour are static (log_static); only the positions change per frame.
        r.log(
            "world/liver",
            rr.Mesh3D.from_fields(
                vertex_positions=np.asarray(liver_vertices_world, dtype=np.float32)
            ),
        )
        T = np.asarray(T_world_cam)
        r.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self._cam_path.append(T[:3, 3].copy())
        if shaft_world is not None:
            r.log(
                "world/scope",
                rr.LineStrips3D([np.asarray(shaft_world)], colors=[[170, 170, 180]], radii=0.005),
            )
        if T_world_ref is not None:
            r.log(
                "world/reference_camera",
                rr.Points3D([T_world_ref[:3, 3]], colors=[[0, 200, 255]], radii=0.002),
            )
        if len(self._cam_path) > 1:
            r.log(
                "world/camera_path",
                rr.LineStrips3D([np.array(self._cam_path)], colors=[[255, 60, 60]], radii=0.0008),
            )
        if rgb is not None:
            r.log("world/camera/image", rr.Image(rgb).compress(jpeg_quality=self.jpeg_quality))
        valid = np.asarray(valid, dtype=bool)
        colors = np.where(valid[:, None], [[40, 220, 40]], [[230, 40, 40]]).astype(np.uint8)
        r.log("world/camera/image/tracked", rr.Points2D(uv_tracked, colors=colors, radii=1.5))
        r.log(
            "world/camera/image/reference",
            rr.Points2D(uv_reference, colors=[[0, 200, 255]], radii=1.0),
        )
        r.log(
            "world/camera/image/truth", rr.Points2D(uv_truth, colors=[[255, 255, 255]], radii=0.7)
        )
        if tri_uv is not None and len(tri_uv):
            strips = np.concatenate([tri_uv, tri_uv[:, :1]], axis=1)
            r.log(
                "world/camera/image/triangles",
                rr.LineStrips2D(strips, colors=_weight_colors(tri_weights), radii=0.5),
            )
        for name, value in scalars.items():
            if np.ndim(value):  # a group of series on one entity (names set by log_series_names)
                r.log(f"plots/{name}", rr.Scalars(np.asarray(value, dtype=float)))
            elif value is not None and np.isfinite(value):
                r.log(f"plots/{name}", rr.Scalars(float(value)))

    def log_text(self, entity: str, text: str, markdown: bool = False) -> None:
        """A static text document (e.g. the resolved configuration, the versions) at ``entity``."""
        media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
        self.rec.log(entity, rr.TextDocument(text, media_type=media), static=True)

    def log_series_names(self, groups: dict[str, list[str]]) -> None:
        """Static legend names of grouped scalar series (``scalars`` entries that are lists)."""
        for name, labels in groups.items():
            self.rec.log(f"plots/{name}", rr.SeriesLines(names=list(labels)), static=True)

    def close(self) -> None:
        """Flush and finish the file (writes the footer)."""
        self.rec.flush()
        self.rec.disconnect()


def read_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of chunks in a recording (a reader for tests and checks)."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        counts[ch.entity_path] = counts.get(ch.entity_path, 0) + 1
    return counts
