"""Rerun recording of a closed-loop run: static data once, per-frame data on two timelines.

Entity layout (3-D data in world coordinates, metres; the whole table in docs/recording.md):
``world/liver`` (mesh every ``mesh_every``-th frame, rigid motion between; children ``roi`` and
``tracked``: vertices in 3-D), ``world/arm/<body>``, ``world/instruments/<body>`` (paddle,
occluders; shrunk when parked), ``world/trocar`` (ring), ``world/abdominal_wall`` (patch),
``world/camera`` (pose + pinhole) and ``world/camera/image`` with its marks (``tracked``,
``reference``, ``truth``, ``triangles``, ``roi``, ``roi_error``, ``estimate_roi``; classes in
:mod:`lapservo.recording_style`), ``world/estimate`` (with an estimator), ``events`` (text log),
``run/summary|config|provenance|scenario`` (documents), ``plots/<name>_<unit>`` (scalars, one
unit each, :data:`lapservo.recording_blueprint.PANELS`). Timelines: ``frame`` and ``sim_time``.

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

from pathlib import Path

import numpy as np
import rerun as rr

# the static scene (blueprint, arm geometry, liver texture) lives in lapservo.recording_static;
# its names are importable here as before
from lapservo.recording_blueprint import blueprint  # noqa: F401 - as before
from lapservo.recording_columns import Rows, columns, finite_rows
from lapservo.recording_overlays import clip_arrows, clip_strip, clip_triangles, inside_image
from lapservo.recording_plots import PlotLog
from lapservo.recording_read import read_entities, read_rows  # noqa: F401 - as before
from lapservo.recording_static import (  # noqa: F401
    ArmPart,
    _vertex_normals,
    arm_parts,
    liver_texture,
    log_arm_meshes,
    log_static_scene,
    send_layout,
)
from lapservo.recording_style import (
    ROI_VERTEX,
    TRACKED_INVALID,
    TRACKED_VALID,
    error_colors,
    weight_colors,
)

#: The camera path (a strip of every camera position so far) is logged every this many frames
#: and at the end: each row holds the whole path, so that one per frame grew as n^2 (530 kB of
#: arrays in the demo, though only 50 kB once the file compresses them).
PATH_EVERY = 30


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes (OpenCV's libjpeg-turbo, about 10x faster than
    ``rr.Image(...).compress``), with optimised Huffman tables: 10 % fewer bytes (the demo's
    frames: 6.3 kB instead of 7.0 kB at quality 50) for 0.5 ms more a frame (1.0 ms instead of
    0.5 ms at 320x240 on a loaded core)."""
    import cv2  # OpenCV: the JPEG encoder, only for compressed images

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality), cv2.IMWRITE_JPEG_OPTIMIZE, 1])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion x, y, z, w (Rerun's order)."""
    import mujoco  # MuJoCo: its quaternion conversion, only where the caller has the simulator

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q[[1, 2, 3, 0]]


class RunRecorder(PlotLog):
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
        self.rec.save(str(self.path))  # the layout (blueprint) is sent by close()
        self.jpeg_quality = int(jpeg_quality)
        self.flush_every_s = float(flush_every_s)
        self.mesh_every = max(1, int(mesh_every))
        self._mesh: tuple[np.ndarray, np.ndarray] | None = None
        self._mesh_index, self._fit_step = 0, 1
        self._cam_path = np.empty((0, 3), np.float32)
        self._n_path = 0
        self._buf: dict[str, tuple[str, Rows]] = {}
        self._next_flush: float | None = None
        self._liver_faces: np.ndarray | None = None
        self._arm: list[ArmPart] = []
        self._last, self._path_logged = (0, 0.0), 0
        self._mesh_logged = False  # this frame's log_frame logged the liver mesh
        self._image_size: tuple[int, int] | None = None  # (W, H) px: 2-D marks cut to it
        self._layout: dict | None = None  # the layout's inputs (recording_static.send_layout)
        self._ranges: dict[str, list[float]] = {}  # plot panel -> [min, max] (PlotLog)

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
        with_estimate: bool = False,
        image_plane_m: float = 0.02,
    ) -> None:
        """Topology (with texture coordinates and an (h, w, 3) uint8 texture when given), the
        trocar, the planned camera path and the intrinsics (once). ``liver_center``: the 3-D
        views then open on the scope's tip and the liver; ``with_estimate``: a panel for the
        estimate's errors; ``image_plane_m``: the frustum's depth (m)."""
        self._image_size = (int(width), int(height))
        self._liver_faces, self._layout = log_static_scene(
            self.rec, liver_faces, trocar_world, reference_positions, width, height, f_px,
            liver_texcoords, liver_texture, liver_center, with_estimate, image_plane_m)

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

    def _inside(self, uv: np.ndarray) -> np.ndarray:
        """(K,) bool: the pixels (K, 2) within the scope image (all where its size is not
        known): the scope panel is pinned to the image, and a mark outside it would be drawn in
        the panel's margin beside the picture."""
        if self._image_size is None:
            return np.ones(len(uv), bool)
        return inside_image(uv, self._image_size)

    def _add(self, entity: str, kind: str, index: int, t_s: float, row) -> None:
        entry = self._buf.get(entity)
        if entry is None:
            entry = self._buf[entity] = (kind, Rows())
        entry[1].add(index, t_s, row)

    def _log_liver(self, index: int, t_s: float, V: np.ndarray) -> None:
        """Every ``mesh_every``-th frame the mesh itself (world positions and normals, with an
        identity transform, one chunk, as it comes); in between only the rigid motion that best
        maps that mesh onto the current vertices (least squares, Kabsch, on about 300 of them:
        as close as on all), buffered: the breathing moves the organ at every frame, its shape
        updates at the mesh rate (demo: 0.6 mm rms between meshes 30 frames apart, 2.7 mm
        with the mesh held still)."""
        self._mesh_logged = self._mesh is None or index - self._mesh_index >= self.mesh_every
        if self._mesh_logged:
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
            jpeg = np.frombuffer(encode_jpeg(rgb, self.jpeg_quality), np.uint8)  # 3x faster
            r.log("world/camera/image", rr.EncodedImage.from_fields(blob=jpeg))  # than bytes
        T = np.asarray(T_world_cam)
        self._add("world/camera", "pose", index, t_s, (T[:3, 3].copy(), _quat_xyzw(T[:3, :3])))
        if self._n_path == len(self._cam_path):  # grown by doubling; each row is a copy
            self._cam_path = np.resize(self._cam_path, (max(64, 2 * self._n_path), 3))
        self._cam_path[self._n_path] = T[:3, 3]
        self._n_path += 1
        self._last = (index, t_s)
        if self._n_path > 1 and index % PATH_EVERY == 0:  # each row the whole path so far
            self._add("world/camera_path", "strip3d", index, t_s,
                      self._cam_path[: self._n_path].copy())
            self._path_logged = self._n_path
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
            uv = np.asarray(uv_tracked, np.float32)
            ids = np.where(np.asarray(valid, dtype=bool), TRACKED_VALID, TRACKED_INVALID)
            keep = self._inside(uv)
            self._add("world/camera/image/tracked", "points2d", index, t_s,
                      (uv[keep], None, ids[keep].astype(np.uint16)))
        for name, uv in (("reference", uv_reference), ("truth", uv_truth)):
            if uv is not None:
                uv = finite_rows(uv)
                self._add(f"world/camera/image/{name}", "points2d", index, t_s,
                          (uv[self._inside(uv)], None))
        if tri_uv is not None and len(tri_uv):
            colors = weight_colors(tri_weights)
            if self._image_size is None:
                strips = np.concatenate([tri_uv, tri_uv[:, :1]], axis=1).astype(np.float32)
            else:
                strips, colors = clip_triangles(tri_uv, colors, self._image_size)
            self._add("world/camera/image/triangles", "strips2d", index, t_s, (strips, colors))
        self.log_scalars(index, t_s, scalars)
        if self._next_flush is None:
            self._next_flush = t_s + self.flush_every_s
        if t_s >= self._next_flush - 1e-9:
            self.flush()

    # ------------------------------------------------------------------ extras of a frame

    @property
    def mesh_logged(self) -> bool:
        """True when the last :meth:`log_frame` logged the liver's mesh (not its rigid motion):
        the frame at which :meth:`log_liver_points` places points on it."""
        return self._mesh_logged

    def log_liver_points(self, index: int, t_s: float, roi_world: np.ndarray,
                         tracked_world: np.ndarray, tracked_valid: np.ndarray) -> None:
        """The ROI's vertices (K, 3) and the tracked vertices (N, 3, valid (N,)) in 3-D (world,
        m), one entity ``world/liver/points`` (by class), a child of the liver: logged with its
        mesh, they follow its rigid motion between."""
        ids = np.r_[np.full(len(roi_world), ROI_VERTEX),
                    np.where(np.asarray(tracked_valid, bool), TRACKED_VALID, TRACKED_INVALID)]
        self._add("world/liver/points", "points3d", index, t_s,
                  (np.r_[roi_world, tracked_world].astype(np.float32), ids))

    def log_overlays(self, index: int, t_s: float, roi_strips: list | None,
                     roi_classes: list | None, arrows: tuple | None,
                     estimate_uv: np.ndarray | None = None) -> None:
        """More marks on the scope image: ROI outlines (strips (k, 2) px, one class id each:
        the true outline now, the reference's), error arrows (origins (K, 2), vectors (K, 2)
        px: tracked -> reference), the estimated ROI's projection (K, 2) px."""
        if roi_strips and self._image_size is not None:  # cut at the image's border
            cut = [clip_strip(s, self._image_size) for s in roi_strips]
            roi_classes = [c for parts, c in zip(cut, roi_classes, strict=True) for _ in parts]
            roi_strips = [p for parts in cut for p in parts]
        if roi_strips:
            self._add("world/camera/image/roi", "strips2d_class", index, t_s,
                      (roi_strips, np.asarray(roi_classes, np.uint16)))
        if arrows is not None:
            if self._image_size is not None:
                arrows = clip_arrows(*arrows, self._image_size)
            self._add("world/camera/image/roi_error", "arrows2d", index, t_s, arrows)
        if estimate_uv is not None:
            uv = finite_rows(estimate_uv)
            self._add("world/camera/image/estimate_roi", "points2d", index, t_s,
                      (uv[self._inside(uv)], None))

    def log_instruments(self, index: int, t_s: float, poses: list) -> None:
        """The instruments' poses (name, position (3,), quaternion xyzw, scale: tiny when
        parked)."""
        for name, p, q, scale in poses:
            self._add(f"world/instruments/{name}", "pose_scaled", index, t_s, (p, q, scale))

    def log_estimate(self, V_world: np.ndarray, err_mm: np.ndarray, max_mm: float = 10.0
                     ) -> None:
        """The estimated surface's vertices (M, 3) (world, m) as points coloured by their error
        (mm, :func:`lapservo.recording_style.error_colors`: white 0, blue ``max_mm`` / 2, red
        ``max_mm`` and above), at this frame's time, one chunk. Points, not a mesh: on the true
        liver a mesh of the estimate z-fights with it where the estimate is good; the dots stay
        readable, and float off where it is not."""
        self.rec.log("world/estimate", rr.Points3D.from_fields(
            positions=np.asarray(V_world, np.float32), colors=error_colors(err_mm, max_mm)))

    def log_events(self, events: list[tuple[str, str]], at: tuple[int, float] | None = None
                   ) -> None:
        """(level, text) events (``events``, a text log, buffered as the series are) at the
        last frame's time, or at ``at`` (frame, sim time s)."""
        index, t_s = self._last if at is None else at
        for level, text in events:
            self._add("events", "textlog", int(index), float(t_s), (text, level))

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
            self.rec.send_columns(entity, indexes=indexes[key], columns=columns(kind, rows.rows))
        if self._next_flush is not None:
            self._next_flush += self.flush_every_s

    def log_text(self, entity: str, text: str, markdown: bool = False) -> None:
        """A static text document (e.g. the resolved configuration, the versions) at ``entity``."""
        media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
        self.rec.log(entity, rr.TextDocument(text, media_type=media), static=True)

    def close(self) -> None:
        """Write the buffered rows (the whole camera path at the last frame) and the layout
        again with each plot's value range fitted to the run's data (ends on labelled ticks:
        :func:`lapservo.recording_blueprint.nice_range`), flush and finish the file (writes
        the footer)."""
        try:
            if self._n_path > max(1, self._path_logged):
                self._add("world/camera_path", "strip3d", *self._last,
                          self._cam_path[: self._n_path].copy())
            self.flush()
            if self._layout is not None:  # the layout, once (a blueprint is ~200 kB)
                send_layout(self.rec, {**self._layout, "y_ranges": self.plot_ranges()})
        finally:
            self.rec.flush()
            self.rec.disconnect()
