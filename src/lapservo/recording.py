"""Rerun recording of a closed-loop run: static data once, per-frame data on two timelines.

Entity layout (all 3-D data in world coordinates, metres):
    world/liver              Mesh3D, the deforming liver surface: topology, texture coordinates and
                             texture static; vertex positions and normals every ``mesh_every``-th
                             frame (``[recording] mesh_every``)
    world/arm/<body>         Transform3D per frame: each body of the arm (links, scope) that
                             carries geometry, with its meshes as static children
                             ``world/arm/<body>/<geom>`` (MuJoCo mesh geoms, primitives tessellated)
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

Size and durability: the images (JPEG, encoded with OpenCV) and the liver meshes are logged as
they come through a ``ChunkBatcherConfig.LOW_LATENCY()`` stream, so that every finished frame's
image is on disk even if the process is killed (docs/method.md pitfalls). Everything else (the
transforms, point sets, outlines and scalar series) is buffered in memory and written with
``rr.send_columns`` as one chunk per entity every ``flush_every_s`` of simulated time and at
:meth:`RunRecorder.close` (which the loop calls on a normal end, an error, Ctrl-C and SIGTERM):
a SIGKILL loses at most that last stretch of them. Per-frame one-row chunks cost about 1.4 kB
each in the file, which is what made the recordings large. ``rerun rrd merge`` adds a missing
footer if needed. This module is a side channel: no math module imports it.

This module writes the per-frame data (:class:`RunRecorder`); the static scene (the blueprint,
the liver's topology and texture, the arm's meshes) is made in :mod:`lapservo.recording_static`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
from rerun.chunk import RrdReader

# the static scene (blueprint, arm geometry, liver texture) lives in lapservo.recording_static;
# its names are importable here as before
from lapservo.recording_static import (  # noqa: F401
    ArmPart,
    _vertex_normals,
    arm_parts,
    blueprint,
    liver_texture,
    log_arm_meshes,
    log_static_scene,
)


def _weight_colors(w: np.ndarray) -> np.ndarray:
    """(T,) weights -> (T, 3) uint8 colours, blue (low) to yellow (high), by rank-free scaling."""
    w = np.asarray(w, dtype=float)
    k = int(0.95 * (w.size - 1))
    top = float(np.partition(w, k)[k]) if w.size and w.max() > 0 else 1.0  # ~95th percentile
    u = np.clip(w / max(top, 1e-12), 0.0, 1.0)
    return np.stack([255 * u, 200 * u + 40, 255 * (1 - u)], axis=1).astype(np.uint8)


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes (OpenCV's libjpeg-turbo, about 10x faster than
    ``rr.Image(...).compress``; optimised Huffman tables would save 9 % of the bytes at twice
    the encoding time)."""
    import cv2  # OpenCV: the JPEG encoder, only for compressed images

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion x, y, z, w (Rerun's order)."""
    import mujoco  # MuJoCo: its quaternion conversion, only where the caller has the simulator

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q[[1, 2, 3, 0]]


# ----------------------------------------------------------------------------- buffering

_GREEN, _RED = np.array([[40, 220, 40]], np.uint8), np.array([[230, 40, 40]], np.uint8)


@dataclass
class _Rows:
    """Rows of one entity waiting for :meth:`RunRecorder.flush`: (frame, sim time, payload)."""

    frames: list[int] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    rows: list = field(default_factory=list)

    def add(self, index: int, t_s: float, row) -> None:
        self.frames.append(index)
        self.times.append(t_s)
        self.rows.append(row)


def _columns(kind: str, rows: list):
    """The archetype columns of a buffered entity's rows."""
    if kind == "scalar":
        return rr.Scalars.columns(scalars=np.asarray(rows, dtype=float))
    if kind == "pose":  # (position, quaternion xyzw)
        return rr.Transform3D.columns(translation=np.array([r[0] for r in rows], np.float32),
                                      quaternion=np.array([r[1] for r in rows], np.float32))
    if kind == "points2d":  # (uv, colors or None)
        lens = [len(r[0]) for r in rows]
        pos = np.concatenate([r[0] for r in rows]).astype(np.float32)
        if rows[0][1] is None:
            return rr.Points2D.columns(positions=pos).partition(lens)
        cols = np.concatenate([r[1] for r in rows])
        return rr.Points2D.columns(positions=pos, colors=cols).partition(lens)
    if kind == "strips2d":  # (strips (S, k, 2), colors (S, 3)); one array: rerun's fast path
        lens = [len(r[0]) for r in rows]
        strips = np.concatenate([r[0] for r in rows]).astype(np.float32)
        cols = np.concatenate([r[1] for r in rows])
        return rr.LineStrips2D.columns(strips=strips, colors=cols).partition(lens)
    if kind == "strip3d":  # one strip per row
        return rr.LineStrips3D.columns(strips=[np.asarray(r, np.float32) for r in rows])
    if kind == "point3d":  # one point per row
        return rr.Points3D.columns(positions=np.array(rows, np.float32))
    raise ValueError(kind)


class RunRecorder:
    """Writes one run to ``path`` (``.rrd``).

    Args:
        path: output file.
        recording_id: stable id (e.g. scene name + seed) so reruns are comparable.
        jpeg_quality: image compression (1-100).
        flush_every_s: the buffered per-frame entities (everything but the images and the liver
            mesh) are written every this much simulated time (0: every frame), and at
            :meth:`close`.
        mesh_every: the liver mesh every this many frames, its rigid motion in between.
    """

    def __init__(
        self,
        path: Path,
        recording_id: str,
        jpeg_quality: int = 60,
        flush_every_s: float = 1.0,
        mesh_every: int = 1,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(
            "lapservo",
            recording_id=recording_id,
            batcher_config=rr.ChunkBatcherConfig.LOW_LATENCY(),
        )
        self.rec.set_log_time_enabled(False)  # wall-clock stamps: 8 B a row and a column a chunk
        self.rec.save(str(self.path))  # the layout comes with log_static (blueprint())
        self.jpeg_quality = int(jpeg_quality)
        self.flush_every_s = float(flush_every_s)
        self.mesh_every = max(1, int(mesh_every))
        self._mesh: tuple[np.ndarray, np.ndarray] | None = None
        self._mesh_index, self._fit_step = 0, 1
        self._cam_path = np.empty((0, 3), np.float32)
        self._n_path = 0
        self._buf: dict[str, tuple[str, _Rows]] = {}
        self._next_flush: float | None = None
        self._liver_faces: np.ndarray | None = None
        self._arm: list[ArmPart] = []

    # ------------------------------------------------------------------ static

    def log_static(
        self,
        liver_faces: np.ndarray,
        trocar_world: np.ndarray,
        reference_positions: np.ndarray,
        width: int,
        height: int,
        f_px: float,
        liver_texcoords: np.ndarray | None = None,
        liver_texture: np.ndarray | None = None,  # noqa: F811 - its name as before
        liver_center: np.ndarray | None = None,
    ) -> None:
        """Topology (with texture coordinates and an (h, w, 3) uint8 texture when given), the
        trocar, the planned camera path and the intrinsics (once). ``liver_center``: the 3-D
        view then opens on the trocar and the liver, from the side, the arm in view."""
        self._liver_faces = log_static_scene(
            self.rec, liver_faces, trocar_world, reference_positions, width, height, f_px,
            liver_texcoords, liver_texture, liver_center)

    def log_arm(
        self, parts: list[ArmPart], body_poses: tuple[np.ndarray, np.ndarray] | None = None
    ) -> None:
        """The arm's link meshes (static, body frame, :func:`arm_parts`). The poses of the
        bodies welded to the world are logged here once (from ``body_poses``, (xpos, xquat
        w-first) of the model's bodies), the others per frame through
        ``log_frame(body_poses=...)``."""
        self._arm = [p for p in parts if not (p.fixed and body_poses is not None)]
        log_arm_meshes(self.rec, parts, body_poses)

    # ------------------------------------------------------------------ per frame

    def _add(self, entity: str, kind: str, index: int, t_s: float, row) -> None:
        entry = self._buf.get(entity)
        if entry is None:
            entry = self._buf[entity] = (kind, _Rows())
        entry[1].add(index, t_s, row)

    def _log_liver(self, index: int, t_s: float, V: np.ndarray) -> None:
        """Every ``mesh_every``-th frame the mesh itself (world positions and normals, with an
        identity transform, one chunk, as it comes); in between only the rigid motion that best
        maps that mesh onto the current vertices (least squares, Kabsch, on about 300 of them:
        as close as on all), buffered: the breathing moves the organ at every frame, its shape
        updates at the mesh rate (demo: 0.6 mm rms between meshes 30 frames apart, 2.7 mm
        with the mesh held still)."""
        if self._mesh is None or index - self._mesh_index >= self.mesh_every:
            V32 = np.asarray(V, dtype=np.float32)
            N = _vertex_normals(V32, self._liver_faces) if self._liver_faces is not None else None
            self.rec.log(
                "world/liver",
                rr.Mesh3D.from_fields(vertex_positions=V32, vertex_normals=N),
                rr.Transform3D(translation=np.zeros(3, np.float32), mat3x3=np.eye(3, dtype=np.float32)),
            )
            self._fit_step = max(1, len(V) // 300)
            P = np.asarray(V[:: self._fit_step], dtype=np.float64)
            c = P.mean(axis=0)
            self._mesh, self._mesh_index = (P - c, c), index
            return
        P, cp = self._mesh
        W = np.asarray(V[:: self._fit_step], dtype=np.float64)
        cv = W.mean(axis=0)
        U, _, Wt = np.linalg.svd(P.T @ (W - cv))
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Wt.T @ U.T))])
        R = Wt.T @ D @ U.T
        self._add("world/liver", "pose", index, t_s, (cv - R @ cp, _quat_xyzw(R)))

    def log_frame(
        self,
        index: int,
        t_s: float,
        liver_vertices_world: np.ndarray | None,
        T_world_cam: np.ndarray,
        rgb: np.ndarray | None,
        uv_tracked: np.ndarray | None,
        valid: np.ndarray | None,
        uv_reference: np.ndarray | None,
        uv_truth: np.ndarray | None,
        tri_uv: np.ndarray | None,
        tri_weights: np.ndarray | None,
        scalars: dict[str, float],
        shaft_world: np.ndarray | None = None,
        T_world_ref: np.ndarray | None = None,
        body_poses: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """One camera frame. ``liver_vertices_world``: the liver's current vertices (the mesh is
        logged every ``mesh_every``-th frame, its rigid motion in between; None: neither).
        ``rgb`` None: no image; ``uv_tracked`` (and the other 2-D overlays) None: no overlays
        this frame (the viewer keeps showing the last ones). ``scalars`` maps 'group/name' ->
        value, or a group name -> list of values (one entity, several series), under plots/;
        ``shaft_world`` (2, 3) is the scope shaft (tip, back end); ``T_world_ref`` the reference
        camera pose gamma(t); ``body_poses`` (xpos (B, 3), xquat (B, 4) w-first) of the model's
        bodies at this frame, for the arm parts of :meth:`log_arm`."""
        r = self.rec
        index, t_s = int(index), float(t_s)
        r.set_time("frame", sequence=index)
        r.set_time("sim_time", duration=t_s)
        if liver_vertices_world is not None:
            self._log_liver(index, t_s, liver_vertices_world)
        if rgb is not None:  # the media type is static (log_static)
            r.log("world/camera/image",
                  rr.EncodedImage.from_fields(blob=encode_jpeg(rgb, self.jpeg_quality)))
        T = np.asarray(T_world_cam)
        self._add("world/camera", "pose", index, t_s, (T[:3, 3].copy(), _quat_xyzw(T[:3, :3])))
        if self._n_path == len(self._cam_path):  # grown by doubling; each row is a copy
            self._cam_path = np.resize(self._cam_path, (max(64, 2 * self._n_path), 3))
        self._cam_path[self._n_path] = T[:3, 3]
        self._n_path += 1
        if self._n_path > 1:
            self._add("world/camera_path", "strip3d", index, t_s,
                      self._cam_path[: self._n_path].copy())
        if shaft_world is not None:
            self._add("world/scope", "strip3d", index, t_s, np.asarray(shaft_world))
        if T_world_ref is not None:
            self._add("world/reference_camera", "point3d", index, t_s, T_world_ref[:3, 3])
        if body_poses is not None:
            xpos, xquat = body_poses
            for p in self._arm:
                q = xquat[p.body_id]
                self._add(f"world/arm/{p.name}", "pose", index, t_s,
                          (xpos[p.body_id].copy(), (q[1], q[2], q[3], q[0])))
        if uv_tracked is not None:
            valid = np.asarray(valid, dtype=bool)
            colors = np.where(valid[:, None], _GREEN, _RED).astype(np.uint8)
            self._add("world/camera/image/tracked", "points2d", index, t_s,
                      (np.asarray(uv_tracked, np.float32), colors))
        if uv_reference is not None:
            self._add("world/camera/image/reference", "points2d", index, t_s,
                      (np.asarray(uv_reference, np.float32), None))
        if uv_truth is not None:
            self._add("world/camera/image/truth", "points2d", index, t_s,
                      (np.asarray(uv_truth, np.float32), None))
        if tri_uv is not None and len(tri_uv):
            strips = np.concatenate([tri_uv, tri_uv[:, :1]], axis=1).astype(np.float32)
            self._add("world/camera/image/triangles", "strips2d", index, t_s,
                      (strips, _weight_colors(tri_weights)))
        for name, value in scalars.items():
            if np.ndim(value):  # a group of series on one entity (names set by log_series_names)
                self._add(f"plots/{name}", "scalar", index, t_s, np.asarray(value, dtype=float))
            elif value is not None and np.isfinite(value):
                self._add(f"plots/{name}", "scalar", index, t_s, float(value))
        if self._next_flush is None:
            self._next_flush = t_s + self.flush_every_s
        if t_s >= self._next_flush - 1e-9:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows: one chunk per entity (``rr.send_columns``)."""
        buf, self._buf = self._buf, {}
        indexes: dict[tuple, list] = {}  # most entities share the same frames: one time column
        for entity, (kind, rows) in buf.items():
            key = tuple(rows.frames)
            if key not in indexes:
                indexes[key] = [
                    rr.TimeColumn("frame", sequence=np.array(rows.frames, np.int64)),
                    rr.TimeColumn("sim_time", duration=np.array(rows.times, np.float64)),
                ]
            self.rec.send_columns(entity, indexes=indexes[key], columns=_columns(kind, rows.rows))
        if self._next_flush is not None:
            self._next_flush += self.flush_every_s

    def log_text(self, entity: str, text: str, markdown: bool = False) -> None:
        """A static text document (e.g. the resolved configuration, the versions) at ``entity``."""
        media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
        self.rec.log(entity, rr.TextDocument(text, media_type=media), static=True)

    def log_series_names(self, groups: dict[str, list[str]]) -> None:
        """Static legend names of grouped scalar series (``scalars`` entries that are lists)."""
        for name, labels in groups.items():
            self.rec.log(f"plots/{name}", rr.SeriesLines(names=list(labels)), static=True)

    def close(self) -> None:
        """Write the buffered rows, flush and finish the file (writes the footer)."""
        try:
            self.flush()
        finally:
            self.rec.flush()
            self.rec.disconnect()


def read_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of chunks in a recording (a reader for tests and checks)."""
    counts: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        counts[ch.entity_path] = counts.get(ch.entity_path, 0) + 1
    return counts


def read_rows(path: Path) -> dict[str, int]:
    """Entity path -> number of temporal rows in a recording (frames logged, whatever the
    chunking)."""
    rows: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    return rows
